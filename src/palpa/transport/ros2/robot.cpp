#include "palpa/transport/ros2/robot.hpp"

#include <cmath>
#include <cstring>
#include <stdexcept>

#include <fmt/format.h>

#include "palpa/io/yaml_section.hpp"
#include "palpa/util/require.hpp"

namespace palpa::transport::ros2 {

void Ros2RobotParams::validate() const {
  check_topic("robot", "joint_states_topic", joint_states_topic);
  check_topic("robot", "velocity_topic", velocity_topic);
  check_topic("robot", "twist_topic", twist_topic);
  (void)make_name(twist_frame_id, "robot.twist_frame_id");
  if (joints.empty() || joints.size() > static_cast<std::size_t>(kMaxJoints)) {
    throw std::invalid_argument(
        fmt::format("robot.joints: {} names: expected 1 to {} joint names", joints.size(), kMaxJoints));
  }
  for (std::size_t i = 0; i < joints.size(); ++i) {
    (void)make_name(joints[i], fmt::format("robot.joints[{}]", i));
    if (joints[i].empty()) {
      throw std::invalid_argument(fmt::format("robot.joints[{}] = '': expected a joint name", i));
    }
    for (std::size_t k = 0; k < i; ++k) {
      if (joints[k] == joints[i]) {
        throw std::invalid_argument(
            fmt::format("robot.joints[{}] = '{}': already joints[{}]", i, joints[i], k));
      }
    }
  }
  if (urdf.empty()) {
    throw std::invalid_argument("robot.urdf: expected the arm's URDF file");
  }
  const ParamCheck require("robot");
  require(std::isfinite(stale_after_s) && stale_after_s > 0.0 && stale_after_s <= 10.0, "stale_after_s",
          stale_after_s, "a time in (0, 10] s");
  if (!e_M_s.allFinite() || !s_M_cp.allFinite()) {
    throw std::invalid_argument("robot.e_M_s / robot.s_M_cp: expected finite homogeneous matrices");
  }
  dls.validate();
}

Ros2RobotParams Ros2RobotParams::from_yaml(const io::YamlSection& s, const std::filesystem::path& base_dir) {
  Ros2RobotParams p;
  s.text("joint_states_topic", p.joint_states_topic);
  if (const YAML::Node j = s.child("joints"); j) {
    if (!j.IsSequence()) {
      io::config_fail(s.source(), s.key("joints"), io::show(j), "a list of joint names");
    }
    for (const auto& n : j) {
      if (!n.IsScalar()) {
        io::config_fail(s.source(), s.key("joints"), io::show(n), "a joint name");
      }
      p.joints.push_back(n.as<std::string>());
    }
  }
  std::string urdf;
  s.text("urdf", urdf);
  if (!urdf.empty()) {
    p.urdf = std::filesystem::path(urdf).is_absolute() ? std::filesystem::path(urdf) : base_dir / urdf;
  }
  s.text("base_link", p.base_link);
  s.text("tip_link", p.tip_link);
  int command = static_cast<int>(p.command);
  s.choice("command", command, {"joint_velocity", "servo_twist"});
  p.command = static_cast<RobotCommand>(command);
  s.text("velocity_topic", p.velocity_topic);
  s.text("twist_topic", p.twist_topic);
  s.text("twist_frame_id", p.twist_frame_id);
  s.real("stale_after_s", p.stale_after_s, 0.0, 10.0, true);
  s.real("dls_max_damping", p.dls.max_damping, 0.0, 1.0);
  s.real("dls_singular_threshold", p.dls.singular_threshold, 0.0, 1.0);
  s.validate(p);
  return p;
}

Ros2Robot::Ros2Robot(const Participant& participant, Ros2RobotParams p)
    : participant_(participant), p_(std::move(p)) {}

Ros2Robot::~Ros2Robot() = default;

void Ros2Robot::configure() {
  p_.validate();
  kin_ = kinematics::RobotKinematics::load_urdf(p_.urdf, p_.base_link, p_.tip_link);
  const int n = kin_->dof();
  if (static_cast<int>(p_.joints.size()) != n) {
    throw std::invalid_argument(
        fmt::format("robot.joints: {} names for the {} joints of the chain {} -> {} of '{}'",
                    p_.joints.size(), n, p_.base_link, p_.tip_link, p_.urdf.string()));
  }
  names_.clear();
  for (std::size_t i = 0; i < p_.joints.size(); ++i) {
    names_.push_back(make_name(p_.joints[i], "robot.joints"));
  }
  twist_frame_ = make_name(p_.twist_frame_id, "robot.twist_frame_id");
  q_ = kinematics::JointVector::Zero(n);
  dq_ = kinematics::JointVector::Zero(n);
  qdot_ = kinematics::JointVector::Zero(n);
  sub_ = std::make_unique<Subscriber<JointStateValue>>(participant_, p_.joint_states_topic,
                                                       QosProfile::reliable);
  // Commands: the newest is what the arm must get (Delivery::latest); the
  // command link is stalled, a fault, past the state's own staleness window.
  if (p_.command == RobotCommand::joint_velocity) {
    velocity_pub_ =
        make_command_publisher<Float64ArrayValue>(participant_, p_.velocity_topic, p_.stale_after_s);
  } else {
    twist_pub_ = make_command_publisher<TwistStampedValue>(participant_, p_.twist_topic, p_.stale_after_s);
  }
}

void Ros2Robot::deactivate() {
  if (active_) {
    send_zero();
  }
  active_ = false;
}

void Ros2Robot::writer_stats(std::vector<hw::WriterStats>& out) const {
  if (velocity_pub_) {
    out.push_back(velocity_pub_->stats());
  }
  if (twist_pub_) {
    out.push_back(twist_pub_->stats());
  }
}

std::uint64_t Ros2Robot::commands_dropped() const noexcept {
  return velocity_pub_ ? velocity_pub_->dropped() : (twist_pub_ ? twist_pub_->dropped() : 0U);
}

hw::Status Ros2Robot::update_state(double now_s) noexcept {
  arrival_.observe(sub_->latest(msg_), now_s);
  if (arrival_.count() == 0) {
    return hw::Status::no_data;
  }
  if (arrival_.count() != decoded_count_) {
    decoded_count_ = arrival_.count();
    state_status_ = hw::Status::ok;
    const char* topic = p_.joint_states_topic.c_str();
    if (msg_.n_names > static_cast<std::uint32_t>(kMaxJoints) || msg_.n_positions != msg_.n_names ||
        (msg_.n_velocities != 0 && msg_.n_velocities != msg_.n_names)) {
      error_.raise("ros2 robot on '%s': JointState with %u names, %u positions, %u velocities: expected "
                   "as many positions (and velocities, or none) as names, at most %d",
                   topic, msg_.n_names, msg_.n_positions, msg_.n_velocities, kMaxJoints);
      state_status_ = hw::Status::fault;
      return state_status_;
    }
    for (std::size_t i = 0; i < names_.size(); ++i) {
      int found = -1;
      for (int j = 0; j < msg_.n && found < 0; ++j) {
        if (std::strncmp(names_[i].data(), msg_.name[static_cast<std::size_t>(j)].data(), kNameCapacity) ==
            0) {
          found = j;
        }
      }
      if (found < 0) {
        error_.raise(
            "ros2 robot on '%s': joint '%s' (robot.joints[%zu]) is not in the JointState (%d joints)", topic,
            names_[i].data(), i, msg_.n);
        state_status_ = hw::Status::fault;
        return state_status_;
      }
      const auto k = static_cast<std::size_t>(found);
      q_(static_cast<Eigen::Index>(i)) = msg_.position[k];
      dq_(static_cast<Eigen::Index>(i)) = msg_.has_velocity ? msg_.velocity[k] : 0.0;
    }
    if (!q_.allFinite() || !dq_.allFinite()) {
      state_status_ = hw::Status::invalid;
      return state_status_;
    }
    error_.clear();
    const int n = kin_->dof();
    state_.n_joints = n;
    state_.q.setZero();
    state_.dq.setZero();
    state_.q.head(n) = q_;
    state_.dq.head(n) = dq_;
    state_.br_M_cp = kin_->forward(q_) * (p_.e_M_s * p_.s_M_cp);
  }
  state_.t_s = arrival_.arrived_s();
  if (state_status_ != hw::Status::ok) {
    return state_status_;
  }
  return arrival_.age_s(now_s) > p_.stale_after_s ? hw::Status::stale : hw::Status::ok;
}

hw::Status Ros2Robot::read(double now_s, hw::RobotState& out) noexcept {
  if (!active_ || !sub_) {
    return hw::Status::no_data;
  }
  const hw::Status s = update_state(now_s);
  if (s == hw::Status::ok || s == hw::Status::stale) {
    out = state_;
  }
  return s;
}

void Ros2Robot::send_zero() noexcept {
  if (velocity_pub_) {
    Float64ArrayValue v;
    v.n = kin_ ? kin_->dof() : 0;
    (void)velocity_pub_->publish(v);
  } else if (twist_pub_) {
    TwistStampedValue t;
    t.stamp = stamp_now();
    t.frame_id = twist_frame_;
    (void)twist_pub_->publish(t);
  }
}

hw::Status Ros2Robot::write(double now_s, const hw::Vector6& v_cp) noexcept {
  if (!active_ || !sub_) {
    return hw::Status::no_data;
  }
  const hw::Status s = update_state(now_s);
  if (s != hw::Status::ok) {
    send_zero();
    return s;
  }
  if (!v_cp.allFinite()) {
    send_zero();
    return hw::Status::invalid;
  }
  if (twist_pub_) {
    TwistStampedValue t;
    t.stamp = stamp_now();
    t.frame_id = twist_frame_;
    for (int i = 0; i < 6; ++i) {
      t.v[static_cast<std::size_t>(i)] = v_cp(i);
    }
    return twist_pub_->publish(t) ? hw::Status::ok : hw::Status::fault;
  }
  last_ = kin_->joint_velocities(q_, p_.e_M_s * p_.s_M_cp, v_cp, p_.dls, qdot_);
  Float64ArrayValue v;
  v.n = kin_->dof();
  for (int i = 0; i < v.n; ++i) {
    v.data[static_cast<std::size_t>(i)] = qdot_(i);
  }
  return velocity_pub_->publish(v) ? hw::Status::ok : hw::Status::fault;
}

} // namespace palpa::transport::ros2

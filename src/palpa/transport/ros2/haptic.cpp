#include "palpa/transport/ros2/haptic.hpp"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

#include "palpa/io/yaml_section.hpp"
#include "palpa/util/require.hpp"

namespace palpa::transport::ros2 {

void Ros2HapticParams::validate() const {
  check_topic("haptic", "pose_topic", pose_topic);
  check_topic("haptic", "buttons_topic", buttons_topic);
  check_topic("haptic", "force_topic", force_topic);
  (void)make_name(force_frame_id, "haptic.force_frame_id");
  const ParamCheck require("haptic");
  require(std::isfinite(max_force_N) && max_force_N > 0.0 && max_force_N <= 50.0, "max_force_N", max_force_N,
          "a force in (0, 50] N");
  require(std::isfinite(stale_after_s) && stale_after_s > 0.0 && stale_after_s <= 10.0, "stale_after_s",
          stale_after_s, "a time in (0, 10] s");
}

Ros2HapticParams Ros2HapticParams::from_yaml(const io::YamlSection& s) {
  Ros2HapticParams p;
  s.text("pose_topic", p.pose_topic);
  s.text("buttons_topic", p.buttons_topic);
  s.text("force_topic", p.force_topic);
  s.text("force_frame_id", p.force_frame_id);
  int message = static_cast<int>(p.force_message);
  s.choice("force_message", message, {"wrench_stamped", "float64_array"});
  p.force_message = static_cast<HapticForceMessage>(message);
  read_qos(s, "qos", p.qos);
  s.real("max_force_N", p.max_force_N, 0.0, 50.0, true);
  s.real("stale_after_s", p.stale_after_s, 0.0, 10.0, true);
  s.validate(p);
  return p;
}

Ros2Haptic::Ros2Haptic(const Participant& participant, Ros2HapticParams p)
    : participant_(participant), p_(std::move(p)) {}

Ros2Haptic::~Ros2Haptic() = default;

void Ros2Haptic::configure() {
  p_.validate();
  force_frame_ = make_name(p_.force_frame_id, "haptic.force_frame_id");
  pose_sub_ = std::make_unique<Subscriber<PoseStampedValue>>(participant_, p_.pose_topic, p_.qos);
  joy_sub_ = std::make_unique<Subscriber<JoyValue>>(participant_, p_.buttons_topic, QosProfile::reliable);
  // The force command: the newest is what the device must render (Delivery::latest).
  if (p_.force_message == HapticForceMessage::wrench_stamped) {
    force_pub_ = make_command_publisher<WrenchStampedValue>(participant_, p_.force_topic, p_.stale_after_s);
  } else {
    array_pub_ = make_command_publisher<Float64ArrayValue>(participant_, p_.force_topic, p_.stale_after_s);
  }
}

void Ros2Haptic::deactivate() {
  if (active_ && (force_pub_ || array_pub_)) {
    send(0.0);
  }
  active_ = false;
}

hw::Status Ros2Haptic::read(double now_s, hw::HapticState& out) noexcept {
  if (!active_ || !pose_sub_) {
    return hw::Status::no_data;
  }
  arrival_.observe(pose_sub_->latest(pose_), now_s);
  if (arrival_.count() == 0) {
    return hw::Status::no_data;
  }
  const Eigen::Quaterniond q(pose_.q[3], pose_.q[0], pose_.q[1], pose_.q[2]); // (w, x, y, z)
  const Eigen::Vector3d t(pose_.p[0], pose_.p[1], pose_.p[2]);
  if (!t.allFinite() || !q.coeffs().allFinite() || std::abs(q.norm() - 1.0) > 1e-3) {
    return hw::Status::invalid;
  }
  b_R_h_ = q.normalized().toRotationMatrix();
  out.t_s = arrival_.arrived_s();
  out.b_M_h.setIdentity();
  out.b_M_h.topLeftCorner<3, 3>() = b_R_h_;
  out.b_M_h.topRightCorner<3, 1>() = t;
  if (joy_sub_->latest(joy_) > 0) {
    out.button[0] = joy_.n_buttons > 0 && joy_.button[0];
    out.button[1] = joy_.n_buttons > 1 && joy_.button[1];
  } else {
    out.button[0] = out.button[1] = false;
  }
  return arrival_.age_s(now_s) > p_.stale_after_s ? hw::Status::stale : hw::Status::ok;
}

void Ros2Haptic::send(double fz_N) noexcept {
  const Eigen::Vector3d f_b = b_R_h_ * Eigen::Vector3d(0.0, 0.0, fz_N);
  if (array_pub_) {
    Float64ArrayValue a;
    a.n = 3;
    a.data[0] = f_b.x();
    a.data[1] = f_b.y();
    a.data[2] = f_b.z();
    (void)array_pub_->publish(a);
    return;
  }
  WrenchStampedValue w;
  w.stamp = stamp_now();
  w.frame_id = force_frame_;
  w.w = {f_b.x(), f_b.y(), f_b.z(), 0.0, 0.0, 0.0};
  (void)force_pub_->publish(w);
}

hw::Status Ros2Haptic::write_force(double /*now_s*/, double fz_N) noexcept {
  if (!active_ || (!force_pub_ && !array_pub_)) {
    return hw::Status::no_data;
  }
  if (!std::isfinite(fz_N)) {
    send(0.0);
    return hw::Status::invalid;
  }
  send(std::clamp(fz_N, -p_.max_force_N, p_.max_force_N));
  return hw::Status::ok;
}

void Ros2Haptic::writer_stats(std::vector<hw::WriterStats>& out) const {
  if (force_pub_) {
    out.push_back(force_pub_->stats());
  }
  if (array_pub_) {
    out.push_back(array_pub_->stats());
  }
}

} // namespace palpa::transport::ros2

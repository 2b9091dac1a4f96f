#include "palpa/runtime/world_station.hpp"
#include "palpa/runtime/paced_ticker.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ostream>
#include <stdexcept>

#include <fmt/format.h>

#include "palpa/transport/ros2/device_common.hpp"
#include "palpa/util/require.hpp"

namespace palpa::runtime {

namespace r2 = transport::ros2;
using WallClock = std::chrono::steady_clock;

void WorldStationParams::validate() const {
  const ParamCheck require("world");
  require(patient || clinician, "only", 0.0, "patient, clinician or both");
  require(joint_state_period_ticks >= 1 && joint_state_period_ticks <= 100, "joint_state_period_ticks",
          joint_state_period_ticks, "1..100 physics ticks");
  domain.validate();
  for (const auto& [key, topic] :
       {std::pair{"joint_states_topic", &joint_states_topic}, std::pair{"velocity_topic", &velocity_topic},
        std::pair{"twist_topic", &twist_topic}, std::pair{"wrench_topic", &wrench_topic},
        std::pair{"haptic_pose_topic", &haptic_pose_topic},
        std::pair{"haptic_buttons_topic", &haptic_buttons_topic},
        std::pair{"haptic_force_topic", &haptic_force_topic}}) {
    r2::check_topic("world", key, *topic);
  }
  rf_server.validate();
}

struct WorldStation::Topics {
  // Patient.
  std::unique_ptr<r2::Publisher<r2::JointStateValue>> joint_states;
  std::unique_ptr<r2::Subscriber<r2::Float64ArrayValue>> velocity;
  std::unique_ptr<r2::Subscriber<r2::TwistStampedValue>> twist;
  std::unique_ptr<r2::Publisher<r2::WrenchStampedValue>> wrench;
  // Clinician.
  std::unique_ptr<r2::Publisher<r2::PoseStampedValue>> pose;
  std::unique_ptr<r2::Publisher<r2::JoyValue>> buttons;
  std::unique_ptr<r2::Subscriber<r2::WrenchStampedValue>> force;
  // Values (preallocated, the tick fills them).
  r2::JointStateValue js{};
  r2::Float64ArrayValue vel{};
  r2::TwistStampedValue tw{};
  r2::WrenchStampedValue w{}, f{};
  r2::PoseStampedValue ps{};
  r2::JoyValue joy{};
  std::uint64_t vel_seen = 0, tw_seen = 0, f_seen = 0;

  [[nodiscard]] std::uint64_t dropped() const noexcept {
    std::uint64_t n = 0;
    n += joint_states ? joint_states->dropped() : 0U;
    n += wrench ? wrench->dropped() : 0U;
    n += pose ? pose->dropped() : 0U;
    n += buttons ? buttons->dropped() : 0U;
    return n;
  }
  void stats(std::vector<hw::WriterStats>& out) const {
    if (joint_states) {
      out.push_back(joint_states->stats());
    }
    if (wrench) {
      out.push_back(wrench->stats());
    }
    if (pose) {
      out.push_back(pose->stats());
    }
    if (buttons) {
      out.push_back(buttons->stats());
    }
  }
};

WorldStation::WorldStation(const SessionConfig& cfg, WorldStationParams p)
    : cfg_(cfg), p_((p.validate(), std::move(p))), dt_(1.0 / cfg.product.controller.palpation.rate_hz) {
  world_ = std::make_unique<SimWorld>(cfg_);
  for (const auto& l : world_->kinematics().limits()) {
    joint_names_.push_back(l.name);
  }
  if (static_cast<int>(joint_names_.size()) > r2::kMaxJoints) {
    throw std::invalid_argument(fmt::format("{}: {} joints, a JointState carries at most {}",
                                            cfg_.product.robot.urdf.string(), joint_names_.size(),
                                            r2::kMaxJoints));
  }
  // The DDS threads carry the physics' samples and commands: under the
  // physics thread's SCHED_FIFO priority, as palpa sim --ros2 --realtime's.
  const RealtimeParams& rt = cfg_.product.realtime;
  if (p_.realtime && rt.enabled && p_.domain.realtime_priority == 0) {
    p_.domain.realtime_priority = std::max(1, rt.priority - 10);
  }
  participant_ = std::make_unique<r2::Participant>(p_.domain);
  topics_ = std::make_unique<Topics>();
  Topics& t = *topics_;
  const auto rel = r2::QosProfile::reliable;
  // The rings hold 1 s at 1 kHz: after a stall (no SCHED_FIFO, a loaded
  // machine) the physics catches up on the wall clock in a burst of ticks
  // faster than a writer thread drains them.
  constexpr std::size_t kQueue = 1024;
  if (p_.patient) {
    t.joint_states = std::make_unique<r2::Publisher<r2::JointStateValue>>(*participant_,
                                                                          p_.joint_states_topic, rel, kQueue);
    t.velocity =
        std::make_unique<r2::Subscriber<r2::Float64ArrayValue>>(*participant_, p_.velocity_topic, rel);
    t.twist = std::make_unique<r2::Subscriber<r2::TwistStampedValue>>(*participant_, p_.twist_topic, rel);
    t.wrench =
        std::make_unique<r2::Publisher<r2::WrenchStampedValue>>(*participant_, p_.wrench_topic, rel, kQueue);
    t.js.n = static_cast<int>(joint_names_.size());
    t.js.n_names = t.js.n_positions = t.js.n_velocities = static_cast<std::uint32_t>(t.js.n);
    t.js.has_velocity = true;
    for (int i = 0; i < t.js.n; ++i) {
      t.js.name[static_cast<std::size_t>(i)] =
          r2::make_name(joint_names_[static_cast<std::size_t>(i)], "joint name");
    }
    t.w.frame_id = r2::make_name(p_.wrench_frame_id, "world.wrench_frame_id");
    qdot_ = kinematics::JointVector::Zero(t.js.n);
    if (p_.rf) {
      rf_frame_ = world_->scanner().frame_template();
      rf_server_ = std::make_unique<transport::igtl::RfServer>(p_.rf_server, rf_frame_);
    }
  }
  if (p_.clinician) {
    t.pose = std::make_unique<r2::Publisher<r2::PoseStampedValue>>(*participant_, p_.haptic_pose_topic, rel,
                                                                   kQueue);
    t.buttons =
        std::make_unique<r2::Publisher<r2::JoyValue>>(*participant_, p_.haptic_buttons_topic, rel, kQueue);
    t.force =
        std::make_unique<r2::Subscriber<r2::WrenchStampedValue>>(*participant_, p_.haptic_force_topic, rel);
    t.ps.frame_id = r2::make_name(p_.haptic_frame_id, "world.haptic_frame_id");
    t.joy.n_buttons = 2;
  }
}

void WorldStation::writer_stats(std::vector<hw::WriterStats>& out) const {
  topics_->stats(out);
}

WorldStation::~WorldStation() {
  if (world_ && world_->rf_pending()) {
    world_->rf_collect();
  }
  topics_.reset(); // before the participant
  participant_.reset();
}

r2::Stamp WorldStation::stamp(double t_s) const noexcept {
  const std::int64_t ns = stamp0_ns_ + static_cast<std::int64_t>(std::llround(t_s * 1e9));
  constexpr std::int64_t kNs = 1'000'000'000;
  return {static_cast<std::int32_t>(ns / kNs), static_cast<std::uint32_t>(ns % kNs)};
}

void WorldStation::commands_in(double clock, WorldStationResult& r) noexcept {
  Topics& t = *topics_;
  if (p_.patient) {
    if (const std::uint64_t n = t.velocity->latest(t.vel); n != t.vel_seen) {
      t.vel_seen = n;
      ++r.velocity_commands;
      const int dof = static_cast<int>(qdot_.size());
      if (t.vel.n == dof) {
        for (int i = 0; i < dof; ++i) {
          qdot_(i) = t.vel.data[static_cast<std::size_t>(i)];
        }
        r.bad_commands += world_->robot().write_joint_velocities(clock, qdot_) == hw::Status::ok ? 0U : 1U;
      } else {
        // Wrong joint count: as a forward_command_controller, the command is refused (zeros here).
        ++r.bad_commands;
        (void)world_->robot().write_joint_velocities(clock, kinematics::JointVector::Zero(0));
      }
    }
    if (const std::uint64_t n = t.twist->latest(t.tw); n != t.tw_seen) {
      t.tw_seen = n;
      ++r.twist_commands;
      hw::Vector6 v;
      for (int i = 0; i < 6; ++i) {
        v(i) = t.tw.v[static_cast<std::size_t>(i)];
      }
      r.bad_commands += world_->robot().write(clock, v) == hw::Status::ok ? 0U : 1U;
    }
  }
  if (p_.clinician) {
    if (const std::uint64_t n = t.force->latest(t.f); n != t.f_seen) {
      t.f_seen = n;
      ++r.force_commands;
      // The command is in the device base; the device renders along the handler's z axis.
      hw::HapticState h;
      (void)world_->haptic().read(clock, h);
      const Eigen::Vector3d f_b(t.f.w[0], t.f.w[1], t.f.w[2]);
      const double fz = (geometry::rotation(h.b_M_h).transpose() * f_b).z();
      (void)world_->haptic().write_force(clock, fz);
    }
  }
}

void WorldStation::publish(double clock, long tick, WorldStationResult& r) noexcept {
  Topics& t = *topics_;
  if (p_.patient) {
    if (tick % p_.joint_state_period_ticks == 0) {
      hw::RobotState s;
      (void)world_->robot().read(clock, s);
      t.js.stamp = stamp(s.t_s);
      for (int i = 0; i < t.js.n; ++i) {
        t.js.position[static_cast<std::size_t>(i)] = s.q(i);
        t.js.velocity[static_cast<std::size_t>(i)] = s.dq(i);
      }
      r.joint_states += t.joint_states->publish(t.js) ? 1U : 0U;
    }
    hw::Wrench w;
    (void)world_->force().read(clock, w);
    if (w.t_s != last_wrench_t_) { // a new sample (none during a dropout)
      last_wrench_t_ = w.t_s;
      t.w.stamp = stamp(w.t_s);
      for (int i = 0; i < 6; ++i) {
        t.w.w[static_cast<std::size_t>(i)] = w.w(i);
      }
      r.wrenches += t.wrench->publish(t.w) ? 1U : 0U;
    }
  }
  if (p_.clinician) {
    hw::HapticState h;
    (void)world_->haptic().read(clock, h);
    if (h.t_s != last_pose_t_) { // a new sample (none during a dropout)
      last_pose_t_ = h.t_s;
      t.ps.stamp = t.joy.stamp = stamp(h.t_s);
      const Eigen::Quaterniond q(geometry::rotation(h.b_M_h));
      t.ps.p = {h.b_M_h(0, 3), h.b_M_h(1, 3), h.b_M_h(2, 3)};
      t.ps.q = {q.x(), q.y(), q.z(), q.w()};
      t.joy.button[0] = h.button[0];
      t.joy.button[1] = h.button[1];
      r.poses += t.pose->publish(t.ps) ? 1U : 0U;
      (void)t.buttons->publish(t.joy);
    }
  }
}

/// RF at the scanner's frame grid: collect the finished frame (never wait for
/// a busy synthesis: the boundary is skipped), serve it, start the next one.
void WorldStation::rf_boundary(double clock, WorldStationResult& r) noexcept {
  SimWorld& w = *world_;
  if (w.rf_pending() && !w.rf_busy()) {
    w.rf_collect();
  }
  if (!w.rf_pending() && w.scanner().latest(clock, last_rf_id_, rf_frame_) == hw::Status::ok) {
    last_rf_id_ = rf_frame_.frame_id;
    // OpenIGTLink time stamp: the wall clock when the frame was taken, as PLUS sends.
    rf_frame_.timestamp_s = 1e-9 * static_cast<double>(stamp0_ns_) + rf_frame_.timestamp_s;
    r.rf_frames += rf_server_->publish(rf_frame_) ? 1 : 0;
  }
  if (w.rf_pending()) {
    ++r.rf_skipped;
  } else {
    w.rf_start(next_frame_clock_);
  }
  next_frame_clock_ += w.scanner().frame_period_s();
}

WorldStationResult WorldStation::run(double duration_s, const std::atomic<bool>* stop,
                                     std::ostream* progress) {
  WorldStationResult r;
  world_->set_rf_nice(cfg_.world.rf_nice); // paced: the world's RF below the product's stages (WorldSetup)
  // The physics loop is paced always; SCHED_FIFO and the standby thread
  // only when the station is real time (paced_ticker.hpp).
  RealtimeParams rt = cfg_.product.realtime;
  rt.enabled = rt.enabled && p_.realtime;
  PacedTicker ticker(dt_, rt);
  if (p_.realtime) {
    r.realtime = make_current_thread_realtime(cfg_.product.realtime);
  }
  ticker.prepare();
  if (progress != nullptr) {
    if (p_.realtime) {
      *progress << "world: " << r.realtime.describe() << '\n';
    }
    *progress << "world: " << ticker.describe() << '\n' << std::flush;
  }
  const long ticks = static_cast<long>(std::floor(duration_s / dt_ + 1e-9));
  const auto wall0 = WallClock::now();
  stamp0_ns_ = std::chrono::duration_cast<std::chrono::nanoseconds>(
                   std::chrono::system_clock::now().time_since_epoch())
                   .count();
  next_frame_clock_ = 0.0;
  if (progress != nullptr) {
    // The stamps' origin, to relate events outside (a link cut) to the world's timeline.
    *progress << fmt::format("world: clock 0 at unix time {:.6f} s, the timeline's 0 at {:.6f} s\n",
                             1e-9 * static_cast<double>(stamp0_ns_),
                             1e-9 * static_cast<double>(stamp0_ns_) + world_->clock0())
              << std::flush;
  }
  double next_progress = 0.0;
  const bool rf = rf_server_ != nullptr;
  auto body = tick_body([&](const PacedTick& pt) noexcept {
    if (stop != nullptr && stop->load(std::memory_order_relaxed)) {
      r.interrupted = true;
      return false;
    }
    const long k = pt.tick;
    const double clock = static_cast<double>(k) * dt_;
    r.missed_periods += pt.missed_periods;
    commands_in(clock, r);
    world_->inject(clock - world_->clock0());
    (void)world_->advance(clock, true);
    r.watchdog_ticks += world_->command_timed_out() ? 1 : 0;
    if (rf && clock + 1e-9 >= next_frame_clock_) {
      rf_boundary(clock, r);
    }
    publish(clock, k, r);
    ++r.ticks;
    if (progress != nullptr && clock >= next_progress) {
      next_progress += 5.0;
      // A fixed buffer: no allocation on the physics thread.
      std::array<char, 192> line{};
      const int n =
          std::snprintf(line.data(), line.size(),
                        "world: t = %.0f s, %llu joint states, %llu velocity commands, watchdog %ld "
                        "ticks, %d RF frames, %ld missed periods\n",
                        clock, static_cast<unsigned long long>(r.joint_states),
                        static_cast<unsigned long long>(r.velocity_commands), r.watchdog_ticks, r.rf_frames,
                        r.missed_periods);
      progress->write(line.data(),
                      std::min<std::streamsize>(n, static_cast<std::streamsize>(line.size()) - 1));
      progress->flush();
    }
    return true;
  });
  ticker.run(wall0, ticks, true, body);
  r.standby_ticks = ticker.standby_ticks();
  if (world_->rf_pending()) {
    world_->rf_collect();
  }
  if (r.realtime.fifo || r.realtime.memory_locked) {
    make_current_thread_normal(r.realtime.memory_locked);
  }
  r.simulated_s = static_cast<double>(r.ticks) * dt_;
  r.wall_s = std::chrono::duration<double>(WallClock::now() - wall0).count();
  r.publish_dropped = topics_->dropped();
  r.rf_ms_per_frame = world_->rf_ms_per_frame();
  return r;
}

} // namespace palpa::runtime

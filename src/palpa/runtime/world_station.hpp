#pragma once
/// @file
/// WorldStation (`palpa world`): the simulated world (SimWorld) as a station
/// of its own that publishes what real drivers publish, so that palpa's
/// product side (`palpa run --devices`) drives it through its ros2 and igtl
/// backends exactly as it drives a lab's hardware.
///
/// Patient side (as ros2_control, a F/T driver and a PLUS server expose them):
///  - /joint_states, sensor_msgs/JointState (the URDF chain's joints, base to
///    tip: names, positions, velocities) every `joint_state_period_ticks`
///    physics ticks (1: 1 kHz, as franka's driver; ur_robot_driver does 500 Hz);
///  - /forward_velocity_controller/commands, std_msgs/Float64MultiArray in:
///    joint velocities in the same order (SimulatedRobot::write_joint_velocities);
///    /servo_node/delta_twist_cmds, geometry_msgs/TwistStamped in: the probe
///    twist (SimulatedRobot::write). A command that stops arriving trips the
///    arm's watchdog (arm.command_timeout_s): the arm stops by itself;
///  - the F/T sensor's geometry_msgs/WrenchStamped in the sensor frame, one per
///    new sample (a dropout fault publishes nothing: the topic falls silent);
///  - RF frames as OpenIGTLink IMAGE messages from a PLUS-like server
///    (transport/igtl/rf_server.hpp), at the scanner's frame rate.
/// Clinician side (as a ROS 2 haptic driver): /haptic/pose (PoseStamped, the
/// handler in the device base) and /haptic/buttons (Joy) every tick, with the
/// scripted hand moving the handler; /haptic/force_command (WrenchStamped, in
/// the device base) in, turned into the force along the handler's z axis.
///
/// QoS: every topic reliable, volatile, keep last 10 (ROS 2's default profile,
/// what ros2_control's joint_state_broadcaster, force_torque_sensor_broadcaster
/// and forward_command_controller use); a reliable writer also matches a
/// best-effort (sensor data) reader.
///
/// Clocks: the world's clock starts at 0 when run() starts and advances one
/// physics period per tick, paced against the wall clock; the scenario's
/// timeline (scripted hand, faults) starts at SimWorld::clock0(), as in
/// `palpa sim`. Message stamps are the wall clock (ROS time) of the world's
/// clock: stamp(t) = wall time at run() start + t, so that a lagging link's
/// late states carry the time they were taken.
///
/// Threads: run() is the physics thread (SCHED_FIFO if allowed, after every
/// other thread exists); Cyclone's listener threads fill the command
/// subscribers (latest-value, lock-free); each publisher has its writer
/// thread; the RF synthesis has its stage thread; the RF server its sender.
/// The tick reads, steps and publishes without allocating or blocking (the
/// progress line, every 5 s, is written from a fixed buffer).

#include <atomic>
#include <cstdint>
#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

#include "palpa/hw/device.hpp"
#include "palpa/runtime/realtime.hpp"
#include "palpa/runtime/session_config.hpp"
#include "palpa/runtime/sim_world.hpp"
#include "palpa/transport/igtl/rf_server.hpp"
#include "palpa/transport/ros2/pubsub.hpp"

namespace palpa::runtime {

struct WorldStationParams {
  bool patient = true;   ///< robot, F/T sensor, RF scanner
  bool clinician = true; ///< haptic device with the scripted hand
  transport::ros2::DomainParams domain{};
  std::string joint_states_topic = "/joint_states";
  std::string velocity_topic = "/forward_velocity_controller/commands";
  std::string twist_topic = "/servo_node/delta_twist_cmds";
  std::string wrench_topic = "/ft_sensor/wrench";
  std::string wrench_frame_id = "ft_sensor";
  std::string haptic_pose_topic = "/haptic/pose";
  std::string haptic_buttons_topic = "/haptic/buttons";
  std::string haptic_force_topic = "/haptic/force_command";
  std::string haptic_frame_id = "haptic_base";
  int joint_state_period_ticks = 1; ///< 1..100: /joint_states every N physics ticks (1: 1 kHz)
  bool rf = true;                   ///< serve RF (patient side); off: no RF synthesis
  transport::igtl::RfServerParams rf_server{};
  bool realtime =
      true; ///< SCHED_FIFO for run() (cfg.product.realtime) and the DDS threads (10 below), where allowed

  void validate() const; ///< throws std::invalid_argument naming the field
};

struct WorldStationResult {
  long ticks = 0;
  long missed_periods = 0; ///< periods the physics thread started late by a period or more
  long standby_ticks = 0;  ///< ticks its standby thread ran (paced_ticker.hpp)
  long watchdog_ticks = 0; ///< ticks the arm's command watchdog held it
  std::uint64_t velocity_commands = 0, twist_commands = 0, bad_commands = 0, force_commands = 0;
  std::uint64_t joint_states = 0, wrenches = 0, poses = 0; ///< published
  std::uint64_t publish_dropped = 0;                       ///< publisher rings full
  int rf_frames = 0;                                       ///< served
  long rf_skipped = 0;          ///< frame boundaries where the synthesis was still busy
  double rf_ms_per_frame = 0.0; ///< mean wall time of one frame's synthesis (and FEM re-solve)
  RealtimeResult realtime{};
  double simulated_s = 0.0, wall_s = 0.0;
  bool interrupted = false;
};

class WorldStation final {
public:
  /// Builds the world (throws io::ConfigError naming the key), joins the DDS
  /// domain, creates the topics and (patient, rf) the RF server.
  WorldStation(const SessionConfig& cfg, WorldStationParams p);
  ~WorldStation();
  WorldStation(const WorldStation&) = delete;
  WorldStation& operator=(const WorldStation&) = delete;
  WorldStation(WorldStation&&) = delete;
  WorldStation& operator=(WorldStation&&) = delete;

  /// Runs the world for `duration_s` of its clock (or until `stop`), paced in
  /// real time; `progress` (may be null) gets a line every 5 s.
  WorldStationResult run(double duration_s, const std::atomic<bool>* stop, std::ostream* progress);
  /// Not real-time: appends each publisher's counters and timings (after run()).
  void writer_stats(std::vector<hw::WriterStats>& out) const;

  [[nodiscard]] SimWorld& world() noexcept { return *world_; }
  /// The RF server's port (0 when none).
  [[nodiscard]] int rf_port() const noexcept { return rf_server_ ? rf_server_->port() : 0; }
  /// The DDS threads' SCHED_FIFO priority (0: normal priority, not asked or refused).
  [[nodiscard]] int dds_realtime_priority() const noexcept {
    return participant_->realtime_granted() ? participant_->params().realtime_priority : 0;
  }
  /// The /joint_states names, the URDF chain's order.
  [[nodiscard]] const std::vector<std::string>& joint_names() const noexcept { return joint_names_; }

private:
  struct Topics;
  void commands_in(double clock, WorldStationResult& r) noexcept;
  void publish(double clock, long tick, WorldStationResult& r) noexcept;
  void rf_boundary(double clock, WorldStationResult& r) noexcept;
  [[nodiscard]] transport::ros2::Stamp stamp(double t_s) const noexcept;

  const SessionConfig& cfg_;
  WorldStationParams p_;
  std::unique_ptr<SimWorld> world_;
  std::vector<std::string> joint_names_;
  std::unique_ptr<transport::ros2::Participant> participant_;
  std::unique_ptr<Topics> topics_;
  std::unique_ptr<transport::igtl::RfServer> rf_server_;
  io::RfFrame rf_frame_;
  std::uint64_t last_rf_id_ = 0;
  double next_frame_clock_ = 0.0;
  double dt_;
  std::int64_t stamp0_ns_ = 0;
  double last_wrench_t_ = -1.0, last_pose_t_ = -1.0;
  kinematics::JointVector qdot_;
};

} // namespace palpa::runtime

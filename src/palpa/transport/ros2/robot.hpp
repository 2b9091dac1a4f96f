#pragma once
/// @file
/// hw::ProbeRobot backend on ROS 2, for an arm under ros2_control:
///
/// - state: sensor_msgs/JointState from `/joint_states` (joint_state_broadcaster).
///   The message's joints come in any order and may include others (a
///   gripper); `joints` names, in the URDF chain's order (base to tip), the
///   ones palpa's kinematics uses. A missing name or a message with
///   inconsistent array sizes is Status::fault with the error kept once
///   (naming the joint); NaN/Inf is Status::invalid; older than
///   `stale_after_s` on the caller's clock is Status::stale. br_M_cp by
///   forward kinematics of the URDF (kinematics::RobotKinematics) and the
///   flange → sensor → probe transforms.
/// - command, one of:
///   * joint_velocity: q̇ from the probe twist by palpa's own damped least
///     squares (RobotKinematics::joint_velocities, saturated at the URDF's
///     velocity limits), sent as std_msgs/Float64MultiArray in `joints`' order
///     to a ros2_control forward_velocity_controller
///     (`/forward_velocity_controller/commands`);
///   * servo_twist: the probe twist itself as geometry_msgs/TwistStamped in
///     frame `twist_frame_id` (the probe link of the robot's URDF) to a MoveIt
///     Servo-style topic (`/servo_node/delta_twist_cmds`), which does the
///     inverse kinematics on the robot's side.
///   write() without a fresh valid state sends zero joint velocities (or a
///   zero twist) and returns the state's status: the arm is never driven on
///   an old posture. A non-finite twist sends zeros and returns invalid.
///
/// ros2_control's forward_velocity_controller keeps the last command until
/// it gets another: a silent palpa leaves the arm at its last velocity unless
/// the robot side has its own watchdog (MoveIt Servo's incoming command
/// timeout has one). deactivate() sends zeros.

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "palpa/hw/interfaces.hpp"
#include "palpa/kinematics/robot_kinematics.hpp"
#include "palpa/transport/ros2/device_common.hpp"

namespace palpa::transport::ros2 {

enum class RobotCommand : std::uint8_t { joint_velocity, servo_twist };

struct Ros2RobotParams {
  std::string joint_states_topic = "/joint_states";
  std::vector<std::string> joints; ///< /joint_states names, in the URDF chain's order (required)
  std::filesystem::path urdf;      ///< the arm's URDF (required)
  std::string base_link = "base_link";
  std::string tip_link = "flange";
  geometry::Matrix4 e_M_s = geometry::Matrix4::Identity();  ///< flange → force sensor
  geometry::Matrix4 s_M_cp = geometry::Matrix4::Identity(); ///< force sensor → probe contact frame
  RobotCommand command = RobotCommand::joint_velocity;
  std::string velocity_topic = "/forward_velocity_controller/commands";
  std::string twist_topic = "/servo_node/delta_twist_cmds";
  std::string twist_frame_id = "probe"; ///< frame of the TwistStamped (the probe contact link)
  kinematics::DampedLeastSquaresParams dls{};
  double stale_after_s = 0.02; ///< (0, 10] s; joint_state_broadcaster at 500 Hz–1 kHz: 10–20 periods

  void validate() const;
  /// Keys: joint_states_topic, joints (list), urdf (relative to `base_dir`),
  /// base_link, tip_link, command (joint_velocity|servo_twist),
  /// velocity_topic, twist_topic, twist_frame_id, stale_after_s,
  /// dls_max_damping, dls_singular_threshold. The flange → probe transforms
  /// are the session's (probe and sensor geometry), set by the caller.
  static Ros2RobotParams from_yaml(const io::YamlSection& s, const std::filesystem::path& base_dir);
};

class Ros2Robot final : public hw::ProbeRobot {
public:
  Ros2Robot(const Participant& participant, Ros2RobotParams p);
  ~Ros2Robot() override;
  Ros2Robot(const Ros2Robot&) = delete;
  Ros2Robot& operator=(const Ros2Robot&) = delete;
  Ros2Robot(Ros2Robot&&) = delete;
  Ros2Robot& operator=(Ros2Robot&&) = delete;

  /// Loads the URDF, checks that `joints` has one name per chain joint,
  /// creates the subscriber and the command publisher. Throws naming the key.
  void configure() override;
  void activate() override { active_ = true; }
  void deactivate() override;
  /// The command publisher's counters and timings.
  void writer_stats(std::vector<hw::WriterStats>& out) const override;

  [[nodiscard]] hw::Status read(double now_s, hw::RobotState& out) noexcept override;
  [[nodiscard]] hw::Status write(double now_s, const hw::Vector6& v_cp) noexcept override;

  [[nodiscard]] const DeviceError& error() const noexcept { return error_; }
  [[nodiscard]] const kinematics::JointVelocityResult& last_resolution() const noexcept { return last_; }
  /// Commands the publisher could not queue (its ring full).
  [[nodiscard]] std::uint64_t commands_dropped() const noexcept;

private:
  hw::Status update_state(double now_s) noexcept;
  void send_zero() noexcept;

  const Participant& participant_;
  Ros2RobotParams p_;
  std::unique_ptr<kinematics::RobotKinematics> kin_;
  std::vector<Name> names_;
  std::unique_ptr<Subscriber<JointStateValue>> sub_;
  std::unique_ptr<Publisher<Float64ArrayValue>> velocity_pub_;
  std::unique_ptr<Publisher<TwistStampedValue>> twist_pub_;
  Name twist_frame_{};
  JointStateValue msg_{};
  ArrivalClock arrival_;
  std::uint64_t decoded_count_ = 0;
  hw::Status state_status_ = hw::Status::no_data;
  hw::RobotState state_{};
  kinematics::JointVector q_, dq_, qdot_;
  kinematics::JointVelocityResult last_{};
  DeviceError error_;
  bool active_ = false;
};

} // namespace palpa::transport::ros2

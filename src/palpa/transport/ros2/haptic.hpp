#pragma once
/// @file
/// hw::HapticDevice backend on ROS 2, as a ROS 2 haptic driver (Force
/// Dimension, Touch) exposes the device: the handler pose b_M_h as
/// geometry_msgs/PoseStamped and the buttons as sensor_msgs/Joy in, the force
/// command as geometry_msgs/WrenchStamped out.
///
/// read(): no_data before the first pose; invalid if the pose is not finite
/// or its quaternion not unit (|‖q‖ − 1| > 1e-3); stale when the newest pose
/// arrived more than `stale_after_s` ago (caller's clock). Buttons: Joy
/// buttons[0], [1]; released until a Joy arrives.
/// write_force(fz): the force along the handler's z axis, saturated at
/// ±max_force_N, expressed in the device base frame with the latest handler
/// orientation (f_b = b_R_h (0, 0, fz)), sent as `force_message`:
///   * wrench_stamped: geometry_msgs/WrenchStamped, frame_id `force_frame_id`
///     (torque zero);
///   * float64_array: std_msgs/Float64MultiArray [fx, fy, fz] (no frame: the
///     device base), what a ros2_control effort controller on the device's
///     x, y, z axes takes (ICube forcedimension_ros2's `fd_controller`,
///     `/fd/fd_controller/commands`).
/// A non-finite fz sends zero and returns invalid. deactivate() sends zero.

#include <cstdint>
#include <memory>
#include <string>

#include "palpa/hw/interfaces.hpp"
#include "palpa/transport/ros2/device_common.hpp"

namespace palpa::transport::ros2 {

enum class HapticForceMessage : std::uint8_t { wrench_stamped, float64_array };

struct Ros2HapticParams {
  std::string pose_topic = "/haptic/pose";
  std::string buttons_topic = "/haptic/buttons";
  std::string force_topic = "/haptic/force_command";
  std::string force_frame_id = "haptic_base"; ///< frame of the force command (the device base)
  HapticForceMessage force_message = HapticForceMessage::wrench_stamped;
  QosProfile qos = QosProfile::sensor_data; ///< of the pose
  double max_force_N = 8.5;                 ///< (0, 50] N, saturation of the command
  double stale_after_s = 0.1;               ///< (0, 10] s

  void validate() const;
  /// Keys: pose_topic, buttons_topic, force_topic, force_frame_id,
  /// force_message (wrench_stamped | float64_array), qos, max_force_N, stale_after_s.
  static Ros2HapticParams from_yaml(const io::YamlSection& s);
};

class Ros2Haptic final : public hw::HapticDevice {
public:
  Ros2Haptic(const Participant& participant, Ros2HapticParams p);
  ~Ros2Haptic() override;
  Ros2Haptic(const Ros2Haptic&) = delete;
  Ros2Haptic& operator=(const Ros2Haptic&) = delete;
  Ros2Haptic(Ros2Haptic&&) = delete;
  Ros2Haptic& operator=(Ros2Haptic&&) = delete;

  void configure() override;
  void activate() override { active_ = true; }
  void deactivate() override;
  /// The force publisher's counters and timings.
  void writer_stats(std::vector<hw::WriterStats>& out) const override;
  [[nodiscard]] hw::Status read(double now_s, hw::HapticState& out) noexcept override;
  [[nodiscard]] hw::Status write_force(double now_s, double fz_N) noexcept override;

  [[nodiscard]] std::uint64_t commands_dropped() const noexcept {
    return force_pub_ ? force_pub_->dropped() : (array_pub_ ? array_pub_->dropped() : 0U);
  }

private:
  void send(double fz_N) noexcept;

  const Participant& participant_;
  Ros2HapticParams p_;
  Name force_frame_{};
  std::unique_ptr<Subscriber<PoseStampedValue>> pose_sub_;
  std::unique_ptr<Subscriber<JoyValue>> joy_sub_;
  std::unique_ptr<Publisher<WrenchStampedValue>> force_pub_; ///< force_message wrench_stamped
  std::unique_ptr<Publisher<Float64ArrayValue>> array_pub_;  ///< force_message float64_array
  PoseStampedValue pose_{};
  JoyValue joy_{};
  ArrivalClock arrival_;
  Eigen::Matrix3d b_R_h_ = Eigen::Matrix3d::Identity();
  bool active_ = false;
};

} // namespace palpa::transport::ros2

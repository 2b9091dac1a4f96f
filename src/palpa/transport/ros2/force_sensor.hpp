#pragma once
/// @file
/// hw::ForceSensor backend on ROS 2: the latest geometry_msgs/WrenchStamped
/// of a F/T sensor driver's topic (e.g. /ft_sensor/wrench), in the frame the
/// driver names in the header.
///
/// read(): no_data before the first sample; fault (and the error, once)
/// when the header's frame_id is not the configured one; invalid on NaN/Inf;
/// stale when the newest sample arrived more than `stale_after_s` ago (on the
/// caller's clock, device_common.hpp); ok otherwise. `out.t_s` is the
/// arrival time on the caller's clock.

#include <memory>
#include <string>

#include "palpa/hw/interfaces.hpp"
#include "palpa/transport/ros2/device_common.hpp"

namespace palpa::transport::ros2 {

struct Ros2ForceSensorParams {
  std::string topic = "/ft_sensor/wrench"; ///< ROS name of the WrenchStamped topic
  std::string frame_id;                    ///< header.frame_id expected; empty: any
  QosProfile qos = QosProfile::sensor_data;
  double stale_after_s = 0.005; ///< (0, 10] s: older is Status::stale (sensor at ≥ 1 kHz: 5 periods)

  void validate() const;
  /// Keys: topic, frame_id, qos (sensor_data|reliable), stale_after_s.
  static Ros2ForceSensorParams from_yaml(const io::YamlSection& s);
};

class Ros2ForceSensor final : public hw::ForceSensor {
public:
  Ros2ForceSensor(const Participant& participant, Ros2ForceSensorParams p);

  void configure() override;
  void activate() override { active_ = true; }
  void deactivate() override { active_ = false; }
  [[nodiscard]] hw::Status read(double now_s, hw::Wrench& out) noexcept override;

  /// The last error condition (frame mismatch), empty if none. Not for the 1 kHz loop's logic.
  [[nodiscard]] const DeviceError& error() const noexcept { return error_; }
  [[nodiscard]] const Ros2ForceSensorParams& params() const noexcept { return p_; }

private:
  const Participant& participant_;
  Ros2ForceSensorParams p_;
  Name frame_{};
  std::unique_ptr<Subscriber<WrenchStampedValue>> sub_;
  WrenchStampedValue latest_{};
  ArrivalClock arrival_;
  DeviceError error_;
  bool active_ = false;
};

} // namespace palpa::transport::ros2

#pragma once
/// @file
/// Shared pieces of the ros2 device backends: arrival tracking on the
/// caller's clock, a named error kept once, and the Params key helpers.
///
/// Arrival: DDS delivers on Cyclone's thread and the header stamp is the
/// sender's wall clock (another machine's, perhaps), so staleness is judged
/// on the caller's own clock: the first read() that sees a new sample (the
/// subscriber's sample count moved) stamps it with that read's `now_s`. The
/// resolution is the caller's read period (1 ms at 1 kHz).

#include <array>
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>

#include "palpa/transport/ros2/pubsub.hpp"

namespace palpa::io {
class YamlSection;
}

namespace palpa::transport::ros2 {

class ArrivalClock {
public:
  /// Real-time safe. Call with the subscriber's sample count at each read.
  void observe(std::uint64_t count, double now_s) noexcept {
    if (count != count_) {
      count_ = count;
      arrived_s_ = now_s;
    }
  }
  [[nodiscard]] double arrived_s() const noexcept { return arrived_s_; }
  [[nodiscard]] double age_s(double now_s) const noexcept { return now_s - arrived_s_; }
  [[nodiscard]] std::uint64_t count() const noexcept { return count_; }

private:
  std::uint64_t count_ = 0;
  double arrived_s_ = 0.0;
};

/// One error message, formatted once when the condition starts (real-time
/// safe: vsnprintf into a fixed buffer, no allocation); `count` counts every
/// occurrence.
class DeviceError {
public:
  /// Keeps the message if none is kept yet; true the first time.
  bool raise(const char* fmt, ...) noexcept __attribute__((format(printf, 2, 3)));
  /// Forgets the message (the condition is over).
  void clear() noexcept { active_ = false; }
  [[nodiscard]] bool active() const noexcept { return active_; }
  [[nodiscard]] std::string_view message() const noexcept { return {text_.data()}; }
  [[nodiscard]] std::uint64_t count() const noexcept { return count_; }

private:
  std::array<char, 256> text_{};
  bool active_ = false;
  std::uint64_t count_ = 0;
};

/// Reads "sensor_data" | "reliable" into `out`.
void read_qos(const io::YamlSection& s, const char* key, QosProfile& out);
/// Throws std::invalid_argument "<prefix>.<key> = '<value>': expected ..." unless a valid ROS 2 topic name.
void check_topic(std::string_view prefix, std::string_view key, const std::string& topic);

} // namespace palpa::transport::ros2

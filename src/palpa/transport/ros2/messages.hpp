#pragma once
/// @file
/// palpa's side of the ROS 2 messages it exchanges: plain, fixed-size values
/// (trivially copyable, so they travel through lock-free buffers and rings
/// without allocating) and, per value, `Wire<Value>`: the generated Cyclone
/// C type (ros2_msgs.idl), its topic descriptor, and the conversion between
/// the two. Encoding only copies; pointers into the value (strings,
/// sequences) are lent to the C sample for the duration of one dds_write.

#include <array>
#include <cstdint>
#include <string_view>

#include "ros2_msgs.h"

namespace palpa::transport::ros2 {

/// builtin_interfaces/Time.
struct Stamp {
  std::int32_t sec = 0;
  std::uint32_t nanosec = 0;
};
/// The wall clock (ROS time) now. Real-time safe (vDSO clock read).
[[nodiscard]] Stamp stamp_now() noexcept;
[[nodiscard]] inline double to_seconds(const Stamp& s) noexcept {
  return static_cast<double>(s.sec) + 1e-9 * static_cast<double>(s.nanosec);
}

/// A bounded, NUL-terminated name (frame ids, joint names, mode words).
inline constexpr std::size_t kNameCapacity = 64;
using Name = std::array<char, kNameCapacity>;
/// Configure time: throws std::invalid_argument naming `what` if longer than kNameCapacity − 1.
[[nodiscard]] Name make_name(std::string_view text, std::string_view what);
/// Copies a received string, truncated to kNameCapacity − 1. Real-time safe.
void copy_name(const char* text, Name& out) noexcept;
[[nodiscard]] inline std::string_view view(const Name& n) noexcept {
  return {n.data()};
}

/// Joints a JointState or Float64MultiArray value carries at most.
inline constexpr int kMaxJoints = 8;

/// geometry_msgs/WrenchStamped: (fx, fy, fz, tx, ty, tz), N and N·m.
struct WrenchStampedValue {
  Stamp stamp;
  Name frame_id{};
  std::array<double, 6> w{};
};
/// geometry_msgs/PoseStamped: position m, orientation quaternion (x, y, z, w).
struct PoseStampedValue {
  Stamp stamp;
  Name frame_id{};
  std::array<double, 3> p{};
  std::array<double, 4> q{0.0, 0.0, 0.0, 1.0};
};
/// geometry_msgs/TwistStamped: (vx, vy, vz, wx, wy, wz), m/s and rad/s.
struct TwistStampedValue {
  Stamp stamp;
  Name frame_id{};
  std::array<double, 6> v{};
};
/// std_msgs/Float64MultiArray with an empty layout (what ros2_control's
/// forward_command_controller reads: data only).
struct Float64ArrayValue {
  int n = 0;
  std::array<double, kMaxJoints> data{};
};
/// std_msgs/String.
struct StringValue {
  Name data{};
};
/// sensor_msgs/JointState, as received: names, positions, velocities (up to
/// kMaxJoints), and the message's own array lengths (to report bad ones).
struct JointStateValue {
  Stamp stamp;
  int n = 0; ///< joints kept: min(n_names, kMaxJoints)
  std::uint32_t n_names = 0, n_positions = 0, n_velocities = 0;
  bool has_velocity = false;
  std::array<Name, kMaxJoints> name{};
  std::array<double, kMaxJoints> position{};
  std::array<double, kMaxJoints> velocity{};
};
/// sensor_msgs/Joy: the first kMaxButtons buttons (pressed = non-zero).
struct JoyValue {
  static constexpr int kMaxButtons = 4;
  Stamp stamp;
  int n_buttons = 0;
  std::array<bool, kMaxButtons> button{};
};

/// Per value: `Msg` (the generated C type), descriptor(), and
/// encode(const Value&, Msg&) / decode(const Msg&, Value&), both noexcept
/// and allocation-free (messages.cpp).
template <class Value>
struct Wire;

template <class M, const dds_topic_descriptor_t* Descriptor>
struct WireBase {
  using Msg = M;
  static const dds_topic_descriptor_t* descriptor() noexcept { return Descriptor; }
};
template <>
struct Wire<WrenchStampedValue>
    : WireBase<geometry_msgs_msg_dds__WrenchStamped_, &geometry_msgs_msg_dds__WrenchStamped__desc> {
  static void encode(const WrenchStampedValue& v, Msg& m) noexcept;
  static void decode(const Msg& m, WrenchStampedValue& v) noexcept;
};
template <>
struct Wire<PoseStampedValue>
    : WireBase<geometry_msgs_msg_dds__PoseStamped_, &geometry_msgs_msg_dds__PoseStamped__desc> {
  static void encode(const PoseStampedValue& v, Msg& m) noexcept;
  static void decode(const Msg& m, PoseStampedValue& v) noexcept;
};
template <>
struct Wire<TwistStampedValue>
    : WireBase<geometry_msgs_msg_dds__TwistStamped_, &geometry_msgs_msg_dds__TwistStamped__desc> {
  static void encode(const TwistStampedValue& v, Msg& m) noexcept;
  static void decode(const Msg& m, TwistStampedValue& v) noexcept;
};
template <>
struct Wire<Float64ArrayValue>
    : WireBase<std_msgs_msg_dds__Float64MultiArray_, &std_msgs_msg_dds__Float64MultiArray__desc> {
  static void encode(const Float64ArrayValue& v, Msg& m) noexcept;
  static void decode(const Msg& m, Float64ArrayValue& v) noexcept;
};
template <>
struct Wire<StringValue> : WireBase<std_msgs_msg_dds__String_, &std_msgs_msg_dds__String__desc> {
  static void encode(const StringValue& v, Msg& m) noexcept;
  static void decode(const Msg& m, StringValue& v) noexcept;
};
template <>
struct Wire<JointStateValue>
    : WireBase<sensor_msgs_msg_dds__JointState_, &sensor_msgs_msg_dds__JointState__desc> {
  static void encode(const JointStateValue& v, Msg& m) noexcept;
  static void decode(const Msg& m, JointStateValue& v) noexcept;
};
template <>
struct Wire<JoyValue> : WireBase<sensor_msgs_msg_dds__Joy_, &sensor_msgs_msg_dds__Joy__desc> {
  static void encode(const JoyValue& v, Msg& m) noexcept;
  static void decode(const Msg& m, JoyValue& v) noexcept;
};

} // namespace palpa::transport::ros2

#include "palpa/transport/ros2/messages.hpp"

#include <algorithm>
#include <chrono>
#include <cstring>
#include <stdexcept>
#include <string>

namespace palpa::transport::ros2 {
namespace {

// The C sample borrows our storage; Cyclone only reads it in dds_write.
char* lend(const Name& n) noexcept {
  return const_cast<char*>(n.data());
} // NOLINT(cppcoreguidelines-pro-type-const-cast)

void encode_header(const Stamp& s, const Name& frame, std_msgs_msg_dds__Header_& h) noexcept {
  h.stamp.sec = s.sec;
  h.stamp.nanosec = s.nanosec;
  h.frame_id = lend(frame);
}
void decode_header(const std_msgs_msg_dds__Header_& h, Stamp& s, Name* frame) noexcept {
  s.sec = h.stamp.sec;
  s.nanosec = h.stamp.nanosec;
  if (frame != nullptr) {
    copy_name(h.frame_id, *frame);
  }
}
void encode_vec3(const double* v, geometry_msgs_msg_dds__Vector3_& out) noexcept {
  out.x = v[0];
  out.y = v[1];
  out.z = v[2];
}
void decode_vec3(const geometry_msgs_msg_dds__Vector3_& in, double* v) noexcept {
  v[0] = in.x;
  v[1] = in.y;
  v[2] = in.z;
}
template <class Seq, class T>
void lend_sequence(Seq& seq, const T* data, std::uint32_t n) noexcept {
  seq._maximum = n;
  seq._length = n;
  seq._buffer = const_cast<T*>(data); // NOLINT(cppcoreguidelines-pro-type-const-cast)
  seq._release = false;
}

} // namespace

Stamp stamp_now() noexcept {
  const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                      std::chrono::system_clock::now().time_since_epoch())
                      .count();
  constexpr std::int64_t kNs = 1'000'000'000;
  return {static_cast<std::int32_t>(ns / kNs), static_cast<std::uint32_t>(ns % kNs)};
}

Name make_name(std::string_view text, std::string_view what) {
  if (text.size() >= kNameCapacity) {
    throw std::invalid_argument(std::string(what) + " = '" + std::string(text) + "': expected at most " +
                                std::to_string(kNameCapacity - 1) + " characters");
  }
  Name n{};
  std::copy(text.begin(), text.end(), n.begin());
  return n;
}

void copy_name(const char* text, Name& out) noexcept {
  out.fill('\0');
  if (text != nullptr) {
    const std::size_t len = strnlen(text, kNameCapacity - 1);
    std::memcpy(out.data(), text, len);
  }
}

void Wire<WrenchStampedValue>::encode(const WrenchStampedValue& v, Msg& m) noexcept {
  encode_header(v.stamp, v.frame_id, m.header);
  encode_vec3(&v.w[0], m.wrench.force);
  encode_vec3(&v.w[3], m.wrench.torque);
}
void Wire<WrenchStampedValue>::decode(const Msg& m, WrenchStampedValue& v) noexcept {
  decode_header(m.header, v.stamp, &v.frame_id);
  decode_vec3(m.wrench.force, &v.w[0]);
  decode_vec3(m.wrench.torque, &v.w[3]);
}

void Wire<PoseStampedValue>::encode(const PoseStampedValue& v, Msg& m) noexcept {
  encode_header(v.stamp, v.frame_id, m.header);
  m.pose.position.x = v.p[0];
  m.pose.position.y = v.p[1];
  m.pose.position.z = v.p[2];
  m.pose.orientation.x = v.q[0];
  m.pose.orientation.y = v.q[1];
  m.pose.orientation.z = v.q[2];
  m.pose.orientation.w = v.q[3];
}
void Wire<PoseStampedValue>::decode(const Msg& m, PoseStampedValue& v) noexcept {
  decode_header(m.header, v.stamp, &v.frame_id);
  v.p = {m.pose.position.x, m.pose.position.y, m.pose.position.z};
  v.q = {m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w};
}

void Wire<TwistStampedValue>::encode(const TwistStampedValue& v, Msg& m) noexcept {
  encode_header(v.stamp, v.frame_id, m.header);
  encode_vec3(&v.v[0], m.twist.linear);
  encode_vec3(&v.v[3], m.twist.angular);
}
void Wire<TwistStampedValue>::decode(const Msg& m, TwistStampedValue& v) noexcept {
  decode_header(m.header, v.stamp, &v.frame_id);
  decode_vec3(m.twist.linear, &v.v[0]);
  decode_vec3(m.twist.angular, &v.v[3]);
}

void Wire<Float64ArrayValue>::encode(const Float64ArrayValue& v, Msg& m) noexcept {
  m.layout.dim._maximum = 0;
  m.layout.dim._length = 0;
  m.layout.dim._buffer = nullptr;
  m.layout.dim._release = false;
  m.layout.data_offset = 0;
  lend_sequence(m.data, v.data.data(), static_cast<std::uint32_t>(std::clamp(v.n, 0, kMaxJoints)));
}
void Wire<Float64ArrayValue>::decode(const Msg& m, Float64ArrayValue& v) noexcept {
  v.n = static_cast<int>(std::min<std::uint32_t>(m.data._length, kMaxJoints));
  std::copy_n(m.data._buffer, v.n, v.data.begin());
}

void Wire<StringValue>::encode(const StringValue& v, Msg& m) noexcept {
  m.data = lend(v.data);
}
void Wire<StringValue>::decode(const Msg& m, StringValue& v) noexcept {
  copy_name(m.data, v.data);
}

void Wire<JointStateValue>::encode(const JointStateValue& v, Msg& m) noexcept {
  static const Name empty{};
  encode_header(v.stamp, empty, m.header);
  // The names are lent as an array of pointers into the value; the pointer
  // array lives in thread-local storage of the writing thread.
  thread_local std::array<char*, kMaxJoints> names{};
  const auto n = static_cast<std::uint32_t>(std::clamp(v.n, 0, kMaxJoints));
  for (std::uint32_t i = 0; i < n; ++i) {
    names[i] = lend(v.name[i]);
  }
  lend_sequence(m.name, names.data(), n);
  lend_sequence(m.position, v.position.data(), n);
  lend_sequence(m.velocity, v.velocity.data(), v.has_velocity ? n : 0U);
  lend_sequence(m.effort, static_cast<const double*>(nullptr), 0U);
}
void Wire<JointStateValue>::decode(const Msg& m, JointStateValue& v) noexcept {
  decode_header(m.header, v.stamp, nullptr);
  const std::uint32_t n = m.name._length;
  v.n_names = n;
  v.n_positions = m.position._length;
  v.n_velocities = m.velocity._length;
  v.n = static_cast<int>(std::min<std::uint32_t>(n, kMaxJoints));
  v.has_velocity = m.velocity._length == n && n > 0;
  for (int i = 0; i < v.n; ++i) {
    copy_name(m.name._buffer[i], v.name[static_cast<std::size_t>(i)]);
    const auto k = static_cast<std::uint32_t>(i);
    v.position[static_cast<std::size_t>(i)] = k < m.position._length ? m.position._buffer[k] : 0.0;
    v.velocity[static_cast<std::size_t>(i)] = v.has_velocity ? m.velocity._buffer[k] : 0.0;
  }
}

void Wire<JoyValue>::encode(const JoyValue& v, Msg& m) noexcept {
  static const Name empty{};
  encode_header(v.stamp, empty, m.header);
  thread_local std::array<std::int32_t, JoyValue::kMaxButtons> buttons{};
  const auto n = static_cast<std::uint32_t>(std::clamp(v.n_buttons, 0, JoyValue::kMaxButtons));
  for (std::uint32_t i = 0; i < n; ++i) {
    buttons[i] = v.button[i] ? 1 : 0;
  }
  lend_sequence(m.axes, static_cast<const float*>(nullptr), 0U);
  lend_sequence(m.buttons, buttons.data(), n);
}
void Wire<JoyValue>::decode(const Msg& m, JoyValue& v) noexcept {
  decode_header(m.header, v.stamp, nullptr);
  v.n_buttons = static_cast<int>(std::min<std::uint32_t>(m.buttons._length, JoyValue::kMaxButtons));
  v.button.fill(false);
  for (int i = 0; i < v.n_buttons; ++i) {
    v.button[static_cast<std::size_t>(i)] = m.buttons._buffer[i] != 0;
  }
}

} // namespace palpa::transport::ros2

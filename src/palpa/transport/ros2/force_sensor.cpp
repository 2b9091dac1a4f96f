#include "palpa/transport/ros2/force_sensor.hpp"

#include <cmath>
#include <cstring>

#include "palpa/io/yaml_section.hpp"
#include "palpa/util/require.hpp"

namespace palpa::transport::ros2 {

void Ros2ForceSensorParams::validate() const {
  check_topic("force_sensor", "topic", topic);
  (void)make_name(frame_id, "force_sensor.frame_id");
  const ParamCheck require("force_sensor");
  require(std::isfinite(stale_after_s) && stale_after_s > 0.0 && stale_after_s <= 10.0, "stale_after_s",
          stale_after_s, "a time in (0, 10] s");
}

Ros2ForceSensorParams Ros2ForceSensorParams::from_yaml(const io::YamlSection& s) {
  Ros2ForceSensorParams p;
  s.text("topic", p.topic);
  s.text("frame_id", p.frame_id);
  read_qos(s, "qos", p.qos);
  s.real("stale_after_s", p.stale_after_s, 0.0, 10.0, true);
  s.validate(p);
  return p;
}

Ros2ForceSensor::Ros2ForceSensor(const Participant& participant, Ros2ForceSensorParams p)
    : participant_(participant), p_(std::move(p)) {}

void Ros2ForceSensor::configure() {
  p_.validate();
  frame_ = make_name(p_.frame_id, "force_sensor.frame_id");
  sub_ = std::make_unique<Subscriber<WrenchStampedValue>>(participant_, p_.topic, p_.qos);
}

hw::Status Ros2ForceSensor::read(double now_s, hw::Wrench& out) noexcept {
  if (!active_ || !sub_) {
    return hw::Status::no_data;
  }
  arrival_.observe(sub_->latest(latest_), now_s);
  if (arrival_.count() == 0) {
    return hw::Status::no_data;
  }
  if (frame_[0] != '\0' && std::strncmp(frame_.data(), latest_.frame_id.data(), kNameCapacity) != 0) {
    error_.raise("ros2 force sensor on '%s': frame_id '%s' where '%s' was expected", p_.topic.c_str(),
                 latest_.frame_id.data(), frame_.data());
    return hw::Status::fault;
  }
  error_.clear();
  out.t_s = arrival_.arrived_s();
  for (int i = 0; i < 6; ++i) {
    out.w(i) = latest_.w[static_cast<std::size_t>(i)];
  }
  if (!out.w.allFinite()) {
    return hw::Status::invalid;
  }
  return arrival_.age_s(now_s) > p_.stale_after_s ? hw::Status::stale : hw::Status::ok;
}

} // namespace palpa::transport::ros2

#include "palpa/transport/ros2/pubsub.hpp"

#include <stdexcept>

#include <fmt/format.h>

namespace palpa::transport::ros2 {

QosPtr make_qos(QosProfile profile) {
  QosPtr q(dds_create_qos());
  if (profile == QosProfile::sensor_data) {
    dds_qset_reliability(q.get(), DDS_RELIABILITY_BEST_EFFORT, 0);
    dds_qset_history(q.get(), DDS_HISTORY_KEEP_LAST, 5);
  } else {
    dds_qset_reliability(q.get(), DDS_RELIABILITY_RELIABLE, DDS_MSECS(100));
    dds_qset_history(q.get(), DDS_HISTORY_KEEP_LAST, 10);
  }
  dds_qset_durability(q.get(), DDS_DURABILITY_VOLATILE);
  const dds_data_representation_id_t xcdr1 = DDS_DATA_REPRESENTATION_XCDR1;
  dds_qset_data_representation(q.get(), 1, &xcdr1);
  return q;
}

dds_entity_t check_entity(dds_entity_t rc, std::string_view what, std::string_view topic) {
  if (rc < 0) {
    throw std::runtime_error(fmt::format("ros2 {} on '{}': {}", what, topic, dds_strretcode(rc)));
  }
  return rc;
}

dds_entity_t create_topic(const Participant& p, std::string_view ros_topic,
                          const dds_topic_descriptor_t* descriptor) {
  const std::string name = dds_topic_name(ros_topic);
  return check_entity(dds_create_topic(p.handle(), descriptor, name.c_str(), nullptr, nullptr), "topic",
                      ros_topic);
}

int publication_matches(dds_entity_t writer) {
  dds_publication_matched_status_t s{};
  return dds_get_publication_matched_status(writer, &s) == DDS_RETCODE_OK ? static_cast<int>(s.current_count)
                                                                          : -1;
}

int subscription_matches(dds_entity_t reader) {
  dds_subscription_matched_status_t s{};
  return dds_get_subscription_matched_status(reader, &s) == DDS_RETCODE_OK ? static_cast<int>(s.current_count)
                                                                           : -1;
}

} // namespace palpa::transport::ros2

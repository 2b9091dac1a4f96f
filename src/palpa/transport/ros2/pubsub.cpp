#include "palpa/transport/ros2/pubsub.hpp"

#include <chrono>
#include <ctime>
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

std::int64_t WriterCounters::now_ns() noexcept {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

std::int64_t WriterCounters::thread_cpu_ns() noexcept {
  timespec ts{};
  if (clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts) != 0) {
    return 0;
  }
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

void WriterCounters::wrote(bool ok, std::int64_t queued_ns, std::int64_t start_ns, std::int64_t end_ns,
                           std::int64_t cpu_ns) noexcept {
  (ok ? written_ : write_errors_).fetch_add(1, std::memory_order_relaxed);
  // This thread alone stores the maxima: a load and a store, no CAS loop.
  const std::int64_t w = end_ns - start_ns;
  if (w > max_write_ns_.load(std::memory_order_relaxed)) {
    max_write_ns_.store(w, std::memory_order_relaxed);
    max_write_cpu_ns_.store(cpu_ns, std::memory_order_relaxed);
  }
  if (w > kSlowWriteNs) {
    slow_.fetch_add(1, std::memory_order_relaxed);
  }
  const std::int64_t q = start_ns - queued_ns;
  if (q > max_queue_ns_.load(std::memory_order_relaxed)) {
    max_queue_ns_.store(q, std::memory_order_relaxed);
  }
}

hw::WriterStats WriterCounters::stats(std::string_view topic, bool realtime) const {
  hw::WriterStats s;
  s.name = fmt::format("ros2 {}", topic);
  s.written = written();
  s.dropped = dropped();
  s.write_errors = write_errors();
  s.max_write_us = max_write_us();
  s.max_queue_us = max_queue_us();
  s.max_write_cpu_us = max_write_cpu_us();
  s.slow_writes = slow_writes();
  s.realtime = realtime;
  return s;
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

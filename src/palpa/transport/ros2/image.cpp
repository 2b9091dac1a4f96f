#include "palpa/transport/ros2/image.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <ctime>
#include <stdexcept>

#include <fmt/format.h>

namespace palpa::transport::ros2 {

namespace {

void set_name(std::string_view text, Name& out) noexcept {
  out.fill('\0');
  std::copy_n(text.begin(), std::min(text.size(), kNameCapacity - 1), out.begin());
}

template <class T>
bool fill_raw(const io::PreScanImage<T>& img, std::string_view encoding, ImageSlot& out) noexcept {
  const std::size_t n = img.data.size() * sizeof(T);
  if (img.lines <= 0 || img.samples <= 0 || n != image_bytes(img.lines, img.samples, sizeof(T)) ||
      out.data.size() < n) {
    return false;
  }
  set_name(encoding, out.encoding);
  out.height = static_cast<std::uint32_t>(img.lines);
  out.width = static_cast<std::uint32_t>(img.samples);
  out.step = static_cast<std::uint32_t>(img.samples) * static_cast<std::uint32_t>(sizeof(T));
  out.is_bigendian = 0; // this host's order (the static_assert below)
  std::memcpy(out.data.data(), img.data.data(), n);
  out.size = n;
  return true;
}

static_assert(std::endian::native == std::endian::little, "sensor_msgs/Image is sent little-endian");

} // namespace

bool fill_image(const io::RfFrame& rf, ImageSlot& out) noexcept {
  return fill_raw(rf, kEncodingRf, out);
}
bool fill_image(const io::FloatMap& map, ImageSlot& out) noexcept {
  return fill_raw(map, kEncodingFloat, out);
}

bool fill_mono8(const io::FloatMap& map, ImageSlot& out) noexcept {
  const std::size_t n = map.data.size();
  if (map.lines <= 0 || map.samples <= 0 || n != image_bytes(map.lines, map.samples, 1) ||
      out.data.size() < n) {
    return false;
  }
  set_name(kEncodingMono8, out.encoding);
  out.height = static_cast<std::uint32_t>(map.lines);
  out.width = static_cast<std::uint32_t>(map.samples);
  out.step = static_cast<std::uint32_t>(map.samples);
  out.is_bigendian = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const float v = map.data[k];
    // NaN fails both comparisons of the clamp: 0.
    const float c = v > 0.0f ? (v < 1.0f ? v : 1.0f) : 0.0f;
    out.data[k] = static_cast<std::uint8_t>(std::lround(255.0f * c));
  }
  out.size = n;
  return true;
}

void encode_image(const ImageSlot& s, sensor_msgs_msg_dds__Image_& m) noexcept {
  // The C sample borrows the slot's storage; Cyclone only reads it in dds_write.
  m.header.stamp.sec = s.stamp.sec;
  m.header.stamp.nanosec = s.stamp.nanosec;
  m.header.frame_id = const_cast<char*>(s.frame_id.data()); // NOLINT(cppcoreguidelines-pro-type-const-cast)
  m.height = s.height;
  m.width = s.width;
  m.encoding = const_cast<char*>(s.encoding.data()); // NOLINT(cppcoreguidelines-pro-type-const-cast)
  m.is_bigendian = s.is_bigendian;
  m.step = s.step;
  m.data._maximum = static_cast<std::uint32_t>(s.size);
  m.data._length = static_cast<std::uint32_t>(s.size);
  m.data._buffer = const_cast<std::uint8_t*>(s.data.data()); // NOLINT(cppcoreguidelines-pro-type-const-cast)
  m.data._release = false;
}

ImagePublisher::ImagePublisher(const Participant& p, std::string_view ros_topic, QosProfile profile,
                               std::size_t max_bytes, std::size_t slots, Prepare prepare)
    : topic_(ros_topic), max_bytes_(max_bytes), prepare_(std::move(prepare)), free_(slots), queued_(slots) {
  if (max_bytes == 0 || max_bytes > std::size_t{UINT32_MAX}) {
    throw std::invalid_argument(
        fmt::format("ros2 image publisher '{}': max_bytes {} (expected 1 .. 2^32 - 1)", topic_, max_bytes));
  }
  slots_.resize(slots);
  for (std::size_t k = 0; k < slots; ++k) {
    slots_[k].data.assign(max_bytes, 0);
    (void)free_.try_push(static_cast<std::uint32_t>(k));
  }
  const dds_entity_t topic = create_topic(p, ros_topic, &sensor_msgs_msg_dds__Image__desc);
  const QosPtr qos = make_qos(profile);
  writer_ = check_entity(dds_create_writer(p.handle(), topic, qos.get(), nullptr), "writer", topic_);
  thread_ = std::thread([this, prio = p.params().realtime_priority] {
    realtime_.store(make_writer_thread_realtime(prio), std::memory_order_relaxed);
    run();
  });
  native_ = thread_.native_handle();
}

ImagePublisher::~ImagePublisher() {
  stop_.store(true, std::memory_order_release);
  kick_.fetch_add(1, std::memory_order_release);
  kick_.notify_one();
  thread_.join();
  dds_delete(writer_);
}

ImageSlot* ImagePublisher::claim() noexcept {
  if (have_claim_) {
    return &slots_[claimed_];
  }
  if (!free_.try_pop(claimed_)) {
    counters_.drop();
    return nullptr;
  }
  have_claim_ = true;
  return &slots_[claimed_];
}

void ImagePublisher::commit() noexcept {
  if (!have_claim_) {
    return;
  }
  have_claim_ = false;
  slots_[claimed_].queued_ns = WriterCounters::now_ns();
  (void)queued_.try_push(claimed_); // cannot fail: at most `slots` indices exist
  kick_.fetch_add(1, std::memory_order_release);
  kick_.notify_one();
}

double ImagePublisher::writer_cpu_s() const {
  clockid_t id{};
  timespec ts{};
  if (pthread_getcpuclockid(native_, &id) != 0 || clock_gettime(id, &ts) != 0) {
    return 0.0;
  }
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

void ImagePublisher::run() noexcept {
  sensor_msgs_msg_dds__Image_ msg{};
  std::uint32_t k = 0;
  while (true) {
    const std::uint32_t seen = kick_.load(std::memory_order_acquire);
    while (queued_.try_pop(k)) {
      ImageSlot& s = slots_[k];
      const std::int64_t cpu = WriterCounters::thread_cpu_ns();
      const std::int64_t start = WriterCounters::now_ns();
      bool ok = true;
      if (prepare_) {
        try {
          ok = prepare_(s);
        } catch (...) {
          ok = false;
        }
      }
      if (ok && s.size <= s.data.size()) {
        encode_image(s, msg);
        ok = dds_write(writer_, &msg) >= 0;
      } else {
        ok = false;
      }
      const std::int64_t end = WriterCounters::now_ns();
      counters_.wrote(ok, s.queued_ns, start, end, WriterCounters::thread_cpu_ns() - cpu);
      (void)free_.try_push(k);
    }
    if (stop_.load(std::memory_order_acquire)) {
      return;
    }
    kick_.wait(seen, std::memory_order_acquire);
  }
}

} // namespace palpa::transport::ros2

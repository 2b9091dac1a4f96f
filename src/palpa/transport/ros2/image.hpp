#pragma once
/// @file
/// sensor_msgs/Image on ROS 2 (ros2_msgs.idl) for palpa's pre-scan images,
/// and ImagePublisher: large images off the producer's thread.
///
/// The mapping (one for every image palpa sends or takes, the same as the
/// OpenIGTLink RF layout of transport/igtl/wire.hpp, so no image is
/// transposed): row r of the Image is scan line r, column c is sample
/// (axial index) c of that line:
///   height = lines, width = samples, step = samples × bytes per pixel,
///   data[r * step + c * bytes] = image.at(r, c) (io::PreScanImage's own
///   order, data[u * samples + v]), little-endian (is_bigendian = 0).
/// Encodings: "16SC1" (RF, int16), "32FC1" (float maps: physical strain,
/// 0.01 = 1 %, compression positive, NaN where there is no estimate),
/// "mono8" (B-mode, 0..1 as 0..255). A viewer shows the image with depth
/// running left to right; the decimated maps' grids (offset, spacing in RF
/// pixels, io::PreScanImage) are not in the message.
///
/// ImagePublisher: `slots` preallocated buffers of `max_bytes` and two
/// util::SpscRing of slot indices (free, queued). The producer claim()s a
/// free slot, fills it and commit()s it: no lock, no allocation, no wait;
/// with every slot in flight claim() returns null and the frame is counted
/// as dropped. The publisher's writer thread runs the optional `prepare`
/// step (e.g. the B-mode from an RF frame: costly work off the producer's
/// thread), lends the slot to dds_write and frees it. One producer thread at
/// a time.

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include <dds/dds.h>
#include <pthread.h>

#include "palpa/io/image.hpp"
#include "palpa/transport/ros2/domain.hpp"
#include "palpa/transport/ros2/messages.hpp"
#include "palpa/transport/ros2/pubsub.hpp"
#include "palpa/util/spsc_ring.hpp"

namespace palpa::transport::ros2 {

inline constexpr std::string_view kEncodingRf = "16SC1";
inline constexpr std::string_view kEncodingFloat = "32FC1";
inline constexpr std::string_view kEncodingMono8 = "mono8";

/// One sensor_msgs/Image: the header fields and `size` bytes of `data`.
struct ImageSlot {
  Stamp stamp;
  Name frame_id{};
  Name encoding{};
  std::uint32_t height = 0, width = 0, step = 0;
  std::uint8_t is_bigendian = 0;
  std::vector<std::uint8_t> data; ///< capacity: the publisher's max_bytes
  std::size_t size = 0;           ///< bytes used (height × step)
  std::int64_t queued_ns = 0;     ///< commit()'s steady clock (WriterCounters)
};

/// Bytes of a `lines` × `samples` image of `bytes_per_pixel`.
[[nodiscard]] constexpr std::size_t image_bytes(int lines, int samples, int bytes_per_pixel) noexcept {
  return static_cast<std::size_t>(lines) * static_cast<std::size_t>(samples) *
         static_cast<std::size_t>(bytes_per_pixel);
}
/// Fills `out` (header fields and pixels, the mapping above) from an RF frame
/// (16SC1) or a float map (32FC1). False, `out` unchanged, if out.data is too
/// small. Real-time safe.
bool fill_image(const io::RfFrame& rf, ImageSlot& out) noexcept;
bool fill_image(const io::FloatMap& map, ImageSlot& out) noexcept;
/// mono8 from a map in [0, 1] (clamped; NaN is 0). Real-time safe.
bool fill_mono8(const io::FloatMap& map, ImageSlot& out) noexcept;

/// Lends `s` to the C sample for one dds_write (no copy).
void encode_image(const ImageSlot& s, sensor_msgs_msg_dds__Image_& m) noexcept;

class ImagePublisher final {
public:
  /// Writer thread, before the write: may rewrite the slot (header, data,
  /// size); false skips the slot (counted as a prepare failure).
  using Prepare = std::function<bool(ImageSlot&)>;

  /// Allocates `slots` (power of two >= 2) buffers of `max_bytes`, creates the
  /// writer and starts its thread (throws naming the topic).
  ImagePublisher(const Participant& p, std::string_view ros_topic, QosProfile profile, std::size_t max_bytes,
                 std::size_t slots = 4, Prepare prepare = {});
  ~ImagePublisher();
  ImagePublisher(const ImagePublisher&) = delete;
  ImagePublisher& operator=(const ImagePublisher&) = delete;
  ImagePublisher(ImagePublisher&&) = delete;
  ImagePublisher& operator=(ImagePublisher&&) = delete;

  /// Producer. A free slot to fill, or null (counted in dropped()) if all are in flight.
  [[nodiscard]] ImageSlot* claim() noexcept;
  /// Producer. Queues the slot of the last successful claim() for writing.
  void commit() noexcept;

  [[nodiscard]] std::uint64_t written() const noexcept { return counters_.written(); }
  [[nodiscard]] std::uint64_t dropped() const noexcept { return counters_.dropped(); }
  /// dds_write < 0, or `prepare` refused the slot.
  [[nodiscard]] std::uint64_t write_errors() const noexcept { return counters_.write_errors(); }
  /// The writer thread's timings (pubsub.hpp; a write's time includes `prepare`).
  [[nodiscard]] const WriterCounters& counters() const noexcept { return counters_; }
  [[nodiscard]] hw::WriterStats stats() const { return counters_.stats(topic_, writer_realtime()); }
  /// CPU time of the writer thread so far, s (encoding, prepare and Cyclone's serialisation).
  [[nodiscard]] double writer_cpu_s() const;
  [[nodiscard]] int matched() const { return publication_matches(writer_); }
  [[nodiscard]] const std::string& ros_topic() const noexcept { return topic_; }
  [[nodiscard]] std::size_t max_bytes() const noexcept { return max_bytes_; }
  /// The writer thread runs SCHED_FIFO (DomainParams::realtime_priority > 0 and granted).
  [[nodiscard]] bool writer_realtime() const noexcept { return realtime_.load(std::memory_order_relaxed); }

private:
  void run() noexcept;

  std::string topic_;
  std::size_t max_bytes_;
  Prepare prepare_;
  std::vector<ImageSlot> slots_;
  util::SpscRing<std::uint32_t> free_, queued_;
  std::uint32_t claimed_ = 0;
  bool have_claim_ = false; // producer-owned
  dds_entity_t writer_ = 0;
  std::atomic<std::uint32_t> kick_{0};
  std::atomic<bool> stop_{false};
  std::atomic<bool> realtime_{false};
  WriterCounters counters_;
  std::thread thread_;
  pthread_t native_{};
};

} // namespace palpa::transport::ros2

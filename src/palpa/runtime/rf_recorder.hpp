#pragma once
/// @file
/// RF recording on its own thread (`palpa sim --record-rf FILE`): the
/// imaging worker hands over each RF frame with the probe pose, contact
/// force and time stamp; a writer thread appends them to a PLUS sequence
/// file (io::PlusSequenceWriter, `.igs.mha`). The hand-over is a copy into
/// one of `pool_frames` buffers allocated at construction, passed through
/// two SPSC rings (full buffers to the writer, empty ones back): offer()
/// never waits and never allocates; a frame that finds no free buffer (the
/// disk is behind) is dropped and counted (dropped()).
///
/// One producer thread calls offer(); close() (or the destructor) drains,
/// joins and finishes the file, and rethrows a write error as
/// io::MetaImageError naming the file.
///
/// RfRecordingObserver is the recorder as an imaging observer, what
/// `--record-rf` of `palpa sim` and `palpa run` attaches.

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <filesystem>
#include <limits>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "palpa/geometry/se3.hpp"
#include "palpa/io/image.hpp"
#include "palpa/io/plus_sequence.hpp"
#include "palpa/runtime/imaging.hpp"
#include "palpa/util/spsc_ring.hpp"

namespace palpa::runtime {

class RfRecorder final {
public:
  /// Frames are `lines` x `samples` with geometry `g`. `pool_frames` is a power of two >= 2.
  RfRecorder(const std::filesystem::path& file, const io::ProbeGeometry& g, int lines, int samples,
             std::size_t pool_frames = 16);
  RfRecorder(const RfRecorder&) = delete;
  RfRecorder& operator=(const RfRecorder&) = delete;
  RfRecorder(RfRecorder&&) = delete;
  RfRecorder& operator=(RfRecorder&&) = delete;
  ~RfRecorder();

  /// Producer: copies `frame` (its size must match) and `info`; false (counted) when no buffer is free.
  bool offer(const io::RfFrame& frame, const io::SequenceFrameInfo& info) noexcept;
  /// Drains, finishes the file. Idempotent. Throws what the writer threw.
  void close();

  [[nodiscard]] long offered() const noexcept { return offered_.load(std::memory_order_relaxed); }
  [[nodiscard]] long dropped() const noexcept { return dropped_.load(std::memory_order_relaxed); }
  [[nodiscard]] long written() const noexcept { return written_.load(std::memory_order_relaxed); }

private:
  struct Slot {
    io::RfFrame frame;
    io::SequenceFrameInfo info;
  };
  void writer_loop() noexcept;

  io::PlusSequenceWriter writer_;
  std::vector<Slot> slots_;
  util::SpscRing<std::uint32_t> full_;  ///< producer -> writer
  util::SpscRing<std::uint32_t> empty_; ///< writer -> producer
  std::atomic<bool> quit_{false};
  bool closed_ = false;
  std::atomic<long> offered_{0}, dropped_{0}, written_{0};
  std::exception_ptr error_; ///< set by the writer thread, read after join
  std::atomic<bool> failed_{false};
  std::thread thread_;
};

/// Every frame the imaging pipeline takes, with the probe pose br_M_cp and
/// the contact force the control thread hands over with it (taken()), to a
/// PLUS sequence file (ProbeToReference = br_M_cp: the reference is the
/// robot's base) written on the recorder's thread: a frame that finds no
/// free buffer is counted, never waited for.
class RfRecordingObserver final : public ImagingObserver {
public:
  RfRecordingObserver(const std::filesystem::path& file, const io::RfFrame& frame_template);
  /// Control thread, when frame `push_index` is handed to the pipeline. Real-time safe.
  /// A frame the imaging thread sees without it is written with
  /// ProbeToReferenceTransformStatus INVALID and the force unknown (NaN).
  void taken(std::uint64_t push_index, const geometry::Matrix4& br_M_cp, double force_N) noexcept;
  /// Imaging thread.
  void on_frame(const ImagingFrame& f) override;
  /// Drains and finishes the file (throws what the writer threw); one line for the report.
  void close(std::vector<std::string>& notes);
  [[nodiscard]] const RfRecorder& recorder() const noexcept { return recorder_; }

private:
  struct Taken {
    std::uint64_t push_index = ~std::uint64_t{0}; ///< the frame this entry describes (none yet)
    geometry::Matrix4 br_M_cp = geometry::Matrix4::Identity();
    double force_N = std::numeric_limits<double>::quiet_NaN(); ///< unknown
  };
  RfRecorder recorder_;
  std::filesystem::path file_;
  std::array<Taken, 8> ring_{}; // the pipeline holds at most one frame in flight
};

} // namespace palpa::runtime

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

#include <atomic>
#include <cstddef>
#include <exception>
#include <filesystem>
#include <memory>
#include <thread>
#include <vector>

#include "palpa/io/image.hpp"
#include "palpa/io/plus_sequence.hpp"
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

} // namespace palpa::runtime

#include "palpa/runtime/rf_recorder.hpp"

#include <algorithm>
#include <chrono>

namespace palpa::runtime {

RfRecorder::RfRecorder(const std::filesystem::path& file, const io::ProbeGeometry& g, int lines, int samples,
                       std::size_t pool_frames)
    : writer_(file, g, lines, samples), full_(pool_frames), empty_(pool_frames) {
  slots_.reserve(pool_frames);
  for (std::size_t i = 0; i < pool_frames; ++i) {
    slots_.push_back({io::RfFrame(g, lines, samples), {}});
    (void)empty_.try_push(static_cast<std::uint32_t>(i));
  }
  thread_ = std::thread([this] { writer_loop(); });
}

RfRecorder::~RfRecorder() {
  try {
    close();
  } catch (...) { // NOLINT(bugprone-empty-catch): a destructor does not throw; close() reports
  }
}

bool RfRecorder::offer(const io::RfFrame& frame, const io::SequenceFrameInfo& info) noexcept {
  offered_.fetch_add(1, std::memory_order_relaxed);
  const io::RfFrame& shape = slots_.front().frame; // every slot has the recording's size
  std::uint32_t i = 0;
  if (closed_ || failed_.load(std::memory_order_relaxed) || frame.lines != shape.lines ||
      frame.samples != shape.samples || !empty_.try_pop(i)) {
    dropped_.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
  Slot& s = slots_[i];
  std::copy(frame.data.begin(), frame.data.end(), s.frame.data.begin());
  s.frame.timestamp_s = frame.timestamp_s;
  s.frame.frame_id = frame.frame_id;
  s.info = info;
  (void)full_.try_push(i); // never full: pool_frames slots in all
  return true;
}

void RfRecorder::writer_loop() noexcept {
  std::uint32_t i = 0;
  for (;;) {
    const bool quitting = quit_.load(std::memory_order_acquire);
    bool any = false;
    while (full_.try_pop(i)) {
      any = true;
      if (!failed_.load(std::memory_order_relaxed)) {
        try {
          writer_.append(slots_[i].frame, slots_[i].info);
          written_.fetch_add(1, std::memory_order_relaxed);
        } catch (...) {
          error_ = std::current_exception();
          failed_.store(true, std::memory_order_relaxed);
        }
      }
      (void)empty_.try_push(i);
    }
    if (quitting) {
      break;
    }
    if (!any) {
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  }
}

void RfRecorder::close() {
  if (closed_) {
    return;
  }
  closed_ = true;
  quit_.store(true, std::memory_order_release);
  if (thread_.joinable()) {
    thread_.join();
  }
  if (error_) {
    std::rethrow_exception(error_);
  }
  writer_.close();
}

} // namespace palpa::runtime

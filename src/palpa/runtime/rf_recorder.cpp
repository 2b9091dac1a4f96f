#include "palpa/runtime/rf_recorder.hpp"

#include <algorithm>
#include <chrono>

#include <fmt/format.h>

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

RfRecordingObserver::RfRecordingObserver(const std::filesystem::path& file, const io::RfFrame& frame_template)
    : recorder_(file, frame_template.geometry, frame_template.lines, frame_template.samples), file_(file) {}

void RfRecordingObserver::taken(std::uint64_t push_index, const geometry::Matrix4& br_M_cp,
                                double force_N) noexcept {
  Taken& t = ring_[push_index % ring_.size()];
  t.push_index = push_index;
  t.br_M_cp = br_M_cp;
  t.force_N = force_N;
}

void RfRecordingObserver::on_frame(const ImagingFrame& f) {
  const Taken& slot = ring_[f.push_index % ring_.size()];
  const Taken t = slot.push_index == f.push_index ? slot : Taken{}; // no pose or force for this frame
  io::SequenceFrameInfo fi;
  fi.frame_number = f.rf.frame_id;
  fi.timestamp_s = f.rf.timestamp_s;
  fi.transform_ok = slot.push_index == f.push_index;
  fi.contact_force_N = t.force_N;
  std::array<double, 16> m{};
  for (std::size_t e = 0; e < m.size(); ++e) {
    m[e] = t.br_M_cp(static_cast<Eigen::Index>(e / 4), static_cast<Eigen::Index>(e % 4));
  }
  fi.probe_to_reference = io::plus_transform_from_m(m);
  (void)recorder_.offer(f.rf, fi); // counted when no buffer is free
}

void RfRecordingObserver::close(std::vector<std::string>& notes) {
  recorder_.close();
  notes.push_back(fmt::format("RF recording {}: {} frames written, {} dropped (no free buffer)",
                              file_.string(), recorder_.written(), recorder_.dropped()));
}

} // namespace palpa::runtime

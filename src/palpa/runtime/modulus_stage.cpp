#include "palpa/runtime/modulus_stage.hpp"

#include <time.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <utility>

namespace palpa::runtime {

namespace {

constexpr std::size_t kStampRing = 64; ///< frames whose stamps are kept (> band pairing's history)

/// The reconstruction's parameters with the indenter of the imaging probe.
mechanics::ModulusParams indenter_of(const ModulusSetup& s, const io::RfFrame& frame) {
  s.validate();
  if (!frame.geometry.convex) {
    throw std::invalid_argument("modulus: the live modulus stage needs a convex probe (the indenter model)");
  }
  mechanics::ModulusParams p = s.params;
  p.probe.radius_m = frame.geometry.transducer_radius_m;
  p.probe.half_aperture_rad = 0.5 * (frame.lines - 1) * frame.geometry.scan_line_pitch;
  return p;
}

/// Maps the persistence ring holds: those of average_s at rate_hz, and one
/// (the newest) more; none without averaging.
std::size_t history_size(const ModulusSetup& s) {
  return s.average_s > 0.0 ? static_cast<std::size_t>(std::ceil(s.average_s * s.rate_hz)) + 1 : 0;
}

PublishedModulus empty_slot(const io::FloatMap& modulus_tpl) {
  PublishedModulus m;
  m.modulus = modulus_tpl;
  return m;
}

} // namespace

ModulusStage::ModulusStage(const ModulusSetup& setup, const io::RfFrame& frame_template,
                           const io::FloatMap& strain_template, const ForceHistory& forces, bool realtime,
                           FrameClock clock)
    : setup_(setup), params_(indenter_of(setup, frame_template)), forces_(forces), realtime_(realtime),
      clock_(clock), ws_(params_, {frame_template.geometry, frame_template.lines}, strain_template),
      frame_stamps_(kStampRing, std::numeric_limits<double>::quiet_NaN()), strain_in_(strain_template),
      history_(history_size(setup), ws_.modulus.data),
      history_t_(history_.size(), std::numeric_limits<double>::quiet_NaN()),
      counts_(ws_.modulus.data.size(), 0), buffer_(empty_slot(ws_.modulus)), stage_([this] { run(); }) {}

double ModulusStage::mean_ms_per_map() const noexcept {
  const int n = published_ + failed_;
  return n > 0 ? ms_sum_ / n : std::numeric_limits<double>::quiet_NaN();
}

double ModulusStage::mean_cpu_ms_per_map() const noexcept {
  const int n = published_ + failed_;
  return n > 0 ? cpu_ms_sum_ / n : std::numeric_limits<double>::quiet_NaN();
}

namespace {
/// CPU time of the calling thread, ms (CLOCK_THREAD_CPUTIME_ID; 0 if unavailable).
double thread_cpu_ms() noexcept {
  timespec ts{};
  return clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts) == 0
             ? 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec)
             : 0.0;
}
} // namespace

void ModulusStage::run() {
  const double cpu0 = thread_cpu_ms();
  const auto t0 = std::chrono::steady_clock::now();
  status_ =
      mechanics::reconstruct(params_, ws_, strain_in_, job_.force_pre_N, job_.force_increment_N, job_start_);
  if (status_ == mechanics::ModulusStatus::ok) {
    PublishedModulus& slot = buffer_.write_buffer(); // published by the owner in collect()
    job_averaged_ = average_into(slot.modulus.data);
  }
  job_ms_ = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  job_cpu_ms_ = thread_cpu_ms() - cpu0;
}

int ModulusStage::average_into(std::vector<float>& out) {
  const double t = job_.timestamp_s;
  const std::size_t n = history_.size();
  if (n > 0 && !(t >= history_t_[(history_next_ + n - 1) % n])) {
    std::fill(history_t_.begin(), history_t_.end(),
              std::numeric_limits<double>::quiet_NaN()); // time went back
  }
  if (n == 0) {
    out = ws_.modulus.data; // same size: no allocation
    return 1;
  }
  history_[history_next_] = ws_.modulus.data; // same size: no allocation
  history_t_[history_next_] = t;
  history_next_ = (history_next_ + 1) % n;
  std::fill(out.begin(), out.end(), 0.0F);
  counts_.assign(out.size(), 0); // sized at construction: no allocation
  int maps = 0;
  for (std::size_t m = 0; m < n; ++m) {
    if (!(t - history_t_[m] <= setup_.average_s + 1e-9)) { // NaN (empty) or older
      continue;
    }
    ++maps;
    const std::vector<float>& e = history_[m];
    for (std::size_t i = 0; i < out.size(); ++i) {
      if (std::isfinite(e[i])) {
        out[i] += e[i];
        ++counts_[i];
      }
    }
  }
  for (std::size_t i = 0; i < out.size(); ++i) {
    out[i] =
        counts_[i] > 0 ? out[i] / static_cast<float>(counts_[i]) : std::numeric_limits<float>::quiet_NaN();
  }
  return maps;
}

void ModulusStage::collect() {
  in_flight_ = false;
  stage_.wait(); // rethrows what the reconstruction threw
  ms_sum_ += job_ms_;
  cpu_ms_sum_ += job_cpu_ms_;
  if (status_ != mechanics::ModulusStatus::ok) {
    ++failed_;
    return;
  }
  PublishedModulus& slot = buffer_.write_buffer();
  slot.timestamp_s = job_.timestamp_s;
  slot.taken_s = job_.taken_s;
  slot.pre_timestamp_s = job_.pre_timestamp_s;
  slot.force_pre_N = job_.force_pre_N;
  slot.force_increment_N = job_.force_increment_N;
  slot.frame_id = job_.frame_id;
  slot.post_push = job_.post_push;
  slot.pre_push = job_.pre_push;
  slot.warm = ws_.warm_started; // the stage thread is idle (waited for above)
  slot.maps_averaged = job_averaged_;
  slot.modulus.timestamp_s = job_.timestamp_s;
  slot.modulus.frame_id = job_.frame_id;
  slot.valid = true;
  buffer_.publish();
  if (published_ == 0) {
    first_published_s_ = slot.timestamp_s;
  }
  last_published_s_ = slot.timestamp_s;
  ++published_;
  warm_maps_ += slot.warm ? 1 : 0;
  averaged_sum_ += slot.maps_averaged;
  if (on_published_) {
    on_published_(slot); // the slot is only read from now on (by the control thread too)
  }
}

void ModulusStage::on_frame(const ImagingFrame& f) {
  const double t = f.rf.timestamp_s; // the pairing's and the map's time (the elastogram's)
  frame_stamps_[f.push_index % kStampRing] = t;
  if (clock_ == FrameClock::taken) {
    // The scanner's clock on the force history's (file comment): the least
    // delay from a frame's stamp to its taking, creeping up by
    // kOffsetCreep per second of frames so that it follows a drift of the
    // two clocks or a longer transport.
    // Relative to the first frame's stamp: a scanner on unix time (1.7e9 s)
    // would otherwise round each mapped time to 0.24 µs.
    if (!std::isfinite(offset_s_)) {
      epoch_s_ = t;
    }
    const double rel = t - epoch_s_;
    const double d = f.taken_s - rel;
    offset_s_ = std::isfinite(offset_s_) ? std::min(offset_s_ + kOffsetCreep * (rel - offset_at_s_), d) : d;
    offset_at_s_ = rel;
  }
  const double period = 1.0 / setup_.rate_hz;
  constexpr double kEps = 1e-9;
  if (in_flight_ && (realtime_ ? !stage_.busy() : t + kEps >= job_.timestamp_s + period)) {
    collect();
  }
  if (!f.published || t + kEps < last_taken_s_ + period) {
    return;
  }
  if (in_flight_) {
    ++dropped_busy_; // paced: the stage is still busy with the last pair
    return;
  }
  const bool held = f.push_index - f.pre_push < kStampRing;
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  const double t_pre = held ? frame_stamps_[f.pre_push % kStampRing] : kNaN;
  // The forces at the two frames' stamps, mapped by one and the same offset
  // (taken): ΔF spans exactly the frames' own interval. taken's window is
  // [t − 2w, t], ending at the mapped instant: the samples after it may not
  // exist yet when the imaging thread sees the frame (a symmetric window
  // found none on an idle machine).
  const bool mapped = clock_ == FrameClock::taken;
  const double shift = mapped ? offset_s_ - setup_.force_window_s : 0.0;
  const double origin = mapped ? epoch_s_ : 0.0;
  const double f_pre = forces_.mean((t_pre - origin) + shift, setup_.force_window_s);
  const double f_post = forces_.mean((t - origin) + shift, setup_.force_window_s);
  if (!(std::isfinite(f_pre) && std::isfinite(f_post)) ||
      !(std::abs(f_post - f_pre) >= setup_.min_force_increment_N)) {
    ++skipped_force_;
    return;
  }
  strain_in_.data = f.strain.data; // same size: no allocation
  job_.timestamp_s = t;
  job_.taken_s = f.taken_s;
  job_.pre_timestamp_s = t_pre;
  job_.force_pre_N = f_pre;
  job_.force_increment_N = f_post - f_pre;
  job_.frame_id = f.rf.frame_id;
  job_.post_push = f.push_index;
  job_.pre_push = f.pre_push;
  last_taken_s_ = t;
  // Warm from the last map but every cold_start_every-th (the workspace
  // starts cold by itself when it has no map: the first, after a failure).
  job_start_ = setup_.warm_start && taken_ % setup_.cold_start_every != 0 ? mechanics::ModulusStart::warm
                                                                          : mechanics::ModulusStart::cold;
  ++taken_;
  in_flight_ = true;
  stage_.submit();
}

void ModulusStage::finish() {
  if (in_flight_) {
    collect();
  }
}

const PublishedModulus* ModulusStage::latest() noexcept {
  if (buffer_.has_new()) {
    view_ = &buffer_.read();
  }
  return view_;
}

} // namespace palpa::runtime

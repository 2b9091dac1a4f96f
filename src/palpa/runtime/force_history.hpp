#pragma once
/// @file
/// The compensated contact force of the last few seconds, stamped, from the
/// 1 kHz control loop to the imaging side (the modulus stage needs the force
/// at the time stamp of each frame of a pair). Single writer (the control
/// thread: push() every tick), single reader (the modulus feeder on the
/// imaging thread: at()); lock-free, wait-free, fixed memory.
///
/// Method: a ring of `capacity` samples whose fields are atomics (stored
/// with release, loaded with acquire: plain moves on x86, and no fence,
/// which ThreadSanitizer does not model) and a free-running count published
/// with a release store. A reader that sees an overwritten field therefore
/// also sees the counts stored before it, so the re-read below catches it. The reader takes the
/// count (acquire), binary-searches the stamps of the samples it may read,
/// interpolates linearly between the two around the requested time, then
/// re-reads the count: if the writer may have overwritten a sample it used
/// (count advanced by more than the slack the ring leaves), the result is
/// discarded (NaN). The writer never waits; the reader never sees a torn
/// sample it believes.
///
/// Real-time contract: the constructor allocates; push() and at() are
/// noexcept, allocation-free, lock-free.

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>

namespace palpa::runtime {

class ForceHistory final {
public:
  /// `capacity` samples (>= 16): 4096 is 4 s at 1 kHz. Allocates.
  explicit ForceHistory(std::size_t capacity = 4096) : capacity_(capacity) {
    if (capacity < 16) {
      throw std::invalid_argument("ForceHistory: capacity " + std::to_string(capacity) + " must be >= 16");
    }
    t_ = std::make_unique<std::atomic<double>[]>(capacity);
    f_ = std::make_unique<std::atomic<double>[]>(capacity);
  }
  ForceHistory(const ForceHistory&) = delete;
  ForceHistory& operator=(const ForceHistory&) = delete;
  ForceHistory(ForceHistory&&) = delete;
  ForceHistory& operator=(ForceHistory&&) = delete;
  ~ForceHistory() = default;

  /// Writer. A sample at stamp `t_s` (s, increasing); a stamp not after the
  /// last one or a non-finite value is ignored.
  void push(double t_s, double force_N) noexcept {
    if (!(std::isfinite(t_s) && std::isfinite(force_N)) || (n_ > 0 && !(t_s > last_t_))) {
      return;
    }
    const std::size_t slot = static_cast<std::size_t>(n_ % capacity_);
    t_[slot].store(t_s, std::memory_order_release);
    f_[slot].store(force_N, std::memory_order_release);
    last_t_ = t_s;
    count_.store(++n_, std::memory_order_release);
  }

  /// Reader. The force at `t_s`, linearly interpolated between the samples
  /// around it; NaN when `t_s` is outside the samples held (too old, not yet
  /// sampled) or the writer overtook the read.
  [[nodiscard]] double at(double t_s) const noexcept {
    constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
    const std::uint64_t n = count_.load(std::memory_order_acquire);
    // Samples the writer will not touch for at least `slack` more pushes.
    const std::uint64_t slack = capacity_ / 8;
    const std::uint64_t held = std::min<std::uint64_t>(n, capacity_ - slack);
    if (held < 2 || !std::isfinite(t_s)) {
      return kNaN;
    }
    const std::uint64_t first = n - held;
    const auto t_of = [this](std::uint64_t i) {
      return t_[static_cast<std::size_t>(i % capacity_)].load(std::memory_order_acquire);
    };
    if (t_s < t_of(first) || t_s > t_of(n - 1)) {
      return kNaN;
    }
    // Last sample at or before t_s.
    std::uint64_t lo = first, hi = n - 1;
    while (hi - lo > 1) {
      const std::uint64_t mid = lo + (hi - lo) / 2;
      (t_of(mid) <= t_s ? lo : hi) = mid;
    }
    const double t0 = t_of(lo), t1 = t_of(hi);
    const double f0 = f_[static_cast<std::size_t>(lo % capacity_)].load(std::memory_order_acquire);
    const double f1 = f_[static_cast<std::size_t>(hi % capacity_)].load(std::memory_order_acquire);
    if (count_.load(std::memory_order_relaxed) - first >= capacity_) {
      return kNaN; // overtaken while reading
    }
    const double w = t1 > t0 ? std::clamp((t_s - t0) / (t1 - t0), 0.0, 1.0) : 0.0;
    return f0 + w * (f1 - f0);
  }

  /// Reader. The force at t_s from the samples stamped in [t_s −
  /// half_window_s, t_s + half_window_s]: the least-squares line through them,
  /// at t_s (exact on a force ramp whichever samples the window's ends take
  /// in; with the samples symmetric about t_s their mean; n samples divide
  /// the sensor noise by about √n); at(t_s) for a zero window. NaN when the
  /// window is not wholly inside the samples held, or overtaken.
  [[nodiscard]] double mean(double t_s, double half_window_s) const noexcept {
    constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
    if (!(half_window_s > 0.0)) {
      return at(t_s);
    }
    const std::uint64_t n = count_.load(std::memory_order_acquire);
    const std::uint64_t held = std::min<std::uint64_t>(n, capacity_ - capacity_ / 8);
    if (held < 2 || !std::isfinite(t_s)) {
      return kNaN;
    }
    const std::uint64_t first = n - held;
    const auto t_of = [this](std::uint64_t i) {
      return t_[static_cast<std::size_t>(i % capacity_)].load(std::memory_order_acquire);
    };
    const double lo_t = t_s - half_window_s, hi_t = t_s + half_window_s;
    if (lo_t < t_of(first) || hi_t > t_of(n - 1)) {
      return kNaN;
    }
    // First sample at or after lo_t.
    std::uint64_t lo = first, hi = n - 1;
    while (lo < hi) {
      const std::uint64_t mid = lo + (hi - lo) / 2;
      if (t_of(mid) < lo_t) {
        lo = mid + 1;
      } else {
        hi = mid;
      }
    }
    // The least-squares line through the window's samples, at t_s (times
    // taken from t_s): their mean, moved along the line's slope from the
    // samples' mean time to t_s. Which samples fall inside the window's ends
    // then does not matter on a ramp (the plain mean is off by the slope
    // times up to half a sample period).
    double sf = 0.0, st = 0.0, stt = 0.0, stf = 0.0;
    int count = 0;
    for (std::uint64_t i = lo; i < n && t_of(i) <= hi_t; ++i) {
      const double f = f_[static_cast<std::size_t>(i % capacity_)].load(std::memory_order_acquire);
      const double dt = t_of(i) - t_s;
      sf += f;
      st += dt;
      stt += dt * dt;
      stf += dt * f;
      ++count;
    }
    if (count == 0 || count_.load(std::memory_order_relaxed) - first >= capacity_) {
      return kNaN;
    }
    const double mf = sf / count, mt = st / count;
    const double var = stt / count - mt * mt;
    constexpr double kMinSpread_s2 = 1e-14; // (0.1 µs)²: one sample, or all at one time
    return var > kMinSpread_s2 ? mf - (stf / count - mt * mf) / var * mt : mf;
  }

  [[nodiscard]] std::size_t capacity() const noexcept { return capacity_; }

private:
  std::size_t capacity_;
  std::unique_ptr<std::atomic<double>[]> t_, f_;
  std::atomic<std::uint64_t> count_{0};
  std::uint64_t n_ = 0; // writer-owned
  double last_t_ = 0.0; // writer-owned
};

} // namespace palpa::runtime

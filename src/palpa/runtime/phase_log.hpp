#pragma once
/// @file
/// The report's phase windows (ReportData::phases), built while the rows are
/// logged instead of from the whole run's rows afterwards (they now stream to
/// disk, runtime::TelemetryRecorder). A window opens when the logged mode or
/// its phase changes and closes at the next change or at the last logged
/// row; idle and safe_stop open no window. add() is real-time safe (fixed
/// storage; windows past kCapacity are counted in lost(), not stored).

#include <array>
#include <cstddef>
#include <vector>

#include "palpa/runtime/report.hpp"
#include "palpa/runtime/session_metrics.hpp"
#include "palpa/runtime/telemetry.hpp"

namespace palpa::runtime {

class PhaseLog final {
public:
  static constexpr std::size_t kCapacity = 1024;

  /// One logged row at `t_s` in `mode`, whose metrics phase is `phase`.
  void add(double t_s, Mode mode, Phase phase) noexcept {
    if (!any_ || mode != cur_ || phase != phase_) {
      close_window(t_s);
      cur_ = mode;
      phase_ = phase;
      start_ = t_s;
    }
    any_ = true;
    last_t_ = t_s;
  }

  /// The windows so far, the open one closed at the last row (allocates).
  [[nodiscard]] std::vector<PhaseWindow> windows() const {
    std::vector<PhaseWindow> w(w_.begin(), w_.begin() + static_cast<std::ptrdiff_t>(n_));
    if (any_ && opens_window(cur_)) {
      w.push_back({phase_, start_, last_t_});
    }
    return w;
  }
  [[nodiscard]] std::size_t lost() const noexcept { return lost_; }

private:
  static bool opens_window(Mode m) noexcept { return m != Mode::idle && m != Mode::safe_stop; }
  void close_window(double t_s) noexcept {
    if (!any_ || !opens_window(cur_)) {
      return;
    }
    if (n_ < kCapacity) {
      w_[n_++] = {phase_, start_, t_s};
    } else {
      ++lost_;
    }
  }

  std::array<PhaseWindow, kCapacity> w_{};
  std::size_t n_ = 0, lost_ = 0;
  bool any_ = false;
  Mode cur_ = Mode::idle;
  Phase phase_ = Phase::approach;
  double start_ = 0.0, last_t_ = 0.0;
};

} // namespace palpa::runtime

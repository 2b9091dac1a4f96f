#pragma once
/// @file
/// The paced 1 kHz loop of a control or physics thread, with a standby
/// thread on another core (README "Real-time scheduling").
///
/// Tick k is due at t0 + k·period. The calling thread (the primary) sleeps
/// to each tick's due time and runs it. A tick that starts a period or more
/// late has missed those periods (PacedTick::missed_periods, the
/// supervisor's overruns). Lock-step (not paced): the ticks run back to back
/// on the calling thread, nothing else.
///
/// Why a standby thread. A virtual machine's host deschedules one vCPU at a
/// time: on this project's 2-core VM, two SCHED_FIFO threads pinned to the
/// two cores, each sleeping to 1 ms deadlines, were each late by more than
/// 10 ms 50-86 times in 290 s of `ctest --parallel 2`, up to 25 ms; the
/// earlier of the two, at every deadline, was never more than 8.3 ms late
/// (README "Real time on a virtual machine"). A sleeping thread's timer is
/// on its own core, so nothing inside the guest wakes it while that core is
/// held. The standby sleeps on another core to `standby_delay_s` after each
/// due time and runs the tick itself when the primary has not started it
/// by then; the primary runs the next tick it wakes in time for. A tick
/// never runs twice, never on both threads at once, and always in order:
/// one atomic flag is held while a tick runs, and the count of ticks run
/// is written under it (release/acquire: everything a tick wrote is seen by
/// the thread that runs the next, whichever it is). A core held while it
/// runs a tick still delays the ticks after it: the standby cannot take a
/// tick in progress.
///
/// Both threads are pinned for the run (the primary to the core it starts
/// on, the standby to the next core it may use; run() gives the primary its
/// cores back at the end) and share the primary's scheduling policy
/// (inherited: call run() after the primary is SCHED_FIFO). With one
/// allowed core there is no standby.
///
/// Threads: run() is called once, from the primary. The body runs on
/// either thread, never on both at once; it must not rely on which.

#include <atomic>
#include <chrono>
#include <exception>
#include <string>
#include <utility>
#include <vector>

#include "palpa/runtime/realtime.hpp"

namespace palpa::runtime {

/// When and by whom one tick runs.
struct PacedTick {
  using TimePoint = std::chrono::steady_clock::time_point;
  long tick = 0;
  TimePoint due{};         ///< t0 + tick·period
  TimePoint started{};     ///< when its thread began it (paced); lock-step: now
  long missed_periods = 0; ///< periods this tick newly missed (it started a period or more late)
  bool by_standby = false; ///< run by the standby thread
};

/// What a paced loop runs each tick.
class TickBody {
public:
  TickBody() = default;
  TickBody(const TickBody&) = delete;
  TickBody& operator=(const TickBody&) = delete;
  TickBody(TickBody&&) = delete;
  TickBody& operator=(TickBody&&) = delete;
  virtual ~TickBody() = default;

  /// Runs tick `t.tick`. False: stop after it (no further tick runs).
  virtual bool tick(const PacedTick& t) = 0;
};

/// A TickBody from a callable `bool(const PacedTick&)`.
template <class F>
class TickFunction final : public TickBody {
public:
  explicit TickFunction(F f) : f_(std::move(f)) {}
  bool tick(const PacedTick& t) override { return f_(t); }

private:
  F f_;
};

template <class F>
[[nodiscard]] TickFunction<F> tick_body(F f) {
  return TickFunction<F>(std::move(f));
}

class PacedTicker final {
public:
  using TimePoint = PacedTick::TimePoint;

  /// `period_s` > 0; `p.standby_delay_s` in (0, period_s). Throws
  /// std::invalid_argument naming the key.
  PacedTicker(double period_s, const RealtimeParams& p);
  PacedTicker(const PacedTicker&) = delete;
  PacedTicker& operator=(const PacedTicker&) = delete;
  PacedTicker(PacedTicker&&) = delete;
  PacedTicker& operator=(PacedTicker&&) = delete;
  ~PacedTicker() = default;

  /// On the primary, before a paced run (run() calls it if not done):
  /// pins the calling thread and picks the standby's core. Configure time.
  void prepare();

  /// Runs body.tick for ticks 0 .. ticks−1 (or until it returns false),
  /// due from t0 when `paced`. Returns when they ran; rethrows the first
  /// exception a tick threw (on either thread: no tick runs after it).
  void run(TimePoint t0, long ticks, bool paced, TickBody& body);

  [[nodiscard]] long ticks_run() const noexcept { return next_.load(std::memory_order_acquire); }
  [[nodiscard]] long standby_ticks() const noexcept { return standby_ticks_; }
  [[nodiscard]] bool has_standby() const noexcept { return standby_cpu_ >= 0; }
  [[nodiscard]] int primary_cpu() const noexcept { return primary_cpu_; }
  [[nodiscard]] int standby_cpu() const noexcept { return standby_cpu_; }
  /// One line: the cores and the delay, or why there is no standby.
  [[nodiscard]] std::string describe() const;

private:
  enum class Role : bool { primary, standby };
  void loop(Role role) noexcept;
  void run_one(long k, TimePoint started, Role role) noexcept;
  [[nodiscard]] TimePoint due(long k) const noexcept;

  const std::chrono::duration<double> period_;
  const RealtimeParams p_;
  TimePoint t0_{};
  long ticks_ = 0;
  TickBody* body_ = nullptr;
  std::atomic<long> next_{0};     ///< ticks run; written while busy_ is held
  std::atomic<bool> busy_{false}; ///< a thread is in a tick (or deciding whether to run one)
  std::atomic<bool> stop_{false};
  long late_periods_ = 0;    ///< the last tick's lateness in whole periods (under busy_)
  long standby_ticks_ = 0;   ///< under busy_
  std::exception_ptr error_; ///< under busy_
  int primary_cpu_ = -1, standby_cpu_ = -1;
  std::atomic<int> standby_pin_errno_{0}; ///< the standby's pinning (0: pinned)
  bool prepared_ = false;
  std::vector<int> primary_cpus_; ///< the primary's cores before prepare() pinned it
  std::string no_standby_;        ///< why there is none
};

} // namespace palpa::runtime

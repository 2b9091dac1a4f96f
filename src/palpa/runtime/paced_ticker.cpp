#include "palpa/runtime/paced_ticker.hpp"

#include <algorithm>
#include <cstring>
#include <stdexcept>
#include <thread>

#include <fmt/format.h>

namespace palpa::runtime {

namespace {
using Clock = std::chrono::steady_clock;
/// How long a thread that found the other in a tick waits before it looks
/// again: a tick's own work is some 10 µs, so this is rarely waited twice.
constexpr std::chrono::microseconds kBusyRetry{50};
} // namespace

PacedTicker::PacedTicker(double period_s, const RealtimeParams& p) : period_(period_s), p_(p) {
  p_.validate();
  if (!(period_s > 0.0)) {
    throw std::invalid_argument(fmt::format("paced ticker: period {} s, expected > 0", period_s));
  }
}

PacedTicker::TimePoint PacedTicker::due(long k) const noexcept {
  return t0_ + std::chrono::duration_cast<Clock::duration>(period_ * static_cast<double>(k));
}

void PacedTicker::prepare() {
  if (p_.enabled && p_.standby && !(p_.standby_delay_s < period_.count())) {
    throw std::invalid_argument(fmt::format("realtime.standby_delay_s = {}: expected under the paced loop's "
                                            "period, {} s",
                                            p_.standby_delay_s, period_.count()));
  }
  prepared_ = true;
  primary_cpu_ = current_cpu();
  standby_cpu_ = -1;
  no_standby_.clear();
  if (!p_.enabled || !p_.standby) {
    return; // "off": no allocation (a loop without real time needs none here)
  }
  primary_cpus_ = allowed_cpus();
  const std::vector<int>& cpus = primary_cpus_;
  int rc = 0;
  if (cpus.size() < 2 || primary_cpu_ < 0) {
    no_standby_ =
        fmt::format("none: the process may use {} core{}", cpus.size(), cpus.size() == 1 ? "" : "s");
  } else if ((rc = pin_current_thread(primary_cpu_)) != 0) {
    no_standby_ = fmt::format("none: pinning the primary to CPU {} was refused: {}", primary_cpu_,
                              std::strerror(rc)); // NOLINT(concurrency-mt-unsafe): configure time
  } else {
    // The next allowed core after the primary's.
    const auto after = std::upper_bound(cpus.begin(), cpus.end(), primary_cpu_);
    standby_cpu_ = after != cpus.end() ? *after : cpus.front();
  }
}

void PacedTicker::run(TimePoint t0, long ticks, bool paced, TickBody& body) {
  t0_ = t0;
  ticks_ = ticks;
  body_ = &body;
  next_.store(0, std::memory_order_relaxed);
  stop_.store(false, std::memory_order_relaxed);
  late_periods_ = 0;
  standby_ticks_ = 0;
  if (!paced) {
    // Lock-step: back to back on this thread; an exception goes straight up.
    for (long k = 0; k < ticks; ++k) {
      const auto now = Clock::now();
      bool go_on = false;
      try {
        go_on = body.tick({k, now, now, 0, false});
      } catch (...) {
        next_.store(k + 1, std::memory_order_relaxed); // it ran, as a paced run counts it
        throw;
      }
      next_.store(k + 1, std::memory_order_relaxed);
      if (!go_on) {
        break;
      }
    }
    return;
  }
  if (!prepared_) {
    prepare();
  }
  std::thread standby;
  if (standby_cpu_ >= 0) {
    // Inherits the primary's scheduling policy and priority (PTHREAD_INHERIT_SCHED).
    standby = std::thread([this] {
      // Unpinned, where refused: still a second thread (the report says so).
      standby_pin_errno_.store(pin_current_thread(standby_cpu_), std::memory_order_relaxed);
      loop(Role::standby);
    });
  }
  loop(Role::primary);
  stop_.store(true, std::memory_order_release);
  if (standby.joinable()) {
    standby.join();
  }
  if (standby_cpu_ >= 0) {
    (void)set_current_thread_cpus(primary_cpus_); // the caller as prepare() found it
  }
  prepared_ = false;
  if (error_) {
    std::rethrow_exception(error_);
  }
}

void PacedTicker::loop(Role role) noexcept {
  const auto delay =
      role == Role::standby
          ? std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(p_.standby_delay_s))
          : Clock::duration::zero();
  for (;;) {
    if (stop_.load(std::memory_order_acquire)) {
      return;
    }
    long k = next_.load(std::memory_order_acquire);
    if (k >= ticks_) {
      return;
    }
    std::this_thread::sleep_until(due(k) + delay);
    // The tick waited for already ran (the usual case for the standby): go
    // on without the flag, which a thread must hold only to run a tick (a
    // core held while it holds the flag would hold the other thread too).
    if (next_.load(std::memory_order_acquire) != k) {
      continue;
    }
    if (busy_.exchange(true, std::memory_order_acquire)) {
      std::this_thread::sleep_for(kBusyRetry); // the other thread is in a tick
      continue;
    }
    // Under the flag: the newest count, and whether its tick is this thread's to run yet.
    k = next_.load(std::memory_order_relaxed);
    const auto now = Clock::now();
    if (k < ticks_ && !stop_.load(std::memory_order_relaxed) && now >= due(k) + delay) {
      run_one(k, now, role);
    }
    busy_.store(false, std::memory_order_release);
  }
}

void PacedTicker::run_one(long k, TimePoint started, Role role) noexcept {
  const auto due_k = due(k);
  const long late =
      started >= due_k ? static_cast<long>(std::chrono::duration<double>(started - due_k) / period_) : 0;
  PacedTick t{k, due_k, started, std::max(0L, late - late_periods_), role == Role::standby};
  late_periods_ = late;
  standby_ticks_ += t.by_standby ? 1 : 0;
  bool go_on = false;
  try {
    go_on = body_->tick(t);
  } catch (...) {
    error_ = std::current_exception(); // rethrown by run(), on the primary
  }
  next_.store(k + 1, std::memory_order_release);
  if (!go_on) {
    stop_.store(true, std::memory_order_release);
  }
}

std::string PacedTicker::describe() const {
  if (standby_cpu_ < 0) {
    return no_standby_.empty()
               ? std::string("standby thread off (realtime.enabled or realtime.standby false)")
               : "standby thread " + no_standby_;
  }
  const int pin = standby_pin_errno_.load(std::memory_order_relaxed);
  return fmt::format("standby thread on CPU {}{} (the primary on CPU {}): it runs a tick the primary has not "
                     "started {:.0f} µs after it was due",
                     standby_cpu_,
                     pin == 0 ? std::string()
                              : fmt::format(" (pinning it was refused: {}; it ran unpinned)",
                                            std::strerror(pin)), // NOLINT(concurrency-mt-unsafe): report time
                     primary_cpu_, 1e6 * p_.standby_delay_s);
}

} // namespace palpa::runtime

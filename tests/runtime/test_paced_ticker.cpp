// runtime::PacedTicker: every tick runs once, in order, never on two threads
// at once; a primary held between ticks (a signal handler that sleeps on its
// thread, as a host holds a vCPU) has its ticks run by the standby on the
// other core, and without the standby those periods are missed. Under
// ThreadSanitizer (scripts/tsan.sh) the body's plain state, written by
// whichever thread runs a tick, checks the hand-over's ordering.
#include <algorithm>
#include <atomic>
#include <cerrno>
#include <csignal>
#include <ctime>
#include <pthread.h>
#include <stdexcept>
#include <thread>
#include <vector>

#include <iostream>

#include <gtest/gtest.h>

#include "palpa/runtime/paced_ticker.hpp"
#include "palpa/runtime/realtime.hpp"

using palpa::runtime::PacedTick;
using palpa::runtime::PacedTicker;
using palpa::runtime::RealtimeParams;
using Clock = std::chrono::steady_clock;

namespace {

/// Records each tick; plain members (no atomics) but the in-flight check.
class Recorder final : public palpa::runtime::TickBody {
public:
  explicit Recorder(long stop_after = -1, long throw_at = -1)
      : stop_after_(stop_after), throw_at_(throw_at) {}
  bool tick(const PacedTick& t) override {
    if (in_flight_.fetch_add(1) != 0) {
      ++overlaps;
    }
    ticks.push_back(t.tick);
    by_standby.push_back(t.by_standby);
    threads.push_back(std::this_thread::get_id());
    delay_us.push_back(std::chrono::duration<double, std::micro>(t.started - t.due).count());
    missed += t.missed_periods;
    in_flight_.fetch_sub(1);
    if (t.tick == throw_at_) {
      throw std::runtime_error("tick failed");
    }
    return t.tick != stop_after_;
  }
  std::vector<long> ticks;
  std::vector<bool> by_standby;
  std::vector<std::thread::id> threads;
  std::vector<double> delay_us;
  long missed = 0;
  int overlaps = 0;

private:
  std::atomic<int> in_flight_{0};
  long stop_after_, throw_at_;
};

void expect_in_order(const Recorder& r, long n) {
  ASSERT_EQ(static_cast<long>(r.ticks.size()), n);
  for (long k = 0; k < n; ++k) {
    ASSERT_EQ(r.ticks[static_cast<std::size_t>(k)], k);
  }
  EXPECT_EQ(r.overlaps, 0);
}

RealtimeParams no_fifo(bool standby) {
  RealtimeParams p;
  p.enabled = true; // the ticker's standby follows `enabled && standby`; FIFO is the caller's business
  p.standby = standby;
  return p;
}

// Holds the thread the signal is delivered to, as a host holds its vCPU.
void hold_40ms(int /*sig*/) {
  timespec ts{0, 40'000'000};
  while (nanosleep(&ts, &ts) == -1 && errno == EINTR) {
  }
}

/// Runs 400 paced ticks at 1 kHz on a thread of its own at SCHED_FIFO (as
/// the product's control thread; normal priority where refused); 200.5 ms
/// in, while that primary sleeps to tick 201, a third thread holds it for
/// 40 ms.
void run_with_held_primary(PacedTicker& ticker, Recorder& r) {
  struct sigaction sa {};
  sa.sa_handler = hold_40ms;
  sigemptyset(&sa.sa_mask);
  ASSERT_EQ(sigaction(SIGUSR1, &sa, nullptr), 0);
  const auto t0 = Clock::now() + std::chrono::milliseconds(20);
  std::atomic<bool> started{false};
  std::thread primary([&] {
    RealtimeParams rt;
    rt.priority = 20;
    rt.lock_memory = false;
    (void)palpa::runtime::make_current_thread_realtime(rt);
    started = true;
    ticker.run(t0, 400, true, r);
  });
  std::this_thread::sleep_until(t0 + std::chrono::microseconds(200'500));
  ASSERT_TRUE(started.load());
  pthread_kill(primary.native_handle(), SIGUSR1);
  primary.join();
  signal(SIGUSR1, SIG_DFL);
}

} // namespace

TEST(PacedTicker, LockStepRunsEveryTickInOrderOnTheCallingThread) {
  PacedTicker ticker(1e-3, no_fifo(true));
  Recorder r(/*stop_after=*/40);
  ticker.run(Clock::now(), 100, false, r);
  expect_in_order(r, 41); // the tick that asked to stop ran, none after it
  EXPECT_EQ(ticker.ticks_run(), 41);
  for (const auto& id : r.threads) {
    EXPECT_EQ(id, std::this_thread::get_id());
  }
  EXPECT_EQ(r.missed, 0);
  EXPECT_EQ(ticker.standby_ticks(), 0);
}

TEST(PacedTicker, PacedTicksRunOnceInOrderAtTheirDueTimesWithTheStandbyOnAnotherCore) {
  const std::vector<int> before = palpa::runtime::allowed_cpus();
  PacedTicker ticker(1e-3, no_fifo(true));
  ticker.prepare();
  if (before.size() >= 2) {
    ASSERT_TRUE(ticker.has_standby()) << ticker.describe();
    EXPECT_NE(ticker.standby_cpu(), ticker.primary_cpu());
    EXPECT_EQ(palpa::runtime::current_cpu(), ticker.primary_cpu()); // pinned
  } else {
    EXPECT_FALSE(ticker.has_standby()) << ticker.describe();
  }
  Recorder r;
  const auto t0 = Clock::now() + std::chrono::milliseconds(2);
  ticker.run(t0, 300, true, r);
  EXPECT_EQ(palpa::runtime::allowed_cpus(), before) << "run() left the caller pinned";
  expect_in_order(r, 300);
  EXPECT_EQ(ticker.ticks_run(), 300);
  for (std::size_t k = 0; k < r.ticks.size(); ++k) {
    EXPECT_GE(r.delay_us[k], 0.0) << "tick " << k << " started before it was due";
    if (r.by_standby[k]) {
      EXPECT_GE(r.delay_us[k], 250.0) << "the standby took tick " << k << " before its delay";
    }
  }
  long standby = 0;
  for (const bool b : r.by_standby) {
    standby += b ? 1 : 0;
  }
  EXPECT_EQ(standby, ticker.standby_ticks());
}

TEST(PacedTicker, TheStandbyRunsTheTicksOfAPrimaryHeldBetweenTicks) {
  ASSERT_GE(palpa::runtime::allowed_cpus().size(), 2u) << "the standby needs a second core";
  PacedTicker ticker(1e-3, no_fifo(true));
  Recorder r;
  run_with_held_primary(ticker, r);
  expect_in_order(r, 400);
  // The 40 ms hold: the standby ran its ticks in a row, each 250 µs (plus
  // its wake-up) after it was due, so none started a period late.
  long longest = 0;
  for (long run = 0, k = 0; k < 400; ++k) {
    run = r.by_standby[static_cast<std::size_t>(k)] ? run + 1 : 0;
    longest = std::max(longest, run);
  }
  EXPECT_GE(longest, 35) << ticker.describe();
  EXPECT_LE(ticker.standby_ticks(), 60);
  // Without the standby the hold misses 39 periods (next test). A few are
  // the VM's: both of its cores are at times late together by 2-8 ms (in
  // 40 runs of this test here: 3 such delays, up to 8.2 ms).
  EXPECT_LE(r.missed, 10);
  for (std::size_t k = 0; k < r.ticks.size(); ++k) {
    if (r.delay_us[k] >= 1000.0) { // what the missed periods were
      std::cout << "tick " << k << (r.by_standby[k] ? " (standby)" : " (primary)") << " started "
                << r.delay_us[k] << " us late\n";
    }
  }
}

TEST(PacedTicker, WithoutTheStandbyAHeldPrimaryMissesThosePeriods) {
  PacedTicker ticker(1e-3, no_fifo(false));
  Recorder r;
  run_with_held_primary(ticker, r);
  expect_in_order(r, 400);
  EXPECT_FALSE(ticker.has_standby());
  EXPECT_EQ(ticker.standby_ticks(), 0);
  EXPECT_GE(r.missed, 38); // 40 ms held: ticks 201.. start 39-40 periods late
  for (const auto& id : r.threads) {
    EXPECT_EQ(id, r.threads.front());
  }
}

TEST(PacedTicker, ATickThatThrowsIsRethrownAndNoTickRunsAfterIt) {
  for (const bool paced : {false, true}) {
    PacedTicker ticker(1e-3, no_fifo(true));
    Recorder r(-1, /*throw_at=*/50);
    EXPECT_THROW(ticker.run(Clock::now(), 200, paced, r), std::runtime_error) << "paced " << paced;
    expect_in_order(r, 51);
    EXPECT_EQ(ticker.ticks_run(), 51);
  }
}

TEST(PacedTicker, AStandbyDelayOfAPeriodOrMoreIsRefusedNamingTheKey) {
  RealtimeParams p = no_fifo(true);
  p.standby_delay_s = 1e-3;
  PacedTicker ticker(1e-3, p);
  try {
    ticker.prepare();
    FAIL() << "accepted a standby delay of one period";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("realtime.standby_delay_s"), std::string::npos) << e.what();
  }
  p.standby = false; // no standby: the delay does not matter
  PacedTicker off(1e-3, p);
  EXPECT_NO_THROW(off.prepare());
}

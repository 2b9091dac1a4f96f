// runtime::StageWorker: one pipeline stage on its own thread. The tests run in
// the normal build and under ThreadSanitizer (scripts/tsan.sh), which checks
// that the submit()/wait() hand-over orders every access to the data the
// owner and the work share (plain, non-atomic data below, on purpose).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <future>
#include <latch>
#include <numeric>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "palpa/runtime/stage_worker.hpp"

using palpa::runtime::StageWorker;

TEST(StageWorker, RunsTheWorkOnceOnItsOwnThreadPerSubmit) {
  int runs = 0; // plain int: only the hand-over orders the accesses
  std::thread::id work_thread;
  StageWorker w([&] {
    ++runs;
    work_thread = std::this_thread::get_id();
  });
  EXPECT_FALSE(w.busy());
  w.submit();
  w.wait();
  EXPECT_EQ(runs, 1);
  EXPECT_NE(work_thread, std::this_thread::get_id());
  EXPECT_FALSE(w.busy());
  w.submit();
  w.wait();
  EXPECT_EQ(runs, 2);
}

TEST(StageWorker, WaitWithoutSubmitReturnsAtOnce) {
  int runs = 0;
  StageWorker w([&] { ++runs; });
  w.wait(); // idle: must not block
  w.wait();
  EXPECT_EQ(runs, 0);
  EXPECT_FALSE(w.busy());
}

TEST(StageWorker, BusyFromSubmitUntilTheWorkEnds) {
  std::latch started(1);
  std::latch release(1);
  StageWorker w([&] {
    started.count_down();
    release.wait();
  });
  w.submit();
  EXPECT_TRUE(w.busy()); // set by submit() itself, before the thread wakes
  started.wait();
  // The work is running and blocked: busy stays true however long we look.
  for (int i = 0; i < 5; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
    EXPECT_TRUE(w.busy());
  }
  release.count_down();
  w.wait();
  EXPECT_FALSE(w.busy());
}

TEST(StageWorker, WaitRethrowsTheWorksExceptionOnceAndTheWorkerGoesOn) {
  int calls = 0;
  StageWorker w([&] {
    ++calls;
    if (calls == 1) {
      throw std::runtime_error("stage failed on call 1");
    }
  });
  w.submit();
  try {
    w.wait();
    ADD_FAILURE() << "wait() did not rethrow";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()), "stage failed on call 1");
  }
  EXPECT_FALSE(w.busy());
  EXPECT_NO_THROW(w.wait()); // the error is handed over once, then cleared
  w.submit();
  EXPECT_NO_THROW(w.wait()); // the next run succeeds
  EXPECT_EQ(calls, 2);
}

TEST(StageWorker, AnExceptionOfAnyTypeCrossesWait) {
  StageWorker w([] { throw 42; });
  w.submit();
  try {
    w.wait();
    ADD_FAILURE() << "wait() did not rethrow";
  } catch (int v) {
    EXPECT_EQ(v, 42);
  }
}

// The session's pattern: the owner fills a buffer, the stage transforms it,
// the owner reads the result, thousands of times, through plain memory.
TEST(StageWorker, ManyRoundsHandDataBackAndForth) {
  constexpr int kRounds = 2000;
  constexpr std::size_t kSize = 64;
  std::vector<std::int64_t> input(kSize);
  std::vector<std::int64_t> output(kSize);
  std::int64_t checksum = 0;
  StageWorker w([&] {
    for (std::size_t i = 0; i < kSize; ++i) {
      output[i] = 2 * input[i] + 1;
    }
    checksum = std::accumulate(output.begin(), output.end(), std::int64_t{0});
  });
  for (int round = 0; round < kRounds; ++round) {
    for (std::size_t i = 0; i < kSize; ++i) {
      input[i] = round * static_cast<std::int64_t>(kSize) + static_cast<std::int64_t>(i);
    }
    w.submit();
    w.wait();
    // Σ (2 (round·n + i) + 1) over i < n = 2 round n² + n (n - 1) + n.
    const auto n = static_cast<std::int64_t>(kSize);
    ASSERT_EQ(checksum, 2 * static_cast<std::int64_t>(round) * n * n + n * (n - 1) + n) << "round " << round;
    ASSERT_EQ(output[kSize - 1], 2 * input[kSize - 1] + 1) << "round " << round;
  }
}

// Two stages in a pipeline, as in the session (RF synthesis, elastography):
// stage B works on what stage A produced in the previous round while A
// produces the next one.
TEST(StageWorker, TwoStagesOverlapInAPipeline) {
  constexpr int kRounds = 500;
  int a_out = -1;
  int b_in = -1;
  std::vector<int> b_seen;
  StageWorker a([&] { a_out += 1; });
  StageWorker b([&] { b_seen.push_back(b_in); });
  for (int k = 0; k < kRounds; ++k) {
    a.submit();
    if (k > 0) {
      b.submit();
    }
    a.wait();
    b.wait();
    b_in = a_out; // owner moves A's result to B's input between rounds
  }
  ASSERT_EQ(b_seen.size(), static_cast<std::size_t>(kRounds - 1));
  for (int k = 0; k < kRounds - 1; ++k) {
    ASSERT_EQ(b_seen[static_cast<std::size_t>(k)], k);
  }
}

TEST(StageWorker, DestructionWhileIdleJoinsWithoutRunningTheWork) {
  std::atomic<int> runs{0};
  for (int i = 0; i < 50; ++i) {
    const StageWorker w([&] { ++runs; });
  }
  EXPECT_EQ(runs.load(), 0);
  for (int i = 0; i < 50; ++i) {
    StageWorker w([&] { ++runs; });
    w.submit();
    w.wait();
  } // destroyed right after a run, idle
  EXPECT_EQ(runs.load(), 50);
}

// set_nice: the stage's own thread takes the nice value before its next
// work (the owner's stays as it was); raising it is always allowed.
TEST(StageWorker, SetNiceChangesOnlyTheStagesThread) {
  const int owner = palpa::runtime::current_thread_nice();
  int seen = -100; // plain int: ordered by the hand-over
  StageWorker w([&] { seen = palpa::runtime::current_thread_nice(); });
  w.submit();
  w.wait();
  EXPECT_EQ(seen, owner);
  const int wanted = std::min(19, owner + 7);
  w.set_nice(wanted);
  w.submit();
  w.wait();
  EXPECT_EQ(w.nice_error(), 0);
  EXPECT_EQ(seen, wanted);
  EXPECT_EQ(palpa::runtime::current_thread_nice(), owner);
  w.submit(); // kept for the later work
  w.wait();
  EXPECT_EQ(seen, wanted);
}

// The worker held up right after it handed its work back (where the
// scheduler may preempt a niced worker for tens of ms): the owner's wait(),
// busy() and next submit() still return at once. With a mutex shared
// between them (the former hand-over, held by the worker until its next
// wait) the owner blocked there until the worker ran again.
TEST(StageWorker, TheOwnerNeverWaitsOnAPreemptedWorker) {
  std::latch held(1);
  std::latch go_on(1);
  std::atomic<int> done{0};
  std::atomic<int> runs{0};
  StageWorker w([&] { ++runs; },
                [&] {
                  if (done.fetch_add(1) == 0) {
                    held.count_down();
                    go_on.wait(); // "preempted" after the first work
                  }
                });
  w.submit();
  held.wait(); // the worker has handed the work back and is held
  auto owner = std::async(std::launch::async, [&] {
    w.wait();
    const bool busy = w.busy();
    w.submit(); // the next frame's work: queued, not waited for
    return busy;
  });
  const bool returned = owner.wait_for(std::chrono::seconds(2)) == std::future_status::ready;
  go_on.count_down(); // let it go either way, so that the test ends
  ASSERT_TRUE(returned) << "the owner waited on the held worker";
  EXPECT_FALSE(owner.get());
  w.wait();                  // the second work runs once the worker goes on
  EXPECT_EQ(runs.load(), 2); // (after_done of the second may not have run yet)
}

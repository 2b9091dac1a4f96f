#pragma once
/// @file
/// One pipeline stage on its own thread (the session's imaging pipeline:
/// RF synthesis, elastography; the modulus stage). submit() starts one run
/// of `work`, wait() blocks until it is done and rethrows what it threw. One
/// owner thread calls submit()/wait()/busy()/set_nice(); between submit()
/// and the end of wait() the work may touch the data it shares with the
/// owner, the owner must not (the semaphores' hand-over orders the
/// accesses: ThreadSanitizer checks it).
///
/// The owner never waits on the worker unless it asks to (wait() while the
/// work runs): submit(), busy() and a wait() after busy() went false take no
/// lock the worker holds. The owner is often the SCHED_FIFO control thread,
/// the worker a niced SCHED_OTHER thread; with a mutex shared between them
/// (no priority inheritance) the worker preempted inside its critical
/// section, between its last store and its next wait, held the control
/// thread up until it ran again: up to ~100 ms behind a browser and the
/// other tests on this 2-core machine, a SafeStop for missed periods in the
/// console's e2e (StageWorker.TheOwnerNeverWaitsOnAPreemptedWorker).
///
/// Scheduling: the thread is SCHED_OTHER at the creator's nice value;
/// set_nice() changes its own nice value (realtime.hpp
/// set_current_thread_nice) before its next work, e.g. the simulated
/// world's RF synthesis below the product's stages in paced runs
/// (session.world_rf_nice, session.cpp).

#include <atomic>
#include <exception>
#include <functional>
#include <optional>
#include <semaphore>
#include <thread>
#include <utility>

#include "palpa/runtime/realtime.hpp"

namespace palpa::runtime {

class StageWorker {
public:
  explicit StageWorker(std::function<void()> work) : StageWorker(std::move(work), nullptr) {}
  /// `after_done`, if set, runs on the worker thread after each work has
  /// been handed back and before the thread waits for the next one: where a
  /// preemption of the worker must not hold the owner up (the tests hold it
  /// there).
  StageWorker(std::function<void()> work, std::function<void()> after_done)
      : work_(std::move(work)), after_done_(std::move(after_done)), thread_([this] { loop(); }) {}
  StageWorker(const StageWorker&) = delete;
  StageWorker& operator=(const StageWorker&) = delete;
  StageWorker(StageWorker&&) = delete;
  StageWorker& operator=(StageWorker&&) = delete;
  ~StageWorker() {
    if (submitted_) {
      done_.acquire(); // the last work finishes before the thread is told to quit
    }
    quit_.store(true, std::memory_order_relaxed); // ordered by go_'s release
    go_.release();
    thread_.join();
  }
  /// Starts one run of the work (after a wait() for the last one: the owner
  /// pairs them). Never blocks.
  void submit() {
    if (submitted_) {
      wait(); // the last work not waited for: the pairing above, kept
    }
    submitted_ = true;
    busy_.store(true, std::memory_order_relaxed);
    go_.release(); // orders the owner's writes before the work's reads
  }
  /// Blocks until the work submitted last is done; rethrows what it threw.
  /// Returns at once without a submitted work, or when busy() was false.
  void wait() {
    if (submitted_) {
      done_.acquire(); // the work's writes happen before the owner's reads
      submitted_ = false;
    }
    if (error_) {
      std::rethrow_exception(std::exchange(error_, nullptr));
    }
  }
  /// Lock-free: the real-time control thread polls it at frame boundaries.
  /// The results are collected by wait().
  [[nodiscard]] bool busy() const noexcept { return busy_.load(std::memory_order_acquire); }
  /// The nice value the thread takes before its next work (owner thread,
  /// before submit()).
  void set_nice(int nice) { nice_wanted_ = nice; }
  /// 0, or the errno of the last nice change the thread tried (after a wait()).
  [[nodiscard]] int nice_error() const noexcept { return nice_error_; }

private:
  void loop() {
    for (;;) {
      go_.acquire();
      if (quit_.load(std::memory_order_relaxed)) {
        return;
      }
      if (const std::optional<int> nice = std::exchange(nice_wanted_, std::nullopt)) {
        nice_error_ = set_current_thread_nice(*nice); // the thread's own: only it changes its nice value
      }
      try {
        work_();
      } catch (...) {
        error_ = std::current_exception();
      }
      busy_.store(false, std::memory_order_release);
      done_.release();
      if (after_done_) {
        after_done_();
      }
    }
  }
  std::function<void()> work_;
  std::function<void()> after_done_;
  // Owned by the owner between wait() and submit(), by the worker between
  // its go_.acquire() and done_.release(): nice_wanted_, nice_error_, error_.
  std::optional<int> nice_wanted_; ///< a change not yet applied
  int nice_error_ = 0;
  std::exception_ptr error_;
  bool submitted_ = false; ///< owner only: a submit() not yet waited for
  std::atomic<bool> busy_{false};
  std::atomic<bool> quit_{false};
  std::binary_semaphore go_{0};   ///< owner -> worker: one work (or quit)
  std::binary_semaphore done_{0}; ///< worker -> owner: that work is done
  std::thread thread_;            ///< last: starts once the members above exist
};

} // namespace palpa::runtime

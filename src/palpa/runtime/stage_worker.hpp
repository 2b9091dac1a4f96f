#pragma once
/// @file
/// One pipeline stage on its own thread (the session's imaging pipeline:
/// RF synthesis, elastography). submit() starts one run of `work`, wait()
/// blocks until it is done and rethrows what it threw. One owner thread calls
/// submit()/wait()/busy(); between submit() and the end of wait() the work
/// may touch the data it shares with the owner, the owner must not (the
/// mutex hand-over orders the accesses: ThreadSanitizer checks it).
///
/// Scheduling: the thread is SCHED_OTHER at the creator's nice value;
/// set_nice() changes its own nice value (realtime.hpp
/// set_current_thread_nice) before its next work, e.g. the simulated
/// world's RF synthesis below the product's stages in paced runs
/// (session.world_rf_nice, session.cpp).

#include <atomic>
#include <condition_variable>
#include <exception>
#include <functional>
#include <mutex>
#include <optional>
#include <thread>
#include <utility>

#include "palpa/runtime/realtime.hpp"

namespace palpa::runtime {

class StageWorker {
public:
  explicit StageWorker(std::function<void()> work) : work_(std::move(work)), thread_([this] { loop(); }) {}
  StageWorker(const StageWorker&) = delete;
  StageWorker& operator=(const StageWorker&) = delete;
  StageWorker(StageWorker&&) = delete;
  StageWorker& operator=(StageWorker&&) = delete;
  ~StageWorker() {
    {
      const std::lock_guard lock(m_);
      quit_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }
  void submit() {
    {
      const std::lock_guard lock(m_);
      pending_ = true;
      busy_.store(true, std::memory_order_relaxed);
    }
    cv_.notify_all();
  }
  /// Blocks until idle; rethrows what the work threw.
  void wait() {
    std::unique_lock lock(m_);
    cv_.wait(lock, [this] { return !busy_.load(std::memory_order_relaxed); });
    if (error_) {
      std::rethrow_exception(std::exchange(error_, nullptr));
    }
  }
  /// Lock-free: the real-time control thread polls it at frame boundaries.
  /// Taking m_ there could wait on the worker, which may be a niced thread
  /// preempted inside its critical section (no priority inheritance): a
  /// SCHED_FIFO thread would then miss periods behind it. The results are
  /// collected by wait(), whose mutex orders the accesses.
  [[nodiscard]] bool busy() const noexcept { return busy_.load(std::memory_order_acquire); }
  /// The nice value the thread takes before its next work (owner thread).
  void set_nice(int nice) {
    const std::lock_guard lock(m_);
    nice_wanted_ = nice;
  }
  /// 0, or the errno of the last nice change the thread tried (after a wait()).
  [[nodiscard]] int nice_error() const {
    const std::lock_guard lock(m_);
    return nice_error_;
  }

private:
  void loop() {
    std::unique_lock lock(m_);
    for (;;) {
      cv_.wait(lock, [this] { return pending_ || quit_; });
      if (quit_) {
        return;
      }
      pending_ = false;
      const std::optional<int> nice = std::exchange(nice_wanted_, std::nullopt);
      lock.unlock();
      if (nice) { // the thread's own: only it changes its nice value
        const int e = set_current_thread_nice(*nice);
        lock.lock();
        nice_error_ = e;
        lock.unlock();
      }
      std::exception_ptr err;
      try {
        work_();
      } catch (...) {
        err = std::current_exception();
      }
      lock.lock();
      error_ = err;
      busy_.store(false, std::memory_order_release);
      cv_.notify_all();
    }
  }
  std::function<void()> work_;
  mutable std::mutex m_;
  std::condition_variable cv_;
  bool pending_ = false, quit_ = false; // under m_
  std::atomic<bool> busy_{false};       // stored under m_, read by busy() without it
  std::optional<int> nice_wanted_;      // under m_: a change not yet applied
  int nice_error_ = 0;                  // under m_
  std::exception_ptr error_;
  std::thread thread_;
};

} // namespace palpa::runtime

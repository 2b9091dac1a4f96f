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
      busy_ = true;
    }
    cv_.notify_all();
  }
  /// Blocks until idle; rethrows what the work threw.
  void wait() {
    std::unique_lock lock(m_);
    cv_.wait(lock, [this] { return !busy_; });
    if (error_) {
      std::rethrow_exception(std::exchange(error_, nullptr));
    }
  }
  [[nodiscard]] bool busy() {
    const std::lock_guard lock(m_);
    return busy_;
  }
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
      busy_ = false;
      cv_.notify_all();
    }
  }
  std::function<void()> work_;
  mutable std::mutex m_;
  std::condition_variable cv_;
  bool pending_ = false, busy_ = false, quit_ = false;
  std::optional<int> nice_wanted_; // under m_: a change not yet applied
  int nice_error_ = 0;             // under m_
  std::exception_ptr error_;
  std::thread thread_;
};

} // namespace palpa::runtime

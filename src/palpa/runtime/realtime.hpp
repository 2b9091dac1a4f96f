#pragma once
/// @file
/// Real-time scheduling for the control thread (DESIGN.md "Threads"): asks
/// for SCHED_FIFO at a configured priority for the calling thread and locks
/// the process's memory (mlockall), and says in one line what it got. A
/// refusal is not an error: the session runs on at normal priority and the
/// line says what that means (late ticks with the robot still are counted as
/// idle jitter by the supervisor, late ticks in contact or in motion still
/// stop it).
///
/// Threads a SCHED_FIFO thread creates inherit its policy (glibc's default
/// PTHREAD_INHERIT_SCHED): call it on the control thread after the worker
/// threads exist. Memory is locked with MCL_FUTURE only where the lock limit
/// cannot bite later (RLIMIT_MEMLOCK unlimited, raised if the process may,
/// or CAP_IPC_LOCK, which lifts it): with a finite limit a later allocation
/// would fail instead of paging.
/// Configure time: allocates, makes system calls; never throws for a refusal.

#include <string>
#include <vector>

namespace palpa::runtime {

struct RealtimeParams {
  bool enabled = true;     ///< try at all (paced runs only: a lock-step run would hog a core)
  int priority = 80;       ///< SCHED_FIFO priority, 1..99
  bool lock_memory = true; ///< mlockall(MCL_CURRENT | MCL_FUTURE)
  /// Paced loops: a standby thread on another core runs a tick the primary
  /// has not started `standby_delay_s` after it was due (paced_ticker.hpp).
  bool standby = true;
  double standby_delay_s = 250e-6; ///< > 0, under the loop's period

  void validate() const; ///< throws std::invalid_argument naming the key
};

struct RealtimeResult {
  bool attempted = false;
  bool fifo = false;  ///< the calling thread runs SCHED_FIFO
  int priority = 0;   ///< its priority when fifo
  int fifo_errno = 0; ///< why not (EPERM: no CAP_SYS_NICE / RLIMIT_RTPRIO)
  bool memory_locked = false;
  int lock_errno = 0;               ///< why not (0 with !memory_locked: not asked, or the limit is finite)
  long memlock_limit_bytes = -1;    ///< RLIMIT_MEMLOCK after the attempt, -1 = unlimited
  bool ipc_lock_capability = false; ///< CAP_IPC_LOCK: the limit does not apply

  /// One line: "real time: SCHED_FIFO priority 80, memory locked" or what was refused and what follows.
  [[nodiscard]] std::string describe() const;
};

/// Applies `p` to the calling thread (scheduling) and the process (memory).
[[nodiscard]] RealtimeResult make_current_thread_realtime(const RealtimeParams& p);

/// Puts the calling thread back to SCHED_OTHER (and unlocks memory if
/// `unlock_memory`): for tests, and for a thread that must not inherit FIFO.
void make_current_thread_normal(bool unlock_memory);

/// The cores the calling thread may run on (sched_getaffinity), ascending.
[[nodiscard]] std::vector<int> allowed_cpus();

/// Pins the calling thread to `cpu`. Returns 0 or the errno. No allocation.
[[nodiscard]] int pin_current_thread(int cpu) noexcept;

/// Lets the calling thread run on `cpus` (e.g. allowed_cpus() from before a
/// pin). Returns 0 or the errno. No allocation.
[[nodiscard]] int set_current_thread_cpus(const std::vector<int>& cpus) noexcept;

/// The core the calling thread runs on now (sched_getcpu), −1 if unknown.
[[nodiscard]] int current_cpu() noexcept;

/// Sets the nice value of the calling thread only (Linux: setpriority on its
/// thread id; SCHED_OTHER threads share the cores by weight, 1024 at nice 0,
/// 335 at 5, 110 at 10: a thread at 10 gets ~10 % of a core a nice-0 thread
/// also wants). Raising it is always allowed; lowering it below the current
/// value needs CAP_SYS_NICE or RLIMIT_NICE. Returns 0 or the errno.
/// No allocation; a system call.
[[nodiscard]] int set_current_thread_nice(int nice) noexcept;

/// The calling thread's nice value (getpriority on its thread id).
[[nodiscard]] int current_thread_nice() noexcept;

} // namespace palpa::runtime

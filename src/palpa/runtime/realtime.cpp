#include "palpa/runtime/realtime.hpp"
#include "palpa/util/require.hpp"

#include <cerrno>
#include <cstring>
#include <fstream>
#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <unistd.h>

#include <fmt/format.h>

namespace palpa::runtime {

void RealtimeParams::validate() const {
  const ParamCheck require("realtime");
  require(priority >= 1 && priority <= 99, "priority", priority, "a SCHED_FIFO priority in [1, 99]");
  require(standby_delay_s > 0.0 && standby_delay_s <= 0.1, "standby_delay_s", standby_delay_s,
          "in (0, 0.1] s (and under the loop's period)");
}

namespace {
// CAP_IPC_LOCK (capability 14) in the effective set: the lock limit does not
// apply (capabilities(7)). Read from /proc (no libcap in the package list).
bool has_ipc_lock() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("CapEff:", 0) == 0) {
      const unsigned long long eff = std::stoull(line.substr(7), nullptr, 16);
      constexpr int kCapIpcLock = 14;
      return ((eff >> kCapIpcLock) & 1ULL) != 0;
    }
  }
  return false;
}

std::string err(int e) {
  return fmt::format("{} ({})", std::strerror(e),
                     e); // NOLINT(concurrency-mt-unsafe): configure time, one thread
}
} // namespace

RealtimeResult make_current_thread_realtime(const RealtimeParams& p) {
  p.validate();
  RealtimeResult r;
  if (!p.enabled) {
    return r;
  }
  r.attempted = true;
  sched_param sp{};
  sp.sched_priority = p.priority;
  const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
  if (rc == 0) {
    int policy = 0;
    sched_param got{};
    if (pthread_getschedparam(pthread_self(), &policy, &got) == 0 && policy == SCHED_FIFO) {
      r.fifo = true;
      r.priority = got.sched_priority;
    }
  } else {
    r.fifo_errno = rc;
  }
  if (p.lock_memory) {
    rlimit lim{};
    if (getrlimit(RLIMIT_MEMLOCK, &lim) == 0 && lim.rlim_cur != RLIM_INFINITY) {
      rlimit want{RLIM_INFINITY, RLIM_INFINITY};
      if (setrlimit(RLIMIT_MEMLOCK, &want) == 0) {
        lim = want;
      } else {
        // Raising the soft limit to the hard one is always allowed.
        want = {lim.rlim_max, lim.rlim_max};
        if (setrlimit(RLIMIT_MEMLOCK, &want) == 0) {
          lim = want;
        }
      }
    }
    r.memlock_limit_bytes = lim.rlim_cur == RLIM_INFINITY ? -1 : static_cast<long>(lim.rlim_cur);
    r.ipc_lock_capability = has_ipc_lock();
    if (lim.rlim_cur == RLIM_INFINITY || r.ipc_lock_capability) {
      if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
        r.memory_locked = true;
      } else {
        r.lock_errno = errno;
      }
    }
  }
  return r;
}

void make_current_thread_normal(bool unlock_memory) {
  sched_param sp{};
  sp.sched_priority = 0;
  (void)pthread_setschedparam(pthread_self(), SCHED_OTHER, &sp);
  if (unlock_memory) {
    (void)munlockall();
  }
}

std::vector<int> allowed_cpus() {
  cpu_set_t set;
  CPU_ZERO(&set);
  std::vector<int> cpus;
  if (sched_getaffinity(0, sizeof(set), &set) == 0) {
    for (int c = 0; c < CPU_SETSIZE; ++c) {
      if (CPU_ISSET(c, &set)) {
        cpus.push_back(c);
      }
    }
  }
  return cpus;
}

int set_current_thread_cpus(const std::vector<int>& cpus) noexcept {
  cpu_set_t set;
  CPU_ZERO(&set);
  for (const int cpu : cpus) {
    if (cpu < 0 || cpu >= CPU_SETSIZE) {
      return EINVAL;
    }
    CPU_SET(cpu, &set);
  }
  return pthread_setaffinity_np(pthread_self(), sizeof(set), &set);
}

int pin_current_thread(int cpu) noexcept {
  if (cpu < 0 || cpu >= CPU_SETSIZE) {
    return EINVAL;
  }
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(cpu, &set);
  return pthread_setaffinity_np(pthread_self(), sizeof(set), &set);
}

int current_cpu() noexcept {
  return sched_getcpu();
}

int set_current_thread_nice(int nice) noexcept {
  // PRIO_PROCESS with a thread id sets that thread only (setpriority(2), NOTES).
  return setpriority(PRIO_PROCESS, static_cast<id_t>(gettid()), nice) == 0 ? 0 : errno;
}

int current_thread_nice() noexcept {
  errno = 0;
  return getpriority(PRIO_PROCESS, static_cast<id_t>(gettid()));
}

std::string RealtimeResult::describe() const {
  if (!attempted) {
    return "real time: not requested (normal scheduling, memory not locked)";
  }
  std::string s = "real time: ";
  if (fifo) {
    s += fmt::format("SCHED_FIFO priority {}", priority);
  } else {
    s += fmt::format("SCHED_FIFO refused: {}; the control thread runs at normal priority (SCHED_OTHER): "
                     "under load its ticks can start late (counted by cause; SafeStop only in contact "
                     "or in motion)",
                     err(fifo_errno));
  }
  if (memory_locked) {
    s += memlock_limit_bytes >= 0 && ipc_lock_capability
             ? ", memory locked (mlockall current and future; CAP_IPC_LOCK lifts RLIMIT_MEMLOCK)"
             : ", memory locked (mlockall current and future)";
  } else if (lock_errno != 0) {
    s += fmt::format(", memory not locked: mlockall: {} (pages may fault in the loop)", err(lock_errno));
  } else if (memlock_limit_bytes >= 0) {
    s += fmt::format(", memory not locked: RLIMIT_MEMLOCK is {} bytes (needs CAP_IPC_LOCK or "
                     "`ulimit -l unlimited`; with a finite limit MCL_FUTURE would make allocations fail)",
                     memlock_limit_bytes);
  } else {
    s += ", memory not locked (not asked)";
  }
  return s;
}

} // namespace palpa::runtime

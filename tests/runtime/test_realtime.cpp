// runtime::make_current_thread_realtime: what it reports is what the kernel
// says about the thread (checked independently with sched_getscheduler and
// /proc/self/status), whether or not this process may have real time.
#include <fstream>
#include <iostream>
#include <sched.h>
#include <string>
#include <thread>

#include <gtest/gtest.h>

#include "palpa/runtime/realtime.hpp"

using palpa::runtime::make_current_thread_normal;
using palpa::runtime::make_current_thread_realtime;
using palpa::runtime::RealtimeParams;
using palpa::runtime::RealtimeResult;

#if defined(__SANITIZE_ADDRESS__)
constexpr bool kAddressSanitizer = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kAddressSanitizer = true;
#else
constexpr bool kAddressSanitizer = false;
#endif
#else
constexpr bool kAddressSanitizer = false;
#endif

namespace {
long vm_locked_kb() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("VmLck:", 0) == 0) {
      return std::stol(line.substr(6));
    }
  }
  return -1;
}
} // namespace

TEST(Realtime, ReportsWhatTheKernelGaveTheThread) {
  RealtimeResult r;
  int policy_seen = -1;
  long locked_kb = -1;
  std::thread t([&] { // its own thread: the test runner keeps its scheduling
    RealtimeParams p;
    p.priority = 10;
    r = make_current_thread_realtime(p);
    policy_seen = sched_getscheduler(0);
    locked_kb = vm_locked_kb();
    make_current_thread_normal(true);
  });
  t.join();
  std::cout << r.describe() << '\n'; // what this machine gave (the report quotes it)
  EXPECT_TRUE(r.attempted);
  EXPECT_EQ(r.fifo, policy_seen == SCHED_FIFO);
  if (r.fifo) {
    EXPECT_EQ(r.priority, 10);
    EXPECT_NE(r.describe().find("SCHED_FIFO priority 10"), std::string::npos) << r.describe();
  } else {
    EXPECT_NE(r.fifo_errno, 0);
    EXPECT_NE(r.describe().find("SCHED_FIFO refused"), std::string::npos) << r.describe();
  }
  // AddressSanitizer's runtime replaces mlockall by a no-op that succeeds (its
  // shadow memory cannot be locked), so there the kernel shows nothing locked.
  if (!kAddressSanitizer) {
    EXPECT_EQ(r.memory_locked, locked_kb > 0) << r.describe();
  }
  EXPECT_EQ(r.describe().find('\n'), std::string::npos); // one line
  EXPECT_EQ(vm_locked_kb(), 0);                          // unlocked again
}

TEST(Realtime, NotRequestedChangesNothing) {
  RealtimeParams p;
  p.enabled = false;
  const RealtimeResult r = make_current_thread_realtime(p);
  EXPECT_FALSE(r.attempted);
  EXPECT_FALSE(r.fifo);
  EXPECT_EQ(sched_getscheduler(0), SCHED_OTHER);
  EXPECT_NE(r.describe().find("not requested"), std::string::npos);
}

TEST(Realtime, RejectsAPriorityOutOfRange) {
  RealtimeParams p;
  p.priority = 0;
  EXPECT_THROW((void)make_current_thread_realtime(p), std::invalid_argument);
  p.priority = 100;
  EXPECT_THROW(p.validate(), std::invalid_argument);
}

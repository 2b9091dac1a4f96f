#pragma once
// Polls `pred` every 10 ms until it holds or `timeout_s` passes (DDS
// discovery and delivery take a few ms to a second on a loaded machine).
#include <chrono>
#include <thread>

namespace palpa::test {
template <class Pred>
bool wait_until(Pred pred, double timeout_s = 10.0) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (std::chrono::steady_clock::now() < end) {
    if (pred()) {
      return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return pred();
}
} // namespace palpa::test

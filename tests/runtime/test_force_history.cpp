// ForceHistory: the control loop's stamped force to the imaging side,
// single writer / single reader, lock-free (runs under ThreadSanitizer in
// scripts/tsan.sh with the other threads tests).
#include <atomic>
#include <cmath>
#include <thread>

#include <gtest/gtest.h>

#include "palpa/runtime/force_history.hpp"

using palpa::runtime::ForceHistory;

TEST(ForceHistory, InterpolatesBetweenTheSamplesAroundTheStamp) {
  ForceHistory h(64);
  EXPECT_TRUE(std::isnan(h.at(0.0))); // empty
  for (int k = 0; k < 40; ++k) {
    h.push(1e-3 * k, 5.0 + 3.0 * std::sin(0.1 * k));
  }
  EXPECT_DOUBLE_EQ(h.at(0.010), 5.0 + 3.0 * std::sin(1.0));
  const double f0 = 5.0 + 3.0 * std::sin(1.0), f1 = 5.0 + 3.0 * std::sin(1.1);
  EXPECT_NEAR(h.at(0.0104), f0 + 0.4 * (f1 - f0), 1e-12);
  EXPECT_TRUE(std::isnan(h.at(0.040))); // not sampled yet
  EXPECT_TRUE(std::isnan(h.at(-1e-3)));
  // A repeated or earlier stamp and non-finite values are ignored.
  h.push(0.039, 100.0);
  h.push(0.030, 100.0);
  h.push(0.040, std::nan(""));
  EXPECT_DOUBLE_EQ(h.at(0.039), 5.0 + 3.0 * std::sin(3.9));
}

TEST(ForceHistory, ForgetsWhatTheRingNoLongerHolds) {
  ForceHistory h(64); // holds the last 64 - 64/8 = 56 samples for a reader
  for (int k = 0; k < 1000; ++k) {
    h.push(k, 2.0 * k);
  }
  EXPECT_DOUBLE_EQ(h.at(999.0), 1998.0);
  EXPECT_DOUBLE_EQ(h.at(944.5), 1889.0);
  EXPECT_TRUE(std::isnan(h.at(940.0)));
  EXPECT_THROW(ForceHistory(8), std::invalid_argument);
}

TEST(ForceHistory, AConcurrentReaderSeesOnlyTrueValues) {
  // The writer pushes f = 3 t at 1 kHz stamps as fast as it can, wrapping
  // the ring many times; the reader asks for recent stamps meanwhile, until
  // it has 2000 answers. Every answer that is not NaN must be the line
  // (interpolation of a line is exact up to rounding).
  ForceHistory h(256);
  std::atomic<bool> stop{false};
  std::atomic<long> written{0};
  std::thread writer([&] {
    for (long k = 0; !stop.load(std::memory_order_relaxed) && k < 50'000'000; ++k) {
      h.push(1e-3 * static_cast<double>(k), 3e-3 * static_cast<double>(k));
      written.store(k, std::memory_order_relaxed);
      if (k % 32 == 0) {
        std::this_thread::yield();
      }
    }
    stop = true;
  });
  long answered = 0, wrong = 0, asked = 0;
  while (!stop.load(std::memory_order_relaxed) && answered < 2000) {
    const long k = written.load(std::memory_order_relaxed);
    const double t = 1e-3 * (static_cast<double>(k) - 20.5 - static_cast<double>(asked % 150));
    ++asked;
    const double f = h.at(t);
    if (!std::isnan(f)) {
      ++answered;
      wrong += std::abs(f - 3.0 * t) > 1e-9 ? 1 : 0;
    }
  }
  stop = true;
  writer.join();
  EXPECT_EQ(wrong, 0);
  EXPECT_GT(answered, 100);
}

TEST(ForceHistory, WindowMeanIsUnbiasedOnARampAndNeedsTheWholeWindow) {
  // Stamps k/1024 s (exact in binary, so the window's ends are exact too).
  ForceHistory h(4096);
  for (int k = 0; k < 1024; ++k) {
    const double t = k / 1024.0;
    h.push(t, 5.0 + 2.0 * t + ((k % 2) != 0 ? 0.03 : -0.03)); // ramp + alternating noise
  }
  // ±10/1024 s around 0.5 s: samples 502..522 (21); the ramp's mean is its
  // centre value, the alternating ±0.03 N averages to −0.03/21.
  EXPECT_NEAR(h.mean(0.5, 10 / 1024.0), 5.0 + 2.0 * 0.5 - 0.03 / 21.0, 1e-12);
  EXPECT_DOUBLE_EQ(h.mean(0.5, 0.0), h.at(0.5));
  // Ends between samples, 0.3 sample periods late: samples 503..522 (20), whose
  // mean time is 0.2 periods before the centre: their plain mean would be
  // 2 N/s x 0.2/1024 s = 0.39 mN low; the line through them is exact on a
  // ramp.
  ForceHistory ramp(4096);
  for (int k = 0; k < 1024; ++k) {
    ramp.push(k / 1024.0, 5.0 + 2.0 * (k / 1024.0));
  }
  const double t_off = (512.0 + 0.3) / 1024.0;
  EXPECT_NEAR(ramp.mean(t_off, 10 / 1024.0), 5.0 + 2.0 * t_off, 1e-12);
  EXPECT_TRUE(std::isnan(h.mean(1015 / 1024.0, 10 / 1024.0))); // ends after the newest sample
  EXPECT_TRUE(std::isnan(h.mean(5 / 1024.0, 10 / 1024.0)));    // starts before the oldest
}

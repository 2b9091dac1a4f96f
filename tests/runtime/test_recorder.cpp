// runtime::TelemetryRecorder and util::SpscRing (single-threaded checks and
// a stalled consumer; the free-running threaded test is in
// test_recorder_threads.cpp, run under ThreadSanitizer).
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <random>
#include <sstream>
#include <streambuf>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "alloc_counter.hpp"
#include "palpa/io/plus_sequence.hpp"
#include "palpa/runtime/faults.hpp"
#include "palpa/runtime/recorder.hpp"
#include "palpa/runtime/rf_recorder.hpp"

using palpa::runtime::Mode;
using palpa::runtime::RecorderParams;
using palpa::runtime::SessionTelemetry;
using palpa::runtime::TelemetryRecorder;
using palpa::util::SpscRing;

namespace {

// Rows with every column family filled from a seeded RNG, empty columns included.
std::vector<SessionTelemetry> random_rows(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-10.0, 10.0);
  std::uniform_int_distribution<int> coin(0, 1);
  static const char* const kFaults[] = {"", "overrun", "force_ceiling"};
  static const char* const kDegraded[] = {"", "haptic_lost", "haptics_faded"};
  std::vector<SessionTelemetry> rows(n);
  for (std::size_t i = 0; i < n; ++i) {
    SessionTelemetry& r = rows[i];
    r.control.t_s = 0.001 * static_cast<double>(i);
    r.control.mode = static_cast<Mode>(i % 5);
    r.control.f_des_N = u(rng);
    r.control.f_meas_N = u(rng);
    r.control.v_f_y = u(rng) * 1e-4;
    for (auto* a : {&r.control.vte, &r.control.vp, &r.control.ete}) {
      for (double& v : *a) {
        v = u(rng) * 1e-3;
      }
    }
    for (double& v : r.control.probe_pose) {
      v = u(rng);
    }
    for (double& v : r.control.h0_M_h) {
      v = u(rng);
    }
    r.haptic_on = coin(rng) == 1;
    r.roi_u = u(rng);
    r.roi_v = u(rng);
    r.strain_roi = u(rng) * 1e-3;
    r.k_rendered = u(rng) * 100;
    r.haptic_fz = u(rng);
    r.frame_id = i / 25;
    r.path_index = coin(rng) == 1 ? static_cast<int>(i % 9) : -1;
    r.repetition = r.path_index >= 0 ? 2 : -1;
    r.f_true = u(rng);
    r.k_est = 1000 + u(rng);
    r.fault = kFaults[i % 3];
    r.degraded = kDegraded[(i / 3) % 3];
    r.injected = static_cast<std::uint16_t>(i % 4);
    r.overruns = static_cast<long>(i / 7);
    r.indentation_m = u(rng) * 1e-3;
  }
  return rows;
}

// The non-streaming writer (telemetry.hpp), all rows at once.
std::string batch_csv(const std::vector<SessionTelemetry>& rows) {
  std::ostringstream os;
  palpa::runtime::write_session_header(os);
  os << '\n';
  for (const auto& r : rows) {
    palpa::runtime::write_session_row(os, r);
    os << '\n';
  }
  return os.str();
}

std::string slurp(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

// A sink that stops accepting characters while the gate is closed: a stalled
// disk. Unbuffered, so every write of the recorder reaches xsputn/overflow.
class GatedBuf : public std::streambuf {
public:
  void close_gate() {
    const std::lock_guard l(m_);
    open_ = false;
  }
  void open_gate() {
    {
      const std::lock_guard l(m_);
      open_ = true;
    }
    cv_.notify_all();
  }
  /// Waits until a writer is blocked at the gate.
  void wait_blocked() {
    std::unique_lock l(m_);
    cv_.wait(l, [&] { return blocked_; });
  }
  std::string str() {
    const std::lock_guard l(m_);
    return data_;
  }

protected:
  std::streamsize xsputn(const char* s, std::streamsize n) override {
    std::unique_lock l(m_);
    if (!open_) {
      blocked_ = true;
      cv_.notify_all();
      cv_.wait(l, [&] { return open_; });
    }
    data_.append(s, static_cast<std::size_t>(n));
    return n;
  }
  int_type overflow(int_type c) override {
    if (!traits_type::eq_int_type(c, traits_type::eof())) {
      const char ch = traits_type::to_char_type(c);
      xsputn(&ch, 1);
    }
    return traits_type::not_eof(c);
  }

private:
  std::mutex m_;
  std::condition_variable cv_;
  bool open_ = true;
  bool blocked_ = false;
  std::string data_;
};

} // namespace

TEST(SpscRing, HoldsExactlyItsCapacityInOrder) {
  SpscRing<int> ring(8);
  for (int i = 0; i < 8; ++i) {
    ASSERT_TRUE(ring.try_push(i));
  }
  EXPECT_FALSE(ring.try_push(99)); // full: refused, nothing overwritten
  EXPECT_EQ(ring.size(), 8U);
  int v = -1;
  for (int i = 0; i < 8; ++i) {
    ASSERT_TRUE(ring.try_pop(v));
    EXPECT_EQ(v, i);
  }
  EXPECT_FALSE(ring.try_pop(v));
  // Wrap around many times.
  for (int i = 0; i < 1000; ++i) {
    ASSERT_TRUE(ring.try_push(i));
    ASSERT_TRUE(ring.try_pop(v));
    ASSERT_EQ(v, i);
  }
}

TEST(SpscRing, RejectsACapacityThatIsNotAPowerOfTwo) {
  EXPECT_THROW(SpscRing<int>(6), std::invalid_argument);
  EXPECT_THROW(SpscRing<int>(1), std::invalid_argument);
}

TEST(TelemetryRecorder, WritesTheSameBytesAsTheBatchWriter) {
  const auto rows = random_rows(5000, 7);
  const auto file = std::filesystem::path(::testing::TempDir()) / "recorder_same.csv";
  RecorderParams p;
  p.queue_rows = 8192;
  {
    TelemetryRecorder rec(file, p);
    for (const auto& r : rows) {
      ASSERT_TRUE(rec.push(r));
    }
    rec.close();
    EXPECT_EQ(rec.pushed(), 5000);
    EXPECT_EQ(rec.dropped(), 0);
    EXPECT_EQ(rec.written(), 5000);
  }
  const std::string expected = batch_csv(rows);
  const std::string got = slurp(file);
  ASSERT_EQ(got.size(), expected.size());
  EXPECT_TRUE(got == expected);
}

TEST(TelemetryRecorder, WritesRowsAsTheyComeNotAtClose) {
  const auto rows = random_rows(10, 3);
  std::ostringstream os;
  RecorderParams p;
  p.queue_rows = 16;
  p.flush_period_s = 0.001;
  TelemetryRecorder rec(os, "memory", p);
  for (const auto& r : rows) {
    ASSERT_TRUE(rec.push(r));
  }
  // The writer drains without close(): written() reaches 10 on its own.
  for (int i = 0; i < 5000 && rec.written() < 10; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  EXPECT_EQ(rec.written(), 10);
  rec.close();
  EXPECT_EQ(os.str(), batch_csv(rows));
}

TEST(TelemetryRecorder, CountsTheRowsThatDoNotFitWhileTheWriterIsStalled) {
  const auto rows = random_rows(64 + 1 + 5, 11);
  GatedBuf buf;
  std::ostream os(&buf);
  RecorderParams p;
  p.queue_rows = 64;
  TelemetryRecorder rec(os, "gated", p); // header written with the gate open
  buf.close_gate();
  ASSERT_TRUE(rec.push(rows[0]));
  buf.wait_blocked(); // the writer holds row 0 and waits on the "disk"
  for (std::size_t i = 1; i <= 64; ++i) {
    ASSERT_TRUE(rec.push(rows[i])) << i; // the ring takes exactly its capacity
  }
  const auto t0 = std::chrono::steady_clock::now();
  for (std::size_t i = 65; i < rows.size(); ++i) {
    EXPECT_FALSE(rec.push(rows[i])) << i; // full: dropped, at once
  }
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::milliseconds(50)); // push never waits
  EXPECT_EQ(rec.dropped(), 5);
  EXPECT_EQ(rec.pushed(), 70);
  buf.open_gate();
  rec.close();
  EXPECT_EQ(rec.written(), 65);
  EXPECT_EQ(rec.high_water_rows(), 64U);
  const std::vector<SessionTelemetry> kept(rows.begin(), rows.begin() + 65);
  EXPECT_EQ(buf.str(), batch_csv(kept)); // the first 65 in order, the 5 late ones absent
}

TEST(TelemetryRecorder, PushDoesNotAllocate) {
  const auto rows = random_rows(1000, 5);
  std::ostringstream os;
  RecorderParams p;
  p.queue_rows = 256; // smaller than the rows: some pushes are dropped, also without allocation
  TelemetryRecorder rec(os, "memory", p);
  const palpa::test::AllocationCounter c;
  for (const auto& r : rows) {
    (void)rec.push(r);
  }
  EXPECT_EQ(c.count(), 0U);
  rec.close();
  EXPECT_EQ(rec.written() + rec.dropped(), 1000);
}

TEST(TelemetryRecorder, AWriteFailureIsReportedByCloseWithTheName) {
  std::ostringstream os;
  TelemetryRecorder rec(os, "bad-sink", {});
  os.setstate(std::ios::badbit);
  (void)rec.push(random_rows(1, 1)[0]);
  try {
    rec.close();
    FAIL() << "close() did not throw";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("bad-sink"), std::string::npos) << e.what();
  }
}

TEST(TelemetryRecorder, RejectsBadParamsByKey) {
  std::ostringstream os;
  RecorderParams p;
  p.queue_rows = 1000;
  try {
    const TelemetryRecorder rec(os, "x", p);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("recorder.queue_rows"), std::string::npos) << e.what();
  }
}

TEST(TelemetryRecorder, PushOrWaitLosesNothingBehindAStalledWriter) {
  // The lock-step session's mode: the producer waits instead of dropping.
  const auto rows = random_rows(40, 13);
  GatedBuf buf;
  std::ostream os(&buf);
  RecorderParams p;
  p.queue_rows = 8;
  TelemetryRecorder rec(os, "gated", p);
  buf.close_gate();
  std::thread opener([&] {
    buf.wait_blocked();
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    buf.open_gate(); // the disk comes back
  });
  for (const auto& r : rows) {
    ASSERT_TRUE(rec.push_or_wait(r));
  }
  opener.join();
  rec.close();
  EXPECT_EQ(rec.dropped(), 0);
  EXPECT_EQ(rec.written(), 40);
  EXPECT_GT(rec.waits(), 0); // it did have to wait: 40 rows > 8 + 1 while the gate was shut
  EXPECT_EQ(buf.str(), batch_csv(rows));
}

TEST(RfRecordingObserver, EachFrameGetsThePoseAndForceTakenWithItAndAFrameTakenWithoutOneIsMarkedUnknown) {
  const auto file = std::filesystem::path(::testing::TempDir()) / "rf_observer_pairing.igs.mha";
  const palpa::io::ProbeGeometry g;
  palpa::io::RfFrame rf(g, 4, 32);
  const palpa::io::FloatMap no_strain;
  {
    palpa::runtime::RfRecordingObserver obs(file, rf);
    for (std::uint64_t k = 0; k < 12; ++k) {
      if (k != 9) { // frame 9 reaches the pipeline without a taken() (its ring slot still holds frame 1's)
        palpa::geometry::Matrix4 m = palpa::geometry::Matrix4::Identity();
        m(0, 3) = 0.001 * static_cast<double>(k); // x = k mm
        obs.taken(k, m, 0.5 * static_cast<double>(k));
      }
      rf.frame_id = 100 + k;
      rf.timestamp_s = 0.025 * static_cast<double>(k);
      obs.on_frame(palpa::runtime::ImagingFrame{rf, k, false, 0, no_strain, rf.timestamp_s});
    }
    std::vector<std::string> notes;
    obs.close(notes);
    ASSERT_EQ(notes.size(), 1U);
    EXPECT_NE(notes[0].find("12 frames written, 0 dropped"), std::string::npos) << notes[0];
  }
  const palpa::io::PlusSequenceReader r(file);
  ASSERT_EQ(r.frames(), 12);
  for (int i = 0; i < 12; ++i) {
    const auto& info = r.info(i);
    EXPECT_EQ(info.frame_number, static_cast<std::uint64_t>(100 + i));
    if (i == 9) {
      EXPECT_FALSE(info.transform_ok);
      EXPECT_TRUE(std::isnan(info.contact_force_N)) << info.contact_force_N;
    } else {
      EXPECT_TRUE(info.transform_ok) << "frame " << i;
      EXPECT_DOUBLE_EQ(info.contact_force_N, 0.5 * i);
      EXPECT_NEAR(info.probe_to_reference[3], 1.0 * i, 1e-9) << "x in mm, frame " << i;
    }
  }
}

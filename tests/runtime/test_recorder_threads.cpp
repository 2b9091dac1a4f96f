// runtime::TelemetryRecorder with the producer and the writer running free on
// two threads (normal build and ThreadSanitizer, scripts/tsan.sh): every row
// pushed is either written, in order, or counted as dropped.
#include <cstdint>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "palpa/runtime/recorder.hpp"
#include "palpa/util/spsc_ring.hpp"

using palpa::runtime::RecorderParams;
using palpa::runtime::SessionTelemetry;
using palpa::runtime::TelemetryRecorder;
using palpa::util::SpscRing;

TEST(SpscRingThreads, EveryValueArrivesOnceInOrder) {
  SpscRing<std::uint64_t> ring(64);
  constexpr std::uint64_t kN = 200000;
  std::thread producer([&] {
    for (std::uint64_t i = 0; i < kN;) {
      if (ring.try_push(i)) {
        ++i;
      }
    }
  });
  std::uint64_t expect = 0;
  std::uint64_t v = 0;
  while (expect < kN) {
    if (ring.try_pop(v)) {
      ASSERT_EQ(v, expect);
      ++expect;
    }
  }
  producer.join();
  EXPECT_FALSE(ring.try_pop(v));
}

TEST(TelemetryRecorderThreads, RowsWrittenInOrderPlusRowsDroppedArePushed) {
  std::ostringstream os;
  RecorderParams p;
  p.queue_rows = 128; // small: the free-running producer overtakes the writer
  p.idle_sleep_s = 0.0005;
  constexpr int kN = 40000;
  TelemetryRecorder rec(os, "memory", p);
  std::thread producer([&] {
    SessionTelemetry row;
    for (int i = 0; i < kN; ++i) {
      row.control.t_s = static_cast<double>(i);
      row.frame_id = static_cast<std::uint64_t>(i);
      (void)rec.push(row);
      if (i % 1000 == 0) {
        std::this_thread::yield();
      }
    }
  });
  producer.join();
  rec.close();
  EXPECT_EQ(rec.pushed(), kN);
  EXPECT_EQ(rec.written() + rec.dropped(), kN);
  EXPECT_GT(rec.written(), 0);
  // Parse the t column: strictly increasing, as many rows as written().
  std::istringstream in(os.str());
  std::string line;
  std::getline(in, line); // header
  long n = 0;
  double prev = -1.0;
  while (std::getline(in, line)) {
    const double t = std::stod(line.substr(0, line.find(',')));
    ASSERT_GT(t, prev) << "row " << n;
    prev = t;
    ++n;
  }
  EXPECT_EQ(n, rec.written());
}

#include <filesystem>

#include "palpa/io/plus_sequence.hpp"
#include "palpa/runtime/rf_recorder.hpp"

TEST(RfRecorderThreads, FramesOfferedFromAWorkerAreWrittenInOrderOrCounted) {
  const auto file = std::filesystem::path(::testing::TempDir()) / "rf_recorder_threads.igs.mha";
  palpa::io::ProbeGeometry g;
  constexpr int kLines = 8, kSamples = 64, kFrames = 200;
  long offered = 0, dropped = 0, written = 0;
  {
    palpa::runtime::RfRecorder rec(file, g, kLines, kSamples, 4);
    std::thread worker([&] {
      palpa::io::RfFrame f(g, kLines, kSamples);
      for (int k = 0; k < kFrames; ++k) {
        for (std::size_t i = 0; i < f.data.size(); ++i) {
          f.data[i] = static_cast<std::int16_t>((k * 31 + static_cast<int>(i)) % 30000);
        }
        palpa::io::SequenceFrameInfo info;
        info.frame_number = static_cast<std::uint64_t>(k);
        info.timestamp_s = 0.025 * k;
        info.contact_force_N = 0.01 * k;
        (void)rec.offer(f, info);
      }
    });
    worker.join();
    rec.close();
    offered = rec.offered();
    dropped = rec.dropped();
    written = rec.written();
  }
  EXPECT_EQ(offered, kFrames);
  EXPECT_EQ(written + dropped, kFrames);
  palpa::io::PlusSequenceReader r(file);
  ASSERT_EQ(r.frames(), written);
  palpa::io::RfFrame got;
  long prev = -1;
  for (int i = 0; i < r.frames(); ++i) {
    const auto k = static_cast<long>(r.info(i).frame_number);
    ASSERT_GT(k, prev);
    prev = k;
    EXPECT_DOUBLE_EQ(r.info(i).contact_force_N, 0.01 * static_cast<double>(k));
    r.read_frame(i, got);
    for (std::size_t j = 0; j < got.data.size(); j += 97) {
      ASSERT_EQ(got.data[j], static_cast<std::int16_t>((k * 31 + static_cast<long>(j)) % 30000));
    }
  }
}

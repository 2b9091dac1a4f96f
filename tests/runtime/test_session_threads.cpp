// A short closed-loop session (1.5 s of the paper scenario) with its two
// imaging worker threads (RF synthesis, elastography; runtime/session.hpp),
// small enough to run under ThreadSanitizer (scripts/tsan.sh), which checks
// the hand-over between the control thread and the workers.
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "palpa/runtime/session.hpp"

using namespace palpa;
namespace fs = std::filesystem;

TEST(SessionThreads, ShortRunWithBothImagingWorkers) {
  const fs::path dir = fs::temp_directory_path() / ("palpa-session-threads-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  runtime::SessionOptions opts;
  opts.duration_s = 1.5;
  opts.figures = false;
  opts.out_dir = dir;
  const runtime::SessionResult r =
      runtime::run_session(runtime::load_session_config(PALPA_SOURCE_DIR "/scenarios/paper.yaml", {}), opts);

  EXPECT_FALSE(r.interrupted);
  EXPECT_NEAR(r.simulated_s, 1.5, 1e-3);
  // 1 kHz control ticks: the 1.5 s timeline plus the start-up calibration before it.
  EXPECT_GT(r.ticks, 1500);
  // 40 Hz RF frames over 1.5 s: ~60, each synthesised and processed by the workers.
  EXPECT_GE(r.rf_frames, 58);
  EXPECT_LE(r.rf_frames, 62);
  // scenarios/paper.yaml logs every 10 ms: ~150 rows, all written.
  EXPECT_GE(r.telemetry_rows, 148);
  EXPECT_LE(r.telemetry_rows, 152);
  std::ifstream csv(dir / "telemetry.csv");
  ASSERT_TRUE(csv) << "no telemetry.csv";
  long lines = 0;
  for (std::string line; std::getline(csv, line);) {
    ++lines;
  }
  EXPECT_EQ(lines, r.telemetry_rows + 1); // header + rows
  for (const char* f : {"telemetry.csv", "summary.json", "report.md"}) {
    EXPECT_TRUE(std::find(r.files.begin(), r.files.end(), f) != r.files.end()) << f << " not listed";
    ASSERT_TRUE(fs::exists(dir / f)) << f;
    EXPECT_GT(fs::file_size(dir / f), 100u) << f;
  }
  fs::remove_all(dir);
}

// The same session paced in real time with the standby control thread
// (runtime/paced_ticker.hpp) taking ticks: its delay at 20 µs, so the two
// threads hand the product's ticks (devices, loop, observers, recorder,
// imaging hand-over) back and forth many times; under ThreadSanitizer that
// checks every state a tick touches is handed over in order.
TEST(SessionThreads, PacedRunWithTheStandbyTakingTicks) {
  const fs::path dir = fs::temp_directory_path() / ("palpa-session-standby-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  runtime::SessionOptions opts;
  opts.duration_s = 1.5;
  opts.figures = false;
  opts.realtime = true;
  opts.out_dir = dir;
  const runtime::SessionResult r =
      runtime::run_session(runtime::load_session_config(
                               PALPA_SOURCE_DIR "/scenarios/paper.yaml",
                               {{"realtime.standby_delay_s", "0.00002"}, {"realtime.lock_memory", "false"}}),
                           opts);
  EXPECT_FALSE(r.interrupted);
  EXPECT_NEAR(r.simulated_s, 1.5, 1e-3);
  std::ifstream f(dir / "summary.json");
  ASSERT_TRUE(f) << "no summary.json";
  const auto summary = nlohmann::json::parse(f);
  EXPECT_GT(summary.at("tick_timing_us").at("standby_ticks").get<long>(), 0)
      << "the standby never took a tick";
  fs::remove_all(dir);
}

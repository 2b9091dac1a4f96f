// Fault injection through the whole closed loop (issue #8): each fault of
// runtime/faults.hpp is injected into the simulated backends during a short
// session, and the telemetry (logged at 1 kHz) must show
//  - no row lost (one per tick, t = k ms);
//  - the stated reaction (SafeStop cause or degraded state) within two
//    control ticks of its cause: the fault's start for what the product sees
//    at once, the watchdog's deadline for what it can only see by its age;
//  - the true contact force, what the patient feels, never above the force
//    ceiling plus kForceMargin_N;
//  - the reaction latched until the operator's reset, and gone after it.
// One TEST per fault: ctest runs each in its own process, in parallel.
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "cli_support.hpp"
#include "palpa/runtime/session.hpp"

using namespace palpa;
namespace fs = std::filesystem;

namespace {

constexpr double kCeiling_N = 20.0;    // scenarios/paper.yaml supervisor.force_ceiling_N
constexpr double kForceMargin_N = 0.5; // stated margin over the ceiling for the true force
constexpr long kTicksPerS = 1000;

/// The paper scenario shortened: palpation from 0 (oscillation from 2.5 s),
/// teleoperation from 3 s with a 2 mm handler motion over [3.5, 4.5] s,
/// haptic feedback from 5 s, the square path from 5.8 s.
std::vector<runtime::Override> timeline(double duration_s, double reset_s) {
  return {
      {"operator.teleoperation_button_s", "3.0"},
      {"operator.handler_segments",
       "[{start_s: 3.5, end_s: 4.5, translation_m: [0.002, 0, 0], rotation_tu_rad: [0, 0, 0]}]"},
      {"operator.haptic_button_s", "5.0"},
      {"operator.haptic_path.start_s", "5.8"},
      {"operator.haptic_path.repetitions", "1"},
      {"snapshots", "[]"},
      {"session.duration_s", fmt::format("{}", duration_s)},
      {"operator.resets_s", fmt::format("[{}]", reset_s)},
      // A 39 mm deep image (the paper's is 99 mm): the faults do not depend on
      // the depth, and RF synthesis, the simulation's main cost, is 2.5x less.
      {"probe.samples", "2048"},
  };
}

struct FaultRun {
  test::Csv t;
  std::size_t c_t = 0, c_mode = 0, c_fault = 0, c_degraded = 0, c_injected = 0, c_f_true = 0, c_pz = 0,
              c_overruns = 0, c_indentation = 0;
  [[nodiscard]] double num(std::size_t row, std::size_t col) const { return std::stod(t.rows[row][col]); }
  [[nodiscard]] const std::string& str(std::size_t row, std::size_t col) const { return t.rows[row][col]; }
  /// First row at or after `from` whose column equals `value` (npos if none).
  [[nodiscard]] std::size_t first(std::size_t col, const std::string& value, std::size_t from = 0) const {
    for (std::size_t i = from; i < t.rows.size(); ++i) {
      if (t.rows[i][col] == value) {
        return i;
      }
    }
    return std::string::npos;
  }
};

FaultRun run(const std::string& name, double duration_s, double reset_s, const std::string& fault) {
  const fs::path dir = fs::temp_directory_path() / fmt::format("palpa-fault-{}-{}", name, ::getpid());
  fs::remove_all(dir);
  runtime::SessionConfig cfg = runtime::load_session_config(
      fs::path(PALPA_SOURCE_DIR) / "scenarios" / "paper.yaml", timeline(duration_s, reset_s));
  cfg.world.faults.push_back(runtime::parse_fault(fault));
  runtime::SessionOptions o;
  o.out_dir = dir;
  o.log_every_tick = true;
  o.figures = false;
  const runtime::SessionResult res = runtime::run_session(cfg, o);
  FaultRun r;
  r.t = test::read_csv(dir / "telemetry.csv");
  fs::remove_all(dir);
  const auto col = [&](const char* n) {
    const int c = r.t.column(n);
    EXPECT_GE(c, 0) << n;
    return static_cast<std::size_t>(std::max(c, 0));
  };
  r.c_t = col("t");
  r.c_mode = col("mode");
  r.c_fault = col("fault");
  r.c_degraded = col("degraded");
  r.c_injected = col("injected");
  r.c_f_true = col("f_true");
  r.c_pz = col("pz");
  r.c_overruns = col("overruns");
  r.c_indentation = col("indentation");
  // No row lost: one per 1 kHz tick, in order, all complete.
  const auto n = static_cast<std::size_t>(std::lround(duration_s * kTicksPerS));
  EXPECT_EQ(res.telemetry_rows, static_cast<long>(n));
  EXPECT_EQ(r.t.rows.size(), n);
  for (std::size_t i = 0; i < r.t.rows.size(); ++i) {
    EXPECT_EQ(r.t.rows[i].size(), r.t.header.size()) << i;
    EXPECT_NEAR(r.num(i, r.c_t), static_cast<double>(i) / kTicksPerS, 1e-9) << i;
  }
  // What the patient felt.
  double peak = 0.0;
  for (std::size_t i = 0; i < r.t.rows.size(); ++i) {
    peak = std::max(peak, r.num(i, r.c_f_true));
  }
  EXPECT_LE(peak, kCeiling_N + kForceMargin_N) << name;
  return r;
}

std::size_t tick(double t_s) {
  return static_cast<std::size_t>(std::lround(t_s * kTicksPerS));
}

/// The fault appears in `injected` at its start tick; the reaction `value` of
/// column `col` appears at most two ticks after `cause_s`, not before
/// `earliest_s`, and holds until the reset at `reset_s`, then is gone.
/// Returns the reaction's row.
std::size_t expect_reaction(const FaultRun& r, const std::string& fault, double start_s, std::size_t col,
                            const std::string& value, double cause_s, double earliest_s, double reset_s) {
  const std::size_t i_f = r.first(r.c_injected, fault);
  EXPECT_EQ(i_f, tick(start_s)) << fault;
  for (std::size_t i = 0; i < tick(start_s); ++i) { // nothing before the fault
    EXPECT_EQ(r.str(i, r.c_fault), "") << i;
    EXPECT_EQ(r.str(i, r.c_degraded), "") << i;
  }
  const std::size_t i_r = r.first(col, value);
  EXPECT_NE(i_r, std::string::npos) << fault << ": no " << value;
  if (i_r == std::string::npos) {
    return 0;
  }
  EXPECT_GE(i_r, tick(earliest_s)) << fault;
  EXPECT_LE(i_r, tick(cause_s) + 2) << fault << ": reaction at t = " << r.str(i_r, r.c_t);
  const std::size_t i_reset = tick(reset_s);
  std::size_t unlatched = 0, after = 0;
  for (std::size_t i = i_r; i < i_reset; ++i) {
    unlatched += r.str(i, col) != value ? 1 : 0;
  }
  for (std::size_t i = i_reset; i < r.t.rows.size(); ++i) {
    after += r.str(i, r.c_fault).empty() && r.str(i, r.c_degraded).empty() ? 0 : 1;
  }
  EXPECT_EQ(unlatched, 0u) << fault << ": rows between the reaction and the reset without it";
  EXPECT_EQ(after, 0u) << fault << ": rows after the reset still faulted or degraded";
  return i_r;
}

/// SafeStop holds the probe still (after the actuator lag has died out).
void expect_held(const FaultRun& r, std::size_t from, std::size_t to) {
  const double z0 = r.num(from, r.c_pz);
  for (std::size_t i = from; i < to; ++i) {
    ASSERT_NEAR(r.num(i, r.c_pz), z0, 2e-5) << "moved at row " << i;
  }
}

void expect_mode_after_reset(const FaultRun& r, double reset_s, const std::string& mode) {
  EXPECT_EQ(r.str(tick(reset_s) + 1, r.c_mode), mode);
}

} // namespace

TEST(FaultInjection, ForceSpikeAboveTheCeilingRetractsInTheSameTick) {
  const FaultRun r = run("spike", 5.0, 4.0, "force_spike:2.8:0.02:30");
  const auto i = expect_reaction(r, "force_spike", 2.8, r.c_fault, "force_ceiling", 2.8, 2.8, 4.0);
  // Retracting at 10 mm/s: the probe backs out (z_br up) until the force is
  // released (0.5 N), then holds.
  EXPECT_NEAR(r.num(i + 200, r.c_pz) - r.num(i, r.c_pz), 0.002, 2e-4);
  EXPECT_LT(r.num(i + 1000, r.c_f_true), 0.6);
  expect_held(r, i + 1000, tick(4.0));
  expect_mode_after_reset(r, 4.0, "idle");
}

TEST(FaultInjection, ForceNanStopsInTheSameTick) {
  const FaultRun r = run("nan", 5.0, 4.0, "force_nan:2.8:0.02");
  const auto i = expect_reaction(r, "force_nan", 2.8, r.c_fault, "force_invalid", 2.8, 2.8, 4.0);
  expect_held(r, i + 100, tick(4.0));
  expect_mode_after_reset(r, 4.0, "idle");
}

TEST(FaultInjection, ForceDropoutStopsWhenTheSampleIsOlderThanFiveMs) {
  const FaultRun r = run("dropout", 5.0, 4.0, "force_dropout:2.8:0.05");
  const auto i = expect_reaction(r, "force_dropout", 2.8, r.c_fault, "force_stale", 2.8 + 0.005, 2.803, 4.0);
  expect_held(r, i + 100, tick(4.0));
}

TEST(FaultInjection, ForceBiasDriftIsCaughtByTheIndentationLimit) {
  // The sensor under-reads by 2 N/s: the force loop presses ever harder.
  const FaultRun r = run("drift", 9.0, 8.5, "force_bias_drift:2.8:6:2");
  std::size_t i_cross = std::string::npos;
  for (std::size_t k = 0; k < r.t.rows.size() && i_cross == std::string::npos; ++k) {
    if (r.num(k, r.c_indentation) > 0.014) { // paper.yaml supervisor.max_indentation_m
      i_cross = k;
    }
  }
  ASSERT_NE(i_cross, std::string::npos);
  const double cross_s = static_cast<double>(i_cross) / kTicksPerS;
  const auto i =
      expect_reaction(r, "force_bias_drift", 2.8, r.c_fault, "indentation_limit", cross_s, cross_s, 8.5);
  // Backs out to the contact depth, then holds.
  EXPECT_LT(r.num(i + 2000, r.c_indentation), 1e-3);
  expect_held(r, i + 2000, tick(8.5));
}

TEST(FaultInjection, RobotLagMakesTheStateStaleAtOnce) {
  const FaultRun r = run("lag", 5.0, 4.0, "robot_lag:2.8:0.5:0.02");
  expect_reaction(r, "robot_lag", 2.8, r.c_fault, "robot_stale", 2.8, 2.8, 4.0);
  expect_mode_after_reset(r, 4.0, "idle");
}

TEST(FaultInjection, ControlStallIsCountedAndStopsAtTheFirstTickAfterIt) {
  const FaultRun r = run("stall", 5.0, 4.0, "control_stall:2.8:0.05:0.05");
  const auto i = expect_reaction(r, "control_stall", 2.8, r.c_fault, "overrun", 2.85, 2.85, 4.0);
  EXPECT_EQ(r.num(i, r.c_overruns), 50.0); // every missed period counted
  // During the stall the robot's own command watchdog stopped the arm: it
  // moved less than 1 mm (0.05 m/s at most for the 10 ms time-out).
  EXPECT_LT(std::abs(r.num(tick(2.849), r.c_pz) - r.num(tick(2.8), r.c_pz)), 1e-3);
  expect_held(r, i + 100, tick(4.0));
}

TEST(FaultInjection, HapticDropoutStopsTeleoperationAndPalpationHoldsF0) {
  const FaultRun r = run("hdrop", 6.0, 5.0, "haptic_dropout:4.0:0.3");
  const auto i = expect_reaction(r, "haptic_dropout", 4.0, r.c_degraded, "haptic_lost", 4.1, 4.099, 5.0);
  EXPECT_EQ(r.str(i - 1, r.c_mode), "teleoperation");
  EXPECT_EQ(r.str(i + 1, r.c_mode), "palpation");
  // Palpation holds F0 (5 N) once the ramp is over, until the reset.
  const int c_fdes = r.t.column("f_des");
  for (std::size_t k = i + 1100; k < tick(5.0); ++k) {
    ASSERT_DOUBLE_EQ(r.num(k, static_cast<std::size_t>(c_fdes)), 5.0) << k;
  }
  // Teleoperation does not come back by itself: the handler is ignored.
  for (std::size_t k = i + 1; k < tick(5.0); ++k) {
    ASSERT_EQ(r.str(k, r.c_mode), "palpation") << k;
  }
}

TEST(FaultInjection, HapticDelayBeyondTheTimeoutIsStaleAtOnce) {
  const FaultRun r = run("hdelay", 6.0, 5.0, "haptic_delay:4.0:0.3:0.15");
  expect_reaction(r, "haptic_delay", 4.0, r.c_degraded, "haptic_lost", 4.0, 4.0, 5.0);
}

// The haptic loop renders the elastogram of the frame two periods back; with
// no new one for rf_timeout_s (0.2 s) the force fades. The last frame before
// the fault is at most 75 ms old when it starts (50 ms latency + a period).
TEST(FaultInjection, RfDropoutFadesTheHapticForce) {
  const FaultRun r = run("rfdrop", 7.5, 7.2, "rf_dropout:6.5:0.3");
  expect_reaction(r, "rf_dropout", 6.5, r.c_degraded, "haptics_faded", 6.5 + 0.2, 6.5 + 0.2 - 0.075, 7.2);
}

TEST(FaultInjection, RfCorruptFramesAreNotPublishedAndTheForceFades) {
  const FaultRun r = run("rfcor", 7.5, 7.2, "rf_corrupt:6.5:0.3");
  const auto i =
      expect_reaction(r, "rf_corrupt", 6.5, r.c_degraded, "haptics_faded", 6.5 + 0.2, 6.5 + 0.2 - 0.075, 7.2);
  // The published frame id stops moving while the frames are corrupt.
  const auto c_frame = static_cast<std::size_t>(r.t.column("frame_id"));
  EXPECT_EQ(r.str(i, c_frame), r.str(tick(6.8), c_frame));
  EXPECT_EQ(r.str(i - 1, r.c_mode), "haptic_feedback");
}

// Run-folder outputs: summary.json holds the metrics (NaN as null),
// report.md the numbers, haptic_positions.csv the Fig. 9 data, and the
// gnuplot figures render from a synthetic telemetry.csv.
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include "palpa/runtime/report.hpp"
#include "palpa/runtime/telemetry.hpp"

using namespace palpa;
using runtime::Phase;
namespace fs = std::filesystem;

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// A fresh, empty folder per test (removed again at the end).
class TempDir {
public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = fs::temp_directory_path() /
            ("palpa_report_" + std::string(info->name()) + "_" + std::to_string(::getpid()));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ignored;
    fs::remove_all(path_, ignored);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  TempDir(TempDir&&) = delete;
  TempDir& operator=(TempDir&&) = delete;
  [[nodiscard]] const fs::path& path() const { return path_; }

private:
  fs::path path_;
};

std::string read_file(const fs::path& f) {
  std::ifstream is(f, std::ios::binary);
  std::ostringstream ss;
  ss << is.rdbuf();
  return ss.str();
}

/// Metrics with known values: approach RMS sqrt(3) / max 2, no teleoperation
/// force sample, one converged stop (ln 20 / 6 s) and one that does not
/// converge, haptic max SD sqrt(61/3) at position 1.
runtime::SessionMetrics make_metrics() {
  runtime::MetricsParams p;
  p.path_positions = 3;
  p.repetitions = 5;
  p.handler_stop_s = {1.0, 3.0};
  runtime::SessionMetrics m(p);
  for (double e : {1.0, -2.0, 2.0}) {
    m.force_sample(Phase::approach, e);
  }
  m.force_sample(Phase::palpation, 0.25);
  m.force_sample(Phase::haptic_feedback, -0.125);
  for (int k = 0; k <= 3500; ++k) {
    const double t = k * 1e-3;
    double e = 0.01;
    if (t >= 3.0) {
      e = 0.01; // never settles after the second stop
    } else if (t >= 1.0) {
      e = 0.01 * std::exp(-6.0 * (t - 1.0));
    }
    m.teleop_sample(t, true, e);
  }
  for (int r = 0; r < 5; ++r) {
    m.haptic_sample(0, r, r + 1.0);
  }
  m.haptic_sample(1, 0, 10.0);
  m.haptic_sample(1, 1, 11.0);
  m.haptic_sample(1, 2, 13.0);
  m.haptic_sample(1, 3, 20.0);
  return m;
}

runtime::ReportData make_data() {
  runtime::ReportData d;
  d.scenario_file = "scenarios/paper.yaml";
  d.seed = 42;
  d.robot = "viper_s850";
  d.simulated_s = 0.4;
  d.wall_s = 0.1;
  d.realtime_paced = false;
  d.stiffness_mode = "online_rls";
  d.stiffness_configured_N_per_m = 1000.0;
  d.stiffness_final_N_per_m = 1480.5;
  d.palpation_period_s = 2.0;
  d.f0_N = 5.0;
  d.delta_f_N = 3.0;
  d.lambda_f_per_s = 15.0;
  d.lambda_te_per_s = 6.0;
  d.calib_mass_kg = 0.412;
  d.calib_com_m = {0.001, -0.002, 0.05};
  d.calib_force_residual_N = 0.03;
  d.calib_poses = 12;
  d.snre = 3.75;
  d.cnr_db = 17.25;
  d.strain_bias = kNaN; // unknown: must become null
  d.strain_rmse = 0.0012;
  d.elasto_frames_scored = 80;
  d.elasto_ms_per_frame = 4.5;
  d.rf_frames = 120;
  d.phases = {{Phase::approach, 0.0, 0.1},
              {Phase::palpation, 0.1, 0.2},
              {Phase::teleoperation, 0.2, 0.3},
              {Phase::haptic_feedback, 0.3, 0.4}};
  d.mode_log = {"t=0.200 s palpation -> teleoperation (button_teleoperation)"};
  d.faults = {"t=0.350 s force sensor spike (injected)"};
  d.degraded = {"t = 0.420 s: haptics_faded"};
  d.snapshots = {{"palpation peak", 0.15, "snapshots/elasto_0150.png"}};
  d.notes = {"T = 2 s: the period the paper uses for the phantom"};
  return d;
}

/// A telemetry.csv as the session writes it: the control columns, then the
/// session's own; path_index/repetition empty outside the haptic path.
void write_synthetic_telemetry(const fs::path& file, bool with_haptic_columns = true, int rows = 400) {
  std::ofstream os(file);
  runtime::write_control_header(os);
  if (with_haptic_columns) {
    os << ",roi_u,roi_v,strain_roi,k_rendered,haptic_fz,frame_id,path_index,repetition,f_true,fault";
  }
  os << '\n';
  for (int k = 0; k < rows; ++k) {
    const double t = k * 1e-3;
    const char* mode = t < 0.2 ? "palpation" : (t < 0.3 ? "teleoperation" : "haptic_feedback");
    const double f_des = 5.0 + 1.5 * std::sin(2.0 * 3.14159 * t / 0.1);
    os << t << ',' << mode << ',' << f_des << ',' << f_des - 0.1 << ",0.001";
    for (int i = 0; i < 6; ++i) {
      os << ',' << 0.001 * i * std::sin(30.0 * t); // vte
    }
    for (int i = 0; i < 6; ++i) {
      os << ',' << 0.002 * (i + 1) * std::cos(30.0 * t); // vp
    }
    for (int i = 0; i < 6; ++i) {
      os << ',' << 0.01 * (i + 1) * std::exp(-20.0 * std::max(t - 0.2, 0.0)); // ete
    }
    os << ",0,0,0.01,1,0,0,0,0,0,0.15,1,0,0,0";
    if (with_haptic_columns) {
      const bool on_path = t >= 0.3;
      const int idx = on_path ? (k - 300) % 3 : -1;
      os << ',' << (on_path ? 0.1 * idx : 0.0) << ',' << (on_path ? 0.2 : 0.0) << ",0.01,1500,"
         << (on_path ? 4.0 + 0.1 * idx : 0.0) << ',' << k / 33 << ',';
      if (on_path) {
        os << idx << ',' << (k - 300) / 3; // path_index, repetition
      } else {
        os << ','; // empty: outside the path
      }
      os << ',' << f_des - 0.05 << ",0";
    }
    os << '\n';
  }
}

bool gnuplot_available() {
  return std::system("gnuplot --version > /dev/null 2>&1") == 0;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return {};
}

/// Sets PATH for the scope of a test (restored after).
class ScopedPath {
public:
  explicit ScopedPath(const std::string& value) : old_(std::getenv("PATH") ? std::getenv("PATH") : "") {
    ::setenv("PATH", value.c_str(), 1);
  }
  ~ScopedPath() { ::setenv("PATH", old_.c_str(), 1); }
  ScopedPath(const ScopedPath&) = delete;
  ScopedPath& operator=(const ScopedPath&) = delete;
  ScopedPath(ScopedPath&&) = delete;
  ScopedPath& operator=(ScopedPath&&) = delete;

private:
  std::string old_;
};
} // namespace

TEST(Report, SummaryJsonHoldsTheMetrics) {
  const TempDir dir;
  const auto m = make_metrics();
  const auto d = make_data();
  const fs::path file = dir.path() / "summary.json";
  runtime::write_summary_json(file, m, d);
  const auto j = nlohmann::json::parse(read_file(file)); // throws if not valid JSON

  EXPECT_NEAR(j.at("force_rms_error_N").at("approach").get<double>(), std::sqrt(3.0), 1e-12);
  EXPECT_DOUBLE_EQ(j.at("force_max_error_N").at("approach").get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(j.at("force_rms_error_N").at("palpation").get<double>(), 0.25);
  EXPECT_DOUBLE_EQ(j.at("force_max_error_N").at("haptic_feedback").get<double>(), 0.125);
  EXPECT_TRUE(j.at("force_rms_error_N").at("teleoperation").is_null()); // no sample
  EXPECT_TRUE(j.at("force_max_error_N").at("teleoperation").is_null());
  EXPECT_EQ(j.at("force_samples").at("approach").get<long>(), 3);

  const auto& conv = j.at("teleop_convergence_s");
  ASSERT_EQ(conv.size(), 2u);
  EXPECT_NEAR(conv[0].get<double>(), std::log(20.0) / 6.0, 1e-3);
  EXPECT_TRUE(conv[1].is_null()); // did not converge: kept, as null
  EXPECT_DOUBLE_EQ(j.at("teleop_stops")[1].at("stop_s").get<double>(), 3.0);

  EXPECT_NEAR(j.at("haptic_max_sd_N").get<double>(), std::sqrt(61.0 / 3.0), 1e-12);
  EXPECT_EQ(j.at("haptic_max_sd_position").get<int>(), 1);
  EXPECT_EQ(j.at("haptic_complete_repetitions").get<int>(), 0);
  EXPECT_DOUBLE_EQ(j.at("snre").get<double>(), 3.75);
  EXPECT_DOUBLE_EQ(j.at("cnr_db").get<double>(), 17.25);
  EXPECT_DOUBLE_EQ(j.at("realtime_factor").get<double>(), 4.0); // 0.4 s simulated in 0.1 s
  EXPECT_TRUE(j.at("strain_bias").is_null());                   // NaN → null
  EXPECT_DOUBLE_EQ(j.at("strain_rmse").get<double>(), 0.0012);

  EXPECT_EQ(j.at("scenario").get<std::string>(), "scenarios/paper.yaml");
  EXPECT_EQ(j.at("seed").get<std::uint64_t>(), 42u);
  EXPECT_EQ(j.at("robot").get<std::string>(), "viper_s850");
  EXPECT_EQ(j.at("stiffness_mode").get<std::string>(), "online_rls");
  EXPECT_DOUBLE_EQ(j.at("stiffness_final_N_per_m").get<double>(), 1480.5);
  EXPECT_DOUBLE_EQ(j.at("calibration").at("com_m")[2].get<double>(), 0.05);
  EXPECT_EQ(j.at("calibration").at("poses").get<int>(), 12);
  EXPECT_EQ(j.at("rf_frames").get<int>(), 120);
  EXPECT_EQ(j.at("elasto_frames_scored").get<int>(), 80);
  EXPECT_EQ(j.at("phases")[2].at("phase").get<std::string>(), "teleoperation");
  EXPECT_EQ(j.at("faults").size(), 1u);
  ASSERT_EQ(j.at("degraded").size(), 1u);
  EXPECT_EQ(j.at("degraded")[0].get<std::string>(), "t = 0.420 s: haptics_faded");
  EXPECT_EQ(j.at("snapshots")[0].at("file").get<std::string>(), "snapshots/elasto_0150.png");
  EXPECT_DOUBLE_EQ(j.at("paper_haptic_max_sd_N").get<double>(), 0.21);
}

TEST(Report, NaNAndZeroWallTimeBecomeNull) {
  const TempDir dir;
  runtime::MetricsParams p;
  p.path_positions = 2;
  p.repetitions = 2;
  const runtime::SessionMetrics empty(p); // no sample at all
  runtime::ReportData d;
  d.wall_s = 0.0;
  d.snre = kNaN;
  d.cnr_db = std::numeric_limits<double>::infinity();
  const fs::path file = dir.path() / "summary.json";
  runtime::write_summary_json(file, empty, d);
  const std::string text = read_file(file);
  EXPECT_EQ(text.find("NaN"), std::string::npos);
  EXPECT_EQ(text.find("nan"), std::string::npos);
  const auto j = nlohmann::json::parse(text);
  EXPECT_TRUE(j.at("realtime_factor").is_null());
  EXPECT_TRUE(j.at("snre").is_null());
  EXPECT_TRUE(j.at("cnr_db").is_null());
  EXPECT_TRUE(j.at("haptic_max_sd_N").is_null());
  EXPECT_EQ(j.at("haptic_max_sd_position").get<int>(), -1);
  for (const char* phase : {"approach", "palpation", "teleoperation", "haptic_feedback"}) {
    EXPECT_TRUE(j.at("force_rms_error_N").at(phase).is_null()) << phase;
  }
  EXPECT_TRUE(j.at("teleop_convergence_s").empty());
}

TEST(Report, MarkdownContainsTheNumbers) {
  const TempDir dir;
  const auto m = make_metrics();
  const auto d = make_data();
  const fs::path file = dir.path() / "report.md";
  runtime::write_report_md(file, m, d, {"fig6_force.png", "fig9_haptic_positions.png"});
  const std::string md = read_file(file);
  const auto has = [&md](const std::string& s) { return md.find(s) != std::string::npos; };
  EXPECT_TRUE(has("scenarios/paper.yaml"));
  EXPECT_TRUE(has("viper_s850"));
  EXPECT_TRUE(has("| approach | 3 | 1.732 | 2 |")) << md;      // RMS sqrt(3), max 2
  EXPECT_TRUE(has("| teleoperation | 0 | n/a | n/a |")) << md; // no sample
  EXPECT_TRUE(has("| 1 | 0.01 | 0.5 |")) << md;                // stop 1: ln(20)/6 ≈ 0.499 → 0.5
  EXPECT_TRUE(has("| 3 | 0.01 | did not converge |")) << md;   // stop 2
  EXPECT_TRUE(has("Maximum SD: 4.509 N at position 1")) << md; // sqrt(61/3)
  EXPECT_TRUE(has("0.21 N"));                                  // the paper's value
  EXPECT_TRUE(has("| 1 | 4 | 13.5 | 10.75 | 14.75 | 4 | 4.509 |")) << md;
  EXPECT_TRUE(has("SNRe over the background: 3.75"));
  EXPECT_TRUE(has("at its depth: 17.25 dB"));
  EXPECT_TRUE(has("realtime factor 4 "));
  EXPECT_TRUE(has("T = 2 s: the period the paper uses"));
  EXPECT_TRUE(has("t=0.200 s palpation -> teleoperation (button_teleoperation)"));
  EXPECT_TRUE(has("- t=0.350 s force sensor spike (injected)"));
  EXPECT_TRUE(has("## Degraded states")) << md;
  EXPECT_TRUE(has("- t = 0.420 s: haptics_faded")) << md;
  EXPECT_TRUE(has("![fig6_force](fig6_force.png)"));
  EXPECT_TRUE(has("![palpation peak (t = 0.15 s)](snapshots/elasto_0150.png)"));
}

// A paced run's tick timing reaches both files; a lock-step run has none
// (null, and no line that would read as a measurement).
TEST(Report, TickTimingOnlyForPacedRuns) {
  const TempDir dir;
  const auto m = make_metrics();
  auto d = make_data();
  const fs::path json = dir.path() / "summary.json";
  const fs::path md = dir.path() / "report.md";
  runtime::write_summary_json(json, m, d);
  runtime::write_report_md(md, m, d, {});
  EXPECT_TRUE(nlohmann::json::parse(read_file(json)).at("tick_timing_us").is_null());
  EXPECT_EQ(read_file(md).find("Control ticks"), std::string::npos);

  d.tick_timing = {true, 35.0, 120.0, 2850.0, 60.0, 410.0, 4125.0, 7, 41, "standby thread on CPU 1"};
  runtime::write_summary_json(json, m, d);
  runtime::write_report_md(md, m, d, {});
  const auto t = nlohmann::json::parse(read_file(json)).at("tick_timing_us");
  EXPECT_DOUBLE_EQ(t.at("work").at("p99").get<double>(), 120.0);
  EXPECT_DOUBLE_EQ(t.at("late").at("max").get<double>(), 4125.0);
  EXPECT_EQ(t.at("late_1ms").get<int>(), 7);
  EXPECT_EQ(t.at("standby_ticks").get<int>(), 41);
  const std::string text = read_file(md);
  EXPECT_NE(
      text.find("work median 35 µs, p99 120 µs, max 2850 µs; woke late by median 60 µs, p99 410 µs, "
                "max 4125 µs; 7 ticks woke 1 ms or more late; 41 ticks run by the standby thread on CPU 1"),
      std::string::npos)
      << text;
}

TEST(Report, MarkdownWithoutHapticSamplesSaysSo) {
  const TempDir dir;
  runtime::MetricsParams p;
  const runtime::SessionMetrics m(p); // 110 positions, never visited
  const fs::path file = dir.path() / "report.md";
  runtime::write_report_md(file, m, make_data(), {});
  const std::string md = read_file(file);
  EXPECT_NE(md.find("No haptic-feedback sample in this run"), std::string::npos) << md;
  EXPECT_EQ(md.find("| position | repetitions |"), std::string::npos); // no table of 110 empty rows
  EXPECT_EQ(md.find("## Figures"), std::string::npos);
}

TEST(Report, HapticPositionsCsv) {
  const TempDir dir;
  const auto h = make_metrics().haptic();
  const fs::path file = dir.path() / "haptic_positions.csv";
  runtime::write_haptic_positions_csv(file, h);
  std::istringstream is(read_file(file));
  std::string line;
  std::vector<std::string> lines;
  while (std::getline(is, line)) {
    lines.push_back(line);
  }
  ASSERT_EQ(lines.size(), 4u);
  EXPECT_EQ(lines[0], "position,mean,q1,q3,iqr,sd,repetitions");
  EXPECT_EQ(lines[1].rfind("0,3,2,4,2,1.58113883,5", 0), 0u) << lines[1];
  EXPECT_EQ(lines[2].rfind("1,13.5,10.75,14.75,4,4.50924975,4", 0), 0u) << lines[2];
  EXPECT_EQ(lines[3], "2,,,,,,0"); // never visited: empty (missing) fields
}

TEST(Report, FiguresRenderFromTelemetry) {
  if (!gnuplot_available()) {
    GTEST_SKIP() << "gnuplot not on PATH (install gnuplot-nox)";
  }
  const TempDir dir;
  write_synthetic_telemetry(dir.path() / "telemetry.csv");
  runtime::write_haptic_positions_csv(dir.path() / "haptic_positions.csv", make_metrics().haptic());
  const auto figs = runtime::write_figures(dir.path(), make_data());
  const std::vector<std::string> expected = {"fig6_force.png", "fig6_velocities.png",
                                             "fig6_teleop_errors.png", "fig7_haptic_force.png",
                                             "fig9_haptic_positions.png"};
  EXPECT_EQ(figs, expected);
  const std::string png_signature = "\x89PNG\r\n\x1a\n";
  for (const std::string& f : figs) {
    const std::string bytes = read_file(dir.path() / f);
    EXPECT_GT(bytes.size(), 5000u) << f; // a rendered 1200x800 plot, not an empty canvas
    EXPECT_EQ(bytes.substr(0, 8), png_signature) << f;
    // The script stays next to the data, to re-render by hand.
    EXPECT_TRUE(fs::exists(dir.path() / fs::path(f).replace_extension(".gp"))) << f;
  }
}

TEST(Report, FiguresFromARelativeRunDir) {
  if (!gnuplot_available()) {
    GTEST_SKIP() << "gnuplot not on PATH (install gnuplot-nox)";
  }
  const TempDir dir;
  fs::create_directories(dir.path() / "run");
  write_synthetic_telemetry(dir.path() / "run" / "telemetry.csv");
  const fs::path cwd = fs::current_path();
  fs::current_path(dir.path());
  std::vector<std::string> figs;
  const std::string msg = error_of([&] { figs = runtime::write_figures("run", make_data()); });
  fs::current_path(cwd);
  EXPECT_EQ(msg, "");
  EXPECT_EQ(figs.size(), 4u); // no haptic_positions.csv: no fig9
  EXPECT_TRUE(fs::exists(dir.path() / "run" / "fig6_force.png"));
}

TEST(Report, FiguresWithoutDataAreNotMade) {
  if (!gnuplot_available()) {
    GTEST_SKIP() << "gnuplot not on PATH (install gnuplot-nox)";
  }
  const TempDir dir;
  write_synthetic_telemetry(dir.path() / "telemetry.csv", /*with_haptic_columns=*/false);
  auto d = make_data();
  d.phases = {{Phase::palpation, 0.0, 0.4}}; // no teleoperation, no haptic phase
  const auto figs = runtime::write_figures(dir.path(), d);
  EXPECT_EQ(figs, (std::vector<std::string>{"fig6_force.png", "fig6_velocities.png"}));
}

// Long runs are decimated in the scripts (gnuplot `every N`) so that each
// curve has at most 20 000 points; a window plot counts only its rows.
TEST(Report, LongTelemetryIsDecimatedPerWindow) {
  const TempDir dir;
  write_synthetic_telemetry(dir.path() / "telemetry.csv", true, 60000); // 60 s at 1 kHz
  auto d = make_data();
  d.phases = {{Phase::palpation, 0.0, 20.0},
              {Phase::teleoperation, 20.0, 30.0},
              {Phase::haptic_feedback, 30.0, 60.0}};
  // A stand-in gnuplot that only creates the PNG each script names, to read the scripts fast.
  const fs::path bin = dir.path() / "bin";
  fs::create_directories(bin);
  {
    std::ofstream fake(bin / "gnuplot");
    fake << "#!/bin/sh\nout=$(sed -n \"s/^set output '\\(.*\\)'$/\\1/p\" \"$1\")\nprintf fake > \"$out\"\n";
  }
  fs::permissions(bin / "gnuplot", fs::perms::owner_all);
  const ScopedPath path(bin.string() + ":/usr/bin:/bin");
  const auto figs = runtime::write_figures(dir.path(), d);
  ASSERT_EQ(figs.size(), 4u);
  EXPECT_NE(read_file(dir.path() / "fig6_force.gp").find("EVERY = 'every 3'"),
            std::string::npos); // 60000 rows
  EXPECT_NE(read_file(dir.path() / "fig6_velocities.gp").find("EVERY = 'every 3'"), std::string::npos);
  EXPECT_NE(read_file(dir.path() / "fig6_teleop_errors.gp").find("EVERY = ''"),
            std::string::npos); // 10 000 rows
  EXPECT_NE(read_file(dir.path() / "fig7_haptic_force.gp").find("EVERY = 'every 2'"),
            std::string::npos); // 30 000
  EXPECT_NE(read_file(dir.path() / "fig6_force.gp").find("'telemetry.csv' @EVERY using 't':'f_des'"),
            std::string::npos);
}

TEST(Report, MissingTelemetryIsNamed) {
  const TempDir dir;
  const std::string msg = error_of([&] { (void)runtime::write_figures(dir.path(), make_data()); });
  EXPECT_NE(msg.find((dir.path() / "telemetry.csv").string()), std::string::npos) << msg;
}

TEST(Report, MissingColumnIsNamed) {
  const TempDir dir;
  write_synthetic_telemetry(dir.path() / "telemetry.csv", /*with_haptic_columns=*/false);
  // A haptic phase but no haptic columns: the column and the file are named.
  const std::string msg = error_of([&] { (void)runtime::write_figures(dir.path(), make_data()); });
  EXPECT_NE(msg.find("telemetry.csv"), std::string::npos) << msg;
  EXPECT_NE(msg.find("'haptic_fz'"), std::string::npos) << msg;
}

TEST(Report, GnuplotFailureNamesScriptStatusAndStderr) {
  const TempDir dir;
  write_synthetic_telemetry(dir.path() / "telemetry.csv");
  const fs::path bin = dir.path() / "bin";
  fs::create_directories(bin);
  {
    std::ofstream fake(bin / "gnuplot");
    fake << "#!/bin/sh\necho 'line 3: boom' >&2\nexit 3\n";
  }
  fs::permissions(bin / "gnuplot", fs::perms::owner_all);
  const ScopedPath path(bin.string());
  const std::string msg = error_of([&] { (void)runtime::write_figures(dir.path(), make_data()); });
  EXPECT_NE(msg.find("fig6_force.gp"), std::string::npos) << msg;
  EXPECT_NE(msg.find("exit status 3"), std::string::npos) << msg;
  EXPECT_NE(msg.find("line 3: boom"), std::string::npos) << msg;
}

TEST(Report, GnuplotNotOnPathIsExplained) {
  const TempDir dir;
  write_synthetic_telemetry(dir.path() / "telemetry.csv");
  const fs::path empty = dir.path() / "empty_bin";
  fs::create_directories(empty);
  const ScopedPath path(empty.string());
  const std::string msg = error_of([&] { (void)runtime::write_figures(dir.path(), make_data()); });
  EXPECT_NE(msg.find("gnuplot not on PATH"), std::string::npos) << msg;
  EXPECT_NE(msg.find("fig6_force.gp"), std::string::npos) << msg;
}

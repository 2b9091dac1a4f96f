#include "palpa/runtime/report.hpp"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string_view>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

extern char** environ; // POSIX: the environment gnuplot inherits (PATH, fonts)

namespace palpa::runtime {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json; // keys in the order written, for a readable summary

namespace {

constexpr std::string_view kTelemetryFile = "telemetry.csv";
constexpr std::string_view kHapticPositionsFile = "haptic_positions.csv";
// One size for every figure, as the issue asks (and readable in a report).
constexpr std::string_view kTerminal = "pngcairo size 1200,800 noenhanced font ',11'";
// Points per curve above which rows are decimated (gnuplot `every N`): a
// 190 s run logged at 1 kHz takes ~20 s per six-curve figure in full, and
// 20 000 points are still ~16 per pixel column of a 1200 px plot (only
// single-tick spikes can fall between the rows kept).
constexpr double kMaxPointsPerCurve = 20000.0;
constexpr std::array<Phase, kPhaseCount> kPhases = {Phase::approach, Phase::palpation, Phase::teleoperation,
                                                    Phase::haptic_feedback};

std::ofstream open_for_writing(const fs::path& file) {
  std::ofstream os(file);
  if (!os) {
    throw std::runtime_error("report: cannot open " + file.string() +
                             " for writing: " + std::strerror(errno));
  }
  return os;
}

void finish(std::ofstream& os, const fs::path& file) {
  os.flush();
  if (!os) {
    throw std::runtime_error("report: writing " + file.string() + " failed");
  }
}

/// JSON number, or null for NaN/inf (JSON has no NaN; null reads back as "unknown").
Json num(double v) {
  return std::isfinite(v) ? Json(v) : Json(nullptr);
}

/// Markdown number with `digits` significant digits, "n/a" when unknown.
std::string md(double v, int digits = 4) {
  return std::isfinite(v) ? fmt::format("{:.{}g}", v, digits) : std::string("n/a");
}

// ---------------------------------------------------------------------------
// CSV helpers (the files palpa itself writes: no quoting, header row first)

std::vector<std::string> split_csv_line(std::string_view line) {
  if (!line.empty() && line.back() == '\r') {
    line.remove_suffix(1);
  }
  std::vector<std::string> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = line.find(',', start);
    out.emplace_back(
        line.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start));
    if (comma == std::string_view::npos) {
      return out;
    }
    start = comma + 1;
  }
}

struct TelemetryInfo {
  std::vector<std::string> header;
  long rows = 0; ///< data rows
  double t_first_s = 0.0;
  double t_last_s = 0.0;
};

/// Header, row count and time span of telemetry.csv (`t` is its first column).
TelemetryInfo scan_telemetry(const fs::path& file) {
  std::ifstream is(file);
  if (!is) {
    throw std::runtime_error("report: cannot read " + file.string() + ": " + std::strerror(errno));
  }
  std::string line;
  if (!std::getline(is, line)) {
    throw std::runtime_error("report: " + file.string() + " is empty: expected a header row");
  }
  TelemetryInfo info;
  info.header = split_csv_line(line);
  if (info.header.empty() || info.header[0] != "t") {
    throw std::runtime_error("report: " + file.string() + ": expected 't' as the first column, got '" +
                             (info.header.empty() ? std::string() : info.header[0]) + "'");
  }
  while (std::getline(is, line)) {
    if (line.empty()) {
      continue;
    }
    const double t = std::strtod(line.c_str(), nullptr);
    if (info.rows == 0) {
      info.t_first_s = t;
    }
    info.t_last_s = t;
    ++info.rows;
  }
  return info;
}

/// `EVERY = '...'` line: decimation so that the rows inside [t0, t1] give at
/// most kMaxPointsPerCurve points (rows are evenly spaced in time).
std::string every_line(const TelemetryInfo& info, double t0_s, double t1_s) {
  const double span_s = info.t_last_s - info.t_first_s;
  double rows_in_window = static_cast<double>(info.rows);
  if (span_s > 0.0) {
    const double window_s = std::min(t1_s, info.t_last_s) - std::max(t0_s, info.t_first_s);
    rows_in_window *= std::clamp(window_s / span_s, 0.0, 1.0);
  }
  const long n = std::max(1L, static_cast<long>(std::ceil(rows_in_window / kMaxPointsPerCurve)));
  return n > 1 ? fmt::format("EVERY = 'every {}' # plot every {}th row (edit to '' for all rows)\n", n, n)
               : std::string("EVERY = '' # all rows\n");
}

void require_columns(const fs::path& file, const std::vector<std::string>& header,
                     const std::vector<std::string>& needed, std::string_view figure) {
  for (const std::string& c : needed) {
    if (std::find(header.begin(), header.end(), c) == header.end()) {
      throw std::runtime_error("report: " + file.string() + " has no column '" + c + "' (needed by " +
                               std::string(figure) + ")");
    }
  }
}

bool has_column(const std::vector<std::string>& header, std::string_view c) {
  return std::find(header.begin(), header.end(), c) != header.end();
}

/// True if haptic_positions.csv has a position with a mean (a plottable point).
bool haptic_positions_plottable(const fs::path& file) {
  std::ifstream is(file);
  if (!is) {
    return false;
  }
  std::string line;
  if (!std::getline(is, line)) {
    return false;
  }
  const std::vector<std::string> header = split_csv_line(line);
  const auto it = std::find(header.begin(), header.end(), "mean");
  if (it == header.end()) {
    throw std::runtime_error("report: " + file.string() + " has no column 'mean' (needed by fig9)");
  }
  const auto col = static_cast<std::size_t>(it - header.begin());
  while (std::getline(is, line)) {
    const std::vector<std::string> f = split_csv_line(line);
    if (col < f.size() && !f[col].empty()) {
      return true;
    }
  }
  return false;
}

// ---------------------------------------------------------------------------
// gnuplot

std::string gnuplot_preamble(std::string_view title, std::string_view png) {
  return fmt::format(
      "# {} -- written by palpa (runtime/report.cpp).\n"
      "# Re-render in this folder with: gnuplot <this file>\n"
      "set terminal {}\n"
      "set output '{}'\n"
      "set datafile separator ','\n" // empty fields (path_index outside the path) read as missing
      "set grid\n"
      "set key outside right top\n"
      "set title '{}'\n"
      "set xlabel 't (s)'\n",
      title, kTerminal, png, title);
}

/// Shaded, labelled phase windows behind the curves (Fig. 6's strips).
std::string phase_objects(const std::vector<PhaseWindow>& phases) {
  static constexpr std::array<std::string_view, kPhaseCount> colours = {"#bbbbbb", "#9ecae1", "#a1d99b",
                                                                        "#fdae6b"};
  std::string s;
  int id = 1;
  for (const PhaseWindow& w : phases) {
    if (!(std::isfinite(w.start_s) && std::isfinite(w.end_s) && w.end_s > w.start_s)) {
      continue;
    }
    const auto c = static_cast<std::size_t>(w.phase) < kPhaseCount ? static_cast<std::size_t>(w.phase) : 0;
    s += fmt::format("set object {} rect from first {:.9g}, graph 0 to first {:.9g}, graph 1 behind "
                     "fc rgb '{}' fs transparent solid 0.25 noborder\n",
                     id, w.start_s, w.end_s, colours[c]);
    s += fmt::format("set label {} '{}' at first {:.9g}, graph 0.98 left front offset 0.3,0\n", id,
                     to_string(w.phase), w.start_s);
    ++id;
  }
  return s;
}

/// [min start, max end] of the windows of `phase`; false if there is none.
bool phase_range(const std::vector<PhaseWindow>& phases, Phase phase, double& start_s, double& end_s) {
  bool any = false;
  for (const PhaseWindow& w : phases) {
    if (w.phase != phase || !(std::isfinite(w.start_s) && std::isfinite(w.end_s) && w.end_s > w.start_s)) {
      continue;
    }
    start_s = any ? std::min(start_s, w.start_s) : w.start_s;
    end_s = any ? std::max(end_s, w.end_s) : w.end_s;
    any = true;
  }
  return any;
}

std::string six_columns_multiplot(std::string_view prefix, std::string_view lin_label,
                                  std::string_view ang_label, std::string_view what) {
  // Translational and angular parts have different units: one panel each.
  // Fixed margins so both panels share one time axis whatever the tick labels.
  std::string s = "set multiplot layout 2,1\nset lmargin at screen 0.08\nset rmargin at screen 0.80\n";
  s += fmt::format("set ylabel '{}'\n", lin_label);
  s += fmt::format("plot 'telemetry.csv' @EVERY using 't':'{0}0' with lines title '{0}0 ({1} x)', \\\n"
                   "     '' @EVERY using 't':'{0}1' with lines title '{0}1 ({1} y)', \\\n"
                   "     '' @EVERY using 't':'{0}2' with lines title '{0}2 ({1} z)'\n",
                   prefix, what);
  s += "unset title\n";
  s += fmt::format("set ylabel '{}'\n", ang_label);
  s += fmt::format("plot 'telemetry.csv' @EVERY using 't':'{0}3' with lines title '{0}3 ({1} about x)', \\\n"
                   "     '' @EVERY using 't':'{0}4' with lines title '{0}4 ({1} about y)', \\\n"
                   "     '' @EVERY using 't':'{0}5' with lines title '{0}5 ({1} about z)'\n",
                   prefix, what);
  s += "unset multiplot\n";
  return s;
}

std::string read_text(const fs::path& file) {
  std::ifstream is(file);
  std::ostringstream ss;
  ss << is.rdbuf();
  return ss.str();
}

/// Runs `gnuplot <script>` with run_dir as working directory (the scripts
/// name their data relative to it); throws naming the script on failure.
void run_gnuplot(const fs::path& run_dir_given, const std::string& script) {
  // Absolute: the child opens the log after its chdir.
  const fs::path run_dir = fs::absolute(run_dir_given);
  const fs::path log = run_dir / (script + ".stderr");
  const std::string dir = run_dir.string();
  const std::string log_s = log.string();
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addchdir_np(&actions, dir.c_str());
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 2, log_s.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  std::string arg0 = "gnuplot";
  std::string arg1 = script;
  std::array<char*, 3> argv = {arg0.data(), arg1.data(), nullptr};
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, "gnuplot", &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) {
    throw std::runtime_error("report: cannot run gnuplot for " + (run_dir / script).string() + ": " +
                             std::strerror(rc) +
                             (rc == ENOENT ? " (gnuplot not on PATH; install gnuplot-nox)" : ""));
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) {
      throw std::runtime_error("report: waiting for gnuplot on " + (run_dir / script).string() + ": " +
                               std::strerror(errno));
    }
  }
  const std::string err = read_text(log);
  std::error_code ignored;
  fs::remove(log, ignored);
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) {
    return;
  }
  const std::string how = WIFEXITED(status) ? "exit status " + std::to_string(WEXITSTATUS(status))
                                            : "signal " + std::to_string(WTERMSIG(status));
  throw std::runtime_error("report: gnuplot failed on " + (run_dir / script).string() + " (" + how +
                           "): " + err);
}

/// The haptic section's first paragraph: the maximum SD and the passivity observer.
std::string haptic_summary_sentence(const HapticStats& h, const PassivityStats& ps) {
  return fmt::format("**Maximum SD: {} N at position {}** (paper: {} N over 50 repetitions, Sec. IV-B). "
                     "Passivity observer over haptic feedback: lowest E_obs {} J; the passivity controller "
                     "added damping on {} of {} ticks.",
                     md(h.max_sd_N), h.max_sd_position, md(kPaperHapticMaxSd_N), md(ps.min_energy_J, 6),
                     ps.damping_ticks, ps.samples);
}

} // namespace

double realtime_factor(const ReportData& d) noexcept {
  return d.wall_s > 0.0 ? d.simulated_s / d.wall_s : std::numeric_limits<double>::quiet_NaN();
}

// ---------------------------------------------------------------------------
// summary.json

void write_summary_json(const fs::path& file, const SessionMetrics& m, const ReportData& d) {
  Json j;
  j["scenario"] = d.scenario_file;
  j["seed"] = d.seed;
  j["robot"] = d.robot;
  j["simulated_s"] = num(d.simulated_s);
  j["wall_s"] = num(d.wall_s);
  j["realtime_factor"] = num(realtime_factor(d));
  j["realtime_paced"] = d.realtime_paced;

  Json rms = Json::object();
  Json max = Json::object();
  Json samples = Json::object();
  for (Phase p : kPhases) {
    const ForceErrorStats s = m.force(p);
    const std::string name(to_string(p));
    rms[name] = num(s.rms_N);
    max[name] = num(s.max_N);
    samples[name] = s.samples;
  }
  j["force_rms_error_N"] = rms;
  j["force_max_error_N"] = max;
  j["force_samples"] = samples;

  Json conv = Json::array();
  Json stops = Json::array();
  for (const auto& r : m.convergence().results()) {
    conv.push_back(num(r.convergence_s));
    stops.push_back({{"stop_s", num(r.stop_s)},
                     {"error_at_stop", num(r.error_at_stop)},
                     {"convergence_s", num(r.convergence_s)}});
  }
  j["teleop_convergence_s"] = conv;
  j["teleop_stops"] = stops;
  j["teleop_stops_skipped"] = m.convergence().skipped();
  j["teleop_converged_fraction"] = m.params().converged_fraction;
  j["paper_teleop_convergence_s"] = kPaperTeleopConvergence_s;

  const HapticStats h = m.haptic();
  j["haptic_max_sd_N"] = num(h.max_sd_N);
  j["haptic_max_sd_position"] = h.max_sd_position;
  j["haptic_complete_repetitions"] = h.complete_repetitions;
  j["haptic_path_positions"] = m.params().path_positions;
  j["haptic_repetitions"] = m.params().repetitions;
  j["paper_haptic_max_sd_N"] = kPaperHapticMaxSd_N;
  j["haptic_energy_min_J"] = num(m.passivity().min_energy_J);
  j["haptic_damping_ticks"] = m.passivity().damping_ticks;

  j["stiffness_mode"] = d.stiffness_mode;
  j["stiffness_configured_N_per_m"] = num(d.stiffness_configured_N_per_m);
  j["stiffness_final_N_per_m"] = num(d.stiffness_final_N_per_m);
  j["palpation_period_s"] = num(d.palpation_period_s);
  j["f0_N"] = num(d.f0_N);
  j["delta_f_N"] = num(d.delta_f_N);
  j["lambda_f_per_s"] = num(d.lambda_f_per_s);
  j["lambda_te_per_s"] = num(d.lambda_te_per_s);
  j["calibration"] = {{"mass_kg", num(d.calib_mass_kg)},
                      {"com_m", {num(d.calib_com_m[0]), num(d.calib_com_m[1]), num(d.calib_com_m[2])}},
                      {"force_residual_N", num(d.calib_force_residual_N)},
                      {"poses", d.calib_poses}};
  j["snre"] = num(d.snre);
  j["cnr_db"] = num(d.cnr_db);
  j["strain_bias"] = num(d.strain_bias);
  j["strain_rmse"] = num(d.strain_rmse);
  j["strain_nrmse"] = num(d.strain_nrmse);
  j["truth_snre"] = num(d.truth_snre);
  j["truth_cnr_db"] = num(d.truth_cnr_db);
  j["elasto_frames_scored"] = d.elasto_frames_scored;
  j["elasto_ms_per_frame"] = num(d.elasto_ms_per_frame);
  j["rf_frames"] = d.rf_frames;
  j["telemetry_rows_written"] = d.telemetry_rows_written;
  j["telemetry_rows_dropped"] = d.telemetry_rows_dropped;
  j["telemetry_recorder_waits"] = d.telemetry_recorder_waits;
  {
    Json missed = Json::object();
    long total = 0;
    for (std::size_t c = 0; c < kOverrunCauseCount; ++c) {
      missed[to_string(static_cast<OverrunCause>(c))] = d.missed_periods_by_cause[c];
      total += d.missed_periods_by_cause[c];
    }
    missed["total"] = total;
    j["missed_periods"] = missed;
  }
  if (d.tick_timing.paced) {
    const ReportData::TickTiming& tt = d.tick_timing;
    j["tick_timing_us"] = {
        {"work", {{"p50", num(tt.work_p50_us)}, {"p99", num(tt.work_p99_us)}, {"max", num(tt.work_max_us)}}},
        {"late", {{"p50", num(tt.late_p50_us)}, {"p99", num(tt.late_p99_us)}, {"max", num(tt.late_max_us)}}},
        {"late_1ms", tt.late_1ms},
        {"standby_ticks", tt.standby_ticks}};
  } else {
    j["tick_timing_us"] = nullptr;
  }

  Json phases = Json::array();
  for (const PhaseWindow& w : d.phases) {
    phases.push_back({{"phase", to_string(w.phase)}, {"start_s", num(w.start_s)}, {"end_s", num(w.end_s)}});
  }
  j["phases"] = phases;
  j["mode_log"] = d.mode_log;
  j["faults"] = d.faults;
  j["degraded"] = d.degraded;
  Json snaps = Json::array();
  for (const SnapshotInfo& s : d.snapshots) {
    snaps.push_back({{"label", s.label}, {"t_s", num(s.t_s)}, {"file", s.file}});
  }
  j["snapshots"] = snaps;
  j["notes"] = d.notes;
  Json writers = Json::array();
  for (const hw::WriterStats& w : d.writers) {
    writers.push_back({{"name", w.name},
                       {"written", w.written},
                       {"dropped", w.dropped},
                       {"superseded", w.superseded},
                       {"write_errors", w.write_errors},
                       {"max_write_us", num(w.max_write_us)},
                       {"max_queue_us", num(w.max_queue_us)},
                       {"max_write_cpu_us", num(w.max_write_cpu_us)},
                       {"slow_writes", w.slow_writes},
                       {"realtime", w.realtime}});
  }
  j["publishers"] = writers;

  std::ofstream os = open_for_writing(file);
  os << j.dump(2) << '\n';
  finish(os, file);
}

// ---------------------------------------------------------------------------
// report.md

namespace {

/// A section of lines: "## title", then `empty` if there are none, else the
/// preface and the lines, as a code block or as a list; a blank line after.
std::string list_section(const std::string& title, const std::vector<std::string>& items, const char* empty,
                         const std::vector<std::string>& preface, bool code_block) {
  std::string r = "## " + title + "\n\n";
  if (items.empty()) {
    r += empty;
    r += '\n';
  } else {
    for (const std::string& s : preface) {
      r += s + '\n';
    }
    r += code_block ? "```\n" : "";
    for (const std::string& s : items) {
      r += (code_block ? "" : "- ") + s + '\n';
    }
    r += code_block ? "```\n" : "";
  }
  return r; // line() adds the blank line
}

} // namespace

void write_report_md(const fs::path& file, const SessionMetrics& m, const ReportData& d,
                     const std::vector<std::string>& figures) {
  std::string r;
  const auto line = [&r](const std::string& s) {
    r += s;
    r += '\n';
  };
  line("# palpa sim report");
  line("");
  line("## Setup");
  line("");
  line(fmt::format("- Scenario: `{}`", d.scenario_file));
  line(fmt::format("- Robot: {}; seed: {}", d.robot, d.seed));
  line(fmt::format("- Simulated {} s in {} s wall time: realtime factor {} ({})", md(d.simulated_s),
                   md(d.wall_s), md(realtime_factor(d), 3),
                   d.realtime_paced ? "paced to real time" : "as fast as possible"));
  line(fmt::format("- Palpation (Eq. 1): f0 = {} N, ΔF = {} N, T = {} s; gains λ_f = {} /s, λ_te = {} /s",
                   md(d.f0_N), md(d.delta_f_N), md(d.palpation_period_s), md(d.lambda_f_per_s),
                   md(d.lambda_te_per_s)));
  line(fmt::format("- Contact stiffness: {} (configured {} N/m, final {} N/m)", d.stiffness_mode,
                   md(d.stiffness_configured_N_per_m), md(d.stiffness_final_N_per_m)));
  line(
      fmt::format("- Gravity/bias calibration: {} poses, mass {} kg, CoM ({}, {}, {}) m, force residual {} N",
                  d.calib_poses, md(d.calib_mass_kg), md(d.calib_com_m[0]), md(d.calib_com_m[1]),
                  md(d.calib_com_m[2]), md(d.calib_force_residual_N)));
  line(fmt::format("- Telemetry rows: {} written, {} dropped (the recorder's queue was full: a paced loop "
                   "never waits for the disk), {} waits for room (lock-step only)",
                   d.telemetry_rows_written, d.telemetry_rows_dropped, d.telemetry_recorder_waits));
  {
    const auto& missed = d.missed_periods_by_cause;
    const auto at = [&missed](OverrunCause c) { return missed[static_cast<std::size_t>(c)]; };
    line(fmt::format("- Missed control periods by cause: {} in contact, {} moving (these count towards "
                     "SafeStop), {} idle (robot still, out of contact: jitter, counted only)",
                     at(OverrunCause::in_contact), at(OverrunCause::moving), at(OverrunCause::idle)));
  }
  if (d.tick_timing.paced) {
    const ReportData::TickTiming& tt = d.tick_timing;
    line(fmt::format(
        "- Control ticks (paced, 5 µs bins): work median {:.0f} µs, p99 {:.0f} µs, max {:.0f} µs; "
        "woke late by median {:.0f} µs, p99 {:.0f} µs, max {:.0f} µs; {} ticks woke 1 ms or more late; "
        "{} ticks run by the {}",
        tt.work_p50_us, tt.work_p99_us, tt.work_max_us, tt.late_p50_us, tt.late_p99_us, tt.late_max_us,
        tt.late_1ms, tt.standby_ticks, tt.standby));
  }
  for (const std::string& n : d.notes) {
    line("- " + n);
  }
  line("");

  if (!d.phases.empty()) {
    line("## Phases");
    line("");
    line("| phase | start (s) | end (s) |");
    line("|---|---:|---:|");
    for (const PhaseWindow& w : d.phases) {
      line(fmt::format("| {} | {} | {} |", to_string(w.phase), md(w.start_s, 6), md(w.end_s, 6)));
    }
    line("");
  }

  line("## Force tracking");
  line("");
  line("e_f = f_meas − f_des per control tick.");
  line("");
  line("| phase | ticks | RMS error (N) | max error (N) |");
  line("|---|---:|---:|---:|");
  for (Phase p : kPhases) {
    const ForceErrorStats s = m.force(p);
    line(fmt::format("| {} | {} | {} | {} |", to_string(p), s.samples, md(s.rms_N), md(s.max_N)));
  }
  line("");

  line("## Teleoperation convergence");
  line("");
  line(fmt::format("Time after each handler stop until ‖e_te‖ < {} × its value at the stop; "
                   "paper: ~{} s (Sec. IV-A).",
                   md(m.params().converged_fraction), md(kPaperTeleopConvergence_s)));
  line("");
  const auto stops = m.convergence().results();
  if (stops.empty()) {
    line("No handler stop measured.");
  } else {
    line("| stop (s) | ‖e_te‖ at stop | convergence (s) |");
    line("|---:|---:|---:|");
    for (const auto& s : stops) {
      line(fmt::format("| {} | {} | {} |", md(s.stop_s, 6), md(s.error_at_stop),
                       std::isfinite(s.convergence_s) ? md(s.convergence_s)
                                                      : std::string("did not converge")));
    }
  }
  if (m.convergence().skipped() > 0) {
    line("");
    line(fmt::format("{} stop(s) skipped (‖e_te‖ at the stop < {}, or teleoperation inactive).",
                     m.convergence().skipped(), md(m.params().min_error_at_stop)));
  }
  line("");

  const HapticStats h = m.haptic();
  line("## Haptic feedback reproducibility");
  line("");
  line(fmt::format("Force rendered per ROI path position over the repetitions (one value per position and "
                   "repetition: its mean while the ROI is there); SD with n − 1, quartiles by linear "
                   "interpolation (type 7). {} of {} repetitions complete.",
                   h.complete_repetitions, m.params().repetitions));
  line("");
  const bool any_haptic = std::any_of(h.positions.begin(), h.positions.end(),
                                      [](const PositionStats& p) { return p.repetitions > 0; });
  if (!any_haptic) {
    line(fmt::format("No haptic-feedback sample in this run (paper: maximum SD {} N over 50 repetitions).",
                     md(kPaperHapticMaxSd_N)));
    line("");
  } else {
    line(haptic_summary_sentence(h, m.passivity()));
    line("");
    line("| position | repetitions | mean (N) | Q1 (N) | Q3 (N) | IQR (N) | SD (N) |");
    line("|---:|---:|---:|---:|---:|---:|---:|");
    for (std::size_t i = 0; i < h.positions.size(); ++i) {
      const PositionStats& p = h.positions[i];
      line(fmt::format("| {} | {} | {} | {} | {} | {} | {} |", i, p.repetitions, md(p.mean_N), md(p.q1_N),
                       md(p.q3_N), md(p.iqr_N), md(p.sd_N)));
    }
    line("");
  }

  line("## Elastogram quality");
  line("");
  line(fmt::format("Against the simulator's true strain as the RF images it, over {} scored frames ({} RF "
                   "frames in all; release pairs scored as compressions):",
                   d.elasto_frames_scored, d.rf_frames));
  line("");
  line(fmt::format("- SNRe over the background: {} (the true strain's own: {})", md(d.snre),
                   md(d.truth_snre)));
  line(fmt::format(
      "- CNRe, each inclusion against the tissue beside it at its depth: {} dB (the true strain's "
      "own: {} dB)",
      md(d.cnr_db), md(d.truth_cnr_db)));
  line(fmt::format("- strain bias: {}, strain RMSE: {}", md(d.strain_bias), md(d.strain_rmse)));
  line(fmt::format("- normalised RMS error, RMS(estimate - truth) / RMS(truth) over every scored point: {}",
                   md(d.strain_nrmse)));
  line(fmt::format("- elastography time: {} ms per frame", md(d.elasto_ms_per_frame)));
  line("");

  line(list_section("Mode log", d.mode_log, "(empty)", {}, true));
  line(list_section("Faults", d.faults, "None.", {}, false));
  line(list_section(
      "Degraded states", d.degraded, "None.",
      {"Latched until the operator's reset (README \"Safety and fault injection\"): `haptic_lost` stops",
       "teleoperation and the haptic force, `haptics_faded` fades the haptic force out.", ""},
      false));
  if (!figures.empty()) {
    line("## Figures");
    line("");
    for (const std::string& f : figures) {
      line(fmt::format("![{}]({})", fs::path(f).stem().string(), f));
      line("");
    }
  }
  if (!d.snapshots.empty()) {
    line("## Snapshots");
    line("");
    for (const SnapshotInfo& s : d.snapshots) {
      line(fmt::format("![{} (t = {} s)]({})", s.label, md(s.t_s, 6), s.file));
      line("");
    }
  }

  std::ofstream os = open_for_writing(file);
  os << r;
  finish(os, file);
}

// ---------------------------------------------------------------------------
// haptic_positions.csv

void write_haptic_positions_csv(const fs::path& file, const HapticStats& h) {
  const auto field = [](double v) { return std::isfinite(v) ? fmt::format("{:.9g}", v) : std::string(); };
  std::string s = "position,mean,q1,q3,iqr,sd,repetitions\n";
  for (std::size_t i = 0; i < h.positions.size(); ++i) {
    const PositionStats& p = h.positions[i];
    s += fmt::format("{},{},{},{},{},{},{}\n", i, field(p.mean_N), field(p.q1_N), field(p.q3_N),
                     field(p.iqr_N), field(p.sd_N), p.repetitions);
  }
  std::ofstream os = open_for_writing(file);
  os << s;
  finish(os, file);
}

// ---------------------------------------------------------------------------
// figures

std::vector<std::string> write_figures(const fs::path& run_dir, const ReportData& d) {
  const fs::path telemetry = run_dir / kTelemetryFile;
  if (!fs::exists(telemetry)) {
    throw std::runtime_error("report: " + telemetry.string() + " not found: the figures are drawn from it");
  }
  const TelemetryInfo info = scan_telemetry(telemetry);
  const std::vector<std::string>& header = info.header;
  const std::string every_all = every_line(info, info.t_first_s, info.t_last_s);

  struct Figure {
    std::string name; // without extension
    std::string body;
  };
  std::vector<Figure> figs;

  // Fig. 6a: desired (Eq. 1) and measured force, phases shaded.
  {
    require_columns(telemetry, header, {"t", "f_des", "f_meas"}, "fig6_force");
    std::string s = gnuplot_preamble("Force: desired (Eq. 1) and measured (Fig. 6a)", "fig6_force.png");
    s += every_all + phase_objects(d.phases);
    s += "set ylabel 'force along y_cp (N)'\n";
    s += "plot 'telemetry.csv' @EVERY using 't':'f_des' with lines lw 2 title 'f_des', \\\n"
         "     '' @EVERY using 't':'f_meas' with lines title 'f_meas'";
    if (has_column(header, "f_true")) {
      s += ", \\\n     '' @EVERY using 't':'f_true' with lines dt 2 title 'f_true (simulator)'";
    }
    s += "\n";
    figs.push_back({"fig6_force", s});
  }
  // Fig. 6b: probe velocity v_p (Eq. 11).
  {
    require_columns(telemetry, header, {"t", "vp_0", "vp_1", "vp_2", "vp_3", "vp_4", "vp_5"},
                    "fig6_velocities");
    std::string s = gnuplot_preamble("Probe velocity v_p (Fig. 6b)", "fig6_velocities.png");
    s += every_all + phase_objects(d.phases);
    s += six_columns_multiplot("vp_", "v (m/s)", "ω (rad/s)", "v_p");
    figs.push_back({"fig6_velocities", s});
  }
  // Fig. 6c: teleoperation error e_te over the teleoperation window.
  double t0 = 0.0;
  double t1 = 0.0;
  if (phase_range(d.phases, Phase::teleoperation, t0, t1)) {
    require_columns(telemetry, header, {"t", "ete_0", "ete_1", "ete_2", "ete_3", "ete_4", "ete_5"},
                    "fig6_teleop_errors");
    std::string s = gnuplot_preamble("Teleoperation error e_te (Fig. 6c)", "fig6_teleop_errors.png");
    s += every_line(info, t0, t1) + fmt::format("set xrange [{:.9g}:{:.9g}]\n", t0, t1);
    s += six_columns_multiplot("ete_", "translation (m)", "rotation θu (rad)", "e_te");
    figs.push_back({"fig6_teleop_errors", s});
  }
  // Fig. 7: rendered force while the ROI moves along the path.
  if (phase_range(d.phases, Phase::haptic_feedback, t0, t1)) {
    require_columns(telemetry, header, {"t", "haptic_fz", "roi_u", "roi_v"}, "fig7_haptic_force");
    std::string s =
        gnuplot_preamble("Haptic feedback force and ROI position (Fig. 7)", "fig7_haptic_force.png");
    s += every_line(info, t0, t1) + fmt::format("set xrange [{:.9g}:{:.9g}]\n", t0, t1);
    s += "set ylabel 'rendered force haptic_fz (N)'\n"
         "set y2label 'ROI centre (RF pixels: roi_u scan line, roi_v sample)'\n"
         "set y2tics\n"
         "set key outside top center horizontal\n" // the right margin holds the y2 axis
         "set ytics nomirror\n"
         "plot 'telemetry.csv' @EVERY using 't':'haptic_fz' axes x1y1 with lines lw 2 title 'haptic_fz', \\\n"
         "     '' @EVERY using 't':'roi_u' axes x1y2 with lines title 'roi_u', \\\n"
         "     '' @EVERY using 't':'roi_v' axes x1y2 with lines title 'roi_v'\n";
    figs.push_back({"fig7_haptic_force", s});
  }
  // Fig. 9: per-position mean with the interquartile range.
  if (haptic_positions_plottable(run_dir / kHapticPositionsFile)) {
    std::string s = gnuplot_preamble("Haptic force per path position over the repetitions (Fig. 9)",
                                     "fig9_haptic_positions.png");
    s += "set xlabel 'path position'\n"
         "set offsets 1, 1, graph 0.05, graph 0.05\n" // keep the first and last error bars off the frame

         "set ylabel 'rendered force (N)'\n"
         "plot 'haptic_positions.csv' using 'position':'mean':'q1':'q3' with yerrorbars pt 7 ps 0.6 "
         "title 'mean, bars Q1..Q3', \\\n"
         "     '' using 'position':'mean' with lines notitle\n";
    figs.push_back({"fig9_haptic_positions", s});
  }

  std::vector<std::string> made;
  for (const Figure& f : figs) {
    const std::string script = f.name + ".gp";
    const fs::path script_path = run_dir / script;
    {
      std::ofstream os = open_for_writing(script_path);
      os << f.body;
      finish(os, script_path);
    }
    const std::string png = f.name + ".png";
    std::error_code ignored;
    fs::remove(run_dir / png, ignored); // so a stale PNG cannot pass for this run's
    run_gnuplot(run_dir, script);
    if (!fs::exists(run_dir / png) || fs::file_size(run_dir / png) == 0) {
      throw std::runtime_error("report: gnuplot ran " + script_path.string() + " but made no " +
                               (run_dir / png).string());
    }
    made.push_back(png);
  }
  return made;
}

} // namespace palpa::runtime

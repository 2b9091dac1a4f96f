#pragma once
/// @file
/// The run folder's outputs once a session is over: summary.json (machine
/// readable), report.md (for a human), haptic_positions.csv (Fig. 9 data)
/// and the figures (gnuplot scripts next to the data, rendered to PNG).
/// Not real-time: everything here allocates, does I/O and throws
/// std::runtime_error naming the file on failure.

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "palpa/hw/device.hpp"
#include "palpa/runtime/session_metrics.hpp"
#include "palpa/runtime/supervisor.hpp"

namespace palpa::runtime {

struct PhaseWindow {
  Phase phase = Phase::approach;
  double start_s = 0.0;
  double end_s = 0.0;
};

struct SnapshotInfo {
  std::string label;
  double t_s = 0.0;
  std::string file; ///< relative to the run dir; a PNG made by the session
};

/// Everything about a run that SessionMetrics does not accumulate. Numbers
/// that are unknown may be NaN: they become null in JSON and "n/a" in Markdown.
struct ReportData {
  std::string scenario_file;
  std::uint64_t seed = 0;
  std::string robot; ///< e.g. "viper_s850"
  double simulated_s = 0.0;
  double wall_s = 0.0; ///< realtime_factor = simulated_s / wall_s
  bool realtime_paced = false;
  std::string stiffness_mode; ///< "configured" or "online_rls"
  double stiffness_configured_N_per_m = 0.0;
  double stiffness_final_N_per_m = 0.0;
  double palpation_period_s = 0.0;
  double f0_N = 0.0;
  double delta_f_N = 0.0;
  double lambda_f_per_s = 0.0;
  double lambda_te_per_s = 0.0;
  // gravity/bias calibration run at start-up
  double calib_mass_kg = 0.0;
  std::array<double, 3> calib_com_m{};
  double calib_force_residual_N = 0.0;
  int calib_poses = 0;
  // elastogram quality against the simulator's truth, over the frames scored
  double snre = 0.0;
  double cnr_db = 0.0;
  double strain_bias = 0.0;
  double strain_rmse = 0.0;
  /// mean over the scored frames of RMS(estimate - truth) / RMS(truth)
  /// (elasto::TruthComparison::nrmse)
  double strain_nrmse = 0.0;
  double truth_snre = 0.0;   ///< the truth's own SNRe (background), beside snre
  double truth_cnr_db = 0.0; ///< the truth's own CNR, beside cnr_db (same frames)
  int elasto_frames_scored = 0;
  double elasto_ms_per_frame = 0.0;
  int rf_frames = 0;
  long telemetry_rows_written = 0;   ///< rows in telemetry.csv
  long telemetry_rows_dropped = 0;   ///< rows the recorder's queue could not take (never blocks the loop)
  long telemetry_recorder_waits = 0; ///< lock-step: times the loop waited for room (paced runs never wait)
  std::array<long, kOverrunCauseCount> missed_periods_by_cause{}; ///< by OverrunCause (supervisor.hpp)
  /// Paced runs (ProductTimeline::tick_work_us/tick_late_us), µs: each
  /// tick's work and how late it woke; median, p99, max. paced false: a
  /// lock-step run, no figures.
  struct TickTiming {
    bool paced = false;
    double work_p50_us = 0.0, work_p99_us = 0.0, work_max_us = 0.0;
    double late_p50_us = 0.0, late_p99_us = 0.0, late_max_us = 0.0;
    std::uint64_t late_1ms = 0; ///< ticks that woke 1 ms or more late
    long standby_ticks = 0;     ///< ticks the standby thread ran (paced_ticker.hpp)
    std::string standby;        ///< the standby thread's cores and delay, or why there is none
  } tick_timing;
  std::vector<PhaseWindow> phases;
  std::vector<std::string> mode_log; ///< "t=13.002 s palpation -> teleoperation (button_teleoperation)"
  std::vector<std::string>
      faults; ///< SafeStop entries, "t = 7.538 s: force_stale -> safe_stop"; empty = none
  std::vector<std::string> degraded; ///< degraded states latched, "t = 7.538 s: haptics_faded"; empty = none
  std::vector<SnapshotInfo> snapshots;
  std::vector<std::string> notes;       ///< free lines (e.g. why T was chosen)
  std::vector<hw::WriterStats> writers; ///< the devices' outgoing streams (palpa run; empty in palpa sim)
};

/// simulated_s / wall_s, NaN when wall_s is not > 0.
[[nodiscard]] double realtime_factor(const ReportData& d) noexcept;

/// summary.json. Keys: force_rms_error_N, force_max_error_N, force_samples
/// (objects by phase name, null for a phase without sample),
/// teleop_convergence_s (list, null = did not converge), haptic_max_sd_N,
/// haptic_max_sd_position, haptic_complete_repetitions, snre, cnr_db,
/// strain_nrmse, truth_snre, truth_cnr_db,
/// realtime_factor, publishers (ReportData::writers: name, written, dropped,
/// write_errors, max_write_us, max_queue_us, slow_writes, realtime),
/// tick_timing_us (ReportData::TickTiming: work and late {p50, p99, max},
/// late_1ms, standby_ticks; null in lock-step),
/// the ReportData fields under their own names, and the
/// paper's reference values (paper_*). Every NaN/inf is written as null.
void write_summary_json(const std::filesystem::path& file, const SessionMetrics& m, const ReportData& d);

/// report.md; `figures` are PNG names relative to the report's folder (as
/// returned by write_figures), linked as images.
void write_report_md(const std::filesystem::path& file, const SessionMetrics& m, const ReportData& d,
                     const std::vector<std::string>& figures);

/// Header `position,mean,q1,q3,iqr,sd,repetitions`, one row per path
/// position (0-based, as logged); forces in N; NaN fields are left empty.
void write_haptic_positions_csv(const std::filesystem::path& file, const HapticStats& h);

/// Writes one gnuplot script per figure into `run_dir` (fig6_force.gp, ...,
/// re-runnable there with `gnuplot fig6_force.gp`) and runs `gnuplot` (from
/// PATH) in `run_dir`; returns the PNG file names made, relative to run_dir.
/// Reads run_dir/telemetry.csv (columns by name, see telemetry.hpp and the
/// session's extra columns); fig9 also needs run_dir/haptic_positions.csv
/// (write_haptic_positions_csv first). Figures whose data is absent are not
/// made: fig6_teleop_errors without a teleoperation window in d.phases,
/// fig7 without a haptic_feedback window, fig9 without haptic_positions.csv
/// or without a position that has a mean.
/// Throws std::runtime_error naming the file if telemetry.csv is missing or
/// lacks a needed column, or naming the script with gnuplot's exit status
/// and stderr if gnuplot fails or is not on PATH.
std::vector<std::string> write_figures(const std::filesystem::path& run_dir, const ReportData& d);

} // namespace palpa::runtime

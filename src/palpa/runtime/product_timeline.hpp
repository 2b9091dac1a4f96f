#pragma once
/// @file
/// The product's timeline, one for every world it runs in: `palpa sim` (the
/// simulated world, session.hpp) and `palpa run` (real-clock devices,
/// product_session.hpp) put the same ProductTimeline on their devices.
///
/// Each control period, in this order: the controlled stop (SIGINT), real-time
/// pacing against the wall clock (a tick that starts a period or more late has
/// missed those periods: overruns for the supervisor), the world's tick
/// (TimelineWorld::advance: a simulated world injects its faults and advances
/// its physics; real devices: nothing), the imaging pipeline at each frame
/// boundary (the newest frame of hw::UltrasoundScanner::latest handed to the
/// pipeline, its published elastogram to the haptic loop), a stalled control
/// thread if the world injects one, then the product's step (ControlLoop),
/// the observers, the metrics and the telemetry row.
///
/// What belongs to the world (TimelineWorld): the device clock, faults,
/// physics, the RF worker of a simulated scanner, the truth (scoring, the
/// true force in the telemetry), the scripted operator's path state. The
/// product's timeline owns the pacing, the frame boundaries, the imaging
/// stages' hand-over, the recorder, the metrics and the phase log.
///
/// Lock-step (realtime false): each imaging stage is waited for at the frame
/// boundary where its result is due (deterministic). Real time: a stage still
/// busy is not waited for (the control loop never waits for imaging): the
/// frame is dropped and counted.

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "palpa/elasto/bmode.hpp"
#include "palpa/elasto/overlay.hpp"
#include "palpa/elasto/scan_convert.hpp"
#include "palpa/hw/interfaces.hpp"
#include "palpa/runtime/control_loop.hpp"
#include "palpa/runtime/faults.hpp"
#include "palpa/runtime/imaging.hpp"
#include "palpa/runtime/paced_ticker.hpp"
#include "palpa/runtime/phase_log.hpp"
#include "palpa/runtime/realtime.hpp"
#include "palpa/runtime/recorder.hpp"
#include "palpa/runtime/report.hpp"
#include "palpa/runtime/session.hpp"
#include "palpa/runtime/session_metrics.hpp"
#include "palpa/runtime/telemetry.hpp"
#include "palpa/util/fixed_histogram.hpp"

namespace palpa::runtime {

class ModulusStage;
struct ProductSetup;

/// The control loop's configuration from the product's sections, the probe's
/// start pose (the stiffness estimate's axis: y_cp there) and the start-up
/// calibration.
[[nodiscard]] ProductConfig product_config(const ProductSetup& p, const geometry::Matrix4& br_M_cp_start,
                                           const control::GravityCalibration& calib);

/// The haptic ROI starts on the central scan line, `roi_start_depth_m` below the apex.
[[nodiscard]] ImagingGeometry imaging_geometry(double roi_start_depth_m, const io::RfFrame& tpl,
                                               const io::FloatMap& strain);

/// What one tick of the world tells the product's timeline: a simulated
/// world's truth; real devices know none (NaN, no fault injected).
struct WorldTick {
  double f_true_N = std::numeric_limits<double>::quiet_NaN();
  FaultMask injected = 0;
};

/// The world a ProductTimeline runs in: hooks on the control thread (noexcept,
/// non-blocking unless lock-step asks a stage to finish). The defaults are
/// those of real devices: nothing to simulate, nothing to score.
class TimelineWorld {
public:
  TimelineWorld() = default;
  TimelineWorld(const TimelineWorld&) = delete;
  TimelineWorld& operator=(const TimelineWorld&) = delete;
  TimelineWorld(TimelineWorld&&) = delete;
  TimelineWorld& operator=(TimelineWorld&&) = delete;
  virtual ~TimelineWorld() = default;

  /// The device clock at timeline time t, s (a simulated clock: clock0 + t;
  /// real devices: the monotonic clock now).
  [[nodiscard]] virtual double clock(double t) noexcept = 0;
  /// Before the first tick: the first frame boundary (a simulated scanner
  /// skips the frames of the calibration).
  virtual void start(double /*first_frame_clock_s*/) noexcept {}
  /// The world's part of tick `tick` (before the frame boundary).
  virtual WorldTick advance(long /*tick*/, double /*t*/, double /*clock_s*/) noexcept { return {}; }
  /// At a frame boundary, first: collects a simulated scanner's frame if
  /// ready (lock-step: waits for it). True while the world's frame is still
  /// being made (none is taken at this boundary).
  virtual bool collect_frame(bool /*realtime*/) noexcept { return false; }
  /// The frame the product just handed to the imaging pipeline as `push_index`
  /// (the measured force, the measured probe pose br_M_cp and the control
  /// mode of the last control tick).
  virtual void frame_taken(std::uint64_t /*push_index*/, double /*f_meas_N*/,
                           const geometry::Matrix4& /*br_M_cp*/, Mode /*mode*/) noexcept {}
  /// A snapshot was requested at this boundary (mode name).
  virtual void snapshot_requested(double /*t*/, const char* /*mode*/) noexcept {}
  /// At a frame boundary, last: the world starts making the frame due at `frame_clock_s`.
  virtual void next_frame(double /*frame_clock_s*/) noexcept {}
  /// True when the world stalls the control thread at t (an injected fault).
  [[nodiscard]] virtual bool stalled(double /*t*/) noexcept { return false; }
  /// The supervisor's output of this tick (a world that injected a fault times the reaction).
  virtual void reacted(long /*tick*/, const SupervisorOutput& /*so*/) noexcept {}
  /// The scripted haptic path's position and repetition at t (−1: none).
  virtual void path_state(double /*t*/, int& index, int& repetition) const noexcept {
    index = -1;
    repetition = -1;
  }
  /// The operator script's time at timeline time t: the clock the metrics'
  /// handler stops are on. A simulated world's script runs on the timeline
  /// (t); real devices scored against a script shift it by the alignment on
  /// the handler's buttons (−inf before it: no stop reached).
  [[nodiscard]] virtual double script_time(double t) const noexcept { return t; }
  /// RF frames the world's scanner made (−1: unknown, the timeline counts the frames it took).
  [[nodiscard]] virtual int rf_frames() const noexcept { return -1; }
  /// After the last tick: finishes the world's work in flight.
  virtual void finish() {}
};

/// The scenario's snapshots: B-mode with the strain overlay (and the ROI in
/// haptic feedback) as PNG, rendered on the imaging thread from the first
/// published elastogram after each requested time.
class SnapshotWriter final : public ImagingObserver {
public:
  SnapshotWriter(std::filesystem::path run_dir, const io::RfFrame& tpl, const io::FloatMap& strain_tpl);

  /// Control thread, while the imaging stage is idle. `roi_w_lines` 0: no ROI.
  void request(double t, const char* label, double u, double v, double w_lines, double h_samples);
  void on_frame(const ImagingFrame& f) override;
  std::vector<SnapshotInfo> snapshots;

private:
  void outline(elasto::RgbImage& img) const;

  std::filesystem::path dir_;
  const elasto::BmodeParams bp_{};
  elasto::BmodeWorkspace bmode_;
  const elasto::ScanConvertParams scp_{0.2e-3};
  const elasto::ScanConverter conv_b_, conv_s_;
  bool pending_ = false;
  double t_ = 0.0, u_ = 0.0, v_ = 0.0, w_ = 0.0, h_ = 0.0;
  const char* label_ = "";
};

/// The product timeline's own parameters.
struct TimelineSetup {
  double rate_hz = 1000.0;   ///< control period 1/rate_hz
  long ticks = 0;            ///< ticks to run (std::numeric_limits<long>::max(): until stopped)
  long log_every = 10;       ///< a telemetry row every log_every ticks
  double frame_period_s = 0; ///< imaging frame boundaries (the scanner's frame period)
  std::vector<double> snapshot_times_s;
  MetricsParams metrics{};
  /// Timeline time the operator asks for palpation (the phase log's oscillation start).
  double palpation_start_s = 0.0;
  bool realtime = false;
  RealtimeParams realtime_params{};
  RecorderParams recorder{};
  std::filesystem::path telemetry_file;
  std::string label = "sim"; ///< prefix of the progress lines
};

/// What the product runs on besides the loop: the imaging pipeline and the
/// scanner (both null: no imaging), snapshots, the live modulus stage.
struct TimelineParts {
  ImagingPipeline* imaging = nullptr;
  hw::UltrasoundScanner* scanner = nullptr;
  SnapshotWriter* snapshots = nullptr;
  ModulusStage* modulus = nullptr;
};

/// 5 µs bins up to 20 ms (util/fixed_histogram.hpp).
class TickHistogram : public util::FixedHistogram<4000> {
public:
  TickHistogram() noexcept : FixedHistogram(5.0) {}
};

class ProductTimeline final : private TickBody {
public:
  /// `op`: the operator unless an observer provides one.
  ProductTimeline(TimelineSetup setup, const SessionOptions& opt, TimelineWorld& world, ControlLoop& loop,
                  TimelineParts parts, OperatorPort& op);
  ProductTimeline(const ProductTimeline&) = delete;
  ProductTimeline& operator=(const ProductTimeline&) = delete;
  ProductTimeline(ProductTimeline&&) = delete;
  ProductTimeline& operator=(ProductTimeline&&) = delete;
  ~ProductTimeline() override = default;

  /// Runs the timeline: paced, on this thread and the ticker's standby
  /// (paced_ticker.hpp); lock-step, on this thread.
  void run();

  // Results.
  [[nodiscard]] long tick() const noexcept { return tick_; }
  [[nodiscard]] bool interrupted() const noexcept { return interrupted_; }
  [[nodiscard]] double wall_s() const noexcept { return wall_s_; }
  [[nodiscard]] std::chrono::steady_clock::time_point wall0() const noexcept { return wall0_; }
  [[nodiscard]] TelemetryRecorder& telemetry() noexcept { return telemetry_; }
  [[nodiscard]] const TelemetryRecorder& telemetry() const noexcept { return telemetry_; }
  [[nodiscard]] const PhaseLog& phases() const noexcept { return phase_log_; }
  [[nodiscard]] const RealtimeResult& realtime_result() const noexcept { return rt_; }
  [[nodiscard]] const SessionMetrics& metrics() const noexcept { return metrics_; }
  [[nodiscard]] long frames_taken() const noexcept { return frames_taken_; }
  /// Paced runs: each tick's work, from its start to its end (the world's
  /// devices read, the frame boundary, the control step, the observers), µs.
  [[nodiscard]] const TickHistogram& tick_work_us() const noexcept { return work_us_; }
  /// Paced runs: how late each tick started after its due time, µs (the
  /// scheduler's latency, and the catch-up of ticks after a late one).
  [[nodiscard]] const TickHistogram& tick_late_us() const noexcept { return late_us_; }
  [[nodiscard]] const PacedTicker& ticker() const noexcept { return ticker_; }
  long elasto_skipped = 0; ///< realtime: frame boundaries where elastography was still busy

private:
  bool tick(const PacedTick& timing) override;
  void frame_boundary(double t, double clock);
  void record(double t, const WorldTick& w, const TickOutput& lo, int path_index, int repetition);
  void progress(double t, Mode mode, double f_meas);
  void log_row() noexcept;
  [[nodiscard]] bool oscillation_started(double t) const noexcept;
  /// Rows are kept while every observer wants them (the console's record switch).
  [[nodiscard]] bool recording() const noexcept;

  TimelineSetup s_;
  const SessionOptions& opt_;
  TimelineWorld& world_;
  ControlLoop& loop_;
  TimelineParts parts_;
  OperatorPort& default_op_;
  const std::vector<SessionObserver*>& obs_;
  double dt_;
  SessionMetrics metrics_;
  TelemetryRecorder telemetry_;
  PhaseLog phase_log_;
  RealtimeResult rt_;
  SessionTelemetry row_;
  geometry::Matrix4 last_br_M_cp_ = geometry::Matrix4::Identity(); ///< the last tick's measured pose
  const haptics::Elastogram* elastogram_ = nullptr;
  haptics::Elastogram with_modulus_{}; ///< the elastogram and the latest modulus map
  std::size_t next_snapshot_ = 0;
  double next_frame_clock_ = std::numeric_limits<double>::infinity();
  std::uint64_t last_frame_id_ = 0;
  long tick_ = 0, stalled_ticks_ = 0, missed_periods_ = 0, frames_taken_ = 0;
  bool interrupted_ = false;
  double last_progress_ = -1e9; // a first line at t = 0
  std::chrono::steady_clock::time_point wall0_{};
  OperatorPort* console_op_ = nullptr; ///< an observer's operator port, if one has it
  PacedTicker ticker_;
  TickHistogram work_us_, late_us_;
  double wall_s_ = 0.0;
};

/// The product's part of report.md and summary.json, from the loop and its
/// timeline: controller and stiffness, the start-up calibration, phases,
/// telemetry counts, missed periods by cause, the mode log, the faults.
void product_report(const ControlLoop& loop, const ProductTimeline& timeline, bool online_stiffness,
                    const control::GravityCalibration& calib, ReportData& d);

} // namespace palpa::runtime

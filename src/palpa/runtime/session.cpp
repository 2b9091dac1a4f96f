#include "palpa/runtime/session.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <memory>
#include <stdexcept>
#include <thread>
#include <utility>

#include <fmt/format.h>

#include "palpa/elasto/bmode.hpp"
#include "palpa/elasto/metrics.hpp"
#include "palpa/elasto/overlay.hpp"
#include "palpa/elasto/scan_convert.hpp"
#include "palpa/runtime/control_loop.hpp"
#include "palpa/runtime/imaging.hpp"
#include "palpa/runtime/modulus_report.hpp"
#include "palpa/runtime/modulus_stage.hpp"
#include "palpa/runtime/phase_log.hpp"
#include "palpa/runtime/product_timeline.hpp"
#include "palpa/runtime/realtime.hpp"
#include "palpa/runtime/recorder.hpp"
#include "palpa/runtime/report.hpp"
#include "palpa/runtime/rf_recorder.hpp"
#include "palpa/runtime/session_metrics.hpp"
#include "palpa/runtime/sim_world.hpp"
#include "palpa/runtime/telemetry.hpp"

namespace palpa::runtime {

using geometry::Vector6;
using WallClock = std::chrono::steady_clock;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// --seed and --duration into the configuration; throws on a bad duration.
void apply_options(SessionConfig& cfg, const SessionOptions& opt) {
  if (opt.seed) {
    cfg.seed = *opt.seed;
    cfg.world.scenario.rf.seed = *opt.seed;
  }
  if (opt.duration_s) {
    if (!(std::isfinite(*opt.duration_s) && *opt.duration_s > 0.0)) {
      throw std::invalid_argument(fmt::format("--duration {}: expected a duration > 0 s", *opt.duration_s));
    }
    cfg.duration_s = std::min(cfg.duration_s, *opt.duration_s);
  }
}

/// Per injected fault: when it began, the supervisor's first reaction, the
/// peak true force from its start to the end of the run.
class FaultReactions {
public:
  explicit FaultReactions(const FaultSchedule& f) : faults_(f), r_(f.entries().size()) {}
  void start(long tick, double t, double f_true) noexcept {
    for (std::size_t i = 0; i < r_.size(); ++i) {
      auto& r = r_[i];
      if (r.start_tick < 0 && t >= faults_.entries()[i].start_s) {
        r.start_tick = tick;
      }
      if (r.start_tick >= 0) {
        r.peak_f_true_N = std::max(r.peak_f_true_N, f_true);
      }
    }
  }
  void react(long tick, const SupervisorOutput& so) noexcept {
    const char* state = so.safe_stop ? to_string(so.fault) : degraded_name(so);
    for (auto& r : r_) {
      if (r.start_tick >= 0 && r.reaction_tick < 0 && *state != '\0') {
        r.reaction_tick = tick;
        r.reaction = state;
      }
    }
  }
  void notes(std::vector<std::string>& out) const;

private:
  struct Reaction {
    long start_tick = -1;
    long reaction_tick = -1;
    const char* reaction = "";
    double peak_f_true_N = 0.0;
  };
  const FaultSchedule& faults_;
  std::vector<Reaction> r_;
};

void FaultReactions::notes(std::vector<std::string>& out) const {
  for (std::size_t i = 0; i < r_.size(); ++i) {
    const FaultSpec& f = faults_.entries()[i];
    const Reaction& r = r_[i];
    const std::string mag =
        magnitude_unit(f.type).empty() ? "" : fmt::format(" {} {}", f.magnitude, magnitude_unit(f.type));
    out.push_back(fmt::format(
        "injected {}{} on [{:.3f}, {:.3f}) s: {}; peak true force from its start {:.2f} N", to_string(f.type),
        mag, f.start_s, f.start_s + f.duration_s,
        r.start_tick < 0      ? std::string("never reached")
        : r.reaction_tick < 0 ? std::string("no supervisor reaction")
                              : fmt::format("{} after {} ticks", r.reaction, r.reaction_tick - r.start_tick),
        r.peak_f_true_N));
  }
}

/// The simulated world's part of the product timeline (product_timeline.hpp):
/// faults into the devices, physics, the scanner's RF worker, the truth of
/// each frame taken (scoring, the RF recording, the modulus snapshots), the
/// scripted operator, the injected control stall.
class SimHooks final : public TimelineWorld {
public:
  SimHooks(const SessionConfig& cfg, const SessionOptions& opt, SimWorld& world, TruthScorer& scorer,
           RfRecordingObserver* rf_rec, ModulusSnapshots* modulus_snaps)
      : world_(world), scorer_(scorer), rf_rec_(rf_rec), modulus_snaps_(modulus_snaps),
        reactions_(world.faults()), scripted_(cfg.world.timeline),
        dt_(1.0 / cfg.product.controller.palpation.rate_hz), clock0_(world.clock0()) {
    // The simulated hand moves the haptic device unless the console's handler replaces it.
    move_hand_ = std::none_of(opt.observers.begin(), opt.observers.end(),
                              [](SessionObserver* o) { return o->haptic_device() != nullptr; });
  }
  [[nodiscard]] double clock(double t) noexcept override { return clock0_ + t; }
  void start(double first_frame_clock_s) noexcept override {
    world_.scanner().skip_until(first_frame_clock_s);
  }
  WorldTick advance(long tick, double t, double clock_s) noexcept override {
    // Injected faults act inside the simulated devices (faults.hpp); then the
    // world's physics and the devices' new samples.
    WorldTick w;
    w.injected = world_.faults().active_mask(t);
    world_.inject(t);
    w.f_true_N = world_.advance(clock_s, move_hand_);
    watchdog_ticks += world_.command_timed_out() ? 1 : 0;
    reactions_.start(tick, t, w.f_true_N);
    return w;
  }
  bool collect_frame(bool realtime) noexcept override {
    if (world_.rf_pending() && (!realtime || !world_.rf_busy())) {
      world_.rf_collect();
    }
    return world_.rf_pending();
  }
  void frame_taken(std::uint64_t push_index, double f_meas_N, const geometry::Matrix4& /*br_M_cp*/,
                   Mode mode) noexcept override {
    scorer_.taken(push_index, world_.last_frame());
    if (modulus_snaps_ != nullptr) {
      modulus_snaps_->taken(push_index, world_.last_frame(), mode);
    }
    if (rf_rec_ != nullptr) { // the pose at the frame's acquisition (the world knows it)
      rf_rec_->taken(push_index, world_.br_M_ph() * world_.last_frame().ph_M_cp.matrix(), f_meas_N);
    }
  }
  void snapshot_requested(double t, const char* mode) noexcept override {
    if (modulus_snaps_ != nullptr) {
      modulus_snaps_->request(t, mode);
    }
  }
  void next_frame(double frame_clock_s) noexcept override {
    if (world_.rf_pending()) {
      ++rf_skipped;
    } else {
      world_.rf_start(frame_clock_s);
    }
  }
  [[nodiscard]] bool stalled(double t) noexcept override {
    const FaultSpec* stall = world_.faults().active(FaultType::control_stall, t);
    return stall != nullptr &&
           std::fmod(t - stall->start_s, stall->magnitude + dt_) < stall->magnitude - 0.5 * dt_;
  }
  void reacted(long tick, const SupervisorOutput& so) noexcept override { reactions_.react(tick, so); }
  void path_state(double t, int& index, int& repetition) const noexcept override {
    world_.script().path_state(t, index, repetition);
  }
  [[nodiscard]] int rf_frames() const noexcept override { return world_.rf_frames(); }
  void finish() override {
    if (world_.rf_pending()) {
      world_.rf_collect();
    }
  }

  [[nodiscard]] OperatorPort& scripted_operator() noexcept { return scripted_; }
  [[nodiscard]] const FaultReactions& reactions() const noexcept { return reactions_; }
  long watchdog_ticks = 0; ///< ticks the robot's command watchdog held the arm
  long rf_skipped = 0;     ///< realtime: boundaries where RF synthesis was still busy

private:
  SimWorld& world_;
  TruthScorer& scorer_;
  RfRecordingObserver* rf_rec_;
  ModulusSnapshots* modulus_snaps_;
  FaultReactions reactions_;
  ScriptedOperatorPort scripted_;
  double dt_, clock0_;
  bool move_hand_ = true;
};

/// The product timeline of a simulated session: the scenario's duration,
/// snapshots, operator timeline (for the metrics and the phase log).
TimelineSetup sim_timeline_setup(const SessionConfig& cfg, const SessionOptions& opt, SimWorld& world) {
  TimelineSetup s;
  const double rate = cfg.product.controller.palpation.rate_hz;
  s.rate_hz = rate;
  // A console session without --duration runs until stopped.
  s.ticks =
      std::isfinite(cfg.duration_s) ? std::lround(cfg.duration_s * rate) : std::numeric_limits<long>::max();
  s.log_every = opt.log_every_tick ? 1 : std::max(1L, std::lround(cfg.product.log_period_s * rate));
  s.frame_period_s = world.scanner().frame_period_s();
  s.snapshot_times_s = cfg.snapshot_times_s;
  s.metrics.handler_stop_s = cfg.handler_stops_s();
  s.metrics.path_positions = cfg.world.timeline.haptic_path.positions;
  s.metrics.repetitions = cfg.world.timeline.haptic_path.repetitions;
  s.palpation_start_s = cfg.world.timeline.palpation_start_s;
  s.realtime = opt.realtime;
  s.realtime_params = cfg.product.realtime;
  s.recorder = cfg.product.recorder;
  s.telemetry_file = opt.out_dir / "telemetry.csv";
  s.label = "sim";
  return s;
}

/// Everything of the run but the per-tick metrics, for summary.json and report.md.
struct RunFacts {
  const SessionConfig& cfg;
  const SimWorld& world;
  const ImagingPipeline& imaging;
  const ControlLoop& loop;
  const TruthScorer& scorer;
  const ProductTimeline& timeline;
  const SimHooks& hooks;
  const control::GravityCalibration& calib;
  double setup_s, calibration_wall_s, simulated_s, frame_period_s;
};

ReportData report_data(const RunFacts& f) {
  const SessionConfig& cfg = f.cfg;
  const TruthScorer& sc = f.scorer;
  ReportData d;
  product_report(f.loop, f.timeline, cfg.product.online_stiffness, f.calib, d);
  d.scenario_file = cfg.source.string();
  d.seed = cfg.seed;
  d.robot = f.world.kinematics().name();
  d.simulated_s = f.simulated_s;
  d.realtime_paced = false;
  d.snre = sc.n > 0 ? sc.snre_sum / sc.n : kNaN;
  d.cnr_db = sc.n_cnr > 0 ? sc.cnr_sum / sc.n_cnr : kNaN;
  d.strain_bias = sc.n > 0 ? sc.bias_sum / sc.n : kNaN;
  d.strain_rmse = sc.n > 0 ? sc.rmse_sum / sc.n : kNaN;
  d.strain_nrmse = sc.truth_sq_sum > 0.0 ? std::sqrt(sc.error_sq_sum / sc.truth_sq_sum) : kNaN;
  d.truth_snre = sc.n_truth_snre > 0 ? sc.truth_snre_sum / sc.n_truth_snre : kNaN;
  d.truth_cnr_db = sc.n_truth_cnr > 0 ? sc.truth_cnr_sum / sc.n_truth_cnr : kNaN;
  d.elasto_frames_scored = sc.n;
  d.elasto_ms_per_frame = f.imaging.mean_ms_per_frame();
  d.rf_frames = f.world.rf_frames();
  return d;
}

void add_notes(const RunFacts& f, bool realtime, ReportData& d) {
  const ProductTimeline& tl = f.timeline;
  const SimHooks& hooks = f.hooks;
  const double frame_period = f.frame_period_s;
  d.notes.push_back(
      fmt::format("set-up (URDF, IK, scatterers, FEM, FFT plans, LUTs): {:.2f} s wall, before the "
                  "simulated clock starts",
                  f.setup_s));
  d.notes.push_back(fmt::format(
      "gravity/bias calibration at start-up: {} static poses in {:.2f} s simulated, {:.2f} s wall "
      "(not logged, not in the real-time factor)",
      f.calib.samples, f.world.clock0(), f.calibration_wall_s));
  d.notes.push_back(
      fmt::format("FEM solves: {} (the section is re-solved when the probe moves by more than {} "
                  "m laterally or {} rad)",
                  f.world.solves(), f.cfg.world.scenario.fem.resolve_lateral_threshold_m,
                  f.cfg.world.scenario.fem.resolve_angle_threshold_rad));
  d.notes.push_back(fmt::format("wall time per RF frame: synthesis {:.1f} ms, elastography {:.1f} ms (mean; "
                                "each on its own thread)",
                                f.world.rf_ms_per_frame(), d.elasto_ms_per_frame));
  d.notes.push_back(fmt::format("elastogram latency to the haptic loop: {:.0f} ms (two frame periods)",
                                2000.0 * frame_period));
  d.notes.push_back(fmt::format("elastograms not published (valid fraction under {}): {}; smallest valid "
                                "fraction published: {:.2f}",
                                f.cfg.product.elasto.min_valid_fraction, f.imaging.rejected(),
                                f.imaging.min_published_valid()));
  d.notes.push_back(
      fmt::format("control periods missed: {}; robot command watchdog holding the arm: {} ticks",
                  f.loop.supervisor().last().total_overruns, hooks.watchdog_ticks));
  d.notes.push_back(realtime ? tl.realtime_result().describe()
                             : std::string("real time: lock-step run, not requested"));
  if (realtime) {
    d.notes.push_back(fmt::format("real time: frame boundaries with RF synthesis still busy (frame dropped): "
                                  "{}; with elastography still busy: {}",
                                  hooks.rf_skipped, tl.elasto_skipped));
    const int nice_error = f.world.rf_nice_error();
    d.notes.push_back(
        nice_error == 0
            ? fmt::format(
                  "real time: the world's RF synthesis threads at nice {} (session.world_rf_nice; the "
                  "product's imaging and modulus threads at nice 0)",
                  f.cfg.world.rf_nice)
            : fmt::format("real time: the world's RF synthesis threads could not be set to nice {}: {} ({})",
                          f.cfg.world.rf_nice, std::strerror(nice_error),
                          nice_error)); // NOLINT(concurrency-mt-unsafe)
  }
  hooks.reactions().notes(d.notes);
  if (tl.interrupted()) {
    d.notes.push_back(fmt::format("interrupted at t = {:.3f} s (controlled stop)", f.simulated_s));
  }
}

/// telemetry.csv, haptic_positions.csv, figures, summary.json, report.md.
void write_run_folder(const std::filesystem::path& out, const SessionOptions& opt, const ProductTimeline& tl,
                      ReportData& d, SessionResult& result) {
  result.telemetry_rows = tl.telemetry().written(); // closed (drained, flushed) before the report
  result.files.push_back("telemetry.csv");
  write_haptic_positions_csv(out / "haptic_positions.csv", tl.metrics().haptic());
  result.files.push_back("haptic_positions.csv");
  std::vector<std::string> figures;
  if (opt.figures) {
    figures = write_figures(out, d);
  }
  write_summary_json(out / "summary.json", tl.metrics(), d);
  write_report_md(out / "report.md", tl.metrics(), d, figures);
  result.files.push_back("summary.json");
  result.files.push_back("report.md");
  result.files.insert(result.files.end(), figures.begin(), figures.end());
  for (const auto& s : d.snapshots) {
    result.files.push_back(s.file);
  }
}

} // namespace

SessionResult run_session(SessionConfig cfg, const SessionOptions& opt) {
  apply_options(cfg, opt);
  std::filesystem::create_directories(opt.out_dir / "snapshots");
  const auto setup0 = WallClock::now();
  SimWorld world(cfg);
  if (opt.realtime) {
    world.set_rf_nice(cfg.world.rf_nice); // the world degrades first (WorldSetup::rf_nice)
  }
  const io::RfFrame frame_tpl = world.scanner().frame_template();
  ImagingPipeline imaging(
      {cfg.product.elasto.estimator, cfg.product.elasto.sequence, cfg.product.elasto.min_valid_fraction},
      frame_tpl);
  const io::FloatMap& strain_tpl = imaging.strain_template();
  TruthScorer scorer(cfg, frame_tpl, strain_tpl, world.start_solution());
  SnapshotWriter snaps(opt.out_dir, frame_tpl, strain_tpl);
  imaging.add_observer(scorer);
  imaging.add_observer(snaps);
  ForceHistory forces;
  std::unique_ptr<ModulusStage> modulus;
  std::unique_ptr<ModulusSnapshots> modulus_snaps;
  if (cfg.product.modulus.enabled) {
    modulus =
        std::make_unique<ModulusStage>(cfg.product.modulus, frame_tpl, strain_tpl, forces, opt.realtime);
    imaging.add_observer(*modulus);
    modulus_snaps =
        std::make_unique<ModulusSnapshots>(opt.out_dir, cfg, frame_tpl, strain_tpl, modulus->params());
    modulus->on_published([&s = *modulus_snaps, &obs = opt.observers](const PublishedModulus& m) {
      s.on_published(m);
      for (SessionObserver* o : obs) {
        o->on_modulus(m);
      }
    });
  }
  std::unique_ptr<RfRecordingObserver> rf_rec;
  if (!opt.record_rf.empty()) {
    rf_rec = std::make_unique<RfRecordingObserver>(opt.record_rf, frame_tpl);
    imaging.add_observer(*rf_rec);
  }
  hw::HapticDevice* handler = nullptr;
  int handlers = 0, operators = 0;
  for (SessionObserver* obs : opt.observers) {
    obs->on_configured({cfg, world.kinematics(), frame_tpl, strain_tpl, world.clock0(), modulus != nullptr});
    if (ImagingObserver* io = obs->imaging_observer()) {
      imaging.add_observer(*io);
    }
    handlers += obs->haptic_device() != nullptr ? 1 : 0;
    operators += obs->operator_port() != nullptr ? 1 : 0;
    handler = handler != nullptr ? handler : obs->haptic_device();
  }
  if (handlers > 1 || operators > 1) {
    throw std::invalid_argument(
        fmt::format("session: {} observers provide a haptic device and {} an operator: "
                    "at most one each",
                    handlers, operators));
  }
  const auto wall0 = WallClock::now();
  const control::GravityCalibration calib = world.calibrate();
  if (modulus_snaps) {
    modulus_snaps->set_clock0(world.clock0());
  }
  ControlLoop loop(product_config(cfg.product, world.br_M_cp_start(), calib),
                   LoopDevices{world.robot(), world.force(), handler != nullptr ? *handler : world.haptic()},
                   imaging_geometry(cfg.world.timeline.haptic_path.roi_start_depth_m, frame_tpl, strain_tpl));
  loop.log_forces(&forces);
  SimHooks hooks(cfg, opt, world, scorer, rf_rec.get(), modulus_snaps.get());
  ProductTimeline timeline(sim_timeline_setup(cfg, opt, world), opt, hooks, loop,
                           {&imaging, &world.scanner(), &snaps, modulus.get()}, hooks.scripted_operator());
  timeline.run();
  timeline.telemetry().close(); // drains and flushes; throws naming the file

  const double simulated_s =
      static_cast<double>(timeline.tick()) * (1.0 / cfg.product.controller.palpation.rate_hz);
  const RunFacts facts{cfg,
                       world,
                       imaging,
                       loop,
                       scorer,
                       timeline,
                       hooks,
                       calib,
                       std::chrono::duration<double>(wall0 - setup0).count(),
                       std::chrono::duration<double>(timeline.wall0() - wall0).count(),
                       simulated_s,
                       world.scanner().frame_period_s()};
  ReportData d = report_data(facts);
  d.realtime_paced = opt.realtime;
  d.snapshots = snaps.snapshots;
  add_notes(facts, opt.realtime, d);
  if (modulus) {
    modulus_notes(*modulus, *modulus_snaps, simulated_s, d.notes);
  }
  if (rf_rec) {
    rf_rec->close(d.notes);
  }
  for (SessionObserver* obs : opt.observers) {
    obs->on_end(d.notes);
  }
  SessionResult result;
  result.simulated_s = simulated_s;
  result.wall_s = timeline.wall_s();
  result.realtime_factor = result.wall_s > 0.0 ? simulated_s / result.wall_s : 0.0;
  result.ticks = timeline.tick() + world.calibration_ticks();
  result.rf_frames = world.rf_frames();
  result.interrupted = timeline.interrupted();
  if (rf_rec) {
    result.files.push_back(opt.record_rf.string());
  }
  write_run_folder(opt.out_dir, opt, timeline, d, result);
  return result;
}

} // namespace palpa::runtime

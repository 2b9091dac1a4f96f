#include "palpa/runtime/product_timeline.hpp"

#include <algorithm>
#include <cmath>
#include <utility>

#include <fmt/format.h>

#include "palpa/elasto/metrics.hpp"
#include "palpa/runtime/modulus_stage.hpp"
#include "palpa/runtime/product_setup.hpp"

namespace palpa::runtime {

using geometry::Vector6;
using WallClock = std::chrono::steady_clock;

namespace {

Phase phase_of(Mode mode, bool oscillating) {
  switch (mode) {
  case Mode::teleoperation: return Phase::teleoperation;
  case Mode::haptic_feedback: return Phase::haptic_feedback;
  default: return oscillating ? Phase::palpation : Phase::approach;
  }
}

} // namespace

ProductConfig product_config(const ProductSetup& s, const geometry::Matrix4& br_M_cp_start,
                             const control::GravityCalibration& calib) {
  ProductConfig p;
  p.controller = s.controller;
  p.online_stiffness = s.online_stiffness;
  p.stiffness_estimator = s.stiffness_estimator;
  p.stiffness_axis_br = geometry::rotation(br_M_cp_start).col(1);
  p.supervisor = s.supervisor;
  p.supervisor.contact_force_N = s.contact_threshold_N;
  p.contact_threshold_N = s.contact_threshold_N;
  p.renderer = s.renderer;
  p.stiffness = s.stiffness;
  p.stiffness.law = s.modulus.render_law; // the modulus: section (modulus_setup.hpp)
  p.stiffness.k_per_kPa = s.modulus.k_per_kPa;
  p.stiffness.modulus_stale_after_s = s.modulus.stale_after_s;
  p.virtual_probe = s.virtual_probe;
  p.s_M_cp = s.robot.s_M_cp();
  p.calibration = calib;
  return p;
}

ImagingGeometry imaging_geometry(double roi_start_depth_m, const io::RfFrame& tpl,
                                 const io::FloatMap& strain) {
  return {haptics::GridGeometry::of(strain), 0.5 * (tpl.lines - 1),
          roi_start_depth_m / tpl.geometry.axial_resolution_m, roi_start_depth_m};
}

void product_report(const ControlLoop& loop, const ProductTimeline& timeline, bool online_stiffness,
                    const control::GravityCalibration& calib, ReportData& d) {
  const auto& pp = loop.controller_params();
  d.wall_s = timeline.wall_s();
  d.stiffness_mode = online_stiffness ? "online_rls" : "configured";
  d.stiffness_configured_N_per_m = pp.palpation.contact_stiffness_N_per_m;
  d.stiffness_final_N_per_m =
      online_stiffness ? loop.stiffness_estimator().stiffness() : d.stiffness_configured_N_per_m;
  d.palpation_period_s = pp.palpation.period_s;
  d.f0_N = pp.palpation.f0_N;
  d.delta_f_N = pp.palpation.delta_f_N;
  d.lambda_f_per_s = pp.palpation.lambda_f_per_s;
  d.lambda_te_per_s = pp.teleoperation.lambda_te_per_s;
  d.calib_mass_kg = calib.mass_kg;
  d.calib_com_m = {calib.com_s_m.x(), calib.com_s_m.y(), calib.com_s_m.z()};
  d.calib_force_residual_N = calib.force_residual_rms_N;
  d.calib_poses = calib.samples;
  d.phases = timeline.phases().windows();
  d.telemetry_rows_written = timeline.telemetry().written();
  d.telemetry_rows_dropped = timeline.telemetry().dropped();
  d.telemetry_recorder_waits = timeline.telemetry().waits();
  d.missed_periods_by_cause = loop.supervisor().last().overruns_by_cause;
  if (timeline.tick_late_us().count() > 0) {
    const TickHistogram& work = timeline.tick_work_us();
    const TickHistogram& late = timeline.tick_late_us();
    ReportData::TickTiming& tt = d.tick_timing;
    tt.paced = true;
    tt.work_p50_us = work.quantile(0.5);
    tt.work_p99_us = work.quantile(0.99);
    tt.work_max_us = work.max();
    tt.late_p50_us = late.quantile(0.5);
    tt.late_p99_us = late.quantile(0.99);
    tt.late_max_us = late.max();
    tt.late_1ms = late.count_at_least(1000.0);
    tt.standby_ticks = timeline.ticker().standby_ticks();
    tt.standby = timeline.ticker().describe();
  }
  const ModeMachine& modes = loop.modes();
  for (std::size_t i = 0; i < modes.log_size(); ++i) {
    d.mode_log.push_back(describe(modes.record(i))); // repeated refusals merged, with a count
  }
  for (std::size_t i = 0; i < loop.fault_count(); ++i) {
    const FaultEvent& e = loop.fault_event(i);
    d.faults.push_back(fmt::format("t = {:.3f} s: {} -> safe_stop", e.t_s, to_string(e.fault)));
  }
  for (std::size_t i = 0; i < loop.degraded_count(); ++i) {
    const DegradedEvent& e = loop.degraded_event(i);
    d.degraded.push_back(fmt::format("t = {:.3f} s: {}", e.t_s, e.state));
  }
}

SnapshotWriter::SnapshotWriter(std::filesystem::path run_dir, const io::RfFrame& tpl,
                               const io::FloatMap& strain_tpl)
    : dir_(std::move(run_dir)), bmode_(bp_, tpl.geometry, tpl.lines, tpl.samples),
      conv_b_(scp_, tpl.geometry, tpl.lines, tpl.samples, bmode_.image),
      conv_s_(scp_, tpl.geometry, tpl.lines, tpl.samples, strain_tpl) {}

void SnapshotWriter::request(double t, const char* label, double u, double v, double w_lines,
                             double h_samples) {
  pending_ = true;
  t_ = t;
  label_ = label;
  u_ = u;
  v_ = v;
  w_ = w_lines;
  h_ = h_samples;
}

void SnapshotWriter::on_frame(const ImagingFrame& f) {
  if (!pending_ || !f.published) {
    return;
  }
  pending_ = false;
  (void)elasto::compute_bmode(bp_, bmode_, f.rf);
  const auto n = static_cast<std::size_t>(conv_b_.width()) * static_cast<std::size_t>(conv_b_.height());
  std::vector<float> b(n), s(n);
  (void)conv_b_.apply(bmode_.image, 0.0f, b.data(), n);
  (void)conv_s_.apply(f.strain, std::numeric_limits<float>::quiet_NaN(), s.data(), n);
  // Shown as |ε| (unloading gives negative strain), 0 to twice the mean,
  // so that red is always the softest and blue the stiffest tissue.
  const double m = elasto::mean_valid(f.strain);
  if (m < 0.0) {
    for (float& v : s) {
      v = -v;
    }
  }
  elasto::OverlayParams opp;
  opp.strain_min = 0.0;
  opp.strain_max = std::isfinite(m) && std::abs(m) > 1e-4 ? 2.0 * std::abs(m) : 0.01;
  elasto::OverlayRenderer ov(opp, conv_b_.width(), conv_b_.height());
  (void)ov.render(b.data(), s.data(), n);
  elasto::RgbImage img = ov.image();
  outline(img);
  const std::string file = fmt::format("snapshots/{}_t{:06.2f}.png", label_, t_);
  elasto::write_png(dir_ / file, img);
  snapshots.push_back({std::string(label_), t_, file});
}

/// The ROI outline: its four edges in RF pixels, mapped point by point.
void SnapshotWriter::outline(elasto::RgbImage& img) const {
  if (!(w_ > 0.0)) {
    return;
  }
  const double u0 = u_ - 0.5 * w_, u1 = u_ + 0.5 * w_;
  const double v0 = v_ - 0.5 * h_, v1 = v_ + 0.5 * h_;
  for (int i = 0; i <= 400; ++i) {
    const double f = i / 400.0;
    for (const auto& uv : {std::pair{u0 + f * (u1 - u0), v0}, std::pair{u0 + f * (u1 - u0), v1},
                           std::pair{u0, v0 + f * (v1 - v0)}, std::pair{u1, v0 + f * (v1 - v0)}}) {
      const auto px = conv_b_.pixel_of(uv.first, uv.second);
      const auto ix = static_cast<int>(std::lround(px.x_m));
      const auto iz = static_cast<int>(std::lround(px.z_m));
      if (ix >= 0 && ix < conv_b_.width() && iz >= 0 && iz < img.height) {
        auto* p = &img.rgb[3 * (static_cast<std::size_t>(iz) * static_cast<std::size_t>(img.width) +
                                static_cast<std::size_t>(ix))];
        p[0] = p[1] = p[2] = 255;
      }
    }
  }
}

ProductTimeline::ProductTimeline(TimelineSetup setup, const SessionOptions& opt, TimelineWorld& world,
                                 ControlLoop& loop, TimelineParts parts, OperatorPort& op)
    : s_(std::move(setup)), opt_(opt), world_(world), loop_(loop), parts_(parts), default_op_(op),
      obs_(opt.observers), dt_(1.0 / s_.rate_hz), metrics_(s_.metrics),
      telemetry_(s_.telemetry_file, s_.recorder), ticker_(dt_, s_.realtime_params) {
  std::sort(s_.snapshot_times_s.begin(), s_.snapshot_times_s.end());
  if ((parts_.imaging == nullptr) != (parts_.scanner == nullptr)) {
    throw std::invalid_argument("product timeline: the imaging pipeline and the scanner come together");
  }
}

bool ProductTimeline::recording() const noexcept {
  return std::all_of(obs_.begin(), obs_.end(), [](const SessionObserver* o) { return o->recording(); });
}

bool ProductTimeline::oscillation_started(double t) const noexcept {
  return t - s_.palpation_start_s >= loop_.controller_params().palpation.oscillation_delay_s;
}

void ProductTimeline::run() {
  // Real-time scheduling for this (the control) thread in paced runs, after
  // every worker thread exists (threads created later would inherit it; the
  // ticker's standby does, on purpose).
  if (s_.realtime) {
    rt_ = make_current_thread_realtime(s_.realtime_params);
    ticker_.prepare();
    if (opt_.progress != nullptr) {
      *opt_.progress << s_.label << ": " << rt_.describe() << '\n'
                     << s_.label << ": " << ticker_.describe() << '\n';
    }
  }
  wall0_ = WallClock::now();
  if (parts_.scanner != nullptr) {
    next_frame_clock_ = std::ceil(world_.clock(0.0) / s_.frame_period_s) * s_.frame_period_s;
    world_.start(next_frame_clock_); // a simulated scanner: no frames during the calibration
    last_frame_id_ = parts_.scanner->latest(0.0, 0, parts_.imaging->input()) == hw::Status::ok
                         ? parts_.imaging->input().frame_id
                         : 0;
  }
  console_op_ = nullptr;
  for (SessionObserver* o : obs_) {
    o->on_timeline_start(wall0_);
    console_op_ = console_op_ != nullptr ? console_op_ : o->operator_port();
  }
  ticker_.run(wall0_, s_.ticks, s_.realtime, *this);
  tick_ = ticker_.ticks_run();
  world_.finish();
  if (parts_.imaging != nullptr && parts_.imaging->pending()) {
    parts_.imaging->wait();
  }
  if (parts_.modulus != nullptr) {
    parts_.modulus->finish();
  }
  if (rt_.fifo || rt_.memory_locked) {
    make_current_thread_normal(rt_.memory_locked); // the report is not real time
  }
  // The real-time factor is that of the timeline (the calibration before it
  // has no imaging and would flatter it).
  wall_s_ = std::chrono::duration<double>(WallClock::now() - wall0_).count();
}

/// One control period (the file comment's order), on the primary control
/// thread or its standby (paced_ticker.hpp), never both at once.
bool ProductTimeline::tick(const PacedTick& timing) {
  tick_ = timing.tick;
  const double t = static_cast<double>(tick_) * dt_;
  if (opt_.stop != nullptr && opt_.stop->load(std::memory_order_relaxed)) {
    interrupted_ = true;
    return false;
  }
  if (s_.realtime) {
    // A tick that starts a period or more late has missed those periods.
    missed_periods_ += timing.missed_periods;
    late_us_.add(std::chrono::duration<double, std::micro>(timing.started - timing.due).count());
  }
  OperatorPort& op = console_op_ != nullptr ? *console_op_ : default_op_;
  const double clock = world_.clock(t);
  // The world's tick: a simulated world's faults and physics, the devices' new samples.
  const WorldTick w = world_.advance(tick_, t, clock);
  if (clock + 1e-9 >= next_frame_clock_) {
    frame_boundary(t, clock);
  }
  // An injected control stall: the control thread does not run (no read, no
  // command: the robot's command watchdog stops the arm). The logger still
  // records the world's truth; the product columns hold the last tick's values.
  if (world_.stalled(t)) {
    ++stalled_ticks_;
    row_.control.t_s = t;
    row_.f_true = w.f_true_N;
    row_.injected = w.injected;
    if (tick_ % s_.log_every == 0 && recording()) {
      log_row();
    }
    return true;
  }
  missed_periods_ += stalled_ticks_;
  stalled_ticks_ = 0;
  // ---- the product loop ----------------------------------------------------
  const auto tick_start = WallClock::now();
  for (SessionObserver* o : obs_) {
    o->before_tick(clock);
  }
  TickInput in;
  in.t_s = t;
  in.clock_s = clock;
  in.missed_periods = static_cast<int>(std::min<long>(missed_periods_, 1000000));
  in.elastogram = elastogram_;
  missed_periods_ = 0;
  const TickOutput& lo = loop_.step(in, op);
  world_.reacted(tick_, lo.supervisor);
  int path_index = -1, repetition = -1;
  if (lo.haptic_on && console_op_ == nullptr) {
    world_.path_state(t, path_index, repetition);
  }
  const double tick_us = std::chrono::duration<double, std::micro>(WallClock::now() - tick_start).count();
  record(t, w, lo, path_index, repetition);
  const int frames = world_.rf_frames() >= 0 ? world_.rf_frames() : static_cast<int>(frames_taken_);
  for (SessionObserver* o : obs_) {
    o->after_tick({t, clock, lo, loop_, w.f_true_N, frames, elastogram_, tick_us});
  }
  progress(t, loop_.mode(), lo.f_meas_N);
  if (s_.realtime) {
    work_us_.add(std::chrono::duration<double, std::micro>(WallClock::now() - timing.started).count());
  }
  return true;
}

/// The imaging pipeline at the frame boundary (file comment). Lock-step
/// waits for each stage; in real time a stage still busy is not waited for
/// (the control loop never waits for imaging): its next job is skipped and
/// the frame dropped.
void ProductTimeline::frame_boundary(double t, double clock) {
  ImagingPipeline& imaging = *parts_.imaging;
  const bool elasto_ready = !imaging.pending() || !s_.realtime || !imaging.busy();
  const bool rf_pending = world_.collect_frame(s_.realtime);
  if (imaging.pending() && elasto_ready) {
    imaging.wait();
    elastogram_ = imaging.latest();
    if (parts_.modulus != nullptr && elastogram_ != nullptr) {
      with_modulus_ = *elastogram_;
      if (const PublishedModulus* m = parts_.modulus->latest()) {
        with_modulus_.modulus = &m->modulus;
        with_modulus_.modulus_timestamp_s = m->taken_s;
      }
      elastogram_ = &with_modulus_;
    }
  }
  if (!elasto_ready) {
    ++elasto_skipped;
  } else if (!rf_pending &&
             parts_.scanner->latest(clock, last_frame_id_, imaging.input()) == hw::Status::ok) {
    last_frame_id_ = imaging.input().frame_id;
    ++frames_taken_;
    world_.frame_taken(imaging.pushes(), row_.control.f_meas_N, last_br_M_cp_, loop_.mode());
    if (next_snapshot_ < s_.snapshot_times_s.size() && t >= s_.snapshot_times_s[next_snapshot_]) {
      if (parts_.snapshots != nullptr) {
        const haptics::HapticRenderer& r = loop_.renderer();
        const auto& spacing = imaging.strain_template().spacing;
        const bool haptic = loop_.mode() == Mode::haptic_feedback;
        parts_.snapshots->request(t, to_string(loop_.mode()).data(), r.last().roi_u, r.last().roi_v,
                                  haptic ? r.probe().roi_lines() * spacing[0] : 0.0,
                                  r.probe().roi_samples() * spacing[1]);
      }
      world_.snapshot_requested(t, to_string(loop_.mode()).data());
      ++next_snapshot_;
    }
    imaging.submit(clock);
  }
  world_.next_frame(next_frame_clock_);
  next_frame_clock_ += s_.frame_period_s;
}

/// Metrics (every tick) and the telemetry row (kept every log_every ticks).
void ProductTimeline::record(double t, const WorldTick& w, const TickOutput& lo, int path_index,
                             int repetition) {
  const Mode mode = loop_.mode();
  const control::ControllerOutput& co = lo.control;
  const SupervisorOutput& so = lo.supervisor;
  const bool engaged = loop_.controller().engaged();
  const bool oscillating = engaged && oscillation_started(t);
  if (engaged && co.status == control::ControlStatus::ok && mode != Mode::safe_stop) {
    metrics_.force_sample(phase_of(mode, oscillating), co.e_f_N);
  }
  // ‖e_te‖ over the five directions the teleoperation controls: the y
  // translation belongs to the force task (Eq. 10) and follows the palpation.
  Vector6 e_free = co.e_te;
  e_free(1) = 0.0;
  metrics_.teleop_sample(world_.script_time(t), co.teleoperation_active, e_free.norm());
  const haptics::HapticOutput& h = loop_.renderer().last();
  if (lo.haptic_on) {
    metrics_.haptic_sample(path_index, repetition, lo.haptic_fz_N);
    metrics_.passivity_sample(h.energy_J, h.damping_N_s_per_m);
  }
  // Filled every tick (a stall holds it), logged every log_every ticks.
  row_.control = ControlTelemetry::from(t, mode, lo.f_meas_N, lo.robot.br_M_cp, co);
  last_br_M_cp_ = lo.robot.br_M_cp;
  row_.haptic_on = lo.haptic_on;
  row_.roi_u = h.roi_u;
  row_.roi_v = h.roi_v;
  row_.strain_roi = h.roi_strain;
  row_.k_rendered = h.k_rendered_N_per_m;
  row_.haptic_fz = lo.haptic_fz_N;
  row_.frame_id = elastogram_ != nullptr ? elastogram_->frame_id : 0;
  row_.path_index = path_index;
  row_.repetition = repetition;
  row_.f_true = w.f_true_N;
  row_.k_est = lo.K_N_per_m;
  row_.fault = so.safe_stop ? to_string(so.fault) : "";
  row_.degraded = degraded_name(so);
  row_.injected = w.injected;
  row_.overruns = so.total_overruns;
  row_.indentation_m = so.indentation_m;
  if (tick_ % s_.log_every == 0 && recording()) {
    log_row();
  }
}

/// The row to the streaming recorder (telemetry.csv, written on its thread:
/// fixed memory for any duration) and its phase to the report's phase log.
/// Paced: never waits, a row that does not fit is counted (dropped()); in
/// lock-step (no clock to miss) it waits for room, the telemetry stays complete.
void ProductTimeline::log_row() noexcept {
  (void)(s_.realtime ? telemetry_.push(row_) : telemetry_.push_or_wait(row_));
  phase_log_.add(row_.control.t_s, row_.control.mode,
                 phase_of(row_.control.mode, oscillation_started(row_.control.t_s)));
}

void ProductTimeline::progress(double t, Mode mode, double f_meas) {
  if (opt_.progress == nullptr || t - last_progress_ < 10.0) {
    return;
  }
  last_progress_ = t;
  const double wall = std::chrono::duration<double>(WallClock::now() - wall0_).count();
  *opt_.progress << fmt::format("  t = {:6.1f} s  mode {:<15}  f = {:5.2f} N  ({:.2f}x real time)\n", t,
                                to_string(mode), f_meas, wall > 0 ? t / wall : 0.0)
                 << std::flush;
}

} // namespace palpa::runtime

#include "palpa/runtime/session.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <fstream>
#include <limits>
#include <memory>
#include <numbers>
#include <optional>
#include <stdexcept>
#include <thread>
#include <utility>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "palpa/console/bridge.hpp"
#include "palpa/console/server.hpp"
#include "palpa/control/gravity_compensation.hpp"
#include "palpa/elasto/bmode.hpp"
#include "palpa/elasto/metrics.hpp"
#include "palpa/elasto/overlay.hpp"
#include "palpa/elasto/scan_convert.hpp"
#include "palpa/haptics/virtual_probe.hpp"
#include "palpa/runtime/mode_machine.hpp"
#include "palpa/runtime/report.hpp"
#include "palpa/runtime/session_metrics.hpp"
#include "palpa/runtime/stage_worker.hpp"
#include "palpa/runtime/telemetry.hpp"
#include "palpa/sim/contact.hpp"
#include "palpa/sim/rf.hpp"
#include "palpa/sim/scanner.hpp"

namespace palpa::runtime {

using geometry::Matrix3;
using geometry::Matrix4;
using geometry::Vector3;
using geometry::Vector6;
using WallClock = std::chrono::steady_clock;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

Eigen::Isometry3d to_iso(const Matrix4& M) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = M.topLeftCorner<3, 3>();
  T.translation() = M.topRightCorner<3, 1>();
  return T;
}

/// Flange → force sensor → probe: the sensor `sensor_offset_m` along z_e,
/// the probe apex `probe_length_m` further along z_s, with y_cp = z_s (into
/// the tissue), x_cp = x_s, z_cp = −y_s.
Matrix4 sensor_to_probe(const RobotSetup& r) {
  Matrix3 s_R_cp;
  s_R_cp << 1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0;
  return geometry::make_pose(s_R_cp, Vector3(0.0, 0.0, r.probe_length_m));
}

/// The phantom frame in the robot base: origin at the top-surface centre,
/// x_ph = x_br, y_ph = −z_br (depth), z_ph = y_br.
Matrix4 base_to_phantom(const RobotSetup& r) {
  Matrix3 br_R_ph;
  br_R_ph << 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0;
  return geometry::make_pose(br_R_ph, r.phantom_top_center_br_m);
}

/// The scripted operator of the scenario's timeline (sim::OperatorScript):
/// teleoperation motions, then the haptic square path with a steady push.
class ScriptedOperator final : public sim::OperatorScript {
public:
  ScriptedOperator(const OperatorTimeline& t, double t0_s) : t_(t), t0_(t0_s) {
    const double end = t.handler_segments.empty() ? 0.0 : t.handler_segments.back().end_s;
    end_of_teleop_ = handler_displacement(t.handler_segments, end + 1e9);
  }
  static Matrix4 b_M_h_rest() { return geometry::make_pose(Matrix3::Identity(), Vector3(0.0, 0.0, 0.15)); }

  [[nodiscard]] Matrix4 b_M_target(double clock_s) const noexcept override {
    const double t = clock_s - t0_;
    if (t < t_.haptic_button_s) {
      return b_M_h_rest() * handler_displacement(t_.handler_segments, t);
    }
    const auto& p = t_.haptic_path;
    const Vector3 off = path_offset(t) + Vector3(0.0, 0.0, -p.push_depth_m * push_progress(t));
    return b_M_h_rest() * end_of_teleop_ * geometry::make_pose(Matrix3::Identity(), off);
  }
  [[nodiscard]] bool button(int index, double clock_s) const noexcept override {
    const double t = clock_s - t0_;
    const double at = index == 0 ? t_.teleoperation_button_s : t_.haptic_button_s;
    return t >= at && t < at + t_.button_hold_s;
  }

  /// Path position and repetition at timeline time t (−1, −1 outside).
  void path_state(double t, int& index, int& repetition) const noexcept {
    const auto& p = t_.haptic_path;
    const double s = (t - p.start_s) * p.positions_per_s;
    const double total = static_cast<double>(p.positions) * p.repetitions;
    if (s < 0.0 || s >= total) {
      index = repetition = -1;
      return;
    }
    const auto k = static_cast<long>(std::floor(s));
    repetition = static_cast<int>(k / p.positions);
    index = static_cast<int>(k % p.positions);
  }

private:
  [[nodiscard]] double push_progress(double t) const noexcept {
    const auto& p = t_.haptic_path;
    return raised_cosine(t, p.start_s - p.push_ramp_s, p.start_s);
  }
  /// Continuous motion along the square (x right, y deeper), one lap per
  /// repetition, starting and ending at the corner where the ROI starts.
  [[nodiscard]] Vector3 path_offset(double t) const noexcept {
    const auto& p = t_.haptic_path;
    const double s = (t - p.start_s) * p.positions_per_s;
    if (s <= 0.0 || s >= static_cast<double>(p.positions) * p.repetitions) {
      return Vector3::Zero();
    }
    const double f = std::fmod(s, static_cast<double>(p.positions)) / p.positions * 4.0; // [0, 4)
    const double a = p.side_m;
    const int side = std::min(3, static_cast<int>(f));
    const double u = f - side;
    switch (side) {
    case 0: return {a * u, 0.0, 0.0};
    case 1: return {a, a * u, 0.0};
    case 2: return {a * (1.0 - u), a, 0.0};
    default: return {0.0, a * (1.0 - u), 0.0};
    }
  }

  OperatorTimeline t_;
  double t0_;
  Matrix4 end_of_teleop_;
};

/// The console's virtual handler as the haptic device (`--ui`): its pose is
/// the last one a dead-man-pressed handler message gave, its stamp the clock
/// at the last message, so the supervisor's haptic watchdog sees a silent
/// browser as it would a silent device.
class ConsoleHandler final : public hw::HapticDevice {
public:
  void configure() override {}
  void activate() override {}
  void deactivate() override {}
  void update(double clock_s, const console::HandlerInput& h, bool fresh) noexcept {
    if (!fresh) {
      return;
    }
    stamp_s_ = clock_s;
    deadman_ = h.deadman;
    if (h.deadman) {
      const Vector3 t(h.translation_m[0], h.translation_m[1], h.translation_m[2]);
      const Vector3 tu(h.rotation_rad[0], h.rotation_rad[1], h.rotation_rad[2]);
      b_M_h_ = ScriptedOperator::b_M_h_rest() * geometry::make_pose(geometry::rotation_from_theta_u(tu), t);
    }
  }
  [[nodiscard]] hw::Status read(double now_s, hw::HapticState& out) noexcept override {
    out.t_s = stamp_s_;
    out.b_M_h = b_M_h_;
    out.button[0] = out.button[1] = false;
    return now_s - stamp_s_ > 0.1 ? hw::Status::stale : hw::Status::ok;
  }
  /// The rendered force has no device to go to: the console shows it from telemetry.
  [[nodiscard]] hw::Status write_force(double /*now_s*/, double /*fz_N*/) noexcept override {
    return hw::Status::ok;
  }
  [[nodiscard]] bool deadman() const noexcept { return deadman_; }

private:
  double stamp_s_ = -1e9;
  bool deadman_ = false;
  Matrix4 b_M_h_ = ScriptedOperator::b_M_h_rest();
};

/// Copies `text` into a fixed reply buffer (truncating), no allocation.
void set_message(console::CommandResult& r, std::string_view text) noexcept {
  const std::size_t n = std::min(text.size(), r.message.size() - 1);
  std::copy_n(text.data(), n, r.message.data());
  r.message[n] = '\0';
}

/// Quantiles of the last control-tick durations (fixed storage).
struct TickTimes {
  std::array<float, 1000> us{};
  std::array<float, 1000> scratch{};
  std::size_t n = 0, head = 0;
  void add(float v) noexcept {
    us[head] = v;
    head = (head + 1) % us.size();
    n = std::min(n + 1, us.size());
  }
  void stats(double& median, double& p99, double& max) noexcept {
    if (n == 0) {
      median = p99 = max = 0.0;
      return;
    }
    std::copy_n(us.begin(), n, scratch.begin());
    const auto end = scratch.begin() + static_cast<std::ptrdiff_t>(n);
    std::nth_element(scratch.begin(), scratch.begin() + static_cast<std::ptrdiff_t>(n / 2), end);
    median = scratch[n / 2];
    const auto k99 = std::min(n - 1, (n * 99) / 100);
    std::nth_element(scratch.begin(), scratch.begin() + static_cast<std::ptrdiff_t>(k99), end);
    p99 = scratch[k99];
    max = *std::max_element(scratch.begin(), end);
  }
};

/// What the imaging side needs about one acquired frame.
struct FrameInfo {
  double t_s = 0.0;
  sim::ScannerFault fault{}; ///< injected for this frame
  double indentation_m = 0.0;
  Eigen::Isometry3d ph_M_cp = Eigen::Isometry3d::Identity();
  std::shared_ptr<const sim::ContactSolution> solution;
};

/// Running means of the elastogram quality against the truth.
struct ElastoScore {
  double snre_sum = 0.0, cnr_sum = 0.0, bias_sum = 0.0, rmse_sum = 0.0;
  double nrmse_sum = 0.0, truth_snre_sum = 0.0, truth_cnr_sum = 0.0;
  int n = 0, n_cnr = 0, n_nrmse = 0, n_truth_snre = 0, n_truth_cnr = 0;
  double ms_sum = 0.0;
  int frames = 0;
};

Phase phase_of(Mode mode, bool oscillating) {
  switch (mode) {
  case Mode::teleoperation: return Phase::teleoperation;
  case Mode::haptic_feedback: return Phase::haptic_feedback;
  default: return oscillating ? Phase::palpation : Phase::approach;
  }
}

} // namespace

SessionResult run_session(SessionConfig cfg, const SessionOptions& opt) {
  const bool ui = opt.console.has_value();
  const bool realtime = opt.realtime || ui;
  if (ui) {
    cfg.duration_s = opt.console->default_duration_s; // cut by --duration below
  }
  if (opt.seed) {
    cfg.seed = *opt.seed;
    cfg.world.rf.seed = *opt.seed;
  }
  if (opt.duration_s) {
    if (!(std::isfinite(*opt.duration_s) && *opt.duration_s > 0.0)) {
      throw std::invalid_argument(fmt::format("--duration {}: expected a duration > 0 s", *opt.duration_s));
    }
    cfg.duration_s = std::min(cfg.duration_s, *opt.duration_s);
  }
  const FaultSchedule faults(cfg.faults);
  const double rate_hz = cfg.controller.palpation.rate_hz;
  const double dt = 1.0 / rate_hz;
  const std::filesystem::path out = opt.out_dir;
  std::filesystem::create_directories(out);
  const std::filesystem::path snap_dir = out / "snapshots";
  std::filesystem::create_directories(snap_dir);

  const auto setup0 = WallClock::now();
  // ---- the world and its devices (configure time) --------------------------
  const sim::Scenario& world = cfg.world;
  const Matrix4 s_M_cp = sensor_to_probe(cfg.robot);
  const Matrix4 e_M_s =
      geometry::make_pose(Matrix3::Identity(), Vector3(0.0, 0.0, cfg.robot.sensor_offset_m));
  const Matrix4 br_M_ph = base_to_phantom(cfg.robot);
  const Matrix4 ph_M_br = geometry::inverse(br_M_ph);

  // Start pose: apex above the scenario's probe position, facing down.
  Eigen::Isometry3d ph_M_cp_start = Eigen::Isometry3d::Identity();
  ph_M_cp_start.linear() = Eigen::AngleAxisd(world.pose.yaw_rad, Eigen::Vector3d::UnitY()).toRotationMatrix();
  ph_M_cp_start.translation() =
      Eigen::Vector3d(world.pose.lateral_m, -cfg.robot.start_height_m, world.pose.elevation_m);
  const Matrix4 br_M_cp_start = br_M_ph * ph_M_cp_start.matrix();
  auto kin = kinematics::RobotKinematics::load_urdf(cfg.robot.urdf, cfg.robot.base_link, cfg.robot.tip_link);
  kinematics::JointVector seed = kinematics::JointVector::Zero(kin->dof());
  if (!cfg.robot.q_seed.empty()) {
    if (static_cast<int>(cfg.robot.q_seed.size()) != kin->dof()) {
      throw io::ConfigError(fmt::format("{}: key 'robot.q_seed' has {} values: expected {} for {}",
                                        cfg.source.string(), cfg.robot.q_seed.size(), kin->dof(),
                                        cfg.robot.urdf.string()));
    }
    for (int i = 0; i < kin->dof(); ++i) {
      seed(i) = cfg.robot.q_seed[static_cast<std::size_t>(i)];
    }
  }
  const auto ik =
      kinematics::inverse_kinematics(*kin, br_M_cp_start * geometry::inverse(e_M_s * s_M_cp), seed);
  if (!ik.converged) {
    throw io::ConfigError(fmt::format(
        "{}: the start pose (probe {} m above the phantom at robot.phantom_top_center_br_m) is not reachable "
        "by {} "
        "from robot.q_seed: IK error {:.3g} m, {:.3g} rad; move the phantom or give a better seed",
        cfg.source.string(), cfg.robot.start_height_m, cfg.robot.urdf.string(), ik.position_error_m,
        ik.rotation_error_rad));
  }
  sim::SimulatedRobotParams rp;
  rp.urdf = cfg.robot.urdf;
  rp.base_link = cfg.robot.base_link;
  rp.tip_link = cfg.robot.tip_link;
  rp.e_M_s = e_M_s;
  rp.s_M_cp = s_M_cp;
  rp.q0 = ik.q;
  rp.actuator_time_constant_s = cfg.robot.actuator_time_constant_s;
  rp.dls = cfg.robot.dls;
  rp.command_timeout_s = cfg.robot.command_timeout_s;
  sim::SimulatedRobot robot(rp);
  robot.configure();

  sim::SimulatedForceSensorParams fp;
  fp.s_M_cp = s_M_cp;
  fp.load = cfg.load;
  fp.force_noise_N = cfg.force_noise_N;
  fp.torque_noise_Nm = cfg.torque_noise_Nm;
  fp.seed = static_cast<unsigned>(cfg.seed & 0xffffffffU);
  sim::SimulatedForceSensor sensor(fp);
  sensor.configure();

  // The timeline starts once the calibration is done.
  const CalibrationSetup& cal = cfg.calibration;
  const double a = cal.tilt_rad;
  const std::vector<Vector3> cal_poses = {Vector3::Zero(),
                                          Vector3(a, 0, 0),
                                          Vector3(-a, 0, 0),
                                          Vector3(0, 0, a),
                                          Vector3(0, 0, -a),
                                          Vector3(a, 0, a) / std::sqrt(2.0),
                                          Vector3(-a, 0, a) / std::sqrt(2.0),
                                          Vector3::Zero()};
  const double per_pose_s = cal.move_s + cal.settle_s + cal.average_s;
  const double t0 = per_pose_s * static_cast<double>(cal_poses.size());
  const long cal_ticks = std::lround(t0 * rate_hz);
  const double clock0 = static_cast<double>(cal_ticks) * dt; // session clock at timeline t = 0

  ScriptedOperator op(cfg.timeline, clock0);
  sim::SimulatedHaptic haptic(cfg.hand, op);
  haptic.configure();
  sim::SimulatedScanner scanner(world);
  scanner.configure();
  robot.activate();
  sensor.activate();
  haptic.activate();
  scanner.activate();
  ConsoleHandler console_handler;
  hw::HapticDevice& haptic_dev = ui ? static_cast<hw::HapticDevice&>(console_handler) : haptic;

  sim::ContactSolver solver(world.probe, world.fem);
  auto solve = [&](const Eigen::Isometry3d& ph_M_cp) {
    auto s = std::make_shared<sim::ContactSolution>();
    solver.solve(world.phantom, ph_M_cp, *s);
    return std::shared_ptr<const sim::ContactSolution>(std::move(s));
  };
  std::shared_ptr<const sim::ContactSolution> solution = solve(ph_M_cp_start);
  int solves = 1;

  // ---- product side ----------------------------------------------------------
  control::FusedController ctrl(cfg.controller);
  control::StiffnessEstimator k_est(cfg.stiffness_estimator);
  SupervisorParams sp = cfg.supervisor;
  sp.rate_hz = rate_hz;
  {
    // Workspace box around the phantom: its top surface ± a margin, from 3 cm
    // below the surface (deeper than any palpation) to 20 cm above.
    const Vector3 c = cfg.robot.phantom_top_center_br_m;
    const double hx = 0.5 * world.phantom.size_m.x() + 0.02;
    const double hz = 0.5 * world.phantom.size_m.z() + 0.02;
    sp.workspace_min_br = Vector3(c.x() - hx, c.y() - hz, c.z() - 0.03);
    sp.workspace_max_br = Vector3(c.x() + hx, c.y() + hz, c.z() + 0.20);
    sp.surface_normal_br = Vector3(0.0, 0.0, -1.0);
  }
  sp.contact_force_N = cfg.contact_threshold_N;
  Supervisor supervisor(sp);
  ModeMachine modes;

  // Imaging: the elastography sequence on every frame, its output published
  // to the haptic loop; snapshots and the truth score on the imaging thread.
  const io::RfFrame frame_tpl = scanner.frame_template();
  elasto::SequenceEstimator sequence(cfg.elasto.sequence, cfg.elasto.estimator, frame_tpl.geometry,
                                     frame_tpl.lines, frame_tpl.samples);
  const io::FloatMap strain_tpl = sequence.output();
  io::FloatMap published = strain_tpl; // what the haptic loop reads
  io::FloatMap stage_out = strain_tpl; // the elasto stage's result, copied at publication
  const haptics::GridGeometry grid = haptics::GridGeometry::of(strain_tpl);
  const double axial_m = frame_tpl.geometry.axial_resolution_m;
  const double roi_v0 = cfg.timeline.haptic_path.roi_start_depth_m / axial_m;
  const double roi_u0 = 0.5 * (frame_tpl.lines - 1);
  haptics::HapticRenderer renderer(cfg.renderer, cfg.stiffness, cfg.virtual_probe, grid,
                                   cfg.timeline.haptic_path.roi_start_depth_m);
  haptics::Elastogram elastogram;
  bool have_elastogram = false;

  const elasto::BmodeParams bp;
  elasto::BmodeWorkspace bmode(bp, frame_tpl.geometry, frame_tpl.lines, frame_tpl.samples);
  const elasto::ScanConvertParams scp{0.2e-3};
  const elasto::ScanConverter conv_b(scp, frame_tpl.geometry, frame_tpl.lines, frame_tpl.samples,
                                     bmode.image);
  const elasto::ScanConverter conv_s(scp, frame_tpl.geometry, frame_tpl.lines, frame_tpl.samples, strain_tpl);

  // Stage inputs/outputs (written by the control thread only while the stage is idle).
  std::vector<FrameInfo> frame_info(static_cast<std::size_t>(cfg.elasto.sequence.history_frames) + 4);
  FrameInfo rf_job;
  io::RfFrame elasto_in = frame_tpl;
  FrameInfo elasto_job;
  std::uint64_t elasto_push_index = 0; // push order of the frame in elasto_in
  std::uint64_t last_frame_id = 0;
  double roi_u_job = roi_u0, roi_v_job = roi_v0, roi_w_lines = 0, roi_h_samples = 0;
  bool snapshot_job = false;
  std::string_view snapshot_label;
  double snapshot_t = 0.0;
  double stage_ref_strain = 0.0;
  bool stage_has_output = false;
  std::uint64_t stage_frame_id = 0;
  double stage_stamp = 0.0;
  ElastoScore score;
  std::vector<SnapshotInfo> snapshots;
  sim::StrainWorkspace truth_ws(solution->mesh.dofs());
  const double truth_margin = elasto::kernel_half_span_samples(
      elasto::Grid::make(cfg.elasto.estimator, frame_tpl.geometry, frame_tpl.samples));
  io::FloatMap truth = strain_tpl;

  double rf_ms_sum = 0.0;
  bool rf_produced = false;
  std::shared_ptr<const sim::ContactSolution> rf_solution = solution; // the RF stage's (the world's) section
  long rf_skipped = 0, elasto_skipped = 0; // realtime: boundaries where a stage was still busy
  int elasto_rejected = 0;                 // outputs below min_valid_fraction, not published
  double min_published_valid = 1.0;        // smallest valid fraction that was published
  StageWorker rf_stage([&] {
    const auto t_start = WallClock::now();
    const auto done = [&] {
      rf_ms_sum += std::chrono::duration<double, std::milli>(WallClock::now() - t_start).count();
    };
    // The world first: the section under the probe may have moved, re-solve it.
    try {
      if (sim::section_changed(world.fem, rf_solution->section,
                               sim::section_for(world.phantom, rf_job.ph_M_cp))) {
        rf_solution = solve(rf_job.ph_M_cp);
        ++solves;
      }
    } catch (const std::invalid_argument&) {
      // Apex outside the block: keep the last solution (the supervisor's
      // workspace box stops the probe before it gets there).
    }
    rf_job.solution = rf_solution;
    scanner.inject(rf_job.fault);
    rf_produced = scanner.acquire(rf_job.t_s, *rf_job.solution, rf_job.ph_M_cp);
    if (!rf_produced && !rf_job.fault.dropout) {
      throw std::runtime_error(fmt::format("RF synthesis produced no frame at t = {:.3f} s", rf_job.t_s));
    }
    done();
  });
  // ---- the console (--ui) ------------------------------------------------------
  std::unique_ptr<console::Bridge> bridge;
  std::unique_ptr<console::Server> server;
  // The console's fan is coarser than the snapshots' (0.3 mm pixels: 2.25x
  // fewer bytes to send and colour at the frame rate; the RF lines are ~0.4 mm
  // apart at mid depth anyway). Built only with --ui.
  const elasto::ScanConvertParams ui_scp{0.3e-3};
  std::optional<elasto::ScanConverter> ui_conv_b, ui_conv_s;
  if (ui) {
    ui_conv_b.emplace(ui_scp, frame_tpl.geometry, frame_tpl.lines, frame_tpl.samples, bmode.image);
    ui_conv_s.emplace(ui_scp, frame_tpl.geometry, frame_tpl.lines, frame_tpl.samples, strain_tpl);
  }
  const std::size_t fan_n =
      ui ? static_cast<std::size_t>(ui_conv_b->width()) * static_cast<std::size_t>(ui_conv_b->height()) : 0;
  std::vector<float> ui_b, ui_s;                          // scan-converted images (imaging thread)
  std::vector<std::uint8_t> ui_strain_fan, ui_strain_map; // the newest published strain, encoded
  constexpr float kStrainRange = 0.04f;                   // images encode strain in ±4 % (PROTOCOL.md)
  bool ui_has_strain = false;
  double ui_strain_t = 0.0;
  std::uint64_t ui_strain_id = 0;
  if (ui) {
    bridge = std::make_unique<console::Bridge>(ui_conv_b->width(), ui_conv_b->height(), strain_tpl.lines,
                                               strain_tpl.samples);
    ui_b.resize(fan_n);
    ui_s.resize(fan_n);
    ui_strain_fan.assign(fan_n, 255);
    ui_strain_map.assign(
        static_cast<std::size_t>(strain_tpl.lines) * static_cast<std::size_t>(strain_tpl.samples), 255);
    console::ServerOptions so;
    so.bind = opt.console->bind;
    so.port = opt.console->port;
    so.web_root = opt.console->web_root;
    so.urdf = cfg.robot.urdf;
    so.controller = cfg.controller;
    so.limits.lines = frame_tpl.lines;
    so.limits.samples = frame_tpl.samples;
    nlohmann::json hello;
    std::vector<std::string> joints;
    for (const auto& l : kin->limits()) {
      joints.push_back(l.name);
    }
    const Vector3 c = cfg.robot.phantom_top_center_br_m;
    hello["robot"] = {
        {"name", kin->name()},
        {"urdf", "/robot.urdf"},
        {"joints", joints},
        {"base_link", cfg.robot.base_link},
        {"tip_link", cfg.robot.tip_link},
        {"phantom_top_center_br_m", {c.x(), c.y(), c.z()}},
        {"phantom_size_m", {world.phantom.size_m.x(), world.phantom.size_m.y(), world.phantom.size_m.z()}}};
    const io::ProbeGeometry& g = frame_tpl.geometry;
    hello["probe"] = {{"convex", g.convex},
                      {"lines", frame_tpl.lines},
                      {"samples", frame_tpl.samples},
                      {"radius_m", g.transducer_radius_m},
                      {"pitch_rad", g.scan_line_pitch},
                      {"axial_resolution_m", g.axial_resolution_m}};
    hello["fan"] = {{"width", ui_conv_b->width()},
                    {"height", ui_conv_b->height()},
                    {"x_min_m", ui_conv_b->x_min_m()},
                    {"z_min_m", ui_conv_b->z_min_m()},
                    {"pixel_m", ui_conv_b->pixel_size_m()}};
    hello["strain_grid"] = {{"lines", strain_tpl.lines},
                            {"samples", strain_tpl.samples},
                            {"offset", {strain_tpl.offset[0], strain_tpl.offset[1]}},
                            {"spacing", {strain_tpl.spacing[0], strain_tpl.spacing[1]}}};
    nlohmann::json limits, params;
    const auto& pp = cfg.controller;
    const std::array<double, console::kParamCount> values = {
        pp.palpation.f0_N, pp.palpation.delta_f_N, pp.palpation.period_s, pp.palpation.lambda_f_per_s,
        pp.teleoperation.lambda_te_per_s};
    for (std::size_t i = 0; i < console::kParamCount; ++i) {
      const char* name = console::to_string(static_cast<console::Param>(i));
      limits[name] = {so.limits.params[i].lo, so.limits.params[i].hi};
      params[name] = values[i];
    }
    limits["force_ceiling_N"] = cfg.supervisor.force_ceiling_N;
    hello["limits"] = limits;
    hello["params"] = params;
    hello["handler_limits"] = {{"translation_m", so.limits.handler_translation_m},
                               {"rotation_rad", so.limits.handler_rotation_rad}};
    hello["telemetry_rate_hz"] = so.telemetry_rate_hz;
    hello["strain_range"] = {-kStrainRange, kStrainRange};
    so.hello_json = hello.dump();
    server = std::make_unique<console::Server>(so, *bridge);
    server->start();
    if (opt.on_console_ready) {
      opt.on_console_ready(server->url());
    }
  }
  // Each frame: the B-mode; the strain when a new elastogram was published.
  const auto publish_ui = [&](bool new_strain) {
    (void)elasto::compute_bmode(bp, bmode, elasto_in);
    (void)ui_conv_b->apply(bmode.image, 0.0f, ui_b.data(), fan_n);
    console::ImageSet& im = bridge->image_back();
    for (std::size_t i = 0; i < fan_n; ++i) {
      im.bmode_fan[i] = static_cast<std::uint8_t>(std::lround(255.0f * std::clamp(ui_b[i], 0.0f, 1.0f)));
    }
    im.bmode_frame_id = elasto_in.frame_id;
    im.bmode_t_rf = elasto_in.timestamp_s - clock0;
    if (new_strain) {
      (void)ui_conv_s->apply(stage_out, std::numeric_limits<float>::quiet_NaN(), ui_s.data(), fan_n);
      for (std::size_t i = 0; i < fan_n; ++i) {
        ui_strain_fan[i] = console::encode_strain(ui_s[i], -kStrainRange, kStrainRange);
      }
      const auto L = static_cast<std::size_t>(stage_out.lines),
                 S = static_cast<std::size_t>(stage_out.samples);
      for (std::size_t u = 0; u < L; ++u) {
        for (std::size_t v = 0; v < S; ++v) { // protocol: row-major by sample, line fastest
          ui_strain_map[v * L + u] =
              console::encode_strain(stage_out.data[u * S + v], -kStrainRange, kStrainRange);
        }
      }
      ui_has_strain = true;
      ui_strain_t = stage_stamp - clock0;
      ui_strain_id = stage_frame_id;
    }
    std::copy(ui_strain_fan.begin(), ui_strain_fan.end(), im.strain_fan.begin());
    std::copy(ui_strain_map.begin(), ui_strain_map.end(), im.strain_map.begin());
    im.has_strain = ui_has_strain;
    im.strain_frame_id = ui_strain_id;
    im.strain_t_rf = ui_strain_t;
    im.strain_min = -kStrainRange;
    im.strain_max = kStrainRange;
    bridge->commit_images();
  };
  const auto elasto_body = [&] {
    const auto t_start = WallClock::now();
    const elasto::SequenceResult r = sequence.push(elasto_in);
    score.ms_sum += std::chrono::duration<double, std::milli>(WallClock::now() - t_start).count();
    ++score.frames;
    frame_info[elasto_push_index % frame_info.size()] = elasto_job;
    stage_has_output = r.has_output && r.status == elasto::Status::ok;
    if (!stage_has_output) {
      return;
    }
    {
      // Quality gate: a map mostly of rejected (badly correlated) points is
      // not published; the haptic loop keeps the last one and the
      // supervisor's RF watchdog sees it age.
      const auto& m = sequence.output().data;
      const auto valid = std::count_if(m.begin(), m.end(), [](float v) { return std::isfinite(v); });
      const double fraction = m.empty() ? 0.0 : static_cast<double>(valid) / static_cast<double>(m.size());
      if (fraction < cfg.elasto.min_valid_fraction) {
        stage_has_output = false;
        ++elasto_rejected;
        return;
      }
      min_published_valid = std::min(min_published_valid, fraction);
    }
    stage_out.data = sequence.output().data;
    stage_ref_strain = haptics::reference_strain(stage_out);
    stage_frame_id = elasto_in.frame_id;
    stage_stamp = elasto_in.timestamp_s;
    const FrameInfo& pre = frame_info[r.pre_frame % frame_info.size()];
    const FrameInfo& post = elasto_job;
    // Scored only when both frames share one FEM solution (the truth of a pair
    // across a re-solve is not defined) of the workspace's mesh size.
    const bool same_section = pre.solution && pre.solution == post.solution &&
                              truth_ws.u1.size() == static_cast<Eigen::Index>(pre.solution->mesh.dofs());
    if (same_section &&
        (elasto_push_index % static_cast<std::uint64_t>(cfg.elasto.score_every_frames)) == 0) {
      // Truth of the chosen pair on the pre frame's geometry (the estimate's grid).
      sim::axial_strain_map(*pre.solution, world.probe, pre.ph_M_cp, pre.indentation_m, post.indentation_m,
                            truth_ws, truth);
      try {
        const auto c = elasto::compare_to_truth(stage_out, truth, truth_margin);
        if (std::isfinite(c.snre)) {
          score.snre_sum += c.snre;
          score.bias_sum += c.bias;
          score.rmse_sum += c.rmse;
          ++score.n;
        }
        if (std::isfinite(c.cnr_db)) {
          score.cnr_sum += c.cnr_db;
          ++score.n_cnr;
        }
        // The truth's own figures and the normalised error (issue 13 item 4).
        const auto add = [](double v, double& sum, int& count) {
          sum += std::isfinite(v) ? v : 0.0;
          count += std::isfinite(v) ? 1 : 0;
        };
        add(c.nrmse, score.nrmse_sum, score.n_nrmse);
        add(c.truth_snre, score.truth_snre_sum, score.n_truth_snre);
        add(c.truth_cnr_db, score.truth_cnr_sum, score.n_truth_cnr);
      } catch (const std::invalid_argument&) {
        // No grid point on the truth (probe out of the phantom): not scored.
      }
    }
    if (snapshot_job) {
      snapshot_job = false;
      (void)elasto::compute_bmode(bp, bmode, elasto_in);
      const auto n = static_cast<std::size_t>(conv_b.width()) * static_cast<std::size_t>(conv_b.height());
      std::vector<float> b(n), s(n);
      (void)conv_b.apply(bmode.image, 0.0f, b.data(), n);
      (void)conv_s.apply(stage_out, std::numeric_limits<float>::quiet_NaN(), s.data(), n);
      // Shown as |ε| (unloading gives negative strain), 0 to twice the mean,
      // so that red is always the softest and blue the stiffest tissue.
      const double m = elasto::mean_valid(stage_out);
      if (m < 0.0) {
        for (float& v : s) {
          v = -v;
        }
      }
      elasto::OverlayParams opp;
      opp.strain_min = 0.0;
      opp.strain_max = std::isfinite(m) && std::abs(m) > 1e-4 ? 2.0 * std::abs(m) : 0.01;
      elasto::OverlayRenderer ov(opp, conv_b.width(), conv_b.height());
      (void)ov.render(b.data(), s.data(), n);
      elasto::RgbImage img = ov.image();
      if (roi_w_lines > 0.0) {
        // ROI outline: its four edges in RF pixels, mapped point by point.
        const double u0 = roi_u_job - 0.5 * roi_w_lines, u1 = roi_u_job + 0.5 * roi_w_lines;
        const double v0 = roi_v_job - 0.5 * roi_h_samples, v1 = roi_v_job + 0.5 * roi_h_samples;
        for (int i = 0; i <= 400; ++i) {
          const double f = i / 400.0;
          for (const auto& uv : {std::pair{u0 + f * (u1 - u0), v0}, std::pair{u0 + f * (u1 - u0), v1},
                                 std::pair{u0, v0 + f * (v1 - v0)}, std::pair{u1, v0 + f * (v1 - v0)}}) {
            const auto px = conv_b.pixel_of(uv.first, uv.second);
            const auto ix = static_cast<int>(std::lround(px.x_m));
            const auto iz = static_cast<int>(std::lround(px.z_m));
            if (ix >= 0 && ix < conv_b.width() && iz >= 0 && iz < img.height) {
              auto* p = &img.rgb[3 * (static_cast<std::size_t>(iz) * static_cast<std::size_t>(img.width) +
                                      static_cast<std::size_t>(ix))];
              p[0] = 255;
              p[1] = 255;
              p[2] = 255;
            }
          }
        }
      }
      const std::string file = fmt::format("snapshots/{}_t{:06.2f}.png", snapshot_label, snapshot_t);
      elasto::write_png(out / file, img);
      snapshots.push_back({std::string(snapshot_label), snapshot_t, file});
    }
  };
  StageWorker elasto_stage([&] {
    elasto_body();
    if (ui) {
      publish_ui(stage_has_output);
    }
  });

  // ---- metrics and telemetry --------------------------------------------------
  MetricsParams mp;
  mp.handler_stop_s = cfg.handler_stops_s();
  mp.path_positions = cfg.timeline.haptic_path.positions;
  mp.repetitions = cfg.timeline.haptic_path.repetitions;
  SessionMetrics metrics(mp);
  const long timeline_ticks = std::lround(cfg.duration_s * rate_hz);
  const long log_every = opt.log_every_tick ? 1 : std::max(1L, std::lround(cfg.log_period_s * rate_hz));
  std::vector<SessionTelemetry> rows;
  rows.reserve(static_cast<std::size_t>(timeline_ticks / log_every + 2));
  // Events are kept in fixed storage during the loop (the mode machine's own
  // log, this array) and formatted after it: no allocation per tick.
  struct FaultEvent {
    double t_s = 0.0;
    Fault fault = Fault::none;
  };
  std::array<FaultEvent, 64> fault_events{};
  std::size_t n_faults = 0;

  // ---- calibration (probe in the air, static poses) ---------------------------
  const auto wall0 = WallClock::now();
  const double setup_s = std::chrono::duration<double>(wall0 - setup0).count();
  hw::RobotState rs;
  hw::Wrench wrench;
  std::vector<control::StaticSample> cal_samples;
  auto world_step = [&](double clock_s) -> double {
    robot.advance(dt);
    if (!ui) {
      haptic.advance(dt);
    }
    // Physics on the true pose; the product sees what the robot's link delivers.
    const Matrix4& br_M_cp_true = robot.true_state().br_M_cp;
    const Eigen::Isometry3d ph_M_cp = to_iso(ph_M_br * br_M_cp_true);
    const double d = sim::indentation_m(ph_M_cp);
    const double f_true = d > 0.0 ? solution->force_N(d) : 0.0;
    const Matrix4 br_M_s = br_M_cp_true * geometry::inverse(s_M_cp);
    sensor.sample(clock_s, f_true, geometry::rotation(br_M_s));
    (void)robot.read(clock_s, rs);
    return f_true;
  };
  {
    // Each pose is reached by a pose servo on the start pose (Eq. 6-7 with
    // the start as br_M_cp0 and the pose's rotation as the displacement), so
    // the apex stays where it was and the probe ends where it started.
    control::TeleoperationParams servo;
    servo.lambda_te_per_s = 4.0 / cal.move_s;
    control::TeleoperationPoses poses;
    poses.br_M_cp0 = br_M_cp_start;
    long k = 0;
    for (const Vector3& tu : cal_poses) {
      poses.b_M_h = geometry::make_pose(geometry::rotation_from_theta_u(tu), Vector3::Zero());
      const long n_move = std::lround((cal.move_s + cal.settle_s) * rate_hz);
      const long n_avg = std::lround(cal.average_s * rate_hz);
      Vector6 sum = Vector6::Zero();
      Matrix3 R_meas = Matrix3::Identity();
      for (long j = 0; j < n_move + n_avg; ++j, ++k) {
        const double clock = static_cast<double>(k) * dt;
        (void)world_step(clock);
        poses.br_M_cp = rs.br_M_cp;
        (void)robot.write(clock, control::teleoperation(servo, poses).v_te);
        if (j >= n_move && sensor.read(clock, wrench) == hw::Status::ok) {
          sum += wrench.w;
          R_meas = geometry::rotation(rs.br_M_cp * geometry::inverse(s_M_cp));
        }
      }
      cal_samples.push_back({R_meas, sum / static_cast<double>(n_avg)});
    }
    (void)robot.write(static_cast<double>(k) * dt, Vector6::Zero());
  }
  const control::GravityCalibration calib = control::calibrate(cal_samples, cfg.load.gravity_m_per_s2);

  // ---- the timeline -----------------------------------------------------------
  const auto wall_timeline0 = WallClock::now();
  const double frame_period = scanner.frame_period_s();
  double next_frame_clock = std::ceil(clock0 / frame_period) * frame_period;
  scanner.skip_until(next_frame_clock); // no frames during the calibration
  hw::Status scan_status = scanner.latest(0.0, 0, elasto_in);
  last_frame_id = scan_status == hw::Status::ok ? elasto_in.frame_id : 0;
  bool rf_pending = false, elasto_pending = false;
  int rf_frames = 0;
  std::size_t next_snapshot = 0;
  std::vector<double> snap_times = cfg.snapshot_times_s;
  std::sort(snap_times.begin(), snap_times.end());
  const Vector3 y_cp0 = geometry::rotation(br_M_cp_start).col(1);
  hw::HapticState hs;
  Matrix4 b_M_href = Matrix4::Identity();
  bool palpation_requested = false;
  bool interrupted = false;
  long tick = 0;
  SessionTelemetry row;
  double f_true = 0.0;
  long stalled_ticks = 0;
  long late_periods =
      0; // realtime: whole periods this tick started late  // control ticks not run in the current stall
  long missed_periods = 0; // to report at the next control tick
  long watchdog_ticks = 0; // ticks the robot's command watchdog held the arm
  std::size_t next_reset = 0;
  std::vector<double> resets = cfg.timeline.resets_s;
  std::sort(resets.begin(), resets.end());
  // Per injected fault: when it began, the supervisor's first reaction, the
  // peak true force from its start to the end of the run.
  struct FaultReaction {
    long start_tick = -1;
    long reaction_tick = -1;
    const char* reaction = "";
    double peak_f_true_N = 0.0;
  };
  std::vector<FaultReaction> reactions(faults.entries().size());
  const auto supervisor_state = [](const SupervisorOutput& o) {
    return o.safe_stop ? to_string(o.fault) : degraded_name(o);
  };
  double last_progress = -1e9; // a first line at t = 0
  bool recording = true;
  std::uint64_t handler_seq = 0;
  TickTimes tick_times;
  const long console_every = std::max(1L, std::lround(rate_hz / 30.0));
  double frame_rate_hz = 0.0, rate_window_start = clock0;
  int rate_window_frames = 0;

  for (; tick < timeline_ticks; ++tick) {
    const double t = static_cast<double>(tick) * dt;
    const double clock = clock0 + t;
    if (opt.stop != nullptr && opt.stop->load(std::memory_order_relaxed)) {
      interrupted = true;
      break;
    }
    if (realtime) {
      // The timeline is paced; the start-up calibration before it is not.
      // A tick that starts a period or more late has missed those periods.
      const auto due =
          wall_timeline0 + std::chrono::duration_cast<WallClock::duration>(std::chrono::duration<double>(t));
      const auto now = WallClock::now();
      long late = 0;
      if (now < due) {
        std::this_thread::sleep_until(due);
      } else {
        late = static_cast<long>(std::chrono::duration<double>(now - due).count() / dt);
      }
      missed_periods += std::max(0L, late - late_periods); // the periods this tick newly missed
      late_periods = late;
    }

    // Injected faults act inside the simulated devices (faults.hpp).
    const FaultMask injected = faults.active_mask(t);
    const auto on = [&](FaultType f) { return (injected & bit(f)) != 0; };
    {
      sim::ForceSensorFault sf;
      sf.dropout = on(FaultType::force_dropout);
      sf.nan = on(FaultType::force_nan);
      if (const FaultSpec* f = faults.active(FaultType::force_spike, t)) {
        sf.offset_N += f->magnitude;
      }
      if (const FaultSpec* f = faults.active(FaultType::force_bias_drift, t)) {
        sf.offset_N -= f->magnitude * (t - f->start_s);
      }
      sensor.inject(sf);
      sim::HapticLinkFault hf;
      hf.dropout = on(FaultType::haptic_dropout);
      if (const FaultSpec* f = faults.active(FaultType::haptic_delay, t)) {
        hf.delay_s = f->magnitude;
      }
      haptic.inject(hf);
      sim::RobotLinkFault rl;
      if (const FaultSpec* f = faults.active(FaultType::robot_lag, t)) {
        rl.lag_s = f->magnitude;
      }
      robot.inject(rl);
    }

    // World physics, then the devices' new samples.
    f_true = world_step(clock);
    watchdog_ticks += robot.command_timed_out() ? 1 : 0;

    // Imaging pipeline at the frame boundary (see session.hpp).
    // Lock-step waits for each stage; in real time a stage still busy is not
    // waited for (the control loop never waits for imaging): its next job is
    // skipped and the frame dropped.
    if (clock + 1e-9 >= next_frame_clock) {
      const bool rf_ready = !rf_pending || !realtime || !rf_stage.busy();
      const bool elasto_ready = !elasto_pending || !realtime || !elasto_stage.busy();
      if (rf_pending && rf_ready) {
        rf_stage.wait();
        rf_pending = false;
        rf_frames += rf_produced ? 1 : 0;
        solution = rf_solution; // the world's contact now follows the re-solved section
      }
      if (elasto_pending && elasto_ready) {
        elasto_stage.wait();
        elasto_pending = false;
        if (stage_has_output) {
          published.data = stage_out.data;
          published.frame_id = stage_frame_id;
          elastogram.strain = &published;
          elastogram.reference_strain = stage_ref_strain;
          elastogram.timestamp_s = stage_stamp;
          elastogram.frame_id = stage_frame_id;
          have_elastogram = true;
        }
      }
      if (!elasto_ready) {
        ++elasto_skipped;
      } else if (!rf_pending && scanner.latest(clock, last_frame_id, elasto_in) == hw::Status::ok) {
        last_frame_id = elasto_in.frame_id;
        elasto_job = rf_job;
        elasto_push_index = score.frames;
        if (next_snapshot < snap_times.size() && t >= snap_times[next_snapshot]) {
          snapshot_job = true;
          snapshot_t = t;
          snapshot_label = to_string(modes.mode());
          roi_w_lines =
              modes.mode() == Mode::haptic_feedback ? renderer.probe().roi_lines() * grid.spacing[0] : 0.0;
          roi_h_samples = renderer.probe().roi_samples() * grid.spacing[1];
          roi_u_job = renderer.last().roi_u;
          roi_v_job = renderer.last().roi_v;
          ++next_snapshot;
        }
        elasto_stage.submit();
        elasto_pending = true;
      }
      if (rf_pending) {
        ++rf_skipped;
      } else {
        const Eigen::Isometry3d ph_M_cp = to_iso(ph_M_br * robot.true_state().br_M_cp);
        rf_job.t_s = next_frame_clock;
        rf_job.ph_M_cp = ph_M_cp;
        rf_job.indentation_m = sim::indentation_m(ph_M_cp);
        rf_job.fault.dropout = faults.active(FaultType::rf_dropout, next_frame_clock - clock0) != nullptr;
        rf_job.fault.corrupt = faults.active(FaultType::rf_corrupt, next_frame_clock - clock0) != nullptr;
        rf_stage.submit();
        rf_pending = true;
      }
      next_frame_clock += frame_period;
    }

    for (std::size_t i = 0; i < reactions.size(); ++i) {
      auto& r = reactions[i];
      if (r.start_tick < 0 && t >= faults.entries()[i].start_s) {
        r.start_tick = tick;
      }
      if (r.start_tick >= 0) {
        r.peak_f_true_N = std::max(r.peak_f_true_N, f_true);
      }
    }

    const FaultSpec* stall = faults.active(FaultType::control_stall, t);
    if (stall != nullptr &&
        std::fmod(t - stall->start_s, stall->magnitude + dt) < stall->magnitude - 0.5 * dt) {
      // The control thread does not run: no read, no command (the robot's
      // command watchdog stops the arm). The logger still records the
      // world's truth; the product columns hold the last tick's values.
      ++stalled_ticks;
      row.control.t_s = t;
      row.f_true = f_true;
      row.injected = injected;
      if (tick % log_every == 0) {
        rows.push_back(row);
      }
      continue;
    }
    missed_periods += stalled_ticks;
    stalled_ticks = 0;

    // ---- product side: read the interfaces --------------------------------
    const hw::Status fs = sensor.read(clock, wrench);
    const Matrix3 b_R_s = geometry::rotation(rs.br_M_cp * geometry::inverse(s_M_cp));
    // A stale sample still has its stamp: the supervisor judges its age.
    const double f_meas = fs == hw::Status::ok || fs == hw::Status::stale
                              ? control::compression_force_N(calib, b_R_s, wrench.w, s_M_cp)
                              : kNaN;
    const auto tick_start = WallClock::now();
    if (ui) {
      // Stamped with its arrival on the session clock (paced to the wall
      // clock), not with the tick that read it: a tick catching up after a
      // hiccup must not make a fresh message look old.
      console::HandlerInput h;
      std::uint64_t seq = 0;
      std::chrono::steady_clock::time_point received{};
      if (bridge->handler(h, seq, received)) {
        const double arrival = clock0 + std::chrono::duration<double>(received - wall_timeline0).count();
        console_handler.update(std::min(arrival, clock), h, seq != handler_seq);
        handler_seq = seq;
      }
    }
    (void)haptic_dev.read(clock, hs);
    const bool in_contact = f_meas > cfg.contact_threshold_N;

    // Operator reset: clears the degraded states; leaves SafeStop (to Idle).
    const auto operator_reset = [&]() -> bool {
      if (!supervisor.reset(f_meas)) {
        return false;
      }
      if (modes.mode() == Mode::safe_stop) {
        (void)modes.request(t, ModeEvent::reset, in_contact);
      } else if (ctrl.holding()) {
        ctrl.engage_palpation(t, f_meas); // the oscillation resumes after the engage ramp
      }
      return true;
    };
    ModeResult mr;
    bool stop_requested = false;
    if (ui) {
      // At most one mode request per tick; other commands are applied as they come.
      console::Command cmd;
      while (!mr.accepted && mr.refusal == Refusal::none && bridge->next_command(cmd)) {
        console::CommandResult res;
        res.client_id = cmd.client_id;
        res.id = cmd.message.id;
        res.ok = true;
        const auto& m = cmd.message;
        using T = console::ClientMessage::Type;
        using C = console::CommandName;
        if (m.type == T::command) {
          switch (m.command) {
          case C::start_palpation: mr = modes.request(t, ModeEvent::start_palpation, in_contact); break;
          case C::teleoperation: mr = modes.request(t, ModeEvent::button_teleoperation, in_contact); break;
          case C::haptic_feedback: mr = modes.request(t, ModeEvent::button_haptic, in_contact); break;
          case C::stop: stop_requested = true; break;
          case C::reset:
            if (!operator_reset()) {
              res.ok = false;
              set_message(res, "reset refused: the force is above the ceiling");
            }
            break;
          }
          if (mr.refusal != Refusal::none) {
            res.ok = false;
            set_message(res, to_string(mr.refusal));
          }
        } else if (m.type == T::set_params) {
          if (modes.mode() != Mode::idle) {
            res.ok = false;
            set_message(res, "parameters can be changed only in idle (stop, reset, then set them)");
          } else {
            // Checked by the server against the same limits (ControllerParams::validate).
            console::apply_params(m.params, cfg.controller);
            ctrl = control::FusedController(cfg.controller);
          }
        } else if (m.type == T::roi) {
          if (modes.mode() != Mode::haptic_feedback) {
            res.ok = false;
            set_message(res, "the ROI can be moved only in haptic feedback");
          } else {
            b_M_href = hs.b_M_h;
            renderer.start(m.u, m.v);
          }
        } else if (m.type == T::recording) {
          recording = m.on;
        }
        bridge->reply(res);
      }
    } else {
      if (!palpation_requested && t >= cfg.timeline.palpation_start_s) {
        palpation_requested = true;
        mr = modes.request(t, ModeEvent::start_palpation, in_contact);
      } else if (!supervisor.last().haptic_lost) {
        // (While the haptic device is lost its buttons are not believed.)
        mr = modes.buttons(t, hs.button[0], hs.button[1], in_contact);
      }
      for (; next_reset < resets.size() && t >= resets[next_reset]; ++next_reset) {
        (void)operator_reset();
      }
    }
    if (mr.accepted) {
      if (mr.actions.engage_palpation) {
        ctrl.engage_palpation(t, f_meas);
      }
      if (mr.actions.record_teleop_references) {
        ctrl.start_teleoperation(hs.b_M_h, rs.br_M_cp);
      }
      if (mr.actions.stop_teleoperation) {
        ctrl.stop_teleoperation();
      }
      if (mr.actions.record_haptic_reference) {
        b_M_href = hs.b_M_h;
        renderer.start(roi_u0, roi_v0);
      }
    }

    double K = cfg.controller.palpation.contact_stiffness_N_per_m;
    if (cfg.online_stiffness && ctrl.engaged() && std::isfinite(f_meas)) {
      K = k_est.update(y_cp0.dot(geometry::translation(rs.br_M_cp)), f_meas);
      (void)ctrl.set_contact_stiffness(K);
    }

    control::ControllerInput in;
    in.t_s = t;
    in.f_meas_N = f_meas;
    in.br_M_cp = rs.br_M_cp;
    in.b_M_h = hs.b_M_h;
    const control::ControllerOutput& co = ctrl.step(in);

    SupervisorInput si;
    si.t_s = clock;
    si.f_meas_N = f_meas;
    si.force_stamp_s = wrench.t_s;
    si.robot_stamp_s = rs.t_s;
    si.haptic_stamp_s = hs.t_s;
    si.rf_stamp_s = have_elastogram ? elastogram.timestamp_s : clock;
    si.teleoperation_active = ctrl.teleoperation_active();
    si.haptics_active = modes.mode() == Mode::haptic_feedback;
    si.missed_periods = static_cast<int>(std::min<long>(missed_periods, 1000000));
    missed_periods = 0;
    si.br_M_cp = rs.br_M_cp;
    si.stop_requested = stop_requested;
    si.v_cmd = co.status == control::ControlStatus::ok ? co.v_p : Vector6::Zero();
    const SupervisorOutput& so = supervisor.step(si);
    if (so.safe_stop && modes.mode() != Mode::safe_stop) {
      (void)modes.request(t, ModeEvent::fault, in_contact);
      ctrl.disengage();
      if (n_faults < fault_events.size()) {
        fault_events[n_faults++] = {t, so.fault};
      }
    }
    if (so.haptic_lost) {
      const ModeResult lost = modes.request(t, ModeEvent::haptic_lost, in_contact);
      if (lost.accepted) {
        ctrl.stop_teleoperation();
        ctrl.hold_force(t);
      }
    }
    for (auto& r : reactions) {
      if (r.start_tick >= 0) {
        if (r.reaction_tick < 0 && *supervisor_state(so) != '\0') {
          r.reaction_tick = tick;
          r.reaction = supervisor_state(so);
        }
      }
    }
    (void)robot.write(clock, so.v_cp);

    // Haptic loop.
    int path_index = -1, repetition = -1;
    double fz = 0.0;
    const bool haptic_on = modes.mode() == Mode::haptic_feedback;
    if (haptic_on) {
      const Vector3 dh = geometry::translation(geometry::inverse(b_M_href) * hs.b_M_h);
      haptics::HapticInput hin{clock, dh.x(), dh.y(), dh.z()};
      const haptics::HapticOutput& ho =
          renderer.tick(hin, have_elastogram && !so.fade_haptics ? &elastogram : nullptr);
      fz = ho.fz_N;
      if (!ui) {
        op.path_state(t, path_index, repetition);
      }
    }
    (void)haptic_dev.write_force(clock, fz);
    tick_times.add(
        static_cast<float>(std::chrono::duration<double, std::micro>(WallClock::now() - tick_start).count()));

    // Metrics (every tick) and telemetry (every log_every ticks).
    const Mode mode = modes.mode();
    const bool oscillating =
        ctrl.engaged() && t - cfg.timeline.palpation_start_s >= cfg.controller.palpation.oscillation_delay_s;
    if (ctrl.engaged() && co.status == control::ControlStatus::ok && mode != Mode::safe_stop) {
      metrics.force_sample(phase_of(mode, oscillating), co.e_f_N);
    }
    // ‖e_te‖ over the five directions the teleoperation controls: the y
    // translation belongs to the force task (Eq. 10) and follows the palpation.
    Vector6 e_free = co.e_te;
    e_free(1) = 0.0;
    metrics.teleop_sample(t, co.teleoperation_active, e_free.norm());
    if (haptic_on) {
      metrics.haptic_sample(path_index, repetition, fz);
    }
    {
      // Filled every tick (a stall holds it), logged every log_every ticks.
      row.control = ControlTelemetry::from(t, mode, f_meas, rs.br_M_cp, co);
      row.haptic_on = haptic_on;
      row.roi_u = renderer.last().roi_u;
      row.roi_v = renderer.last().roi_v;
      row.strain_roi = renderer.last().roi_strain;
      row.k_rendered = renderer.last().k_rendered_N_per_m;
      row.haptic_fz = fz;
      row.frame_id = have_elastogram ? elastogram.frame_id : 0;
      row.path_index = path_index;
      row.repetition = repetition;
      row.f_true = f_true;
      row.k_est = K;
      row.fault = so.safe_stop ? to_string(so.fault) : "";
      row.degraded = degraded_name(so);
      row.injected = injected;
      row.overruns = so.total_overruns;
      row.indentation_m = so.indentation_m;
    }
    if (tick % log_every == 0 && recording) {
      rows.push_back(row);
    }
    if (ui && tick % console_every == 0) {
      console::TelemetrySnapshot c;
      c.t_s = t;
      c.mode = to_string(mode).data(); // the names are static strings
      c.contact = in_contact;
      c.f_des_N = co.desired.f_N;
      c.f_meas_N = f_meas;
      c.f_true_N = f_true;
      c.haptic_fz_N = fz;
      c.fault = row.fault;
      c.degraded = row.degraded;
      c.overruns = so.total_overruns;
      c.frame_id = have_elastogram ? elastogram.frame_id : 0;
      c.frame_rate_hz = frame_rate_hz;
      c.rf_latency_s = have_elastogram ? clock - elastogram.timestamp_s : 0.0;
      tick_times.stats(c.tick_us_median, c.tick_us_p99, c.tick_us_max);
      c.roi_valid = haptic_on;
      c.roi_u = renderer.last().roi_u;
      c.roi_v = renderer.last().roi_v;
      c.roi_w_lines = renderer.probe().roi_lines() * grid.spacing[0];
      c.roi_h_samples = renderer.probe().roi_samples() * grid.spacing[1];
      c.roi_strain = renderer.last().roi_strain;
      c.roi_k = renderer.last().k_rendered_N_per_m;
      c.n_joints = std::min(rs.n_joints, 8);
      for (int i = 0; i < c.n_joints; ++i) {
        c.q[static_cast<std::size_t>(i)] = rs.q(i);
      }
      for (std::size_t e = 0; e < c.br_M_cp.size(); ++e) { // row-major
        c.br_M_cp[e] = rs.br_M_cp(static_cast<Eigen::Index>(e / 4), static_cast<Eigen::Index>(e % 4));
      }
      c.recording = recording;
      c.deadman = console_handler.deadman();
      const auto& pp = cfg.controller;
      c.params = {pp.palpation.f0_N, pp.palpation.delta_f_N, pp.palpation.period_s,
                  pp.palpation.lambda_f_per_s, pp.teleoperation.lambda_te_per_s};
      bridge->publish(c);
    }
    if (ui && clock - rate_window_start >= 1.0) {
      frame_rate_hz = static_cast<double>(rf_frames - rate_window_frames) / (clock - rate_window_start);
      rate_window_start = clock;
      rate_window_frames = rf_frames;
    }
    if (opt.progress != nullptr && t - last_progress >= 10.0) {
      last_progress = t;
      const double wall = std::chrono::duration<double>(WallClock::now() - wall_timeline0).count();
      *opt.progress << fmt::format("  t = {:6.1f} s  mode {:<15}  f = {:5.2f} N  ({:.2f}x real time)\n", t,
                                   to_string(mode), f_meas, wall > 0 ? t / wall : 0.0)
                    << std::flush;
    }
  }
  if (rf_pending) {
    rf_stage.wait();
    rf_frames += rf_produced ? 1 : 0;
  }
  if (elasto_pending) {
    elasto_stage.wait();
  }
  // The real-time factor is that of the timeline (the calibration before it
  // has no imaging and would flatter it).
  const double wall_s = std::chrono::duration<double>(WallClock::now() - wall_timeline0).count();
  const double calibration_wall_s = std::chrono::duration<double>(wall_timeline0 - wall0).count();
  const double simulated_s = static_cast<double>(tick) * dt;

  // ---- run folder ---------------------------------------------------------------
  SessionResult result;
  result.simulated_s = simulated_s;
  result.wall_s = wall_s;
  result.realtime_factor = wall_s > 0.0 ? simulated_s / wall_s : 0.0;
  result.ticks = tick + cal_ticks;
  result.rf_frames = rf_frames;
  result.interrupted = interrupted;
  {
    const auto file = out / "telemetry.csv";
    std::ofstream csv(file);
    write_session_header(csv);
    csv << '\n';
    for (const auto& r : rows) {
      write_session_row(csv, r);
      csv << '\n';
    }
    csv.close();
    if (!csv) {
      throw std::runtime_error("cannot write '" + file.string() + "'");
    }
    result.telemetry_rows = static_cast<long>(rows.size());
    result.files.push_back("telemetry.csv");
  }

  ReportData d;
  d.scenario_file = cfg.source.string();
  d.seed = cfg.seed;
  d.robot = kin->name();
  d.simulated_s = simulated_s;
  d.wall_s = wall_s;
  d.realtime_paced = realtime;
  d.stiffness_mode = cfg.online_stiffness ? "online_rls" : "configured";
  d.stiffness_configured_N_per_m = cfg.controller.palpation.contact_stiffness_N_per_m;
  d.stiffness_final_N_per_m = cfg.online_stiffness ? k_est.stiffness() : d.stiffness_configured_N_per_m;
  d.palpation_period_s = cfg.controller.palpation.period_s;
  d.f0_N = cfg.controller.palpation.f0_N;
  d.delta_f_N = cfg.controller.palpation.delta_f_N;
  d.lambda_f_per_s = cfg.controller.palpation.lambda_f_per_s;
  d.lambda_te_per_s = cfg.controller.teleoperation.lambda_te_per_s;
  d.calib_mass_kg = calib.mass_kg;
  d.calib_com_m = {calib.com_s_m.x(), calib.com_s_m.y(), calib.com_s_m.z()};
  d.calib_force_residual_N = calib.force_residual_rms_N;
  d.calib_poses = calib.samples;
  d.snre = score.n > 0 ? score.snre_sum / score.n : kNaN;
  d.cnr_db = score.n_cnr > 0 ? score.cnr_sum / score.n_cnr : kNaN;
  d.strain_bias = score.n > 0 ? score.bias_sum / score.n : kNaN;
  d.strain_rmse = score.n > 0 ? score.rmse_sum / score.n : kNaN;
  d.strain_nrmse = score.n_nrmse > 0 ? score.nrmse_sum / score.n_nrmse : kNaN;
  d.truth_snre = score.n_truth_snre > 0 ? score.truth_snre_sum / score.n_truth_snre : kNaN;
  d.truth_cnr_db = score.n_truth_cnr > 0 ? score.truth_cnr_sum / score.n_truth_cnr : kNaN;
  d.elasto_frames_scored = score.n;
  d.elasto_ms_per_frame = score.frames > 0 ? score.ms_sum / score.frames : kNaN;
  d.rf_frames = rf_frames;
  {
    // Phase windows from the mode log of the telemetry rows.
    Mode cur = Mode::idle;
    double start = 0.0;
    bool osc = false;
    for (const auto& r : rows) {
      const Mode m = r.control.mode;
      const bool o =
          r.control.t_s - cfg.timeline.palpation_start_s >= cfg.controller.palpation.oscillation_delay_s;
      if (m != cur || (m == Mode::palpation && o != osc)) {
        if (cur != Mode::idle && cur != Mode::safe_stop) {
          d.phases.push_back({phase_of(cur, osc), start, r.control.t_s});
        }
        cur = m;
        osc = o;
        start = r.control.t_s;
      }
    }
    if (cur != Mode::idle && cur != Mode::safe_stop && !rows.empty()) {
      d.phases.push_back({phase_of(cur, osc), start, rows.back().control.t_s});
    }
  }
  for (std::size_t i = 0; i < modes.log_size(); ++i) {
    const ModeRecord& rec = modes.record(i);
    d.mode_log.push_back(fmt::format(
        "t = {:.3f} s: {} -> {} ({}){}", rec.t_s, to_string(rec.from), to_string(rec.to),
        to_string(rec.event),
        rec.refusal == Refusal::none ? "" : fmt::format(", refused: {}", to_string(rec.refusal))));
  }
  for (std::size_t i = 0; i < n_faults; ++i) {
    d.faults.push_back(
        fmt::format("t = {:.3f} s: {} -> safe_stop", fault_events[i].t_s, to_string(fault_events[i].fault)));
  }
  d.snapshots = snapshots;
  d.notes.push_back(
      fmt::format("set-up (URDF, IK, scatterers, FEM, FFT plans, LUTs): {:.2f} s wall, before the "
                  "simulated clock starts",
                  setup_s));
  d.notes.push_back(fmt::format(
      "gravity/bias calibration at start-up: {} static poses in {:.2f} s simulated, {:.2f} s wall "
      "(not logged, not in the real-time factor)",
      calib.samples, clock0, calibration_wall_s));
  d.notes.push_back(
      fmt::format("FEM solves: {} (the section is re-solved when the probe moves by more than {} m "
                  "laterally or {} rad)",
                  solves, world.fem.resolve_lateral_threshold_m, world.fem.resolve_angle_threshold_rad));
  d.notes.push_back(fmt::format("wall time per RF frame: synthesis {:.1f} ms, elastography {:.1f} ms (mean; "
                                "each on its own thread)",
                                rf_frames > 0 ? rf_ms_sum / rf_frames : 0.0, d.elasto_ms_per_frame));
  d.notes.push_back(fmt::format("elastogram latency to the haptic loop: {:.0f} ms (two frame periods)",
                                2000.0 * frame_period));
  d.notes.push_back(fmt::format("elastograms not published (valid fraction under {}): {}; smallest valid "
                                "fraction published: {:.2f}",
                                cfg.elasto.min_valid_fraction, elasto_rejected, min_published_valid));
  d.notes.push_back(
      fmt::format("control periods missed: {}; robot command watchdog holding the arm: {} ticks",
                  supervisor.last().total_overruns, watchdog_ticks));
  if (ui) {
    std::uint64_t n_handler = 0;
    double max_gap = 0.0;
    bridge->handler_stats(n_handler, max_gap);
    d.notes.push_back(
        fmt::format("console: {} image and {} telemetry messages sent; {} handler messages, longest "
                    "gap {:.0f} ms",
                    server->images_sent(), server->telemetry_sent(), n_handler, 1000.0 * max_gap));
    if (opt.progress != nullptr) {
      *opt.progress << "sim: " << d.notes.back() << '\n';
    }
  }
  if (realtime) {
    d.notes.push_back(
        fmt::format("real time: frame boundaries with RF synthesis still busy (frame dropped): {}; "
                    "with elastography still busy: {}",
                    rf_skipped, elasto_skipped));
  }
  for (std::size_t i = 0; i < reactions.size(); ++i) {
    const FaultSpec& f = faults.entries()[i];
    const FaultReaction& r = reactions[i];
    const std::string mag =
        magnitude_unit(f.type).empty() ? "" : fmt::format(" {} {}", f.magnitude, magnitude_unit(f.type));
    d.notes.push_back(fmt::format(
        "injected {}{} on [{:.3f}, {:.3f}) s: {}; peak true force from its start {:.2f} N", to_string(f.type),
        mag, f.start_s, f.start_s + f.duration_s,
        r.start_tick < 0      ? std::string("never reached")
        : r.reaction_tick < 0 ? std::string("no supervisor reaction")
                              : fmt::format("{} after {} ticks", r.reaction, r.reaction_tick - r.start_tick),
        r.peak_f_true_N));
  }
  if (interrupted) {
    d.notes.push_back(
        fmt::format("interrupted at t = {:.3f} s (controlled stop)", static_cast<double>(tick) * dt));
  }
  write_haptic_positions_csv(out / "haptic_positions.csv", metrics.haptic());
  result.files.push_back("haptic_positions.csv");
  std::vector<std::string> figures;
  if (opt.figures) {
    figures = write_figures(out, d);
  }
  write_summary_json(out / "summary.json", metrics, d);
  write_report_md(out / "report.md", metrics, d, figures);
  result.files.push_back("summary.json");
  result.files.push_back("report.md");
  for (const auto& f : figures) {
    result.files.push_back(f);
  }
  for (const auto& s : snapshots) {
    result.files.push_back(s.file);
  }
  return result;
}

} // namespace palpa::runtime

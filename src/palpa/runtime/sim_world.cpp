#include "palpa/runtime/sim_world.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <utility>

#include <fmt/format.h>

#include "palpa/control/teleoperation.hpp"
#include "palpa/elasto/estimator.hpp"
#include "palpa/elasto/metrics.hpp"
#include "palpa/runtime/realtime.hpp"
#include "palpa/runtime/startup_calibration.hpp"
#include "palpa/sim/rf.hpp"

namespace palpa::runtime {

using geometry::Matrix3;
using geometry::Matrix4;
using geometry::Vector3;
using geometry::Vector6;

namespace {

Eigen::Isometry3d to_iso(const Matrix4& M) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = M.topLeftCorner<3, 3>();
  T.translation() = M.topRightCorner<3, 1>();
  return T;
}

/// The phantom frame in the robot base: origin at the top-surface centre,
/// x_ph = x_br, y_ph = −z_br (depth), z_ph = y_br.
Matrix4 base_to_phantom(const ArmSetup& r) {
  Matrix3 br_R_ph;
  br_R_ph << 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0;
  return geometry::make_pose(br_R_ph, r.phantom_top_center_br_m);
}

kinematics::JointVector ik_seed(const SessionConfig& cfg, const kinematics::RobotKinematics& kin) {
  kinematics::JointVector seed = kinematics::JointVector::Zero(kin.dof());
  if (cfg.product.robot.q_seed.empty()) {
    return seed;
  }
  if (static_cast<int>(cfg.product.robot.q_seed.size()) != kin.dof()) {
    throw io::ConfigError(fmt::format("{}: key 'robot.q_seed' has {} values: expected {} for {}",
                                      cfg.source.string(), cfg.product.robot.q_seed.size(), kin.dof(),
                                      cfg.product.robot.urdf.string()));
  }
  for (int i = 0; i < kin.dof(); ++i) {
    seed(i) = cfg.product.robot.q_seed[static_cast<std::size_t>(i)];
  }
  return seed;
}

} // namespace

// ---- the scripted operator ---------------------------------------------------

ScriptedOperator::ScriptedOperator(const OperatorTimeline& t, double t0_s) : t_(t), t0_(t0_s) {
  const double end = t.handler_segments.empty() ? 0.0 : t.handler_segments.back().end_s;
  end_of_teleop_ = handler_displacement(t.handler_segments, end + 1e9);
}

Matrix4 ScriptedOperator::b_M_h_rest() {
  return geometry::make_pose(Matrix3::Identity(), Vector3(0.0, 0.0, 0.15));
}

Matrix4 ScriptedOperator::b_M_target(double clock_s) const noexcept {
  const double t = clock_s - t0_;
  if (t < t_.haptic_button_s) {
    return b_M_h_rest() * handler_displacement(t_.handler_segments, t);
  }
  const auto& p = t_.haptic_path;
  const Vector3 off = path_offset(t) + Vector3(0.0, 0.0, -p.push_depth_m * push_progress(t));
  return b_M_h_rest() * end_of_teleop_ * geometry::make_pose(Matrix3::Identity(), off);
}

bool ScriptedOperator::button(int index, double clock_s) const noexcept {
  const double t = clock_s - t0_;
  const double at = index == 0 ? t_.teleoperation_button_s : t_.haptic_button_s;
  return t >= at && t < at + t_.button_hold_s;
}

void ScriptedOperator::path_state(double t, int& index, int& repetition) const noexcept {
  t_.haptic_path.state(t, index, repetition);
}

double ScriptedOperator::push_progress(double t) const noexcept {
  const auto& p = t_.haptic_path;
  return raised_cosine(t, p.start_s - p.push_ramp_s, p.start_s);
}

/// Continuous motion along the square (x right, y deeper), one lap per
/// repetition, starting and ending at the corner where the ROI starts.
Vector3 ScriptedOperator::path_offset(double t) const noexcept {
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

ScriptedOperatorPort::ScriptedOperatorPort(const OperatorTimeline& t)
    : palpation_start_s_(t.palpation_start_s), resets_(t.resets_s) {
  std::sort(resets_.begin(), resets_.end());
}

void ScriptedOperatorPort::on_tick(ControlLoop& loop, const TickOutput& sensed) noexcept {
  const double t = loop.tick_time();
  if (!palpation_requested_ && t >= palpation_start_s_) {
    palpation_requested_ = true;
    (void)loop.request(ModeEvent::start_palpation);
  } else if (!loop.supervisor().last().haptic_lost) {
    // (While the haptic device is lost its buttons are not believed.)
    (void)loop.buttons(sensed.haptic.button[0], sensed.haptic.button[1]);
  }
  for (; next_reset_ < resets_.size() && t >= resets_[next_reset_]; ++next_reset_) {
    (void)loop.reset();
  }
}

// ---- the world ------------------------------------------------------------------

SimWorld::SimWorld(const SessionConfig& cfg)
    : cfg_(cfg), faults_(cfg.world.faults), dt_(1.0 / cfg.product.controller.palpation.rate_hz),
      s_M_cp_(cfg.product.robot.s_M_cp()),
      e_M_s_(geometry::make_pose(Matrix3::Identity(), Vector3(0.0, 0.0, cfg.product.robot.sensor_offset_m))),
      br_M_ph_(base_to_phantom(cfg.world.arm)), ph_M_br_(geometry::inverse(br_M_ph_)),
      solver_(cfg.world.scenario.probe, cfg.world.scenario.fem), rf_stage_([this] { rf_work(); }) {
  const sim::Scenario& world = cfg.world.scenario;
  // Start pose: apex above the scenario's probe position, facing down.
  ph_M_cp_start_.linear() =
      Eigen::AngleAxisd(world.pose.yaw_rad, Eigen::Vector3d::UnitY()).toRotationMatrix();
  ph_M_cp_start_.translation() =
      Eigen::Vector3d(world.pose.lateral_m, -cfg.world.arm.start_height_m, world.pose.elevation_m);
  br_M_cp_start_ = br_M_ph_ * ph_M_cp_start_.matrix();
  kin_ = kinematics::RobotKinematics::load_urdf(cfg.product.robot.urdf, cfg.product.robot.base_link,
                                                cfg.product.robot.tip_link);
  const auto ik = kinematics::inverse_kinematics(*kin_, br_M_cp_start_ * geometry::inverse(e_M_s_ * s_M_cp_),
                                                 ik_seed(cfg, *kin_));
  if (!ik.converged) {
    throw io::ConfigError(fmt::format(
        "{}: the start pose (probe {} m above the phantom at placement.phantom_top_center_br_m) is not "
        "reachable "
        "by {} from robot.q_seed: IK error {:.3g} m, {:.3g} rad; move the phantom or give a better seed",
        cfg.source.string(), cfg.world.arm.start_height_m, cfg.product.robot.urdf.string(),
        ik.position_error_m, ik.rotation_error_rad));
  }
  sim::SimulatedRobotParams rp;
  rp.urdf = cfg.product.robot.urdf;
  rp.base_link = cfg.product.robot.base_link;
  rp.tip_link = cfg.product.robot.tip_link;
  rp.e_M_s = e_M_s_;
  rp.s_M_cp = s_M_cp_;
  rp.q0 = ik.q;
  rp.actuator_time_constant_s = cfg.world.arm.actuator_time_constant_s;
  rp.dls = cfg.product.robot.dls;
  rp.command_timeout_s = cfg.world.arm.command_timeout_s;
  robot_ = std::make_unique<sim::SimulatedRobot>(rp);
  robot_->configure();

  sim::SimulatedForceSensorParams fp;
  fp.s_M_cp = s_M_cp_;
  fp.load = cfg.world.load;
  fp.force_noise_N = cfg.world.force_noise_N;
  fp.torque_noise_Nm = cfg.world.torque_noise_Nm;
  fp.seed = static_cast<unsigned>(cfg.seed & 0xffffffffU);
  sensor_ = std::make_unique<sim::SimulatedForceSensor>(fp);
  sensor_->configure();

  // The timeline starts once the calibration is done.
  cal_ticks_ = StartupCalibration(cfg.product.calibration, cfg.product.controller.palpation.rate_hz,
                                  br_M_cp_start_, s_M_cp_)
                   .ticks();
  clock0_ = static_cast<double>(cal_ticks_) * dt_;

  op_ = std::make_unique<ScriptedOperator>(cfg.world.timeline, clock0_);
  haptic_ = std::make_unique<sim::SimulatedHaptic>(cfg.world.hand, *op_);
  haptic_->configure();
  scanner_ = std::make_unique<sim::SimulatedScanner>(world);
  if (world.rf.threads > 1) {
    rf_split_ = std::make_unique<RfPartSplit>();
    scanner_->set_part_runner(rf_split_.get());
  }
  scanner_->configure();
  robot_->activate();
  sensor_->activate();
  haptic_->activate();
  scanner_->activate();
  solution_ = solve(ph_M_cp_start_);
  start_solution_ = solution_;
  rf_solution_ = solution_;
}

RfPartSplit::RfPartSplit() : helper_([this] { loop(); }) {}

RfPartSplit::~RfPartSplit() {
  {
    const std::lock_guard lock(m_);
    quit_ = true;
  }
  cv_.notify_all();
  helper_.join();
}

void RfPartSplit::part1(sim::RfSimulator& sim, io::RfFrame& out, bool finish) noexcept {
  if (finish) {
    sim.finish_part(1, out);
  } else {
    sim.splat_part(1);
  }
}

void RfPartSplit::loop() {
  std::unique_lock lock(m_);
  std::uint64_t seen = 0;
  for (;;) {
    cv_.wait(lock, [&] { return quit_ || gen_ != seen; });
    if (quit_) {
      return;
    }
    seen = gen_; // the latest step (an older one the caller has done itself)
    if (const std::optional<int> nice = std::exchange(nice_, std::nullopt)) {
      (void)set_current_thread_nice(*nice); // the RF stage's thread reports its own result
    }
    sim::RfSimulator* sim = sim_;
    io::RfFrame* out = out_;
    const bool finish = finish_;
    lock.unlock();
    std::uint64_t expect = seen - 1;
    const bool mine = claimed_.compare_exchange_strong(expect, seen);
    if (mine) {
      part1(*sim, *out, finish);
      helped_.fetch_add(1);
    }
    lock.lock();
    if (mine) {
      finished_ = seen;
      cv_.notify_all();
    }
  }
}

void RfPartSplit::step(bool finish) noexcept {
  static_assert(sim::kRfParts == 2, "one helper for the second part");
  std::uint64_t g = 0;
  {
    const std::lock_guard lock(m_);
    g = ++gen_;
    finish_ = finish;
  }
  cv_.notify_all();
  if (finish) {
    sim_->finish_part(0, *out_);
  } else {
    sim_->splat_part(0);
  }
  std::uint64_t expect = g - 1;
  if (claimed_.compare_exchange_strong(expect, g)) {
    part1(*sim_, *out_, finish); // the helper has not started it: here
    return;
  }
  std::unique_lock lock(m_);
  cv_.wait(lock, [&] { return finished_ == g; });
}

void RfPartSplit::set_nice(int nice) {
  const std::lock_guard lock(m_);
  nice_ = nice;
}

void RfPartSplit::run(sim::RfSimulator& sim, io::RfFrame& out) noexcept {
  {
    const std::lock_guard lock(m_);
    sim_ = &sim;
    out_ = &out;
  }
  step(false); // stage 1 of both parts
  step(true);  // stage 2: reads both parts' bins
}

std::shared_ptr<const sim::ContactSolution> SimWorld::solve(const Eigen::Isometry3d& ph_M_cp) {
  auto s = std::make_shared<sim::ContactSolution>();
  solver_.solve(cfg_.world.scenario.phantom, ph_M_cp, *s);
  ++solves_;
  return s;
}

double SimWorld::advance(double clock_s, bool move_hand) noexcept {
  robot_->advance(dt_);
  if (move_hand) {
    haptic_->advance(dt_);
  }
  // Physics on the true pose; the product sees what the robot's link delivers.
  const Matrix4& br_M_cp_true = robot_->true_state().br_M_cp;
  const Eigen::Isometry3d ph_M_cp = to_iso(ph_M_br_ * br_M_cp_true);
  const double d = sim::indentation_m(ph_M_cp);
  const double f_true = d > 0.0 ? solution_->force_N(d) : 0.0;
  const Matrix4 br_M_s = br_M_cp_true * geometry::inverse(s_M_cp_);
  sensor_->sample(clock_s, f_true, geometry::rotation(br_M_s));
  return f_true;
}

control::GravityCalibration SimWorld::calibrate() {
  StartupCalibration cal(cfg_.product.calibration, cfg_.product.controller.palpation.rate_hz, br_M_cp_start_,
                         s_M_cp_);
  for (long k = 0;; ++k) {
    const double clock = static_cast<double>(k) * dt_;
    if (cal.moving()) {
      (void)advance(clock, true);
    }
    if (cal.step(clock, *robot_, *sensor_)) {
      break;
    }
  }
  return cal.result();
}

void SimWorld::inject(double t) noexcept {
  const FaultMask injected = faults_.active_mask(t);
  const auto on = [&](FaultType f) { return (injected & bit(f)) != 0; };
  sim::ForceSensorFault sf;
  sf.dropout = on(FaultType::force_dropout);
  sf.nan = on(FaultType::force_nan);
  if (const FaultSpec* f = faults_.active(FaultType::force_spike, t)) {
    sf.offset_N += f->magnitude;
  }
  if (const FaultSpec* f = faults_.active(FaultType::force_bias_drift, t)) {
    sf.offset_N -= f->magnitude * (t - f->start_s);
  }
  sensor_->inject(sf);
  sim::HapticLinkFault hf;
  hf.dropout = on(FaultType::haptic_dropout);
  if (const FaultSpec* f = faults_.active(FaultType::haptic_delay, t)) {
    hf.delay_s = f->magnitude;
  }
  haptic_->inject(hf);
  sim::RobotLinkFault rl;
  if (const FaultSpec* f = faults_.active(FaultType::robot_lag, t)) {
    rl.lag_s = f->magnitude;
  }
  robot_->inject(rl);
}

void SimWorld::rf_work() {
  const auto t_start = std::chrono::steady_clock::now();
  // The world first: the section under the probe may have moved, re-solve it.
  try {
    if (sim::section_changed(cfg_.world.scenario.fem, rf_solution_->section,
                             sim::section_for(cfg_.world.scenario.phantom, rf_job_.ph_M_cp))) {
      rf_solution_ = solve(rf_job_.ph_M_cp);
    }
  } catch (const std::invalid_argument&) {
    // Apex outside the block: keep the last solution (the supervisor's
    // workspace box stops the probe before it gets there).
  }
  rf_job_.solution = rf_solution_;
  scanner_->inject(rf_job_.fault);
  rf_produced_ = scanner_->acquire(rf_job_.t_s, *rf_job_.solution, rf_job_.ph_M_cp);
  if (!rf_produced_ && !rf_job_.fault.dropout) {
    throw std::runtime_error(fmt::format("RF synthesis produced no frame at t = {:.3f} s", rf_job_.t_s));
  }
  rf_ms_sum_ += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t_start).count();
}

void SimWorld::set_rf_nice(int nice) {
  rf_stage_.set_nice(nice);
  if (rf_split_) {
    rf_split_->set_nice(nice);
  }
}

void SimWorld::rf_collect() {
  rf_stage_.wait();
  if (rf_pending_) {
    rf_pending_ = false;
    rf_frames_ += rf_produced_ ? 1 : 0;
    solution_ = rf_solution_; // the world's contact now follows the re-solved section
  }
}

void SimWorld::rf_start(double frame_clock_s) {
  const Eigen::Isometry3d ph_M_cp = to_iso(ph_M_br_ * robot_->true_state().br_M_cp);
  rf_job_.t_s = frame_clock_s;
  rf_job_.ph_M_cp = ph_M_cp;
  rf_job_.indentation_m = sim::indentation_m(ph_M_cp);
  rf_job_.fault.dropout = faults_.active(FaultType::rf_dropout, frame_clock_s - clock0_) != nullptr;
  rf_job_.fault.corrupt = faults_.active(FaultType::rf_corrupt, frame_clock_s - clock0_) != nullptr;
  rf_pending_ = true;
  rf_stage_.submit();
}

// ---- truth scoring ------------------------------------------------------------

TruthScorer::TruthScorer(const SessionConfig& cfg, const io::RfFrame& frame_template,
                         const io::FloatMap& strain_template, const sim::ContactSolution& start)
    : cfg_(cfg), ring_(static_cast<std::size_t>(cfg.product.elasto.sequence.history_frames) + 4),
      ws_(start.mesh.dofs()), truth_(strain_template), regions_(strain_template.data.size()),
      margin_m_(elasto::kernel_half_span_samples(elasto::Grid::make(
                    cfg.product.elasto.estimator, frame_template.geometry, frame_template.samples)) *
                frame_template.geometry.axial_resolution_m) {}

void TruthScorer::on_frame(const ImagingFrame& f) {
  if (!f.published) {
    return;
  }
  const FrameTruth& pre = ring_[f.pre_push % ring_.size()];
  const FrameTruth& post = ring_[f.push_index % ring_.size()];
  // Scored only when both frames share one FEM solution (the truth of a pair
  // across a re-solve is not defined) of the workspace's mesh size.
  const bool same_section = pre.solution && pre.solution == post.solution &&
                            ws_.u1.size() == static_cast<Eigen::Index>(pre.solution->mesh.dofs());
  if (!same_section || (f.push_index % static_cast<std::uint64_t>(cfg_.score_every_frames)) != 0) {
    return;
  }
  // Truth of the chosen pair as the pre frame images it (the estimate's
  // grid), and its regions: each inclusion's interior against the
  // background beside it at its depth.
  const sim::ProbeParams& probe = cfg_.world.scenario.probe;
  sim::imaged_truth(cfg_.world.scenario.phantom, *pre.solution, probe, pre.ph_M_cp, pre.indentation_m,
                    post.indentation_m, margin_m_, ws_, truth_, regions_);
  try {
    const auto c = elasto::compare_to_truth(f.strain, truth_, regions_);
    if (std::isfinite(c.snre)) {
      snre_sum += c.snre;
      bias_sum += c.bias;
      rmse_sum += c.rmse;
      ++n;
    }
    if (std::isfinite(c.cnr_db)) {
      cnr_sum += c.cnr_db;
      ++n_cnr;
    }
    // The truth's own figures and the normalised error (issue 13 item 4).
    const auto add = [](double v, double& sum, int& count) {
      sum += std::isfinite(v) ? v : 0.0;
      count += std::isfinite(v) ? 1 : 0;
    };
    const auto points = static_cast<double>(c.compared);
    error_sq_sum += c.rmse * c.rmse * points;
    truth_sq_sum += c.truth_rms * c.truth_rms * points;
    add(c.truth_snre, truth_snre_sum, n_truth_snre);
    add(c.truth_cnr_db, truth_cnr_sum, n_truth_cnr);
  } catch (const std::invalid_argument&) {
    // No grid point on the truth (probe out of the phantom): not scored.
  }
}

} // namespace palpa::runtime

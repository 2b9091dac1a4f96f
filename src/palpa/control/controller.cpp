#include "palpa/control/controller.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace palpa::control {

void ControllerParams::validate() const {
  palpation.validate();
  teleoperation.validate();
  if (!(std::isfinite(pinv_relative_tolerance) && pinv_relative_tolerance > 0.0 &&
        pinv_relative_tolerance < 1.0)) {
    throw std::invalid_argument("controller.pinv_relative_tolerance = " +
                                std::to_string(pinv_relative_tolerance) + ": expected a value in (0, 1)");
  }
}

namespace {
const ControllerParams& validated(const ControllerParams& p) {
  p.validate();
  return p;
}
} // namespace

FusedController::FusedController(const ControllerParams& params)
    : params_(validated(params)), force_(params.palpation) {}

void FusedController::engage_palpation(double t_s, double f_meas_N) noexcept {
  engaged_ = true;
  holding_ = false;
  t_engage_s_ = t_s;
  f_engage_N_ = std::isfinite(f_meas_N) ? f_meas_N : 0.0;
}

void FusedController::hold_force(double t_s) noexcept {
  if (!engaged_ || holding_) {
    return;
  }
  holding_ = true;
  f_engage_N_ = desired_force(params_.palpation, t_s - t_engage_s_, f_engage_N_).f_N; // from the set point
  t_engage_s_ = t_s;
}

void FusedController::start_teleoperation(const geometry::Matrix4& b_M_h,
                                          const geometry::Matrix4& br_M_cp) noexcept {
  poses_.b_M_h0 = b_M_h;     // Eq. (3): initial handler pose
  poses_.br_M_cp0 = br_M_cp; // Eq. (4): initial probe pose
  teleop_ = true;
}

void FusedController::stop_teleoperation() noexcept {
  teleop_ = false;
}

void FusedController::disengage() noexcept {
  engaged_ = false;
  teleop_ = false;
  holding_ = false;
}

const ControllerOutput& FusedController::step(const ControllerInput& in) noexcept {
  out_ = ControllerOutput{};
  out_.teleoperation_active = teleop_;
  if (!std::isfinite(in.t_s) || !std::isfinite(in.f_meas_N) || !in.br_M_cp.allFinite() ||
      (teleop_ && !in.b_M_h.allFinite())) {
    out_.status = ControlStatus::invalid_input;
    return out_;
  }
  if (!engaged_) {
    out_.status = ControlStatus::not_engaged;
    return out_;
  }
  const double tau = in.t_s - t_engage_s_;
  // Eq. (1), or (holding) the engage ramp to F0 and F0 after it.
  out_.desired =
      desired_force(params_.palpation, holding_ ? std::min(tau, params_.palpation.ramp_s) : tau, f_engage_N_);
  out_.e_f_N = in.f_meas_N - out_.desired.f_N;
  out_.v_f = force_.velocity(in.f_meas_N, out_.desired); // Eq. (2)

  geometry::Matrix6 L = geometry::Matrix6::Identity();
  geometry::Vector6 de_te_star = geometry::Vector6::Zero();
  if (teleop_) {
    poses_.b_M_h = in.b_M_h;
    poses_.br_M_cp = in.br_M_cp;
    const TeleoperationTerms t = teleoperation(params_.teleoperation, poses_); // Eq. (3)-(8)
    out_.h0_M_h = t.h0_M_h;
    out_.e_te = t.e_te;
    out_.v_te = t.v_te;
    L = t.L_te;
    de_te_star = -params_.teleoperation.lambda_te_per_s * t.e_te; // ė_te* = −λ_te e_te
  }
  const FusionTerms f = fuse(out_.v_f, force_.P_f(), L, de_te_star, teleop_,
                             params_.pinv_relative_tolerance); // Eq. (10)-(11)
  out_.v_te_tilde = f.v_te_tilde;
  out_.v_p = f.v_p;
  out_.fusion_rank = f.rank;
  out_.status = ControlStatus::ok;
  return out_;
}

} // namespace palpa::control

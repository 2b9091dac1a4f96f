#include "palpa/control/palpation.hpp"
#include "palpa/util/require.hpp"

#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace palpa::control {
namespace {
const ParamCheck require("palpation");
} // namespace

void PalpationParams::validate() const {
  require(std::isfinite(f0_N) && f0_N >= 0.0, "f0_N", f0_N, "a finite force >= 0 N");
  require(std::isfinite(delta_f_N) && delta_f_N >= 0.0, "delta_f_N", delta_f_N, "a finite amplitude >= 0 N");
  require(std::isfinite(rate_hz) && rate_hz > 0.0, "rate_hz", rate_hz, "a rate > 0 Hz");
  require(std::isfinite(period_s) && period_s * rate_hz >= 4.0, "period_s", period_s,
          "a period of at least 4 control ticks");
  require(std::isfinite(ramp_s) && ramp_s >= 0.0, "ramp_s", ramp_s, "a duration >= 0 s");
  require(std::isfinite(oscillation_delay_s) && oscillation_delay_s >= ramp_s, "oscillation_delay_s",
          oscillation_delay_s, "a delay >= ramp_s");
  require(std::isfinite(lambda_f_per_s) && lambda_f_per_s > 0.0 && lambda_f_per_s * 2.0 < rate_hz,
          "lambda_f_per_s", lambda_f_per_s, "a gain in (0, rate_hz/2) 1/s (discrete stability)");
  require(std::isfinite(contact_stiffness_N_per_m) && contact_stiffness_N_per_m > 0.0,
          "contact_stiffness_N_per_m", contact_stiffness_N_per_m, "a stiffness > 0 N/m");
}

ForceSetpoint eq1_desired_force(const PalpationParams& p, double k_samples) noexcept {
  const double T = p.period_s * p.rate_hz; // period in samples
  const double phase = (4.0 * k_samples - T) * std::numbers::pi / (2.0 * T);
  ForceSetpoint s;
  // Eq. (1)
  s.f_N = 0.5 * p.delta_f_N * (std::sin(phase) + 1.0) + p.f0_N;
  // d/dk of the phase is 2π/T; per second multiply by rate_hz.
  s.df_N_per_s = 0.5 * p.delta_f_N * std::cos(phase) * (2.0 * std::numbers::pi / T) * p.rate_hz;
  return s;
}

ForceSetpoint desired_force(const PalpationParams& p, double tau_s, double f_engage_N) noexcept {
  if (tau_s < 0.0) {
    return {f_engage_N, 0.0};
  }
  if (tau_s < p.ramp_s) {
    // Raised cosine from f_engage to F0: h(x) = (1 − cos πx)/2.
    const double x = tau_s / p.ramp_s;
    const double h = 0.5 * (1.0 - std::cos(std::numbers::pi * x));
    const double dh = 0.5 * std::numbers::pi * std::sin(std::numbers::pi * x) / p.ramp_s;
    return {f_engage_N + (p.f0_N - f_engage_N) * h, (p.f0_N - f_engage_N) * dh};
  }
  if (tau_s < p.oscillation_delay_s) {
    return {p.f0_N, 0.0};
  }
  const double k = (tau_s - p.oscillation_delay_s) * p.rate_hz; // discrete time of Eq. (1)
  return eq1_desired_force(p, k);
}

ForceTask::ForceTask(const PalpationParams& p) : p_(p) {
  p_.validate();
  L_f_ << 0.0, p_.contact_stiffness_N_per_m, 0.0, 0.0, 0.0, 0.0;     // L_f = [0 K 0 0 0 0]
  L_f_pinv_ = pseudo_inverse<1, 6>(L_f_).pinv;                       // L_f⁺
  P_f_ = Eigen::Matrix<double, 6, 6>::Identity() - L_f_pinv_ * L_f_; // P_f = I₆ − L_f⁺ L_f
}

bool ForceTask::set_contact_stiffness(double K_N_per_m) noexcept {
  if (!(std::isfinite(K_N_per_m) && K_N_per_m > 0.0)) {
    return false;
  }
  // L_f has one non-zero entry, so its pseudo-inverse is exact in closed form
  // (L_f⁺ = e_y / K) and P_f = I₆ − e_y e_yᵀ does not depend on K; the
  // constructor's SVD gives the same (tests/control).
  p_.contact_stiffness_N_per_m = K_N_per_m;
  L_f_(1) = K_N_per_m;
  L_f_pinv_(1) = 1.0 / K_N_per_m;
  return true;
}

Vector6 ForceTask::velocity(double s_f_N, const ForceSetpoint& desired) const noexcept {
  const double e_f = s_f_N - desired.f_N; // e_f = s_f − s_f*
  double rate = -p_.lambda_f_per_s * e_f; // ė_f* = −λ_f e_f
  if (p_.feed_forward) {
    // Commanded ṡ_f = ṡ_f* + ė_f*, so that ė_f = −λ_f e_f also while s_f* moves.
    rate += desired.df_N_per_s;
  }
  return L_f_pinv_ * rate; // Eq. (2): v_f = L_f⁺ ė_f*
}

} // namespace palpa::control

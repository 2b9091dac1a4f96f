#pragma once
/// @file
/// Palpation motion task (paper Section II): the sinusoidal desired force of
/// Eq. (1) and the force control law of Eq. (2).
///
/// Force feature s_f: the measured contact force along the y axis of the
/// probe frame F_cp, positive in compression (the probe pushing into the
/// tissue). With L_f = [0 K 0 0 0 0] (K: estimated contact stiffness, N/m),
/// moving the probe along +y_cp raises s_f: ṡ_f = L_f v.
///
/// Desired force profile, with τ the time since the task was engaged:
///  - engage ramp, τ ∈ [0, ramp_s): a raised cosine from the force measured
///    at engagement to F0, so the set point never steps (C¹);
///  - hold at F0 until `oscillation_delay_s`;
///  - Eq. (1) from then on. Eq. (1) starts at its minimum F0 with zero slope,
///    so the oscillation itself begins without a step in force or rate.

#include <Eigen/Core>

#include "palpa/control/pseudo_inverse.hpp"

namespace palpa::control {

using Vector6 = Eigen::Matrix<double, 6, 1>;
using RowVector6 = Eigen::Matrix<double, 1, 6>;

struct PalpationParams {
  double f0_N = 5.0;                ///< F0: minimum of the oscillation (paper IV-A: 5 N)
  double delta_f_N = 3.0;           ///< ΔF: peak-to-peak amplitude (paper IV-A: 3 N)
  double period_s = 2.0;            ///< T in seconds; Eq. (1) takes it in samples, T = period_s · rate_hz
  double rate_hz = 1000.0;          ///< control loop rate converting T and k
  double ramp_s = 1.0;              ///< engage ramp from the initial force to F0
  double oscillation_delay_s = 2.5; ///< oscillation starts this long after engagement
  double lambda_f_per_s = 15.0;     ///< λ_f, force error decay rate (with K exact)
  double contact_stiffness_N_per_m = 1000.0; ///< K, estimated contact stiffness in L_f
  bool feed_forward = false;                 ///< add ṡ_f* to ė_f* (off = paper-exact Eq. 2)

  /// Throws std::invalid_argument naming the first out-of-range field.
  void validate() const;
};

/// The desired force and its time derivative at one instant.
struct ForceSetpoint {
  double f_N = 0.0;
  double df_N_per_s = 0.0;
};

/// Eq. (1): s_f*(k) = ΔF/2 [sin((4k − T)π / (2T)) + 1] + F0, k and T in
/// samples (k may be fractional). Returns the value and d/dt (per second).
[[nodiscard]] ForceSetpoint eq1_desired_force(const PalpationParams& p, double k_samples) noexcept;

/// The full profile (engage ramp, hold, Eq. 1) at time `tau_s` after
/// engagement, starting from the force `f_engage_N` measured then.
[[nodiscard]] ForceSetpoint desired_force(const PalpationParams& p, double tau_s, double f_engage_N) noexcept;

/// Force task of Eq. (2), with L_f and its pseudo-inverse computed once.
class ForceTask final {
public:
  explicit ForceTask(const PalpationParams& p);

  /// L_f = [0 K 0 0 0 0]
  [[nodiscard]] const RowVector6& L_f() const noexcept { return L_f_; }
  /// L_f⁺ (Moore-Penrose, by SVD), 6×1.
  [[nodiscard]] const Vector6& L_f_pinv() const noexcept { return L_f_pinv_; }
  /// P_f = I₆ − L_f⁺ L_f, the null-space projector used by Eq. (10).
  [[nodiscard]] const Eigen::Matrix<double, 6, 6>& P_f() const noexcept { return P_f_; }

  /// Eq. (2): v_f = L_f⁺ ė_f*, with e_f = s_f − s_f* and
  /// ė_f* = −λ_f e_f (+ ṡ_f* when feed_forward is on). Real-time safe.
  [[nodiscard]] Vector6 velocity(double s_f_N, const ForceSetpoint& desired) const noexcept;
  /// Replaces K in L_f (an online estimate, stiffness_estimator.hpp).
  /// Real-time safe; returns false and keeps K unless K is finite and > 0.
  bool set_contact_stiffness(double K_N_per_m) noexcept;

  [[nodiscard]] const PalpationParams& params() const noexcept { return p_; }

private:
  PalpationParams p_;
  RowVector6 L_f_;
  Vector6 L_f_pinv_;
  Eigen::Matrix<double, 6, 6> P_f_;
};

} // namespace palpa::control

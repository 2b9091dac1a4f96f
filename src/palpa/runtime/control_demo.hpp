#pragma once
/// @file
/// `palpa control-demo`: the control core in closed loop on the simplest
/// plant that exercises it, in deterministic lock-step at the control rate.
///
/// Plant: an ideal velocity-controlled probe (its pose integrates v_p by the
/// SE(3) exponential each tick) pressing a plane spring, the tissue surface
/// z_br = 0 with inward normal −z_br; the force along y_cp is
/// K_true · d · (n · y_cp) for a penetration d of the probe origin. K_true
/// differs from the controller's estimate K on purpose.
/// Operator: a scripted handler, b_M_h = b_M_h0 · D(t), where D(t) composes
/// the script's segments, each a translation and a θu rotation in the handler
/// frame applied with a raised-cosine progress over [start_s, end_s].
/// Timeline: palpation engaged at t = 0 (probe above the surface), the
/// oscillation after `oscillation_delay_s`, teleoperation from
/// `teleoperation_start_s`.

#include <ostream>
#include <vector>

#include "palpa/control/controller.hpp"
#include "palpa/runtime/handler_script.hpp"

namespace palpa::runtime {

struct ControlDemoParams {
  control::ControllerParams controller = default_controller();
  double duration_s = 16.0;
  double true_contact_stiffness_N_per_m = 1500.0; ///< K_true of the plane spring
  double initial_gap_m = 0.003;                   ///< probe height above the surface at t = 0
  double teleoperation_start_s = 4.0;
  std::vector<HandlerSegment> handler_script = default_script();

  /// Controller gains for the demo: K = 1000 N/m (K_true = 1.5 K), λ_f = 15 /s,
  /// λ_te = 6 /s, T = 2 s, oscillation 2.5 s after engagement (paper IV-A).
  static control::ControllerParams default_controller();
  /// Translations along x then z, a rotation of 20° about z, with rests.
  static std::vector<HandlerSegment> default_script();

  /// Throws std::invalid_argument naming the first bad field.
  void validate() const;
};

struct ControlDemoSummary {
  int ticks = 0;
  double force_rms_error_N = 0.0;        ///< during the oscillation
  double force_max_error_N = 0.0;        ///< during the oscillation
  double max_vy_deviation_m_per_s = 0.0; ///< max |vp_y − v_f_y| while teleoperating
  /// After each handler stop: time to 5 % of ‖e_te‖ (runtime::ConvergenceDetector;
  /// NaN = did not converge before the next stop or the end).
  std::vector<double> teleop_convergence_s;
};

/// Runs the demo and writes one telemetry row per control tick (header first).
ControlDemoSummary run_control_demo(const ControlDemoParams& params, std::ostream& telemetry_csv);

} // namespace palpa::runtime

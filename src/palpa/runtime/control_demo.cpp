#include "palpa/runtime/control_demo.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>
#include <utility>

#include "palpa/runtime/session_metrics.hpp"
#include "palpa/runtime/telemetry.hpp"

namespace palpa::runtime {

using geometry::Matrix3;
using geometry::Matrix4;
using geometry::Vector3;

namespace {
Matrix4 probe_facing_down(const Vector3& p) {
  Matrix3 R; // x_cp = x_br, y_cp = −z_br (into the tissue), z_cp = y_br
  R << 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0;
  return geometry::make_pose(R, p);
}

double spring_force_along_y(double K_true, const Matrix4& br_M_cp) {
  const Vector3 n(0.0, 0.0, -1.0); // inward normal of the surface z_br = 0
  const double d = n.dot(geometry::translation(br_M_cp));
  if (d <= 0.0) {
    return 0.0;
  }
  return K_true * d * n.dot(geometry::rotation(br_M_cp).col(1));
}
} // namespace

control::ControllerParams ControlDemoParams::default_controller() {
  control::ControllerParams c;
  c.palpation.f0_N = 5.0;
  c.palpation.delta_f_N = 3.0;
  c.palpation.period_s = 2.0;
  c.palpation.ramp_s = 1.0;
  c.palpation.oscillation_delay_s = 2.5;
  c.palpation.lambda_f_per_s = 15.0;
  c.palpation.contact_stiffness_N_per_m = 1000.0;
  c.teleoperation.lambda_te_per_s = 6.0;
  return c;
}

std::vector<HandlerSegment> ControlDemoParams::default_script() {
  const double deg = std::numbers::pi / 180.0;
  return {
      {5.0, 6.5, Vector3(0.02, 0.0, 0.0), Vector3::Zero()},         // 20 mm along x
      {8.0, 9.5, Vector3(0.0, 0.0, 0.015), Vector3::Zero()},        // 15 mm along z
      {11.0, 12.5, Vector3::Zero(), Vector3(0.0, 0.0, 20.0 * deg)}, // 20° about z
  };
}

void ControlDemoParams::validate() const {
  controller.validate();
  const auto bad = [](const std::string& key, double v, const char* expected) {
    throw std::invalid_argument("control-demo." + key + " = " + std::to_string(v) + ": expected " + expected);
  };
  if (!(std::isfinite(duration_s) && duration_s > 0.0)) {
    bad("duration_s", duration_s, "a duration > 0 s");
  }
  if (!(std::isfinite(true_contact_stiffness_N_per_m) && true_contact_stiffness_N_per_m > 0.0)) {
    bad("true_contact_stiffness_N_per_m", true_contact_stiffness_N_per_m, "a stiffness > 0 N/m");
  }
  if (!(std::isfinite(initial_gap_m) && initial_gap_m >= 0.0)) {
    bad("initial_gap_m", initial_gap_m, "a gap >= 0 m");
  }
  if (!(std::isfinite(teleoperation_start_s) && teleoperation_start_s >= 0.0)) {
    bad("teleoperation_start_s", teleoperation_start_s, "a time >= 0 s");
  }
  for (const auto& s : handler_script) {
    if (!(s.end_s > s.start_s && s.start_s >= teleoperation_start_s)) {
      bad("handler_script.start_s", s.start_s, "a segment with end_s > start_s >= teleoperation_start_s");
    }
  }
}

ControlDemoSummary run_control_demo(const ControlDemoParams& params, std::ostream& csv) {
  params.validate();
  const double rate_hz = params.controller.palpation.rate_hz;
  const double dt = 1.0 / rate_hz;
  const int ticks = static_cast<int>(std::llround(params.duration_s * rate_hz));
  const double osc_start_s = params.controller.palpation.oscillation_delay_s;

  control::FusedController ctrl(params.controller);
  Matrix4 br_M_cp = probe_facing_down(Vector3(0.0, 0.0, params.initial_gap_m));
  const Matrix4 b_M_h0 = geometry::make_pose(Matrix3::Identity(), Vector3(0.0, 0.0, 0.15));

  ControlDemoSummary summary;
  double sum_sq = 0.0;
  int n_osc = 0;
  // Convergence after each segment's end, judged as in a full session
  // (MetricsParams' defaults: 5 % of ‖e_te‖ at the stop).
  const MetricsParams metrics_defaults;
  std::vector<double> stops;
  for (const auto& s : params.handler_script) {
    stops.push_back(s.end_s);
  }
  ConvergenceDetector convergence(std::move(stops), metrics_defaults.converged_fraction,
                                  metrics_defaults.min_error_at_stop);

  write_control_header(csv);
  csv << '\n';
  ctrl.engage_palpation(0.0, spring_force_along_y(params.true_contact_stiffness_N_per_m, br_M_cp));
  for (int k = 0; k < ticks; ++k) {
    const double t = k * dt;
    if (!ctrl.teleoperation_active() && t >= params.teleoperation_start_s) {
      ctrl.start_teleoperation(b_M_h0, br_M_cp);
    }
    control::ControllerInput in;
    in.t_s = t;
    in.f_meas_N = spring_force_along_y(params.true_contact_stiffness_N_per_m, br_M_cp);
    in.br_M_cp = br_M_cp;
    in.b_M_h = b_M_h0 * handler_displacement(params.handler_script, t);
    const control::ControllerOutput& out = ctrl.step(in);
    if (out.status != control::ControlStatus::ok) {
      throw std::runtime_error("control-demo: controller reported a non-ok status at t = " +
                               std::to_string(t));
    }
    const Mode mode = out.teleoperation_active ? Mode::teleoperation : Mode::palpation;
    write_control_row(csv, ControlTelemetry::from(t, mode, in.f_meas_N, br_M_cp, out));
    csv << '\n';

    if (t >= osc_start_s) {
      const double e = std::abs(out.e_f_N);
      sum_sq += e * e;
      ++n_osc;
      summary.force_max_error_N = std::max(summary.force_max_error_N, e);
    }
    if (out.teleoperation_active) {
      summary.max_vy_deviation_m_per_s =
          std::max(summary.max_vy_deviation_m_per_s, std::abs(out.v_p(1) - out.v_f(1)));
    }
    convergence.feed(t, out.teleoperation_active, out.e_te.norm());
    br_M_cp = br_M_cp * geometry::exp_twist(out.v_p, dt); // ideal velocity-controlled probe
  }
  summary.ticks = ticks;
  summary.teleop_convergence_s = convergence.times_s();
  summary.force_rms_error_N = n_osc > 0 ? std::sqrt(sum_sq / n_osc) : 0.0;
  return summary;
}

} // namespace palpa::runtime

#include "palpa/runtime/product_setup.hpp"

#include <cmath>
#include <numbers>
#include <stdexcept>

#include <fmt/format.h>

namespace palpa::runtime {

using io::YamlSection;

namespace {

constexpr double kPi = std::numbers::pi;

void read_robot(const YamlSection& top, const std::filesystem::path& base_dir, RobotSetup& r) {
  const YamlSection s = top.section("robot", {"urdf", "base_link", "tip_link", "q_seed", "sensor_offset_m",
                                              "probe_length_m", "dls_max_damping", "dls_singular_threshold"});
  std::string urdf;
  s.text("urdf", urdf);
  if (!urdf.empty()) {
    const std::filesystem::path p(urdf);
    r.urdf = p.is_absolute() ? p : base_dir / p;
  }
  s.text("base_link", r.base_link);
  s.text("tip_link", r.tip_link);
  s.reals("q_seed", r.q_seed, 1, kinematics::kMaxJoints, -4.0 * kPi, 4.0 * kPi);
  s.real("sensor_offset_m", r.sensor_offset_m, 0.0, 0.5);
  s.real("probe_length_m", r.probe_length_m, 0.0, 0.5, true);
  s.real("dls_max_damping", r.dls.max_damping, 0.0, 1.0);
  s.real("dls_singular_threshold", r.dls.singular_threshold, 0.0, 1.0);
}

void read_calibration(const YamlSection& top, ProductSetup& c) {
  const YamlSection k =
      top.section("calibration", {"tilt_rad", "move_s", "settle_s", "average_s", "gravity_m_per_s2"});
  k.real("tilt_rad", c.calibration.tilt_rad, 0.05, 1.0);
  k.real("move_s", c.calibration.move_s, 0.05, 10.0);
  k.real("settle_s", c.calibration.settle_s, 0.0, 10.0);
  k.real("average_s", c.calibration.average_s, 0.001, 10.0);
  k.real("gravity_m_per_s2", c.calibration.gravity_m_per_s2, 9.7, 9.9);
}

void read_control(const YamlSection& top, ProductSetup& c) {
  const YamlSection s =
      top.section("control", {"f0_N", "delta_f_N", "period_s", "ramp_s", "oscillation_delay_s",
                              "lambda_f_per_s", "contact_stiffness_N_per_m", "feed_forward",
                              "lambda_te_per_s", "translation_scale", "contact_threshold_N",
                              "online_stiffness", "paper_literal_L_theta_u", "pinv_relative_tolerance"});
  auto& p = c.controller.palpation;
  s.real("f0_N", p.f0_N, 0.0, 30.0, true);
  s.real("delta_f_N", p.delta_f_N, 0.0, 20.0);
  s.real("period_s", p.period_s, 0.05, 100.0);
  s.real("ramp_s", p.ramp_s, 0.0, 30.0);
  s.real("oscillation_delay_s", p.oscillation_delay_s, 0.0, 1e4);
  s.real("lambda_f_per_s", p.lambda_f_per_s, 0.0, 200.0, true);
  s.real("contact_stiffness_N_per_m", p.contact_stiffness_N_per_m, 1.0, 1e6);
  s.boolean("feed_forward", p.feed_forward);
  s.real("lambda_te_per_s", c.controller.teleoperation.lambda_te_per_s, 0.0, 200.0, true);
  s.real("translation_scale", c.controller.teleoperation.translation_scale, 0.01, 100.0);
  s.real("contact_threshold_N", c.contact_threshold_N, 0.0, 30.0, true);
  s.boolean("paper_literal_L_theta_u", c.controller.teleoperation.paper_literal_L_theta_u);
  s.real("pinv_relative_tolerance", c.controller.pinv_relative_tolerance, 0.0, 0.1, true);
  const YamlSection o =
      s.section("online_stiffness", {"enabled", "lag_samples", "forgetting", "min_N_per_m", "max_N_per_m",
                                     "initial_variance", "min_force_N", "min_motion_m"});
  o.boolean("enabled", c.online_stiffness);
  o.integer("lag_samples", c.stiffness_estimator.lag_samples, 1, control::StiffnessEstimator::kMaxLag);
  o.real("forgetting", c.stiffness_estimator.forgetting, 0.5, 1.0);
  o.real("min_N_per_m", c.stiffness_estimator.min_N_per_m, 1.0, 1e6);
  o.real("max_N_per_m", c.stiffness_estimator.max_N_per_m, 1.0, 1e6);
  o.real("initial_variance", c.stiffness_estimator.initial_variance, 0.0, 1e20, true);
  o.real("min_force_N", c.stiffness_estimator.min_force_N, 0.0, 30.0);
  o.real("min_motion_m", c.stiffness_estimator.min_motion_m, 0.0, 0.01);
  c.stiffness_estimator.initial_N_per_m = p.contact_stiffness_N_per_m;
}

void read_supervisor(const YamlSection& top, ProductSetup& c) {
  const YamlSection v =
      top.section("supervisor",
                  {"force_ceiling_N", "release_force_N", "retract_speed_m_per_s", "max_linear_speed_m_per_s",
                   "max_angular_speed_rad_per_s", "max_linear_acceleration_m_per_s2",
                   "max_angular_acceleration_rad_per_s2", "max_tilt_rad", "max_indentation_m",
                   "force_timeout_s", "robot_timeout_s", "haptic_timeout_s", "rf_timeout_s",
                   "max_consecutive_overruns", "workspace_min_br", "workspace_max_br",
                   "still_linear_speed_m_per_s", "still_angular_speed_rad_per_s", "idle_overruns_stop"});
  auto& sp = c.supervisor;
  v.real("force_ceiling_N", sp.force_ceiling_N, 0.0, 100.0, true);
  v.real("release_force_N", sp.release_force_N, 0.0, 100.0);
  v.real("retract_speed_m_per_s", sp.retract_speed_m_per_s, 0.0, 0.1, true);
  v.real("max_linear_speed_m_per_s", sp.max_linear_speed_m_per_s, 0.0, 1.0, true);
  v.real("max_angular_speed_rad_per_s", sp.max_angular_speed_rad_per_s, 0.0, 5.0, true);
  v.real("max_linear_acceleration_m_per_s2", sp.max_linear_acceleration_m_per_s2, 0.0, 100.0, true);
  v.real("max_angular_acceleration_rad_per_s2", sp.max_angular_acceleration_rad_per_s2, 0.0, 1000.0, true);
  v.real("max_tilt_rad", sp.max_tilt_rad, 0.0, kPi / 2, true);
  v.real("max_indentation_m", sp.max_indentation_m, 0.0, 0.2, true);
  v.real("force_timeout_s", sp.force_timeout_s, 0.0, 1.0, true);
  v.real("robot_timeout_s", sp.robot_timeout_s, 0.0, 1.0, true);
  v.real("haptic_timeout_s", sp.haptic_timeout_s, 0.0, 10.0, true);
  v.real("rf_timeout_s", sp.rf_timeout_s, 0.0, 10.0, true);
  v.integer("max_consecutive_overruns", sp.max_consecutive_overruns, 1, 100000);
  // The workspace box is a product parameter; without it the simulated
  // scenario provides one (sim_workspace_box(), after the world is read).
  c.workspace_given = v.has("workspace_min_br") || v.has("workspace_max_br");
  if (v.has("workspace_min_br") != v.has("workspace_max_br")) {
    io::config_fail(v.source(), v.key(v.has("workspace_min_br") ? "workspace_max_br" : "workspace_min_br"),
                    "(absent)", "both workspace_min_br and workspace_max_br, or neither");
  }
  v.vec3("workspace_min_br", sp.workspace_min_br, -3.0, 3.0);
  v.vec3("workspace_max_br", sp.workspace_max_br, -3.0, 3.0);
  v.real("still_linear_speed_m_per_s", sp.still_linear_speed_m_per_s, 0.0, 0.01, true);
  v.real("still_angular_speed_rad_per_s", sp.still_angular_speed_rad_per_s, 0.0, 0.1, true);
  v.boolean("idle_overruns_stop", sp.idle_overruns_stop);

  // Real-time scheduling of the control thread (paced runs only).
  const YamlSection rt =
      top.section("realtime", {"enabled", "priority", "lock_memory", "standby", "standby_delay_s"});
  rt.boolean("enabled", c.realtime.enabled);
  rt.integer("priority", c.realtime.priority, 1, 99);
  rt.boolean("lock_memory", c.realtime.lock_memory);
  rt.boolean("standby", c.realtime.standby);
  rt.real("standby_delay_s", c.realtime.standby_delay_s, 0.0, 0.1, true);
}

void read_haptics(const YamlSection& top, ProductSetup& c) {
  const YamlSection s = top.section("haptics", {"max_force_N",
                                                "k_reference_N_per_m",
                                                "k_min_N_per_m",
                                                "k_max_N_per_m",
                                                "roi_width_m",
                                                "roi_height_m",
                                                "motion_scale",
                                                "paper_literal_force",
                                                "plain_mean",
                                                "min_confidence",
                                                "min_valid_weight_fraction",
                                                "axis_sign_x",
                                                "axis_sign_y",
                                                "reference_modulus_Pa",
                                                "contact_width_m",
                                                "min_strain",
                                                "stiffness_time_constant_s",
                                                "max_stiffness_rate_N_per_m_per_s",
                                                "max_force_step_N",
                                                "stale_after_s",
                                                "fade_s",
                                                "max_damping_N_s_per_m"});
  s.real("max_force_N", c.renderer.max_force_N, 0.0, 50.0, true);
  s.real("k_reference_N_per_m", c.stiffness.k_reference_N_per_m, 1.0, 1e5);
  s.real("k_min_N_per_m", c.stiffness.k_min_N_per_m, 0.0, 1e5);
  s.real("k_max_N_per_m", c.stiffness.k_max_N_per_m, 1.0, 1e5);
  s.real("roi_width_m", c.virtual_probe.roi_width_m, 1e-4, 0.05);
  s.real("roi_height_m", c.virtual_probe.roi_height_m, 1e-4, 0.05);
  s.real("motion_scale", c.virtual_probe.motion_scale, 0.01, 100.0);
  auto& vp = c.virtual_probe;
  s.boolean("plain_mean", vp.plain_mean);
  s.real("min_confidence", vp.min_confidence, -1.0, 1.0);
  s.real("min_valid_weight_fraction", vp.min_valid_weight_fraction, 0.0, 1.0, true);
  for (const auto& [key, sign] :
       {std::pair{"axis_sign_x", &vp.axis_sign_x}, std::pair{"axis_sign_y", &vp.axis_sign_y}}) {
    s.real(key, *sign, -1.0, 1.0);
    if (*sign != 1.0 && *sign != -1.0) {
      io::config_fail(s.source(), s.key(key), fmt::format("{}", *sign), "1 or -1");
    }
  }
  s.real("reference_modulus_Pa", c.stiffness.reference_modulus_Pa, 0.0, 1e7, true);
  s.real("contact_width_m", c.stiffness.contact_width_m, 0.0, 0.2, true);
  s.real("min_strain", c.stiffness.min_strain, 0.0, 0.1);
  auto& rp = c.renderer;
  s.boolean("paper_literal_force", rp.paper_literal_force);
  s.real("stiffness_time_constant_s", rp.stiffness_time_constant_s, 0.0, 10.0);
  s.real("max_stiffness_rate_N_per_m_per_s", rp.max_stiffness_rate_N_per_m_per_s, 0.0, 1e7, true);
  s.real("max_force_step_N", rp.max_force_step_N, 0.0, 50.0, true);
  s.real("stale_after_s", rp.stale_after_s, 0.0, 10.0, true);
  s.real("fade_s", rp.fade_s, 0.0, 10.0, true);
  s.real("max_damping_N_s_per_m", rp.max_damping_N_s_per_m, 0.0, 1e4);
}

void read_elasto(const YamlSection& top, ProductSetup& c) {
  const YamlSection s = top.section(
      "elasto", {"method", "window_length_m", "window_overlap", "strain_kernel_length_m", "min_correlation",
                 "pairing", "band_min_strain", "band_max_strain", "history_frames", "min_valid_fraction",
                 "interpolator", "pool_half_lines", "max_displacement_m", "max_guided_steps",
                 "coarse_pass_lines", "persistence_weight", "persistence_min_mean_strain"});
  auto& e = c.elasto.estimator;
  int method = static_cast<int>(e.method);
  s.choice("method", method, {"plain", "robust"});
  e.method = static_cast<elasto::Method>(method);
  s.real("window_length_m", e.window_length_m, 1e-4, 0.02);
  s.real("window_overlap", e.window_overlap, 0.0, 0.95);
  s.real("strain_kernel_length_m", e.strain_kernel_length_m, 1e-4, 0.05);
  s.real("min_correlation", e.min_correlation, 0.0, 1.0);
  int pairing = static_cast<int>(c.elasto.sequence.pairing);
  s.choice("pairing", pairing, {"consecutive", "band", "persistence"});
  c.elasto.sequence.pairing = static_cast<elasto::Pairing>(pairing);
  s.real("band_min_strain", c.elasto.sequence.band_min_strain, 0.0, 0.2);
  s.real("band_max_strain", c.elasto.sequence.band_max_strain, 0.0, 0.2, true);
  s.integer("history_frames", c.elasto.sequence.history_frames, 1, 256);
  s.real("min_valid_fraction", c.elasto.min_valid_fraction, 0.0, 1.0);
  int interpolator = static_cast<int>(e.interpolator);
  s.choice("interpolator", interpolator, {"parabolic", "cosine"}); // in elasto::Interpolator order
  e.interpolator = static_cast<elasto::Interpolator>(interpolator);
  s.integer("pool_half_lines", e.pool_half_lines, 0, 4);
  s.real("max_displacement_m", e.max_displacement_m, 0.0, 0.02, true);
  s.integer("max_guided_steps", e.max_guided_steps, 0, 64);
  s.integer("coarse_pass_lines", e.coarse_pass_lines, 1, 1024);
  s.real("persistence_weight", c.elasto.sequence.persistence_weight, 0.0, 1.0, true);
  s.real("persistence_min_mean_strain", c.elasto.sequence.persistence_min_mean_strain, 0.0, 0.2);
}

void read_recorder_console(const YamlSection& top, ProductSetup& c) {
  const YamlSection r =
      top.section("recorder", {"log_period_s", "queue_rows", "idle_sleep_s", "flush_period_s"});
  r.real("log_period_s", c.log_period_s, 0.001, 10.0);
  int rows = static_cast<int>(c.recorder.queue_rows);
  r.integer("queue_rows", rows, 2, 1 << 24);
  if ((rows & (rows - 1)) != 0) {
    io::config_fail(r.source(), r.key("queue_rows"), fmt::format("{}", rows), "a power of two");
  }
  c.recorder.queue_rows = static_cast<std::size_t>(rows);
  r.real("idle_sleep_s", c.recorder.idle_sleep_s, 0.0, 0.1, true);
  r.real("flush_period_s", c.recorder.flush_period_s, 0.0, 60.0, true);
  const YamlSection k = top.section("console", {"handler_timeout_s"});
  k.real("handler_timeout_s", c.console.handler_timeout_s, ConsoleSetup::kMinHandlerTimeout_s,
         ConsoleSetup::kMaxHandlerTimeout_s);
}

void fail_key(const std::string& source, const std::string& key, double v, const std::string& expected) {
  io::config_fail(source, key, fmt::format("{}", v), expected);
}

} // namespace

geometry::Matrix4 RobotSetup::s_M_cp() const {
  geometry::Matrix3 s_R_cp;
  s_R_cp << 1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0;
  return geometry::make_pose(s_R_cp, geometry::Vector3(0.0, 0.0, probe_length_m));
}

const std::vector<std::string>& product_sections() {
  static const std::vector<std::string> k = {"robot",   "calibration", "control",  "supervisor", "realtime",
                                             "haptics", "elasto",      "recorder", "console",    "modulus"};
  return k;
}

void read_product_setup(const YamlSection& top, const std::filesystem::path& base_dir, ProductSetup& p) {
  read_robot(top, base_dir, p.robot);
  read_calibration(top, p);
  read_control(top, p);
  read_supervisor(top, p);
  read_haptics(top, p);
  read_elasto(top, p);
  read_recorder_console(top, p);
  read_modulus(top, p.modulus);
}

void ProductSetup::validate(const std::string& source) const {
  if (stiffness.k_min_N_per_m > stiffness.k_max_N_per_m) {
    fail_key(source, "haptics.k_min_N_per_m", stiffness.k_min_N_per_m, "a value <= haptics.k_max_N_per_m");
  }
  if (stiffness_estimator.min_N_per_m > stiffness_estimator.max_N_per_m) {
    fail_key(source, "control.online_stiffness.min_N_per_m", stiffness_estimator.min_N_per_m,
             "a value <= control.online_stiffness.max_N_per_m");
  }
  if (elasto.sequence.band_min_strain >= elasto.sequence.band_max_strain) {
    fail_key(source, "elasto.band_min_strain", elasto.sequence.band_min_strain,
             "a value < elasto.band_max_strain");
  }
  if (modulus.render_law == haptics::RenderLaw::modulus && !modulus.enabled) {
    io::config_fail(source, "modulus.render_law", "modulus",
                    "strain_ratio, or modulus.enabled: true (the law needs the live map)");
  }
  if (robot.urdf.empty()) {
    io::config_fail(source, "robot.urdf", "(absent)", "the robot's URDF file");
  }
  // The params structs' own checks (named by struct key) after the file-key checks above.
  try {
    controller.validate();
    supervisor.validate();
    realtime.validate();
    renderer.validate();
    stiffness.validate();
    stiffness_estimator.validate();
    robot.dls.validate();
    recorder.validate();
    modulus.validate();
  } catch (const std::invalid_argument& e) {
    throw io::ConfigError(source + ": " + e.what());
  }
}

} // namespace palpa::runtime

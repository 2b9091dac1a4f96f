#include "palpa/runtime/session_config.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <fmt/format.h>

#include "palpa/io/yaml_section.hpp"

namespace palpa::runtime {

using io::YamlSection;

namespace {

constexpr double kPi = std::numbers::pi;

void read_session(const YamlSection& top, SessionConfig& c) {
  const YamlSection s = top.section("session", {"duration_s", "log_period_s", "seed"});
  s.real("duration_s", c.duration_s, 0.0, 1e5, true);
  s.real("log_period_s", c.log_period_s, 0.001, 10.0);
  s.seed("seed", c.seed);
}

void read_robot(const YamlSection& top, const std::filesystem::path& base_dir, RobotSetup& r) {
  const YamlSection s =
      top.section("robot", {"urdf", "base_link", "tip_link", "q_seed", "phantom_top_center_br_m",
                            "start_height_m", "sensor_offset_m", "probe_length_m", "actuator_time_constant_s",
                            "command_timeout_s", "dls_max_damping", "dls_singular_threshold"});
  std::string urdf;
  s.text("urdf", urdf);
  if (!urdf.empty()) {
    const std::filesystem::path p(urdf);
    r.urdf = p.is_absolute() ? p : base_dir / p;
  }
  s.text("base_link", r.base_link);
  s.text("tip_link", r.tip_link);
  s.reals("q_seed", r.q_seed, 1, kinematics::kMaxJoints, -4.0 * kPi, 4.0 * kPi);
  s.vec3("phantom_top_center_br_m", r.phantom_top_center_br_m, -3.0, 3.0);
  s.real("start_height_m", r.start_height_m, 0.0, 0.2);
  s.real("sensor_offset_m", r.sensor_offset_m, 0.0, 0.5);
  s.real("probe_length_m", r.probe_length_m, 0.0, 0.5, true);
  s.real("actuator_time_constant_s", r.actuator_time_constant_s, 0.0, 1.0);
  s.real("command_timeout_s", r.command_timeout_s, 0.0, 1.0, true);
  s.real("dls_max_damping", r.dls.max_damping, 0.0, 1.0);
  s.real("dls_singular_threshold", r.dls.singular_threshold, 0.0, 1.0);
}

void read_sensor(const YamlSection& top, SessionConfig& c) {
  const YamlSection s = top.section(
      "sensor", {"mass_kg", "com_s_m", "force_bias_N", "torque_bias_Nm", "force_noise_N", "torque_noise_Nm"});
  s.real("mass_kg", c.load.mass_kg, 0.0, 20.0);
  s.vec3("com_s_m", c.load.com_s_m, -1.0, 1.0);
  s.vec3("force_bias_N", c.load.force_bias_N, -100.0, 100.0);
  s.vec3("torque_bias_Nm", c.load.torque_bias_Nm, -10.0, 10.0);
  s.real("force_noise_N", c.force_noise_N, 0.0, 5.0);
  s.real("torque_noise_Nm", c.torque_noise_Nm, 0.0, 1.0);
  const YamlSection k = top.section("calibration", {"tilt_rad", "move_s", "settle_s", "average_s"});
  k.real("tilt_rad", c.calibration.tilt_rad, 0.05, 1.0);
  k.real("move_s", c.calibration.move_s, 0.05, 10.0);
  k.real("settle_s", c.calibration.settle_s, 0.0, 10.0);
  k.real("average_s", c.calibration.average_s, 0.001, 10.0);
}

void read_control(const YamlSection& top, SessionConfig& c) {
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
  const YamlSection rt = top.section("realtime", {"enabled", "priority", "lock_memory"});
  rt.boolean("enabled", c.realtime.enabled);
  rt.integer("priority", c.realtime.priority, 1, 99);
  rt.boolean("lock_memory", c.realtime.lock_memory);
}

void read_haptic(const YamlSection& top, SessionConfig& c) {
  const YamlSection s = top.section("haptic", {"hand_mass_kg",
                                               "hand_stiffness_N_per_m",
                                               "hand_damping_N_s_per_m",
                                               "max_force_N",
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
  s.real("hand_mass_kg", c.hand.hand_mass_kg, 0.0, 10.0, true);
  s.real("hand_stiffness_N_per_m", c.hand.hand_stiffness_N_per_m, 0.0, 1e5, true);
  s.real("hand_damping_N_s_per_m", c.hand.hand_damping_N_s_per_m, 0.0, 1e4);
  s.real("max_force_N", c.hand.max_force_N, 0.0, 50.0, true);
  c.renderer.max_force_N = c.hand.max_force_N;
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

void read_elasto(const YamlSection& top, SessionConfig& c) {
  const YamlSection s =
      top.section("elasto", {"method", "window_length_m", "window_overlap", "strain_kernel_length_m",
                             "min_correlation", "pairing", "band_min_strain", "band_max_strain",
                             "history_frames", "score_every_frames", "min_valid_fraction", "interpolator",
                             "pool_half_lines", "max_displacement_m", "max_guided_steps", "coarse_pass_lines",
                             "persistence_weight", "persistence_min_mean_strain"});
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
  s.integer("score_every_frames", c.elasto.score_every_frames, 1, 100000);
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

void read_operator(const YamlSection& top, SessionConfig& c) {
  const YamlSection s =
      top.section("operator", {"palpation_start_s", "teleoperation_button_s", "handler_segments",
                               "haptic_button_s", "button_hold_s", "haptic_path", "resets_s"});
  auto& t = c.timeline;
  s.reals("resets_s", t.resets_s, 0, 64, 0.0, 1e5);
  s.real("palpation_start_s", t.palpation_start_s, 0.0, 1e5);
  s.real("teleoperation_button_s", t.teleoperation_button_s, 0.0, 1e5);
  s.real("haptic_button_s", t.haptic_button_s, 0.0, 1e5);
  s.real("button_hold_s", t.button_hold_s, 0.0, 10.0, true);
  const YAML::Node list = s.child("handler_segments");
  if (list) {
    if (!list.IsSequence()) {
      io::config_fail(s.source(), s.key("handler_segments"), io::show(list), "a list of segments");
    }
    t.handler_segments.clear();
    for (std::size_t i = 0; i < list.size(); ++i) {
      const YamlSection e(list[i], s.source(), fmt::format("operator.handler_segments[{}]", i),
                          {"start_s", "end_s", "translation_m", "rotation_tu_rad"});
      HandlerSegment seg;
      e.real("start_s", seg.start_s, 0.0, 1e5);
      e.real("end_s", seg.end_s, 0.0, 1e5);
      e.vec3("translation_m", seg.translation_m, -0.5, 0.5);
      e.vec3("rotation_tu_rad", seg.rotation_tu_rad, -kPi, kPi);
      if (!(seg.end_s > seg.start_s)) {
        io::config_fail(s.source(), e.key("end_s"), fmt::format("{}", seg.end_s),
                        fmt::format("a time > start_s = {}", seg.start_s));
      }
      t.handler_segments.push_back(seg);
    }
  }
  const YamlSection h =
      s.section("haptic_path", {"start_s", "side_m", "positions", "positions_per_s", "repetitions",
                                "push_depth_m", "push_ramp_s", "roi_start_depth_m"});
  auto& p = t.haptic_path;
  h.real("start_s", p.start_s, 0.0, 1e5);
  h.real("side_m", p.side_m, 0.0, 0.2, true);
  h.integer("positions", p.positions, 4, 100000);
  h.real("positions_per_s", p.positions_per_s, 0.0, 1000.0, true);
  h.integer("repetitions", p.repetitions, 1, 100000);
  h.real("push_depth_m", p.push_depth_m, 0.0, 0.1);
  h.real("push_ramp_s", p.push_ramp_s, 0.0, 10.0);
  h.real("roi_start_depth_m", p.roi_start_depth_m, 0.0, 0.5);
}

void read_lists(const YamlSection& top, SessionConfig& c) {
  top.reals("snapshots", c.snapshot_times_s, 0, 64, 0.0, 1e5);
  const YAML::Node list = top.child("faults");
  if (!list) {
    return;
  }
  if (!list.IsSequence()) {
    io::config_fail(top.source(), "faults", io::show(list),
                    "a list of {type, start_s, duration_s, magnitude}");
  }
  for (std::size_t i = 0; i < list.size(); ++i) {
    const std::string where = fmt::format("faults[{}]", i);
    const YamlSection e(list[i], top.source(), where, {"type", "start_s", "duration_s", "magnitude"});
    if (!e.has("type") || !e.has("start_s") || !e.has("duration_s")) {
      io::config_fail(top.source(), where, io::show(list[i]), "type, start_s and duration_s");
    }
    FaultSpec f;
    int type = 0;
    // In FaultType order (faults.hpp).
    e.choice("type", type,
             {"force_dropout", "force_spike", "force_bias_drift", "force_nan", "haptic_dropout",
              "haptic_delay", "rf_dropout", "rf_corrupt", "robot_lag", "control_stall"});
    f.type = static_cast<FaultType>(type);
    e.real("start_s", f.start_s, 0.0, 1e5);
    e.real("duration_s", f.duration_s, 0.0, 1e5, true);
    e.real("magnitude", f.magnitude, 0.0, 1e6);
    try {
      validate_fault(f, top.source() + ": " + where);
    } catch (const std::invalid_argument& ex) {
      throw io::ConfigError(ex.what());
    }
    c.faults.push_back(f);
  }
}

/// Sets root[a][b]... = value (creating maps on the way).
void apply_override(YAML::Node& root, const Override& o, const std::string& source) {
  YAML::Node value;
  try {
    value = YAML::Load(o.value);
  } catch (const YAML::Exception& e) {
    throw io::ConfigError(fmt::format("{}: override '{}={}': the value is not valid YAML: {}", source, o.path,
                                      o.value, e.what()));
  }
  std::vector<std::string> keys;
  std::size_t b = 0;
  for (std::size_t i = 0; i <= o.path.size(); ++i) {
    if (i == o.path.size() || o.path[i] == '.') {
      keys.push_back(o.path.substr(b, i - b));
      b = i + 1;
    }
  }
  // yaml-cpp nodes are handles: walking with operator[] and reassigning the
  // handle would rebind it, so recurse on the children instead.
  const std::function<void(YAML::Node, std::size_t)> set = [&](YAML::Node node, std::size_t k) {
    if (k + 1 == keys.size()) {
      node[keys[k]] = value;
      return;
    }
    YAML::Node next = node[keys[k]];
    if (next.IsDefined() && !next.IsNull() && !next.IsMap()) {
      throw io::ConfigError(fmt::format("{}: override '{}': '{}' is not a mapping", source, o.path, keys[k]));
    }
    if (!next.IsDefined() || next.IsNull()) {
      node[keys[k]] = YAML::Node(YAML::NodeType::Map);
      next = node[keys[k]];
    }
    set(next, k + 1);
  };
  if (!root.IsDefined() || root.IsNull()) {
    root = YAML::Node(YAML::NodeType::Map);
  }
  if (!root.IsMap()) { // yaml-cpp's operator[] would throw its own error on a scalar or list
    throw io::ConfigError(fmt::format("{}: override '{}': the file's top level is {}, not a mapping", source,
                                      o.path, io::show(root)));
  }
  set(root, 0);
}

/// The simulated scenario's workspace box, in the robot base: the phantom's
/// top surface plus a 2 cm margin on each side, from 3 cm below the surface
/// (deeper than any palpation) to 20 cm above.
void sim_workspace_box(SessionConfig& c) {
  const geometry::Vector3 ctr = c.robot.phantom_top_center_br_m;
  const double hx = 0.5 * c.world.phantom.size_m.x() + 0.02;
  const double hz = 0.5 * c.world.phantom.size_m.z() + 0.02;
  c.supervisor.workspace_min_br = geometry::Vector3(ctr.x() - hx, ctr.y() - hz, ctr.z() - 0.03);
  c.supervisor.workspace_max_br = geometry::Vector3(ctr.x() + hx, ctr.y() + hz, ctr.z() + 0.20);
  c.supervisor.surface_normal_br = geometry::Vector3(0.0, 0.0, -1.0);
}

void fail_cfg(const SessionConfig& c, const std::string& key, double v, const std::string& expected) {
  io::config_fail(c.source.string(), key, fmt::format("{}", v), expected);
}

} // namespace

const std::vector<std::string>& session_sections() {
  static const std::vector<std::string> k = {"session",    "robot",    "sensor", "calibration", "control",
                                             "supervisor", "haptic",   "elasto", "operator",    "snapshots",
                                             "faults",     "realtime", "modulus"};
  return k;
}

Override parse_override(const std::string& text) {
  const auto eq = text.find('=');
  if (eq == std::string::npos || eq == 0 || eq + 1 == text.size()) {
    throw io::ConfigError(fmt::format("override '{}': expected KEY.PATH=VALUE, e.g. control.f0_N=4", text));
  }
  Override o{text.substr(0, eq), text.substr(eq + 1)};
  for (std::size_t i = 0; i < o.path.size(); ++i) {
    const char ch = o.path[i];
    const bool ok = std::isalnum(static_cast<unsigned char>(ch)) != 0 || ch == '_' ||
                    (ch == '.' && i > 0 && i + 1 < o.path.size() && o.path[i + 1] != '.');
    if (!ok) {
      throw io::ConfigError(fmt::format(
          "override '{}': key path '{}' must be dotted names of letters, digits and _", text, o.path));
    }
  }
  return o;
}

std::vector<double> SessionConfig::handler_stops_s() const {
  std::vector<double> stops;
  for (const auto& s : timeline.handler_segments) {
    stops.push_back(s.end_s);
  }
  std::sort(stops.begin(), stops.end());
  return stops;
}

void SessionConfig::validate() const {
  const auto& t = timeline;
  if (!(t.teleoperation_button_s > t.palpation_start_s)) {
    fail_cfg(*this, "operator.teleoperation_button_s", t.teleoperation_button_s,
             fmt::format("a time after operator.palpation_start_s = {}", t.palpation_start_s));
  }
  if (!(t.haptic_button_s > t.teleoperation_button_s)) {
    fail_cfg(*this, "operator.haptic_button_s", t.haptic_button_s,
             fmt::format("a time after operator.teleoperation_button_s = {}", t.teleoperation_button_s));
  }
  for (std::size_t i = 0; i < t.handler_segments.size(); ++i) {
    const auto& s = t.handler_segments[i];
    if (s.start_s < t.teleoperation_button_s + t.button_hold_s || s.end_s > t.haptic_button_s) {
      fail_cfg(*this, fmt::format("operator.handler_segments[{}].start_s", i), s.start_s,
               fmt::format("a segment inside the teleoperation, [{}, {}] s",
                           t.teleoperation_button_s + t.button_hold_s, t.haptic_button_s));
    }
  }
  const auto& p = t.haptic_path;
  if (p.start_s - p.push_ramp_s < t.haptic_button_s + t.button_hold_s) {
    fail_cfg(*this, "operator.haptic_path.start_s", p.start_s,
             fmt::format("a time >= haptic_button_s + button_hold_s + push_ramp_s = {}",
                         t.haptic_button_s + t.button_hold_s + p.push_ramp_s));
  }
  if (stiffness.k_min_N_per_m > stiffness.k_max_N_per_m) {
    fail_cfg(*this, "haptic.k_min_N_per_m", stiffness.k_min_N_per_m, "a value <= haptic.k_max_N_per_m");
  }
  if (stiffness_estimator.min_N_per_m > stiffness_estimator.max_N_per_m) {
    fail_cfg(*this, "control.online_stiffness.min_N_per_m", stiffness_estimator.min_N_per_m,
             "a value <= control.online_stiffness.max_N_per_m");
  }
  if (elasto.sequence.band_min_strain >= elasto.sequence.band_max_strain) {
    fail_cfg(*this, "elasto.band_min_strain", elasto.sequence.band_min_strain,
             "a value < elasto.band_max_strain");
  }
  if (robot.urdf.empty()) {
    io::config_fail(source.string(), "robot.urdf", "(absent)", "the robot's URDF file");
  }
  // The params structs' own checks (named by struct key) after the file-key checks above.
  try {
    controller.validate();
    supervisor.validate();
    realtime.validate();
    hand.validate();
    renderer.validate();
    stiffness.validate();
    stiffness_estimator.validate();
    robot.dls.validate();
  } catch (const std::invalid_argument& e) {
    throw io::ConfigError(source.string() + ": " + e.what());
  }
}

SessionConfig parse_session_config(const std::string& yaml_text, const std::string& source,
                                   const std::filesystem::path& base_dir,
                                   const std::vector<Override>& overrides) {
  YAML::Node root = io::load_yaml(yaml_text, source);
  for (const auto& o : overrides) {
    apply_override(root, o, source);
  }
  YAML::Emitter em;
  em << root;
  SessionConfig c;
  c.source = source;
  c.world = sim::parse_scenario(em.c_str(), source, session_sections());
  std::vector<std::string> keys = {"phantom", "probe", "pose", "fem", "rf", "palpation"};
  keys.insert(keys.end(), session_sections().begin(), session_sections().end());
  const YamlSection top(root, source, "", keys);
  read_session(top, c);
  read_robot(top, base_dir, c.robot);
  read_sensor(top, c);
  read_control(top, c);
  read_haptic(top, c);
  read_elasto(top, c);
  read_modulus(top, c.modulus);
  read_operator(top, c);
  read_lists(top, c);
  if (!c.workspace_given) {
    sim_workspace_box(c);
  }
  c.validate();
  return c;
}

SessionConfig load_session_config(const std::filesystem::path& file, const std::vector<Override>& overrides) {
  return parse_session_config(io::read_text_file(file, "scenario file"), file.string(), file.parent_path(),
                              overrides);
}

} // namespace palpa::runtime

// The session's scenario sections: the default file loads with the values it
// states, overrides apply, and every class of bad input is rejected with a
// message naming the file, the key and what was expected.
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "palpa/runtime/session_config.hpp"

using namespace palpa;
namespace fs = std::filesystem;

namespace {
const fs::path kScenario = fs::path(PALPA_SOURCE_DIR) / "scenarios" / "paper.yaml";

/// The message of the ConfigError `f` throws ("" if none).
template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const io::ConfigError& e) {
    return e.what();
  }
  return "";
}

std::string with(const std::string& key, const std::string& value) {
  return error_of([&] { (void)runtime::load_session_config(kScenario, {{key, value}}); });
}
} // namespace

TEST(SessionConfig, PaperScenarioLoadsWithItsStatedValues) {
  const auto c = runtime::load_session_config(kScenario);
  EXPECT_DOUBLE_EQ(c.duration_s, 190.5);
  EXPECT_DOUBLE_EQ(c.controller.palpation.f0_N, 5.0);
  EXPECT_DOUBLE_EQ(c.controller.palpation.delta_f_N, 3.0);
  EXPECT_DOUBLE_EQ(c.controller.palpation.period_s, 2.0);
  EXPECT_DOUBLE_EQ(c.timeline.teleoperation_button_s, 13.0);
  EXPECT_DOUBLE_EQ(c.timeline.haptic_button_s, 52.0);
  EXPECT_EQ(c.timeline.haptic_path.positions, 110);
  EXPECT_EQ(c.timeline.haptic_path.repetitions, 50);
  EXPECT_DOUBLE_EQ(c.timeline.haptic_path.duration_s(), 137.5);
  EXPECT_EQ(c.timeline.handler_segments.size(), 9u);
  EXPECT_EQ(c.handler_stops_s().size(), 9u);
  EXPECT_TRUE(fs::exists(c.robot.urdf)) << c.robot.urdf; // resolved next to the scenario
  EXPECT_EQ(c.elasto.sequence.pairing, elasto::Pairing::band);
  EXPECT_EQ(c.elasto.estimator.method, elasto::Method::plain); // the paper scenario keeps the plain NCC
  EXPECT_EQ(runtime::load_session_config(kScenario, {{"elasto.method", "robust"}}).elasto.estimator.method,
            elasto::Method::robust);
  EXPECT_EQ(c.world.probe.samples, 5120);
  EXPECT_TRUE(c.faults.empty());
  // The session ends after the last repetition.
  EXPECT_GE(c.duration_s, c.timeline.haptic_path.start_s + c.timeline.haptic_path.duration_s());
}

TEST(SessionConfig, OverridesReplaceAndCreateKeys) {
  const auto c = runtime::load_session_config(
      kScenario,
      {runtime::parse_override("control.f0_N=4.5"), runtime::parse_override("robot.q_seed=[0,0,0,0,0,0]"),
       runtime::parse_override("control.online_stiffness.enabled=true"),
       runtime::parse_override("phantom.background_modulus_pa=30000")});
  EXPECT_DOUBLE_EQ(c.controller.palpation.f0_N, 4.5);
  EXPECT_EQ(c.robot.q_seed, std::vector<double>(6, 0.0));
  EXPECT_TRUE(c.online_stiffness);
  EXPECT_DOUBLE_EQ(c.world.phantom.background_modulus_pa, 30000.0); // the world sections see them too
}

// Every product option reaches its params struct from the YAML (issue 16, item 6).
TEST(SessionConfig, EveryProductOptionIsReachable) {
  const auto o = [](const char* text) { return runtime::parse_override(text); };
  const auto c = runtime::load_session_config(
      kScenario,
      {o("control.paper_literal_L_theta_u=true"), o("control.pinv_relative_tolerance=1e-8"),
       o("control.online_stiffness.min_force_N=0.8"), o("haptic.paper_literal_force=true"),
       o("haptic.plain_mean=true"), o("haptic.min_confidence=0.6"), o("haptic.axis_sign_x=-1"),
       o("haptic.fade_s=0.5"), o("haptic.reference_modulus_Pa=4000"), o("elasto.interpolator=parabolic"),
       o("elasto.pool_half_lines=2"), o("elasto.max_guided_steps=6"), o("elasto.persistence_weight=0.5"),
       o("supervisor.workspace_min_br=[0.3, -0.2, 0.0]"), o("supervisor.workspace_max_br=[0.7, 0.2, 0.4]")});
  EXPECT_TRUE(c.controller.teleoperation.paper_literal_L_theta_u);
  EXPECT_DOUBLE_EQ(c.controller.pinv_relative_tolerance, 1e-8);
  EXPECT_DOUBLE_EQ(c.stiffness_estimator.min_force_N, 0.8);
  EXPECT_TRUE(c.renderer.paper_literal_force);
  EXPECT_TRUE(c.virtual_probe.plain_mean);
  EXPECT_DOUBLE_EQ(c.virtual_probe.min_confidence, 0.6);
  EXPECT_DOUBLE_EQ(c.virtual_probe.axis_sign_x, -1.0);
  EXPECT_DOUBLE_EQ(c.renderer.fade_s, 0.5);
  EXPECT_DOUBLE_EQ(c.stiffness.reference_modulus_Pa, 4000.0);
  EXPECT_EQ(c.elasto.estimator.interpolator, elasto::Interpolator::parabolic);
  EXPECT_EQ(c.elasto.estimator.pool_half_lines, 2);
  EXPECT_EQ(c.elasto.estimator.max_guided_steps, 6);
  EXPECT_DOUBLE_EQ(c.elasto.sequence.persistence_weight, 0.5);
  EXPECT_TRUE(c.workspace_given);
  EXPECT_DOUBLE_EQ(c.supervisor.workspace_max_br.z(), 0.4);
  // Without the keys the workspace is the scenario's phantom box.
  const auto d = runtime::load_session_config(kScenario);
  EXPECT_FALSE(d.workspace_given);
  const double hx = 0.5 * d.world.phantom.size_m.x() + 0.02;
  EXPECT_NEAR(d.supervisor.workspace_max_br.x() - d.supervisor.workspace_min_br.x(), 2.0 * hx, 1e-12);
  EXPECT_NEAR(d.supervisor.workspace_max_br.z(), d.robot.phantom_top_center_br_m.z() + 0.20, 1e-12);
}

TEST(SessionConfig, NewOptionsAreRangeCheckedByKey) {
  struct Case {
    const char* key;
    const char* value;
    const char* expect;
  };
  for (const Case& k : {
           Case{"elasto.pool_half_lines", "5", "elasto.pool_half_lines"},
           Case{"elasto.interpolator", "cubic", "one of: parabolic, cosine"},
           Case{"haptic.axis_sign_y", "0.5", "haptic.axis_sign_y"},
           Case{"haptic.min_confidence", "2", "haptic.min_confidence"},
           Case{"haptic.fade_s", "0", "haptic.fade_s"},
           Case{"haptic.plain_mean", "maybe", "haptic.plain_mean"},
           Case{"control.pinv_relative_tolerance", "0", "control.pinv_relative_tolerance"},
           Case{"elasto.max_displacement_m", "1", "elasto.max_displacement_m"},
           Case{"supervisor.workspace_min_br", "[0, 0, 0]", "supervisor.workspace_max_br"}, // both or neither
       }) {
    const std::string msg = with(k.key, k.value);
    EXPECT_NE(msg.find(k.expect), std::string::npos) << k.key << "=" << k.value << " -> '" << msg << "'";
    EXPECT_NE(msg.find("paper.yaml"), std::string::npos) << msg;
  }
}

TEST(SessionConfig, MalformedOverridesAreRejected) {
  for (const char* bad : {"noequals", "=3", "a..b=1", "a.b=", ".a=1", "a b=1"}) {
    const std::string msg = error_of([&] { (void)runtime::parse_override(bad); });
    EXPECT_NE(msg.find(bad), std::string::npos) << bad << ": " << msg;
  }
  // A value that is not YAML, and a path through a scalar.
  EXPECT_NE(with("control.f0_N", "[1, 2").find("not valid YAML"), std::string::npos);
  EXPECT_NE(with("control.f0_N.x", "1").find("not a mapping"), std::string::npos);
}

TEST(SessionConfig, BadValuesNameTheFileTheKeyAndWhatIsExpected) {
  struct Case {
    const char* key;
    const char* value;
    const char* expect;
  };
  for (const Case& k : {
           Case{"control.f0_N", "-1", "control.f0_N"},
           Case{"control.period_s", "abc", "control.period_s"},
           Case{"control.wrong", "1", "control.wrong"},
           Case{"wrong_section", "1", "one of the keys"},
           Case{"elasto.pairing", "best", "one of: consecutive, band, persistence"},
           Case{"elasto.method", "fancy", "one of: plain, robust"},
           Case{"operator.haptic_path.positions", "2", "operator.haptic_path.positions"},
           Case{"operator.haptic_button_s", "5", "operator.haptic_button_s"},
           Case{"operator.handler_segments", "[{start_s: 20, end_s: 19}]", "end_s"},
           Case{"operator.handler_segments", "[{start_s: 60, end_s: 61}]", "inside the teleoperation"},
           Case{"robot.q_seed", "[]", "robot.q_seed"},
           Case{"robot.urdf", "''", "robot.urdf"},
           Case{"sensor.com_s_m", "[0, 0]", "sensor.com_s_m"},
           Case{"session.seed", "-3", "session.seed"},
           Case{"haptic.k_min_N_per_m", "3000", "haptic.k_min_N_per_m"},
           Case{"elasto.band_min_strain", "0.05", "elasto.band_min_strain"},
           Case{"faults", "[{type: force_spike, start_s: 1, duration_s: 1}]", "magnitude"},
           Case{"faults", "[{type: meteor, start_s: 1, duration_s: 1}]", "faults[0].type"},
           Case{"faults", "[{type: force_nan, start_s: 1}]", "faults[0]"},
           Case{"snapshots", "[1, -2]", "snapshots"},
           Case{"faults", "[{type: robot_lag, start_s: 1, duration_s: 1, magnitude: 2}]", "at most"},
           Case{"supervisor.max_indentation_m", "0", "supervisor.max_indentation_m"},
           Case{"supervisor.max_consecutive_overruns", "0", "supervisor.max_consecutive_overruns"},
           Case{"supervisor.robot_timeout_s", "-1", "supervisor.robot_timeout_s"},
           Case{"supervisor.release_force_N", "30", "release_force_N"},
           Case{"robot.command_timeout_s", "0", "robot.command_timeout_s"},
           Case{"operator.resets_s", "[-1]", "operator.resets_s"},
           Case{"elasto.min_valid_fraction", "2", "elasto.min_valid_fraction"},
       }) {
    const std::string msg = with(k.key, k.value);
    EXPECT_NE(msg.find(k.expect), std::string::npos) << k.key << "=" << k.value << " -> '" << msg << "'";
    EXPECT_NE(msg.find("paper.yaml"), std::string::npos) << msg;
  }
}

TEST(SessionConfig, FaultEntriesAreParsed) {
  const auto c = runtime::load_session_config(
      kScenario, {{"faults", "[{type: force_spike, start_s: 20, duration_s: 0.01, magnitude: 30},"
                             " {type: rf_dropout, start_s: 60, duration_s: 0.5}]"}});
  ASSERT_EQ(c.faults.size(), 2u);
  EXPECT_EQ(c.faults[0].type, runtime::FaultType::force_spike);
  EXPECT_DOUBLE_EQ(c.faults[0].magnitude, 30.0);
  EXPECT_EQ(c.faults[1].type, runtime::FaultType::rf_dropout);
  EXPECT_DOUBLE_EQ(c.faults[1].start_s, 60.0);
}

TEST(SessionConfig, MissingFileAndBadYamlAreNamed) {
  const std::string missing = error_of([] { (void)runtime::load_session_config("/nonexistent/s.yaml"); });
  EXPECT_NE(missing.find("/nonexistent/s.yaml"), std::string::npos);
  const std::string syntax =
      error_of([] { (void)runtime::parse_session_config("a: [1, 2", "inline.yaml", "."); });
  EXPECT_NE(syntax.find("inline.yaml"), std::string::npos);
  EXPECT_NE(syntax.find("not valid YAML"), std::string::npos);
}

TEST(SessionConfig, ModulusSectionIsReadAndRangeChecked) {
  const runtime::SessionConfig c =
      runtime::load_session_config(kScenario, {{"modulus.render_law", "strain_ratio"},
                                               {"modulus.rate_hz", "3"},
                                               {"modulus.k_per_kPa", "5"},
                                               {"modulus.elevation_contact_width_m", "0.015"},
                                               {"modulus.domain_half_width_m", "0.05"}});
  EXPECT_EQ(c.modulus.render_law, haptics::RenderLaw::strain_ratio);
  EXPECT_DOUBLE_EQ(c.modulus.rate_hz, 3.0);
  EXPECT_DOUBLE_EQ(c.modulus.k_per_kPa, 5.0);
  EXPECT_DOUBLE_EQ(c.modulus.params.probe.elevation_contact_width_m, 0.015);
  EXPECT_DOUBLE_EQ(c.modulus.params.domain_x_min_m, -0.05);
  EXPECT_DOUBLE_EQ(c.modulus.params.domain_x_max_m, 0.05);
  struct Case {
    const char* key;
    const char* value;
    const char* expect;
  };
  for (const Case& k : {
           Case{"modulus.render_law", "kpa", "one of: strain_ratio, modulus"},
           Case{"modulus.rate_hz", "0", "modulus.rate_hz"},
           Case{"modulus.k_per_kPa", "-1", "modulus.k_per_kPa"},
           Case{"modulus.poisson_ratio", "0.5", "modulus.poisson_ratio"},
           Case{"modulus.iterations", "0", "modulus.iterations"},
           Case{"modulus.enabled", "often", "modulus.enabled"},
           Case{"modulus.gain", "1", "modulus.gain"},
       }) {
    const std::string msg = with(k.key, k.value);
    EXPECT_NE(msg.find(k.expect), std::string::npos) << k.key << "=" << k.value << " -> '" << msg << "'";
    EXPECT_NE(msg.find("paper.yaml"), std::string::npos) << msg;
  }
}

// The session's scenario sections: the default file loads with the values it
// states, overrides apply, and every class of bad input is rejected with a
// message naming the file, the key and what was expected.
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "palpa/io/yaml_section.hpp"
#include "palpa/runtime/product_setup.hpp"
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
  EXPECT_DOUBLE_EQ(c.product.controller.palpation.f0_N, 5.0);
  EXPECT_DOUBLE_EQ(c.product.controller.palpation.delta_f_N, 3.0);
  EXPECT_DOUBLE_EQ(c.product.controller.palpation.period_s, 2.0);
  EXPECT_DOUBLE_EQ(c.world.timeline.teleoperation_button_s, 13.0);
  EXPECT_DOUBLE_EQ(c.world.timeline.haptic_button_s, 52.0);
  EXPECT_EQ(c.world.timeline.haptic_path.positions, 110);
  EXPECT_EQ(c.world.timeline.haptic_path.repetitions, 50);
  EXPECT_DOUBLE_EQ(c.world.timeline.haptic_path.duration_s(), 137.5);
  EXPECT_EQ(c.world.timeline.handler_segments.size(), 9u);
  EXPECT_EQ(c.handler_stops_s().size(), 9u);
  EXPECT_TRUE(fs::exists(c.product.robot.urdf)) << c.product.robot.urdf; // resolved next to the scenario
  EXPECT_EQ(c.product.elasto.sequence.pairing, elasto::Pairing::band);
  EXPECT_EQ(c.product.elasto.estimator.method,
            elasto::Method::plain); // the paper scenario keeps the plain NCC
  EXPECT_EQ(
      runtime::load_session_config(kScenario, {{"elasto.method", "robust"}}).product.elasto.estimator.method,
      elasto::Method::robust);
  EXPECT_EQ(c.world.scenario.probe.samples, 5120);
  EXPECT_TRUE(c.world.faults.empty());
  EXPECT_EQ(c.world.rf_nice, 10); // paced: the world's RF below the product's stages
  EXPECT_EQ(runtime::load_session_config(kScenario, {{"session.world_rf_nice", "0"}}).world.rf_nice, 0);
  // The session ends after the last repetition.
  EXPECT_GE(c.duration_s, c.world.timeline.haptic_path.start_s + c.world.timeline.haptic_path.duration_s());
}

TEST(SessionConfig, OverridesReplaceAndCreateKeys) {
  const auto c = runtime::load_session_config(
      kScenario,
      {runtime::parse_override("control.f0_N=4.5"), runtime::parse_override("robot.q_seed=[0,0,0,0,0,0]"),
       runtime::parse_override("control.online_stiffness.enabled=true"),
       runtime::parse_override("phantom.background_modulus_pa=30000")});
  EXPECT_DOUBLE_EQ(c.product.controller.palpation.f0_N, 4.5);
  EXPECT_EQ(c.product.robot.q_seed, std::vector<double>(6, 0.0));
  EXPECT_TRUE(c.product.online_stiffness);
  EXPECT_DOUBLE_EQ(c.world.scenario.phantom.background_modulus_pa,
                   30000.0); // the world sections see them too
}

// Every product option reaches its params struct from the YAML (issue 16, item 6).
TEST(SessionConfig, EveryProductOptionIsReachable) {
  const auto o = [](const char* text) { return runtime::parse_override(text); };
  const auto c = runtime::load_session_config(
      kScenario,
      {o("control.paper_literal_L_theta_u=true"), o("control.pinv_relative_tolerance=1e-8"),
       o("control.online_stiffness.min_force_N=0.8"), o("haptics.paper_literal_force=true"),
       o("haptics.plain_mean=true"), o("haptics.min_confidence=0.6"), o("haptics.axis_sign_x=-1"),
       o("haptics.fade_s=0.5"), o("haptics.reference_modulus_Pa=4000"), o("elasto.interpolator=parabolic"),
       o("elasto.pool_half_lines=2"), o("elasto.max_guided_steps=6"), o("elasto.persistence_weight=0.5"),
       o("supervisor.workspace_min_br=[0.3, -0.2, 0.0]"), o("supervisor.workspace_max_br=[0.7, 0.2, 0.4]")});
  EXPECT_TRUE(c.product.controller.teleoperation.paper_literal_L_theta_u);
  EXPECT_DOUBLE_EQ(c.product.controller.pinv_relative_tolerance, 1e-8);
  EXPECT_DOUBLE_EQ(c.product.stiffness_estimator.min_force_N, 0.8);
  EXPECT_TRUE(c.product.renderer.paper_literal_force);
  EXPECT_TRUE(c.product.virtual_probe.plain_mean);
  EXPECT_DOUBLE_EQ(c.product.virtual_probe.min_confidence, 0.6);
  EXPECT_DOUBLE_EQ(c.product.virtual_probe.axis_sign_x, -1.0);
  EXPECT_DOUBLE_EQ(c.product.renderer.fade_s, 0.5);
  EXPECT_DOUBLE_EQ(c.product.stiffness.reference_modulus_Pa, 4000.0);
  EXPECT_EQ(c.product.elasto.estimator.interpolator, elasto::Interpolator::parabolic);
  EXPECT_EQ(c.product.elasto.estimator.pool_half_lines, 2);
  EXPECT_EQ(c.product.elasto.estimator.max_guided_steps, 6);
  EXPECT_DOUBLE_EQ(c.product.elasto.sequence.persistence_weight, 0.5);
  EXPECT_TRUE(c.product.workspace_given);
  EXPECT_DOUBLE_EQ(c.product.supervisor.workspace_max_br.z(), 0.4);
  // Without the keys the workspace is the scenario's phantom box.
  const auto d = runtime::load_session_config(kScenario);
  EXPECT_FALSE(d.product.workspace_given);
  const double hx = 0.5 * d.world.scenario.phantom.size_m.x() + 0.02;
  EXPECT_NEAR(d.product.supervisor.workspace_max_br.x() - d.product.supervisor.workspace_min_br.x(), 2.0 * hx,
              1e-12);
  EXPECT_NEAR(d.product.supervisor.workspace_max_br.z(), d.world.arm.phantom_top_center_br_m.z() + 0.20,
              1e-12);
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
           Case{"haptics.axis_sign_y", "0.5", "haptics.axis_sign_y"},
           Case{"haptics.min_confidence", "2", "haptics.min_confidence"},
           Case{"haptics.fade_s", "0", "haptics.fade_s"},
           Case{"haptics.plain_mean", "maybe", "haptics.plain_mean"},
           Case{"control.pinv_relative_tolerance", "0", "control.pinv_relative_tolerance"},
           Case{"elasto.max_displacement_m", "1", "elasto.max_displacement_m"},
           Case{"supervisor.workspace_min_br", "[0, 0, 0]", "supervisor.workspace_max_br"}, // both or neither
           Case{"recorder.queue_rows", "1000", "a power of two"},
           Case{"recorder.idle_sleep_s", "0", "recorder.idle_sleep_s"},
           Case{"recorder.log_period_s", "0", "recorder.log_period_s"},
           Case{"console.handler_timeout_s", "5", "console.handler_timeout_s"},
           Case{"session.world_rf_nice", "20", "session.world_rf_nice"},
           Case{"session.world_rf_nice", "-1", "session.world_rf_nice"},
           // The sections that mixed the world and the product are gone: a
           // file that still has them is told which keys exist.
           Case{"haptic.k_min_N_per_m", "100", "one of the keys"},
           Case{"robot.phantom_top_center_br_m", "[0.5, 0, 0.1]", "robot.phantom_top_center_br_m"},
           Case{"haptics.hand_mass_kg", "1", "haptics.hand_mass_kg"},
       }) {
    const std::string msg = with(k.key, k.value);
    EXPECT_NE(msg.find(k.expect), std::string::npos) << k.key << "=" << k.value << " -> '" << msg << "'";
    EXPECT_NE(msg.find("paper.yaml"), std::string::npos) << msg;
  }
}

TEST(SessionConfig, RecorderConsoleAndHandAreRead) {
  const auto c = runtime::load_session_config(kScenario, {{"recorder.log_period_s", "0.02"},
                                                          {"recorder.queue_rows", "4096"},
                                                          {"recorder.flush_period_s", "2"},
                                                          {"console.handler_timeout_s", "0.25"},
                                                          {"hand.mass_kg", "0.8"},
                                                          {"hand.max_force_N", "6"},
                                                          {"haptics.max_force_N", "5"},
                                                          {"placement.start_height_m", "0.01"},
                                                          {"session.score_every_frames", "4"}});
  EXPECT_DOUBLE_EQ(c.product.log_period_s, 0.02);
  EXPECT_EQ(c.product.recorder.queue_rows, 4096u);
  EXPECT_DOUBLE_EQ(c.product.recorder.flush_period_s, 2.0);
  EXPECT_DOUBLE_EQ(c.product.console.handler_timeout_s, 0.25);
  // The device's own force limit (world) and the renderer's (product) are two keys.
  EXPECT_DOUBLE_EQ(c.world.hand.hand_mass_kg, 0.8);
  EXPECT_DOUBLE_EQ(c.world.hand.max_force_N, 6.0);
  EXPECT_DOUBLE_EQ(c.product.renderer.max_force_N, 5.0);
  EXPECT_DOUBLE_EQ(c.world.arm.start_height_m, 0.01);
  EXPECT_EQ(c.score_every_frames, 4);
}

// The product's sections read on their own, as `palpa run` on real devices
// will: no world section is needed, and the result is the one the full
// scenario gives.
TEST(ProductSetup, ReadsTheProductSectionsAlone) {
  const std::string text = R"(
robot: {urdf: /robots/x.urdf, q_seed: [0, 0.3], probe_length_m: 0.12}
control: {f0_N: 4.0, online_stiffness: {enabled: true}}
supervisor: {force_ceiling_N: 15, workspace_min_br: [0, 0, 0], workspace_max_br: [1, 1, 1]}
haptics: {k_max_N_per_m: 2000, max_force_N: 7}
elasto: {method: robust}
recorder: {log_period_s: 0.005}
console: {handler_timeout_s: 0.3}
)";
  const io::YamlSection top(io::load_yaml(text, "devices.yaml"), "devices.yaml", "",
                            runtime::product_sections());
  runtime::ProductSetup p;
  runtime::read_product_setup(top, "/base", p);
  p.validate("devices.yaml");
  EXPECT_EQ(p.robot.urdf, std::filesystem::path("/robots/x.urdf"));
  EXPECT_DOUBLE_EQ(p.robot.probe_length_m, 0.12);
  EXPECT_DOUBLE_EQ(p.controller.palpation.f0_N, 4.0);
  EXPECT_TRUE(p.online_stiffness);
  EXPECT_TRUE(p.workspace_given);
  EXPECT_DOUBLE_EQ(p.supervisor.force_ceiling_N, 15.0);
  EXPECT_DOUBLE_EQ(p.stiffness.k_max_N_per_m, 2000.0);
  EXPECT_DOUBLE_EQ(p.renderer.max_force_N, 7.0);
  EXPECT_EQ(p.elasto.estimator.method, elasto::Method::robust);
  EXPECT_DOUBLE_EQ(p.log_period_s, 0.005);
  EXPECT_DOUBLE_EQ(p.console.handler_timeout_s, 0.3);
  // A world section is not a product key.
  const std::string msg = error_of([] {
    const io::YamlSection t(io::load_yaml("hand: {mass_kg: 1}", "devices.yaml"), "devices.yaml", "",
                            runtime::product_sections());
  });
  EXPECT_NE(msg.find("hand"), std::string::npos) << msg;
  EXPECT_NE(msg.find("devices.yaml"), std::string::npos) << msg;
  // The full scenario's product part equals the same sections read alone.
  const auto full = runtime::load_session_config(kScenario);
  const YAML::Node root = YAML::LoadFile(kScenario.string());
  YAML::Node product(YAML::NodeType::Map);
  for (const auto& k : runtime::product_sections()) {
    if (root[k]) {
      product[k] = root[k];
    }
  }
  const io::YamlSection alone(product, "paper-product", "", runtime::product_sections());
  runtime::ProductSetup q;
  runtime::read_product_setup(alone, kScenario.parent_path(), q);
  EXPECT_EQ(q.robot.urdf, full.product.robot.urdf);
  EXPECT_EQ(q.robot.q_seed, full.product.robot.q_seed);
  EXPECT_DOUBLE_EQ(q.controller.palpation.lambda_f_per_s, full.product.controller.palpation.lambda_f_per_s);
  EXPECT_DOUBLE_EQ(q.stiffness.k_reference_N_per_m, full.product.stiffness.k_reference_N_per_m);
  EXPECT_DOUBLE_EQ(q.elasto.sequence.band_max_strain, full.product.elasto.sequence.band_max_strain);
  EXPECT_DOUBLE_EQ(q.supervisor.max_indentation_m, full.product.supervisor.max_indentation_m);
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
           Case{"haptics.k_min_N_per_m", "3000", "haptics.k_min_N_per_m"},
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
           Case{"arm.command_timeout_s", "0", "arm.command_timeout_s"},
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
  ASSERT_EQ(c.world.faults.size(), 2u);
  EXPECT_EQ(c.world.faults[0].type, runtime::FaultType::force_spike);
  EXPECT_DOUBLE_EQ(c.world.faults[0].magnitude, 30.0);
  EXPECT_EQ(c.world.faults[1].type, runtime::FaultType::rf_dropout);
  EXPECT_DOUBLE_EQ(c.world.faults[1].start_s, 60.0);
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
                                               {"modulus.domain_half_width_m", "0.05"},
                                               {"modulus.warm_start", "false"},
                                               {"modulus.warm_iterations", "2"},
                                               {"modulus.warm_detail_kept", "0.6"},
                                               {"modulus.cold_start_every", "4"}});
  EXPECT_FALSE(c.product.modulus.warm_start);
  EXPECT_EQ(c.product.modulus.params.warm_iterations, 2);
  EXPECT_DOUBLE_EQ(c.product.modulus.params.warm_detail_kept, 0.6);
  EXPECT_EQ(c.product.modulus.cold_start_every, 4);
  EXPECT_EQ(c.product.modulus.render_law, haptics::RenderLaw::strain_ratio);
  EXPECT_DOUBLE_EQ(c.product.modulus.rate_hz, 3.0);
  EXPECT_DOUBLE_EQ(c.product.modulus.k_per_kPa, 5.0);
  EXPECT_DOUBLE_EQ(c.product.modulus.params.probe.elevation_contact_width_m, 0.015);
  EXPECT_DOUBLE_EQ(c.product.modulus.params.domain_x_min_m, -0.05);
  EXPECT_DOUBLE_EQ(c.product.modulus.params.domain_x_max_m, 0.05);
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
           Case{"modulus.warm_iterations", "8", "modulus.warm_iterations"}, // > iterations (7)
           Case{"modulus.warm_detail_kept", "1", "modulus.warm_detail_kept"},
           Case{"modulus.cold_start_every", "0", "modulus.cold_start_every"},
           Case{"modulus.warm_start", "sometimes", "modulus.warm_start"},
           Case{"modulus.gain", "1", "modulus.gain"},
           // The kPa law (paper.yaml's) renders from the live map: without the
           // stage it has none.
           Case{"modulus.enabled", "false", "modulus.enabled: true"},
           Case{"modulus.average_s", "11", "modulus.average_s"},
       }) {
    const std::string msg = with(k.key, k.value);
    EXPECT_NE(msg.find(k.expect), std::string::npos) << k.key << "=" << k.value << " -> '" << msg << "'";
    EXPECT_NE(msg.find("paper.yaml"), std::string::npos) << msg;
  }
}

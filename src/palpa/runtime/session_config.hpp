#pragma once
/// @file
/// Configuration of one closed-loop simulated session (`palpa sim`), all in
/// one YAML file (scenarios/paper.yaml is the default and documents each
/// key), in three groups:
/// - the run: `session:` {duration_s, seed, score_every_frames,
///   world_rf_nice} and
///   `snapshots:` [times in s];
/// - the product (product_setup.hpp, the same sections on any devices):
///   robot, calibration, control, supervisor, realtime, haptics, elasto,
///   recorder, console;
/// - the simulated world (sim/scenario.hpp's phantom, probe, pose, fem, rf,
///   and the sections below):
///
///   placement:   phantom_top_center_br_m, start_height_m (where the phantom
///                stands in the robot base, where the probe starts above it)
///   arm:         actuator_time_constant_s, command_timeout_s (the simulated
///                arm's lag and its own command watchdog)
///   sensor:      mass_kg, com_s_m, force_bias_N, torque_bias_Nm,
///                force_noise_N, torque_noise_Nm (the true load and noise)
///   hand:        mass_kg, stiffness_N_per_m, damping_N_s_per_m, max_force_N
///                (the simulated hand and the device's own force limit)
///   operator:    palpation_start_s, teleoperation_button_s,
///                handler_segments [{start_s, end_s, translation_m, rotation_tu_rad}],
///                haptic_button_s, button_hold_s, haptic_path {start_s, side_m,
///                positions, positions_per_s, repetitions, push_depth_m,
///                push_ramp_s, roi_start_depth_m}, resets_s [operator reset presses, s]
///   faults:      [{type, start_s, duration_s, magnitude}]
///
/// Every key is optional and range-checked; an unknown key or a bad value
/// throws io::ConfigError naming the file, the key, the value and what is
/// allowed.

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "palpa/runtime/faults.hpp"
#include "palpa/runtime/handler_script.hpp"
#include "palpa/runtime/product_setup.hpp"
#include "palpa/sim/scenario.hpp"
#include "palpa/sim/simulated_force_sensor.hpp"
#include "palpa/sim/simulated_haptic.hpp"
#include "palpa/sim/simulated_robot.hpp"

namespace palpa::runtime {

/// Where the simulated phantom stands in the robot base, and the simulated
/// arm's own dynamics (world: a real robot has its own).
struct ArmSetup {
  geometry::Vector3 phantom_top_center_br_m = geometry::Vector3(0.50, 0.0, 0.10);
  double start_height_m = 0.005; ///< probe apex above the surface at the start
  double actuator_time_constant_s = 0.01;
  double command_timeout_s = 0.01; ///< the robot stops when no command came for this long
};

struct HapticPath {
  double start_s = 53.0; ///< the square path starts (after the push ramp)
  double side_m = 0.02;  ///< side of the square, in handler metres
  int positions = 110;   ///< path positions per repetition (paper IV-B)
  double positions_per_s = 40.0;
  int repetitions = 50;
  double push_depth_m = 0.01;      ///< steady push along −z of the handler
  double push_ramp_s = 0.5;        ///< the push is reached over this time before start_s
  double roi_start_depth_m = 0.04; ///< ROI start: central scan line, this depth below the apex
  [[nodiscard]] double duration_s() const noexcept { return repetitions * positions / positions_per_s; }
  /// Path position and repetition at operator-timeline time t (both 0-based;
  /// −1, −1 outside the repetitions). Real-time safe.
  void state(double t, int& index, int& repetition) const noexcept;
};

struct OperatorTimeline {
  double palpation_start_s = 0.0;
  double teleoperation_button_s = 13.0;
  std::vector<HandlerSegment> handler_segments; ///< teleoperation motions (handler frame)
  double haptic_button_s = 52.0;
  double button_hold_s = 0.2;
  HapticPath haptic_path{};
  std::vector<double> resets_s; ///< operator reset presses (leave SafeStop, clear degraded states)

  /// Handler stop times (segment ends, increasing) for the convergence metric.
  [[nodiscard]] std::vector<double> handler_stops_s() const;
};

/// The simulated world: the phantom and scanner (sim::Scenario), the arm,
/// the sensor's true load and noise, the hand, the scripted operator, the
/// faults.
struct WorldSetup {
  sim::Scenario scenario;
  ArmSetup arm{};
  sim::ProbeLoad load{};
  double force_noise_N = 0.03;
  double torque_noise_Nm = 0.002;
  sim::SimulatedHapticParams hand{};
  OperatorTimeline timeline{};
  std::vector<FaultSpec> faults;
  /// Paced runs (--realtime): the nice value of the world's RF synthesis
  /// threads (session.world_rf_nice), above the product's threads (nice 0:
  /// imaging, modulus; the control thread is SCHED_FIFO), so that when the
  /// cores are short the world degrades first: its frames come late (a frame
  /// boundary with the synthesis still busy is dropped and counted) rather
  /// than the product's maps. 0: the same share as the product. Lock-step
  /// runs wait for every frame, so this does not apply there.
  int rf_nice = 10;
};

struct SessionConfig {
  std::filesystem::path source; ///< the scenario file
  double duration_s = 190.0;
  std::uint64_t seed = 1;     ///< sensor noise; rf.seed is the scatterers'
  int score_every_frames = 8; ///< SNRe/CNRe against the truth on every n-th frame
  std::vector<double> snapshot_times_s;
  ProductSetup product{};
  WorldSetup world{};

  /// Handler stop times (segment ends) for the convergence metric.
  [[nodiscard]] std::vector<double> handler_stops_s() const;
  /// Cross-checks (timeline order, limits); throws io::ConfigError naming `source`.
  void validate() const;
};

/// Top-level keys of the run and world sections beside sim::Scenario's and
/// the product's (the scenario reader allows them).
[[nodiscard]] const std::vector<std::string>& session_sections();

/// "key.sub=value" assignments applied to the YAML tree before it is read
/// (`palpa sim --set`); the value is YAML (a number, a list, a string).
struct Override {
  std::string path;
  std::string value;
};
/// Parses "a.b.c=value"; throws io::ConfigError naming the text.
[[nodiscard]] Override parse_override(const std::string& text);

/// Reads, overrides, checks. Throws io::ConfigError.
[[nodiscard]] SessionConfig load_session_config(const std::filesystem::path& file,
                                                const std::vector<Override>& overrides = {});
[[nodiscard]] SessionConfig parse_session_config(const std::string& yaml_text, const std::string& source,
                                                 const std::filesystem::path& base_dir,
                                                 const std::vector<Override>& overrides = {});

} // namespace palpa::runtime

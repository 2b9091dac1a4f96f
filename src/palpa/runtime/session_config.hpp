#pragma once
/// @file
/// Configuration of one closed-loop simulated session (`palpa sim`): the
/// simulated world of sim/scenario.hpp plus the sections below, all in one
/// YAML file (scenarios/paper.yaml is the default and documents each key).
/// Every key is optional and range-checked; an unknown key or a bad value
/// throws io::ConfigError naming the file, the key, the value and what is
/// allowed. Relative paths (robot.urdf) are resolved against the folder of
/// the scenario file.
///
///   session:     duration_s, log_period_s, seed
///   robot:       urdf, base_link, tip_link, q_seed, phantom_top_center_br_m,
///                start_height_m, sensor_offset_m, probe_length_m,
///                actuator_time_constant_s, command_timeout_s, dls_max_damping,
///                dls_singular_threshold
///   sensor:      mass_kg, com_s_m, force_bias_N, torque_bias_Nm,
///                force_noise_N, torque_noise_Nm
///   calibration: tilt_rad, move_s, settle_s, average_s
///   control:     f0_N, delta_f_N, period_s, ramp_s, oscillation_delay_s,
///                lambda_f_per_s, contact_stiffness_N_per_m, feed_forward,
///                lambda_te_per_s, translation_scale, contact_threshold_N,
///                paper_literal_L_theta_u, pinv_relative_tolerance,
///                online_stiffness {enabled, lag_samples, forgetting,
///                min_N_per_m, max_N_per_m, initial_variance, min_force_N,
///                min_motion_m}
///   supervisor:  force_ceiling_N, release_force_N, retract_speed_m_per_s,
///                max_linear_speed_m_per_s, max_angular_speed_rad_per_s,
///                max_linear_acceleration_m_per_s2, max_angular_acceleration_rad_per_s2,
///                max_tilt_rad, max_indentation_m, force_timeout_s, robot_timeout_s,
///                haptic_timeout_s, rf_timeout_s, max_consecutive_overruns,
///                workspace_min_br, workspace_max_br (default: the phantom's box)
///                still_linear_speed_m_per_s, still_angular_speed_rad_per_s,
///                idle_overruns_stop
///   realtime:    enabled, priority, lock_memory
///   haptic:      hand_mass_kg, hand_stiffness_N_per_m,
///                hand_damping_N_s_per_m, max_force_N, k_reference_N_per_m,
///                k_min_N_per_m, k_max_N_per_m, roi_width_m, roi_height_m,
///                motion_scale, paper_literal_force, plain_mean, min_confidence,
///                min_valid_weight_fraction, axis_sign_x, axis_sign_y,
///                reference_modulus_Pa, contact_width_m, min_strain,
///                stiffness_time_constant_s, max_stiffness_rate_N_per_m_per_s,
///                max_force_step_N, stale_after_s, fade_s, max_damping_N_s_per_m
///   elasto:      window_length_m, window_overlap, strain_kernel_length_m,
///                min_correlation, pairing (consecutive|band|persistence),
///                band_min_strain, band_max_strain, history_frames,
///                score_every_frames, min_valid_fraction, interpolator
///                (parabolic|cosine), pool_half_lines, max_displacement_m,
///                max_guided_steps, coarse_pass_lines, persistence_weight,
///                persistence_min_mean_strain
///   operator:    palpation_start_s, teleoperation_button_s,
///                handler_segments [{start_s, end_s, translation_m, rotation_tu_rad}],
///                haptic_button_s, haptic_path {start_s, side_m, positions,
///                positions_per_s, repetitions, push_depth_m, push_ramp_s,
///                roi_start_depth_m}, resets_s [operator reset presses, s]
///   modulus:     see runtime/modulus_setup.hpp (the live modulus stage)
///   snapshots:   [times in s]
///   faults:      [{type, start_s, duration_s, magnitude}]

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "palpa/control/controller.hpp"
#include "palpa/control/stiffness_estimator.hpp"
#include "palpa/elasto/sequence.hpp"
#include "palpa/haptics/renderer.hpp"
#include "palpa/runtime/faults.hpp"
#include "palpa/runtime/handler_script.hpp"
#include "palpa/runtime/modulus_setup.hpp"
#include "palpa/runtime/realtime.hpp"
#include "palpa/runtime/supervisor.hpp"
#include "palpa/sim/scenario.hpp"
#include "palpa/sim/simulated_force_sensor.hpp"
#include "palpa/sim/simulated_haptic.hpp"
#include "palpa/sim/simulated_robot.hpp"

namespace palpa::runtime {

/// The probe-holding robot and where the phantom stands in its base frame.
struct RobotSetup {
  std::filesystem::path urdf; ///< resolved (absolute or relative to the working folder)
  std::string base_link = "base_link";
  std::string tip_link = "flange";
  std::vector<double> q_seed; ///< IK seed for the start pose (near the intended posture)
  geometry::Vector3 phantom_top_center_br_m = geometry::Vector3(0.50, 0.0, 0.10);
  double start_height_m = 0.005; ///< probe apex above the surface at the start
  double sensor_offset_m = 0.03; ///< flange → force sensor, along z_e
  double probe_length_m = 0.15;  ///< force sensor → probe apex, along z_s
  double actuator_time_constant_s = 0.01;
  double command_timeout_s = 0.01; ///< the robot stops when no command came for this long
  kinematics::DampedLeastSquaresParams dls{};
};

/// Start-up gravity/bias calibration: static poses tilted by ±tilt about the
/// probe's x and z axes and combined, each reached in move_s, held settle_s,
/// the sensor averaged over average_s (control/gravity_compensation.hpp).
struct CalibrationSetup {
  double tilt_rad = 0.35;
  double move_s = 0.4;
  double settle_s = 0.15;
  double average_s = 0.1;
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
};

struct OperatorTimeline {
  double palpation_start_s = 0.0;
  double teleoperation_button_s = 13.0;
  std::vector<HandlerSegment> handler_segments; ///< teleoperation motions (handler frame)
  double haptic_button_s = 52.0;
  double button_hold_s = 0.2;
  HapticPath haptic_path{};
  std::vector<double> resets_s; ///< operator reset presses (leave SafeStop, clear degraded states)
};

struct ElastoSetup {
  elasto::EstimatorParams estimator{};
  elasto::SequenceParams sequence{};
  int score_every_frames = 8; ///< SNRe/CNRe against the truth on every n-th frame
  /// An elastogram with fewer valid (well-correlated) points than this
  /// fraction of its map is not published to the haptic loop (corrupt RF).
  double min_valid_fraction = 0.5;
};

struct SessionConfig {
  std::filesystem::path source; ///< the scenario file
  sim::Scenario world;
  double duration_s = 190.0;
  double log_period_s = 0.01;
  std::uint64_t seed = 1; ///< sensor noise; rf.seed is the world's
  RobotSetup robot{};
  sim::ProbeLoad load{};
  double force_noise_N = 0.03;
  double torque_noise_Nm = 0.002;
  CalibrationSetup calibration{};
  control::ControllerParams controller{};
  double contact_threshold_N = 1.0; ///< "in contact" for the mode machine
  bool online_stiffness = false;
  control::StiffnessEstimatorParams stiffness_estimator{};
  SupervisorParams supervisor{};
  bool workspace_given = false; ///< supervisor.workspace_*_br in the file; else the scenario's phantom box
  RealtimeParams realtime{};    ///< control thread scheduling in paced runs (realtime.hpp)
  sim::SimulatedHapticParams hand{};
  haptics::RendererParams renderer{};
  haptics::StiffnessParams stiffness{};
  haptics::VirtualProbeParams virtual_probe{};
  ElastoSetup elasto{};
  ModulusSetup modulus{}; ///< the live Young's modulus stage and the renderer's law
  OperatorTimeline timeline{};
  std::vector<double> snapshot_times_s;
  std::vector<FaultSpec> faults;

  /// Handler stop times (segment ends) for the convergence metric.
  [[nodiscard]] std::vector<double> handler_stops_s() const;
  /// Cross-checks (timeline order, limits); throws io::ConfigError naming `source`.
  void validate() const;
};

/// Top-level keys of the session sections (the world reader allows them).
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

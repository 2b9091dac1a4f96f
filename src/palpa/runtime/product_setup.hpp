#pragma once
/// @file
/// The product's configuration: the YAML sections that say how palpa
/// controls, supervises, images and renders, whatever devices it runs on
/// (the simulated world of `palpa sim`, or real devices). Nothing here
/// describes the world (phantom, scanner physics, simulated arm, hand,
/// operator, faults: session_config.hpp's WorldSetup), so this header does
/// not include `sim`.
///
///   robot:       urdf, base_link, tip_link, q_seed, sensor_offset_m,
///                probe_length_m, dls_max_damping, dls_singular_threshold
///   calibration: tilt_rad, move_s, settle_s, average_s, gravity_m_per_s2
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
///                workspace_min_br, workspace_max_br (default: from the world),
///                still_linear_speed_m_per_s, still_angular_speed_rad_per_s,
///                idle_overruns_stop
///   realtime:    enabled, priority, lock_memory
///   haptics:     max_force_N, k_reference_N_per_m, k_min_N_per_m, k_max_N_per_m,
///                roi_width_m, roi_height_m, motion_scale, paper_literal_force,
///                plain_mean, min_confidence, min_valid_weight_fraction,
///                axis_sign_x, axis_sign_y, reference_modulus_Pa, contact_width_m,
///                min_strain, stiffness_time_constant_s,
///                max_stiffness_rate_N_per_m_per_s, max_force_step_N,
///                stale_after_s, fade_s, max_damping_N_s_per_m
///   elasto:      method (plain|robust), window_length_m, window_overlap,
///                strain_kernel_length_m, min_correlation, pairing
///                (consecutive|band|persistence), band_min_strain, band_max_strain,
///                history_frames, min_valid_fraction, interpolator
///                (parabolic|cosine), pool_half_lines, max_displacement_m,
///                max_guided_steps, coarse_pass_lines, persistence_weight,
///                persistence_min_mean_strain
///   modulus:     see modulus_setup.hpp (the live modulus stage, the renderer's law)
///   recorder:    log_period_s, queue_rows, idle_sleep_s, flush_period_s
///   console:     handler_timeout_s
///
/// Every key is optional and range-checked; an unknown key or a bad value
/// throws io::ConfigError naming the file, the key, the value and what is
/// allowed. Relative paths (robot.urdf) are resolved against the folder of
/// the file.

#include <filesystem>
#include <string>
#include <vector>

#include "palpa/control/controller.hpp"
#include "palpa/control/stiffness_estimator.hpp"
#include "palpa/elasto/sequence.hpp"
#include "palpa/haptics/renderer.hpp"
#include "palpa/io/yaml_section.hpp"
#include "palpa/kinematics/robot_kinematics.hpp"
#include "palpa/runtime/modulus_setup.hpp"
#include "palpa/runtime/realtime.hpp"
#include "palpa/runtime/recorder.hpp"
#include "palpa/runtime/supervisor.hpp"

namespace palpa::runtime {

/// The probe-holding robot's kinematics and the tool on its flange.
struct RobotSetup {
  std::filesystem::path urdf; ///< resolved (absolute or relative to the working folder)
  std::string base_link = "base_link";
  std::string tip_link = "flange";
  std::vector<double> q_seed;    ///< IK seed for the start pose (near the intended posture)
  double sensor_offset_m = 0.03; ///< flange → force sensor, along z_e
  double probe_length_m = 0.15;  ///< force sensor → probe apex, along z_s
  kinematics::DampedLeastSquaresParams dls{};

  /// The tool mounting, force sensor → probe contact frame: the apex
  /// `probe_length_m` along z_s, with y_cp = z_s (into the tissue),
  /// x_cp = x_s, z_cp = −y_s.
  [[nodiscard]] geometry::Matrix4 s_M_cp() const;
};

/// Start-up gravity/bias calibration: static poses tilted by ±tilt about the
/// probe's x and z axes and combined, each reached in move_s, held settle_s,
/// the sensor averaged over average_s (control/gravity_compensation.hpp).
struct CalibrationSetup {
  double tilt_rad = 0.35;
  double move_s = 0.4;
  double settle_s = 0.15;
  double average_s = 0.1;
  double gravity_m_per_s2 = 9.81; ///< local gravity
};

struct ElastoSetup {
  elasto::EstimatorParams estimator{};
  elasto::SequenceParams sequence{};
  /// An elastogram with fewer valid (well-correlated) points than this
  /// fraction of its map is not published to the haptic loop (corrupt RF).
  double min_valid_fraction = 0.5;
};

/// The web console's virtual handler (apps/palpa/console_observer.hpp).
struct ConsoleSetup {
  /// The haptic watchdog's timeout while the console's virtual handler is
  /// the haptic device (it replaces supervisor.haptic_timeout_s, which is for
  /// a real 1 kHz device): a browser on a loaded machine is not a 1 kHz
  /// device. README "The web console" says why this stays safe.
  double handler_timeout_s = 0.5;
  static constexpr double kMinHandlerTimeout_s = 0.02; ///< one handler period (50 Hz)
  static constexpr double kMaxHandlerTimeout_s = 1.0;
};

struct ProductSetup {
  RobotSetup robot{};
  CalibrationSetup calibration{};
  control::ControllerParams controller{};
  double contact_threshold_N = 1.0; ///< "in contact" for the mode machine
  bool online_stiffness = false;
  control::StiffnessEstimatorParams stiffness_estimator{};
  SupervisorParams supervisor{};
  bool workspace_given = false; ///< supervisor.workspace_*_br in the file; else the world provides one
  RealtimeParams realtime{};    ///< control thread scheduling in paced runs (realtime.hpp)
  haptics::RendererParams renderer{};
  haptics::StiffnessParams stiffness{};
  haptics::VirtualProbeParams virtual_probe{};
  ElastoSetup elasto{};
  ModulusSetup modulus{};     ///< the live Young's modulus stage and the renderer's law (modulus_setup.hpp)
  double log_period_s = 0.01; ///< telemetry row period (--log-every-tick: every tick)
  RecorderParams recorder{};
  ConsoleSetup console{};

  /// Cross-checks and the params structs' own checks; throws io::ConfigError naming `source`.
  void validate(const std::string& source) const;
};

/// Top-level keys of the product sections.
[[nodiscard]] const std::vector<std::string>& product_sections();

/// Reads the product sections of `top` into `p` (absent keys keep p's
/// values); relative paths against `base_dir`. Throws io::ConfigError.
/// Does not validate (the caller may complete the setup first).
void read_product_setup(const io::YamlSection& top, const std::filesystem::path& base_dir, ProductSetup& p);

} // namespace palpa::runtime

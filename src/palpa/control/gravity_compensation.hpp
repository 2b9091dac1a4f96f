#pragma once
/// @file
/// Gravity and bias compensation of a wrist force/torque sensor carrying the
/// probe and its holder (paper Section IV: ATI Gamma between the flange and
/// the probe; the probe's weight changes with orientation during
/// teleoperation).
///
/// Model, in the sensor frame s, with b_R_s the sensor orientation in the
/// robot base and g_b = (0, 0, −g) gravity in the base:
///   f_meas = f_contact + m s_R_b g_b + f_0
///   τ_meas = τ_contact + c × (m s_R_b g_b) + τ_0
/// with m the carried mass, c its centre of mass in s, and (f_0, τ_0) the
/// sensor bias. Without contact, the model is linear in (m, f_0) for the
/// forces and, given the gravity force f_g = m s_R_b g_b, linear in
/// (c, τ_0) for the torques (c × f_g = −[f_g]× c). `calibrate` solves the two
/// least-squares problems in turn (SVD, rank-checked) from static poses;
/// `compensate` subtracts gravity and bias and is real-time safe.

#include <string>
#include <vector>

#include "palpa/geometry/se3.hpp"

namespace palpa::control {

struct GravityCalibration {
  double mass_kg = 0.0;
  geometry::Vector3 com_s_m = geometry::Vector3::Zero(); ///< c, in the sensor frame
  geometry::Vector3 force_bias_N = geometry::Vector3::Zero();
  geometry::Vector3 torque_bias_Nm = geometry::Vector3::Zero();
  double gravity_m_per_s2 = 9.81;
  double force_residual_rms_N = 0.0; ///< fit quality (calibrate's output)
  double torque_residual_rms_Nm = 0.0;
  int samples = 0;
};

/// One static pose: the sensor orientation in the base and the wrench read.
struct StaticSample {
  geometry::Matrix3 b_R_s =
      geometry::Matrix3::Identity(); ///< or the mean over the averaging window (linear model)
  geometry::Vector6 wrench_s = geometry::Vector6::Zero(); ///< (f, τ) in s, N and N·m
};

/// Least-squares calibration from static, contact-free samples. Throws
/// std::invalid_argument when there are fewer than 3 samples, a non-finite
/// value, or orientations that do not determine the unknowns (the gravity
/// direction in s must span at least two directions for c, and vary for m).
[[nodiscard]] GravityCalibration calibrate(const std::vector<StaticSample>& samples,
                                           double gravity_m_per_s2 = 9.81);

/// The gravity wrench the calibration predicts in s for orientation b_R_s.
[[nodiscard]] geometry::Vector6 gravity_wrench(const GravityCalibration& c,
                                               const geometry::Matrix3& b_R_s) noexcept;

/// Contact wrench: measured minus gravity and bias. Real-time safe.
[[nodiscard]] geometry::Vector6 compensate(const GravityCalibration& c, const geometry::Matrix3& b_R_s,
                                           const geometry::Vector6& wrench_s) noexcept;

/// The force feature s_f of Eq. (2) from a raw sensor wrench: compensated,
/// moved to the probe frame (s_M_cp: sensor → probe), and read along y_cp
/// with the sign of compression (the tissue pushes the probe along −y_cp).
/// Real-time safe.
[[nodiscard]] double compression_force_N(const GravityCalibration& c, const geometry::Matrix3& b_R_s,
                                         const geometry::Vector6& wrench_s,
                                         const geometry::Matrix4& s_M_cp) noexcept;

} // namespace palpa::control

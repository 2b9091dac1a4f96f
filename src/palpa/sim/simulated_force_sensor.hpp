#pragma once
/// @file
/// Simulated wrist force/torque sensor (ATI Gamma-like, hw::ForceSensor
/// backend) between the flange and the probe.
///
/// Each sample, in the sensor frame s:
///   w_s = X (0, −F, 0 | at cp) + w_gravity(b_R_s) + bias + noise,
/// where F ≥ 0 is the world's contact force pushing back along −y_cp, moved
/// to the sensor origin (f_s = s_R_cp f_cp, τ_s = s_t_cp × f_s), the gravity
/// wrench is that of the probe and holder (mass, centre of mass: the same
/// model the controller calibrates, control/gravity_compensation.hpp), the
/// bias is constant, and the noise is white Gaussian (seeded). Samples are
/// produced by sample() at the sensor rate; read() returns the latest with
/// its timestamp, stale when older than `stale_after_s`. The gravity wrench
/// is computed here from the physics (f_g = m s_R_b g_b, τ_g = c × f_g), not
/// with the controller's model, so that a mistake in one is caught by the
/// other (the simulator is the truth the calibration is tested against).
///
/// sample() and read() are real-time safe (std::mt19937 and
/// std::normal_distribution do not allocate).

#include <random>

#include "palpa/geometry/se3.hpp"
#include "palpa/hw/interfaces.hpp"

namespace palpa::sim {

/// What the sensor carries, and its bias: the simulated truth.
struct ProbeLoad {
  double mass_kg = 0.0;
  geometry::Vector3 com_s_m = geometry::Vector3::Zero();
  geometry::Vector3 force_bias_N = geometry::Vector3::Zero();
  geometry::Vector3 torque_bias_Nm = geometry::Vector3::Zero();
  double gravity_m_per_s2 = 9.81;
};

/// Injected sensor faults (runtime/faults.hpp), set by the world each tick.
struct ForceSensorFault {
  bool dropout = false;  ///< no new sample: the last one ages
  bool nan = false;      ///< every reading NaN
  double offset_N = 0.0; ///< added to the contact force the sensor reads (spike > 0, drift < 0)
};

struct SimulatedForceSensorParams {
  geometry::Matrix4 s_M_cp = geometry::Matrix4::Identity();
  ProbeLoad load{};
  double force_noise_N = 0.03; ///< σ per axis
  double torque_noise_Nm = 0.002;
  double stale_after_s = 0.005;
  unsigned seed = 1;

  void validate() const;
};

class SimulatedForceSensor final : public hw::ForceSensor {
public:
  explicit SimulatedForceSensor(const SimulatedForceSensorParams& p);

  void configure() override { p_.validate(); }
  void activate() override { active_ = true; }
  void deactivate() override { active_ = false; }

  /// Takes one sample at time t_s for a contact force `contact_N` (≥ 0,
  /// pushing back along −y_cp) with the sensor oriented b_R_s.
  void sample(double t_s, double contact_N, const geometry::Matrix3& b_R_s) noexcept;

  [[nodiscard]] hw::Status read(double now_s, hw::Wrench& out) noexcept override;
  /// Faults applied to the following samples. Real-time safe.
  void inject(const ForceSensorFault& f) noexcept { fault_ = f; }

  /// The wrench without noise for a contact force and orientation (for tests
  /// and for the truth columns of the telemetry).
  [[nodiscard]] geometry::Vector6 ideal_wrench(double contact_N,
                                               const geometry::Matrix3& b_R_s) const noexcept;

private:
  SimulatedForceSensorParams p_;
  std::mt19937 rng_;
  std::normal_distribution<double> unit_{0.0, 1.0};
  hw::Wrench latest_{};
  ForceSensorFault fault_{};
  bool have_ = false;
  bool active_ = false;
};

} // namespace palpa::sim

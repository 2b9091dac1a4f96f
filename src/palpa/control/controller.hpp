#pragma once
/// @file
/// The paper's complete probe velocity controller: the palpation force task
/// (Eq. 1-2) at top priority, the teleoperation task (Eq. 3-9) projected into
/// its null space (Eq. 10-11). One object per robot; `step()` is real-time
/// safe (noexcept, no allocation), everything else is called on mode changes.
///
/// Lifecycle:
///  - `engage_palpation(t, f)` starts the desired-force profile from the
///    force measured at time t (palpation.hpp);
///  - `hold_force(t)` (degraded: the haptic device fell silent) ramps the set
///    point from its current value to F0 and holds it there, no oscillation,
///    until the next `engage_palpation`;
///  - `start_teleoperation(b_M_h, br_M_cp)` records b_M_h0 and br_M_cp0
///    (Eq. 3-4); `stop_teleoperation()` sets ṽ_te = 0 (haptic mode);
///  - `step(input)` returns v_p, the twist to apply to F_cp, in F_cp.
/// Non-finite inputs give `ControlStatus::invalid_input` and a zero twist:
/// a NaN is a fault, never a number.

#include <cstdint>

#include "palpa/control/fusion.hpp"
#include "palpa/control/palpation.hpp"
#include "palpa/control/teleoperation.hpp"

namespace palpa::control {

struct ControllerParams {
  PalpationParams palpation{};
  TeleoperationParams teleoperation{};
  double pinv_relative_tolerance = kPinvRelativeTolerance;

  /// Throws std::invalid_argument naming the first out-of-range field.
  void validate() const;
};

struct ControllerInput {
  double t_s = 0.0;
  double f_meas_N = 0.0; ///< s_f: force along y_cp, positive in compression
  geometry::Matrix4 br_M_cp = geometry::Matrix4::Identity();
  geometry::Matrix4 b_M_h = geometry::Matrix4::Identity();
};

enum class ControlStatus : std::uint8_t {
  ok,
  not_engaged,   ///< palpation not engaged yet: zero twist
  invalid_input, ///< a non-finite input: zero twist
};

struct ControllerOutput {
  ControlStatus status = ControlStatus::not_engaged;
  ForceSetpoint desired{};                                  ///< s_f* and ṡ_f*
  double e_f_N = 0.0;                                       ///< s_f − s_f*
  geometry::Vector6 v_f = geometry::Vector6::Zero();        ///< Eq. (2)
  geometry::Vector6 v_te = geometry::Vector6::Zero();       ///< Eq. (7), before projection
  geometry::Vector6 v_te_tilde = geometry::Vector6::Zero(); ///< Eq. (10)
  geometry::Vector6 v_p = geometry::Vector6::Zero();        ///< Eq. (11)
  geometry::Vector6 e_te = geometry::Vector6::Zero();       ///< Eq. (6); zero when teleop is off
  geometry::Matrix4 h0_M_h = geometry::Matrix4::Identity(); ///< Eq. (3)
  int fusion_rank = 0;
  bool teleoperation_active = false;
};

class FusedController final {
public:
  /// Validates the parameters (throws std::invalid_argument).
  explicit FusedController(const ControllerParams& params);

  void engage_palpation(double t_s, double f_meas_N) noexcept;
  void hold_force(double t_s) noexcept;
  void start_teleoperation(const geometry::Matrix4& b_M_h, const geometry::Matrix4& br_M_cp) noexcept;
  void stop_teleoperation() noexcept;
  void disengage() noexcept;
  /// Replaces K of Eq. (2) (ForceTask::set_contact_stiffness). Real-time safe.
  bool set_contact_stiffness(double K_N_per_m) noexcept { return force_.set_contact_stiffness(K_N_per_m); }

  [[nodiscard]] bool engaged() const noexcept { return engaged_; }
  [[nodiscard]] bool teleoperation_active() const noexcept { return teleop_; }
  [[nodiscard]] bool holding() const noexcept { return holding_; }

  /// One control tick. Real-time safe.
  [[nodiscard]] const ControllerOutput& step(const ControllerInput& in) noexcept;

  [[nodiscard]] const ForceTask& force_task() const noexcept { return force_; }
  [[nodiscard]] const ControllerParams& params() const noexcept { return params_; }
  [[nodiscard]] const ControllerOutput& last() const noexcept { return out_; }

private:
  ControllerParams params_;
  ForceTask force_;
  bool engaged_ = false;
  bool teleop_ = false;
  bool holding_ = false;
  double t_engage_s_ = 0.0;
  double f_engage_N_ = 0.0;
  TeleoperationPoses poses_{};
  ControllerOutput out_{};
};

} // namespace palpa::control

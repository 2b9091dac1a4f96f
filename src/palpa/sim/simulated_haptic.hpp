#pragma once
/// @file
/// Simulated haptic device (Virtuose 6D-like, hw::HapticDevice backend) held
/// by a simulated hand.
///
/// The operator is a script: a target handler pose b_M_target(t) and two
/// button levels. The hand is an impedance on the handler's translation,
/// m ẍ = K_h (x_target − x) − B_h ẋ + F_dev z_h, integrated semi-implicitly
/// (velocity first) at the simulation step, so that the force the device
/// renders along the handler's z axis really pushes the handler back; the
/// orientation follows the target (the device renders no torque here).
/// The device saturates |F| at `max_force_N` (Virtuose 6D continuous force
/// ≈ 8.5 N) and rejects non-finite commands (force set to 0).
///
/// The device delivers its samples over a link that faults can break
/// (inject(): no new sample, or samples M s late, stamped when they were
/// taken); read() returns the newest delivered sample, stale once it is older
/// than `stale_after_s`.
///
/// read(), write_force(), inject() and advance() are real-time safe; the
/// script is called from advance() and must be too.

#include "palpa/geometry/se3.hpp"
#include "palpa/hw/interfaces.hpp"
#include "palpa/sim/delay_line.hpp"

namespace palpa::sim {

/// What the simulated operator wants at time t. Real-time safe.
class OperatorScript {
public:
  OperatorScript() = default;
  OperatorScript(const OperatorScript&) = delete;
  OperatorScript& operator=(const OperatorScript&) = delete;
  OperatorScript(OperatorScript&&) = delete;
  OperatorScript& operator=(OperatorScript&&) = delete;
  virtual ~OperatorScript() = default;
  [[nodiscard]] virtual geometry::Matrix4 b_M_target(double t_s) const noexcept = 0;
  [[nodiscard]] virtual bool button(int index, double t_s) const noexcept = 0;
};

struct SimulatedHapticParams {
  double hand_mass_kg = 0.6; ///< hand + handler effective mass
  double hand_stiffness_N_per_m = 300.0;
  double hand_damping_N_s_per_m = 19.0; ///< ζ ≈ 0.7 with the defaults
  double max_force_N = 8.5;
  double stale_after_s = 0.1;
  std::size_t link_history = 2048; ///< samples kept for a delayed link (1 s at 2 kHz)

  void validate() const;
};

/// Injected link faults (runtime/faults.hpp), set by the world each tick.
struct HapticLinkFault {
  bool dropout = false;
  double delay_s = 0.0;
};

class SimulatedHaptic final : public hw::HapticDevice {
public:
  SimulatedHaptic(const SimulatedHapticParams& p, const OperatorScript& script);

  void configure() override;
  void activate() override { active_ = true; }
  void deactivate() override;

  [[nodiscard]] hw::Status read(double now_s, hw::HapticState& out) noexcept override;
  [[nodiscard]] hw::Status write_force(double now_s, double fz_N) noexcept override;

  /// Advances hand and handler by dt_s.
  void advance(double dt_s) noexcept;
  void inject(const HapticLinkFault& f) noexcept { fault_ = f; }

  [[nodiscard]] double applied_force_N() const noexcept { return f_; }

private:
  void deliver() noexcept;

  SimulatedHapticParams p_;
  const OperatorScript& script_;
  geometry::Matrix4 b_M_h_ = geometry::Matrix4::Identity();
  geometry::Vector3 velocity_ = geometry::Vector3::Zero();
  double f_ = 0.0;
  double t_s_ = 0.0;
  HapticLinkFault fault_{};
  DelayLine<hw::HapticState> link_;
  hw::HapticState delivered_{};
  bool active_ = false;
  bool configured_ = false;
};

} // namespace palpa::sim

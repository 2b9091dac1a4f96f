#include "palpa/sim/simulated_haptic.hpp"
#include "palpa/util/require.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace palpa::sim {

void SimulatedHapticParams::validate() const {
  const ParamCheck require("haptic_device");
  const auto positive = [&](const char* key, double v) {
    require(std::isfinite(v) && v > 0.0, key, v, "> 0");
  };
  positive("hand_mass_kg", hand_mass_kg);
  positive("hand_stiffness_N_per_m", hand_stiffness_N_per_m);
  positive("hand_damping_N_s_per_m", hand_damping_N_s_per_m);
  positive("max_force_N", max_force_N);
  positive("stale_after_s", stale_after_s);
  if (link_history < 2) {
    throw std::invalid_argument("haptic.link_history = " + std::to_string(link_history) + ": expected >= 2");
  }
}

SimulatedHaptic::SimulatedHaptic(const SimulatedHapticParams& p, const OperatorScript& script)
    : p_(p), script_(script) {}

void SimulatedHaptic::configure() {
  p_.validate();
  b_M_h_ = script_.b_M_target(0.0);
  velocity_.setZero();
  f_ = 0.0;
  t_s_ = 0.0;
  link_ = DelayLine<hw::HapticState>(p_.link_history);
  deliver();
  configured_ = true;
}

void SimulatedHaptic::deactivate() {
  active_ = false;
  f_ = 0.0;
}

hw::Status SimulatedHaptic::read(double now_s, hw::HapticState& out) noexcept {
  if (!configured_) {
    return hw::Status::fault;
  }
  out = delivered_;
  return now_s - out.t_s > p_.stale_after_s ? hw::Status::stale : hw::Status::ok;
}

hw::Status SimulatedHaptic::write_force(double now_s, double fz_N) noexcept {
  (void)now_s;
  if (!configured_ || !active_) {
    f_ = 0.0;
    return hw::Status::fault;
  }
  if (!std::isfinite(fz_N)) {
    f_ = 0.0;
    return hw::Status::invalid;
  }
  f_ = std::clamp(fz_N, -p_.max_force_N, p_.max_force_N);
  return hw::Status::ok;
}

void SimulatedHaptic::advance(double dt_s) noexcept {
  if (!configured_) {
    return;
  }
  t_s_ += dt_s;
  const geometry::Matrix4 target = script_.b_M_target(t_s_);
  const geometry::Vector3 x = geometry::translation(b_M_h_);
  const geometry::Vector3 z_h = geometry::rotation(b_M_h_).col(2);
  // m ẍ = K_h (x_target − x) − B_h ẋ + F_dev z_h
  const geometry::Vector3 force = p_.hand_stiffness_N_per_m * (geometry::translation(target) - x) -
                                  p_.hand_damping_N_s_per_m * velocity_ + f_ * z_h;
  velocity_ += (dt_s / p_.hand_mass_kg) * force; // semi-implicit Euler: velocity first
  b_M_h_ = geometry::make_pose(geometry::rotation(target), x + dt_s * velocity_);
  deliver();
}

void SimulatedHaptic::deliver() noexcept {
  hw::HapticState now;
  now.t_s = t_s_;
  now.b_M_h = b_M_h_;
  now.button[0] = script_.button(0, t_s_);
  now.button[1] = script_.button(1, t_s_);
  link_.push(t_s_, now);
  if (fault_.dropout) {
    return; // the link delivers nothing: delivered_ ages
  }
  if (fault_.delay_s > 0.0) {
    if (const hw::HapticState* late = link_.at_or_before(t_s_ - fault_.delay_s)) {
      delivered_ = *late;
    }
    return;
  }
  delivered_ = now;
}

} // namespace palpa::sim

#include "palpa/sim/simulated_force_sensor.hpp"
#include "palpa/util/require.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace palpa::sim {

void SimulatedForceSensorParams::validate() const {
  const ParamCheck require("force_sensor");
  const auto nonneg = [&](const char* key, double v) {
    require(std::isfinite(v) && v >= 0.0, key, v, ">= 0");
  };
  nonneg("force_noise_N", force_noise_N);
  nonneg("torque_noise_Nm", torque_noise_Nm);
  nonneg("mass_kg", load.mass_kg);
  if (!(std::isfinite(stale_after_s) && stale_after_s > 0.0)) {
    throw std::invalid_argument("force_sensor.stale_after_s = " + std::to_string(stale_after_s) +
                                ": expected > 0");
  }
  if (!s_M_cp.allFinite()) {
    throw std::invalid_argument("force_sensor.s_M_cp: expected a finite homogeneous matrix");
  }
}

SimulatedForceSensor::SimulatedForceSensor(const SimulatedForceSensorParams& p) : p_(p), rng_(p.seed) {}

geometry::Vector6 SimulatedForceSensor::ideal_wrench(double contact_N,
                                                     const geometry::Matrix3& b_R_s) const noexcept {
  const geometry::Vector3 f_cp(0.0, -contact_N, 0.0); // the tissue pushes the probe back along −y_cp
  geometry::Vector6 w;
  w.head<3>() = geometry::rotation(p_.s_M_cp) * f_cp;
  w.tail<3>() = geometry::translation(p_.s_M_cp).cross(w.head<3>());
  // Gravity of the probe and holder: f_g = m s_R_b g_b, τ_g = c × f_g.
  const geometry::Vector3 f_g =
      p_.load.mass_kg * (b_R_s.transpose() * geometry::Vector3(0.0, 0.0, -p_.load.gravity_m_per_s2));
  w.head<3>() += f_g;
  w.tail<3>() += p_.load.com_s_m.cross(f_g);
  w.head<3>() += p_.load.force_bias_N;
  w.tail<3>() += p_.load.torque_bias_Nm;
  return w;
}

void SimulatedForceSensor::sample(double t_s, double contact_N, const geometry::Matrix3& b_R_s) noexcept {
  if (fault_.dropout) {
    return;
  }
  latest_.t_s = t_s;
  latest_.w = ideal_wrench(contact_N + fault_.offset_N, b_R_s);
  for (int i = 0; i < 3; ++i) {
    latest_.w(i) += p_.force_noise_N * unit_(rng_);
    latest_.w(3 + i) += p_.torque_noise_Nm * unit_(rng_);
  }
  if (fault_.nan) {
    latest_.w.setConstant(std::numeric_limits<double>::quiet_NaN());
  }
  have_ = true;
}

hw::Status SimulatedForceSensor::read(double now_s, hw::Wrench& out) noexcept {
  if (!active_ || !have_) {
    return hw::Status::no_data;
  }
  out = latest_;
  if (!out.w.allFinite()) {
    return hw::Status::invalid;
  }
  return now_s - latest_.t_s > p_.stale_after_s ? hw::Status::stale : hw::Status::ok;
}

} // namespace palpa::sim

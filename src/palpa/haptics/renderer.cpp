#include "palpa/haptics/renderer.hpp"
#include "palpa/util/require.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace palpa::haptics {
namespace {
// |ż| below which the passivity controller cannot dissipate (α would blow up).
constexpr double kMinVelocityForDamping_m_per_s = 1e-6;

double step_toward(double x, double target, double max_step) noexcept {
  return x + std::clamp(target - x, -max_step, max_step);
}
} // namespace

const char* to_string(HapticStatus s) noexcept {
  switch (s) {
  case HapticStatus::ok: return "ok";
  case HapticStatus::stale_elastogram: return "stale_elastogram";
  case HapticStatus::no_valid_strain: return "no_valid_strain";
  case HapticStatus::invalid_input: return "invalid_input";
  }
  return "unknown";
}

void RendererParams::validate() const {
  const ParamCheck require("haptics.renderer");
  require(std::isfinite(rate_hz) && rate_hz > 0.0, "rate_hz", rate_hz, "a rate > 0 Hz");
  require(std::isfinite(stiffness_time_constant_s) && stiffness_time_constant_s >= 0.0,
          "stiffness_time_constant_s", stiffness_time_constant_s, "a time >= 0 s");
  require(std::isfinite(max_stiffness_rate_N_per_m_per_s) && max_stiffness_rate_N_per_m_per_s > 0.0,
          "max_stiffness_rate_N_per_m_per_s", max_stiffness_rate_N_per_m_per_s, "a rate > 0");
  require(std::isfinite(max_force_step_N) && max_force_step_N > 0.0, "max_force_step_N", max_force_step_N,
          "a force > 0 N");
  require(std::isfinite(max_force_N) && max_force_N > 0.0, "max_force_N", max_force_N, "a force > 0 N");
  require(std::isfinite(stale_after_s) && stale_after_s > 0.0, "stale_after_s", stale_after_s,
          "a time > 0 s");
  require(std::isfinite(fade_s) && fade_s > 0.0, "fade_s", fade_s, "a time > 0 s");
  require(std::isfinite(max_damping_N_s_per_m) && max_damping_N_s_per_m >= 0.0, "max_damping_N_s_per_m",
          max_damping_N_s_per_m, "a damping >= 0 N·s/m");
}

namespace {
const RendererParams& validated(const RendererParams& p, const StiffnessParams& s) {
  p.validate();
  s.validate();
  return p;
}
} // namespace

HapticRenderer::HapticRenderer(const RendererParams& rp, const StiffnessParams& sp,
                               const VirtualProbeParams& vp, const GridGeometry& grid,
                               double reference_depth_m)
    : rp_(validated(rp, sp)), sp_(sp), probe_(vp, grid, reference_depth_m), dt_(1.0 / rp.rate_hz) {}

void HapticRenderer::start(double u0, double v0) noexcept {
  probe_.start(u0, v0);
  have_k_ = false;
  k_filtered_ = 0.0;
  z_prev_ = 0.0;
  f_prev_ = 0.0;
  out_ = HapticOutput{};
  out_.roi_u = probe_.u_c();
  out_.roi_v = probe_.v_c();
}

const HapticOutput& HapticRenderer::tick(const HapticInput& in, const Elastogram* latest) noexcept {
  HapticOutput& o = out_;
  o.damping_N_s_per_m = 0.0;
  double usable = 0.0;   // fade target
  double f_spring = 0.0; // before fade, passivity and limits

  if (!(std::isfinite(in.t_s) && std::isfinite(in.h_x_m) && std::isfinite(in.h_y_m) &&
        std::isfinite(in.h_z_m))) {
    // 1. A fault: fade out from the last force; keep z_prev and the energy as they are.
    o.status = HapticStatus::invalid_input;
    o.fade = step_toward(o.fade, 0.0, dt_ / rp_.fade_s);
    const double f = step_toward(f_prev_, 0.0, rp_.max_force_step_N);
    o.fz_N = std::isfinite(f) ? f : 0.0;
    f_prev_ = o.fz_N;
    return o;
  }

  // 2. ROI (Eq. 18) and the target stiffness.
  probe_.move(in.h_x_m, in.h_y_m);
  o.roi_u = probe_.u_c();
  o.roi_v = probe_.v_c();
  const double area_m2 = std::numbers::pi * probe_.sigma_x_m() * probe_.sigma_y_m(); // A = π σx σy
  const bool fresh =
      latest != nullptr && latest->strain != nullptr && in.t_s - latest->timestamp_s <= rp_.stale_after_s;
  o.status = HapticStatus::stale_elastogram;
  double literal_force = 0.0;
  bool strain_ok = false;
  if (fresh) {
    const RoiStrain roi = probe_.strain(*latest->strain, latest->confidence);
    const StiffnessEstimate k = roi.valid
                                    ? stiffness_from_strain(sp_, area_m2, roi.mean, latest->reference_strain)
                                    : StiffnessEstimate{};
    strain_ok = k.valid;
    o.status = HapticStatus::no_valid_strain;
    if (k.valid) {
      o.roi_strain = roi.mean;
      o.k_strain_N_per_m = k.k_render_N_per_m;
      literal_force = eq14_17_force(area_m2, sp_.reference_modulus_Pa, sp_.contact_width_m, roi.mean);
    }
  }
  const bool modulus_fresh = latest != nullptr && latest->modulus != nullptr &&
                             in.t_s - latest->modulus_timestamp_s <= sp_.modulus_stale_after_s;
  bool modulus_ok = false;
  if (modulus_fresh) {
    // E_roi: the modulus map weighted like the strain (Eq. 12-13 mask).
    const RoiStrain roi = probe_.strain(*latest->modulus, nullptr);
    const StiffnessEstimate k =
        roi.valid ? stiffness_from_modulus(sp_, area_m2, roi.mean) : StiffnessEstimate{};
    modulus_ok = k.valid;
    if (k.valid) {
      o.roi_modulus_Pa = roi.mean;
      o.k_modulus_N_per_m = k.k_render_N_per_m;
    }
  }
  if (sp_.law == RenderLaw::modulus) {
    o.status = modulus_ok      ? HapticStatus::ok
               : modulus_fresh ? HapticStatus::no_valid_strain
                               : HapticStatus::stale_elastogram;
    usable = modulus_ok ? 1.0 : 0.0;
    o.k_target_N_per_m = modulus_ok ? o.k_modulus_N_per_m : o.k_target_N_per_m;
  } else if (strain_ok) {
    o.status = HapticStatus::ok;
    usable = 1.0;
    o.k_target_N_per_m = o.k_strain_N_per_m;
  }

  // 3. Rendered stiffness: low-pass, then rate limit (holds while unusable).
  if (usable > 0.0) {
    if (!have_k_) {
      k_filtered_ = o.k_target_N_per_m; // first estimate of the session: the fade-in ramps F
      o.k_rendered_N_per_m = o.k_target_N_per_m;
      have_k_ = true;
    }
    const double a = dt_ / (rp_.stiffness_time_constant_s + dt_);
    k_filtered_ += a * (o.k_target_N_per_m - k_filtered_);
    o.k_rendered_N_per_m =
        step_toward(o.k_rendered_N_per_m, k_filtered_, rp_.max_stiffness_rate_N_per_m_per_s * dt_);
  }

  // 4. Fade gain.
  o.fade = step_toward(o.fade, usable, dt_ / rp_.fade_s);

  // Spring along z: F_z = −k_r Δz for a push Δz < 0, zero otherwise. The
  // literal option renders the magnitude of Eq. (14)-(16)'s reaction, A E ε̄,
  // against the push (it does not depend on the push depth).
  const double push_m = std::min(0.0, in.h_z_m);
  if (rp_.paper_literal_force) {
    f_spring = push_m < 0.0 ? -literal_force : 0.0;
  } else {
    f_spring = -o.k_rendered_N_per_m * push_m;
  }
  double f = o.fade * f_spring;

  // 5. Passivity observer and controller.
  const double dz = in.h_z_m - z_prev_;
  o.energy_J += -f_prev_ * dz; // energy into the environment over the last period
  const double zdot = dz / dt_;
  if (o.energy_J < 0.0 && std::abs(zdot) > kMinVelocityForDamping_m_per_s) {
    o.damping_N_s_per_m = std::min(rp_.max_damping_N_s_per_m, -o.energy_J / (zdot * zdot * dt_));
    f += -o.damping_N_s_per_m * zdot; // F_pc = −α ż
  }

  // 6. Step limit, saturation, finite guard.
  f = step_toward(f_prev_, f, rp_.max_force_step_N);
  f = std::clamp(f, -rp_.max_force_N, rp_.max_force_N);
  if (!std::isfinite(f)) {
    f = 0.0;
  }
  o.fz_N = f;
  f_prev_ = f;
  z_prev_ = in.h_z_m;
  return o;
}

} // namespace palpa::haptics

#include "palpa/haptics/stiffness.hpp"
#include "palpa/util/require.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace palpa::haptics {

void StiffnessParams::validate() const {
  const ParamCheck require("haptics.stiffness");
  require(std::isfinite(reference_modulus_Pa) && reference_modulus_Pa > 0.0, "reference_modulus_Pa",
          reference_modulus_Pa, "a modulus > 0 Pa");
  require(std::isfinite(contact_width_m) && contact_width_m > 0.0, "contact_width_m", contact_width_m,
          "a width > 0 m");
  require(std::isfinite(k_min_N_per_m) && k_min_N_per_m >= 0.0, "k_min_N_per_m", k_min_N_per_m,
          "a stiffness >= 0 N/m");
  require(std::isfinite(k_max_N_per_m) && k_max_N_per_m > k_min_N_per_m, "k_max_N_per_m", k_max_N_per_m,
          "a stiffness > k_min_N_per_m");
  require(std::isfinite(k_reference_N_per_m) && k_reference_N_per_m >= k_min_N_per_m &&
              k_reference_N_per_m <= k_max_N_per_m,
          "k_reference_N_per_m", k_reference_N_per_m, "a stiffness in [k_min_N_per_m, k_max_N_per_m]");
  require(std::isfinite(min_strain) && min_strain >= 0.0, "min_strain", min_strain, "a strain >= 0");
  require(law == RenderLaw::strain_ratio || law == RenderLaw::modulus, "law", static_cast<double>(law),
          "strain_ratio (0) or modulus (1)");
  require(std::isfinite(k_per_kPa) && k_per_kPa > 0.0, "k_per_kPa", k_per_kPa, "a gain > 0 N/m per kPa");
  require(std::isfinite(modulus_stale_after_s) && modulus_stale_after_s > 0.0, "modulus_stale_after_s",
          modulus_stale_after_s, "a time > 0 s");
}

const char* to_string(RenderLaw l) noexcept {
  switch (l) {
  case RenderLaw::strain_ratio: return "strain_ratio";
  case RenderLaw::modulus: return "modulus";
  }
  return "unknown";
}

double eq17_stiffness(double area_m2, double modulus_Pa, double length_m) noexcept {
  return area_m2 * modulus_Pa / length_m; // Eq. (17): k = A E / L
}

double eq14_17_force(double area_m2, double modulus_Pa, double length_m, double strain) noexcept {
  const double k = eq17_stiffness(area_m2, modulus_Pa, length_m);
  const double dx = strain * length_m; // Eq. (16): Δx = ε L
  return -k * dx;                      // Eq. (16): F = −k Δx (= −A σ, Eq. 14-15)
}

StiffnessEstimate stiffness_from_strain(const StiffnessParams& p, double area_m2, double roi_strain,
                                        double reference_strain) noexcept {
  StiffnessEstimate s;
  // Palpation unloads half of the time: then both strains are negative
  // (extension) and their ratio is the same modulus ratio. Strains of
  // opposite signs (a turning point, noise) or too small give no estimate.
  const bool same_sign = (roi_strain > 0.0) == (reference_strain > 0.0);
  if (!(std::isfinite(roi_strain) && std::isfinite(reference_strain) && std::isfinite(area_m2) && same_sign &&
        std::abs(roi_strain) > p.min_strain && std::abs(reference_strain) > p.min_strain && area_m2 > 0.0)) {
    return s;
  }
  s.modulus_Pa = p.reference_modulus_Pa * reference_strain / roi_strain; // E_roi = E_ref ε_ref / ε̄_roi
  s.k_physical_N_per_m = eq17_stiffness(area_m2, s.modulus_Pa, p.contact_width_m);
  const double gain =
      p.k_reference_N_per_m / eq17_stiffness(area_m2, p.reference_modulus_Pa, p.contact_width_m);
  s.k_render_N_per_m = std::clamp(gain * s.k_physical_N_per_m, p.k_min_N_per_m, p.k_max_N_per_m);
  s.valid = true;
  return s;
}

} // namespace palpa::haptics

namespace palpa::haptics {

StiffnessEstimate stiffness_from_modulus(const StiffnessParams& p, double area_m2,
                                         double modulus_Pa) noexcept {
  StiffnessEstimate s;
  if (!(std::isfinite(modulus_Pa) && modulus_Pa > 0.0 && std::isfinite(area_m2) && area_m2 > 0.0)) {
    return s;
  }
  s.modulus_Pa = modulus_Pa;
  s.k_physical_N_per_m = eq17_stiffness(area_m2, modulus_Pa, p.contact_width_m); // Eq. (17) with E_roi
  s.k_render_N_per_m = std::clamp(p.k_per_kPa * 1e-3 * modulus_Pa, p.k_min_N_per_m, p.k_max_N_per_m);
  s.valid = true;
  return s;
}

} // namespace palpa::haptics

#pragma once
/// @file
/// From ROI strain to rendered stiffness (paper Section III-B.1, with the
/// decision of DESIGN.md "Decisions on the paper's ambiguities").
///
/// The paper's Eq. (14)-(17): F = −Aσ (14), σ = Eε (15), F = −kΔx with
/// Δx = εL (16), hence k = AE/L (17), with A = π σx σy (the mask's ellipse,
/// in m²), E = 3 kPa and L the width d of the probe's contact. Read literally
/// in SI units, k is a few N/m and F = −AEε is sub-millinewton, growing with
/// strain, i.e. with softness. `eq14_17_force` keeps that form for
/// comparison.
///
/// palpa instead estimates the local modulus by the strain ratio against a
/// reference region, E_roi = E_ref ε_ref / ε̄_roi (quasi-static elastography
/// under a uniform stress assumption), puts it in Eq. (17),
/// k_phys = A E_roi / L, and maps it into the device's renderable range by
/// the gain G = k_reference / (A E_ref / L): the rendered stiffness of
/// tissue as stiff as the reference is `k_reference_N_per_m`, and stiffer
/// tissue renders proportionally stiffer, k_r = clamp(G k_phys, k_min, k_max)
/// = clamp(k_reference ε_ref / ε̄_roi, k_min, k_max).
///
/// With a quantitative modulus map (mechanics/modulus.hpp, issue 15) the
/// law can take E_roi in kPa instead (`RenderLaw::modulus`): Eq. (17) with
/// the measured modulus, k_phys = A E_roi / L, mapped linearly into the
/// device's range, k_r = clamp(G_E · E_roi[kPa], k_min, k_max). The gain
/// G_E (`k_per_kPa`, N/m per kPa) is G · A / L · 1000 with the dimensionless
/// Eq. (17) gain G. Its default, 6.25 N/m per kPa, maps 8-400 kPa onto the
/// device's 50-2500 N/m: the range (backgrounds 15-60 kPa,
/// inclusions up to 6 times stiffer, i.e. 15-360 kPa) then renders without
/// saturating, and the paper phantom's 40 kPa background renders at 250 N/m,
/// close to the 300 N/m of the strain-ratio law's reference tissue. Unlike
/// the strain ratio it does not depend on the stress field: tissue of one
/// modulus renders alike at every depth.

#include <cstdint>

namespace palpa::haptics {

/// What the rendered stiffness is computed from.
enum class RenderLaw : std::uint8_t {
  strain_ratio, ///< k_reference ε_ref / ε̄_roi (the paper's relative strain)
  modulus,      ///< k_per_kPa · E_roi[kPa] from the modulus map
};
[[nodiscard]] const char* to_string(RenderLaw l) noexcept;

struct StiffnessParams {
  double reference_modulus_Pa = 3000.0; ///< E_ref, healthy tissue (paper: 3 kPa)
  double contact_width_m = 0.01;        ///< L = d, probe contact width (Fig. 1b)
  double k_reference_N_per_m = 300.0;   ///< rendered stiffness of reference tissue (defines G)
  double k_min_N_per_m = 50.0;          ///< renderable range of the device
  double k_max_N_per_m = 2500.0;
  double min_strain = 1e-5; ///< ε̄_roi or ε_ref at or below this: no estimate
  RenderLaw law = RenderLaw::strain_ratio;
  double k_per_kPa = 6.25; ///< G_E of the modulus law, N/m per kPa (file comment)
  /// Modulus law: a modulus map older than this (its post frame's stamp) is
  /// not rendered (the force fades as for a stale elastogram), s.
  double modulus_stale_after_s = 2.0;

  /// Throws std::invalid_argument naming the first bad field.
  void validate() const;
};

struct StiffnessEstimate {
  bool valid = false;
  double modulus_Pa = 0.0;         ///< E_roi
  double k_physical_N_per_m = 0.0; ///< Eq. (17) with E_roi
  double k_render_N_per_m = 0.0;   ///< mapped and clamped
};

/// Strain-ratio stiffness for an ROI of area `area_m2` (π σx σy). Both
/// strains must have the same sign (compression, or extension while the
/// palpation unloads) and magnitudes above `min_strain`. noexcept.
[[nodiscard]] StiffnessEstimate stiffness_from_strain(const StiffnessParams& p, double area_m2,
                                                      double roi_strain, double reference_strain) noexcept;

/// The modulus law: E_roi (Pa, > 0) → k_r = clamp(k_per_kPa · E_roi / 1000,
/// k_min, k_max); k_physical is Eq. (17) with E_roi. noexcept.
[[nodiscard]] StiffnessEstimate stiffness_from_modulus(const StiffnessParams& p, double area_m2,
                                                       double modulus_Pa) noexcept;

/// Eq. (17): k = A E / L.
[[nodiscard]] double eq17_stiffness(double area_m2, double modulus_Pa, double length_m) noexcept;

/// The paper's literal force, Eq. (14)-(16): F = −k Δx = −(A E / L)(ε L) = −A E ε.
[[nodiscard]] double eq14_17_force(double area_m2, double modulus_Pa, double length_m,
                                   double strain) noexcept;

} // namespace palpa::haptics

#pragma once
/// @file
/// Quality metrics of a strain map (Varghese & Ophir, "A theoretical framework
/// for performance characterization of elastography: the strain filter",
/// IEEE TUFFC 44(1):164-172, 1997; Ophir et al., "Elastography: imaging the
/// elastic properties of soft tissues with ultrasound", J. Med. Ultrason.
/// 29:155-171, 2002):
///
/// - elastographic SNR of a region:   SNRe = mu / sigma,
/// - contrast-to-noise ratio in dB:   CNR = 10 log10(2 (mu_b - mu_t)^2 / (sigma_b^2 + sigma_t^2)),
/// - bias and RMS error against a ground-truth map: mean(e - t), sqrt(mean((e - t)^2)),
/// - strain ratio between two regions: mu_a / mu_b.
///
/// sigma is the population standard deviation (divide by n). Regions are
/// masks (non-zero = inside) over the map's elements; invalid (NaN) strain
/// values are left out and counted.
///
/// The strain-filter bound: the Cramer-Rao lower bound on the time-delay
/// jitter of a window of duration T (Walker & Trahey, "A fundamental limit on
/// delay estimation using partially correlated speckle signals", IEEE TUFFC
/// 42(2):301-308, 1995),
///
///   sigma_tau^2 >= 3 / (2 pi^2 T (B^3 + 12 B f0^2)) * ((1/rho^2)(1 + 1/SNR^2)^2 - 1),
///
/// with B the bandwidth (Hz), f0 the centre frequency, rho the correlation
/// between the windows and SNR the electronic signal-to-noise amplitude ratio;
/// strain from two displacement estimates Delta_T apart gives
/// sigma_eps = sqrt(2) sigma_tau / Delta_T (Varghese & Ophir 1997, Eq. 7) and
/// SNRe <= eps / sigma_eps. These are boundary functions for reports, not
/// per-frame code.

#include <cstddef>
#include <cstdint>
#include <span>

#include "palpa/io/image.hpp"

namespace palpa::elasto {

/// Mean and population standard deviation of the valid values of a region.
struct RegionStats {
  double mean = 0.0;
  double stddev = 0.0;
  std::size_t count = 0;   ///< valid (finite) values inside the mask
  std::size_t invalid = 0; ///< NaN/Inf values inside the mask
};

/// Statistics of `values` where `mask` is non-zero. Sizes must match
/// (std::invalid_argument otherwise).
[[nodiscard]] RegionStats region_stats(std::span<const float> values, std::span<const std::uint8_t> mask);

/// SNRe = mean / stddev (+inf for a constant non-zero region).
[[nodiscard]] double snre(const RegionStats& r) noexcept;

/// CNR in dB between a background b and a target t region.
[[nodiscard]] double cnr_db(const RegionStats& background, const RegionStats& target) noexcept;

/// Strain ratio mean_a / mean_b.
[[nodiscard]] double strain_ratio(const RegionStats& a, const RegionStats& b) noexcept;

/// Error of an estimate against a ground truth on the same grid.
struct ErrorStats {
  double bias = 0.0; ///< mean(estimate - truth)
  double rmse = 0.0; ///< sqrt(mean((estimate - truth)^2))
  std::size_t count = 0;
};

/// Bias and RMS error of `estimate` against `truth` where `mask` is non-zero
/// and both are finite. Sizes must match (std::invalid_argument otherwise).
[[nodiscard]] ErrorStats error_vs_truth(std::span<const float> estimate, std::span<const float> truth,
                                        std::span<const std::uint8_t> mask);

/// Inputs of the strain-filter bound.
struct StrainFilterInputs {
  double window_s = 0.0;            ///< T, window duration
  double centre_frequency_hz = 0.0; ///< f0
  double bandwidth_hz = 0.0;        ///< B
  double correlation = 1.0;         ///< rho between pre and post windows (decorrelation)
  double snr_amplitude = 1e9;       ///< electronic SNR as an amplitude ratio
  double separation_s = 0.0;        ///< Delta_T between the two displacement estimates
};

/// Cramer-Rao lower bound on the delay jitter, seconds (Walker & Trahey 1995).
[[nodiscard]] double delay_crlb_s(const StrainFilterInputs& in) noexcept;

/// Upper bound on SNRe for a strain `strain` (Varghese & Ophir 1997).
[[nodiscard]] double strain_filter_snre_bound(const StrainFilterInputs& in, double strain) noexcept;

/// Labels of a scored map's elements (compare_to_truth with regions): which
/// region of the truth each element belongs to.
///
/// - k >= 0: the interior of target k (an inclusion, away from its boundary
///   by at least the estimator's kernel reach);
/// - shell_label(k) <= -3: the background beside target k at its depth, its
///   reference for target k's CNR and strain ratio, and background for the
///   SNRe;
/// - kBackgroundLabel: background elsewhere;
/// - kExcludedLabel: not in any region (near a boundary, outside the truth).
inline constexpr std::int16_t kBackgroundLabel = -1;
inline constexpr std::int16_t kExcludedLabel = -2;
[[nodiscard]] constexpr std::int16_t shell_label(int target) noexcept {
  return static_cast<std::int16_t>(-3 - target);
}
/// The target a shell label belongs to, or -1 if `label` is no shell label.
[[nodiscard]] constexpr int shell_target(std::int16_t label) noexcept {
  return label <= -3 ? -3 - label : -1;
}

/// A strain map scored against a ground-truth strain map (CLI --truth, reports).
///
/// Every figure is taken on the strain grid's points that have a truth
/// value. A release pair (the truth's mean over those points negative) is
/// scored as a compression: its region figures (SNRe, CNR, ratios) are
/// those of the negated maps, so compressions and releases average; bias
/// and the errors stay as they are (the sign of the error is kept).
///
/// - SNRe: over the background (kBackgroundLabel and every shell);
/// - CNR and strain ratio: per target, its interior against its own shell,
///   averaged over the targets that have both (CNR in dB, as the mean of
///   the targets' dB);
/// - bias, RMSE, nRMSE: over every compared point.
struct TruthComparison {
  double snre = 0.0;         ///< SNRe of the background region
  double cnr_db = 0.0;       ///< CNR between each target and its background, mean over targets
  double bias = 0.0;         ///< over every compared point
  double rmse = 0.0;         ///< over every compared point
  double strain_ratio = 0.0; ///< mean background / mean target, mean over targets
  double truth_ratio = 0.0;  ///< the same ratio of the truth itself
  /// RMS(estimate - truth) / RMS(truth) over every compared point: the
  /// error of a non-uniform field relative to the field (NaN if the truth is 0).
  double nrmse = 0.0;
  double truth_rms = 0.0;    ///< RMS(truth) over every compared point
  double truth_snre = 0.0;   ///< SNRe of the truth itself over the background region
  double truth_cnr_db = 0.0; ///< CNR of the truth itself, as cnr_db
  bool release = false;      ///< scored as the negated maps (a release pair)
  std::size_t compared = 0, background = 0, target = 0;
  int targets = 0; ///< targets with an interior and a shell, the CNR's count
};

/// Scores `strain` against `truth` sampled at each strain grid point (RF
/// pixel position from the maps' offset/spacing, nearest neighbour; points
/// outside the truth grid are left out), with the regions taken from the
/// truth's values: target 0 = truth below the middle of its range (the
/// stiff inclusion, after the release orientation above), its shell = the
/// others; a point enters a region only if the truth keeps its class within
/// +-margin_samples axially and +-1 scan line (away from the edges the
/// kernel blurs). With a uniform truth everything is background and the
/// two-region figures are NaN. For a truth file with no region geometry
/// (`palpa elasto --truth`).
/// Throws std::invalid_argument if no strain grid point falls on the truth grid.
[[nodiscard]] TruthComparison compare_to_truth(const io::FloatMap& strain, const io::FloatMap& truth,
                                               double margin_samples);

/// The same with the truth on the strain's own grid and the regions given
/// per element (`regions[k]` labels `strain.data[k]`, labels above; e.g.
/// sim::imaged_regions, from the phantom's inclusions). Throws
/// std::invalid_argument if the sizes differ or no element has both a truth
/// and a valid estimate.
[[nodiscard]] TruthComparison compare_to_truth(const io::FloatMap& strain, const io::FloatMap& truth,
                                               std::span<const std::int16_t> regions);

} // namespace palpa::elasto

#include "palpa/elasto/metrics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

namespace palpa::elasto {

RegionStats region_stats(std::span<const float> values, std::span<const std::uint8_t> mask) {
  if (values.size() != mask.size()) {
    throw std::invalid_argument("elasto::region_stats: " + std::to_string(values.size()) +
                                " values but a mask of " + std::to_string(mask.size()));
  }
  RegionStats r;
  double sum = 0.0;
  for (std::size_t i = 0; i < values.size(); ++i) {
    if (mask[i] == 0) {
      continue;
    }
    if (!std::isfinite(values[i])) {
      ++r.invalid;
      continue;
    }
    sum += values[i];
    ++r.count;
  }
  if (r.count == 0) {
    r.mean = std::numeric_limits<double>::quiet_NaN();
    r.stddev = std::numeric_limits<double>::quiet_NaN();
    return r;
  }
  r.mean = sum / static_cast<double>(r.count);
  double ss = 0.0; // two-pass variance: sum (x - mean)^2
  for (std::size_t i = 0; i < values.size(); ++i) {
    if (mask[i] != 0 && std::isfinite(values[i])) {
      const double dv = values[i] - r.mean;
      ss += dv * dv;
    }
  }
  r.stddev = std::sqrt(ss / static_cast<double>(r.count));
  return r;
}

double snre(const RegionStats& r) noexcept {
  return r.mean / r.stddev;
}

double cnr_db(const RegionStats& b, const RegionStats& t) noexcept {
  const double dmu = b.mean - t.mean;
  return 10.0 * std::log10(2.0 * dmu * dmu / (b.stddev * b.stddev + t.stddev * t.stddev));
}

double strain_ratio(const RegionStats& a, const RegionStats& b) noexcept {
  return a.mean / b.mean;
}

ErrorStats error_vs_truth(std::span<const float> estimate, std::span<const float> truth,
                          std::span<const std::uint8_t> mask) {
  if (estimate.size() != truth.size() || estimate.size() != mask.size()) {
    throw std::invalid_argument("elasto::error_vs_truth: sizes differ (estimate " +
                                std::to_string(estimate.size()) + ", truth " + std::to_string(truth.size()) +
                                ", mask " + std::to_string(mask.size()) + ")");
  }
  ErrorStats e;
  double sum = 0.0;
  double sum_sq = 0.0;
  for (std::size_t i = 0; i < estimate.size(); ++i) {
    if (mask[i] == 0 || !std::isfinite(estimate[i]) || !std::isfinite(truth[i])) {
      continue;
    }
    const double d = static_cast<double>(estimate[i]) - static_cast<double>(truth[i]);
    sum += d;
    sum_sq += d * d;
    ++e.count;
  }
  if (e.count == 0) {
    e.bias = e.rmse = std::numeric_limits<double>::quiet_NaN();
    return e;
  }
  e.bias = sum / static_cast<double>(e.count);
  e.rmse = std::sqrt(sum_sq / static_cast<double>(e.count));
  return e;
}

double delay_crlb_s(const StrainFilterInputs& in) noexcept {
  constexpr double pi = std::numbers::pi;
  const double b = in.bandwidth_hz;
  const double f0 = in.centre_frequency_hz;
  const double inv_snr2 = 1.0 / (in.snr_amplitude * in.snr_amplitude);
  const double decorrelation = (1.0 + inv_snr2) * (1.0 + inv_snr2) / (in.correlation * in.correlation) -
                               1.0; // (1/rho^2)(1 + 1/SNR^2)^2 - 1
  const double var = 3.0 / (2.0 * pi * pi * in.window_s * (b * b * b + 12.0 * b * f0 * f0)) * decorrelation;
  return std::sqrt(var);
}

double strain_filter_snre_bound(const StrainFilterInputs& in, double strain) noexcept {
  const double sigma_eps = std::sqrt(2.0) * delay_crlb_s(in) / in.separation_s; // Eq. 7
  return std::abs(strain) / sigma_eps;
}

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// +1, or -1 for a release pair: the truth's mean over the points that have one.
double orientation(std::span<const float> truth) {
  double sum = 0.0;
  for (const float t : truth) {
    sum += std::isfinite(t) ? static_cast<double>(t) : 0.0;
  }
  return sum < 0.0 ? -1.0 : 1.0;
}

/// The figures of `est` against `tv` (the truth at the same elements, NaN
/// where there is none) over the labelled regions (metrics.hpp).
TruthComparison score(std::span<const float> est, std::span<const float> tv,
                      std::span<const std::int16_t> labels) {
  const std::size_t n = est.size();
  std::vector<std::uint8_t> all(n, 0), back(n, 0);
  int targets = 0;
  for (std::size_t k = 0; k < n; ++k) {
    all[k] = std::isfinite(tv[k]) ? 1 : 0;
    back[k] = all[k] != 0 && (labels[k] == kBackgroundLabel || shell_target(labels[k]) >= 0) ? 1 : 0;
    targets = std::max(targets, 1 + std::max(static_cast<int>(labels[k]), shell_target(labels[k])));
  }
  const auto err = error_vs_truth(est, tv, all);
  if (err.count == 0) {
    const auto on_truth = static_cast<std::size_t>(std::count(all.begin(), all.end(), std::uint8_t{1}));
    throw std::invalid_argument(
        on_truth == 0 ? std::string("compare_to_truth: no strain grid point falls on the truth grid")
                      : "compare_to_truth: none of the " + std::to_string(on_truth) +
                            " strain grid points on the truth grid has a valid strain estimate");
  }
  TruthComparison c;
  c.compared = err.count;
  c.bias = err.bias;
  c.rmse = err.rmse;
  double truth_sq = 0.0; // RMS of the truth over the points the error was taken on
  for (std::size_t k = 0; k < n; ++k) {
    if (all[k] != 0 && std::isfinite(est[k])) {
      truth_sq += static_cast<double>(tv[k]) * static_cast<double>(tv[k]);
    }
  }
  c.truth_rms = std::sqrt(truth_sq / static_cast<double>(err.count));
  c.nrmse = c.truth_rms > 0.0 ? err.rmse / c.truth_rms : kNaN;

  // Region figures on the maps oriented as a compression.
  const double sign = orientation(tv);
  c.release = sign < 0.0;
  std::vector<float> oe(est.begin(), est.end()), ot(tv.begin(), tv.end());
  for (std::size_t k = 0; k < n; ++k) {
    oe[k] = static_cast<float>(sign * oe[k]);
    ot[k] = static_cast<float>(sign * ot[k]);
  }
  const auto rb = region_stats(oe, back);
  const auto tb = region_stats(ot, back);
  c.background = rb.count;
  c.snre = snre(rb);
  c.truth_snre = snre(tb);
  double cnr = 0.0, truth_cnr = 0.0, ratio = 0.0, truth_ratio = 0.0;
  std::vector<std::uint8_t> inner(n), shell(n);
  for (int t = 0; t < targets; ++t) {
    for (std::size_t k = 0; k < n; ++k) {
      inner[k] = all[k] != 0 && labels[k] == t ? 1 : 0;
      shell[k] = all[k] != 0 && labels[k] == shell_label(t) ? 1 : 0;
    }
    const auto ri = region_stats(oe, inner);
    const auto rs = region_stats(oe, shell);
    const auto ti = region_stats(ot, inner);
    const auto ts = region_stats(ot, shell);
    if (ri.count == 0 || rs.count == 0 || ti.count == 0 || ts.count == 0) {
      continue; // this target is not imaged, or not beside any background
    }
    c.target += ri.count;
    cnr += cnr_db(rs, ri);
    truth_cnr += cnr_db(ts, ti);
    ratio += strain_ratio(rs, ri);
    truth_ratio += strain_ratio(ts, ti);
    ++c.targets;
  }
  const double m = c.targets > 0 ? 1.0 / c.targets : kNaN;
  c.cnr_db = cnr * m;
  c.truth_cnr_db = truth_cnr * m;
  c.strain_ratio = ratio * m;
  c.truth_ratio = truth_ratio * m;
  return c;
}

} // namespace

TruthComparison compare_to_truth(const io::FloatMap& strain, const io::FloatMap& truth,
                                 double margin_samples) {
  // Truth value at RF position (u, v), nearest neighbour; NaN outside its grid.
  auto truth_at = [&truth](double u, double v) {
    const double fi = std::round((u - truth.offset[0]) / truth.spacing[0]);
    const double fj = std::round((v - truth.offset[1]) / truth.spacing[1]);
    if (!(fi >= 0 && fi < truth.lines && fj >= 0 && fj < truth.samples)) {
      return kNaN;
    }
    return static_cast<double>(truth.at(static_cast<int>(fi), static_cast<int>(fj)));
  };
  const auto at = [&strain](int i, int j) {
    return static_cast<std::size_t>(i) * static_cast<std::size_t>(strain.samples) +
           static_cast<std::size_t>(j);
  };
  std::vector<float> tvals(strain.size(), std::numeric_limits<float>::quiet_NaN());
  for (int i = 0; i < strain.lines; ++i) {
    for (int j = 0; j < strain.samples; ++j) {
      tvals[at(i, j)] = static_cast<float>(
          truth_at(strain.offset[0] + i * strain.spacing[0], strain.offset[1] + j * strain.spacing[1]));
    }
  }
  // Classes on the truth oriented as a compression (a release's stiff
  // target is its least negative strain).
  const double sign = orientation(tvals);
  double t_min = std::numeric_limits<double>::infinity(), t_max = -t_min;
  for (const float t : truth.data) {
    if (std::isfinite(t)) {
      t_min = std::min(t_min, sign * t);
      t_max = std::max(t_max, sign * t);
    }
  }
  const bool two_regions = t_max - t_min > 1e-6 * std::max(std::abs(t_max), std::abs(t_min));
  const double mid = 0.5 * (t_min + t_max);
  const auto is_target = [&](double t) { return two_regions && sign * t < mid; };
  std::vector<std::int16_t> labels(strain.size(), kExcludedLabel);
  for (int i = 0; i < strain.lines; ++i) {
    for (int j = 0; j < strain.samples; ++j) {
      const double t = tvals[at(i, j)];
      if (!std::isfinite(t)) {
        continue;
      }
      const double u = strain.offset[0] + i * strain.spacing[0];
      const double v = strain.offset[1] + j * strain.spacing[1];
      const bool target = is_target(t);
      bool interior = true; // same class over the neighbourhood the kernel sees
      for (int du = -1; du <= 1 && interior; ++du) {
        for (int q = -2; q <= 2; ++q) {
          const double tn = truth_at(u + du, v + 0.5 * q * margin_samples);
          if (std::isfinite(tn) && is_target(tn) != target) {
            interior = false;
            break;
          }
        }
      }
      if (interior) {
        labels[at(i, j)] = target ? std::int16_t{0} : shell_label(0);
      }
    }
  }
  return score(strain.data, tvals, labels);
}

TruthComparison compare_to_truth(const io::FloatMap& strain, const io::FloatMap& truth,
                                 std::span<const std::int16_t> regions) {
  if (truth.lines != strain.lines || truth.samples != strain.samples || regions.size() != strain.size()) {
    throw std::invalid_argument("compare_to_truth: the truth (" + std::to_string(truth.lines) + " x " +
                                std::to_string(truth.samples) + ") and the regions (" +
                                std::to_string(regions.size()) + " labels) must be on the strain's grid (" +
                                std::to_string(strain.lines) + " x " + std::to_string(strain.samples) + ")");
  }
  return score(strain.data, truth.data, regions);
}

} // namespace palpa::elasto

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

TruthComparison compare_to_truth(const io::FloatMap& strain, const io::FloatMap& truth,
                                 double margin_samples) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  // Truth value at RF position (u, v), nearest neighbour; NaN outside its grid.
  auto truth_at = [&truth, nan](double u, double v) {
    const double fi = std::round((u - truth.offset[0]) / truth.spacing[0]);
    const double fj = std::round((v - truth.offset[1]) / truth.spacing[1]);
    if (!(fi >= 0 && fi < truth.lines && fj >= 0 && fj < truth.samples)) {
      return nan;
    }
    return static_cast<double>(truth.at(static_cast<int>(fi), static_cast<int>(fj)));
  };
  double t_min = std::numeric_limits<double>::infinity(), t_max = -t_min;
  for (const float t : truth.data) {
    if (std::isfinite(t)) {
      t_min = std::min(t_min, static_cast<double>(t));
      t_max = std::max(t_max, static_cast<double>(t));
    }
  }
  const bool two_regions = t_max - t_min > 1e-6 * std::max(std::abs(t_max), std::abs(t_min));
  const double mid = 0.5 * (t_min + t_max);
  std::vector<float> tvals(strain.size(), std::numeric_limits<float>::quiet_NaN());
  std::vector<std::uint8_t> all(strain.size(), 0), back(strain.size(), 0), targ(strain.size(), 0);
  for (int i = 0; i < strain.lines; ++i) {
    for (int j = 0; j < strain.samples; ++j) {
      const auto k = static_cast<std::size_t>(i) * static_cast<std::size_t>(strain.samples) +
                     static_cast<std::size_t>(j);
      const double u = strain.offset[0] + i * strain.spacing[0];
      const double v = strain.offset[1] + j * strain.spacing[1];
      const double t = truth_at(u, v);
      if (!std::isfinite(t)) {
        continue;
      }
      tvals[k] = static_cast<float>(t);
      all[k] = 1;
      const bool is_target = two_regions && t < mid;
      bool interior = true; // same class over the neighbourhood the kernel sees
      for (int du = -1; du <= 1 && interior; ++du) {
        for (int q = -2; q <= 2; ++q) {
          const double tn = truth_at(u + du, v + 0.5 * q * margin_samples);
          if (std::isfinite(tn) && (two_regions && tn < mid) != is_target) {
            interior = false;
            break;
          }
        }
      }
      if (interior) {
        (is_target ? targ : back)[k] = 1;
      }
    }
  }
  TruthComparison c;
  const auto err = error_vs_truth(strain.data, tvals, all);
  if (err.count == 0) {
    const auto on_truth = static_cast<std::size_t>(std::count(all.begin(), all.end(), std::uint8_t{1}));
    throw std::invalid_argument(
        on_truth == 0 ? std::string("compare_to_truth: no strain grid point falls on the truth grid")
                      : "compare_to_truth: none of the " + std::to_string(on_truth) +
                            " strain grid points on the truth grid has a valid strain estimate");
  }
  c.compared = err.count;
  c.bias = err.bias;
  c.rmse = err.rmse;
  const auto rb = region_stats(strain.data, back);
  const auto rt = region_stats(strain.data, targ);
  const auto tb = region_stats(tvals, back);
  const auto tt = region_stats(tvals, targ);
  c.background = rb.count;
  c.target = rt.count;
  c.snre = snre(rb);
  c.cnr_db = rt.count > 0 ? cnr_db(rb, rt) : nan;
  c.strain_ratio = rt.count > 0 ? strain_ratio(rb, rt) : nan;
  c.truth_ratio = tt.count > 0 ? strain_ratio(tb, tt) : nan;
  // RMS of the truth over the points the error was taken on.
  double truth_sq = 0.0;
  for (std::size_t k = 0; k < tvals.size(); ++k) {
    if (all[k] != 0 && std::isfinite(strain.data[k]) && std::isfinite(tvals[k])) {
      truth_sq += static_cast<double>(tvals[k]) * static_cast<double>(tvals[k]);
    }
  }
  const double truth_rms = std::sqrt(truth_sq / static_cast<double>(err.count));
  c.truth_rms = truth_rms;
  c.nrmse = truth_rms > 0.0 ? err.rmse / truth_rms : nan;
  c.truth_snre = snre(tb);
  c.truth_cnr_db = tt.count > 0 ? cnr_db(tb, tt) : nan;
  return c;
}

} // namespace palpa::elasto

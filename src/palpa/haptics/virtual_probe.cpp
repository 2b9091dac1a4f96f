#include "palpa/haptics/virtual_probe.hpp"
#include "palpa/util/require.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

namespace palpa::haptics {
namespace {
const ParamCheck require("haptics.virtual_probe");

// Nearest odd count of cells covering `length` (≥ 1), so the mask has a
// centre cell and max(G) is its centre value.
int odd_cells(double length, double cell) noexcept {
  const double x = length / cell;
  return 2 * static_cast<int>(std::floor(0.5 * x)) + 1;
}
} // namespace

void VirtualProbeParams::validate() const {
  require(std::isfinite(roi_width_m) && roi_width_m > 0.0, "roi_width_m", roi_width_m, "a size > 0 m");
  require(std::isfinite(roi_height_m) && roi_height_m > 0.0, "roi_height_m", roi_height_m, "a size > 0 m");
  require(std::isfinite(motion_scale) && motion_scale > 0.0, "motion_scale", motion_scale, "a scale > 0");
  require(axis_sign_x == 1.0 || axis_sign_x == -1.0, "axis_sign_x", axis_sign_x, "+1 or -1");
  require(axis_sign_y == 1.0 || axis_sign_y == -1.0, "axis_sign_y", axis_sign_y, "+1 or -1");
  require(std::isfinite(min_confidence) && min_confidence >= -1.0 && min_confidence <= 1.0, "min_confidence",
          min_confidence, "a correlation in [-1, 1]");
  require(std::isfinite(min_valid_weight_fraction) && min_valid_weight_fraction > 0.0 &&
              min_valid_weight_fraction <= 1.0,
          "min_valid_weight_fraction", min_valid_weight_fraction, "a fraction in (0, 1]");
}

GridGeometry GridGeometry::of(const io::FloatMap& m) noexcept {
  GridGeometry g;
  g.probe = m.geometry;
  g.lines = m.lines;
  g.samples = m.samples;
  g.offset[0] = m.offset[0];
  g.offset[1] = m.offset[1];
  g.spacing[0] = m.spacing[0];
  g.spacing[1] = m.spacing[1];
  return g;
}

bool GridGeometry::same_as(const io::FloatMap& m) const noexcept {
  return m.lines == lines && m.samples == samples && m.offset[0] == offset[0] && m.offset[1] == offset[1] &&
         m.spacing[0] == spacing[0] && m.spacing[1] == spacing[1] && m.geometry == probe &&
         m.data.size() == static_cast<std::size_t>(lines) * static_cast<std::size_t>(samples);
}

double reference_strain(const io::FloatMap& strain, int i0, int j0, int ni, int nj) noexcept {
  if (ni < 0) {
    ni = strain.lines - i0;
  }
  if (nj < 0) {
    nj = strain.samples - j0;
  }
  if (i0 < 0 || j0 < 0 || ni <= 0 || nj <= 0 || i0 + ni > strain.lines || j0 + nj > strain.samples) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  double sum = 0.0;
  long count = 0;
  for (int i = i0; i < i0 + ni; ++i) {
    for (int j = j0; j < j0 + nj; ++j) {
      const float e = strain.at(i, j);
      if (std::isfinite(e)) {
        sum += e;
        ++count;
      }
    }
  }
  return count > 0 ? sum / static_cast<double>(count) : std::numeric_limits<double>::quiet_NaN();
}

VirtualProbe::VirtualProbe(const VirtualProbeParams& p, const GridGeometry& grid, double reference_depth_m)
    : p_(p), grid_(grid) {
  p_.validate();
  if (grid.lines <= 0 || grid.samples <= 0 || !(grid.spacing[0] > 0.0) || !(grid.spacing[1] > 0.0)) {
    throw std::invalid_argument(
        "haptics.virtual_probe: the elastogram grid is empty or has a non-positive spacing");
  }
  if (!(std::isfinite(reference_depth_m) && reference_depth_m >= 0.0)) {
    throw std::invalid_argument("haptics.virtual_probe: reference depth " +
                                std::to_string(reference_depth_m) + " m: expected a depth >= 0");
  }
  const double m_per_line = grid.probe.line_spacing_m(reference_depth_m);
  cell_width_m_ = grid.spacing[0] * m_per_line;
  cell_height_m_ = grid.spacing[1] * grid.probe.axial_resolution_m;
  n_ = odd_cells(p_.roi_width_m, cell_width_m_);
  m_ = odd_cells(p_.roi_height_m, cell_height_m_);
  if (n_ > grid.lines || m_ > grid.samples) {
    throw std::invalid_argument("haptics.virtual_probe: ROI of " + std::to_string(m_) + " x " +
                                std::to_string(n_) + " cells does not fit the " +
                                std::to_string(grid.samples) + " x " + std::to_string(grid.lines) +
                                " elastogram grid");
  }
  // Eq. (18): S in RF pixels per metre of handler motion.
  s_x_ = p_.motion_scale / m_per_line;
  s_y_ = p_.motion_scale / grid.probe.axial_resolution_m;

  // Eq. (13), then Eq. (12): normalise by the maximum.
  const double sx = sigma_x_cells();
  const double sy = sigma_y_cells();
  const double ci = 0.5 * (n_ - 1);
  const double cj = 0.5 * (m_ - 1);
  const double norm = 1.0 / std::sqrt(2.0 * std::numbers::pi * sx * sy);
  mask_.assign(static_cast<std::size_t>(n_) * static_cast<std::size_t>(m_), 0.0);
  double g_max = 0.0;
  for (int i = 0; i < n_; ++i) {
    for (int j = 0; j < m_; ++j) {
      const double di = i - ci;
      const double dj = j - cj;
      const double g = norm * std::exp(-(di * di / (2.0 * sx * sx) + dj * dj / (2.0 * sy * sy))); // Eq. (13)
      mask_[static_cast<std::size_t>(i) * static_cast<std::size_t>(m_) + static_cast<std::size_t>(j)] = g;
      g_max = std::max(g_max, g);
    }
  }
  mask_sum_ = 0.0;
  for (double& g : mask_) {
    g /= g_max; // Eq. (12)
    mask_sum_ += g;
  }
  start(grid.offset[0] + 0.5 * grid.spacing[0] * (grid.lines - 1),
        grid.offset[1] + 0.5 * grid.spacing[1] * (grid.samples - 1));
}

void VirtualProbe::start(double u0, double v0) noexcept {
  u_c_ = u0;
  v_c_ = v0;
  clamp_and_index();
  u_start_ = u_c_;
  v_start_ = v_c_;
}

void VirtualProbe::move(double dh_x_m, double dh_y_m) noexcept {
  // Eq. (18): Δd = S Δh
  u_c_ = u_start_ + p_.axis_sign_x * s_x_ * dh_x_m;
  v_c_ = v_start_ + p_.axis_sign_y * s_y_ * dh_y_m;
  clamp_and_index();
}

void VirtualProbe::set_centre(double u, double v) noexcept {
  u_c_ = u;
  v_c_ = v;
  clamp_and_index();
}

void VirtualProbe::clamp_and_index() noexcept {
  const double u_min = grid_.offset[0] + grid_.spacing[0] * 0.5 * (n_ - 1);
  const double u_max = grid_.offset[0] + grid_.spacing[0] * (grid_.lines - 1 - 0.5 * (n_ - 1));
  const double v_min = grid_.offset[1] + grid_.spacing[1] * 0.5 * (m_ - 1);
  const double v_max = grid_.offset[1] + grid_.spacing[1] * (grid_.samples - 1 - 0.5 * (m_ - 1));
  if (!std::isfinite(u_c_)) {
    u_c_ = u_start_;
  }
  if (!std::isfinite(v_c_)) {
    v_c_ = v_start_;
  }
  u_c_ = std::clamp(u_c_, u_min, u_max);
  v_c_ = std::clamp(v_c_, v_min, v_max);
  const int ic = static_cast<int>(std::lround((u_c_ - grid_.offset[0]) / grid_.spacing[0]));
  const int jc = static_cast<int>(std::lround((v_c_ - grid_.offset[1]) / grid_.spacing[1]));
  i0_ = std::clamp(ic - (n_ - 1) / 2, 0, grid_.lines - n_);
  j0_ = std::clamp(jc - (m_ - 1) / 2, 0, grid_.samples - m_);
}

RoiStrain VirtualProbe::strain(const io::FloatMap& strain, const io::FloatMap* confidence) const noexcept {
  RoiStrain r;
  if (!grid_.same_as(strain) ||
      (confidence != nullptr && (confidence->lines != strain.lines || confidence->samples != strain.samples ||
                                 confidence->data.size() != strain.data.size()))) {
    return r;
  }
  double sum = 0.0;
  int count = 0;
  for (int i = 0; i < n_; ++i) {
    const float* e_col = strain.data.data() + static_cast<std::size_t>(i0_ + i) * strain.samples + j0_;
    const float* c_col =
        confidence ? confidence->data.data() + static_cast<std::size_t>(i0_ + i) * strain.samples + j0_
                   : nullptr;
    const double* g_col = mask_.data() + static_cast<std::size_t>(i) * m_;
    for (int j = 0; j < m_; ++j) {
      const double e = e_col[j];
      if (!std::isfinite(e) || (c_col != nullptr && !(c_col[j] >= p_.min_confidence))) {
        continue; // excluded: invalid or low-confidence estimate
      }
      sum += g_col[j] * e; // ḡ ∘ E
      r.valid_weight += g_col[j];
      ++count;
    }
  }
  r.valid = r.valid_weight >= p_.min_valid_weight_fraction * mask_sum_ && count > 0;
  if (r.valid) {
    r.mean = p_.plain_mean ? sum / count : sum / r.valid_weight;
  }
  return r;
}

} // namespace palpa::haptics

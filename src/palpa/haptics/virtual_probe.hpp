#pragma once
/// @file
/// The virtual probe of paper Section III-B: an ROI moved over the
/// elastogram by the haptic handler (Eq. 18) and the Gaussian-weighted
/// strain inside it (Eq. 12-13).
///
/// Grids. The elastogram is an io::FloatMap on a grid of `lines` columns
/// (lateral index i) by `samples` rows (axial index j), element (i, j) at
/// RF scan line `offset[0] + i·spacing[0]` and RF sample
/// `offset[1] + j·spacing[1]`; NaN marks an invalid estimate. The ROI centre
/// (u_c, v_c) is kept in RF pixels (scan line, sample), as in Eq. (18).
///
/// Eq. (18): Δd = S Δh, with Δh the (x, y) translation of h0_M_h (Eq. 3)
/// and S = diag(s_x, s_y) in RF pixels per metre of handler motion (DESIGN.md
/// reads the paper's "pixels to meters" as this direction). palpa derives S
/// from the frame geometry and a motion scale (metres of image per metre of
/// handler): s_y = scale / AxialResolution; s_x = scale / (lateral metres
/// per scan line), which is the pitch for a linear probe and
/// pitch·(radius + depth) for a convex one, taken at the ROI's depth when the
/// haptic mode starts (so S is constant during one haptic session).
/// The ROI's centre is clamped so that the whole ROI stays on the grid.
///
/// Eq. (12)-(13): ḡ(i, j) = g(i, j) / max(G), g(i, j) =
/// exp(−(i²/(2σx²) + j²/(2σy²))) / sqrt(2π σx σy), i lateral and j axial
/// offsets from the mask centre, σx = N/4, σy = M/4 for an M × N (axial ×
/// lateral) ROI, in grid cells.
///
/// ROI strain (after Eq. 13): by default the weighted mean Σ(ḡ·E)/Σḡ over
/// the valid samples (DESIGN.md: the paper's plain mean of E∘Ḡ is biased by
/// the mask's mean), or the paper's plain mean Σ(ḡ·E)/(M·N) as an option.
/// Low-confidence samples are *excluded*: a sample whose strain is NaN or
/// whose confidence (when a confidence map is given) is below
/// `min_confidence` gets weight 0. If the valid weight is below
/// `min_valid_weight_fraction` of Σḡ, the ROI has no valid strain.

#include <cstdint>
#include <vector>

#include "palpa/io/image.hpp"

namespace palpa::haptics {

struct VirtualProbeParams {
  double roi_width_m = 5e-3;              ///< lateral size of the ROI (N cells)
  double roi_height_m = 5e-3;             ///< axial size of the ROI (M cells)
  double motion_scale = 1.0;              ///< metres of image per metre of handler motion (S)
  double axis_sign_x = 1.0;               ///< +1/−1: handler x → +/− lateral
  double axis_sign_y = 1.0;               ///< +1/−1: handler y → +/− axial (deeper)
  bool plain_mean = false;                ///< the paper's Σ(ḡE)/(MN) instead of Σ(ḡE)/Σḡ
  double min_confidence = 0.5;            ///< samples below are excluded (with a confidence map)
  double min_valid_weight_fraction = 0.3; ///< below: no valid strain in the ROI

  /// Throws std::invalid_argument naming the first bad field.
  void validate() const;
};

/// Geometry of the elastogram grid the virtual probe works on.
struct GridGeometry {
  io::ProbeGeometry probe{};
  int lines = 0;   ///< grid columns (lateral)
  int samples = 0; ///< grid rows (axial)
  double offset[2] = {0.0, 0.0};
  double spacing[2] = {1.0, 1.0};

  [[nodiscard]] static GridGeometry of(const io::FloatMap& m) noexcept;
  [[nodiscard]] bool same_as(const io::FloatMap& m) const noexcept;
};

/// The ROI strain of one tick.
struct RoiStrain {
  double mean = 0.0;         ///< weighted (or plain) mean strain in the ROI
  double valid_weight = 0.0; ///< Σḡ over the valid samples
  bool valid = false;        ///< enough valid weight
};

/// Mean of the valid strain in a region of grid cells [i0, i0+ni) × [j0, j0+nj)
/// (the whole grid by default): ε_ref for the strain ratio. NaN when none.
/// Not per tick: computed once per new elastogram by its producer.
[[nodiscard]] double reference_strain(const io::FloatMap& strain, int i0 = 0, int j0 = 0, int ni = -1,
                                      int nj = -1) noexcept;

/// The virtual probe: ROI placement (Eq. 18) and the Gaussian mask
/// (Eq. 12-13). Construction allocates the mask (configure-time);
/// start(), move() and strain() are real-time safe.
class VirtualProbe final {
public:
  /// Throws std::invalid_argument on bad parameters or a grid too small for the ROI.
  VirtualProbe(const VirtualProbeParams& p, const GridGeometry& grid, double reference_depth_m);

  [[nodiscard]] int roi_lines() const noexcept { return n_; }   ///< N (lateral cells)
  [[nodiscard]] int roi_samples() const noexcept { return m_; } ///< M (axial cells)
  [[nodiscard]] double sigma_x_cells() const noexcept { return 0.25 * n_; }
  [[nodiscard]] double sigma_y_cells() const noexcept { return 0.25 * m_; }
  /// σx, σy in metres (for A = π σx σy of Eq. 17).
  [[nodiscard]] double sigma_x_m() const noexcept { return sigma_x_cells() * cell_width_m_; }
  [[nodiscard]] double sigma_y_m() const noexcept { return sigma_y_cells() * cell_height_m_; }
  /// ḡ, Eq. (12), row-major over (i lateral, j axial): mask()[i * M + j].
  [[nodiscard]] const std::vector<double>& mask() const noexcept { return mask_; }
  [[nodiscard]] double mask_sum() const noexcept { return mask_sum_; }
  /// S of Eq. (18): RF pixels (lines, samples) per metre of handler motion.
  [[nodiscard]] double s_x() const noexcept { return s_x_; }
  [[nodiscard]] double s_y() const noexcept { return s_y_; }

  /// Starts a haptic session with the ROI centred at (u0, v0) RF pixels
  /// (clamped). Resets the Eq. (18) reference.
  void start(double u0, double v0) noexcept;
  /// Eq. (18): centre = start + S Δh (clamped), Δh = (x, y) of h0_M_h in m.
  void move(double dh_x_m, double dh_y_m) noexcept;
  /// Sets the centre directly (console drag), clamped.
  void set_centre(double u, double v) noexcept;
  [[nodiscard]] double u_c() const noexcept { return u_c_; }
  [[nodiscard]] double v_c() const noexcept { return v_c_; }
  /// First grid cell of the ROI (lateral, axial).
  [[nodiscard]] int i0() const noexcept { return i0_; }
  [[nodiscard]] int j0() const noexcept { return j0_; }

  /// Weighted strain in the ROI; `confidence` may be null (no exclusion
  /// beyond NaN). Maps must have the grid this probe was built for;
  /// otherwise the result is invalid.
  [[nodiscard]] RoiStrain strain(const io::FloatMap& strain, const io::FloatMap* confidence) const noexcept;

private:
  void clamp_and_index() noexcept;

  VirtualProbeParams p_;
  GridGeometry grid_;
  int n_ = 1;
  int m_ = 1;
  double cell_width_m_ = 0.0;
  double cell_height_m_ = 0.0;
  double s_x_ = 0.0;
  double s_y_ = 0.0;
  std::vector<double> mask_;
  double mask_sum_ = 0.0;
  double u_start_ = 0.0, v_start_ = 0.0;
  double u_c_ = 0.0, v_c_ = 0.0;
  int i0_ = 0, j0_ = 0;
};

} // namespace palpa::haptics

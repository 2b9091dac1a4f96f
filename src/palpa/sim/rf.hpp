#pragma once
/// @file
/// RF synthesis for the convex probe (issue 3, "Ultrasound RF synthesis"):
/// a convolution model of pulse-echo imaging over fixed point scatterers.
///
/// Model. Scatterers i (seeded, fixed in the phantom frame, in a slab
/// |z| <= slab_half_thickness_m around the scenario's initial imaging plane,
/// density `scatterers_per_cell` per resolution cell, cell = axial x lateral
/// x elevation FWHM) with amplitudes a_i = ±1 (random sign, unit magnitude:
/// at 10 per cell Gaussian amplitudes measured an envelope SNR of 1.80, unit
/// ones 1.88, against 1.91 for fully developed speckle) scaled by their
/// region's amplitude ratio (density ratio by thinning). Each frame moves
/// them by the FEM displacement u(d) of the current ContactSolution
/// (bilinear, in-plane; plane strain: no elevation displacement) and
/// expresses them in the probe frame `cp` at the acquisition pose (in-plane
/// and out-of-plane probe motion). Convex geometry: the arc's centre is at
/// (0, -R, 0) in cp; line k has angle θ_k = (k - (L-1)/2) pitch; a scatterer
/// at radius r, angle θ, elevation z echoes on line k at time τ = 2 (r - R) / c
/// with weight w_lat(r (θ - θ_k)) w_el(z), w(s) = exp(-s² / (2σ²)),
/// σ = FWHM / (2 sqrt(2 ln 2)), constant with depth (no fixed-focus model).
///   RF_k(t) = Σ_i a_i w_lat w_el env(t - τ_i) cos(2π f0 (t - τ_i)),
///   env(t) = exp(-t² / (2σ_t²)), σ_t = 1 / (2π σ_f), σ_f = B f0 / (2 sqrt(2 ln
///   2)),
/// B the -6 dB fractional bandwidth of the pulse-echo spectrum.
///
/// Limits: scatterers exist only in the slab around the scenario's initial
/// imaging plane (plus a lateral margin of the same size); a probe moved
/// further out of plane or sideways images empty tissue (no regeneration).
/// The beam is the same for every depth (no focus, no apodisation model).
///
/// Method (fast, per the hint). Each scatterer is binned, per line it
/// reaches, into a complex reflectivity at its nearest sample n0 with the
/// phase of its fractional delay δ = τ fs - n0, a e^{-i 2π f0 δ / fs}; each
/// line is then convolved with the complex pulse h[n] = env(n/fs) e^{i 2π f0
/// n/fs} (direct FIR of ±pulse_support_sigmas σ_t) and the real part kept. The
/// phase is exact; the envelope is shifted by |δ| <= half a sample (12.5 ns
/// at 40 MHz, against σ_t ≈ 139 ns).
///
/// Attenuation and TGC. The round-trip attenuation at f0,
/// A(depth) = 10^(-α f0 2 depth / 20) with α = 0.5 dB/cm/MHz, is compensated
/// exactly by the time-gain compensation 1/A(depth), so the echo amplitude
/// after TGC does not depend on depth (the frequency downshift of the
/// attenuated spectrum is not modelled). Electronic noise enters before the
/// TGC: white Gaussian noise whose RMS after TGC is
///   σ_n(depth) = S 10^(-snr_db/20) A(snr_reference_depth_m) / A(depth),
/// S the expected speckle RMS (signal_rms_counts), so the SNR is snr_db at
/// the reference depth and falls with depth as on a real scanner. Noise
/// values come from a seeded table of two frames of N(0,1) samples read
/// from a random offset per frame. Output: int16 counts, rounded and saturated. Each frame
/// is synthesised for one pose (the ~25 ms of line-by-line acquisition is
/// not spread over the lines).
///
/// Expected speckle RMS (used for the int16 scale): for a scatterer density
/// ρ (1/m³) and E[a²] = 1, E[RF²] = ρ ∫ w_lat² ∫ w_el² ∫ env² cos² = ρ (σ_l
/// √π)(σ_e √π)(σ_ax √π / 2), σ_ax = σ_t c / 2.

#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "palpa/io/image.hpp"
#include "palpa/sim/contact.hpp"
#include "palpa/sim/scenario.hpp"

namespace palpa::sim {

/// Point scatterers, structure of arrays, phantom frame (m) and amplitude.
struct Scatterers {
  std::vector<float> x_m;
  std::vector<float> y_m;
  std::vector<float> z_m;
  std::vector<float> amplitude;
  [[nodiscard]] std::size_t size() const noexcept { return x_m.size(); }
  void push_back(const Eigen::Vector3d& p, double a) {
    x_m.push_back(static_cast<float>(p.x()));
    y_m.push_back(static_cast<float>(p.y()));
    z_m.push_back(static_cast<float>(p.z()));
    amplitude.push_back(static_cast<float>(a));
  }
};

/// Derived pulse quantities of RfParams (see the file comment).
struct PulseShape {
  double sigma_f_hz;   ///< spectral σ of the Gaussian pulse-echo spectrum
  double sigma_t_s;    ///< envelope σ
  double axial_fwhm_m; ///< -6 dB envelope width in depth, c/2 · 2 σ_t sqrt(2 ln 2)
};
[[nodiscard]] PulseShape pulse_shape(const RfParams& rf, double sound_speed_m_per_s) noexcept;

/// Largest relative ripple of the baseband cascade's sampling sum
/// (see BasebandPlan) the synthesis accepts.
inline constexpr double kBasebandRipple = 5e-4;
/// Sub-bin positions of the stage-1 kernel table (Q).
inline constexpr int kBasebandRows = 32;

/// Derived grid of the baseband synthesis (see the file comment), in RF
/// samples unless named otherwise.
struct BasebandPlan {
  int decimation = 1;          ///< D: baseband bin spacing, samples
  int taps1 = 8;               ///< stage-1 (splat) taps per echo and line: 8 or 16
  int rows = kBasebandRows;    ///< Q: sub-bin rows of the stage-1 table
  double sigma_samples = 0.0;  ///< σ = σ_t fs, the envelope
  double sigma1_samples = 0.0; ///< σ1 = σ2 = σ / sqrt 2
  double r1_samples = 0.0;     ///< stage support R1 = pulse_support_sigmas σ1
  int reach_samples = 0;       ///< echoes within this of the image contribute
  int origin_samples = 0;      ///< P: bin j sits at sample D j - P
  int bins = 0;                ///< J: baseband bins per line
  int q_min = 0;               ///< first stage-2 tap offset, bins
  int taps2 = 0;               ///< stage-2 taps per output phase
};
/// The plan for `rf` and `probe`. Throws ScenarioError if no decimation
/// meets kBasebandRipple with at most 16 stage-1 taps (a pulse shorter than
/// ~1.3 samples or longer than ~3 samples per tap).
[[nodiscard]] BasebandPlan baseband_plan(const RfParams& rf, const PulseShape& pulse, const ProbeParams& probe);

/// The scenario's seeded scatterers (allocates; deterministic in rf.seed).
[[nodiscard]] Scatterers make_scatterers(const Scenario& sc);

/// io::ProbeGeometry of the scenario's probe (the RF frame header).
[[nodiscard]] io::ProbeGeometry probe_geometry(const ProbeParams& probe, const RfParams& rf);

class RfSimulator {
public:
  /// Allocates every buffer (the scatterers too); not real-time safe.
  explicit RfSimulator(const Scenario& sc);
  /// Replaces the scatterers (tests; not real-time safe).
  void set_scatterers(Scatterers s);

  /// An RF frame of the right size and geometry.
  [[nodiscard]] io::RfFrame make_frame() const;
  [[nodiscard]] const Scatterers& scatterers() const noexcept { return scat_; }
  /// Speckle RMS in counts the int16 scale aims at
  /// (RfParams::signal_rms_counts).
  [[nodiscard]] double amplitude_scale() const noexcept { return amp_scale_; }
  /// The baseband grid this simulator synthesises on.
  [[nodiscard]] const BasebandPlan& baseband() const noexcept { return bb_; }

  /// Synthesises one frame with the probe at `ph_M_cp`, the tissue deformed
  /// by `solution` at the pose's indentation (no deformation if it is
  /// empty). Real-time safe: no allocation; `out` must come from
  /// make_frame(). Returns false (frame untouched) on a size mismatch or if
  /// the solution's mesh exceeds the workspace.
  [[nodiscard]] bool synthesize(const ContactSolution& solution, const Eigen::Isometry3d& ph_M_cp, double t_s,
                                std::uint64_t frame_id, io::RfFrame& out) noexcept;

private:
  Scenario sc_;
  PulseShape pulse_{};
  Scatterers scat_; ///< sorted by elevation cell, then (line, range)
  /// Elevation cells of the initial section frame (kElevationCell_m thick):
  /// cell c holds scatterers [cell_start_[c - cell_first_], cell_start_[c - cell_first_ + 1]).
  static constexpr double kElevationCell_m = 0.001;
  Eigen::Isometry3d pl0_M_ph_ = Eigen::Isometry3d::Identity();
  int cell_first_ = 0;
  std::vector<std::size_t> cell_start_{0};
  double amp_scale_ = 1.0;
  BasebandPlan bb_{};
  std::vector<float> splat_a_; ///< stage-1 rows (Q+1) x 2 taps1: (Re g, Im g) interleaved
  std::vector<float> splat_b_; ///< the same as (-Im g, Re g)
  std::vector<float> interp_re_; ///< stage-2 taps, D phases x taps2
  std::vector<float> interp_im_;
  static constexpr std::size_t block_ = 512; ///< scatterers per processing block
  std::vector<float> b_x_, b_y_, b_z_;       ///< block: scatterer in cp
  std::vector<float> b_are_, b_aim_;         ///< block: complex amplitude
  std::vector<float> b_w0_, b_r0_, b_rs_;    ///< block: lateral weight recurrence
  std::vector<int> b_col_, b_row_;           ///< block: first baseband bin, table row
  std::vector<int> b_klo_, b_khi_;           ///< block: line span
  std::vector<float> beta_;     ///< lines x 2 bins: baseband bins β, complex interleaved
  std::vector<float> beta_re_;  ///< one line's β, deinterleaved
  std::vector<float> beta_im_;
  std::vector<float> phase_out_; ///< one output phase of a line
  std::vector<float> line_out_;
  std::vector<float> noise_table_;
  std::vector<float> noise_sigma_; ///< per sample, counts
  Eigen::VectorXd u_nodes_;        ///< FEM nodal displacement workspace (max mesh)
  std::vector<float> u_nodes_f_;   ///< the same in float, for the scatterer kernel
  std::uint64_t rng_state_ = 0;
};

} // namespace palpa::sim

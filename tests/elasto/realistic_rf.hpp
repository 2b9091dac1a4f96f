#pragma once
/// @file
/// Seeded RF pairs that decorrelate the way real free-hand recordings do, for
/// judging the displacement estimators on data they were not tuned on. It is
/// neither the project's simulator (src/palpa/sim) nor synthetic_rf.hpp (the
/// 1-D per-line model the plain estimator was developed on).
///
/// Imaging model (2-D, in the image plane; x lateral, y depth from the probe
/// face, metres):
///   rf(u, v) = TGC(r_v) sum_i a_i A(r_i) L(u, i) p_{r_i}(v - r_i / dz) + n(u, v),
/// - point scatterers uniform in the plane (density `scatterers_per_mm2`),
///   Gaussian amplitudes a_i;
/// - lateral beam profile L: Gaussian in the lateral distance between the scan
///   line and the scatterer (arc length (R + r) dtheta for a convex probe),
///   FWHM `lateral_fwhm_m`;
/// - pulse p_r: Gaussian-modulated cosine, -6 dB fractional bandwidth b, whose
///   centre frequency falls with depth by frequency-dependent attenuation
///   alpha(f) = alpha0 f over the round trip 2 r: for a Gaussian spectrum of
///   standard deviation sigma_f the centre moves to f0 - 2 alpha0 r sigma_f^2 and
///   the amplitude is A(r) = exp(-2 alpha0 r f0 + 2 (alpha0 r sigma_f)^2)
///   (Kuc, "Clinical application of an ultrasound attenuation coefficient
///   estimation technique for liver pathology characterization", IEEE TBME
///   27(6):312-319, 1980, downshift of a Gaussian spectrum);
/// - time-gain compensation TGC(r) = exp(2 alpha0 f0 r), then white noise n at
///   `snr_db` below the compensated frame's power (the SNR is the same at every
///   depth: a scanner's front end keeps its noise floor below the echoes of the
///   depths it images);
/// - out-of-plane motion: the post frame's amplitudes are partially
///   decorrelated, a'_i = c a_i + sqrt(1 - c^2) b_i, c = `elevation_correlation`.
///
/// Motion (the known truth): uniaxial compression along y of a background
/// with axial strain eps_b holding a circular inclusion (centre, radius) of
/// prescribed axial strain eps_b / stiffness_ratio (a prescribed strain map,
/// not an elastic equilibrium solution: the true strain is exactly two-valued,
/// so CNR and strain ratio have one unambiguous truth). The axial displacement
/// is the integral of the strain along y from the probe face (u_y = -int eps dy,
/// compression positive); the lateral displacement is a rigid shift plus the
/// incompressible lateral expansion of the background, u_x = shift + nu eps_b
/// (x - x_c). The truth map is the strain along each scan line (radial for a
/// convex probe), -d(u . beam)/dr, by central differences of the exact field
/// at the pre positions: for a convex probe it mixes eps_yy and eps_xx with the
/// beam angle, as the estimator sees it.
///
/// Both frames are scaled by one factor to `rms_counts` and rounded to int16.

#include <cstdint>

#include "palpa/io/image.hpp"

namespace palpa::elasto::test {

struct RealisticParams {
  io::ProbeGeometry geometry{}; ///< linear or convex; f0, fs, dz, pitch used
  int lines = 384;
  int samples = 2150;
  double fractional_bandwidth = 0.6;  ///< -6 dB
  double lateral_fwhm_m = 0.5e-3;     ///< beam width
  double scatterers_per_mm2 = 120.0;  ///< >= 10 per resolution cell: developed speckle
  double attenuation_db_cm_mhz = 0.5; ///< alpha0
  double snr_db = 25.0;               ///< compensated frame power / noise power
  double elevation_correlation = 0.9; ///< c, amplitude correlation of the post frame's scatterers
  double rms_counts = 2000.0;
  std::uint64_t seed = 1;
};

struct InclusionMotion {
  double background_strain = 0.003; ///< eps_b, compression positive
  double stiffness_ratio = 3.0;     ///< inclusion strain = eps_b / ratio
  double centre_x_m = 0.0;          ///< from the array centre line
  double centre_y_m = 0.02;         ///< depth from the probe face
  double radius_m = 4e-3;
  double lateral_shift_m = 0.3e-3; ///< rigid lateral translation
  double poisson = 0.5;            ///< lateral expansion nu eps_b (x - x_c)
};

struct RealisticPair {
  io::RfFrame pre, post;
  io::FloatMap truth; ///< strain along the scan lines at the pre positions, every 2nd sample
};

[[nodiscard]] RealisticPair make_realistic_pair(const RealisticParams& p, const InclusionMotion& m);

/// Linear probe like the recordings of issue 13: 6.3 MHz, 40 MHz sampling,
/// 0.07 mm pitch (384 lines x 2150 samples by default in RealisticParams).
[[nodiscard]] io::ProbeGeometry linear_probe();

} // namespace palpa::elasto::test

// Virtual probe (Eq. 12-13, 18), stiffness (Eq. 14-17 and the strain ratio)
// and the 1 kHz renderer: bounds on force steps, passivity, fading, faults.
#include <cmath>
#include <limits>
#include <numbers>

#include <gtest/gtest.h>

#include "alloc_counter.hpp"
#include "palpa/haptics/renderer.hpp"
#include "strain_maps.hpp"

using namespace palpa;
using haptics::GridGeometry;
using haptics::VirtualProbe;
using haptics::VirtualProbeParams;

TEST(VirtualProbe, RoiSizeAndMaskFollowEq12And13) {
  const auto map = test::linear_strain_map(0.01f);
  const VirtualProbe vp(VirtualProbeParams{}, GridGeometry::of(map), 0.03);
  // 5 mm / 0.3 mm = 16.7 → 17 lines; 5 mm / 0.08 mm = 62.5 → 63 samples (odd).
  EXPECT_EQ(vp.roi_lines(), 17);
  EXPECT_EQ(vp.roi_samples(), 63);
  EXPECT_DOUBLE_EQ(vp.sigma_x_cells(), 17.0 / 4.0);
  EXPECT_DOUBLE_EQ(vp.sigma_y_cells(), 63.0 / 4.0);
  const auto& g = vp.mask();
  const int M = vp.roi_samples();
  const int ci = 8, cj = 31;
  EXPECT_DOUBLE_EQ(*std::max_element(g.begin(), g.end()), 1.0);
  EXPECT_DOUBLE_EQ(g[ci * M + cj], 1.0);
  // The σ of Eq. (13): one cell off the centre the mask is exp(−1/(2σ²)).
  EXPECT_NEAR(g[(ci + 1) * M + cj], std::exp(-1.0 / (2.0 * std::pow(vp.sigma_x_cells(), 2))), 1e-15);
  EXPECT_NEAR(g[ci * M + cj + 1], std::exp(-1.0 / (2.0 * std::pow(vp.sigma_y_cells(), 2))), 1e-15);
  EXPECT_NEAR(g[(ci - 3) * M + cj + 5], g[(ci + 3) * M + cj - 5], 1e-15); // symmetric
  // σ in metres for A = π σx σy.
  EXPECT_NEAR(vp.sigma_x_m(), 17.0 / 4.0 * 3e-4, 1e-15);
  EXPECT_NEAR(vp.sigma_y_m(), 63.0 / 4.0 * 8e-5, 1e-15);
}

TEST(VirtualProbe, MotionIsSTimesHandlerDisplacementAndClampsAtTheBorder) {
  const auto map = test::linear_strain_map(0.01f);
  VirtualProbe vp(VirtualProbeParams{}, GridGeometry::of(map), 0.03);
  // S: pixels per metre. Lateral: 1 line per 0.3 mm; axial: 1 sample per 0.02 mm.
  EXPECT_NEAR(vp.s_x(), 1.0 / 3e-4, 1e-9);
  EXPECT_NEAR(vp.s_y(), 1.0 / 2e-5, 1e-9);
  vp.start(30.0, 800.0);
  vp.move(0.003, -0.002); // 3 mm and −2 mm
  EXPECT_NEAR(vp.u_c(), 30.0 + 10.0, 1e-9);
  EXPECT_NEAR(vp.v_c(), 800.0 - 100.0, 1e-9);
  // Far outside: the whole ROI stays on the grid.
  vp.move(1.0, 1.0);
  EXPECT_EQ(vp.i0() + vp.roi_lines(), map.lines);
  EXPECT_EQ(vp.j0() + vp.roi_samples(), map.samples);
  EXPECT_NEAR(vp.u_c(), 63.0 - 8.0, 1e-9);
  vp.move(-1.0, -1.0);
  EXPECT_EQ(vp.i0(), 0);
  EXPECT_EQ(vp.j0(), 0);
  EXPECT_NEAR(vp.v_c(), 20.0 + 4.0 * 31.0, 1e-9);
  // A NaN displacement never moves the ROI off the grid.
  vp.move(std::numeric_limits<double>::quiet_NaN(), 0.0);
  EXPECT_GE(vp.i0(), 0);
  EXPECT_LE(vp.i0() + vp.roi_lines(), map.lines);
}

TEST(VirtualProbe, ConvexLateralScaleUsesTheArcAtDepth) {
  io::ProbeGeometry g; // paper's convex probe
  io::FloatMap m(g, 128, 300);
  const double depth = 0.05;
  const VirtualProbe vp(VirtualProbeParams{}, GridGeometry::of(m), depth);
  EXPECT_NEAR(vp.s_x(), 1.0 / (0.01068 * (0.0398 + depth)), 1e-9);
  EXPECT_NEAR(g.line_spacing_m(depth), 0.01068 * 0.0898, 1e-15);
}

TEST(VirtualProbe, WeightedMeanExcludesInvalidAndLowConfidenceSamples) {
  auto map = test::linear_strain_map(0.0f);
  // Strain varies linearly across the ROI: the symmetric mask's weighted
  // mean is the centre value.
  for (int i = 0; i < map.lines; ++i) {
    for (int j = 0; j < map.samples; ++j) {
      map.at(i, j) = static_cast<float>(0.01 + 1e-4 * (i - 32) + 2e-5 * (j - 200));
    }
  }
  VirtualProbe vp(VirtualProbeParams{}, GridGeometry::of(map), 0.03);
  vp.set_centre(32.0, 20.0 + 4.0 * 200.0);
  auto r = vp.strain(map, nullptr);
  ASSERT_TRUE(r.valid);
  EXPECT_NEAR(r.mean, 0.01, 1e-7);
  EXPECT_NEAR(r.valid_weight, vp.mask_sum(), 1e-9);
  // A NaN and a low-confidence block with a wrong value: both excluded.
  auto conf = map;
  std::fill(conf.data.begin(), conf.data.end(), 0.95f);
  for (int i = vp.i0(); i < vp.i0() + 4; ++i) {
    for (int j = vp.j0(); j < vp.j0() + vp.roi_samples(); ++j) {
      map.at(i, j) = std::numeric_limits<float>::quiet_NaN();
    }
  }
  for (int i = vp.i0() + vp.roi_lines() - 4; i < vp.i0() + vp.roi_lines(); ++i) {
    for (int j = vp.j0(); j < vp.j0() + vp.roi_samples(); ++j) {
      map.at(i, j) = 5.0f;
      conf.at(i, j) = 0.1f;
    }
  }
  r = vp.strain(map, &conf);
  ASSERT_TRUE(r.valid);
  EXPECT_LT(r.valid_weight, vp.mask_sum());
  EXPECT_GT(r.mean, 0.0);
  EXPECT_LT(r.mean, 0.0105); // the remaining lines are left of centre or central
  // Without the confidence map the wrong block is used.
  EXPECT_GT(vp.strain(map, nullptr).mean, 0.1);
}

TEST(VirtualProbe, PlainMeanIsTheBiasedPaperForm) {
  const auto map = test::linear_strain_map(0.02f);
  VirtualProbeParams p;
  p.plain_mean = true;
  const VirtualProbe vp(p, GridGeometry::of(map), 0.03);
  const auto r = vp.strain(map, nullptr);
  ASSERT_TRUE(r.valid);
  const double n = vp.roi_lines() * vp.roi_samples();
  EXPECT_NEAR(r.mean, 0.02 * vp.mask_sum() / n, 1e-9);
  EXPECT_LT(r.mean, 0.02 * 0.7); // the mask's mean biases it low
}

TEST(VirtualProbe, TooFewValidSamplesMeansNoValidStrain) {
  auto map = test::linear_strain_map(std::numeric_limits<float>::quiet_NaN());
  const VirtualProbe vp(VirtualProbeParams{}, GridGeometry::of(map), 0.03);
  EXPECT_FALSE(vp.strain(map, nullptr).valid);
  // A map of another grid is refused.
  const auto other = test::linear_strain_map(0.01f);
  auto shifted = other;
  shifted.offset[1] = 24.0;
  EXPECT_FALSE(vp.strain(shifted, nullptr).valid);
}

TEST(VirtualProbe, RejectsAnRoiLargerThanTheGrid) {
  const auto map = test::linear_strain_map(0.01f);
  VirtualProbeParams p;
  p.roi_width_m = 0.05; // 167 lines > 64
  EXPECT_THROW(VirtualProbe(p, GridGeometry::of(map), 0.03), std::invalid_argument);
  p = {};
  p.roi_height_m = -1.0;
  EXPECT_THROW(VirtualProbe(p, GridGeometry::of(map), 0.03), std::invalid_argument);
}

TEST(ReferenceStrain, MeanOfValidValues) {
  auto map = test::linear_strain_map(0.01f);
  map.at(3, 4) = std::numeric_limits<float>::quiet_NaN();
  map.at(0, 0) = 0.03f;
  const double n = 64.0 * 400.0 - 1.0;
  EXPECT_NEAR(haptics::reference_strain(map), (0.01 * (n - 1.0) + 0.03) / n, 1e-9);
  EXPECT_NEAR(haptics::reference_strain(map, 10, 10, 5, 5), 0.01, 1e-9);
  EXPECT_TRUE(std::isnan(haptics::reference_strain(map, 60, 0, 10, 10)));
}

TEST(Stiffness, StrainRatioAndEq17) {
  const haptics::StiffnessParams p;
  const double A = std::numbers::pi * 1.25e-3 * 1.25e-3;
  // Eq. (17): k = A E / L (a few N/m in SI units, as DESIGN.md notes).
  EXPECT_NEAR(haptics::eq17_stiffness(A, 3000.0, 0.01), A * 3000.0 / 0.01, 1e-15);
  EXPECT_LT(haptics::eq17_stiffness(A, 3000.0, 0.01), 5.0);
  // Same strain as the reference: E_ref, k_reference.
  auto s = haptics::stiffness_from_strain(p, A, 0.01, 0.01);
  ASSERT_TRUE(s.valid);
  EXPECT_NEAR(s.modulus_Pa, 3000.0, 1e-9);
  EXPECT_NEAR(s.k_render_N_per_m, p.k_reference_N_per_m, 1e-9);
  // Three times less strain: three times stiffer.
  s = haptics::stiffness_from_strain(p, A, 0.01 / 3.0, 0.01);
  EXPECT_NEAR(s.modulus_Pa, 9000.0, 1e-6);
  EXPECT_NEAR(s.k_render_N_per_m, 3.0 * p.k_reference_N_per_m, 1e-6);
  // Clamped into the device range.
  EXPECT_DOUBLE_EQ(haptics::stiffness_from_strain(p, A, 1e-4, 0.01).k_render_N_per_m, p.k_max_N_per_m);
  EXPECT_DOUBLE_EQ(haptics::stiffness_from_strain(p, A, 0.5, 0.01).k_render_N_per_m, p.k_min_N_per_m);
  // While the palpation unloads both strains are negative: the same modulus ratio.
  const auto unloading = haptics::stiffness_from_strain(p, A, -0.01 / 3.0, -0.01);
  ASSERT_TRUE(unloading.valid);
  EXPECT_NEAR(unloading.modulus_Pa, 9000.0, 1e-6);
  EXPECT_NEAR(unloading.k_render_N_per_m, 3.0 * p.k_reference_N_per_m, 1e-6);
  // No estimate from strains of opposite signs, zero or NaN strain.
  EXPECT_FALSE(haptics::stiffness_from_strain(p, A, -0.01, 0.01).valid);
  EXPECT_FALSE(haptics::stiffness_from_strain(p, A, 0.01, -0.01).valid);
  EXPECT_FALSE(haptics::stiffness_from_strain(p, A, 0.01, 0.0).valid);
  EXPECT_FALSE(haptics::stiffness_from_strain(p, A, std::nan(""), 0.01).valid);
  // The literal Eq. (14)-(17): sub-millinewton, and larger for softer tissue.
  const double f_soft = haptics::eq14_17_force(A, 3000.0, 0.01, 0.02);
  const double f_stiff = haptics::eq14_17_force(A, 3000.0, 0.01, 0.005);
  EXPECT_LT(std::abs(f_soft), 1e-3);
  EXPECT_GT(std::abs(f_soft), std::abs(f_stiff));
  EXPECT_NEAR(f_soft, -A * 3000.0 * 0.02, 1e-15);
}

namespace {
struct Bench {
  io::FloatMap soft = test::linear_strain_map(0.01f);
  io::FloatMap stiff = test::linear_strain_map(0.0025f); // 4x stiffer than the reference
  haptics::HapticRenderer r{haptics::RendererParams{}, haptics::StiffnessParams{}, VirtualProbeParams{},
                            GridGeometry::of(soft), 0.03};
  haptics::Elastogram frame(const io::FloatMap& m, double t) const { return {&m, nullptr, 0.01, t, 1}; }
  /// One tick with a fresh elastogram `m` (ε_ref = 1 %) stamped now.
  const haptics::HapticOutput& tick(const haptics::HapticInput& in, const io::FloatMap& m) {
    const haptics::Elastogram e = frame(m, in.t_s);
    return r.tick(in, &e);
  }
};
} // namespace

TEST(HapticRenderer, StifferTissueGivesAStifferSpringAndMoreForce) {
  const auto steady_force = [](bool stiff) {
    Bench b;
    b.r.start(32.0, 800.0);
    const io::FloatMap& m = stiff ? b.stiff : b.soft;
    haptics::HapticOutput out;
    for (int k = 0; k < 2000; ++k) {
      const double t = 1e-3 * k;
      out = b.tick({t, 0.0, 0.0, -0.005}, m); // 5 mm push
    }
    return out;
  };
  const auto soft = steady_force(false);
  const auto stiff = steady_force(true);
  EXPECT_EQ(soft.status, haptics::HapticStatus::ok);
  // Tolerances: the maps hold float strain (relative precision 6e-8).
  EXPECT_NEAR(soft.k_rendered_N_per_m, 300.0, 1e-4);
  EXPECT_NEAR(stiff.k_rendered_N_per_m, 1200.0, 1e-4);
  EXPECT_NEAR(soft.fz_N, 1.5, 1e-6); // 300 N/m × 5 mm
  EXPECT_NEAR(stiff.fz_N, 6.0, 1e-6);
  // No push, no force.
  Bench b;
  b.r.start(32.0, 800.0);
  haptics::HapticOutput out;
  for (int k = 0; k < 1000; ++k) {
    out = b.tick({1e-3 * k, 0.0, 0.0, 0.004}, b.stiff);
  }
  EXPECT_EQ(out.fz_N, 0.0);
}

TEST(HapticRenderer, PaperLiteralForceIsSubMillinewtonAndGrowsWithSoftness) {
  const auto literal = [](float strain) {
    haptics::RendererParams rp;
    rp.paper_literal_force = true;
    const auto m = test::linear_strain_map(strain);
    haptics::HapticRenderer r(rp, haptics::StiffnessParams{}, VirtualProbeParams{}, GridGeometry::of(m),
                              0.03);
    r.start(32.0, 800.0);
    double f = 0.0;
    for (int k = 0; k < 1000; ++k) {
      const haptics::Elastogram e{&m, nullptr, 0.01, 1e-3 * k, 1};
      f = r.tick({1e-3 * k, 0.0, 0.0, -0.005}, &e).fz_N;
    }
    const double A = std::numbers::pi * r.probe().sigma_x_m() * r.probe().sigma_y_m();
    EXPECT_NEAR(f, A * 3000.0 * strain, 1e-9); // |Eq. (14)-(16)| = A E ε
    return f;
  };
  const double soft = literal(0.02f);
  const double stiff = literal(0.005f);
  EXPECT_GT(soft, stiff);
  EXPECT_LT(soft, 1e-3);
}

TEST(HapticRenderer, ForceIsSaturatedAtTheDeviceLimit) {
  Bench b;
  b.r.start(32.0, 800.0);
  haptics::HapticOutput out;
  for (int k = 0; k < 3000; ++k) {
    out = b.tick({1e-3 * k, 0.0, 0.0, -0.03}, b.stiff); // 1200 N/m × 3 cm = 36 N
  }
  EXPECT_DOUBLE_EQ(out.fz_N, 8.5);
}

namespace {
struct StepRun {
  double max_step_N = 0.0;
  double min_energy_J = 0.0;
};
// A step in the elastogram (soft → 4x stiffer at t = 2 s) while the hand
// oscillates between 2 and 10 mm of push: stiffening a compressed spring
// injects ½ Δk p² (≈ 16 mJ here) unless the passivity controller dissipates it.
StepRun elastogram_step(double alpha_max) {
  haptics::RendererParams rp;
  rp.max_damping_N_s_per_m = alpha_max;
  const auto soft = test::linear_strain_map(0.01f);
  const auto stiff = test::linear_strain_map(0.0025f);
  haptics::HapticRenderer r(rp, haptics::StiffnessParams{}, VirtualProbeParams{}, GridGeometry::of(soft),
                            0.03);
  r.start(32.0, 800.0);
  StepRun run;
  double f_prev = 0.0;
  for (int k = 0; k < 6000; ++k) {
    const double t = 1e-3 * k;
    const double z = -0.006 - 0.004 * std::sin(2.0 * std::numbers::pi * 1.3 * t);
    const haptics::Elastogram e{k >= 2000 ? &stiff : &soft, nullptr, 0.01, t, 1};
    const auto& out = r.tick({t, 0.0, 0.0, z}, &e);
    run.max_step_N = std::max(run.max_step_N, std::abs(out.fz_N - f_prev));
    f_prev = out.fz_N;
    run.min_energy_J = std::min(run.min_energy_J, out.energy_J);
  }
  return run;
}
} // namespace

TEST(HapticRenderer, ElastogramStepIsRateLimitedAndPassive) {
  const haptics::RendererParams rp;
  const StepRun with = elastogram_step(rp.max_damping_N_s_per_m);
  EXPECT_LE(with.max_step_N, rp.max_force_step_N + 1e-12);
  // Stated tolerance: 1 mJ, the energy of one tick's overdraw at this speed.
  EXPECT_GT(with.min_energy_J, -1e-3);
  // Without the passivity controller the same step is clearly active.
  const StepRun without = elastogram_step(0.0);
  EXPECT_LT(without.min_energy_J, -10e-3);
}

TEST(HapticRenderer, StaleOrInvalidElastogramFadesTheForceToZero) {
  for (int which = 0; which < 3; ++which) {
    Bench b;
    const haptics::RendererParams rp;
    b.r.start(32.0, 800.0);
    auto nan_map = test::linear_strain_map(std::numeric_limits<float>::quiet_NaN());
    double f = 0.0;
    for (int k = 0; k < 1500; ++k) {
      f = b.tick({1e-3 * k, 0.0, 0.0, -0.005}, b.soft).fz_N;
    }
    ASSERT_NEAR(f, 1.5, 1e-5);
    double prev = f;
    haptics::HapticOutput out;
    const haptics::Elastogram stale = b.frame(b.soft, 1.5); // its timestamp stops advancing
    for (int k = 1500; k < 2500; ++k) {
      const double t = 1e-3 * k;
      const haptics::Elastogram nan_frame = b.frame(nan_map, t);
      const haptics::Elastogram* e = which == 0 ? &stale : which == 1 ? &nan_frame : nullptr;
      out = b.r.tick({t, 0.0, 0.0, -0.005}, e);
      ASSERT_LE(out.fz_N, prev + 1e-12) << "t=" << t; // monotonic fade
      ASSERT_LE(prev - out.fz_N, rp.max_force_step_N + 1e-12);
      prev = out.fz_N;
    }
    EXPECT_EQ(out.fz_N, 0.0) << which;
    EXPECT_EQ(out.status,
              which == 1 ? haptics::HapticStatus::no_valid_strain : haptics::HapticStatus::stale_elastogram);
  }
}

TEST(HapticRenderer, NonFiniteHandlerInputNeverReachesTheDevice) {
  Bench b;
  b.r.start(32.0, 800.0);
  for (int k = 0; k < 1000; ++k) {
    (void)b.tick({1e-3 * k, 0.0, 0.0, -0.005}, b.soft);
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int k = 1000; k < 1400; ++k) {
    const auto& out = b.tick({1e-3 * k, nan, 0.0, -std::numeric_limits<double>::infinity()}, b.soft);
    ASSERT_TRUE(std::isfinite(out.fz_N));
    EXPECT_EQ(out.status, haptics::HapticStatus::invalid_input);
  }
  EXPECT_EQ(b.r.last().fz_N, 0.0);
}

TEST(HapticRenderer, MovingTheRoiOverAStiffInclusionRaisesTheForce) {
  auto map = test::linear_strain_map(0.01f);
  for (int i = 40; i < 64; ++i) { // right part of the image: 4x stiffer
    for (int j = 0; j < map.samples; ++j) {
      map.at(i, j) = 0.0025f;
    }
  }
  haptics::HapticRenderer r(haptics::RendererParams{}, haptics::StiffnessParams{}, VirtualProbeParams{},
                            GridGeometry::of(map), 0.03);
  r.start(16.0, 800.0);
  double f_left = 0.0, f_right = 0.0;
  for (int k = 0; k < 4000; ++k) {
    const double t = 1e-3 * k;
    const double hx = k < 2000 ? 0.0 : 0.011; // 11 mm = 36.7 lines to the right
    const haptics::Elastogram e{&map, nullptr, 0.01, t, 1};
    const double f = r.tick({t, hx, 0.0, -0.004}, &e).fz_N;
    (k < 2000 ? f_left : f_right) = f;
  }
  EXPECT_NEAR(f_left, 300.0 * 0.004, 1e-6);
  EXPECT_NEAR(f_right, 1200.0 * 0.004, 1e-6);
  EXPECT_NEAR(r.last().roi_u, 16.0 + 0.011 / 3e-4, 1e-9);
}

TEST(HapticRenderer, TickDoesNotAllocate) {
  Bench b;
  b.r.start(32.0, 800.0);
  double sink = 0.0;
  const palpa::test::AllocationCounter counter;
  for (int k = 0; k < 5000; ++k) {
    const double t = 1e-3 * k;
    sink += b.tick({t, 1e-3 * std::sin(t), 0.0, -0.005}, k % 50 < 25 ? b.soft : b.stiff).fz_N;
  }
  EXPECT_EQ(counter.count(), 0u);
  EXPECT_TRUE(std::isfinite(sink));
}

TEST(RendererParams, RejectBadValuesByName) {
  haptics::RendererParams p;
  p.max_force_step_N = 0.0;
  try {
    p.validate();
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("max_force_step_N"), std::string::npos);
  }
  haptics::StiffnessParams s;
  s.k_reference_N_per_m = 1e5; // above k_max
  EXPECT_THROW(s.validate(), std::invalid_argument);
}

// ---- the modulus law (issue 15 item 3) --------------------------------------

namespace {

/// A Young's modulus map on the test grid, E = e0 + per_line·i + per_cell·j (Pa).
io::FloatMap modulus_map(double e0, double per_line, double per_cell) {
  io::FloatMap m = test::linear_strain_map(0.0f);
  for (int i = 0; i < m.lines; ++i) {
    for (int j = 0; j < m.samples; ++j) {
      m.at(i, j) = static_cast<float>(e0 + per_line * i + per_cell * j);
    }
  }
  return m;
}

haptics::StiffnessParams modulus_law() {
  haptics::StiffnessParams s;
  s.law = haptics::RenderLaw::modulus;
  return s;
}

/// 2 s of ticks at a fixed ROI and push with `e` restamped every tick.
haptics::HapticOutput settle(haptics::HapticRenderer& r, haptics::Elastogram e, double push_m) {
  haptics::HapticOutput out;
  for (int k = 0; k < 2000; ++k) {
    const double t = 1e-3 * k;
    e.timestamp_s = t;
    e.modulus_timestamp_s = t;
    out = r.tick({t, 0.0, 0.0, -push_m}, &e);
  }
  return out;
}

} // namespace

TEST(Stiffness, ModulusLawIsTheGainTimesKpaInTheDeviceRange) {
  const haptics::StiffnessParams p = modulus_law();
  ASSERT_DOUBLE_EQ(p.k_per_kPa, 6.25); // the documented default
  const double A = 1e-5;
  const auto k = haptics::stiffness_from_modulus(p, A, 40e3);
  ASSERT_TRUE(k.valid);
  EXPECT_DOUBLE_EQ(k.k_render_N_per_m, 250.0);             // 6.25 N/m per kPa × 40 kPa
  EXPECT_DOUBLE_EQ(k.k_physical_N_per_m, A * 40e3 / 0.01); // Eq. (17) with E_roi
  EXPECT_DOUBLE_EQ(haptics::stiffness_from_modulus(p, A, 120e3).k_render_N_per_m, 750.0);
  EXPECT_DOUBLE_EQ(haptics::stiffness_from_modulus(p, A, 1e3).k_render_N_per_m, 50.0);   // k_min
  EXPECT_DOUBLE_EQ(haptics::stiffness_from_modulus(p, A, 1e6).k_render_N_per_m, 2500.0); // k_max
  for (const double bad : {0.0, -5e3, std::numeric_limits<double>::quiet_NaN()}) {
    EXPECT_FALSE(haptics::stiffness_from_modulus(p, A, bad).valid) << bad;
  }
  haptics::StiffnessParams q = p;
  q.k_per_kPa = 0.0;
  EXPECT_THROW(q.validate(), std::invalid_argument);
}

TEST(HapticRenderer, ModulusLawRendersTheRoiModulusInKpa) {
  // E linear in both grid directions: the symmetric mask's weighted mean is
  // E at the ROI's centre cell, so the spring is 6.25 N/m per kPa of it.
  const io::FloatMap strain = test::linear_strain_map(0.01f);
  const io::FloatMap modulus = modulus_map(30e3, 100.0, 50.0);
  haptics::Elastogram e{&strain, nullptr, 0.01, 0.0, 1};
  e.modulus = &modulus;
  struct Case {
    double u, v;
    int i, j; // the ROI's centre cell: i = u, j = (v − 20) / 4
  };
  for (const Case c : {Case{32.0, 800.0, 32, 195}, Case{10.0, 400.0, 10, 95}}) {
    haptics::HapticRenderer r(haptics::RendererParams{}, modulus_law(), VirtualProbeParams{},
                              GridGeometry::of(strain), 0.03);
    r.start(c.u, c.v);
    const auto out = settle(r, e, 0.005);
    const double e_c = 30e3 + 100.0 * c.i + 50.0 * c.j;
    EXPECT_EQ(out.status, haptics::HapticStatus::ok);
    EXPECT_NEAR(out.roi_modulus_Pa, e_c, 1e-6 * e_c);
    EXPECT_NEAR(out.k_rendered_N_per_m, 6.25e-3 * e_c, 1e-5);
    EXPECT_NEAR(out.fz_N, 6.25e-3 * e_c * 0.005, 1e-6);
    EXPECT_NEAR(out.k_strain_N_per_m, 300.0, 1e-4); // the strain-ratio target, reported beside
  }
}

TEST(HapticRenderer, ModulusLawHasNoDepthBiasWhereTheStrainRatioHasOne) {
  // Uniform 40 kPa under a stress that decays with depth, σ(j) = 2 kPa /
  // (1 + j/100): the strain falls 2.7-fold from j = 50 to j = 300, so the
  // strain ratio renders the same tissue ~2.7 times stiffer deep; the
  // modulus law renders 250 N/m at both depths.
  io::FloatMap strain = test::linear_strain_map(0.0f);
  for (int i = 0; i < strain.lines; ++i) {
    for (int j = 0; j < strain.samples; ++j) {
      strain.at(i, j) = static_cast<float>(2e3 / (1.0 + j / 100.0) / 40e3);
    }
  }
  const io::FloatMap modulus = modulus_map(40e3, 0.0, 0.0);
  haptics::Elastogram e{&strain, nullptr, haptics::reference_strain(strain), 0.0, 1};
  e.modulus = &modulus;
  const auto at_cell = [&](int j) {
    haptics::HapticRenderer r(haptics::RendererParams{}, modulus_law(), VirtualProbeParams{},
                              GridGeometry::of(strain), 0.03);
    r.start(32.0, 20.0 + 4.0 * j);
    return settle(r, e, 0.005);
  };
  const auto shallow = at_cell(50);
  const auto deep = at_cell(300);
  EXPECT_NEAR(shallow.k_rendered_N_per_m, 250.0, 1e-6);
  EXPECT_NEAR(deep.k_rendered_N_per_m, 250.0, 1e-6);
  EXPECT_NEAR(shallow.fz_N, deep.fz_N, 1e-9);
  const double strain_ratio = deep.k_strain_N_per_m / shallow.k_strain_N_per_m;
  EXPECT_NEAR(strain_ratio, (1.0 + 300 / 100.0) / (1.0 + 50 / 100.0), 0.02);
}

TEST(HapticRenderer, ModulusLawFadesWithoutAFreshModulusMap) {
  const io::FloatMap strain = test::linear_strain_map(0.01f);
  const io::FloatMap modulus = modulus_map(40e3, 0.0, 0.0);
  haptics::HapticRenderer r(haptics::RendererParams{}, modulus_law(), VirtualProbeParams{},
                            GridGeometry::of(strain), 0.03);
  r.start(32.0, 800.0);
  haptics::Elastogram e{&strain, nullptr, 0.01, 0.0, 1};
  e.modulus = &modulus;
  EXPECT_NEAR(settle(r, e, 0.005).fz_N, 1.25, 1e-6);
  // The strain stays fresh but no modulus map: the force fades to zero.
  haptics::HapticOutput out;
  for (int k = 2000; k < 3000; ++k) {
    const double t = 1e-3 * k;
    const haptics::Elastogram only_strain{&strain, nullptr, 0.01, t, 1};
    out = r.tick({t, 0.0, 0.0, -0.005}, &only_strain);
  }
  EXPECT_EQ(out.status, haptics::HapticStatus::stale_elastogram);
  EXPECT_EQ(out.fz_N, 0.0);
  // A map older than modulus_stale_after_s (2 s) fades it as well.
  haptics::HapticRenderer r2(haptics::RendererParams{}, modulus_law(), VirtualProbeParams{},
                             GridGeometry::of(strain), 0.03);
  r2.start(32.0, 800.0);
  for (int k = 0; k < 1000; ++k) {
    const double t = 3.0 + 1e-3 * k;
    haptics::Elastogram old{&strain, nullptr, 0.01, t, 1};
    old.modulus = &modulus;
    old.modulus_timestamp_s = 0.5;
    out = r2.tick({t, 0.0, 0.0, -0.005}, &old);
  }
  EXPECT_EQ(out.status, haptics::HapticStatus::stale_elastogram);
  EXPECT_EQ(out.fz_N, 0.0);
}

TEST(HapticRenderer, ModulusLawTickDoesNotAllocate) {
  const io::FloatMap strain = test::linear_strain_map(0.01f);
  const io::FloatMap soft = modulus_map(40e3, 0.0, 0.0);
  const io::FloatMap stiff = modulus_map(160e3, 0.0, 0.0);
  haptics::HapticRenderer r(haptics::RendererParams{}, modulus_law(), VirtualProbeParams{},
                            GridGeometry::of(strain), 0.03);
  r.start(32.0, 800.0);
  double sink = 0.0;
  const palpa::test::AllocationCounter counter;
  for (int k = 0; k < 5000; ++k) {
    const double t = 1e-3 * k;
    haptics::Elastogram e{&strain, nullptr, 0.01, t, 1};
    e.modulus = k % 500 < 250 ? &soft : &stiff;
    e.modulus_timestamp_s = t;
    sink += r.tick({t, 1e-3 * std::sin(t), 0.0, -0.005}, &e).fz_N;
  }
  EXPECT_EQ(counter.count(), 0u);
  EXPECT_TRUE(std::isfinite(sink));
}

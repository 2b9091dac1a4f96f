// Modulus reconstruction (issue 15) on simulated phantoms with known moduli.
// The data come from the simulator (sim::ContactSolver on the phantom's
// section, 2.5 mm Q4 mesh aligned to the block, moduli averaged from 3x3
// sub-samples per element, its axial strain as imaged in the deformed tissue,
// modulus_cases.hpp imaged_strain_map); the reconstruction runs on its own 2.6 mm mesh whose nodes do not
// coincide with the simulator's (no inverse crime: another discretisation of
// the geometry and of the moduli). Bars: background within 10 % of its
// true modulus (also in bands at 2 cm and 6 cm depth), each inclusion's
// interior median within 20 %, on every phantom. (Before the contact-state
// fit, modulus.hpp "Contact edge", the 2 cm band missed 10 % in three of the
// six: -14 %, -15 %, -14 %, the two meshes' contact edges a node apart.)
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "modulus_cases.hpp"

namespace palpa::mechanics {
namespace {

using namespace cases;

// The strain under a convex probe decays with depth (the bias the
// reconstruction removes): in a homogeneous block the strain at 6 cm is
// well below the strain at 2 cm, the reconstructed modulus is not.
TEST(Modulus, HomogeneousBlockIsUniformAtTheTrueModulusWhereTheStrainDecaysWithDepth) {
  const Scene scene = homogeneous_scene();
  const Case c = make_case(scene.phantom, scene.d_pre_m, scene.d_step_m);
  const ModulusParams p = params_for(c.sc);
  ModulusWorkspace ws(p, imaging_for(c), c.strain);
  ASSERT_EQ(reconstruct(p, ws, c.strain, c.force_pre_N, c.force_increment_N), ModulusStatus::ok);
  const int mid = c.strain.lines / 2;
  const auto at_depth = [&](double depth_m) {
    return static_cast<int>(depth_m / (c.strain.spacing[1] * c.strain.geometry.axial_resolution_m));
  };
  const double s2 = c.strain.at(mid, at_depth(0.02));
  const double s6 = c.strain.at(mid, at_depth(0.06));
  std::printf("strain at 2 cm %.3e, at 6 cm %.3e (ratio %.2f)\n", s2, s6, s2 / s6);
  EXPECT_GT(s2, 1.5 * s6);
  expect_bars(scene.name, c, ws.modulus);
  // The updates stay small (median |log factor| < 5 % per iteration).
  ASSERT_EQ(ws.update_history.size(), static_cast<std::size_t>(p.iterations));
  EXPECT_LT(ws.update_history.back(), 0.05);
}

// Seeded random phantoms (modulus_cases.hpp).
TEST(Modulus, SeededPhantomsMeetTheBarsAtTwoAndSixCentimetres) {
  for (const Scene& scene : seeded_scenes()) {
    const Case c = make_case(scene.phantom, scene.d_pre_m, scene.d_step_m);
    const ModulusParams p = params_for(c.sc);
    ModulusWorkspace ws(p, imaging_for(c), c.strain);
    ASSERT_EQ(reconstruct(p, ws, c.strain, c.force_pre_N, c.force_increment_N), ModulusStatus::ok);
    expect_bars(scene.name, c, ws.modulus);
  }
}

TEST(Modulus, PaperPhantomMeetsTheBars) {
  const Scene scene = paper_scene();
  const Case c = make_case(scene.phantom, scene.d_pre_m, scene.d_step_m);
  const ModulusParams p = params_for(c.sc);
  ModulusWorkspace ws(p, imaging_for(c), c.strain);
  ASSERT_EQ(reconstruct(p, ws, c.strain, c.force_pre_N, c.force_increment_N), ModulusStatus::ok);
  expect_bars(scene.name, c, ws.modulus);
}

// The force fixes the scale: the same strain with twice the force is twice
// the modulus; an unloading pair (negative strain, negative ΔF) gives the
// same map as the loading one.
TEST(Modulus, ScaleFollowsTheForceAndTheSignOfTheIncrement) {
  sim::Phantom ph;
  ph.background_modulus_pa = 25e3;
  ph.inclusions = {sphere(0.0, 0.035, 0.008, 100e3)};
  const Case c = make_case(ph, 0.005, 0.0002);
  const ModulusParams p = params_for(c.sc);
  ModulusWorkspace a(p, imaging_for(c), c.strain);
  ModulusWorkspace b(p, imaging_for(c), c.strain);
  ASSERT_EQ(reconstruct(p, a, c.strain, c.force_pre_N, c.force_increment_N), ModulusStatus::ok);
  // Twice the force on the same strain: twice the moduli give the same
  // indentations and contact set (linear elasticity), so exactly twice.
  ASSERT_EQ(reconstruct(p, b, c.strain, 2.0 * c.force_pre_N, 2.0 * c.force_increment_N), ModulusStatus::ok);
  const Accuracy ea = evaluate(c, a.modulus);
  const Accuracy eb = evaluate(c, b.modulus);
  EXPECT_NEAR((1.0 + eb.background_err) / (1.0 + ea.background_err), 2.0, 0.02);
  io::FloatMap negative = c.strain;
  for (auto& v : negative.data) {
    v = -v;
  }
  ModulusWorkspace u(p, imaging_for(c), c.strain);
  ASSERT_EQ(reconstruct(p, u, negative, c.force_pre_N + c.force_increment_N, -c.force_increment_N),
            ModulusStatus::ok);
  const Accuracy eu = evaluate(c, u.modulus);
  EXPECT_NEAR(eu.background_err, ea.background_err, 0.03);
  EXPECT_NEAR(eu.inclusion_err[0], ea.inclusion_err[0], 0.05);
}

TEST(Modulus, BadInputsGiveStatusesAndBadParamsThrow) {
  sim::Phantom ph;
  const Case c = make_case(ph, 0.005, 0.0002);
  const ModulusParams p = params_for(c.sc);
  ModulusWorkspace ws(p, imaging_for(c), c.strain);
  EXPECT_EQ(reconstruct(p, ws, c.strain, c.force_pre_N, 0.0), ModulusStatus::invalid_force);
  EXPECT_EQ(reconstruct(p, ws, c.strain, std::nan(""), 1.0), ModulusStatus::invalid_force);
  io::FloatMap small(c.strain.geometry, 4, 4);
  EXPECT_EQ(reconstruct(p, ws, small, c.force_pre_N, 1.0), ModulusStatus::size_mismatch);
  io::FloatMap all_nan = c.strain;
  std::fill(all_nan.data.begin(), all_nan.data.end(), std::nanf(""));
  EXPECT_EQ(reconstruct(p, ws, all_nan, c.force_pre_N, 1.0), ModulusStatus::no_valid_strain);
  ModulusParams bad = p;
  bad.poisson_ratio = 0.5;
  EXPECT_THROW(ModulusWorkspace(bad, imaging_for(c), c.strain), std::invalid_argument);
  bad = p;
  bad.domain_x_max_m = 0.01; // inside the probe face
  EXPECT_THROW(ModulusWorkspace(bad, imaging_for(c), c.strain), std::invalid_argument);
  ImagingGeometry linear = imaging_for(c);
  linear.probe.convex = false;
  EXPECT_THROW(ModulusWorkspace(p, linear, c.strain), std::invalid_argument);
}

} // namespace
} // namespace palpa::mechanics

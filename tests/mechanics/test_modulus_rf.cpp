// Modulus reconstruction (issue 15) from RF-estimated strain: the real
// pipeline on simulated phantoms with known moduli. The simulator deforms
// its seeded scatterers by its FEM (2.5 mm mesh) and synthesises the pre and
// post RF frames (sim/rf.hpp: 4.5 MHz, 60 % bandwidth, 30 dB SNR); the
// elastography estimates the axial strain from them (elasto/estimator.hpp,
// the two-pass estimate `palpa modulus` runs); the reconstruction runs on
// its own 2.6 mm mesh with the simulator's forces. The same bars as from the
// FEM strain (modulus_cases.hpp): background within 10 % (also at 2 cm and
// 6 cm depth), each inclusion's interior median within 20 %.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "modulus_cases.hpp"
#include "palpa/elasto/estimator.hpp"
#include "palpa/sim/rf.hpp"

namespace palpa::mechanics {
namespace {

using namespace cases;

// The scene's pair through RF synthesis and the strain estimator; forces
// and scenario as make_case's.
Case rf_case(const Scene& scene) {
  Case c = make_case(scene.phantom, scene.d_pre_m, scene.d_step_m);
  sim::RfSimulator rf(c.sc);
  io::RfFrame pre = rf.make_frame();
  io::RfFrame post = rf.make_frame();
  EXPECT_TRUE(rf.synthesize(c.solution, probe_at(scene.d_pre_m), 0.0, 1, pre));
  EXPECT_TRUE(rf.synthesize(c.solution, probe_at(scene.d_pre_m + scene.d_step_m), 0.025, 2, post));
  const elasto::EstimatorParams ep;
  elasto::Workspace ews(ep, pre.geometry, pre.lines, pre.samples);
  EXPECT_EQ(elasto::estimate_two_pass(ep, ews, pre, post, elasto::full_region(ews)), elasto::Status::ok);
  c.strain = ews.strain;
  return c;
}

void reconstruct_and_check(const Scene& scene) {
  const Case c = rf_case(scene);
  const ModulusParams p = params_for(c.sc);
  ModulusWorkspace ws(p, imaging_for(c), c.strain);
  ASSERT_EQ(reconstruct(p, ws, c.strain, c.force_pre_N, c.force_increment_N), ModulusStatus::ok);
  expect_bars(scene.name + " (RF strain)", c, ws.modulus);
}

// Median of a / b over the valid pixels within ±1.5 mm of `depth_m` below
// the undeformed surface (pixel positions of c).
double band_ratio(const Case& c, const io::FloatMap& a, const io::FloatMap& b, double depth_m) {
  std::vector<double> r;
  for (int i = 0; i < a.lines; ++i) {
    for (int j = 0; j < a.samples; ++j) {
      if (std::isfinite(a.at(i, j)) && std::isfinite(b.at(i, j)) &&
          std::abs(pixel_ph(c, a, i, j).y() - depth_m) < 0.0015) {
        r.push_back(a.at(i, j) / b.at(i, j));
      }
    }
  }
  return median(r);
}

// What the elastography measures is the FEM's strain in the deformed
// configuration (the convention the reconstruction models, modulus.hpp
// "Configuration"): the RF-estimated strain is within 5 % of
// imaged_strain_map at 1-6 cm; sim::axial_strain_map's reference-
// configuration map is more than 5 % below it at 2 and 4 cm (the pre
// compression under the probe).
TEST(ModulusRf, TheEstimatedStrainIsTheFemStrainOfTheDeformedTissue) {
  const Scene scene = homogeneous_scene();
  const Case c = rf_case(scene);
  io::FloatMap imaged = c.strain;
  imaged_strain_map(c.solution, c.sc.probe, scene.d_pre_m, scene.d_pre_m + scene.d_step_m, imaged);
  io::FloatMap reference = c.strain;
  sim::StrainWorkspace sws(c.solution.mesh.dofs());
  sim::axial_strain_map(c.solution, c.sc.probe, probe_at(scene.d_pre_m), scene.d_pre_m,
                        scene.d_pre_m + scene.d_step_m, sws, reference);
  for (const double depth : {0.01, 0.02, 0.04, 0.06}) {
    const double r_imaged = band_ratio(c, c.strain, imaged, depth);
    const double r_reference = band_ratio(c, c.strain, reference, depth);
    std::printf("%.0f mm: RF / imaged FEM strain %.3f, RF / reference-configuration strain %.3f\n",
                1e3 * depth, r_imaged, r_reference);
    EXPECT_NEAR(r_imaged, 1.0, 0.05) << depth;
    if (depth == 0.02 || depth == 0.04) {
      EXPECT_GT(r_reference, 1.05) << depth;
    }
  }
}

TEST(ModulusRf, HomogeneousBlockMeetsTheBars) {
  reconstruct_and_check(homogeneous_scene());
}

TEST(ModulusRf, SeededPhantomsMeetTheBars) {
  for (const Scene& scene : seeded_scenes()) {
    reconstruct_and_check(scene);
  }
}

TEST(ModulusRf, PaperPhantomMeetsTheBars) {
  reconstruct_and_check(paper_scene());
}

} // namespace
} // namespace palpa::mechanics

// Modulus reconstruction (issue 15) on simulated phantoms with known moduli.
// The data come from the simulator (sim::ContactSolver on the phantom's
// section, 2.5 mm Q4 mesh aligned to the block, moduli averaged from 3x3
// sub-samples per element, the true axial strain projected on the scan
// lines); the reconstruction runs on its own 2.6 mm mesh whose nodes do not
// coincide with the simulator's (no inverse crime: another discretisation of
// the geometry and of the moduli). Bars: background within 10 % of its
// true modulus (also in bands at 2 cm and 6 cm depth), each inclusion's
// interior median within 20 %, on every phantom. (Before the contact-state
// fit, modulus.hpp "Contact edge", the 2 cm band missed 10 % in three of the
// six: -14 %, -15 %, -14 %, the two meshes' contact edges a node apart.)
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "palpa/mechanics/modulus.hpp"
#include "palpa/sim/contact.hpp"
#include "palpa/sim/scenario.hpp"

namespace palpa::mechanics {
namespace {

struct Case {
  sim::Scenario sc;
  io::FloatMap strain;
  double force_pre_N = 0.0;
  double force_increment_N = 0.0;
  double d_pre_m = 0.0;
};

Eigen::Isometry3d probe_at(double indentation_m) {
  Eigen::Isometry3d ph_M_cp = Eigen::Isometry3d::Identity();
  ph_M_cp.translation() = Eigen::Vector3d(0.0, indentation_m, 0.0);
  return ph_M_cp;
}

// The paper scenario's probe and block, the phantom replaced.
sim::Scenario paper_like(const sim::Phantom& phantom) {
  sim::Scenario sc{};
  sc.probe.samples = 5120;
  sc.probe.elevation_contact_width_m = 0.02;
  sc.phantom = phantom;
  return sc;
}

constexpr int kStrainStep = 16; // samples between strain pixels (0.3 mm)

Case make_case(const sim::Phantom& phantom, double d_pre_m, double d_step_m) {
  Case c;
  c.sc = paper_like(phantom);
  sim::ContactSolution s;
  sim::solve_contact(c.sc.phantom, c.sc.probe, c.sc.fem, probe_at(0.0), s);
  io::ProbeGeometry g;
  g.axial_resolution_m = c.sc.probe.sound_speed_m_per_s / (2.0 * c.sc.probe.sampling_frequency_hz);
  c.strain = io::FloatMap(g, c.sc.probe.lines, c.sc.probe.samples / kStrainStep);
  c.strain.spacing[1] = kStrainStep;
  sim::StrainWorkspace ws(s.mesh.dofs());
  sim::axial_strain_map(s, c.sc.probe, probe_at(d_pre_m), d_pre_m, d_pre_m + d_step_m, ws, c.strain);
  c.force_pre_N = s.force_N(d_pre_m);
  c.force_increment_N = s.force_N(d_pre_m + d_step_m) - c.force_pre_N;
  c.d_pre_m = d_pre_m;
  return c;
}

ModulusParams params_for(const sim::Scenario& sc) {
  ModulusParams p;
  p.probe = sim::convex_probe(sc.probe);
  p.domain_x_min_m = -0.5 * sc.phantom.size_m.x();
  p.domain_x_max_m = 0.5 * sc.phantom.size_m.x();
  p.domain_depth_m = sc.phantom.size_m.y();
  p.poisson_ratio = sc.phantom.poisson_ratio;
  return p;
}

ImagingGeometry imaging_for(const Case& c) {
  return {c.strain.geometry, c.sc.probe.lines};
}

// Pixel (i, j) of the map in the phantom frame (probe vertical at x = 0,
// apex at depth d).
Eigen::Vector3d pixel_ph(const Case& c, int i, int j) {
  const double th = (c.strain.offset[0] + i * c.strain.spacing[0] - 0.5 * (c.sc.probe.lines - 1)) *
                    c.sc.probe.line_pitch_rad;
  const double r = c.sc.probe.radius_m +
                   (c.strain.offset[1] + j * c.strain.spacing[1]) * c.strain.geometry.axial_resolution_m;
  return {r * std::sin(th), r * std::cos(th) - c.sc.probe.radius_m + c.d_pre_m, 0.0};
}

double median(std::vector<double> v) {
  if (v.empty()) {
    return std::nan("");
  }
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

struct Accuracy {
  double background_err = 0.0;               // whole background, relative
  double band_err[2] = {0.0, 0.0};           // background bands at 2 cm and 6 cm
  std::vector<double> inclusion_err;         // interior medians, relative
  std::vector<double> inclusion_estimate_pa; // interior medians
};

// Background: pixels farther than 4 mm from every inclusion surface (and
// 5 mm above the base); bands: the same within ±5 mm of 20 and 60 mm depth;
// inclusion interior: pixels within half the smallest semi-axis of its centre.
Accuracy evaluate(const Case& c, const io::FloatMap& e_map) {
  const sim::Phantom& ph = c.sc.phantom;
  std::vector<double> bg;
  std::vector<double> band[2];
  std::vector<std::vector<double>> inc(ph.inclusions.size());
  const double band_depth[2] = {0.02, 0.06};
  for (int i = 0; i < e_map.lines; ++i) {
    for (int j = 0; j < e_map.samples; ++j) {
      const double e = e_map.at(i, j);
      const Eigen::Vector3d p = pixel_ph(c, i, j);
      if (!std::isfinite(e) || !ph.inside(p) || p.y() > ph.size_m.y() - 0.005) {
        continue;
      }
      bool near = false;
      for (std::size_t k = 0; k < ph.inclusions.size(); ++k) {
        const auto& in = ph.inclusions[k];
        const double dist = (p - in.center_ph_m).norm();
        if (dist < 0.5 * in.semi_axes_m.minCoeff()) {
          inc[k].push_back(e);
        }
        near = near || dist < in.semi_axes_m.maxCoeff() + 0.004;
      }
      if (!near) {
        bg.push_back(e);
        for (int b = 0; b < 2; ++b) {
          if (std::abs(p.y() - band_depth[b]) < 0.005) {
            band[b].push_back(e);
          }
        }
      }
    }
  }
  Accuracy a;
  const double e0 = ph.background_modulus_pa;
  a.background_err = median(bg) / e0 - 1.0;
  for (int b = 0; b < 2; ++b) {
    a.band_err[b] = median(band[b]) / e0 - 1.0;
  }
  for (std::size_t k = 0; k < inc.size(); ++k) {
    const double m = median(inc[k]);
    a.inclusion_estimate_pa.push_back(m);
    a.inclusion_err.push_back(m / ph.inclusions[k].youngs_modulus_pa - 1.0);
  }
  return a;
}

sim::Inclusion sphere(double x_m, double depth_m, double radius_m, double modulus_pa) {
  sim::Inclusion in;
  in.center_ph_m = {x_m, depth_m, 0.0};
  in.semi_axes_m = Eigen::Vector3d::Constant(radius_m);
  in.youngs_modulus_pa = modulus_pa;
  return in;
}

constexpr double kBackgroundBar = 0.10; // the bar
constexpr double kInclusionBar = 0.20;  // the bar

void expect_bars(const char* name, const Case& c, const ModulusWorkspace& ws) {
  const Accuracy a = evaluate(c, ws.modulus);
  std::printf("%s: E0 %.0f kPa, F_pre %.2f N, dF %.3f N: background %+.1f %%, 2 cm %+.1f %%, 6 cm %+.1f %%",
              name, 1e-3 * c.sc.phantom.background_modulus_pa, c.force_pre_N, c.force_increment_N,
              100 * a.background_err, 100 * a.band_err[0], 100 * a.band_err[1]);
  for (std::size_t k = 0; k < a.inclusion_err.size(); ++k) {
    const auto& in = c.sc.phantom.inclusions[k];
    std::printf("; inclusion %zu (%.0f mm deep, r %.0f mm, %.0f kPa): %.0f kPa %+.1f %%", k,
                1e3 * in.center_ph_m.y(), 1e3 * in.semi_axes_m.x(), 1e-3 * in.youngs_modulus_pa,
                1e-3 * a.inclusion_estimate_pa[k], 100 * a.inclusion_err[k]);
  }
  std::printf("\n");
  EXPECT_LT(std::abs(a.background_err), kBackgroundBar) << name;
  EXPECT_LT(std::abs(a.band_err[0]), kBackgroundBar) << name << " background at 2 cm";
  EXPECT_LT(std::abs(a.band_err[1]), kBackgroundBar) << name << " background at 6 cm";
  for (std::size_t k = 0; k < a.inclusion_err.size(); ++k) {
    EXPECT_LT(std::abs(a.inclusion_err[k]), kInclusionBar) << name << " inclusion " << k;
  }
}

// The strain under a convex probe decays with depth (the bias the
// reconstruction removes): in a homogeneous block the strain at 6 cm is
// well below the strain at 2 cm, the reconstructed modulus is not.
TEST(Modulus, HomogeneousBlockIsUniformAtTheTrueModulusWhereTheStrainDecaysWithDepth) {
  sim::Phantom ph;
  ph.background_modulus_pa = 30e3;
  const Case c = make_case(ph, 0.005, 0.0002);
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
  expect_bars("homogeneous", c, ws);
  // The updates stay small (median |log factor| < 5 % per iteration).
  ASSERT_EQ(ws.update_history.size(), static_cast<std::size_t>(p.iterations));
  EXPECT_LT(ws.update_history.back(), 0.05);
}

// Seeded random phantoms: background 15-60 kPa, one inclusion 2-6x stiffer
// at 2 cm and one at 6 cm depth, radius 5-12 mm, lateral within ±15 mm.
TEST(Modulus, SeededPhantomsMeetTheBarsAtTwoAndSixCentimetres) {
  std::mt19937_64 rng(20261217);
  std::uniform_real_distribution<double> background(15e3, 60e3);
  std::uniform_real_distribution<double> ratio(2.0, 6.0);
  std::uniform_real_distribution<double> radius(0.005, 0.012);
  std::uniform_real_distribution<double> lateral(-0.015, 0.015);
  for (int n = 0; n < 4; ++n) {
    sim::Phantom ph;
    ph.background_modulus_pa = background(rng);
    const double r1 = radius(rng);
    const double r2 = radius(rng);
    // One draw per statement: the order of evaluation of function arguments
    // is unspecified (g++ and clang++ differ), so draws inside one call would
    // make other phantoms with another compiler.
    const double k1 = ratio(rng);
    const double x1 = lateral(rng);
    const double k2 = ratio(rng);
    const double x2 = lateral(rng);
    ph.inclusions = {sphere(x1, 0.02 + 0.5 * std::max(0.0, r1 - 0.01), r1, k1 * ph.background_modulus_pa),
                     sphere(x2, 0.06, r2, k2 * ph.background_modulus_pa)};
    const Case c = make_case(ph, 0.004 + 0.001 * n, 0.0002);
    const ModulusParams p = params_for(c.sc);
    ModulusWorkspace ws(p, imaging_for(c), c.strain);
    ASSERT_EQ(reconstruct(p, ws, c.strain, c.force_pre_N, c.force_increment_N), ModulusStatus::ok);
    const std::string name = "seeded phantom " + std::to_string(n);
    expect_bars(name.c_str(), c, ws);
  }
}

// The paper scenario's phantom (scenarios/paper.yaml: 40 kPa, inclusions of
// 120, 160 and 200 kPa at 30, 50 and 74 mm).
TEST(Modulus, PaperPhantomMeetsTheBars) {
  sim::Phantom ph;
  ph.background_modulus_pa = 40e3;
  ph.inclusions = {sphere(-0.025, 0.030, 0.006, 120e3), sphere(0.022, 0.050, 0.008, 160e3),
                   sphere(-0.010, 0.074, 0.010, 200e3)};
  const Case c = make_case(ph, 0.006, 0.0003);
  const ModulusParams p = params_for(c.sc);
  ModulusWorkspace ws(p, imaging_for(c), c.strain);
  ASSERT_EQ(reconstruct(p, ws, c.strain, c.force_pre_N, c.force_increment_N), ModulusStatus::ok);
  expect_bars("paper phantom", c, ws);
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

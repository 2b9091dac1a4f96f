// Plane-strain FEM and probe contact (issue 3 validation): closed forms for a
// homogeneous block and a stiff circular inclusion, a direct-solve oracle for
// the condensed contact, mesh convergence and monotonicity of the force.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <thread>
#include <vector>

#include "alloc_counter.hpp"
#include "palpa/sim/contact.hpp"
#include "palpa/sim/fem.hpp"
#include "palpa/sim/scenario.hpp"
#include "palpa/util/triple_buffer.hpp"

namespace palpa::sim {
namespace {

Eigen::Isometry3d probe_at(double lateral_m, double indentation_m, double yaw_rad = 0.0) {
  Eigen::Isometry3d ph_M_cp = Eigen::Isometry3d::Identity();
  ph_M_cp.linear() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitY()).toRotationMatrix();
  ph_M_cp.translation() = Eigen::Vector3d(lateral_m, indentation_m, 0.0);
  return ph_M_cp;
}

// Homogeneous block, top pushed down uniformly by d (frictionless), bottom on
// rollers: uniaxial plane-strain compression. Closed form: εyy = -d/H,
// εxx = ν/(1-ν) d/H, σyy = E/(1-ν²) εyy, load per unit thickness P = |σyy| W.
void check_uniform_compression(double nu) {
  const double e_pa = 25e3;
  const double w = 0.04;
  const double h = 0.03;
  const double d = 1e-4;
  const Mesh m = make_mesh(0.0, w, h, 0.0025);
  const std::vector<double> e(static_cast<std::size_t>(m.elements()), e_pa);
  const SparseMatrix k = assemble_stiffness(m, e, nu);
  std::vector<int> dofs;
  std::vector<double> vals;
  for (int i = 0; i <= m.nx; ++i) {
    dofs.push_back(2 * m.node(i, 0) + 1); // top: uy = d (downward)
    vals.push_back(d);
    dofs.push_back(2 * m.node(i, m.ny) + 1); // bottom: uy = 0 (rollers)
    vals.push_back(0.0);
  }
  dofs.push_back(2 * m.node(0, m.ny)); // one ux fixed: no rigid sliding
  vals.push_back(0.0);
  const auto s = solve_dirichlet(k, Eigen::VectorXd::Zero(m.dofs()), dofs, vals);
  double max_err = 0.0;
  for (int j = 0; j <= m.ny; ++j) {
    for (int i = 0; i <= m.nx; ++i) {
      const double ux = nu / (1.0 - nu) * d / h * m.node_x(i);
      const double uy = d * (1.0 - m.node_y(j) / h);
      max_err = std::max(max_err, std::abs(s.u[2 * m.node(i, j)] - ux));
      max_err = std::max(max_err, std::abs(s.u[2 * m.node(i, j) + 1] - uy));
    }
  }
  EXPECT_LT(max_err, 1e-10 * d) << "nu " << nu;
  double load = 0.0;
  for (int i = 0; i <= m.nx; ++i) {
    load += s.reaction[2 * m.node(i, 0) + 1];
  }
  const double expected = e_pa / (1.0 - nu * nu) * d / h * w;
  EXPECT_NEAR(load, expected, 1e-9 * expected) << "nu " << nu;
  const Eigen::Vector3d eps = strain_at(m, s.u, 0.013, 0.017);
  EXPECT_NEAR(eps[1], -d / h, 1e-9 * d / h);
  EXPECT_NEAR(eps[0], nu / (1.0 - nu) * d / h, 1e-9 * d / h);
}

TEST(Fem, HomogeneousUniformCompressionMatchesClosedForm) {
  check_uniform_compression(0.3);
  check_uniform_compression(0.495);
}

// A stiff circular inclusion (radius a, E1 = 4 E) in a large square under
// uniaxial stress S along y, plane strain, ν = 0.495 in both. The interior
// strain is uniform (Eshelby 1957; Muskhelishvili / Hardiman 1954 for the
// circle): with the plane-strain area modulus K = λ + μ and κ = 3 - 4ν,
//   areal strain      e_in / e_inf = (K + μ) / (K1 + μ)            (Lamé),
//   deviatoric strain d_in / d_inf = (κ + 1) μ / (μ + κ μ1),
// and εyy = (e + d) / 2, εxx = (e - d) / 2, e_inf = S / (2K), d_inf = S / (2μ).
struct InclusionResult {
  double ratio_expected, ratio_fem, eyy_inf, fem_far;
};
InclusionResult inclusion_case(double nu, double h_over_a, double l_over_a, int sub, bool selective = true) {
  const double e0 = 25e3;
  const double e1 = 4.0 * e0;
  const double a = 0.005;
  const double l = l_over_a * a;
  const double s_pa = 100.0;
  // Quarter model by symmetry: x in [0, L/2] (ux = 0 on x = 0), y in
  // [0, L/2] (uy = 0 on y = L/2, the plane through the inclusion centre).
  const Mesh m = make_mesh(0.0, 0.5 * l, 0.5 * l, a * h_over_a);
  const double cx = 0.0;
  const double cy = 0.5 * l;
  std::vector<double> e(static_cast<std::size_t>(m.elements()));
  for (int ey = 0; ey < m.ny; ++ey) {
    for (int ex = 0; ex < m.nx; ++ex) {
      double sum = 0.0;
      for (int p = 0; p < sub; ++p) {
        for (int q = 0; q < sub; ++q) {
          const double x = m.node_x(ex) + (p + 0.5) / sub * m.hx();
          const double y = m.node_y(ey) + (q + 0.5) / sub * m.hy();
          sum += std::hypot(x - cx, y - cy) <= a ? e1 : e0;
        }
      }
      e[static_cast<std::size_t>(ey * m.nx + ex)] = sum / (sub * sub);
    }
  }
  const SparseMatrix k = assemble_stiffness(m, e, nu, selective);
  // Uniform traction S (compressive: pushes the top down, +y) as consistent
  // nodal forces.
  Eigen::VectorXd f = Eigen::VectorXd::Zero(m.dofs());
  for (int i = 0; i <= m.nx; ++i) {
    const double share = (i == 0 || i == m.nx) ? 0.5 : 1.0;
    f[2 * m.node(i, 0) + 1] = s_pa * m.hx() * share;
  }
  std::vector<int> dofs;
  std::vector<double> vals;
  for (int i = 0; i <= m.nx; ++i) {
    dofs.push_back(2 * m.node(i, m.ny) + 1);
    vals.push_back(0.0);
  }
  for (int j = 0; j <= m.ny; ++j) {
    dofs.push_back(2 * m.node(0, j));
    vals.push_back(0.0);
  }
  const auto sol = solve_dirichlet(k, f, dofs, vals);

  const auto lame = [&](double ee) {
    const double lambda = ee * nu / ((1 + nu) * (1 - 2 * nu));
    const double mu = ee / (2 * (1 + nu));
    return std::pair{lambda + mu, mu};
  };
  const auto [k0, mu0] = lame(e0);
  const auto [k1, mu1] = lame(e1);
  const double kappa = 3.0 - 4.0 * nu;
  // Far field (compression: S acts as -S in the tensile convention).
  const double e_inf = -s_pa / (2.0 * k0);
  const double d_inf = -s_pa / (2.0 * mu0);
  const double e_in = e_inf * (k0 + mu0) / (k1 + mu0);
  const double d_in = d_inf * (kappa + 1.0) * mu0 / (mu0 + kappa * mu1);
  const double eyy_inf = 0.5 * (e_inf + d_inf);
  const double eyy_in = 0.5 * (e_in + d_in);

  // FEM: mean strain at points within a/2 of the centre, and far from it.
  double sum_in = 0.0;
  int n_in = 0;
  for (double x = 0.0; x <= 0.5 * a; x += a / 16.0) {
    for (double y = cy - 0.5 * a; y <= cy; y += a / 16.0) {
      if (std::hypot(x, y - cy) <= 0.5 * a) {
        sum_in += strain_at(m, sol.u, x, y)[1];
        ++n_in;
      }
    }
  }
  const double fem_in = sum_in / n_in;
  const double fem_far = strain_at(m, sol.u, 0.35 * l, cy - 0.5 * m.hy())[1];
  const double ratio_expected = eyy_in / eyy_inf;
  const double ratio_fem = fem_in / fem_far;
  return {ratio_expected, ratio_fem, eyy_inf, fem_far};
}

TEST(Fem, StiffCircularInclusionInteriorStrainMatchesEshelby) {
  // Quarter models with a/12 elements. The residual error is the finite
  // square (free sides, decaying as (a/L)^2) and the staircase boundary.
  const auto c3 = inclusion_case(0.3, 1.0 / 12, 20.0, 1);
  std::printf("nu 0.3,   L=20a: eyy_in/eyy_inf analytic %.4f, FEM %.4f (far "
              "%.4e vs %.4e)\n",
              c3.ratio_expected, c3.ratio_fem, c3.fem_far, c3.eyy_inf);
  EXPECT_NEAR(c3.ratio_fem, c3.ratio_expected, 0.02 * c3.ratio_expected);
  const auto c5s = inclusion_case(0.495, 1.0 / 12, 20.0, 1);
  const auto c5 = inclusion_case(0.495, 1.0 / 12, 30.0, 1);
  std::printf("nu 0.495, L=20a: analytic %.4f, FEM %.4f; L=30a: FEM %.4f (far "
              "%.4e vs %.4e)\n",
              c5.ratio_expected, c5s.ratio_fem, c5.ratio_fem, c5.fem_far, c5.eyy_inf);
  EXPECT_LT(std::abs(c5.ratio_fem - c5.ratio_expected),
            std::abs(c5s.ratio_fem - c5s.ratio_expected)); // converges with the domain
  EXPECT_NEAR(c5.ratio_fem, c5.ratio_expected, 0.02 * c5.ratio_expected);
  EXPECT_NEAR(c5.fem_far, c5.eyy_inf, 0.01 * std::abs(c5.eyy_inf));
}

// The condensed, event-driven contact solution equals a direct Dirichlet
// solve with its own contact set, satisfies non-penetration and has
// compressive reactions (Signorini conditions).
TEST(Contact, CondensedSolutionMatchesDirectSolveAndSignorini) {
  const Scenario sc{};
  FemParams fem = sc.fem;
  fem.element_size_m = 0.004;
  ContactSolution s;
  solve_contact(sc.phantom, sc.probe, fem, probe_at(0.0, 0.0), s);
  const double d = 0.004;
  Eigen::VectorXd u(s.mesh.dofs());
  s.displacement(d, u);
  const int k = s.interval(d);
  ASSERT_GE(k, 0);
  std::vector<int> dofs;
  std::vector<double> vals;
  std::vector<int> contact_dofs;
  for (int i = 0; i <= s.mesh.nx; ++i) {
    dofs.push_back(2 * s.mesh.node(i, s.mesh.ny));
    vals.push_back(0.0);
    dofs.push_back(2 * s.mesh.node(i, s.mesh.ny) + 1);
    vals.push_back(0.0);
  }
  int in_contact = 0;
  for (std::size_t c = 0; c < s.candidate_dof.size(); ++c) {
    const double arc = d - s.candidate_gap_m[c]; // arc depth at the node
    const double uy = u[s.candidate_dof[c]];
    EXPECT_GE(uy, arc - 1e-12) << "penetration at candidate " << c;
    if (std::abs(uy - arc) < 1e-12) {
      dofs.push_back(s.candidate_dof[c]);
      vals.push_back(arc);
      contact_dofs.push_back(s.candidate_dof[c]);
      ++in_contact;
    }
  }
  EXPECT_EQ(in_contact, s.contact_count[static_cast<std::size_t>(k)]);
  EXPECT_GT(in_contact, 3);
  const std::vector<double> e = section_moduli(sc.phantom, s.section, s.mesh, fem.modulus_subsamples);
  const auto direct = solve_dirichlet(assemble_stiffness(s.mesh, e, sc.phantom.poisson_ratio),
                                      Eigen::VectorXd::Zero(s.mesh.dofs()), dofs, vals);
  EXPECT_LT((direct.u - u).cwiseAbs().maxCoeff(), 1e-9 * d);
  double load = 0.0;
  for (const int dof : contact_dofs) {
    EXPECT_GE(direct.reaction[dof], -1e-9) << "tensile contact reaction";
    load += direct.reaction[dof];
  }
  EXPECT_NEAR(s.line_load_n_per_m(d), load, 1e-9 * load);
  EXPECT_NEAR(s.force_N(d), load * sc.probe.elevation_contact_width_m, 1e-9 * load);
  EXPECT_EQ(s.tensile_nodes, 0);
}

TEST(Contact, ForceIsZeroOffContactAndStrictlyIncreasingInIndentation) {
  const Scenario sc{};
  ContactSolution s;
  solve_contact(sc.phantom, sc.probe, sc.fem, probe_at(0.0, 0.0), s);
  EXPECT_EQ(s.force_N(-0.001), 0.0);
  EXPECT_NEAR(s.force_N(0.0), 0.0, 1e-12);
  double prev = 0.0;
  int prev_count = 0;
  for (double d = 0.0001; d <= 0.012; d += 0.0001) {
    const double f = s.force_N(d);
    EXPECT_GT(f, prev) << "d " << d;
    const int c = s.contact_count[static_cast<std::size_t>(s.interval(d))];
    EXPECT_GE(c, prev_count);
    prev = f;
    prev_count = c;
  }
  // Continuity at the events (no jump when a node enters contact).
  for (std::size_t k = 1; k < s.d_start_m.size(); ++k) {
    const double dk = s.d_start_m[k];
    const double left = s.load_slope_n_per_m2[k - 1] * dk + s.load_offset_n_per_m[k - 1];
    const double right = s.load_slope_n_per_m2[k] * dk + s.load_offset_n_per_m[k];
    EXPECT_NEAR(left, right, 1e-9 * std::max(1.0, std::abs(right)));
  }
  EXPECT_EQ(s.tensile_nodes, 0);
  std::printf("force at 2, 4, 6, 10 mm: %.3f %.3f %.3f %.3f N\n", s.force_N(0.002), s.force_N(0.004),
              s.force_N(0.006), s.force_N(0.010));
}

TEST(Contact, ForceConvergesUnderMeshRefinement) {
  const Scenario sc{};
  const double d = 0.004;
  double f[3] = {};
  const double sizes[3] = {0.004, 0.002, 0.001};
  for (int i = 0; i < 3; ++i) {
    FemParams fem = sc.fem;
    fem.element_size_m = sizes[i];
    ContactSolution s;
    solve_contact(sc.phantom, sc.probe, fem, probe_at(0.0, 0.0), s);
    f[i] = s.force_N(d);
  }
  std::printf("contact force at 4 mm: h=4mm %.4f N, h=2mm %.4f N, h=1mm %.4f N\n", f[0], f[1], f[2]);
  EXPECT_LT(std::abs(f[2] - f[1]), std::abs(f[1] - f[0]));
  EXPECT_LT(std::abs(f[2] - f[1]), 0.03 * f[2]);
}

TEST(Contact, StiffInclusionUnderTheProbeRaisesTheForce) {
  Scenario soft{};
  soft.phantom.inclusions.clear();
  Scenario stiff = soft;
  Inclusion inc;
  inc.center_ph_m = {0.0, 0.02, 0.0};
  inc.semi_axes_m = Eigen::Vector3d::Constant(0.01);
  inc.youngs_modulus_pa = 5.0 * soft.phantom.background_modulus_pa;
  stiff.phantom.inclusions = {inc};
  ContactSolution a;
  ContactSolution b;
  solve_contact(soft.phantom, soft.probe, soft.fem, probe_at(0.0, 0.0), a);
  solve_contact(stiff.phantom, stiff.probe, stiff.fem, probe_at(0.0, 0.0), b);
  EXPECT_GT(b.force_N(0.004), 1.2 * a.force_N(0.004));
}

TEST(Contact, ForceLookupAndFieldDoNotAllocate) {
  const Scenario sc{};
  FemParams fem = sc.fem;
  fem.element_size_m = 0.004;
  ContactSolution s;
  solve_contact(sc.phantom, sc.probe, fem, probe_at(0.0, 0.0), s);
  Eigen::VectorXd u(s.mesh.dofs());
  StrainWorkspace ws(s.mesh.dofs());
  io::FloatMap map(io::ProbeGeometry{}, 16, 32);
  map.spacing[0] = 8.0;
  map.spacing[1] = 200.0;
  double acc = 0.0;
  test::AllocationCounter c;
  for (int i = 0; i < 1000; ++i) {
    acc += s.force_N(1e-5 * i);
  }
  s.displacement(0.003, u);
  axial_strain_map(s, sc.probe, probe_at(0.0, 0.003), 0.003, 0.0032, ws, map);
  EXPECT_EQ(c.count(), 0u);
  EXPECT_GT(acc, 0.0);
}

TEST(Contact, AxialStrainMapIsCompressiveUnderTheProbeAndNanBelowThePhantom) {
  Scenario sc{};
  sc.phantom.inclusions.clear();
  ContactSolution s;
  solve_contact(sc.phantom, sc.probe, sc.fem, probe_at(0.0, 0.0), s);
  StrainWorkspace ws(s.mesh.dofs());
  io::FloatMap map(io::ProbeGeometry{}, 128, 240);
  map.spacing[1] = 32.0; // one value every 32 samples (0.6 mm)
  axial_strain_map(s, sc.probe, probe_at(0.0, 0.004), 0.004, 0.0041, ws, map);
  // Mid line, 20 mm deep: compressive, of the order of Δd / H.
  const float mid = map.at(64, static_cast<int>(0.02 / (32 * 1.925e-5)));
  EXPECT_GT(mid, 0.0f); // compression positive
  EXPECT_LT(mid, 0.0001f * 5.0f / 0.1f);
  // 140 mm along the centre line is below the 100 mm phantom.
  EXPECT_TRUE(std::isnan(map.at(64, 239)));
}

TEST(Contact, SectionFollowsTheProbeAndTriggersResolve) {
  const Scenario sc{};
  const CrossSection a = section_for(sc.phantom, probe_at(0.0, 0.002));
  EXPECT_NEAR(a.x_min_m, -0.07, 1e-12);
  EXPECT_NEAR(a.x_max_m, 0.07, 1e-12);
  const CrossSection b = section_for(sc.phantom, probe_at(0.0, 0.002, M_PI / 4));
  EXPECT_NEAR(b.x_max_m - b.x_min_m, 0.14 * std::sqrt(2.0),
              1e-9); // the diagonal
  EXPECT_TRUE(section_changed(sc.fem, a, b));
  const CrossSection c = section_for(sc.phantom, probe_at(0.0005, 0.003));
  EXPECT_FALSE(section_changed(sc.fem, a, c)); // 0.5 mm < 1 mm threshold
  const CrossSection d = section_for(sc.phantom, probe_at(0.002, 0.003));
  EXPECT_TRUE(section_changed(sc.fem, a, d));
  EXPECT_THROW((void)section_for(sc.phantom, probe_at(0.08, 0.0)), std::invalid_argument);
}

// The intended use: a re-solve thread publishes new sections while the
// 1 kHz reader keeps looking the force up; the reader never blocks or
// allocates and sees the solutions in order.
TEST(TripleBuffer, ContactSolutionsPublishedWhileTheControlTickReadsForces) {
  const Scenario sc{};
  util::TripleBuffer<ContactSolution> buf;
  ContactSolver solver(sc.probe, sc.fem);
  solver.solve(sc.phantom, probe_at(0.0, 0.0), buf.write_buffer());
  buf.publish();
  std::atomic<bool> done{false};
  std::thread writer([&] {
    for (const double x : {0.002, -0.002, 0.004}) { // lateral moves beyond the threshold
      const CrossSection now = section_for(sc.phantom, probe_at(x, 0.0));
      ContactSolution& next = buf.write_buffer();
      solver.solve(sc.phantom, probe_at(x, 0.0), next);
      EXPECT_TRUE(section_changed(sc.fem, next.section, section_for(sc.phantom, probe_at(0.0, 0.0))));
      EXPECT_FALSE(section_changed(sc.fem, next.section, now));
      buf.publish();
    }
    done = true;
  });
  std::uint64_t last_serial = 0;
  std::size_t allocations = 0;
  long ticks = 0;
  while (!done.load() || buf.has_new()) {
    test::AllocationCounter c;
    const ContactSolution& s = buf.read();
    const double f = s.force_N(0.004);
    allocations += c.count();
    EXPECT_GE(s.serial, last_serial);
    EXPECT_GT(f, 0.5);
    last_serial = s.serial;
    ++ticks;
  }
  writer.join();
  EXPECT_EQ(buf.read().serial, 4u);
  EXPECT_EQ(allocations, 0u);
  EXPECT_GT(ticks, 0);
}

TEST(TripleBuffer, ReaderSeesOnlyCompletePublishedValuesInOrder) {
  struct Value {
    std::uint64_t serial = 0;
    std::array<std::uint64_t, 64> copy{};
  };
  util::TripleBuffer<Value> buf;
  constexpr std::uint64_t n = 20000;
  std::thread writer([&] {
    for (std::uint64_t i = 1; i <= n; ++i) {
      Value& v = buf.write_buffer();
      v.serial = i;
      v.copy.fill(i);
      buf.publish();
    }
  });
  std::uint64_t last = 0;
  bool torn = false;
  bool backwards = false;
  while (last < n) {
    const Value& v = buf.read();
    for (const auto x : v.copy) {
      torn = torn || x != v.serial;
    }
    backwards = backwards || v.serial < last;
    last = v.serial;
  }
  writer.join();
  EXPECT_FALSE(torn);
  EXPECT_FALSE(backwards);
  EXPECT_EQ(last, n);
}

} // namespace
} // namespace palpa::sim

#include "palpa/sim/contact.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>

#include <fmt/format.h>

#include "palpa/elasto/metrics.hpp"

namespace palpa::sim {

CrossSection section_for(const Phantom& phantom, const Eigen::Isometry3d& ph_M_cp) {
  const Eigen::Vector3d apex_ph = ph_M_cp.translation();
  // x_pl: the probe's lateral axis projected on the horizontal (x-z) plane.
  Eigen::Vector3d x_pl = ph_M_cp.linear().col(0);
  x_pl.y() = 0.0;
  if (x_pl.norm() < 1e-6) {
    throw std::invalid_argument("section_for: the probe's lateral axis is vertical");
  }
  x_pl.normalize();
  const Eigen::Vector3d y_pl = Eigen::Vector3d::UnitY(); // depth, downward
  const Eigen::Vector3d z_pl = x_pl.cross(y_pl);
  CrossSection s;
  s.ph_M_pl.linear().col(0) = x_pl;
  s.ph_M_pl.linear().col(1) = y_pl;
  s.ph_M_pl.linear().col(2) = z_pl;
  s.ph_M_pl.translation() = Eigen::Vector3d(apex_ph.x(), 0.0, apex_ph.z());
  s.depth_m = phantom.size_m.y();
  // Chord of the block along x_pl through the origin (slab method in x and z).
  const double half[2] = {0.5 * phantom.size_m.x(), 0.5 * phantom.size_m.z()};
  const double o[2] = {apex_ph.x(), apex_ph.z()};
  const double dir[2] = {x_pl.x(), x_pl.z()};
  double t_lo = -std::numeric_limits<double>::infinity();
  double t_hi = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 2; ++a) {
    if (std::abs(o[a]) > half[a]) {
      throw std::invalid_argument(fmt::format("section_for: the probe apex ({:.4g}, {:.4g}) m is not "
                                              "above the phantom's top surface",
                                              apex_ph.x(), apex_ph.z()));
    }
    if (std::abs(dir[a]) > 1e-12) {
      const double t1 = (-half[a] - o[a]) / dir[a];
      const double t2 = (half[a] - o[a]) / dir[a];
      t_lo = std::max(t_lo, std::min(t1, t2));
      t_hi = std::min(t_hi, std::max(t1, t2));
    }
  }
  s.x_min_m = t_lo;
  s.x_max_m = t_hi;
  return s;
}

bool section_changed(const FemParams& p, const CrossSection& a, const CrossSection& b) noexcept {
  const double shift_m = (a.ph_M_pl.translation() - b.ph_M_pl.translation()).norm();
  const double turn_rad =
      std::acos(std::clamp(a.ph_M_pl.linear().col(0).dot(b.ph_M_pl.linear().col(0)), -1.0, 1.0));
  return shift_m > p.resolve_lateral_threshold_m || turn_rad > p.resolve_angle_threshold_rad ||
         std::abs(a.x_min_m - b.x_min_m) > p.resolve_lateral_threshold_m ||
         std::abs(a.x_max_m - b.x_max_m) > p.resolve_lateral_threshold_m;
}

std::vector<double> section_moduli(const Phantom& phantom, const CrossSection& section, const Mesh& mesh,
                                   int subsamples) {
  std::vector<double> e(static_cast<std::size_t>(mesh.elements()));
  const int n = std::max(1, subsamples);
  for (int ey = 0; ey < mesh.ny; ++ey) {
    for (int ex = 0; ex < mesh.nx; ++ex) {
      double sum = 0.0;
      for (int a = 0; a < n; ++a) {
        for (int b = 0; b < n; ++b) {
          const double x = mesh.node_x(ex) + (a + 0.5) / n * mesh.hx();
          const double y = mesh.node_y(ey) + (b + 0.5) / n * mesh.hy();
          sum += phantom.modulus_at(section.ph_M_pl * Eigen::Vector3d(x, y, 0.0));
        }
      }
      // Voigt (arithmetic) mean of the sub-samples.
      e[static_cast<std::size_t>(ey) * static_cast<std::size_t>(mesh.nx) + static_cast<std::size_t>(ex)] =
          sum / (n * n);
    }
  }
  return e;
}

mechanics::ConvexProbe convex_probe(const ProbeParams& probe) noexcept {
  mechanics::ConvexProbe c;
  c.radius_m = probe.radius_m;
  c.half_aperture_rad = probe.half_aperture_rad();
  c.elevation_contact_width_m = probe.elevation_contact_width_m;
  c.flat_half_width_m = probe.convex ? 0.0 : probe.face_half_width_m();
  return c;
}

ContactSolver::ContactSolver(const ProbeParams& probe, const FemParams& fem)
    : fem_(fem), solver_(convex_probe(probe)) {}

void ContactSolver::solve(const Phantom& phantom, const Eigen::Isometry3d& ph_M_cp, ContactSolution& out) {
  const CrossSection section = section_for(phantom, ph_M_cp);
  const Mesh mesh =
      make_mesh(section.x_min_m, section.x_max_m - section.x_min_m, section.depth_m, fem_.element_size_m);
  const std::vector<double> e = section_moduli(phantom, section, mesh, fem_.modulus_subsamples);
  solve(mesh, e, phantom.poisson_ratio, out);
  out.section = section;
}

void ContactSolver::solve(const Mesh& mesh, const std::vector<double>& modulus_pa, double nu,
                          ContactSolution& out) {
  solver_.solve(mesh, modulus_pa, nu, out);
}

void solve_contact(const Mesh& mesh, const std::vector<double>& modulus_pa, double nu,
                   const ProbeParams& probe, ContactSolution& out) {
  ContactSolver solver(probe, FemParams{});
  solver.solve(mesh, modulus_pa, nu, out);
}

void solve_contact(const Phantom& phantom, const ProbeParams& probe, const FemParams& fem,
                   const Eigen::Isometry3d& ph_M_cp, ContactSolution& out) {
  ContactSolver solver(probe, fem);
  solver.solve(phantom, ph_M_cp, out);
}

MapPixel map_pixel(const ProbeParams& probe, const io::FloatMap& grid, int i, int j) noexcept {
  const double dr_m = probe.sound_speed_m_per_s / (2.0 * probe.sampling_frequency_hz);
  const double u_line = grid.offset[0] + i * grid.spacing[0] - 0.5 * (probe.lines - 1);
  const double range_m = (grid.offset[1] + j * grid.spacing[1]) * dr_m;
  if (!probe.convex) {
    return {Eigen::Vector3d(u_line * probe.line_pitch_m, range_m, 0.0), Eigen::Vector3d::UnitY()};
  }
  const double th = u_line * probe.line_pitch_rad;
  const double rr = probe.radius_m + range_m;
  return {Eigen::Vector3d(rr * std::sin(th), rr * std::cos(th) - probe.radius_m, 0.0),
          Eigen::Vector3d(std::sin(th), std::cos(th), 0.0)};
}

namespace {

// Where a map pixel samples the tissue (axial_strain_map, imaged_strain_map).
enum class StrainPoints : std::uint8_t { material, imaged };

/// The scoring label of material point `x_ph` (imaged_regions' rules).
std::int16_t region_label(const Phantom& phantom, const Eigen::Vector3d& x_ph, double margin_m) noexcept {
  std::int16_t label = elasto::kBackgroundLabel;
  double nearest_shell = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k < phantom.inclusions.size(); ++k) {
    const Inclusion& inc = phantom.inclusions[k];
    const double a = inc.semi_axes_m.minCoeff();
    const double d = ((x_ph - inc.center_ph_m).cwiseQuotient(inc.semi_axes_m).norm() - 1.0) * a;
    if (std::abs(d) < margin_m) {
      return elasto::kExcludedLabel; // the band the kernel blurs
    }
    if (d < 0.0) {
      label = inc.in_interior(x_ph) ? static_cast<std::int16_t>(k) : elasto::kExcludedLabel;
      nearest_shell = -1.0; // inside an inclusion: in no shell
    } else if (d <= margin_m + a && d < nearest_shell &&
               std::abs(x_ph.y() - inc.center_ph_m.y()) <= inc.semi_axes_m.y()) {
      label = elasto::shell_label(static_cast<int>(k));
      nearest_shell = d;
    }
  }
  return label;
}

/// What a trace of the map's pixels writes: the strain of the increment
/// from d1 to d2 and/or the scoring labels (either may be absent).
struct TraceOutputs {
  io::FloatMap* strain = nullptr;
  double d2_m = 0.0;
  const Phantom* phantom = nullptr;
  double margin_m = 0.0;
  std::span<std::int16_t> labels;
};

template <StrainPoints Points>
void trace_map(const ContactSolution& s, const ProbeParams& probe, const Eigen::Isometry3d& ph_M_cp,
               double d1_m, const io::FloatMap& grid, StrainWorkspace& ws, const TraceOutputs& out) noexcept {
  constexpr float kNaNf = std::numeric_limits<float>::quiet_NaN();
  if (out.strain != nullptr) {
    std::fill(out.strain->data.begin(), out.strain->data.end(), kNaNf);
  }
  std::fill(out.labels.begin(), out.labels.end(), elasto::kExcludedLabel);
  const bool labelled = out.phantom != nullptr && out.labels.size() == grid.data.size();
  if (s.empty() || ws.u1.size() != s.mesh.dofs() || ws.u2.size() != s.mesh.dofs() ||
      (out.strain == nullptr && !labelled)) {
    return;
  }
  s.displacement(d1_m, ws.u1);
  if (out.strain != nullptr) {
    s.displacement(out.d2_m, ws.u2);
    ws.u2 -= ws.u1; // increment between the frames
  }
  const Eigen::Isometry3d pl_M_cp = s.section.ph_M_pl.inverse() * ph_M_cp;
  for (int i = 0; i < grid.lines; ++i) {
    for (int j = 0; j < grid.samples; ++j) {
      const MapPixel px = map_pixel(probe, grid, i, j);
      const Eigen::Vector3d p_pl = pl_M_cp * px.p_cp;
      // The material point the pixel samples: the pixel's own position in the
      // undeformed section, or the tissue the pre frame images there.
      mechanics::MaterialPoint mp;
      mp.x_ref = Eigen::Vector2d(p_pl.x(), p_pl.y());
      if constexpr (Points == StrainPoints::imaged) {
        mp = mechanics::material_point(s.mesh, ws.u1, p_pl.x(), p_pl.y());
      }
      const Eigen::Vector2d& x = mp.x_ref;
      if (x.y() < 0.0 || x.y() > s.mesh.depth_m || x.x() < s.mesh.x0_m ||
          x.x() > s.mesh.x0_m + s.mesh.width_m) {
        continue; // outside the phantom: NaN, excluded
      }
      const std::size_t k =
          static_cast<std::size_t>(i) * static_cast<std::size_t>(grid.samples) + static_cast<std::size_t>(j);
      if (labelled) {
        out.labels[k] = region_label(
            *out.phantom, s.section.ph_M_pl * Eigen::Vector3d(x.x(), x.y(), p_pl.z()), out.margin_m);
      }
      if (out.strain == nullptr) {
        continue;
      }
      const Eigen::Vector3d n_pl = pl_M_cp.linear() * px.n_cp;
      const Eigen::Vector2d n(n_pl.x(), n_pl.y());
      if constexpr (Points == StrainPoints::imaged) {
        // Per current length: ∇ₓδu = ∇_X δu F⁻¹, ε_axial = −nᵀ ∇ₓδu n.
        const Eigen::Matrix2d l = mechanics::displacement_gradient_at(s.mesh, ws.u2, x.x(), x.y()) * mp.f_inv;
        out.strain->data[k] = static_cast<float>(-n.dot(l * n));
      } else {
        const Eigen::Vector3d e = mechanics::strain_at(s.mesh, ws.u2, x.x(), x.y());
        // ε_axial = nᵀ ε n = nx² εxx + ny² εyy + nx ny γxy, reported with
        // elastography's sign (compression positive): −nᵀ ε n.
        out.strain->data[k] =
            static_cast<float>(-(n.x() * n.x() * e[0] + n.y() * n.y() * e[1] + n.x() * n.y() * e[2]));
      }
    }
  }
}

} // namespace

void axial_strain_map(const ContactSolution& s, const ProbeParams& probe, const Eigen::Isometry3d& ph_M_cp,
                      double d1_m, double d2_m, StrainWorkspace& ws, io::FloatMap& out) noexcept {
  trace_map<StrainPoints::material>(
      s, probe, ph_M_cp, d1_m, out, ws,
      {.strain = &out, .d2_m = d2_m, .phantom = nullptr, .margin_m = 0.0, .labels = {}});
}

void imaged_strain_map(const ContactSolution& s, const ProbeParams& probe, const Eigen::Isometry3d& ph_M_cp,
                       double d1_m, double d2_m, StrainWorkspace& ws, io::FloatMap& out) noexcept {
  trace_map<StrainPoints::imaged>(
      s, probe, ph_M_cp, d1_m, out, ws,
      {.strain = &out, .d2_m = d2_m, .phantom = nullptr, .margin_m = 0.0, .labels = {}});
}

void imaged_regions(const Phantom& phantom, const ContactSolution& s, const ProbeParams& probe,
                    const Eigen::Isometry3d& ph_M_cp, double d1_m, double margin_m, const io::FloatMap& grid,
                    StrainWorkspace& ws, std::span<std::int16_t> out) noexcept {
  trace_map<StrainPoints::imaged>(s, probe, ph_M_cp, d1_m, grid, ws, {nullptr, 0.0, &phantom, margin_m, out});
}

void imaged_truth(const Phantom& phantom, const ContactSolution& s, const ProbeParams& probe,
                  const Eigen::Isometry3d& ph_M_cp, double d1_m, double d2_m, double margin_m,
                  StrainWorkspace& ws, io::FloatMap& strain, std::span<std::int16_t> regions) noexcept {
  trace_map<StrainPoints::imaged>(s, probe, ph_M_cp, d1_m, strain, ws,
                                  {&strain, d2_m, &phantom, margin_m, regions});
}

} // namespace palpa::sim

#pragma once
/// @file
/// The probe pressed into the simulated phantom: the contact of
/// mechanics/contact.hpp (a convex arc or a linear array's flat face) on the phantom's cross-section in the
/// imaging plane, solved once per cross-section for every indentation depth, and the ground-truth axial
/// strain it gives on the RF grid.
///
/// Section frame `pl`: origin on the top surface vertically above the probe
/// apex (the origin of `cp`), y vertical downward (depth, = phantom y), x the
/// probe's lateral axis x_cp projected on the horizontal, z = x × y. The
/// mechanics use this vertical plane; a tilt of the probe out of the vertical
/// is ignored by the FEM (it only changes the RF geometry, rf.hpp).
/// Indentation d = depth of the apex below the undeformed surface. The model
/// (boundary conditions, contact, condensation, 3-D force) is
/// mechanics/contact.hpp's.

#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "palpa/io/image.hpp"
#include "palpa/mechanics/contact.hpp"
#include "palpa/mechanics/fem.hpp"
#include "palpa/sim/params.hpp"
#include "palpa/sim/phantom.hpp"

namespace palpa::sim {

// The mechanics the simulator uses by name.
using mechanics::make_mesh;
using mechanics::Mesh;

/// The imaging cross-section a solution was computed for.
struct CrossSection {
  Eigen::Isometry3d ph_M_pl = Eigen::Isometry3d::Identity();
  double x_min_m = -0.07; ///< lateral extent of the block along x_pl
  double x_max_m = 0.07;
  double depth_m = 0.10; ///< block height
};

/// The section of `phantom` under the probe at pose `ph_M_cp`. Throws
/// std::invalid_argument if the apex is not above the top surface of the block.
[[nodiscard]] CrossSection section_for(const Phantom& phantom, const Eigen::Isometry3d& ph_M_cp);

/// Indentation of the probe apex below the undeformed surface, m (< 0: no
/// contact).
[[nodiscard]] inline double indentation_m(const Eigen::Isometry3d& ph_M_cp) noexcept {
  return ph_M_cp.translation().y();
}

/// True if `now` differs from `solved` by more than the thresholds (lateral
/// shift of the origin, or angle between the lateral axes or between the
/// vertical axes), i.e. the cached solution must be recomputed.
[[nodiscard]] bool section_changed(const FemParams& p, const CrossSection& solved,
                                   const CrossSection& now) noexcept;

/// Mean Young's modulus of each element of `mesh` laid on `section`
/// (subsamples² points per element), element e = ey*nx + ex.
[[nodiscard]] std::vector<double> section_moduli(const Phantom& phantom, const CrossSection& section,
                                                 const Mesh& mesh, int subsamples);

/// The contact indenter of the simulated probe: its arc (convex) or its flat
/// face lines * line_pitch_m wide (linear).
[[nodiscard]] mechanics::ConvexProbe convex_probe(const ProbeParams& probe) noexcept;

/// Cached contact solution of one phantom cross-section: the mechanics'
/// solution and the section it was computed on.
struct ContactSolution : mechanics::ContactSolution {
  CrossSection section{};
};

/// Solves phantom cross-sections (not real-time safe; call it off the
/// control thread and publish the result through a TripleBuffer). A
/// re-solve after a lateral move of equal mesh size only refills values and
/// refactorises (mechanics::ContactSolver).
class ContactSolver {
public:
  ContactSolver(const ProbeParams& probe, const FemParams& fem);

  /// Mesh + moduli of `phantom` on the section under `ph_M_cp`, then solve.
  void solve(const Phantom& phantom, const Eigen::Isometry3d& ph_M_cp, ContactSolution& out);
  /// Solves a given mesh and element moduli (section left as is in `out`).
  /// Throws std::runtime_error if the factorisation fails.
  void solve(const Mesh& mesh, const std::vector<double>& modulus_pa, double nu, ContactSolution& out);

private:
  FemParams fem_;
  mechanics::ContactSolver solver_;
};

/// One-shot convenience wrappers around ContactSolver.
void solve_contact(const Mesh& mesh, const std::vector<double>& modulus_pa, double nu,
                   const ProbeParams& probe, ContactSolution& out);
void solve_contact(const Phantom& phantom, const ProbeParams& probe, const FemParams& fem,
                   const Eigen::Isometry3d& ph_M_cp, ContactSolution& out);
/// Workspace of axial_strain_map (two displacement fields), sized at
/// construction.
struct StrainWorkspace {
  explicit StrainWorkspace(int dofs) : u1(Eigen::VectorXd::Zero(dofs)), u2(Eigen::VectorXd::Zero(dofs)) {}
  Eigen::VectorXd u1;
  Eigen::VectorXd u2;
};

/// Where element (i, j) of a map on the RF grid (`grid`'s offset/spacing in
/// RF pixels) samples the tissue, in the probe contact frame `cp`: the
/// point on its scan line (convex: centre of curvature at (0, -R, 0); linear:
/// on the face at the line's lateral position) and the line's direction
/// (radial for the convex probe, the probe's y for a linear one). The one
/// pixel geometry of the truth maps (below) and the run's modulus report.
struct MapPixel {
  Eigen::Vector3d p_cp = Eigen::Vector3d::Zero();  ///< m
  Eigen::Vector3d n_cp = Eigen::Vector3d::UnitY(); ///< unit
};
[[nodiscard]] MapPixel map_pixel(const ProbeParams& probe, const io::FloatMap& grid, int i, int j) noexcept;

/// Ground-truth axial strain between two frames: the small strain of the
/// displacement increment u(d2) - u(d1) projected on each scan line's
/// direction n (radial for the convex probe, the probe's y for a linear one), ε_axial = nᵀ ε n, at the
/// map's grid (out.offset/spacing in RF pixels, out.lines x out.samples
/// preset by the caller) with the probe at pose `ph_M_cp`. NaN outside the
/// phantom. Compression is positive, the sign of the elastography's output
/// (elasto/estimator.hpp), so the two compare directly. Real-time safe (no allocation).
void axial_strain_map(const ContactSolution& s, const ProbeParams& probe, const Eigen::Isometry3d& ph_M_cp,
                      double d1_m, double d2_m, StrainWorkspace& ws, io::FloatMap& out) noexcept;

/// The same pair's strain as the RF images it (what an elastogram of the pre
/// frame estimates): the pixel at spatial point x of the pre frame holds the
/// material point X with X + u(d1)(X) = x (mechanics::material_point: the RF
/// synthesis moves its scatterers by u and images them where they are), and
/// the axial strain of the increment per current length,
/// −nᵀ ∇_X δu F⁻¹ n. axial_strain_map takes the pixel itself as the material
/// point (the reference configuration): under a probe indented by d the two
/// are u_y(X) apart axially, 4-6.5 mm at 25 mm depth for the paper's
/// protocols (scenarios/paper.yaml, linear.yaml). NaN where X is outside
/// the phantom. Real-time safe (no allocation).
void imaged_strain_map(const ContactSolution& s, const ProbeParams& probe, const Eigen::Isometry3d& ph_M_cp,
                       double d1_m, double d2_m, StrainWorkspace& ws, io::FloatMap& out) noexcept;

/// The scoring regions (elasto/metrics.hpp labels) of a map on the pre
/// frame's grid with the probe at `ph_M_cp` and indented by `d1_m`: each
/// element traced back to its material point X as imaged_strain_map traces
/// it, then, with a_k inclusion k's smallest semi-axis and its distance to
/// X taken as (|q| - 1) a_k, q = (X - c_k) / semi-axes (exact for a sphere;
/// for an ellipsoid no more than the true distance, outside and inside):
///
/// - excluded: outside the section's mesh, or within `margin_m` of an
///   inclusion's surface (the reach of the estimator's kernel), or inside an
///   inclusion but not in its interior (Inclusion::in_interior);
/// - k: in inclusion k's interior (the last inclusion containing X wins, as
///   Phantom::region);
/// - shell_label(k): outside every inclusion by `margin_m` or more, no
///   further than margin_m + a_k from inclusion k, and at its depth
///   (|X_y - c_y| within its semi-axis in y): the background beside it;
///   the nearest inclusion's shell where two reach;
/// - kBackgroundLabel: every other point of the phantom.
///
/// `out.size()` must be the grid's element count (otherwise every element is
/// excluded). Real-time safe (no allocation).
void imaged_regions(const Phantom& phantom, const ContactSolution& s, const ProbeParams& probe,
                    const Eigen::Isometry3d& ph_M_cp, double d1_m, double margin_m, const io::FloatMap& grid,
                    StrainWorkspace& ws, std::span<std::int16_t> out) noexcept;

/// imaged_strain_map and imaged_regions of one pair in one trace of the
/// pixels (a run's scorer: the material points are the costly part).
void imaged_truth(const Phantom& phantom, const ContactSolution& s, const ProbeParams& probe,
                  const Eigen::Isometry3d& ph_M_cp, double d1_m, double d2_m, double margin_m,
                  StrainWorkspace& ws, io::FloatMap& strain, std::span<std::int16_t> regions) noexcept;

} // namespace palpa::sim

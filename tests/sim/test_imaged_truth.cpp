// The simulator's true strain against what its RF shows (sim/contact.hpp
// imaged_strain_map, axial_strain_map): scenarios/linear.yaml's L14-5/38
// linear array on its phantom (a 3x stiffer 7 mm inclusion 25 mm deep), a
// pair 0.25 mm apart under 6 mm of indentation (the in-loop palpation's
// range). The RF synthesis (sim/rf.hpp) moves its scatterers by the FEM
// displacement and images them where they are; the elastography
// (elasto/estimator.hpp, another code than the FEM's strain) estimates the
// strain from the two frames. The estimate matches the imaged truth (the
// pixel traced back to its material point through the pre frame's
// deformation, strain per current length), not the reference-configuration
// one, which puts the inclusion u_y ~ 5 mm shallower than the image shows.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "palpa/elasto/estimator.hpp"
#include "palpa/elasto/metrics.hpp"
#include "palpa/mechanics/fem.hpp"
#include "palpa/sim/contact.hpp"
#include "palpa/sim/rf.hpp"
#include "palpa/sim/scenario.hpp"

namespace palpa::sim {
namespace {

Eigen::Isometry3d probe_at(double indentation_m) {
  Eigen::Isometry3d ph_M_cp = Eigen::Isometry3d::Identity();
  ph_M_cp.translation() = Eigen::Vector3d(0.0, indentation_m, 0.0);
  return ph_M_cp;
}

Scenario linear_yaml() {
  // linear.yaml's world; its product and run sections are read elsewhere.
  return load_scenario(std::string(PALPA_SOURCE_DIR) + "/scenarios/linear.yaml",
                       {"placement", "arm", "sensor", "hand", "session", "robot", "calibration", "control",
                        "supervisor", "haptics", "elasto", "modulus", "recorder", "console", "operator",
                        "snapshots", "faults"});
}

constexpr double kPre = 0.006;    // indentation of the pre frame, m
constexpr double kPost = 0.00625; // and of the post frame

/// The pair both tests score: its FEM truth, and the estimate of its RF.
struct LinearPair {
  Scenario sc = linear_yaml();
  ContactSolution s;
  elasto::EstimatorParams ep; // the paper's settings, as linear.yaml's elasto:
  io::FloatMap strain;
  double margin_samples = 0.0;
};

const LinearPair& linear_pair() {
  static const LinearPair pair = [] {
    LinearPair p;
    solve_contact(p.sc.phantom, p.sc.probe, p.sc.fem, probe_at(0.0), p.s);
    RfSimulator rf(p.sc);
    io::RfFrame pre = rf.make_frame();
    io::RfFrame post = rf.make_frame();
    EXPECT_TRUE(rf.synthesize(p.s, probe_at(kPre), 0.0, 1, pre));
    EXPECT_TRUE(rf.synthesize(p.s, probe_at(kPost), 0.025, 2, post));
    elasto::Workspace ews(p.ep, pre.geometry, pre.lines, pre.samples);
    EXPECT_EQ(elasto::estimate_two_pass(p.ep, ews, pre, post, elasto::full_region(ews)), elasto::Status::ok);
    p.strain = ews.strain;
    p.margin_samples = elasto::kernel_half_span_samples(ews.grid());
    return p;
  }();
  return pair;
}

TEST(ImagedTruth, LinearArrayEstimateMatchesTheImagedTruthNotTheReferenceOne) {
  const LinearPair& p = linear_pair();
  ASSERT_FALSE(p.sc.probe.convex);
  const ContactSolution& s = p.s;
  const io::FloatMap& strain = p.strain;
  io::FloatMap imaged = strain;
  io::FloatMap reference = strain;
  StrainWorkspace ws(s.mesh.dofs());
  imaged_strain_map(s, p.sc.probe, probe_at(kPre), kPre, kPost, ws, imaged);
  axial_strain_map(s, p.sc.probe, probe_at(kPre), kPre, kPost, ws, reference);
  const double margin = p.margin_samples;
  const elasto::TruthComparison ci = elasto::compare_to_truth(strain, imaged, margin);
  const elasto::TruthComparison cr = elasto::compare_to_truth(strain, reference, margin);
  std::printf("linear.yaml pair at 6 mm (+0.25 mm): nRMSE against the imaged truth %.3f, against the "
              "reference-configuration truth %.3f\n",
              ci.nrmse, cr.nrmse);
  EXPECT_LT(ci.nrmse, 0.15);
  EXPECT_GT(cr.nrmse, 1.5 * ci.nrmse);
  // Registration: the axial shift of the truth that best fits the estimate
  // (least squares over every point both have, +-8 mm, in steps of the
  // strain grid's 0.4 mm) is within 1 mm of zero for the imaged truth; the
  // reference one must move ~u_y deeper.
  const auto best_shift_m = [&](const io::FloatMap& t) {
    const double step_m = strain.spacing[1] * strain.geometry.axial_resolution_m;
    const int reach = static_cast<int>(std::lround(0.008 / step_m));
    double best = 1e300;
    int best_k = 0;
    for (int k = -reach; k <= reach; ++k) {
      double ss = 0.0;
      int n = 0;
      for (int i = 0; i < t.lines; ++i) {
        for (int j = std::max(0, k); j < t.samples && j - k < t.samples; ++j) {
          const float e = strain.at(i, j);
          const float v = t.at(i, j - k);
          if (std::isfinite(e) && std::isfinite(v)) {
            ss += (e - v) * (e - v);
            ++n;
          }
        }
      }
      if (n > 0 && ss / n < best) {
        best = ss / n;
        best_k = k;
      }
    }
    return best_k * step_m;
  };
  const double shift_imaged = best_shift_m(imaged);
  const double shift_reference = best_shift_m(reference);
  std::printf("truth shift that best fits the estimate: imaged %.2f mm, reference %.2f mm\n",
              1e3 * shift_imaged, 1e3 * shift_reference);
  EXPECT_LT(std::abs(shift_imaged), 0.001);
  EXPECT_GT(shift_reference, 0.003);
}

TEST(ImagedTruth, TheScoredRegionsMoveWithTheTissue) {
  // The inclusion's interior as the pre frame images it: centred where the
  // indentation has moved its centre (c + u(c)), not where it was (c).
  const LinearPair& p = linear_pair();
  const ContactSolution& s = p.s;
  const Inclusion& inc = p.sc.phantom.inclusions.at(0);
  const double margin_m = p.margin_samples * p.strain.geometry.axial_resolution_m;
  StrainWorkspace ws(s.mesh.dofs());
  std::vector<std::int16_t> labels(p.strain.size());
  imaged_regions(p.sc.phantom, s, p.sc.probe, probe_at(kPre), kPre, margin_m, p.strain, ws, labels);
  Eigen::Vector3d interior_sum = Eigen::Vector3d::Zero();
  int interior = 0, shell_left = 0, shell_right = 0, background = 0, excluded = 0;
  double shell_top = 1.0, shell_bottom = -1.0;
  for (int i = 0; i < p.strain.lines; ++i) {
    for (int j = 0; j < p.strain.samples; ++j) {
      const std::int16_t l = labels[static_cast<std::size_t>(i) * p.strain.samples + j];
      const Eigen::Vector3d x_cp = map_pixel(p.sc.probe, p.strain, i, j).p_cp;
      if (l == 0) {
        interior_sum += x_cp;
        ++interior;
      } else if (l == elasto::shell_label(0)) {
        (x_cp.x() < 0.0 ? shell_left : shell_right) += 1;
        shell_top = std::min(shell_top, x_cp.y());
        shell_bottom = std::max(shell_bottom, x_cp.y());
      } else if (l == elasto::kBackgroundLabel) {
        ++background;
      } else {
        ++excluded;
      }
    }
  }
  ASSERT_GT(interior, 50);
  StrainWorkspace u(s.mesh.dofs());
  s.displacement(kPre, u.u1);
  // The section frame is the phantom's here (probe at x = z = 0, upright).
  const Eigen::Vector2d moved =
      Eigen::Vector2d(inc.center_ph_m.x(), inc.center_ph_m.y()) +
      mechanics::displacement_at(s.mesh, u.u1, inc.center_ph_m.x(), inc.center_ph_m.y());
  const double imaged_depth = moved.y() - kPre; // below the face, which is indented by kPre
  const Eigen::Vector3d centroid = interior_sum / interior;
  std::printf("interior centroid %.2f mm below the face; the centre moved to %.2f mm, was %.2f mm; "
              "%d interior, %d + %d shell, %d background, %d excluded elements; shell depths %.1f-%.1f mm\n",
              1e3 * centroid.y(), 1e3 * imaged_depth, 1e3 * (inc.center_ph_m.y() - kPre), interior,
              shell_left, shell_right, background, excluded, 1e3 * shell_top, 1e3 * shell_bottom);
  EXPECT_NEAR(centroid.y(), imaged_depth, 3e-4);
  EXPECT_NEAR(centroid.x(), 0.0, 3e-4);
  EXPECT_GT(moved.y() - inc.center_ph_m.y(), 1e-3); // the test tells the two apart
  // The background beside it, on both sides, at its depth (within its
  // semi-axis of the moved centre, and the strain's grid step).
  EXPECT_GT(shell_left, 50);
  EXPECT_GT(shell_right, 50);
  const double step_m = p.strain.spacing[1] * p.strain.geometry.axial_resolution_m;
  EXPECT_GT(shell_top, imaged_depth - inc.semi_axes_m.y() - step_m);
  EXPECT_LT(shell_bottom, imaged_depth + inc.semi_axes_m.y() + step_m);
  EXPECT_GT(background, interior);
  EXPECT_GT(excluded, 0); // the band the kernel blurs, on both sides of the surface
  // Scored on these regions, the estimate's contrast is close to the
  // truth's own (the inclusion against the tissue beside it).
  io::FloatMap truth = p.strain;
  imaged_strain_map(s, p.sc.probe, probe_at(kPre), kPre, kPost, ws, truth);
  const elasto::TruthComparison c = elasto::compare_to_truth(p.strain, truth, labels);
  // The scorer's one trace gives both, the same to the bit.
  io::FloatMap truth_once = p.strain;
  std::vector<std::int16_t> labels_once(labels.size());
  imaged_truth(p.sc.phantom, s, p.sc.probe, probe_at(kPre), kPre, kPost, margin_m, ws, truth_once,
               labels_once);
  EXPECT_EQ(labels_once, labels);
  EXPECT_EQ(0, std::memcmp(truth_once.data.data(), truth.data.data(), truth.data.size() * sizeof(float)));
  std::printf("on the regions: CNR %.2f dB (truth's own %.2f), strain ratio %.3f (truth's own %.3f), SNRe "
              "%.2f (truth's own %.2f)\n",
              c.cnr_db, c.truth_cnr_db, c.strain_ratio, c.truth_ratio, c.snre, c.truth_snre);
  EXPECT_EQ(c.targets, 1);
  EXPECT_GT(c.truth_ratio, 1.5); // the background strains more than the 3x stiffer inclusion
  EXPECT_NEAR(c.strain_ratio, c.truth_ratio, 0.2 * c.truth_ratio);
}

} // namespace
} // namespace palpa::sim

// URDF + KDL kinematics of the Viper s850 and the UR5e: forward kinematics
// against the DH product, Jacobian against a numerical derivative, the
// damped least-squares inverse, saturation, bad URDFs, no allocation.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <gtest/gtest.h>

#include "alloc_counter.hpp"
#include "palpa/kinematics/robot_kinematics.hpp"

using namespace palpa;
using kinematics::JointVector;
using kinematics::RobotKinematics;

namespace {
const std::filesystem::path kRobots = std::filesystem::path(PALPA_SOURCE_DIR) / "robots";
constexpr double kPi = std::numbers::pi;

// Standard DH: Rz(θ) Tz(d) Tx(a) Rx(α), evaluated independently of URDF/KDL.
geometry::Matrix4 dh(double theta, double d, double a, double alpha) {
  const double ct = std::cos(theta), st = std::sin(theta), ca = std::cos(alpha), sa = std::sin(alpha);
  geometry::Matrix4 T;
  T << ct, -st * ca, st * sa, a * ct, st, ct * ca, -ct * sa, a * st, 0, sa, ca, d, 0, 0, 0, 1;
  return T;
}

geometry::Matrix4 viper_dh_fk(const JointVector& q) {
  // ViSP's vpViper850 values (m), offset −π/2 on joint 2.
  const double d[6] = {0.335, 0, 0, 0.405, 0, 0.080};
  const double a[6] = {0.075, 0.365, 0.090, 0, 0, 0};
  const double al[6] = {-kPi / 2, 0, -kPi / 2, kPi / 2, -kPi / 2, 0};
  const double off[6] = {0, -kPi / 2, 0, 0, 0, 0};
  geometry::Matrix4 T = geometry::Matrix4::Identity();
  for (int i = 0; i < 6; ++i) {
    T = T * dh(q(i) + off[i], d[i], a[i], al[i]);
  }
  return T;
}

geometry::Matrix4 ur5e_dh_fk(const JointVector& q) {
  const double d[6] = {0.1625, 0, 0, 0.1333, 0.0997, 0.0996};
  const double a[6] = {0, -0.425, -0.3922, 0, 0, 0};
  const double al[6] = {kPi / 2, 0, 0, kPi / 2, -kPi / 2, 0};
  geometry::Matrix4 T = geometry::Matrix4::Identity();
  for (int i = 0; i < 6; ++i) {
    T = T * dh(q(i), d[i], a[i], al[i]);
  }
  return T;
}

JointVector random_q(std::mt19937& rng, const RobotKinematics& k) {
  JointVector q(k.dof());
  for (int i = 0; i < k.dof(); ++i) {
    const auto& l = k.limits()[static_cast<std::size_t>(i)];
    std::uniform_real_distribution<double> u(std::max(l.lower_rad, -kPi), std::min(l.upper_rad, kPi));
    q(i) = u(rng);
  }
  return q;
}

std::filesystem::path write_temp(const std::string& name, const std::string& text) {
  const auto p = std::filesystem::temp_directory_path() / ("palpa-kin-" + name + ".urdf");
  std::ofstream(p) << text;
  return p;
}
} // namespace

TEST(RobotKinematics, LoadsBothRobotsWithLimits) {
  const auto viper = RobotKinematics::load_urdf(kRobots / "viper_s850.urdf");
  EXPECT_EQ(viper->dof(), 6);
  EXPECT_EQ(viper->name(), "viper_s850");
  EXPECT_NEAR(viper->limits()[1].upper_rad, 45.0 * kPi / 180.0, 1e-9);
  EXPECT_NEAR(viper->limits()[2].lower_rad, -29.0 * kPi / 180.0, 1e-9);
  for (const auto& l : viper->limits()) {
    EXPECT_GT(l.velocity_rad_s, 0.0);
  }
  const auto ur = RobotKinematics::load_urdf(kRobots / "ur5e.urdf");
  EXPECT_EQ(ur->dof(), 6);
}

TEST(RobotKinematics, ForwardKinematicsMatchesTheDhProduct) {
  std::mt19937 rng(51);
  auto viper = RobotKinematics::load_urdf(kRobots / "viper_s850.urdf");
  auto ur = RobotKinematics::load_urdf(kRobots / "ur5e.urdf");
  for (int i = 0; i < 200; ++i) {
    const JointVector qv = random_q(rng, *viper);
    EXPECT_LT((viper->forward(qv) - viper_dh_fk(qv)).norm(), 1e-9);
    const JointVector qu = random_q(rng, *ur);
    EXPECT_LT((ur->forward(qu) - ur5e_dh_fk(qu)).norm(), 1e-9);
  }
}

TEST(RobotKinematics, JacobianMatchesNumericalDerivative) {
  std::mt19937 rng(52);
  for (const char* file : {"viper_s850.urdf", "ur5e.urdf"}) {
    auto k = RobotKinematics::load_urdf(kRobots / file);
    kinematics::Jacobian J(6, k->dof());
    const double h = 1e-6;
    for (int trial = 0; trial < 50; ++trial) {
      const JointVector q = random_q(rng, *k);
      k->jacobian(q, J);
      const geometry::Matrix4 M = k->forward(q);
      for (int j = 0; j < k->dof(); ++j) {
        JointVector qp = q, qm = q;
        qp(j) += h;
        qm(j) -= h;
        const geometry::Matrix4 Mp = k->forward(qp), Mm = k->forward(qm);
        geometry::Vector6 num;
        num.head<3>() = (geometry::translation(Mp) - geometry::translation(Mm)) / (2 * h);
        // Angular velocity in base axes: θu of Mp R Mmᵀ / 2h.
        num.tail<3>() =
            geometry::theta_u(geometry::rotation(Mp) * geometry::rotation(Mm).transpose()) / (2 * h);
        EXPECT_LT((J.col(j) - num).norm(), 1e-6) << file << " joint " << j;
      }
      (void)M;
    }
  }
}

TEST(DampedLeastSquares, ExactAwayFromSingularitiesAndBoundedNearThem) {
  std::mt19937 rng(53);
  auto viper = RobotKinematics::load_urdf(kRobots / "viper_s850.urdf");
  kinematics::Jacobian J(6, 6);
  const kinematics::DampedLeastSquaresParams p;
  geometry::Vector6 v;
  v << 0.02, -0.01, 0.03, 0.1, -0.2, 0.05;
  JointVector q(6);
  q << 0.0, -0.5, 1.0, 0.0, 0.8, 0.0; // well-conditioned: σ_min = 0.18
  viper->jacobian(q, J);
  JointVector qdot;
  auto r = kinematics::damped_least_squares(J, v, p, qdot);
  EXPECT_EQ(r.damping, 0.0);
  EXPECT_LT((J * qdot - v).norm(), 1e-12);
  // Wrist singularity (q5 → 0): the undamped inverse blows up, DLS does not.
  q(4) = 1e-5;
  viper->jacobian(q, J);
  ASSERT_LT(Eigen::JacobiSVD<kinematics::Jacobian>(J).singularValues()(5), 1e-4);
  r = kinematics::damped_least_squares(J, v, p, qdot);
  EXPECT_GT(r.damping, 0.9 * p.max_damping);
  const JointVector plain = J.completeOrthogonalDecomposition().solve(v);
  EXPECT_GT(plain.norm(), 1000.0);
  EXPECT_LT(qdot.norm(), 20.0);
}

TEST(Saturation, PreservesDirection) {
  std::vector<kinematics::JointLimits> lim(3);
  lim[0].velocity_rad_s = 1.0;
  lim[1].velocity_rad_s = 2.0;
  lim[2].velocity_rad_s = 0.5;
  JointVector qd(3);
  qd << 0.5, -4.0, 0.25;
  const JointVector before = qd;
  EXPECT_DOUBLE_EQ(kinematics::saturate_preserving_direction(qd, lim), 0.5);
  EXPECT_LT((qd - 0.5 * before).norm(), 1e-15);
  JointVector slow(3);
  slow << 0.1, 0.1, 0.1;
  EXPECT_EQ(kinematics::saturate_preserving_direction(slow, lim), 1.0);
}

// The probe moves by the commanded twist: integrating q̇ for dt gives
// b_M_cp(q + q̇ dt) ≈ b_M_cp(q) exp(v_cp dt).
TEST(RobotKinematics, ProbeTwistBecomesTheRightJointMotion) {
  for (const char* file : {"viper_s850.urdf", "ur5e.urdf"}) {
    auto k = RobotKinematics::load_urdf(kRobots / file);
    // Flange → force sensor (3 cm) → probe tip (12 cm, turned so y_cp is the flange z).
    const geometry::Matrix4 e_M_s = geometry::make_pose(geometry::Matrix3::Identity(), {0, 0, 0.03});
    const geometry::Matrix4 s_M_cp = geometry::make_pose(
        Eigen::AngleAxisd(-kPi / 2, geometry::Vector3::UnitX()).toRotationMatrix(), {0.0, 0.01, 0.12});
    const geometry::Matrix4 e_M_cp = e_M_s * s_M_cp;
    JointVector q(6);
    q << 0.1, -0.5, 1.0, 0.2, 0.8, 0.1; // away from singularities (no damping)
    geometry::Vector6 v;
    v << 0.01, 0.02, -0.015, 0.05, -0.1, 0.08;
    JointVector qdot;
    const auto r = k->joint_velocities(q, e_M_cp, v, {}, qdot);
    EXPECT_EQ(r.scale, 1.0);
    const double dt = 1e-5;
    const geometry::Matrix4 before = k->forward(q) * e_M_cp;
    const geometry::Matrix4 after = k->forward(q + qdot * dt) * e_M_cp;
    const geometry::Matrix4 expected = before * geometry::exp_twist(v, dt);
    EXPECT_LT((after - expected).norm(), 1e-9) << file; // O(dt²)
  }
}

TEST(RobotKinematics, CyclicCallsDoNotAllocate) {
  auto k = RobotKinematics::load_urdf(kRobots / "viper_s850.urdf");
  JointVector q(6);
  q << 0.3, -0.8, 1.9, 0.4, 1.0, 0.2;
  JointVector qdot(6);
  geometry::Vector6 v = geometry::Vector6::Constant(0.01);
  const geometry::Matrix4 e_M_cp = geometry::Matrix4::Identity();
  double sink = 0.0;
  const palpa::test::AllocationCounter counter;
  for (int i = 0; i < 1000; ++i) {
    (void)k->joint_velocities(q, e_M_cp, v, {}, qdot);
    q += 1e-4 * qdot;
    sink += qdot(0);
  }
  EXPECT_EQ(counter.count(), 0u);
  EXPECT_TRUE(std::isfinite(sink));
}

TEST(RobotKinematics, BadUrdfsGiveErrorsNamingTheProblem) {
  const auto expect_error = [](const std::filesystem::path& file, const std::string& needle,
                               const std::string& tip = "flange") {
    try {
      (void)RobotKinematics::load_urdf(file, "base_link", tip);
      ADD_FAILURE() << "accepted " << file;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(file.string()), std::string::npos) << e.what();
    }
  };
  expect_error("/nonexistent/robot.urdf", "cannot open");
  expect_error(write_temp("garbage", "<robot name='x'><link"), "not a valid URDF");
  expect_error(kRobots / "viper_s850.urdf", "tip link 'tool0' not found", "tool0");
  expect_error(write_temp("nolimit", R"(<robot name="r"><link name="base_link"/><link name="flange"/>
      <joint name="j1" type="continuous"><parent link="base_link"/><child link="flange"/>
      <axis xyz="0 0 1"/></joint></robot>)"),
               "joint 'j1': expected a <limit>");
  expect_error(write_temp("floating", R"(<robot name="r"><link name="base_link"/><link name="flange"/>
      <joint name="j1" type="floating"><parent link="base_link"/><child link="flange"/></joint></robot>)"),
               "only fixed, revolute");
}

TEST(InverseKinematics, ReachesPosesOfRandomConfigurationsFromNearbySeeds) {
  std::mt19937 rng(53);
  std::normal_distribution<double> jitter(0.0, 0.15);
  for (const char* file : {"viper_s850.urdf", "ur5e.urdf"}) {
    auto kin = RobotKinematics::load_urdf(kRobots / file);
    int converged = 0;
    for (int i = 0; i < 50; ++i) {
      const JointVector q_true = random_q(rng, *kin);
      const geometry::Matrix4 target = kin->forward(q_true);
      JointVector seed = q_true;
      for (int j = 0; j < seed.size(); ++j) {
        seed(j) += jitter(rng);
      }
      const auto r = kinematics::inverse_kinematics(*kin, target, seed);
      if (r.converged) {
        ++converged;
        // The solution really reaches the target (not only by its own error measure).
        EXPECT_LT((kin->forward(r.q) - target).norm(), 1e-8) << file;
        for (int j = 0; j < r.q.size(); ++j) {
          EXPECT_GE(r.q(j), kin->limits()[static_cast<std::size_t>(j)].lower_rad);
          EXPECT_LE(r.q(j), kin->limits()[static_cast<std::size_t>(j)].upper_rad);
        }
      }
    }
    // Seeds 0.15 rad from a solution: all but configurations near a
    // singularity or a joint limit converge.
    EXPECT_GE(converged, 45) << file;
  }
}

TEST(InverseKinematics, ReportsAnUnreachableTarget) {
  auto kin = RobotKinematics::load_urdf(kRobots / "viper_s850.urdf");
  const geometry::Matrix4 far =
      geometry::make_pose(geometry::Matrix3::Identity(), geometry::Vector3(3.0, 0.0, 0.5));
  const auto r = kinematics::inverse_kinematics(*kin, far, JointVector::Zero(6), 100);
  EXPECT_FALSE(r.converged);
  EXPECT_GT(r.position_error_m, 1.0);
}

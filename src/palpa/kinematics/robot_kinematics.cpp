#include "palpa/kinematics/robot_kinematics.hpp"
#include "palpa/util/require.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>

#include <Eigen/SVD>
#include <kdl/chain.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainjnttojacsolver.hpp>
#include <kdl/jacobian.hpp>
#include <kdl/jntarray.hpp>
#include <urdf_parser/urdf_parser.h>

namespace palpa::kinematics {
namespace {
[[noreturn]] void fail(const std::filesystem::path& file, const std::string& what) {
  throw std::runtime_error("robot model " + file.string() + ": " + what);
}

KDL::Frame to_kdl(const urdf::Pose& p) {
  return {KDL::Rotation::Quaternion(p.rotation.x, p.rotation.y, p.rotation.z, p.rotation.w),
          KDL::Vector(p.position.x, p.position.y, p.position.z)};
}
} // namespace

void DampedLeastSquaresParams::validate() const {
  if (!(std::isfinite(max_damping) && max_damping >= 0.0)) {
    throw std::invalid_argument("kinematics.max_damping = " + std::to_string(max_damping) +
                                ": expected >= 0");
  }
  if (!(std::isfinite(singular_threshold) && singular_threshold > 0.0)) {
    throw std::invalid_argument("kinematics.singular_threshold = " + std::to_string(singular_threshold) +
                                ": expected > 0");
  }
}

struct RobotKinematics::Impl {
  std::string name;
  KDL::Chain chain;
  std::vector<JointLimits> limits;
  std::unique_ptr<KDL::ChainFkSolverPos_recursive> fk;
  std::unique_ptr<KDL::ChainJntToJacSolver> jac;
  KDL::JntArray q_kdl;
  KDL::Jacobian J_kdl;
  Jacobian J;
};

RobotKinematics::RobotKinematics(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
RobotKinematics::~RobotKinematics() = default;

std::unique_ptr<RobotKinematics> RobotKinematics::load_urdf(const std::filesystem::path& urdf,
                                                            const std::string& base_link,
                                                            const std::string& tip_link) {
  std::ifstream in(urdf);
  if (!in) {
    fail(urdf, "cannot open the URDF file");
  }
  std::stringstream text;
  text << in.rdbuf();
  const urdf::ModelInterfaceSharedPtr model = urdf::parseURDF(text.str());
  if (!model) {
    fail(urdf, "not a valid URDF (the XML or a required element failed to parse)");
  }
  if (!model->getLink(base_link)) {
    fail(urdf, "base link '" + base_link + "' not found");
  }
  urdf::LinkConstSharedPtr link = model->getLink(tip_link);
  if (!link) {
    fail(urdf, "tip link '" + tip_link + "' not found");
  }
  // Walk up from the tip to the base, then build the chain base → tip.
  std::vector<urdf::JointConstSharedPtr> joints;
  while (link->name != base_link) {
    if (!link->parent_joint) {
      fail(urdf, "link '" + tip_link + "' is not below base link '" + base_link + "'");
    }
    joints.push_back(link->parent_joint);
    link = model->getLink(link->parent_joint->parent_link_name);
  }
  std::reverse(joints.begin(), joints.end());

  auto impl = std::make_unique<Impl>();
  impl->name = model->getName();
  for (const auto& j : joints) {
    const KDL::Frame F = to_kdl(j->parent_to_joint_origin_transform);
    const KDL::Vector axis(j->axis.x, j->axis.y, j->axis.z);
    KDL::Joint kj;
    switch (j->type) {
    case urdf::Joint::FIXED: kj = KDL::Joint(j->name, KDL::Joint::None); break;
    case urdf::Joint::REVOLUTE:
    case urdf::Joint::CONTINUOUS: kj = KDL::Joint(j->name, F.p, F.M * axis, KDL::Joint::RotAxis); break;
    case urdf::Joint::PRISMATIC: kj = KDL::Joint(j->name, F.p, F.M * axis, KDL::Joint::TransAxis); break;
    default:
      fail(urdf,
           "joint '" + j->name + "': only fixed, revolute, continuous and prismatic joints are supported");
    }
    impl->chain.addSegment(KDL::Segment(j->child_link_name, kj, F));
    if (j->type == urdf::Joint::FIXED) {
      continue;
    }
    if (!j->limits || !(j->limits->velocity > 0.0)) {
      fail(urdf, "joint '" + j->name + "': expected a <limit> with a velocity > 0");
    }
    JointLimits lim;
    lim.name = j->name;
    if (j->type == urdf::Joint::CONTINUOUS) {
      lim.lower_rad = -std::numeric_limits<double>::infinity();
      lim.upper_rad = std::numeric_limits<double>::infinity();
    } else {
      lim.lower_rad = j->limits->lower;
      lim.upper_rad = j->limits->upper;
      if (!(lim.upper_rad > lim.lower_rad)) {
        fail(urdf, "joint '" + j->name + "': expected upper > lower position limit");
      }
    }
    lim.velocity_rad_s = j->limits->velocity;
    impl->limits.push_back(lim);
  }
  const int n = static_cast<int>(impl->chain.getNrOfJoints());
  if (n < 1 || n > kMaxJoints) {
    fail(urdf, "chain '" + base_link + "' → '" + tip_link + "' has " + std::to_string(n) +
                   " joints: expected 1 to " + std::to_string(kMaxJoints));
  }
  impl->fk = std::make_unique<KDL::ChainFkSolverPos_recursive>(impl->chain);
  impl->jac = std::make_unique<KDL::ChainJntToJacSolver>(impl->chain);
  impl->q_kdl.resize(static_cast<unsigned>(n));
  impl->J_kdl.resize(static_cast<unsigned>(n));
  impl->J.resize(6, n);
  return std::unique_ptr<RobotKinematics>(new RobotKinematics(std::move(impl)));
}

int RobotKinematics::dof() const noexcept {
  return static_cast<int>(impl_->limits.size());
}
const std::string& RobotKinematics::name() const noexcept {
  return impl_->name;
}
const std::vector<JointLimits>& RobotKinematics::limits() const noexcept {
  return impl_->limits;
}

geometry::Matrix4 RobotKinematics::forward(const JointVector& q) noexcept {
  impl_->q_kdl.data = q;
  KDL::Frame f;
  (void)impl_->fk->JntToCart(impl_->q_kdl, f);
  geometry::Matrix4 M = geometry::Matrix4::Identity();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      M(r, c) = f.M(static_cast<unsigned>(r), static_cast<unsigned>(c));
    }
    M(r, 3) = f.p(r);
  }
  return M;
}

void RobotKinematics::jacobian(const JointVector& q, Jacobian& J) noexcept {
  impl_->q_kdl.data = q;
  (void)impl_->jac->JntToJac(impl_->q_kdl, impl_->J_kdl);
  J = impl_->J_kdl.data;
}

JointVelocityResult damped_least_squares(const Jacobian& J, const geometry::Vector6& v,
                                         const DampedLeastSquaresParams& p, JointVector& qdot) noexcept {
  const Eigen::JacobiSVD<Jacobian> svd(J, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const auto& s = svd.singularValues();
  JointVelocityResult r;
  r.sigma_min = s.size() > 0 ? s(s.size() - 1) : 0.0;
  if (J.cols() < 6) {
    r.sigma_min = 0.0; // fewer joints than task directions: always rank-deficient in 6-D
  }
  const double ratio = r.sigma_min / p.singular_threshold;
  const double lambda2 = ratio < 1.0 ? (1.0 - ratio * ratio) * p.max_damping * p.max_damping : 0.0;
  r.damping = std::sqrt(lambda2);
  Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 6, 1> coeff = svd.matrixU().transpose() * v;
  for (int i = 0; i < s.size(); ++i) {
    const double d = s(i) * s(i) + lambda2;
    coeff(i) = d > 0.0 ? coeff(i) * s(i) / d : 0.0; // σᵢ/(σᵢ² + λ²)
  }
  qdot = svd.matrixV() * coeff;
  return r;
}

double saturate_preserving_direction(JointVector& qdot, const std::vector<JointLimits>& limits) noexcept {
  double scale = 1.0;
  for (int i = 0; i < qdot.size() && i < static_cast<int>(limits.size()); ++i) {
    const double a = std::abs(qdot(i));
    if (a > limits[static_cast<std::size_t>(i)].velocity_rad_s) {
      scale = std::min(scale, limits[static_cast<std::size_t>(i)].velocity_rad_s / a);
    }
  }
  qdot *= scale;
  return scale;
}

JointVelocityResult RobotKinematics::joint_velocities(const JointVector& q, const geometry::Matrix4& e_M_cp,
                                                      const geometry::Vector6& v_cp,
                                                      const DampedLeastSquaresParams& p,
                                                      JointVector& qdot) noexcept {
  const geometry::Vector6 v_e = geometry::twist_transform(e_M_cp) * v_cp; // 1. flange twist in F_e
  const geometry::Matrix3 b_R_e = geometry::rotation(forward(q));
  geometry::Vector6 v_b;
  v_b.head<3>() = b_R_e * v_e.head<3>(); // 2. in base axes
  v_b.tail<3>() = b_R_e * v_e.tail<3>();
  jacobian(q, impl_->J);
  JointVelocityResult r = damped_least_squares(impl_->J, v_b, p, qdot); // 3.
  r.scale = saturate_preserving_direction(qdot, impl_->limits);         // 4.
  return r;
}

InverseKinematicsResult inverse_kinematics(RobotKinematics& kin, const geometry::Matrix4& b_M_e_target,
                                           const JointVector& seed, int max_iterations, double tol_m,
                                           double tol_rad) {
  InverseKinematicsResult r;
  r.q = seed;
  // Light damping: far from singularities a plain Newton step; near one, a
  // bounded step (the iteration then converges linearly, not quadratically).
  const DampedLeastSquaresParams dls{0.01, 0.01};
  Jacobian J(6, kin.dof());
  JointVector dq(kin.dof());
  for (r.iterations = 0; r.iterations <= max_iterations; ++r.iterations) {
    const geometry::Matrix4 b_M_e = kin.forward(r.q);
    geometry::Vector6 e;
    e.head<3>() = geometry::translation(b_M_e_target) - geometry::translation(b_M_e);
    e.tail<3>() = geometry::theta_u(geometry::rotation(b_M_e_target) * geometry::rotation(b_M_e).transpose());
    r.position_error_m = e.head<3>().norm();
    r.rotation_error_rad = e.tail<3>().norm();
    if (r.position_error_m < tol_m && r.rotation_error_rad < tol_rad) {
      r.converged = true;
      return r;
    }
    if (r.iterations == max_iterations) {
      break;
    }
    kin.jacobian(r.q, J);
    (void)damped_least_squares(J, e, dls, dq);
    r.q += dq;
    for (int i = 0; i < r.q.size(); ++i) {
      const auto& l = kin.limits()[static_cast<std::size_t>(i)];
      r.q(i) = std::clamp(r.q(i), l.lower_rad, l.upper_rad);
    }
  }
  return r;
}

} // namespace palpa::kinematics

#pragma once
/// @file
/// Serial-arm kinematics from a URDF (urdfdom) evaluated with orocos-KDL:
/// forward kinematics of the flange, its Jacobian, and the resolved-rate map
/// from a probe twist to joint velocities. Shared by the simulated robot and
/// any real robot commanded in joint velocity.
///
/// Probe twist to joints (DESIGN.md data flow, probe → robot):
///  1. v_e = e_V_cp v_cp: the probe twist (in F_cp) as the flange twist (in
///     F_e), with e_M_cp = e_M_s · s_M_cp the fixed flange → force sensor →
///     probe transforms (geometry::twist_transform);
///  2. v_b = diag(b_R_e, b_R_e) v_e: in base axes, at the flange origin, the
///     twist KDL's Jacobian J(q) (6 × n, rows v then ω) produces;
///  3. q̇ = J⁺_λ v_b, the damped least-squares inverse (Nakamura & Hanafusa
///     1986; Maciejewski & Klein 1988): with J = U Σ Vᵀ,
///     q̇ = Σᵢ σᵢ/(σᵢ² + λ²) vᵢ uᵢᵀ v_b, and a damping that is zero away from
///     singularities and grows as the smallest singular value falls:
///     λ² = (1 − (σ_min/ε)²) λ_max² if σ_min < ε, else 0;
///  4. saturation preserving direction: q̇ ← q̇ · min(1, minᵢ q̇maxᵢ/|q̇ᵢ|).
///
/// `load_urdf` allocates and throws (configure time); forward(), jacobian()
/// and joint_velocities() are real-time safe (preallocated KDL buffers,
/// fixed-maximum-size Eigen).

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "palpa/geometry/se3.hpp"

namespace palpa::kinematics {

inline constexpr int kMaxJoints = 8;
using JointVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxJoints, 1>;
using Jacobian = Eigen::Matrix<double, 6, Eigen::Dynamic, 0, 6, kMaxJoints>;

struct JointLimits {
  std::string name;
  double lower_rad = 0.0;
  double upper_rad = 0.0;
  double velocity_rad_s = 0.0;
};

struct DampedLeastSquaresParams {
  double max_damping = 0.04;        ///< λ_max (m, since J mixes m/rad; documented units of σ)
  double singular_threshold = 0.04; ///< ε: damping starts when σ_min < ε

  void validate() const;
};

/// Result of the resolved-rate map, for logging.
struct JointVelocityResult {
  double sigma_min = 0.0; ///< smallest singular value of J
  double damping = 0.0;   ///< λ used
  double scale = 1.0;     ///< saturation factor applied (1 = none)
};

class RobotKinematics final {
public:
  /// Loads `urdf` and builds the chain from `base_link` to `tip_link`.
  /// Throws std::runtime_error naming the file and the link or joint at fault.
  static std::unique_ptr<RobotKinematics> load_urdf(const std::filesystem::path& urdf,
                                                    const std::string& base_link = "base_link",
                                                    const std::string& tip_link = "flange");
  ~RobotKinematics();
  RobotKinematics(const RobotKinematics&) = delete;
  RobotKinematics& operator=(const RobotKinematics&) = delete;
  RobotKinematics(RobotKinematics&&) = delete;
  RobotKinematics& operator=(RobotKinematics&&) = delete;

  [[nodiscard]] int dof() const noexcept;
  [[nodiscard]] const std::string& name() const noexcept;
  [[nodiscard]] const std::vector<JointLimits>& limits() const noexcept;

  /// Flange pose b_M_e for joint positions q (size dof()). Real-time safe.
  [[nodiscard]] geometry::Matrix4 forward(const JointVector& q) noexcept;
  /// Jacobian of the flange (base axes, flange origin), 6 × dof. Real-time safe.
  void jacobian(const JointVector& q, Jacobian& J) noexcept;

  /// Steps 1-4 above: joint velocities for the probe twist `v_cp` (in F_cp),
  /// with `e_M_cp` the flange → probe transform. Real-time safe.
  JointVelocityResult joint_velocities(const JointVector& q, const geometry::Matrix4& e_M_cp,
                                       const geometry::Vector6& v_cp, const DampedLeastSquaresParams& p,
                                       JointVector& qdot) noexcept;

private:
  struct Impl;
  explicit RobotKinematics(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// Result of inverse_kinematics().
struct InverseKinematicsResult {
  JointVector q;
  bool converged = false;
  double position_error_m = 0.0;
  double rotation_error_rad = 0.0;
  int iterations = 0;
};

/// Numerical inverse kinematics of the flange, for configure time (a start
/// pose from a scenario): Newton steps q ← clamp(q + J⁺_λ e) on the pose
/// error e = (b_t* − b_t, θu(b_R* b_Rᵀ)) in base axes, from `seed`, with the
/// damped least-squares inverse above and the joint position limits. Stops
/// when |position error| < tol_m and |rotation error| < tol_rad. Not
/// real-time: iterates up to `max_iterations` times. Which of several
/// solutions it finds depends on the seed: give one near the intended
/// posture (elbow up, wrist not flipped).
[[nodiscard]] InverseKinematicsResult inverse_kinematics(RobotKinematics& kin,
                                                         const geometry::Matrix4& b_M_e_target,
                                                         const JointVector& seed, int max_iterations = 500,
                                                         double tol_m = 1e-9, double tol_rad = 1e-9);

/// Step 3 alone: damped least-squares q̇ = J⁺_λ v. Real-time safe.
JointVelocityResult damped_least_squares(const Jacobian& J, const geometry::Vector6& v,
                                         const DampedLeastSquaresParams& p, JointVector& qdot) noexcept;

/// Step 4 alone: scales q̇ so that no |q̇ᵢ| exceeds its limit; returns the scale.
double saturate_preserving_direction(JointVector& qdot, const std::vector<JointLimits>& limits) noexcept;

} // namespace palpa::kinematics

#pragma once
/// @file
/// A scripted handler motion (the simulated operator of `palpa control-demo`
/// and `palpa sim`): D(t) composes the segments in order, each a translation
/// and a θu rotation expressed in the handler frame, applied with a
/// raised-cosine progress over [start_s, end_s] (zero velocity at both ends,
/// as a hand starts and stops). The handler pose is b_M_h(t) = b_M_h0 · D(t).

#include <cmath>
#include <numbers>
#include <vector>

#include "palpa/geometry/se3.hpp"

namespace palpa::runtime {

struct HandlerSegment {
  double start_s = 0.0;
  double end_s = 0.0;
  geometry::Vector3 translation_m = geometry::Vector3::Zero();   ///< in the handler frame
  geometry::Vector3 rotation_tu_rad = geometry::Vector3::Zero(); ///< θu in the handler frame
};

/// 0 before t0, 1 after t1, (1 − cos(π (t − t0)/(t1 − t0)))/2 between.
[[nodiscard]] inline double raised_cosine(double t, double t0, double t1) noexcept {
  if (t <= t0) {
    return 0.0;
  }
  if (t >= t1) {
    return 1.0;
  }
  return 0.5 * (1.0 - std::cos(std::numbers::pi * (t - t0) / (t1 - t0)));
}

/// D(t). Real-time safe (no allocation).
[[nodiscard]] inline geometry::Matrix4 handler_displacement(const std::vector<HandlerSegment>& script,
                                                            double t) noexcept {
  geometry::Matrix4 D = geometry::Matrix4::Identity();
  for (const auto& s : script) {
    const double a = raised_cosine(t, s.start_s, s.end_s);
    D = D * geometry::make_pose(geometry::rotation_from_theta_u(a * s.rotation_tu_rad), a * s.translation_m);
  }
  return D;
}

} // namespace palpa::runtime

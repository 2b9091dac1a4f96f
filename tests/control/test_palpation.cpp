// Eq. (1) and Eq. (2): closed forms, derivative, and closed-loop decay
// against a linear spring whose stiffness differs from the estimate K.
#include <cmath>
#include <limits>
#include <numbers>

#include <gtest/gtest.h>

#include "palpa/control/palpation.hpp"

using namespace palpa::control;

namespace {
PalpationParams params() {
  PalpationParams p;
  p.f0_N = 5.0;
  p.delta_f_N = 3.0;
  p.period_s = 2.0;
  p.rate_hz = 1000.0;
  return p;
}
} // namespace

TEST(Eq1, StartHalfPeriodAndPeriodicity) {
  const PalpationParams p = params();
  const double T = p.period_s * p.rate_hz;
  EXPECT_NEAR(eq1_desired_force(p, 0.0).f_N, p.f0_N, 1e-12);                   // F0 at k = 0
  EXPECT_NEAR(eq1_desired_force(p, T / 2.0).f_N, p.f0_N + p.delta_f_N, 1e-12); // F0 + ΔF at T/2
  EXPECT_NEAR(eq1_desired_force(p, T).f_N, p.f0_N, 1e-12);
  EXPECT_NEAR(eq1_desired_force(p, T / 4.0).f_N, p.f0_N + p.delta_f_N / 2.0, 1e-12);
  for (double k = 0.0; k < T; k += 37.0) {
    EXPECT_NEAR(eq1_desired_force(p, k).f_N, eq1_desired_force(p, k + 3.0 * T).f_N, 1e-9);
    const double f = eq1_desired_force(p, k).f_N;
    EXPECT_GE(f, p.f0_N - 1e-12);
    EXPECT_LE(f, p.f0_N + p.delta_f_N + 1e-12);
  }
  // Minimum with zero slope at the start: the oscillation begins without a step.
  EXPECT_NEAR(eq1_desired_force(p, 0.0).df_N_per_s, 0.0, 1e-12);
}

TEST(Eq1, DerivativeMatchesFiniteDifference) {
  const PalpationParams p = params();
  const double h_s = 1e-6;
  for (double t : {0.1, 0.4, 0.9, 1.3, 1.77}) {
    const double k = t * p.rate_hz;
    const double numeric =
        (eq1_desired_force(p, k + h_s * p.rate_hz).f_N - eq1_desired_force(p, k - h_s * p.rate_hz).f_N) /
        (2.0 * h_s);
    EXPECT_NEAR(eq1_desired_force(p, k).df_N_per_s, numeric, 1e-5);
  }
}

TEST(Eq1, PeriodInSecondsIsConvertedWithTheLoopRate) {
  PalpationParams a = params();
  PalpationParams b = params();
  b.rate_hz = 500.0; // same period in seconds, half as many samples
  for (double t : {0.0, 0.3, 1.0, 1.6}) {
    EXPECT_NEAR(eq1_desired_force(a, t * a.rate_hz).f_N, eq1_desired_force(b, t * b.rate_hz).f_N, 1e-12);
  }
}

TEST(DesiredForceProfile, RampHoldAndOscillationAreContinuous) {
  const PalpationParams p = params();
  const double f_engage = 0.4;
  EXPECT_NEAR(desired_force(p, 0.0, f_engage).f_N, f_engage, 1e-12);
  EXPECT_NEAR(desired_force(p, 0.0, f_engage).df_N_per_s, 0.0, 1e-12);
  // No jumps anywhere on a 1 ms grid: |Δf| bounded by max slope · dt.
  const double dt = 1e-3;
  const double max_slope = std::max(std::numbers::pi * p.delta_f_N / p.period_s,
                                    std::numbers::pi / 2.0 * (p.f0_N - f_engage) / p.ramp_s);
  double prev = desired_force(p, 0.0, f_engage).f_N;
  for (double t = dt; t < 8.0; t += dt) {
    const double f = desired_force(p, t, f_engage).f_N;
    EXPECT_LE(std::abs(f - prev), max_slope * dt * 1.0001) << "t=" << t;
    prev = f;
  }
  EXPECT_NEAR(desired_force(p, p.ramp_s + 0.01, f_engage).f_N, p.f0_N, 1e-12);
  EXPECT_NEAR(desired_force(p, p.oscillation_delay_s, f_engage).f_N, p.f0_N, 1e-12);
  EXPECT_NEAR(desired_force(p, p.oscillation_delay_s + p.period_s / 2.0, f_engage).f_N, p.f0_N + p.delta_f_N,
              1e-9);
}

TEST(ForceTask, InteractionMatrixPseudoInverseAndProjector) {
  PalpationParams p = params();
  p.contact_stiffness_N_per_m = 750.0;
  const ForceTask task(p);
  EXPECT_DOUBLE_EQ(task.L_f()(1), 750.0);
  EXPECT_NEAR(task.L_f_pinv()(1), 1.0 / 750.0, 1e-18);
  EXPECT_NEAR((task.L_f() * task.L_f_pinv())(0, 0), 1.0, 1e-15);
  Eigen::Matrix<double, 6, 6> expected = Eigen::Matrix<double, 6, 6>::Identity();
  expected(1, 1) = 0.0;
  EXPECT_LT((task.P_f() - expected).norm(), 1e-15);
  // v_f acts along y_cp only: pushes in when the force is too low.
  const Vector6 v = task.velocity(2.0, ForceSetpoint{5.0, 0.0});
  EXPECT_NEAR(v(1), p.lambda_f_per_s * 3.0 / 750.0, 1e-15);
  EXPECT_EQ((v - v(1) * Vector6::Unit(1)).norm(), 0.0);
}

// Against a spring of true stiffness K_true, ṡ_f = K_true v_y, so
// e_f decays at the rate λ_f K_true / K (discretely: (1 − λ K_true/K dt)^k).
TEST(ForceTask, ErrorDecaysAtLambdaTimesStiffnessRatio) {
  for (double ratio : {0.5, 1.0, 1.8}) {
    PalpationParams p = params();
    p.contact_stiffness_N_per_m = 1000.0;
    const double K_true = ratio * p.contact_stiffness_N_per_m;
    const ForceTask task(p);
    const double dt = 1.0 / p.rate_hz;
    double depth_m = 0.001; // s_f = K_true · depth
    const ForceSetpoint target{5.0, 0.0};
    const double e0 = K_true * depth_m - target.f_N;
    for (int k = 1; k <= 300; ++k) {
      depth_m += task.velocity(K_true * depth_m, target)(1) * dt;
      const double e = K_true * depth_m - target.f_N;
      const double rate = p.lambda_f_per_s * ratio;
      EXPECT_NEAR(e, e0 * std::pow(1.0 - rate * dt, k), 1e-9);
      // and the continuous-time exponential within the Euler error:
      // (1 − x)^k = e^{−kx}(1 − k x²/2 + …) for x = rate·dt.
      const double x = rate * dt;
      EXPECT_NEAR(e / e0, std::exp(-rate * k * dt), 0.6 * k * x * x * std::exp(-rate * k * dt));
    }
  }
}

TEST(ForceTask, FeedForwardRemovesTheTrackingLagOfASinusoid) {
  const auto rms_error = [](bool ff) {
    PalpationParams p = params();
    p.feed_forward = ff;
    const ForceTask task(p);
    const double K = p.contact_stiffness_N_per_m; // exact stiffness
    const double dt = 1.0 / p.rate_hz;
    double depth_m = p.f0_N / K;
    double sum2 = 0.0;
    int n = 0;
    for (double t = 0.0; t < 3.0 * p.period_s; t += dt) {
      const ForceSetpoint s = eq1_desired_force(p, t * p.rate_hz);
      const double f = K * depth_m;
      if (t > p.period_s) {
        sum2 += (f - s.f_N) * (f - s.f_N);
        ++n;
      }
      depth_m += task.velocity(f, s)(1) * dt;
    }
    return std::sqrt(sum2 / n);
  };
  const double without = rms_error(false);
  const double with = rms_error(true);
  // First-order lag: error amplitude ≈ (ΔF/2)·ω/λ ≈ 0.31 N, RMS ≈ 0.22 N.
  EXPECT_GT(without, 0.15);
  EXPECT_LT(without, 0.3);
  EXPECT_LT(with, 0.02 * without);
}

TEST(PalpationParams, RejectsOutOfRangeValuesNamingTheKey) {
  const auto message = [](auto mutate) {
    PalpationParams p;
    mutate(p);
    try {
      p.validate();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(message([](PalpationParams& p) { p.f0_N = -1.0; }).find("palpation.f0_N"), std::string::npos);
  EXPECT_NE(message([](PalpationParams& p) { p.period_s = 0.001; }).find("palpation.period_s"),
            std::string::npos);
  EXPECT_NE(message([](PalpationParams& p) { p.lambda_f_per_s = 600.0; }).find("lambda_f_per_s"),
            std::string::npos);
  EXPECT_NE(message([](PalpationParams& p) {
              p.contact_stiffness_N_per_m = 0.0;
            }).find("contact_stiffness_N_per_m"),
            std::string::npos);
  EXPECT_NE(message([](PalpationParams& p) { p.delta_f_N = std::nan(""); }).find("delta_f_N"),
            std::string::npos);
  EXPECT_NE(message([](PalpationParams& p) { p.oscillation_delay_s = 0.5; }).find("oscillation_delay_s"),
            std::string::npos);
  EXPECT_EQ(message([](PalpationParams&) {}), "accepted");
}

TEST(ForceTask, SetContactStiffnessEqualsATaskBuiltWithThatStiffness) {
  PalpationParams p = params();
  ForceTask task(p);
  for (double K : {150.0, 1234.5, 9000.0}) {
    ASSERT_TRUE(task.set_contact_stiffness(K));
    PalpationParams q = p;
    q.contact_stiffness_N_per_m = K;
    const ForceTask fresh(q); // L_f⁺ by SVD
    EXPECT_LT((task.L_f() - fresh.L_f()).norm(), 1e-12);
    EXPECT_LT((task.L_f_pinv() - fresh.L_f_pinv()).norm(), 1e-15);
    EXPECT_LT((task.P_f() - fresh.P_f()).norm(), 1e-15);
    const ForceSetpoint sp{6.0, 1.0};
    EXPECT_LT((task.velocity(4.5, sp) - fresh.velocity(4.5, sp)).norm(), 1e-15);
  }
  for (double bad : {0.0, -5.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    EXPECT_FALSE(task.set_contact_stiffness(bad));
    EXPECT_DOUBLE_EQ(task.L_f()(1), 9000.0); // unchanged
  }
}

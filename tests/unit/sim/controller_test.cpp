#include "dplan/sim/controller.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>

#include "dplan/core/error.hpp"

namespace dplan::sim {
namespace {

const scenario::VehicleParameters kPacifica = scenario::VehicleParameters::pacifica();

// A trajectory along a straight line or a circle at constant speed, every 0.1 s for 8 s.
Trajectory straight(double v, double y = 0.0, double t0 = 0.0) {
  std::vector<EgoDynamicState> states;
  for (int k = 0; k <= 80; ++k) {
    EgoDynamicState s;
    s.time_us = static_cast<std::int64_t>((t0 + 0.1 * k) * 1e6);
    s.rear_axle = {v * 0.1 * k, y, 0.0};
    s.v_lon = v;
    states.push_back(s);
  }
  return Trajectory(states);
}

TEST(BicycleModel, OneStepMatchesHandComputedValues) {
  KinematicBicycleModel model(kPacifica);
  EgoDynamicState s;
  s.v_lon = 10.0;
  const EgoDynamicState n = model.propagate(s, {3.0, 0.5}, 0.1);
  // Filters: a_f = 0.1 / 0.3 * 3 = 1; steering 0 + (0.1 / 0.15) * (0.1 * 0.5) = 1/30.
  EXPECT_NEAR(n.a_lon, 1.0, 1e-12);
  EXPECT_NEAR(n.steering_angle, 1.0 / 30.0, 1e-12);
  EXPECT_NEAR(n.steering_rate, 1.0 / 3.0, 1e-12);
  // Euler with the values before the update: x += 0.1 * 10; the heading uses the old steering.
  EXPECT_NEAR(n.rear_axle.x, 1.0, 1e-12);
  EXPECT_NEAR(n.rear_axle.y, 0.0, 1e-12);
  EXPECT_NEAR(n.rear_axle.heading, 0.0, 1e-12);
  EXPECT_NEAR(n.v_lon, 10.1, 1e-12);
  EXPECT_EQ(n.v_lat, 0.0);
  EXPECT_EQ(n.a_lat, 0.0);
  const double omega = 10.1 * std::tan(1.0 / 30.0) / 3.089;
  EXPECT_NEAR(n.yaw_rate, omega, 1e-12);
  EXPECT_NEAR(n.yaw_accel, omega / 0.1, 1e-9);
  EXPECT_EQ(n.time_us, 100000);
}

TEST(BicycleModel, SteeringIsClippedAndSpeedMayGoNegative) {
  KinematicBicycleModel model(kPacifica);
  EgoDynamicState s;
  s.steering_angle = 1.04;
  s.v_lon = 0.05;
  s.a_lon = -3.0;
  const EgoDynamicState n = model.propagate(s, {-3.0, 10.0}, 0.1);
  EXPECT_NEAR(n.steering_angle, M_PI / 3, 1e-12);
  EXPECT_LT(n.v_lon, 0.0);  // nuPlan does not clamp at 0
  // The heading used the previous steering angle.
  EXPECT_NEAR(n.rear_axle.heading, 0.1 * 0.05 * std::tan(1.04) / 3.089, 1e-12);
}

TEST(ReferenceProfiles, RecoverConstantSpeedAndCircleCurvature) {
  const double v = 8.0;
  const double r = 40.0;
  std::vector<double> t;
  std::vector<geometry::Pose2> poses;
  for (int k = 0; k <= 80; ++k) {
    const double a = v * 0.1 * k / r;
    t.push_back(0.1 * k);
    poses.push_back({r * std::sin(a), r * (1 - std::cos(a)), a});
  }
  const auto p = fit_reference_profiles(t, poses, 0.1, 1e-4, 1e-2, 1e-10);
  ASSERT_EQ(p.velocity.size(), 80U);
  ASSERT_EQ(p.curvature.size(), 80U);
  // Chords are slightly shorter than arcs: v * sinc(half angle).
  for (std::size_t i = 5; i < 75; ++i) {
    EXPECT_NEAR(p.velocity[i], v, 0.01);
    EXPECT_NEAR(p.curvature[i], 1.0 / r, 2e-4);
  }
}

// The closed-form normal equations of fit_reference_profiles against the plain dense least
// squares of nuPlan's tracker_utils (A built row by row, pinv(A^T A + penalty) A^T y).
TEST(ReferenceProfiles, ClosedFormMatchesDenseLeastSquares) {
  std::vector<double> t;
  std::vector<geometry::Pose2> poses;
  double x = 0, y = 0, h = 0.3, v = 6.0;
  for (int k = 0; k <= 40; ++k) {
    t.push_back(0.1 * k);
    poses.push_back({x, y, h});
    x += 0.1 * v * std::cos(h);
    y += 0.1 * v * std::sin(h);
    h += 0.02 * std::sin(0.3 * k);
    v += 0.1 * std::cos(0.2 * k);
  }
  const double dt = 0.1;
  const auto p = fit_reference_profiles(t, poses, dt, 1e-4, 1e-2, 1e-10);
  const int m = 40;
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(2 * m, m);
  Eigen::VectorXd yv(2 * m);
  for (int k = 0; k < m; ++k) {
    yv(2 * k) = poses[k + 1].x - poses[k].x;
    yv(2 * k + 1) = poses[k + 1].y - poses[k].y;
    a(2 * k, 0) = std::cos(poses[k].heading) * dt;
    a(2 * k + 1, 0) = std::sin(poses[k].heading) * dt;
    for (int j = 1; j <= k; ++j) {
      a(2 * k, j) = std::cos(poses[k].heading) * dt * dt;
      a(2 * k + 1, j) = std::sin(poses[k].heading) * dt * dt;
    }
  }
  Eigen::MatrixXd r = Eigen::MatrixXd::Zero(m - 2, m);
  for (int i = 0; i < m - 2; ++i) {
    r(i, i + 1) = -1;
    r(i, i + 2) = 1;
  }
  const Eigen::VectorXd xv = (a.transpose() * a + 1e-4 * r.transpose() * r)
                                 .completeOrthogonalDecomposition()
                                 .pseudoInverse() *
                             a.transpose() * yv;
  EXPECT_NEAR(p.velocity[0], xv(0), 1e-9);
  for (int j = 1; j < m; ++j) EXPECT_NEAR(p.acceleration[j - 1], xv(j), 1e-7);
  Eigen::MatrixXd ah = Eigen::MatrixXd::Zero(m, m);
  Eigen::VectorXd yh(m);
  for (int k = 0; k < m; ++k) {
    yh(k) = geometry::angle_diff(poses[k + 1].heading, poses[k].heading);
    ah(k, 0) = p.velocity[k] * dt;
    for (int j = 1; j <= k; ++j) ah(k, j) = p.velocity[k] * dt * dt;
  }
  Eigen::MatrixXd q = 1e-2 * Eigen::MatrixXd::Identity(m, m);
  q(0, 0) = 1e-10;
  const Eigen::VectorXd xk =
      (ah.transpose() * ah + q).completeOrthogonalDecomposition().pseudoInverse() * ah.transpose() *
      yh;
  EXPECT_NEAR(p.curvature[0], xk(0), 1e-9);
  for (int j = 1; j < m; ++j) EXPECT_NEAR(p.curvature_rate[j - 1], xk(j), 1e-7);
}

TEST(LqrTracker, LongitudinalGainIsTenElevenths) {
  LqrTracker tracker(kPacifica);
  EgoDynamicState s;
  s.v_lon = 8.0;
  const TrackerCommand c = tracker.track(s, straight(10.0));
  EXPECT_NEAR(c.accel, 10.0 / 11.0 * (10.0 - 8.0), 1e-6);
  EXPECT_NEAR(c.steering_rate, 0.0, 1e-9);
}

TEST(LqrTracker, StoppingBranch) {
  LqrTracker tracker(kPacifica);
  EgoDynamicState s;
  s.v_lon = 0.1;
  const TrackerCommand c = tracker.track(s, straight(0.0));
  EXPECT_NEAR(c.accel, -0.5 * 0.1, 1e-9);
  EXPECT_EQ(c.steering_rate, 0.0);
}

TEST(LqrTracker, SteersBackTowardsTheReference) {
  LqrTracker tracker(kPacifica);
  EgoDynamicState s;
  s.v_lon = 10.0;
  s.rear_axle.y = 0.5;  // half a metre left of the reference
  EXPECT_LT(tracker.track(s, straight(10.0)).steering_rate, 0.0);
  s.rear_axle.y = -0.5;
  EXPECT_GT(tracker.track(s, straight(10.0)).steering_rate, 0.0);
}

TEST(TwoStageController, ClosedLoopConvergesOntoTheLine) {
  TwoStageController controller(kPacifica);
  EgoDynamicState s;
  s.v_lon = 9.0;
  s.rear_axle.y = 1.0;
  for (int k = 0; k < 100; ++k) {
    const double t = 0.1 * k;
    s = controller.step(s, straight(10.0, 0.0, t), static_cast<std::int64_t>((t + 0.1) * 1e6));
    // A fresh reference starting now at the ego's x keeps the target ahead.
    s.rear_axle.x = 0.0;
  }
  EXPECT_NEAR(s.rear_axle.y, 0.0, 0.05);
  EXPECT_NEAR(s.v_lon, 10.0, 0.05);
  EXPECT_NEAR(s.rear_axle.heading, 0.0, 0.01);
}

TEST(Trajectory, InterpolatesHeadingAcrossPi) {
  std::vector<EgoDynamicState> states(2);
  states[0].rear_axle = {0, 0, 3.1};
  states[1].time_us = 100000;
  states[1].rear_axle = {1, 0, -3.1};
  const Trajectory traj(states);
  const auto mid = traj.at(50000);
  EXPECT_NEAR(std::abs(mid.rear_axle.heading), M_PI, 1e-9);
  EXPECT_NEAR(mid.rear_axle.x, 0.5, 1e-12);
  EXPECT_THROW(Trajectory({states[1], states[0]}), Error);
}

}  // namespace
}  // namespace dplan::sim

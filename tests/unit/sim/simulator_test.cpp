#include "dplan/sim/simulator.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "dplan/core/error.hpp"
#include "dplan/planners/idm_planner.hpp"
#include "dplan/planners/log_replay_planner.hpp"
#include "support/test_support.hpp"

namespace dplan::sim {
namespace {

// The test scenario extended to 15 s: ego at 10 m/s, lead at 8 m/s 30 m ahead, a cone at x=150.
scenario::Scenario long_scenario() {
  scenario::Scenario sc = test::make_test_scenario();
  const std::size_t n = 171;  // 2 s history + 15 s
  sc.timestamps_us.clear();
  sc.ego.states.resize(n);
  for (auto& t : sc.tracks) t.states.resize(n);
  for (auto& tl : sc.traffic_lights) tl.states.assign(n, scenario::TrafficLightState::kGreen);
  for (std::size_t t = 0; t < n; ++t) {
    sc.timestamps_us.push_back(static_cast<std::int64_t>(t) * 100000);
    auto& e = sc.ego.states[t];
    e = {};
    e.x = 2.0 + 1.0 * static_cast<double>(t);
    e.v_lon = 10.0;
    e.valid = true;
    auto& l = sc.tracks[0].states[t];
    l = {};
    l.x = 35.0 + 0.8 * static_cast<double>(t);
    l.vx = 8.0;
    l.length = 4.5;
    l.width = 1.9;
    l.height = 1.5;
    l.valid = true;
    sc.tracks[1].states[t] = sc.tracks[1].states[0];
    sc.tracks[1].states[t].valid = true;
  }
  sc.current_step = 20;
  return sc;
}

TEST(BrakingTrajectory, StopsAlongTheHeadingAndStaysFinite) {
  EgoDynamicState now;
  now.time_us = 500'000;
  now.rear_axle = {1.0, 2.0, M_PI / 2};
  now.v_lon = 9.0;
  const Trajectory t = braking_trajectory(now);
  ASSERT_EQ(t.size(), 81u);
  EXPECT_DOUBLE_EQ(t.states().back().v_lon, 0.0);
  EXPECT_NEAR(t.states().back().rear_axle.x, 1.0, 1e-9);
  EXPECT_NEAR(t.states().back().rear_axle.y, 2.0 + 81.0 / 6.0, 1e-6);  // v^2 / 2a = 13.5 m
  now.v_lon = std::nan("");
  now.rear_axle.x = std::numeric_limits<double>::infinity();
  const Trajectory from_bad = braking_trajectory(now);
  for (const auto& s : from_bad.states()) {
    EXPECT_TRUE(std::isfinite(s.rear_axle.x) && std::isfinite(s.rear_axle.y) &&
                std::isfinite(s.v_lon));
  }
}

// The simulator's own straight-line stop before it shared the planners' braking trajectory
// integrated s += 0.05 (v + v'); 0.5 (v + v') 0.1 rounds to the same double (0.05 is 0.1 / 2
// in binary too), so every fallback the simulator drives is bit for bit what it was.
TEST(BrakingTrajectory, EqualsTheSimulatorsFormerStopBitForBit) {
  for (const double v0 : {0.0, 0.3, 4.2, 9.0, 13.89, 29.7}) {
    EgoDynamicState now;
    now.time_us = 1'200'000;
    now.rear_axle = {664512.31, 3997045.87, -2.4};
    now.v_lon = v0;
    now.v_lat = 0.4;
    now.steering_angle = 0.1;
    const Trajectory t = braking_trajectory(now);
    double v = v0, s = 0.0;
    ASSERT_EQ(t.size(), 81u);
    for (int k = 0; k <= 80; ++k) {
      const EgoDynamicState& st = t.states()[static_cast<std::size_t>(k)];
      const geometry::Pose2 p = now.rear_axle.advanced(s);
      EXPECT_EQ(st.time_us, now.time_us + k * 100000);
      EXPECT_EQ(st.rear_axle.x, p.x) << v0 << " " << k;
      EXPECT_EQ(st.rear_axle.y, p.y) << v0 << " " << k;
      EXPECT_EQ(st.rear_axle.heading, p.heading);
      EXPECT_EQ(st.v_lon, v);
      EXPECT_EQ(st.a_lon, v > 0.0 ? -3.0 : 0.0);
      EXPECT_EQ(st.v_lat, 0.0);
      EXPECT_EQ(st.steering_angle, 0.0);
      const double v_next = std::max(0.0, v - 3.0 * 0.1);
      s += 0.05 * (v + v_next);
      v = v_next;
    }
  }
}

TEST(Simulator, LogReplayFollowsTheLogAndRecordsNuplansHistory) {
  const auto sc = long_scenario();
  planners::LogReplayPlanner expert;
  SimulationConfig cfg;
  const SimulationHistory h = simulate(sc, expert, cfg);
  const std::size_t n = sc.num_steps() - 20;  // iterations of the scenario
  EXPECT_EQ(h.expert.size(), n);
  EXPECT_EQ(h.ego.size(), n - 1);
  EXPECT_EQ(h.observations.size(), n - 1);
  EXPECT_EQ(h.traffic_lights.size(), n - 1);
  for (std::size_t i = 0; i < h.ego.size(); ++i) {
    EXPECT_NEAR(h.ego[i].rear_axle.x, h.expert[i].rear_axle.x, 0.05) << i;
    EXPECT_NEAR(h.ego[i].rear_axle.y, 0.0, 1e-6);
    EXPECT_EQ(h.ego[i].time_us, sc.timestamps_us[20 + i]);
  }
  EXPECT_EQ(h.observations[0].objects.size(), 2U);
}

TEST(Simulator, MaxDurationAndStartStep) {
  const auto sc = long_scenario();
  planners::ConstantVelocityPlanner cv;
  SimulationConfig cfg;
  cfg.start_step = 30;
  cfg.max_duration_s = 5.0;
  const auto h = simulate(sc, cv, cfg);
  EXPECT_EQ(h.expert.size(), 51U);
  EXPECT_EQ(h.ego.size(), 50U);
  EXPECT_EQ(h.start_step, 30U);
  cfg.start_step = sc.num_steps() - 1;
  EXPECT_THROW(simulate(sc, cv, cfg), DataError);
}

TEST(Simulator, IdmPlannerKeepsAGapToTheSlowerLead) {
  const auto sc = long_scenario();
  planners::IdmPlanner idm;
  for (auto mode : {ObservationMode::kNonReactive, ObservationMode::kReactive}) {
    SimulationConfig cfg;
    cfg.mode = mode;
    const auto h = simulate(sc, idm, cfg);
    double min_gap = 1e9;
    for (std::size_t i = 0; i < h.ego.size(); ++i) {
      const auto ego = h.ego[i].footprint(h.vehicle);
      EXPECT_TRUE(std::isfinite(h.ego[i].rear_axle.x));
      for (const auto& o : h.observations[i].objects) {
        if (o.track_id != 7) continue;
        min_gap = std::min(min_gap, geometry::signed_distance(ego, o.box));
      }
      EXPECT_LT(std::abs(h.ego[i].rear_axle.y), 0.3);  // stays in its lane
    }
    EXPECT_GT(min_gap, 1.0) << to_string(mode);
    EXPECT_LT(h.ego.back().v_lon, 9.5) << to_string(mode);  // slowed behind the 8 m/s lead
  }
}

TEST(Simulator, ReactiveAgentsFollowTheirLane) {
  const auto sc = long_scenario();
  planners::ConstantVelocityPlanner cv;
  SimulationConfig cfg;
  cfg.mode = ObservationMode::kReactive;
  cfg.max_duration_s = 3.0;
  const auto h = simulate(sc, cv, cfg);
  // The lead (track 7) became an IDM agent: it is snapped to lane 1's baseline and moves on.
  const auto find = [](const Detections& d, std::int64_t id) -> const TrackedObject* {
    for (const auto& o : d.objects) {
      if (o.track_id == id) return &o;
    }
    return nullptr;
  };
  const auto* first = find(h.observations.front(), 7);
  const auto* last = find(h.observations.back(), 7);
  ASSERT_NE(first, nullptr);
  ASSERT_NE(last, nullptr);
  EXPECT_NEAR(first->box.center.y, 0.0, 1e-9);
  EXPECT_GT(last->box.center.x, first->box.center.x + 15.0);
  // The cone is replayed from the log.
  EXPECT_NE(find(h.observations.back(), 8), nullptr);
}

}  // namespace
}  // namespace dplan::sim

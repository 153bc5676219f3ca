// Open-loop errors of recorded plans and predictions against the logged future.
#include "dplan/metrics/open_loop.hpp"

#include <gtest/gtest.h>

#include "unit/metrics/metrics_test_util.hpp"

namespace dplan::metrics {
namespace {

// The test scenario stretched to 120 steps (12 s): the ego at x = 10 + k, the lead at
// 40 + 0.8 k; the simulation may run to step 40, the rest is the expert future.
scenario::Scenario long_scenario() {
  auto sc = dplan::test::make_test_scenario();
  const std::size_t n = 120;
  sc.timestamps_us.clear();
  sc.ego.states.resize(n);
  for (auto& t : sc.tracks) t.states.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    sc.timestamps_us.push_back(static_cast<std::int64_t>(k) * test::kStepUs);
    sc.ego.states[k] = sc.ego.states[0];
    sc.ego.states[k].x = 10.0 + static_cast<double>(k);
    auto& lead = sc.tracks[0].states[k];
    lead = sc.tracks[0].states[5];
    lead.x = 40.0 + 0.8 * static_cast<double>(k);
    sc.tracks[1].states[k] = sc.tracks[1].states[0];  // the cone at (150, 1)
  }
  sc.traffic_lights.clear();
  sc.end_step = 40;
  return sc;
}

// A plan from iteration i: the logged ego path displaced by (dx_per_step * j, dy) at step j.
sim::Trajectory plan_at(std::size_t i, double dx_per_step, double dy) {
  std::vector<sim::EgoDynamicState> states;
  for (int j = 0; j <= 80; ++j) {
    const double k = static_cast<double>(i) + j;
    states.push_back(test::ego_at(static_cast<int>(i) + j, 10.0 + k + dx_per_step * j, dy));
  }
  return sim::Trajectory(std::move(states));
}

sim::SimulationHistory history_with_plans(const scenario::Scenario& sc, double dx_per_step,
                                          double dy) {
  auto h = test::make_history(sc, test::straight(40, 10.0, 10.0));
  for (std::size_t i = 0; i < h.ego.size(); ++i) {
    sim::PlannerOutput out;
    out.trajectory = plan_at(i, dx_per_step, dy);
    sim::Prediction lead;    // the lead, exact
    sim::Prediction offset;  // the cone, 3 m off
    sim::Prediction unknown;
    lead.track_id = 7;
    offset.track_id = 8;
    unknown.track_id = 999;
    for (int j = 0; j <= 80; ++j) {
      const auto t = static_cast<std::int64_t>(i + j) * test::kStepUs;
      const double k = static_cast<double>(i) + j;
      for (auto* p : {&lead, &offset, &unknown}) p->times_us.push_back(t);
      lead.poses.push_back({40.0 + 0.8 * k, 0.0, 0.0});
      offset.poses.push_back({150.0, 4.0, 0.0});
      unknown.poses.push_back({0.0, 0.0, 0.0});
    }
    out.predictions = {lead, offset, unknown};
    h.plans.push_back(std::move(out));
  }
  return h;
}

TEST(OpenLoop, ConstantOffsetPlan) {
  const auto sc = long_scenario();
  const auto r = open_loop_metrics(history_with_plans(sc, 0.0, 0.5), sc);
  EXPECT_EQ(r.num_plans, 40u);
  ASSERT_EQ(r.ego.size(), 4u);
  for (const auto& e : r.ego) {
    EXPECT_EQ(e.count, 40u) << e.horizon_s;  // 39 + 80 = 119: the log covers every 8 s horizon
    EXPECT_NEAR(e.ade_m, 0.5, 1e-12);
    EXPECT_NEAR(e.fde_m, 0.5, 1e-12);
  }
}

TEST(OpenLoop, GrowingErrorPlan) {
  const auto sc = long_scenario();
  const auto r = open_loop_metrics(history_with_plans(sc, 0.1, 0.0), sc);
  // Error 0.1 j at step j: ADE = 0.1 (K + 1) / 2, FDE = 0.1 K with K = 10 H.
  const double horizons[] = {1.0, 3.0, 5.0, 8.0};
  for (std::size_t h = 0; h < 4; ++h) {
    const double k = 10.0 * horizons[h];
    EXPECT_DOUBLE_EQ(r.ego[h].horizon_s, horizons[h]);
    EXPECT_NEAR(r.ego[h].ade_m, 0.1 * (k + 1.0) / 2.0, 1e-9);
    EXPECT_NEAR(r.ego[h].fde_m, 0.1 * k, 1e-9);
  }
}

TEST(OpenLoop, PredictionsMatchedByTrackId) {
  const auto sc = long_scenario();
  const auto r = open_loop_metrics(history_with_plans(sc, 0.0, 0.0), sc);
  for (const auto& p : r.predictions) {
    EXPECT_EQ(p.count, 80u) << p.horizon_s;  // lead and cone per plan; track 999 is not logged
    EXPECT_NEAR(p.ade_m, 1.5, 1e-9);         // (0 + 3) / 2
    EXPECT_NEAR(p.fde_m, 1.5, 1e-9);
    EXPECT_NEAR(p.miss_rate, 0.5, 1e-12);  // the cone misses (3 m > 2 m)
  }
}

TEST(OpenLoop, OnlyWhereTheLogHasTheFuture) {
  auto sc = long_scenario();
  sc.timestamps_us.resize(60);
  sc.ego.states.resize(60);
  for (auto& t : sc.tracks) t.states.resize(60);
  const auto r = open_loop_metrics(history_with_plans(sc, 0.0, 0.5), sc);
  EXPECT_EQ(r.ego[0].count, 40u);  // 1 s: i + 10 <= 59
  EXPECT_EQ(r.ego[1].count, 30u);  // 3 s: i + 30 <= 59
  EXPECT_EQ(r.ego[2].count, 10u);  // 5 s
  EXPECT_EQ(r.ego[3].count, 0u);   // 8 s
  EXPECT_EQ(open_loop_metrics(test::make_history(sc, test::straight(5, 10, 10)), sc).ego[0].count,
            0u);
}

}  // namespace
}  // namespace dplan::metrics

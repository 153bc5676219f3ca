// The eight scored metrics on hand-built histories whose answers are known in closed form.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "dplan/core/error.hpp"
#include "dplan/metrics/score.hpp"
#include "unit/metrics/metrics_test_util.hpp"

namespace dplan::metrics {
namespace {

using scenario::AgentCategory;
using test::ego_at;
using test::make_history;
using test::object_at;
using test::straight;

// Pacifica: the box centre is 1.461 m ahead of the rear axle; half width 1.1485.
constexpr double kToCenter = 1.461;
constexpr double kHalfWidth = 1.1485;

double score_of(const ScenarioScore& s, const char* name) {
  const MetricResult* m = s.find(name);
  EXPECT_NE(m, nullptr) << name;
  if (m == nullptr || !m->score) {
    ADD_FAILURE() << name << " has no score" << (m != nullptr ? ": " + m->error : std::string());
    return -1.0;
  }
  return *m->score;
}

scenario::Scenario rebuilt(scenario::Scenario sc,
                           const std::function<void(scenario::MapData&)>& edit) {
  scenario::MapData data = sc.map.data();
  edit(data);
  sc.map = scenario::Map(std::move(data));
  return sc;
}

// ---- no_ego_at_fault_collisions ----------------------------------------------------------------

TEST(NoEgoAtFaultCollisions, RearEndingALeadIsAtFault) {
  const auto sc = dplan::test::make_test_scenario();
  auto ego = straight(30, 10.0, 10.0);
  std::vector<std::vector<sim::TrackedObject>> objs;
  for (int k = 0; k < 30; ++k) objs.push_back({object_at(7, 20.0 + 0.2 * k, 0.0, 0.0, 2.0)});
  const auto s = score_scenario(make_history(sc, ego, objs), sc);
  EXPECT_EQ(score_of(s, kNoEgoAtFaultCollisions), 0.0);
  EXPECT_EQ(
      s.find(kNoEgoAtFaultCollisions)->stats.at("number_of_at_fault_collisions_with_vehicles"),
      1.0);
  EXPECT_EQ(score_of(s, kTimeToCollisionWithinBound), 0.0);  // at-fault collision -> TTC 0
  EXPECT_EQ(s.score, 0.0);
}

TEST(NoEgoAtFaultCollisions, RearEndedWhileStoppedIsNotAtFault) {
  const auto sc = dplan::test::make_test_scenario();
  std::vector<sim::EgoDynamicState> ego;
  std::vector<std::vector<sim::TrackedObject>> objs;
  for (int k = 0; k < 30; ++k) {
    ego.push_back(ego_at(k, 30.0, 0.0, 0.0, 0.0));
    objs.push_back({object_at(9, 15.0 + 0.5 * k, 0.0, 0.0, 5.0)});
  }
  const auto s = score_scenario(make_history(sc, ego, objs), sc);
  EXPECT_EQ(score_of(s, kNoEgoAtFaultCollisions), 1.0);
  EXPECT_EQ(s.find(kNoEgoAtFaultCollisions)->stats.at("number_of_all_collisions"), 1.0);
}

TEST(NoEgoAtFaultCollisions, StaticObjectsAllowOneHit) {
  const auto sc = dplan::test::make_test_scenario();
  const auto ego = straight(30, 10.0, 10.0);
  auto with_cones = [&](std::vector<double> xs) {
    std::vector<std::vector<sim::TrackedObject>> objs(30);
    for (auto& frame : objs) {
      for (std::size_t i = 0; i < xs.size(); ++i) {
        frame.push_back(object_at(100 + static_cast<int>(i), xs[i], 0.0, 0.0, 0.0,
                                  AgentCategory::kTrafficCone, 0.5, 0.5));
      }
    }
    return score_of(score_scenario(make_history(sc, ego, objs), sc), kNoEgoAtFaultCollisions);
  };
  EXPECT_EQ(with_cones({25.0}), 0.5);
  EXPECT_EQ(with_cones({25.0, 30.0}), 0.0);
  EXPECT_EQ(with_cones({}), 1.0);
}

TEST(NoEgoAtFaultCollisions, LateralHitIsAtFaultOnlyWhenStraddlingLanes) {
  const auto sc = dplan::test::make_test_scenario();
  auto lateral = [&](double y) {
    const auto ego = straight(30, 10.0, 10.0, y);
    std::vector<std::vector<sim::TrackedObject>> objs(30);
    for (int k = 3; k < 30; ++k)
      objs[k] = {object_at(5, ego[k].rear_axle.x + kToCenter, y + 2.0, 0.0, 10.0)};
    return score_of(score_scenario(make_history(sc, ego, objs), sc), kNoEgoAtFaultCollisions);
  };
  EXPECT_EQ(lateral(0.0), 1.0);   // inside lane 1: the other car's fault
  EXPECT_EQ(lateral(1.75), 0.0);  // across lanes 1 and 2 (not connected): the ego's fault
}

// ---- drivable_area_compliance ------------------------------------------------------------------

double drivable(const scenario::Scenario& sc, double corner_outside_m) {
  // Right corners corner_outside_m beyond lane 1's right edge (y = -1.75).
  const double y = -1.75 - corner_outside_m + kHalfWidth;
  return score_of(score_scenario(make_history(sc, straight(30, 10.0, 10.0, y)), sc),
                  kDrivableAreaCompliance);
}

TEST(DrivableAreaCompliance, ToleratesCornersWithinThirtyCentimetres) {
  const auto sc = dplan::test::make_test_scenario();
  EXPECT_EQ(drivable(sc, 0.2), 1.0);
  EXPECT_EQ(drivable(sc, 0.4), 0.0);
  const auto s = score_scenario(make_history(sc, straight(30, 10.0, 10.0)), sc);
  EXPECT_EQ(score_of(s, kDrivableAreaCompliance), 1.0);
  EXPECT_EQ(s.find(kDrivableAreaCompliance)->stats.at("corners_in_drivable_area"), 1.0);
}

TEST(DrivableAreaCompliance, DrivableAreaPolygonsCount) {
  const auto sc = rebuilt(dplan::test::make_test_scenario(), [](scenario::MapData& m) {
    m.drivable_areas.push_back(
        {99, "shoulder", "road_segment",
         geometry::Polygon{{{0, -4}, {100, -4}, {100, -1.75}, {0, -1.75}}, {}}});
  });
  EXPECT_EQ(drivable(sc, 0.4), 1.0);   // outside every lane but on the shoulder
  EXPECT_EQ(drivable(sc, 2.35), 1.0);  // 0.1 m beyond the shoulder (the centre is on no lane)
  EXPECT_EQ(drivable(sc, 2.7), 0.0);   // 0.45 m beyond the shoulder
}

// ---- driving_direction_compliance --------------------------------------------------------------

// Stopped for 10 samples, then `steps` samples each `step_m` backwards, then stopped.
std::vector<sim::EgoDynamicState> reversing(int steps, double step_m,
                                            std::int64_t dt_us = test::kStepUs) {
  std::vector<sim::EgoDynamicState> out;
  double x = 40.0;
  for (int k = 0; k < 40; ++k) {
    if (k >= 10 && k < 10 + steps) x -= step_m;
    auto s = ego_at(k, x, 0.0, 0.0, 0.0);
    s.time_us = k * dt_us;
    out.push_back(s);
  }
  return out;
}

TEST(DrivingDirectionCompliance, ScoresTheWorstOneSecondReversal) {
  const auto sc = dplan::test::make_test_scenario();
  auto direction = [&](int steps, double step_m, std::int64_t dt_us = test::kStepUs) {
    return score_of(score_scenario(make_history(sc, reversing(steps, step_m, dt_us)), sc),
                    kDrivingDirectionCompliance);
  };
  EXPECT_EQ(direction(10, 0.15), 1.0);  // 1.5 m
  EXPECT_EQ(direction(10, 0.25), 0.5);  // 2.5 m
  EXPECT_EQ(direction(10, 0.7), 0.0);   // 7 m
  // 11 steps of 0.19 m: 2.09 m when the window holds 11 deltas (mean dt 0.1 s, n_horizon 10),
  // 1.9 m when the mean dt is a microsecond longer (n_horizon = int(9.9999) = 9).
  EXPECT_EQ(direction(11, 0.19), 0.5);
  EXPECT_EQ(direction(11, 0.19, test::kStepUs + 1), 1.0);
  const auto s = score_scenario(make_history(sc, reversing(10, 0.25)), sc);
  EXPECT_EQ(s.find(kDrivingDirectionCompliance)->stats.at("n_horizon"), 10.0);
  EXPECT_NEAR(s.find(kDrivingDirectionCompliance)->stats.at("min_progress_along_driving_direction"),
              -2.5, 1e-9);
}

TEST(DrivingDirectionCompliance, EnteringANewLaneZeroesTwoFrames) {
  // Reversing 10 x 0.24 m from connector 3 back into lane 1 (the centre crosses x = 100 on the
  // 5th step). nuPlan resets on the entering frame and has no previous distance on the next
  // one, so 2 of the 10 steps count 0: 1.92 m (score 1), not 2.16 m (score 0.5).
  const auto sc = dplan::test::make_test_scenario();
  std::vector<sim::EgoDynamicState> ego;
  double center = 101.1;
  for (int k = 0; k < 30; ++k) {
    if (k >= 10 && k < 20) center -= 0.24;
    ego.push_back(ego_at(k, center - kToCenter, 0.0, 0.0, 0.0));
  }
  const auto s = score_scenario(make_history(sc, ego), sc);
  EXPECT_EQ(score_of(s, kDrivingDirectionCompliance), 1.0);
  EXPECT_NEAR(s.find(kDrivingDirectionCompliance)->stats.at("min_progress_along_driving_direction"),
              -1.92, 1e-9);
}

// ---- speed_limit_compliance --------------------------------------------------------------------

TEST(SpeedLimitCompliance, OverspeedProfileGivesTheClosedFormScore) {
  const auto sc = dplan::test::make_test_scenario();
  auto ego = straight(30, 10.0, 10.0);
  for (int k = 0; k < 10; ++k) ego[k].v_lon = 17.0;  // 2 m/s over lane 1's 15 m/s
  const auto s = score_scenario(make_history(sc, ego), sc);
  // 1 - sum(overspeed) * dt / (2.23 * T) with T = t_last - t_first = 2.9 s.
  EXPECT_NEAR(score_of(s, kSpeedLimitCompliance), 1.0 - (10 * 2.0) * 0.1 / (2.23 * 2.9), 1e-12);
  EXPECT_EQ(score_of(score_scenario(make_history(sc, straight(30, 10.0, 10.0)), sc),
                     kSpeedLimitCompliance),
            1.0);
}

TEST(SpeedLimitCompliance, ConnectorsUseTheFastestNeighbouringLane) {
  auto connector_score = [](std::optional<double> lane4_limit) {
    const auto sc = rebuilt(dplan::test::make_test_scenario(), [&](scenario::MapData& m) {
      for (auto& l : m.lanes) {
        if (l.id == 4) l.speed_limit_mps = lane4_limit;
      }
      m.lane_connectors[0].speed_limit_mps = 5.0;  // the connector's own limit is not used
    });
    return score_of(score_scenario(make_history(sc, straight(5, 103.0, 18.0)), sc),
                    kSpeedLimitCompliance);
  };
  EXPECT_EQ(connector_score(20.0), 1.0);          // max(15, 20) = 20
  EXPECT_LT(connector_score(15.0), 1.0);          // 18 > max(15, 15)
  EXPECT_EQ(connector_score(std::nullopt), 1.0);  // an unknown limit: not checked
}

// ---- time_to_collision_within_bound ------------------------------------------------------------

double ttc(const scenario::Scenario& sc, std::vector<sim::EgoDynamicState> ego,
           std::vector<std::vector<sim::TrackedObject>> objs, double* min_ttc = nullptr) {
  const auto s = score_scenario(make_history(sc, std::move(ego), std::move(objs)), sc);
  if (min_ttc != nullptr)
    *min_ttc = s.find(kTimeToCollisionWithinBound)->stats.at("min_time_to_collision");
  return score_of(s, kTimeToCollisionWithinBound);
}

TEST(TimeToCollision, StationaryVehicleAhead) {
  const auto sc = dplan::test::make_test_scenario();
  // Ego front bumper at rear axle + 4.049 m; a stopped car whose rear is `gap` ahead.
  double min_ttc = 0.0;
  auto with_gap = [&](double gap) {
    const double x = 20.0 + 4.049 + gap + 2.25;
    return ttc(sc, straight(3, 20.0, 10.0),
               {{object_at(1, x, 0)}, {object_at(1, x, 0)}, {object_at(1, x, 0)}}, &min_ttc);
  };
  // The ego closes 1 m per 0.1 s step; the gap shrinks by 1 m per sample.
  EXPECT_EQ(with_gap(4.05), 0.0);
  EXPECT_NEAR(min_ttc, 0.3, 1e-9);  // 2.05 m at the last sample: 3 steps
  EXPECT_EQ(with_gap(10.95), 0.0);
  EXPECT_NEAR(min_ttc, 0.9, 1e-9);  // 8.95 m: 9 steps, 0.9 s is not above 0.95
  EXPECT_EQ(with_gap(11.95), 1.0);
  EXPECT_NEAR(min_ttc, 1.0, 1e-9);
  EXPECT_EQ(with_gap(40.0), 1.0);  // beyond the 3 s horizon (29 steps: 0.1 .. 2.9 s)
  EXPECT_TRUE(std::isinf(min_ttc));
  EXPECT_EQ(with_gap(30.95), 1.0);  // 28.95 m at the last sample: 2.9 s
  EXPECT_NEAR(min_ttc, 2.9, 1e-9);
  EXPECT_EQ(with_gap(31.95), 1.0);  // 29.95 m would need a 30th step
  EXPECT_TRUE(std::isinf(min_ttc));
}

TEST(TimeToCollision, StoppedEgoAndTracksBehindAreIgnored) {
  const auto sc = dplan::test::make_test_scenario();
  std::vector<sim::EgoDynamicState> stopped{ego_at(0, 20.0, 0, 0, 0.0),
                                            ego_at(1, 20.0, 0, 0, 0.004)};
  EXPECT_EQ(ttc(sc, stopped, {{object_at(1, 27.0, 0)}, {object_at(1, 27.0, 0)}}), 1.0);
  // A fast car 3 m behind the rear bumper is behind (> 150 degrees): not considered.
  EXPECT_EQ(ttc(sc, straight(2, 20.0, 2.0),
                {{object_at(2, 14.0, 0, 0, 20.0)}, {object_at(2, 14.2, 0, 0, 20.0)}}),
            1.0);
}

TEST(TimeToCollision, CrossingTrafficCountsInIntersectionsOnly) {
  const auto sc = dplan::test::make_test_scenario();
  // A car 45 degrees to the front-left, crossing the ego's path: boxes meet at t = 0.7 s.
  double min_ttc = 0.0;
  auto crossing = [&](double x0) {
    return ttc(sc, {ego_at(0, x0, 0, 0, 10.0)},
               {{object_at(3, x0 + 10.0, 10.0, -geometry::kPi / 2, 10.0)}}, &min_ttc);
  };
  EXPECT_EQ(crossing(102.0), 0.0);  // rear axle in the intersection: the crossing car counts
  EXPECT_NEAR(min_ttc, 0.7, 1e-9);
  EXPECT_EQ(crossing(52.0), 1.0);  // inside lane 1, not ahead (< 30 degrees): ignored
  EXPECT_TRUE(std::isinf(min_ttc));
}

// ---- ego_progress_along_expert_route / ego_is_making_progress ----------------------------------

TEST(Progress, RatioAgainstTheExpert) {
  const auto sc = dplan::test::make_test_scenario();  // expert: x = 10 .. 38.9 at 10 m/s
  auto progress = [&](std::vector<sim::EgoDynamicState> ego) {
    const auto s = score_scenario(make_history(sc, std::move(ego)), sc);
    return std::make_pair(score_of(s, kEgoProgressAlongExpertRoute),
                          score_of(s, kEgoIsMakingProgress));
  };
  // Expert: 30 samples, 29 m. The ego: 29 samples.
  EXPECT_NEAR(progress(straight(29, 10.0, 10.0)).first, 28.0 / 29.0, 1e-12);
  EXPECT_NEAR(progress(straight(29, 10.0, 5.0)).first, 14.0 / 29.0, 1e-12);
  auto stopped = progress(straight(29, 10.0, 0.0));
  EXPECT_NEAR(stopped.first, 2.0 / 29.0, 1e-12);  // max(0, 2) / max(29, 2)
  EXPECT_EQ(stopped.second, 0.0);                 // below the 0.2 floor
  EXPECT_EQ(progress(straight(29, 10.0, 6.0)).second, 1.0);
  EXPECT_EQ(progress(straight(29, 40.0, -1.0)).first, 0.0);  // 2.8 m backwards
}

TEST(Progress, ExpertThatBarelyMovesOrLeavesTheLanes) {
  const auto sc = dplan::test::make_test_scenario();
  auto h = make_history(sc, straight(29, 10.0, 0.0));
  h.expert = straight(30, 10.0, 0.05);  // 0.145 m < 2 m
  EXPECT_EQ(score_of(score_scenario(h, sc), kEgoProgressAlongExpertRoute), 1.0);
  h.expert = straight(30, 10.0, 10.0, -20.0);  // never on a lane: ratio 1
  EXPECT_EQ(score_of(score_scenario(h, sc), kEgoProgressAlongExpertRoute), 1.0);
}

TEST(Progress, AcrossRoadblocks) {
  const auto sc = dplan::test::make_test_scenario();
  auto h = make_history(sc, straight(29, 90.0, 5.0));  // 14 m, from lane 1 into connector 3
  h.expert = straight(30, 90.0, 10.0);                 // 29 m, through connector 3 into lane 4
  EXPECT_NEAR(score_of(score_scenario(h, sc), kEgoProgressAlongExpertRoute), 14.0 / 29.0, 1e-9);
}

// ---- ego_is_comfortable ------------------------------------------------------------------------

double comfort(const scenario::Scenario& sc, const std::vector<sim::EgoDynamicState>& ego) {
  return score_of(score_scenario(make_history(sc, ego), sc), kEgoIsComfortable);
}

TEST(Comfort, PassAndFail) {
  const auto sc = dplan::test::make_test_scenario();
  EXPECT_EQ(comfort(sc, straight(30, 10.0, 10.0)), 1.0);

  auto braking = straight(30, 10.0, 10.0);
  for (auto& s : braking) s.a_lon = -5.0;  // below -4.05
  EXPECT_EQ(comfort(sc, braking), 0.0);

  auto lateral = straight(30, 10.0, 10.0);
  for (auto& s : lateral) s.a_lat = 5.0;  // |lat| > 4.89
  EXPECT_EQ(comfort(sc, lateral), 0.0);

  auto turning = [](double rate_radps) {
    std::vector<sim::EgoDynamicState> out;
    for (int k = 0; k < 30; ++k)
      out.push_back(ego_at(k, 10.0 + k, 0.0, rate_radps * 0.1 * k, 10.0));
    return out;
  };
  EXPECT_EQ(comfort(sc, turning(0.5)), 1.0);
  EXPECT_EQ(comfort(sc, turning(1.5)), 0.0);  // |yaw rate| > 0.95
}

TEST(Comfort, CenterAccelerationUsesTheYawRateTerm) {
  const auto sc = dplan::test::make_test_scenario();
  auto with_yaw_rate = [&](double omega) {
    auto ego = straight(30, 10.0, 10.0);
    for (auto& s : ego) {
      s.a_lon = 2.0;
      s.yaw_rate = omega;  // a_x + d * omega^2: 2.365 (< 2.40) and 2.526 (> 2.40)
    }
    return comfort(sc, ego);
  };
  EXPECT_EQ(with_yaw_rate(0.5), 1.0);
  EXPECT_EQ(with_yaw_rate(0.6), 0.0);
}

TEST(Comfort, TooShortForTheFiltersIsNotComfortable) {
  const auto sc = dplan::test::make_test_scenario();
  const auto s = score_scenario(make_history(sc, straight(2, 10.0, 10.0)), sc);
  EXPECT_EQ(score_of(s, kEgoIsComfortable), 0.0);  // nuPlan: within_bound_status stays False
  EXPECT_FALSE(s.find(kEgoIsComfortable)->error.empty());
}

// ---- the scenario score and the aggregate ------------------------------------------------------

TEST(ScenarioScore, ExpertReplayOfTheTestScenario) {
  const auto sc = dplan::test::make_test_scenario();
  std::vector<sim::EgoDynamicState> ego;
  std::vector<std::vector<sim::TrackedObject>> objs;
  for (std::size_t k = 0; k + 1 < sc.num_steps(); ++k) {
    ego.push_back(sim::EgoDynamicState::from_log(sc.ego.states[k], sc.timestamps_us[k]));
    objs.push_back(sim::log_detections(sc, k).objects);
  }
  const auto s = score_scenario(make_history(sc, ego, objs), sc);
  ASSERT_EQ(s.metrics.size(), 8u);
  for (const auto& m : s.metrics) {
    ASSERT_TRUE(m.score) << m.name << ": " << m.error;
    if (m.name != kEgoProgressAlongExpertRoute) {
      EXPECT_EQ(*m.score, 1.0) << m.name;
    }
  }
  EXPECT_NEAR(score_of(s, kEgoProgressAlongExpertRoute), 28.0 / 29.0, 1e-12);
  EXPECT_NEAR(s.score, (5.0 * 28.0 / 29.0 + 5.0 + 4.0 + 2.0) / 16.0, 1e-12);
  EXPECT_EQ(s.tags, sc.tags);
}

MetricResult result(const char* name, std::optional<double> score) {
  MetricResult m;
  m.name = name;
  m.score = score;
  return m;
}

TEST(CombineScores, MultipliersTimesWeightedAverageSkippingNone) {
  std::vector<MetricResult> all{
      result(kNoEgoAtFaultCollisions, 1.0),      result(kDrivableAreaCompliance, 1.0),
      result(kDrivingDirectionCompliance, 1.0),  result(kEgoIsMakingProgress, 1.0),
      result(kEgoProgressAlongExpertRoute, 0.5), result(kTimeToCollisionWithinBound, 1.0),
      result(kSpeedLimitCompliance, 0.75),       result(kEgoIsComfortable, 0.0)};
  EXPECT_DOUBLE_EQ(combine_scores(all), (5 * 0.5 + 5 * 1.0 + 4 * 0.75 + 2 * 0.0) / 16.0);
  all[2].score = 0.5;  // driving direction multiplies
  EXPECT_DOUBLE_EQ(combine_scores(all), 0.5 * (5 * 0.5 + 5 * 1.0 + 4 * 0.75) / 16.0);
  all[5].score.reset();  // TTC None: out of the sum and of the weights
  EXPECT_DOUBLE_EQ(combine_scores(all), 0.5 * (5 * 0.5 + 4 * 0.75) / 11.0);
  all[0].score.reset();  // a None multiplier is skipped too
  EXPECT_DOUBLE_EQ(combine_scores(all), 0.5 * (5 * 0.5 + 4 * 0.75) / 11.0);
  EXPECT_EQ(combine_scores({result(kDrivableAreaCompliance, 1.0)}), 0.0);  // no weights: 0
}

TEST(Aggregate, MeanOverScenariosAndTypes) {
  ScenarioScore a;
  a.score = 1.0;
  a.tags = {"left_turn", "night"};
  a.metrics = {result(kEgoIsComfortable, 1.0)};
  ScenarioScore b;
  b.score = 0.5;
  b.tags = {"left_turn"};
  b.metrics = {result(kEgoIsComfortable, std::nullopt)};
  ScenarioScore c;
  c.score = 0.0;
  c.metrics = {result(kEgoIsComfortable, 1.0)};
  const Aggregate agg = aggregate({a, b, c});
  EXPECT_EQ(agg.num_scenarios, 3u);
  EXPECT_DOUBLE_EQ(agg.score, 0.5);
  EXPECT_DOUBLE_EQ(agg.cls(), 50.0);
  EXPECT_DOUBLE_EQ(agg.by_type.at("left_turn"), 0.75);
  EXPECT_DOUBLE_EQ(agg.by_type.at("night"), 1.0);
  EXPECT_DOUBLE_EQ(agg.by_type.at("untagged"), 0.0);
  EXPECT_DOUBLE_EQ(agg.metric_means.at(kEgoIsComfortable), 2.0 / 3.0);  // None counts as 0
  EXPECT_EQ(aggregate({}).num_scenarios, 0u);
}

TEST(ScoreScenario, RejectsMismatchedHistoriesAndInvalidConfig) {
  const auto sc = dplan::test::make_test_scenario();
  auto h = make_history(sc, straight(5, 10.0, 10.0));
  h.observations.pop_back();
  EXPECT_THROW(score_scenario(h, sc), Error);
  MetricsConfig bad;
  bad.ttc_time_step_s = 0.0;
  EXPECT_THROW(score_scenario(make_history(sc, straight(5, 10.0, 10.0)), sc, bad), ConfigError);
  const auto empty = score_scenario(make_history(sc, {}), sc);
  EXPECT_EQ(empty.score, 0.0);
  for (const auto& m : empty.metrics) EXPECT_FALSE(m.score);
}

TEST(ScoreScenario, AmbiguousLanesFailTheLaneMetricsWhenAskedTo) {
  // Two overlapping lanes under the ego.
  const auto sc = rebuilt(dplan::test::make_test_scenario(), [](scenario::MapData& m) {
    scenario::Lane extra = m.lanes[0];
    extra.id = 77;
    extra.roadblock_id = 10;
    m.lanes.push_back(extra);
  });
  const auto h = make_history(sc, straight(30, 10.0, 10.0));
  const auto lenient = score_scenario(h, sc);
  EXPECT_GT(lenient.stats.at("ambiguous_lane_lookups"), 0.0);
  EXPECT_TRUE(lenient.find(kDrivableAreaCompliance)->score);
  MetricsConfig strict;
  strict.fail_on_ambiguous_lane = true;
  const auto s = score_scenario(h, sc, strict);
  EXPECT_FALSE(s.find(kNoEgoAtFaultCollisions)->score);
  EXPECT_FALSE(s.find(kTimeToCollisionWithinBound)->score);
  EXPECT_FALSE(s.find(kEgoProgressAlongExpertRoute)->score);
  EXPECT_FALSE(s.find(kEgoIsMakingProgress)->score);
  EXPECT_TRUE(s.find(kEgoIsComfortable)->score);
}

}  // namespace
}  // namespace dplan::metrics

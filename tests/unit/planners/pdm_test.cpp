// PDM-Closed and its pieces on the synthetic test road (two eastbound lanes at y = 0 and 3.5 m
// from x = 0 to 100, a signalised connector to x = 120, a lane on to x = 200).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>
#include <numeric>

#include "dplan/core/error.hpp"
#include "dplan/planners/pdm_closed_planner.hpp"
#include "dplan/planners/registry.hpp"
#include "dplan/sim/simulator.hpp"
#include "support/test_support.hpp"

namespace dplan::planners {
namespace {

using geometry::Pose2;
using geometry::Vec2;
using scenario::AgentCategory;

constexpr double kTol = 1e-9;

sim::EgoDynamicState ego_at(double x, double y, double heading, double v,
                            std::int64_t time_us = 1000000) {
  sim::EgoDynamicState s;
  s.time_us = time_us;
  s.rear_axle = {x, y, heading};
  s.v_lon = v;
  return s;
}

sim::TrackedObject object(std::int64_t id, AgentCategory c, double x, double y, double heading,
                          Vec2 v, double length = 4.5, double width = 1.9) {
  sim::TrackedObject o;
  o.track_id = id;
  o.category = c;
  o.box = {{x, y, heading}, length, width};
  o.velocity = v;
  return o;
}

sim::Detections detections(std::vector<sim::TrackedObject> objects) {
  sim::Detections d;
  d.objects = std::move(objects);
  return d;
}

// The test scenario over 17 s: ego at 10 m/s from x = 2, optionally the lead at 8 m/s from x = 35,
// a cone at x = 150, the connector's light green or red throughout; the simulation starts at 2 s.
scenario::Scenario long_scenario(bool with_lead, bool red_light) {
  scenario::Scenario sc = test::make_test_scenario("pdm-long");
  const std::size_t n = 171;
  sc.timestamps_us.clear();
  sc.ego.states.resize(n);
  for (auto& t : sc.tracks) t.states.resize(n);
  for (auto& tl : sc.traffic_lights) {
    tl.states.assign(
        n, red_light ? scenario::TrafficLightState::kRed : scenario::TrafficLightState::kGreen);
  }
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
  if (!with_lead) sc.tracks.erase(sc.tracks.begin());
  sc.current_step = 20;
  return sc;
}

// ---- route, centerline, proposals ---------------------------------------------------------------

TEST(PdmRoute, LoadDeduplicatesAndCollectsInteriorLanes) {
  const auto sc = test::make_test_scenario();
  const auto route = pdm::PdmRoute::load(sc.map, {10, 11, 10, 12, 999});
  EXPECT_EQ(route.ids(), (std::vector<scenario::ElementId>{10, 11, 12}));
  ASSERT_EQ(route.lanes.size(), 4U);
  EXPECT_EQ(route.lanes[0]->id, 2);  // roadblock 10's lanes in its order {2, 1}
  EXPECT_EQ(route.lanes[1]->id, 1);
  EXPECT_TRUE(route.contains_lane(3));
  EXPECT_EQ(route.lane(4)->id, 4);
  EXPECT_EQ(route.lane(7), nullptr);
}

TEST(PdmRoute, CorrectionLinksGapsAndPrependsAnOffRouteStart) {
  const auto sc = test::make_test_scenario();
  const Pose2 rear{20.0, 0.0, 0.0};
  // Fix 2: the connector between 10 and 12 is missing.
  EXPECT_EQ(pdm::correct_route(sc.map, rear, pdm::PdmRoute::load(sc.map, {10, 12})),
            (std::vector<scenario::ElementId>{10, 11, 12}));
  // Fix 1: the ego is in roadblock 10, the route starts at 11: backward search from 11.
  const auto off = pdm::PdmRoute::load(sc.map, {11, 12});
  const auto cand = pdm::current_roadblock_candidates(sc.map, rear, off);
  ASSERT_NE(cand.best, nullptr);
  EXPECT_EQ(cand.best->id, 10);
  EXPECT_EQ(pdm::correct_route(sc.map, rear, off), (std::vector<scenario::ElementId>{10, 11, 12}));
  // Already fine.
  EXPECT_EQ(pdm::correct_route(sc.map, rear, pdm::PdmRoute::load(sc.map, {10, 11, 12})),
            (std::vector<scenario::ElementId>{10, 11, 12}));
  // A heading against the lanes makes no valid candidate: the closest roadblock is used.
  const auto back = pdm::current_roadblock_candidates(sc.map, {20.0, 0.0, geometry::kPi}, off);
  ASSERT_NE(back.best, nullptr);
  EXPECT_EQ(back.best->id, 10);
}

TEST(PdmRoute, LoopsAreCutAtTheFirstOverlappingConnector) {
  auto square = [](double x0, double y0, double s) {
    return geometry::Polygon{{{x0, y0}, {x0 + s, y0}, {x0 + s, y0 + s}, {x0, y0 + s}}, {}};
  };
  scenario::Roadblock a{1, "a", true, {}, {}, {}, square(0, 0, 10), scenario::kNoId};
  scenario::Roadblock b{
      2, "b", false, {}, {}, {}, square(5, 5, 10), scenario::kNoId};  // not a connector
  scenario::Roadblock c{3, "c", true, {}, {}, {}, square(20, 0, 10), scenario::kNoId};
  scenario::Roadblock d{
      4, "d", true, {}, {}, {}, square(9.5, 9.5, 10), scenario::kNoId};  // 0.25 m2 with a
  scenario::Roadblock e{
      5, "e", true, {}, {}, {}, square(5, 0, 10), scenario::kNoId};  // 50 m2 with a
  const auto cut = pdm::remove_route_loops({&a, &b, &c, &d, &e, &b});
  ASSERT_EQ(cut.size(), 4U);
  EXPECT_EQ(cut.back()->id, 4);
  EXPECT_EQ(pdm::remove_route_loops({&a, &b, &c, &d}).size(), 4U);
}

TEST(PdmCenterline, DijkstraFollowsTheRouteAndFallsBackToTheDeepestLane) {
  const auto sc = test::make_test_scenario();
  const auto route = pdm::PdmRoute::load(sc.map, {10, 11, 12});
  bool found = false;
  auto path = pdm::dijkstra_lanes(sc.map, *sc.map.lane(1), route.lane_ids, 12, &found);
  EXPECT_TRUE(found);
  ASSERT_EQ(path.size(), 3U);
  EXPECT_EQ(path[0]->id, 1);
  EXPECT_EQ(path[1]->id, 3);
  EXPECT_EQ(path[2]->id, 4);
  // The left lane has no successor: the path is the deepest expanded lane.
  path = pdm::dijkstra_lanes(sc.map, *sc.map.lane(2), route.lane_ids, 12, &found);
  EXPECT_FALSE(found);
  ASSERT_EQ(path.size(), 1U);
  EXPECT_EQ(path[0]->id, 2);
  // The connector is not a candidate: Dijkstra stops at lane 1.
  path = pdm::dijkstra_lanes(sc.map, *sc.map.lane(1), {1, 2, 4}, 12, &found);
  EXPECT_FALSE(found);
  EXPECT_EQ(path.size(), 1U);
}

TEST(PdmCenterline, CenterlineKeepsJointVerticesAndProposalPathsAreOffset) {
  const auto sc = test::make_test_scenario();
  const auto route = pdm::PdmRoute::load(sc.map, {10, 11, 12});
  std::vector<const scenario::Lane*> lanes;
  const auto centerline = pdm::discrete_centerline(sc.map, route, *sc.map.lane(1), 30, &lanes);
  ASSERT_EQ(lanes.size(), 3U);
  ASSERT_EQ(centerline.size(), 6U);  // 2 vertices per lane, joints twice
  EXPECT_DOUBLE_EQ(centerline[1].x, 100.0);
  EXPECT_DOUBLE_EQ(centerline[2].x, 100.0);
  EXPECT_DOUBLE_EQ(centerline[5].x, 200.0);
  const auto paths = pdm::proposal_paths(centerline, {-1.0, 1.0});
  ASSERT_EQ(paths.size(), 3U);
  EXPECT_NEAR(paths[0].length(), 200.0, kTol);
  const Pose2 mid = paths[0].interpolate(50.0);
  EXPECT_NEAR(mid.y, 0.0, kTol);
  EXPECT_NEAR(paths[1].interpolate(50.0).y, -1.0, kTol);  // -1 m is to the right
  EXPECT_NEAR(paths[2].interpolate(50.0).y, 1.0, kTol);
  EXPECT_NEAR(paths[1].interpolate(50.0).heading, 0.0, kTol);
}

TEST(PdmCenterline, StartingLanePrefersOnRouteLanesUnderTheRearAxle) {
  const auto sc = test::make_test_scenario();
  const auto route = pdm::PdmRoute::load(sc.map, {10, 11, 12});
  pdm::DrivableAreaMap drivable(sc.map);
  const scenario::VehicleParameters v;
  auto ego = ego_at(20.0, 3.5, 0.0, 5.0);
  drivable.update(ego.center(v).position(), 50.0, route.lane_ids);
  EXPECT_EQ(pdm::starting_lane(route, drivable, ego, v)->id, 2);
  ego = ego_at(20.0, 0.2, 0.1, 5.0);
  EXPECT_EQ(pdm::starting_lane(route, drivable, ego, v)->id, 1);
  // Off the road: the closest route lane.
  ego = ego_at(20.0, -6.0, 0.0, 5.0);
  drivable.update(ego.center(v).position(), 50.0, route.lane_ids);
  EXPECT_EQ(pdm::starting_lane(route, drivable, ego, v)->id, 1);
}

TEST(PdmDrivableArea, SelectsThePatchAndTestsStrictContainment) {
  const auto sc = test::make_test_scenario();
  pdm::DrivableAreaMap drivable(sc.map);
  drivable.update({20.0, 0.0}, 50.0, {1, 3, 4});
  ASSERT_EQ(drivable.size(), 2U);  // roadblock 10's lanes; the connector at x >= 100 is outside
  EXPECT_EQ(drivable.id(0), 2);
  EXPECT_EQ(drivable.id(1), 1);
  EXPECT_FALSE(drivable.on_route(0));
  EXPECT_TRUE(drivable.on_route(1));
  std::vector<std::size_t> hits;
  drivable.containing({20.0, 0.0}, &hits);
  EXPECT_EQ(hits, (std::vector<std::size_t>{1}));
  drivable.containing({20.0, 1.75}, &hits);  // on the shared boundary: in neither
  EXPECT_TRUE(hits.empty());
  EXPECT_EQ(drivable.intersecting({20.0, 1.75}).size(), 2U);
  drivable.update({90.0, 0.0}, 50.0, {1, 3, 4});
  EXPECT_EQ(drivable.size(), 4U);
}

// ---- IDM ----------------------------------------------------------------------------------------

TEST(PdmIdm, ExponentTenFallbackSpeedAndNoClampAtZero) {
  pdm::BatchIdmPolicy idm;
  ASSERT_EQ(idm.size(), 5U);
  idm.update(10.0);
  EXPECT_DOUBLE_EQ(idm.target_velocity(0), 2.0);
  EXPECT_DOUBLE_EQ(idm.max_target_velocity(), 10.0);
  const pdm::IdmState s{0.0, 5.0};
  const pdm::LeadState free_road{1000.0, 5.0, 0.0};
  const double s_star = 1.0 + 5.0 * 1.5;
  const double expected = 1.5 * (1.0 - std::pow(0.5, 10) - (s_star / 1000.0) * (s_star / 1000.0));
  EXPECT_NEAR(idm.acceleration(s, free_road, 4), expected, 1e-12);
  const pdm::IdmState next = idm.propagate(s, free_road, 4, 0.1);
  EXPECT_DOUBLE_EQ(next.progress, 0.5);
  EXPECT_NEAR(next.velocity, 5.0 + 0.1 * expected, 1e-12);
  idm.update(std::nullopt);
  EXPECT_DOUBLE_EQ(idm.max_target_velocity(), 15.0);
  idm.update(0.0);
  EXPECT_DOUBLE_EQ(idm.max_target_velocity(), 15.0);
  // Closing in on an oncoming lead brakes at -3 m/s^2, and the speed may turn negative.
  const pdm::IdmState slow{0.0, 0.2};
  const pdm::IdmState after = idm.propagate(slow, {0.5, -10.0, 0.0}, 2, 0.1);
  EXPECT_NEAR(after.velocity, 0.2 - 0.3, 1e-12);
}

TEST(PdmGenerator, FifteenLateralMajorProposalsWithTheStepOneQuirk) {
  const auto sc = test::make_test_scenario();
  const scenario::VehicleParameters v;
  const auto route = pdm::PdmRoute::load(sc.map, {10, 11, 12});
  const auto paths =
      pdm::proposal_paths(pdm::discrete_centerline(sc.map, route, *sc.map.lane(1)), {-1.0, 1.0});
  pdm::PdmObservation obs;
  const auto ego = ego_at(20.0, 0.0, 0.0, 10.0);
  obs.update(ego, v, detections({}), {}, route);
  pdm::BatchIdmPolicy idm;
  idm.update(15.0);
  pdm::ProposalGenerator gen({}, v);
  gen.generate(ego, obs, paths, idm);
  ASSERT_EQ(gen.num_proposals(), 15U);
  EXPECT_EQ(gen.lateral_index(7), 1U);
  EXPECT_EQ(gen.longitudinal_index(7), 2U);
  EXPECT_EQ(gen.lateral_index(14), 2U);
  for (std::size_t p = 0; p < 15; ++p) {
    // Step 1 copies the zero-initialised lead of step 0: s = s0 = 1 m, so the IDM brakes at -3.
    EXPECT_DOUBLE_EQ(gen.lead(p, 1).progress, 0.0);
    EXPECT_DOUBLE_EQ(gen.lead(p, 1).length_rear, 0.0);
    EXPECT_NEAR(gen.idm_state(p, 1).velocity, 10.0 - 0.3, 1e-12) << p;
    // Step 2 searches the corridor: free road, lead at the path end behind half the ego length.
    EXPECT_NEAR(gen.lead(p, 2).progress, 200.0, kTol);
    EXPECT_NEAR(gen.lead(p, 2).length_rear, 0.5 * v.length_m, kTol);
    EXPECT_DOUBLE_EQ(gen.lead(p, 3).progress, gen.lead(p, 2).progress);  // updated every 0.2 s
    EXPECT_EQ(gen.poses(p).size(), 41U);
  }
  EXPECT_NEAR(gen.poses(2).back().y, 0.0, kTol);
  EXPECT_NEAR(gen.poses(7).back().y, -1.0, kTol);
  EXPECT_NEAR(gen.poses(12).back().y, 1.0, kTol);
  // The slowest policy targets 0.2 * 15 = 3 m/s and slows down to it.
  EXPECT_LT(gen.idm_state(0, 40).velocity, gen.idm_state(4, 40).velocity);
  EXPECT_NEAR(gen.idm_state(0, 40).velocity, 3.0, 0.5);
  EXPECT_NEAR(gen.poses(4)[0].x, 20.0, kTol);  // pose 0 on the path at the rear-axle projection
  const sim::Trajectory traj = gen.trajectory(4, ego);
  ASSERT_EQ(traj.size(), 81U);
  EXPECT_EQ(traj.end_time_us() - traj.start_time_us(), 8000000);
  EXPECT_GT(traj.states().back().rear_axle.x, gen.poses(4).back().x);
  EXPECT_FALSE(gen.corridor(0).empty());
}

TEST(PdmGenerator, LeadVehicleInTheCorridorSetsTheGapAndItsSpeed) {
  const auto sc = test::make_test_scenario();
  const scenario::VehicleParameters v;
  const auto route = pdm::PdmRoute::load(sc.map, {10, 11, 12});
  const auto paths =
      pdm::proposal_paths(pdm::discrete_centerline(sc.map, route, *sc.map.lane(1)), {-1.0, 1.0});
  pdm::PdmObservation obs;
  const auto ego = ego_at(20.0, 0.0, 0.0, 10.0);
  // A lead at x = 40 driving 8 m/s, and a car in the other lane (outside every corridor).
  obs.update(ego, v,
             detections({object(7, AgentCategory::kVehicle, 40.0, 0.0, 0.0, {8.0, 0.0}),
                         object(9, AgentCategory::kVehicle, 40.0, 7.0, 0.0, {8.0, 0.0})}),
             {}, route);
  pdm::BatchIdmPolicy idm;
  idm.update(15.0);
  pdm::ProposalGenerator gen({}, v);
  gen.generate(ego, obs, paths, idm);
  // Step 2 uses the 0.2 s map: the lead's rear is at 40 + 1.6 - 2.25, the ego front at the
  // step-1 rear axle + 4.049.
  const double rear_axle_1 = gen.poses(4)[1].x;
  const double gap = 40.0 + 8.0 * 0.2 - 2.25 - (rear_axle_1 + v.rear_axle_to_front_m);
  EXPECT_NEAR(gen.lead(4, 2).progress, gen.idm_state(4, 1).progress + gap, 1e-9);
  EXPECT_NEAR(gen.lead(4, 2).velocity, 8.0, 1e-12);
  EXPECT_DOUBLE_EQ(gen.lead(4, 2).length_rear, 0.0);
  // tuplan's vertex-only substring keeps just the vertices at x = 100 and 120 of this sparse
  // road, so its corridor misses the lead.
  pdm::GeneratorConfig vertices;
  vertices.vertex_substring = true;
  pdm::ProposalGenerator tuplan(vertices, v);
  tuplan.generate(ego, obs, paths, idm);
  EXPECT_NEAR(tuplan.lead(4, 2).progress, 200.0, kTol);
  EXPECT_GT(tuplan.corridor(0).bounds().min.x, 98.0);
}

// ---- forecast -----------------------------------------------------------------------------------

TEST(PdmObservation, FlipRuleSamplingCapsAndRedLights) {
  const auto sc = test::make_test_scenario();
  const scenario::VehicleParameters v;
  const auto route = pdm::PdmRoute::load(sc.map, {10, 11, 12});
  pdm::PdmObservation obs;
  EXPECT_EQ(obs.num_maps(), 41U);
  EXPECT_EQ(obs.map_index(7), 3U);
  EXPECT_EQ(obs.map_index(81), 40U);
  EXPECT_THROW(obs.map_index(82), Error);
  EXPECT_DOUBLE_EQ(obs.map_time_s(3), 0.6000000000000001);  // float(6) * 0.1

  std::vector<sim::TrackedObject> objects{
      object(1, AgentCategory::kVehicle, 40.0, 10.0, 0.0, {-5.0, 0.0}),  // reversing: flipped
      object(2, AgentCategory::kVehicle, 40.0, 20.0, 0.0, {3.0, 4.0}),   // along the box heading
      object(3, AgentCategory::kPedestrian, 30.0, 10.0, 0.0,
             {0.0, 2.0}),  // |angle| = pi/2: flipped
      object(4, AgentCategory::kTrafficCone, 30.0, 20.0, 0.0, {}, 0.5, 0.5),
      object(5, AgentCategory::kVehicle, 90.0, 0.0, 0.0,
             {}),  // 68.5 m from the ego centre: dropped
  };
  for (int k = 0; k < 60; ++k) {
    objects.push_back(object(100 + k, AgentCategory::kVehicle, 25.0 + 0.5 * k, -30.0, 0.0, {}));
  }
  const auto ego = ego_at(20.0, 0.0, 0.0, 5.0);
  obs.update(ego, v, detections(objects),
             {{3, scenario::TrafficLightState::kRed},
              {99, scenario::TrafficLightState::kRed},
              {4, scenario::TrafficLightState::kGreen}},
             route);
  // Static first, then the nearest 50 of the 62 vehicles, then pedestrians, then the red on-route
  // connector (99 is not on the route).
  ASSERT_EQ(obs.size(), 1U + 50U + 1U + 1U);
  EXPECT_EQ(obs.entries()[0].token.id, 4);
  EXPECT_FALSE(obs.entries()[0].is_agent);
  EXPECT_TRUE(obs.entries()[obs.size() - 1].token.red_light());
  EXPECT_EQ(obs.entries()[obs.size() - 1].token.to_string(), "red_light_3");
  EXPECT_EQ(obs.entries()[obs.size() - 2].category, AgentCategory::kPedestrian);
  auto find = [&obs](std::int64_t id) {
    for (std::size_t i = 0; i < obs.size(); ++i) {
      if (!obs.entries()[i].token.red_light() && obs.entries()[i].token.id == id) return i;
    }
    return obs.size();
  };
  ASSERT_LT(find(1), obs.size());
  EXPECT_EQ(find(5), obs.size());
  EXPECT_EQ(find(100 + 59), obs.size());       // the farthest of the 60 is beyond the cap
  const auto reversing = obs.box(find(1), 7);  // map 3: t = 0.6 s
  EXPECT_NEAR(reversing.center.x, 40.0 - 5.0 * 0.6, 1e-9);
  EXPECT_NEAR(reversing.center.heading, 0.0, kTol);  // translated, not rotated
  EXPECT_NEAR(obs.box(find(1), 8).center.x, 40.0 - 5.0 * 0.8, 1e-9);
  const auto along = obs.box(find(2), 10);
  EXPECT_NEAR(along.center.x, 40.0 + 5.0 * 1.0, 1e-9);
  EXPECT_NEAR(along.center.y, 20.0, 1e-9);
  EXPECT_NEAR(obs.box(find(3), 10).center.x, 30.0 - 2.0, 1e-9);
  EXPECT_NEAR(obs.box(find(4), 80).center.x, 30.0, kTol);
}

TEST(PdmObservation, ObjectsUnderTheEgoAtTimeZeroAreIgnoredFromThenOn) {
  const auto sc = test::make_test_scenario();
  const scenario::VehicleParameters v;
  const auto route = pdm::PdmRoute::load(sc.map, {10, 11, 12});
  pdm::PdmObservation obs;
  const auto ego = ego_at(20.0, 0.0, 0.0, 5.0);
  const auto dets = detections({object(7, AgentCategory::kVehicle, 22.0, 0.5, 0.0, {}),
                                object(8, AgentCategory::kVehicle, 40.0, 0.0, 0.0, {})});
  obs.update(ego, v, dets, {}, route);
  ASSERT_EQ(obs.collided_tokens().size(), 1U);
  EXPECT_EQ(obs.collided_tokens()[0].id, 7);
  obs.update(ego, v, dets, {}, route);
  EXPECT_EQ(obs.size(), 1U);
  EXPECT_EQ(obs.entries()[0].token.id, 8);
}

// ---- simulation ---------------------------------------------------------------------------------

TEST(PdmSimulator, MatchesNuplansTwoStageControllerStepByStep) {
  const scenario::VehicleParameters v;
  std::vector<Pose2> poses;
  std::vector<sim::EgoDynamicState> plan;
  for (int k = 0; k <= 40; ++k) {
    const double t = 0.1 * k;
    const double s = 8.0 * t + 0.5 * 0.4 * t * t;
    poses.push_back({s, 0.02 * s * s / 10.0, 0.004 * s});
    sim::EgoDynamicState st;
    st.time_us = 1000000 + 100000 * k;
    st.rear_axle = poses.back();
    plan.push_back(st);
  }
  auto ego = ego_at(0.3, -0.2, 0.05, 7.5);
  ego.a_lon = 0.3;
  ego.a_lat = 0.4;
  ego.v_lat = 0.1;
  const pdm::ProposalSimulator simulator(v);
  const auto states = simulator.simulate(poses, ego);
  ASSERT_EQ(states.size(), 41U);
  EXPECT_DOUBLE_EQ(states[0].a_lat, 0.4);  // the real ego state first
  const sim::Trajectory traj(plan);
  const sim::TwoStageController controller(v);
  sim::EgoDynamicState ref = ego;
  for (std::size_t k = 1; k < states.size(); ++k) {
    ref = controller.step(ref, traj, ref.time_us + 100000);
    EXPECT_NEAR(states[k].rear_axle.x, ref.rear_axle.x, 1e-6) << k;
    EXPECT_NEAR(states[k].rear_axle.y, ref.rear_axle.y, 1e-6) << k;
    EXPECT_NEAR(states[k].rear_axle.heading, ref.rear_axle.heading, 1e-7) << k;
    EXPECT_NEAR(states[k].v_lon, ref.v_lon, 1e-6) << k;
    EXPECT_NEAR(states[k].steering_angle, ref.steering_angle, 1e-7) << k;
    EXPECT_EQ(states[k].time_us, ref.time_us);
  }
}

// ---- comfort ------------------------------------------------------------------------------------

TEST(PdmComfort, SavgolReproducesPolynomialsWithScipysEvenWindowShift) {
  std::vector<double> y(20);
  for (std::size_t i = 0; i < y.size(); ++i) y[i] = static_cast<double>(i * i);
  // Odd window: a quadratic is reproduced, its derivative is exact.
  auto s5 = pdm::savgol_filter(y, 5, 2);
  auto d5 = pdm::savgol_filter(y, 5, 2, 1, 0.5);
  for (std::size_t i = 0; i < y.size(); ++i) {
    EXPECT_NEAR(s5[i], y[i], 1e-9);
    EXPECT_NEAR(d5[i], 2.0 * static_cast<double>(i) / 0.5, 1e-9);
  }
  // Even window 8: interior values are the fit half a sample to the right; the first and last 4
  // come from the edge fits at the samples themselves.
  auto s8 = pdm::savgol_filter(y, 8, 2);
  for (std::size_t i = 0; i < y.size(); ++i) {
    const double x = static_cast<double>(i);
    const double expected = i < 4 || i >= y.size() - 4 ? x * x : (x + 0.5) * (x + 0.5);
    EXPECT_NEAR(s8[i], expected, 1e-8) << i;
  }
  // Cubic with poly 3, second derivative.
  std::vector<double> c(9);
  for (std::size_t i = 0; i < c.size(); ++i) c[i] = std::pow(static_cast<double>(i), 3);
  auto dd = pdm::savgol_filter(c, 5, 3, 2, 1.0);
  for (std::size_t i = 0; i < c.size(); ++i) EXPECT_NEAR(dd[i], 6.0 * static_cast<double>(i), 1e-8);
  EXPECT_THROW(pdm::savgol_filter(c, 3, 3), Error);
  EXPECT_THROW(pdm::savgol_filter(c, 11, 2), Error);
  EXPECT_DOUBLE_EQ(pdm::round_to_decimals(0.123456785, 8), 0.12345678);
}

TEST(PdmComfort, BoundsOnTheFortyOneSimulatedStates) {
  pdm::ComfortEvaluator comfort;
  std::vector<sim::EgoDynamicState> states;
  for (int k = 0; k <= 40; ++k) states.push_back(ego_at(5.0 * 0.1 * k, 0.0, 0.0, 5.0));
  EXPECT_TRUE(comfort.is_comfortable(states, 0.1));
  // Braking at -4.1 m/s^2 throughout breaks the longitudinal bound only.
  auto braking = states;
  for (auto& s : braking) s.a_lon = -4.1;
  auto checks = comfort.checks(braking, 0.1);
  EXPECT_FALSE(checks[static_cast<int>(pdm::ComfortCheck::kLonAccel)]);
  EXPECT_TRUE(checks[static_cast<int>(pdm::ComfortCheck::kLonJerk)]);
  // A step in acceleration is smoothed over the window-41 derivative: 2 m/s^2 at 2 s is a jerk
  // the global quadratic spreads below 4.13.
  auto step = states;
  for (std::size_t k = 20; k < step.size(); ++k) step[k].a_lon = 2.0;
  checks = comfort.checks(step, 0.1);
  EXPECT_TRUE(checks[static_cast<int>(pdm::ComfortCheck::kLonJerk)]);
  // Turning at 1 rad/s breaks the yaw-rate bound.
  auto turning = states;
  for (std::size_t k = 0; k < turning.size(); ++k)
    turning[k].rear_axle.heading = geometry::wrap_angle(0.1 * static_cast<double>(k));
  checks = comfort.checks(turning, 0.1);
  EXPECT_FALSE(checks[static_cast<int>(pdm::ComfortCheck::kYawRate)]);
  EXPECT_TRUE(
      checks[static_cast<int>(pdm::ComfortCheck::kYawAccel)]);  // unwrapping keeps it smooth
}

// ---- scorer -------------------------------------------------------------------------------------

struct ScorerFixture {
  scenario::Scenario sc = test::make_test_scenario();
  scenario::VehicleParameters v;
  pdm::PdmRoute route = pdm::PdmRoute::load(sc.map, {10, 11, 12});
  std::vector<pdm::PdmPath> paths =
      pdm::proposal_paths(pdm::discrete_centerline(sc.map, route, *sc.map.lane(1)), {-1.0, 1.0});
  pdm::DrivableAreaMap drivable{sc.map};
  pdm::PdmObservation obs;
  pdm::PdmScorer scorer{{}, v};

  // 41 states from (x0, y0) at constant speed (poses follow it unless `pose_speed` is given).
  static std::vector<sim::EgoDynamicState> straight(
      double x0, double y0, double v, double dy_per_step = 0.0,
      std::optional<double> pose_speed = std::nullopt) {
    std::vector<sim::EgoDynamicState> out;
    for (int k = 0; k <= 40; ++k) {
      out.push_back(
          ego_at(x0 + pose_speed.value_or(v) * 0.1 * k, y0 + dy_per_step * k, 0.0, v, 100000 * k));
    }
    return out;
  }
  std::vector<double> score(const std::vector<std::vector<sim::EgoDynamicState>>& states,
                            const std::vector<sim::TrackedObject>& objects) {
    const auto& ego = states.front().front();
    drivable.update(ego.center(v).position(), 50.0, route.lane_ids);
    obs.update(ego, v, detections(objects), {}, route);
    return scorer.score(states, obs, paths.front(), drivable, sc.map);
  }
};

TEST(PdmScorer, ProgressIsNormalisedByTheBestProposal) {
  ScorerFixture f;
  const auto scores =
      f.score({ScorerFixture::straight(20, 0, 2.5), ScorerFixture::straight(20, 0, 5.0)}, {});
  EXPECT_NEAR(f.scorer.progress_raw(0), 10.0, 1e-9);
  EXPECT_NEAR(f.scorer.progress_raw(1), 20.0, 1e-9);
  EXPECT_NEAR(f.scorer.progress(0), 0.5, 1e-9);
  EXPECT_NEAR(f.scorer.progress(1), 1.0, 1e-9);
  EXPECT_DOUBLE_EQ(f.scorer.comfort(0), 1.0);
  EXPECT_DOUBLE_EQ(f.scorer.ttc(0), 1.0);
  EXPECT_NEAR(scores[0], (5.0 * 0.5 + 5.0 + 2.0) / 12.0, 1e-9);
  EXPECT_NEAR(scores[1], 1.0, 1e-9);
  EXPECT_EQ(pdm::argmax(scores), 1U);
  EXPECT_TRUE(std::isinf(f.scorer.time_to_at_fault_collision_s(1)));
  // Below 0.1 m for everyone: progress counts fully.
  const auto slow =
      f.score({ScorerFixture::straight(20, 0, 0.001), ScorerFixture::straight(20, 0, 0.002)}, {});
  EXPECT_DOUBLE_EQ(f.scorer.progress(0), 1.0);
  EXPECT_NEAR(slow[0], 1.0, 1e-12);
  EXPECT_EQ(pdm::argmax({0.5, 0.7, 0.7}), 1U);  // first index on ties
}

TEST(PdmScorer, AtFaultCollisionZeroesTheProposal) {
  ScorerFixture f;
  // A stopped car 20 m ahead: the 5 m/s proposal hits it (stopped track, at fault), the
  // standing one does not.
  const auto scores =
      f.score({ScorerFixture::straight(20, 0, 5.0), ScorerFixture::straight(20, 0, 0.0)},
              {object(7, AgentCategory::kVehicle, 40.0, 0.0, 0.0, {})});
  EXPECT_DOUBLE_EQ(f.scorer.no_at_fault_collision(0), 0.0);
  EXPECT_DOUBLE_EQ(scores[0], 0.0);
  // The front reaches the car's rear (37.75) when the rear axle passes 33.701: step 28.
  EXPECT_NEAR(f.scorer.time_to_at_fault_collision_s(0), 2.8, 1e-9);
  EXPECT_DOUBLE_EQ(f.scorer.no_at_fault_collision(1), 1.0);
  EXPECT_NEAR(scores[1], 1.0, 1e-12);  // no progress anywhere after the multiplier: all 1
  // A static object (cone) costs half.
  const auto cone = f.score({ScorerFixture::straight(20, 0, 5.0)},
                            {object(8, AgentCategory::kTrafficCone, 40.0, 0.0, 0.0, {}, 0.5, 0.5)});
  EXPECT_DOUBLE_EQ(f.scorer.no_at_fault_collision(0), 0.5);
  EXPECT_GT(cone[0], 0.0);
}

TEST(PdmScorer, CollisionTypes) {
  const scenario::VehicleParameters v;
  const auto ego = ego_at(20.0, 0.0, 0.0, 5.0);
  const auto box = ego.footprint(v);
  pdm::PdmObservation::Entry agent;
  agent.is_agent = true;
  agent.speed = 4.0;
  const geometry::OrientedBox front{{26.0, 0.0, 0.0}, 4.5, 1.9};
  const geometry::OrientedBox rear{{16.0, 0.0, 0.0}, 4.5, 1.9};
  const geometry::OrientedBox side{{21.0, 2.0, 0.0}, 4.5, 1.9};
  EXPECT_EQ(pdm::collision_type(ego, box, agent, front), pdm::CollisionType::kActiveFront);
  EXPECT_EQ(pdm::collision_type(ego, box, agent, rear), pdm::CollisionType::kActiveRear);
  EXPECT_EQ(pdm::collision_type(ego, box, agent, side), pdm::CollisionType::kActiveLateral);
  EXPECT_EQ(pdm::collision_type(ego_at(20, 0, 0, 0.04), box, agent, front),
            pdm::CollisionType::kStoppedEgo);
  agent.speed = 0.05;
  EXPECT_EQ(pdm::collision_type(ego, box, agent, front), pdm::CollisionType::kStoppedTrack);
  agent.speed = 4.0;
  agent.is_agent = false;
  EXPECT_EQ(pdm::collision_type(ego, box, agent, rear), pdm::CollisionType::kStoppedTrack);
}

TEST(PdmScorer, LeavingTheDrivableAreaZeroesTheProposal) {
  ScorerFixture f;
  // Drifting left 0.16 m per step leaves the road (y > 5.25) before 4 s.
  const auto scores =
      f.score({ScorerFixture::straight(20, 0, 5.0, 0.16), ScorerFixture::straight(20, 0, 5.0)}, {});
  EXPECT_DOUBLE_EQ(f.scorer.drivable_area_compliance(0), 0.0);
  EXPECT_FALSE(f.scorer.area(0, 25, pdm::PdmScorer::kNonDrivableArea));
  EXPECT_TRUE(f.scorer.area(0, 26, pdm::PdmScorer::kNonDrivableArea));  // left corners past 5.25
  EXPECT_TRUE(f.scorer.area(0, 12, pdm::PdmScorer::kMultipleLanes));  // y = 1.92: across both lanes
  EXPECT_FALSE(f.scorer.area(0, 20, pdm::PdmScorer::kOncomingTraffic));  // lane 2 is on the route
  EXPECT_FALSE(f.scorer.area(0, 32, pdm::PdmScorer::kOncomingTraffic));
  EXPECT_TRUE(f.scorer.area(0, 33, pdm::PdmScorer::kOncomingTraffic));  // centre off every lane
  // 8 oncoming steps of hypot(0.5, 0.16) = 4.2 m: between 2 and 6 m.
  EXPECT_DOUBLE_EQ(f.scorer.driving_direction_compliance(0), 0.5);
  EXPECT_DOUBLE_EQ(scores[0], 0.0);
  EXPECT_DOUBLE_EQ(f.scorer.drivable_area_compliance(1), 1.0);
  EXPECT_FALSE(f.scorer.area(1, 20, pdm::PdmScorer::kMultipleLanes));
  EXPECT_NEAR(scores[1], 1.0, 1e-12);
}

TEST(PdmScorer, TimeToCollisionUsesTheTranslatedFootprint) {
  ScorerFixture f;
  // Poses stand still (no collision) but the speed says 5 m/s: the footprint moved 1.5 m (0.3 s)
  // hits a cone 1 m ahead of the bumper; below 5e-3 m/s the check is skipped.
  const auto cone =
      object(8, AgentCategory::kTrafficCone, 20.0 + 4.049 + 1.25, 0.0, 0.0, {}, 0.5, 0.5);
  const auto scores = f.score({ScorerFixture::straight(20, 0, 5.0, 0.0, 0.0),
                               ScorerFixture::straight(20, 0, 0.004, 0.0, 0.0)},
                              {cone});
  EXPECT_DOUBLE_EQ(f.scorer.no_at_fault_collision(0), 1.0);
  EXPECT_DOUBLE_EQ(f.scorer.ttc(0), 0.0);
  EXPECT_DOUBLE_EQ(f.scorer.time_to_ttc_infraction_s(0), 0.0);
  EXPECT_DOUBLE_EQ(f.scorer.ttc(1), 1.0);
  EXPECT_NEAR(scores[0], (5.0 * 1.0 + 0.0 + 2.0) / 12.0, 1e-12);
}

TEST(PdmScorer, UncomfortableProposalLosesTheComfortWeight) {
  ScorerFixture f;
  auto harsh = ScorerFixture::straight(20, 0, 5.0);
  for (auto& s : harsh) s.a_lon = -5.0;
  const auto scores = f.score({harsh, ScorerFixture::straight(20, 0, 5.0)}, {});
  EXPECT_DOUBLE_EQ(f.scorer.comfort(0), 0.0);
  EXPECT_NEAR(scores[0], 10.0 / 12.0, 1e-12);
  EXPECT_NEAR(scores[1], 1.0, 1e-12);
}

// ---- emergency brake ----------------------------------------------------------------------------

TEST(PdmEmergencyBrake, TriggerAndBrakeTrajectory) {
  const pdm::EmergencyBrakeConfig cfg;
  const scenario::VehicleParameters v;
  const auto ego = ego_at(20.0, 0.0, 0.0, 3.0);
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_TRUE(pdm::should_brake(cfg, ego, 2.0, inf));
  EXPECT_FALSE(pdm::should_brake(cfg, ego, 2.1, 0.0));
  EXPECT_FALSE(pdm::should_brake(cfg, ego_at(20, 0, 0, 5.1), 1.0, inf));
  // v > 0.2: 1.1 (v + clip(-10 v, -4.05, 2.4)).
  EXPECT_NEAR(pdm::brake_velocity(cfg, ego, v), 1.1 * (3.0 - 4.05), 1e-12);
  auto slow = ego_at(20.0, 0.0, 0.0, 0.1);
  slow.a_lon = 0.5;
  EXPECT_NEAR(pdm::brake_velocity(cfg, slow, v), 4.0 * -0.1 - 0.5, 1e-12);
  const auto traj = pdm::brake_trajectory(cfg, ego, v, 80, 0.1);
  ASSERT_EQ(traj.size(), 81U);
  EXPECT_NEAR(traj.states()[10].rear_axle.x - traj.states()[0].rear_axle.x, 1.1 * (3.0 - 4.05),
              1e-9);
  EXPECT_NEAR(traj.states()[0].rear_axle.x, 20.0, 1e-9);
  EXPECT_EQ(traj.start_time_us(), ego.time_us);
}

TEST(PdmClosed, EmergencyBrakeWhenEveryProposalHitsAStoppedCar) {
  const auto sc = test::make_test_scenario();
  PdmClosedPlanner pdm;
  sim::PlannerInitialization init;
  init.map = &sc.map;
  init.route = sc.route;
  pdm.initialize(init);
  const std::deque<sim::EgoDynamicState> egos{ego_at(20.0, 0.0, 0.0, 3.0)};
  // A stopped car 0.5 m in front of the bumper.
  const std::deque<sim::Detections> obs{
      detections({object(7, AgentCategory::kVehicle, 20.0 + 4.049 + 0.5 + 2.25, 0.0, 0.0, {})})};
  sim::PlannerInput in;
  in.time_us = egos.back().time_us;
  in.ego_history = &egos;
  in.observation_history = &obs;
  const auto out = pdm.compute_trajectory(in);
  EXPECT_TRUE(pdm.last_emergency_brake());
  EXPECT_EQ(out.message, "emergency brake");
  ASSERT_EQ(out.trajectory.size(), 81U);
  EXPECT_LT(out.trajectory.states()[10].rear_axle.x,
            20.0);  // tuplan's brake speed is negative here
}

// ---- the planner --------------------------------------------------------------------------------

TEST(PdmClosed, ConfigHoldsTuplansNumbersAndIsRegistered) {
  const PdmClosedConfig c;
  EXPECT_EQ(c.trajectory_num_poses, 80);
  EXPECT_EQ(c.proposal_num_poses, 40);
  EXPECT_EQ(c.idm.speed_limit_fractions, (std::vector<double>{0.2, 0.4, 0.6, 0.8, 1.0}));
  EXPECT_DOUBLE_EQ(c.idm.fallback_target_velocity_mps, 15.0);
  EXPECT_DOUBLE_EQ(c.idm.accel_max_mps2, 1.5);
  EXPECT_DOUBLE_EQ(c.idm.decel_max_mps2, 3.0);
  EXPECT_DOUBLE_EQ(c.idm.acceleration_exponent, 10.0);
  EXPECT_EQ(c.lateral_offsets_m, (std::vector<double>{-1.0, 1.0}));
  EXPECT_DOUBLE_EQ(c.map_radius_m, 50.0);
  EXPECT_DOUBLE_EQ(c.scorer.progress_weight + c.scorer.ttc_weight + c.scorer.comfort_weight, 12.0);
  EXPECT_NO_THROW(c.validate());
  EXPECT_NE(c.to_string().find("map_radius_m=50"), std::string::npos);
  PdmClosedConfig bad;
  bad.map_radius_m = 0.0;
  EXPECT_THROW(bad.validate(), ConfigError);
  bad = {};
  bad.idm.speed_limit_fractions.clear();
  EXPECT_THROW(PdmClosedPlanner{bad}, ConfigError);
  const auto names = planner_names();
  EXPECT_NE(std::find(names.begin(), names.end(), "pdm-closed"), names.end());
  EXPECT_EQ(make_planner("pdm-closed", {})->name(), "pdm-closed");
}

struct LoopStats {
  double min_lead_gap = std::numeric_limits<double>::infinity();
  double max_abs_y = 0.0;
  double max_front_x = -std::numeric_limits<double>::infinity();
  double mean_ms = 0.0;
  double max_ms = 0.0;
};

LoopStats check_loop(const sim::SimulationHistory& h, const scenario::VehicleParameters& v) {
  LoopStats s;
  EXPECT_GT(h.num_iterations(), 100U);
  for (std::size_t i = 0; i < h.num_iterations(); ++i) {
    const auto& e = h.ego[i];
    EXPECT_TRUE(std::isfinite(e.rear_axle.x) && std::isfinite(e.rear_axle.y) &&
                std::isfinite(e.rear_axle.heading) && std::isfinite(e.v_lon) &&
                std::isfinite(e.a_lon) && std::isfinite(e.steering_angle))
        << i;
    EXPECT_EQ(h.plan_status[i], sim::PlanStatus::kOk) << h.plan_messages[i];
    s.max_abs_y = std::max(s.max_abs_y, std::abs(e.rear_axle.y));
    s.max_front_x = std::max(s.max_front_x, e.rear_axle.x + v.rear_axle_to_front_m);
    for (const auto& o : h.observations[i].objects) {
      if (o.category != AgentCategory::kVehicle) continue;
      s.min_lead_gap = std::min(s.min_lead_gap, geometry::signed_distance(e.footprint(v), o.box));
    }
  }
  for (double t : h.plan_seconds) {
    s.mean_ms += 1e3 * t / static_cast<double>(h.plan_seconds.size());
    s.max_ms = std::max(s.max_ms, 1e3 * t);
  }
  return s;
}

TEST(PdmClosed, ClosedLoopFollowsTheRoadAndKeepsAGapToTheLead) {
  const auto sc = long_scenario(/*with_lead=*/true, /*red_light=*/false);
  for (auto mode : {sim::ObservationMode::kNonReactive, sim::ObservationMode::kReactive}) {
    PdmClosedPlanner pdm;
    sim::SimulationConfig cfg;
    cfg.mode = mode;
    const auto h = sim::simulate(sc, pdm, cfg);
    const LoopStats s = check_loop(h, h.vehicle);
    EXPECT_LT(s.max_abs_y, 0.3) << sim::to_string(mode);
    EXPECT_GT(s.min_lead_gap, 2.0) << sim::to_string(mode);
    EXPECT_GT(h.ego.back().rear_axle.x, h.ego.front().rear_axle.x + 80.0) << sim::to_string(mode);
    EXPECT_LT(h.ego.back().v_lon, 15.5);
    std::cout << "[ pdm-closed ] " << sim::to_string(mode) << ": " << h.num_iterations()
              << " calls, mean " << s.mean_ms << " ms, max " << s.max_ms << " ms, min gap "
              << s.min_lead_gap << " m\n";
  }
}

TEST(PdmClosed, ClosedLoopStopsForARedLight) {
  const auto sc = long_scenario(/*with_lead=*/false, /*red_light=*/true);
  for (auto mode : {sim::ObservationMode::kNonReactive, sim::ObservationMode::kReactive}) {
    PdmClosedPlanner pdm;
    sim::SimulationConfig cfg;
    cfg.mode = mode;
    const auto h = sim::simulate(sc, pdm, cfg);
    const LoopStats s = check_loop(h, h.vehicle);
    EXPECT_LT(s.max_front_x, 100.0) << sim::to_string(mode);  // the red connector starts at x = 100
    EXPECT_GT(s.max_front_x, 90.0) << sim::to_string(mode);
    EXPECT_LT(std::abs(h.ego.back().v_lon), 0.3) << sim::to_string(mode);
    EXPECT_LT(s.max_abs_y, 0.3);
  }
}

// A denser scene for the latency report: baselines and lane borders every 0.5 m, 60 vehicles in
// both lanes (some oncoming in the left lane), 20 pedestrians and 20 cones by the road.
scenario::Scenario dense_scenario() {
  scenario::Scenario sc = long_scenario(/*with_lead=*/true, /*red_light=*/false);
  scenario::MapData data = sc.map.data();
  auto densify = [](const geometry::Polyline& line) {
    return geometry::Polyline(line.resample_by_distance(0.5));
  };
  for (auto* lanes : {&data.lanes, &data.lane_connectors}) {
    for (auto& l : *lanes) {
      l.centerline = densify(l.centerline);
      l.left_boundary = densify(l.left_boundary);
      l.right_boundary = densify(l.right_boundary);
      l.polygon =
          geometry::polygon_from_boundaries(l.left_boundary.points(), l.right_boundary.points());
    }
  }
  sc.map = scenario::Map(std::move(data));
  std::int64_t id = 1000;
  auto add = [&sc, &id](AgentCategory c, double x0, double y, double heading, double vx, double l,
                        double w) {
    scenario::Track t;
    t.id = id++;
    t.category = c;
    t.states.resize(sc.num_steps());
    for (std::size_t k = 0; k < t.states.size(); ++k) {
      auto& st = t.states[k];
      st.x = x0 + vx * 0.1 * static_cast<double>(k);
      st.y = y;
      st.heading = heading;
      st.vx = vx;
      st.length = l;
      st.width = w;
      st.valid = true;
    }
    sc.tracks.push_back(std::move(t));
  };
  for (int k = 0; k < 40; ++k) add(AgentCategory::kVehicle, 10.0 * k, 3.5, 0.0, 9.0, 4.5, 1.9);
  for (int k = 0; k < 10; ++k)
    add(AgentCategory::kVehicle, 60.0 + 12.0 * k, 3.5, geometry::kPi, -6.0, 4.5, 1.9);
  for (int k = 0; k < 10; ++k)
    add(AgentCategory::kVehicle, 80.0 + 25.0 * k, 0.0, 0.0, 6.0, 4.5, 1.9);
  for (int k = 0; k < 20; ++k) add(AgentCategory::kPedestrian, 5.0 * k, -4.0, 0.5, 1.0, 0.6, 0.6);
  for (int k = 0; k < 20; ++k)
    add(AgentCategory::kTrafficCone, 3.0 + 5.0 * k, -3.0, 0.0, 0.0, 0.5, 0.5);
  return sc;
}

TEST(PdmClosed, DenseSceneLatency) {
  const auto sc = dense_scenario();
  for (auto mode : {sim::ObservationMode::kNonReactive, sim::ObservationMode::kReactive}) {
    PdmClosedPlanner pdm;
    sim::SimulationConfig cfg;
    cfg.mode = mode;
    cfg.max_duration_s = 8.0;
    const auto h = sim::simulate(sc, pdm, cfg);
    double mean = 0.0;
    double worst = 0.0;
    for (std::size_t i = 0; i < h.num_iterations(); ++i) {
      EXPECT_EQ(h.plan_status[i], sim::PlanStatus::kOk);
      EXPECT_TRUE(std::isfinite(h.ego[i].rear_axle.x) && std::isfinite(h.ego[i].v_lon));
      mean += 1e3 * h.plan_seconds[i] / static_cast<double>(h.num_iterations());
      worst = std::max(worst, 1e3 * h.plan_seconds[i]);
    }
    std::cout << "[ pdm-closed ] dense " << sim::to_string(mode) << ": " << h.num_iterations()
              << " calls, " << pdm.observation().size() << " forecast entries, mean " << mean
              << " ms, max " << worst << " ms\n";
  }
}

TEST(PdmClosed, WithoutARouteFollowsTheNearestLaneAndItsStraightestSuccessors) {
  auto sc = long_scenario(/*with_lead=*/false, /*red_light=*/false);
  sc.route = {};
  PdmClosedPlanner pdm;
  sim::SimulationConfig cfg;
  cfg.max_duration_s = 3.0;
  const auto h = sim::simulate(sc, pdm, cfg);
  for (std::size_t i = 0; i < h.num_iterations(); ++i)
    EXPECT_EQ(h.plan_status[i], sim::PlanStatus::kOk);
  EXPECT_EQ(pdm.route().ids(), (std::vector<scenario::ElementId>{10, 11, 12}));
  EXPECT_EQ(pdm.centerline_lanes().size(), 3U);
  EXPECT_GT(h.ego.back().rear_axle.x, h.ego.front().rear_axle.x + 20.0);
}

TEST(PdmClosed, ShortTestScenarioRuns) {
  const auto sc = test::make_test_scenario();
  PdmClosedPlanner pdm;
  const auto h = sim::simulate(sc, pdm, {});
  ASSERT_GT(h.num_iterations(), 10U);
  for (std::size_t i = 0; i < h.num_iterations(); ++i)
    EXPECT_EQ(h.plan_status[i], sim::PlanStatus::kOk);
  ASSERT_EQ(pdm.last_scores().size(), 15U);
  ASSERT_EQ(pdm.paths().size(), 3U);
  EXPECT_EQ(pdm.centerline_lanes().size(), 3U);
  EXPECT_EQ(pdm.last_simulated().front().size(), 41U);
  EXPECT_LT(pdm.last_best_proposal(), 15U);
}

}  // namespace
}  // namespace dplan::planners

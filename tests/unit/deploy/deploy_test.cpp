// deploy::Planner: the stack's terms in, the same plan as the Diffusion Planner given dplan's
// own map and history; history, route and bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <deque>

#include "dplan/core/error.hpp"
#include "dplan/deploy/planner.hpp"
#include "dplan/planners/diffusion_planner.hpp"
#include "dplan/scenario/map.hpp"

namespace dplan::deploy {
namespace {

// Two parallel 3.5-m lanes along +x (ids 1, 2; group 10), the ego on lane 2 at 10 m/s.
RoadMap two_lanes() {
  RoadMap m;
  for (int i = 0; i < 2; ++i) {
    Lane l;
    l.id = i + 1;
    const double y = -3.5 * i;
    l.centerline = {{0, y}, {100, y}, {200, y}};
    l.left_boundary = {{0, y + 1.75}, {200, y + 1.75}};
    l.right_boundary = {{0, y - 1.75}, {200, y - 1.75}};
    l.speed_limit_mps = 15.0;
    l.group = 10;
    m.lanes.push_back(l);
  }
  m.lanes[0].right_neighbor = 2;
  m.lanes[1].left_neighbor = 1;
  return m;
}

EgoState ego_at(int k) {
  EgoState e;
  e.time_s = 0.1 * k;
  e.x = 20.0 + 1.0 * k;
  e.y = -3.5;
  e.speed_mps = 10.0;
  return e;
}

Object car_at(int k) {
  Object o;
  o.id = 7;
  o.x = 45.0 + 0.8 * k;
  o.y = -3.5;
  o.vx = 8.0;
  o.length = 4.8;
  return o;
}

TEST(DeployPlanner, PlansWhatTheDiffusionPlannerPlansFromDplansOwnTypes) {
  Config c;
  c.model_path = DPLAN_TEST_MODEL;
  Planner planner(c);
  planner.set_map(two_lanes());
  planner.set_route({10, 99});  // 99: not in the map, dropped
  Plan p;
  for (int k = 0; k <= 21; ++k) p = planner.plan(ego_at(k), {car_at(k)});
  ASSERT_EQ(p.status, Status::kOk) << p.message;
  ASSERT_EQ(p.trajectory.size(), 81u);
  EXPECT_EQ(p.trajectory.front().t_s, 0.0);
  EXPECT_EQ(p.trajectory.front().x, ego_at(21).x);
  EXPECT_NEAR(p.trajectory.back().t_s, 8.0, 1e-9);

  // The same scene in dplan's types: lanes, the roadblock (id 3, after the lanes), history.
  scenario::MapData data;
  for (const Lane& l : two_lanes().lanes) {
    scenario::Lane s;
    s.id = l.id;
    s.source_id = std::to_string(l.id);
    std::vector<geometry::Vec2> c2, lb, rb;
    for (const Point& q : l.centerline) c2.push_back({q.x, q.y});
    for (const Point& q : l.left_boundary) lb.push_back({q.x, q.y});
    for (const Point& q : l.right_boundary) rb.push_back({q.x, q.y});
    s.centerline = geometry::Polyline(c2);
    s.left_boundary = geometry::Polyline(lb);
    s.right_boundary = geometry::Polyline(rb);
    s.speed_limit_mps = l.speed_limit_mps;
    s.roadblock_id = 3;
    s.left_neighbor = l.left_neighbor;
    s.right_neighbor = l.right_neighbor;
    data.lanes.push_back(s);
  }
  scenario::Roadblock block;
  block.id = 3;
  block.lane_ids = {1, 2};
  data.roadblocks.push_back(block);
  const scenario::Map map(std::move(data));
  planners::DiffusionPlannerConfig pc;
  pc.checkpoint = DPLAN_TEST_MODEL;
  planners::DiffusionPlanner direct(pc);
  sim::PlannerInitialization init;
  init.map = &map;
  init.route.roadblock_ids = {3};
  direct.initialize(init);
  // The same calls: one plan per 0.1 s as the history grows (each plan draws its noise).
  std::deque<sim::EgoDynamicState> ego;
  std::deque<sim::Detections> frames;
  sim::PlannerOutput out;
  for (int k = 0; k <= 21; ++k) {
    sim::EgoDynamicState s;
    s.time_us = k * 100000;
    s.rear_axle = {ego_at(k).x, -3.5, 0.0};
    s.v_lon = 10.0;
    ego.push_back(s);
    sim::TrackedObject t;
    t.track_id = 7;
    t.box = {{car_at(k).x, -3.5, 0.0}, 4.8, 2.0};
    t.velocity = {8.0, 0.0};
    frames.push_back({s.time_us, {t}});
    sim::PlannerInput in;
    in.iteration = static_cast<std::size_t>(k);
    in.time_us = s.time_us;
    in.ego_history = &ego;
    in.observation_history = &frames;
    out = direct.compute_trajectory(in);
  }
  ASSERT_EQ(out.trajectory.size(), p.trajectory.size());
  for (std::size_t i = 0; i < p.trajectory.size(); ++i) {
    EXPECT_EQ(p.trajectory[i].x, out.trajectory.states()[i].rear_axle.x) << i;
    EXPECT_EQ(p.trajectory[i].y, out.trajectory.states()[i].rear_axle.y) << i;
    EXPECT_EQ(p.trajectory[i].speed_mps, out.trajectory.states()[i].v_lon) << i;
  }
}

TEST(DeployPlanner, AGapInTimeStartsANewHistoryAndBadInputIsRefused) {
  Config c;
  c.model_path = DPLAN_TEST_MODEL;
  Planner planner(c);
  EXPECT_THROW(planner.plan(ego_at(0), {}), Error);  // no map yet
  RoadMap bad = two_lanes();
  bad.lanes[1].centerline.resize(1);
  EXPECT_THROW(planner.set_map(bad), ConfigError);
  RoadMap dup = two_lanes();
  dup.lanes[1].id = 1;
  EXPECT_THROW(planner.set_map(dup), ConfigError);
  RoadMap no_bounds = two_lanes();  // boundaries derived from the centre line
  for (Lane& l : no_bounds.lanes) l.left_boundary = l.right_boundary = {};
  planner.set_map(no_bounds);
  planner.set_route({10});
  for (int k = 0; k < 5; ++k) EXPECT_EQ(planner.plan(ego_at(k), {}).status, Status::kOk);
  const Plan after_gap = planner.plan(ego_at(40), {car_at(40)});  // 3.6 s later
  EXPECT_EQ(after_gap.status, Status::kOk) << after_gap.message;
  EXPECT_EQ(after_gap.trajectory.front().x, ego_at(40).x);
  EgoState nan = ego_at(41);
  nan.speed_mps = std::nan("");
  EXPECT_THROW(planner.plan(nan, {}), Error);
  Config wrong;
  wrong.model_path = "/nonexistent.dpt";
  EXPECT_THROW(Planner{wrong}, DataError);
}

}  // namespace
}  // namespace dplan::deploy

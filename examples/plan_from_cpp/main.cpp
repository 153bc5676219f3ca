// One Diffusion Planner plan from a C++ stack's own data: a 200 m two-lane road built in code,
// the ego at 10 m/s on the right lane, one car 25 m ahead; prints the 8-s plan's status and
// a few of its poses. Built against the installed package (see CMakeLists.txt, docs/api.md).
#include <cstdio>
#include <deque>

#include "dplan/planners/registry.hpp"

namespace dp = dplan;

int main() {
  // The map: two parallel 3.5-m lanes along +x, one roadblock, which is also the route.
  dp::scenario::MapData data;
  for (int i = 0; i < 2; ++i) {
    dp::scenario::Lane lane;
    lane.id = i + 1;
    const double y = -3.5 * i, l = y + 1.75, r = y - 1.75;
    lane.centerline = dp::geometry::Polyline({{0, y}, {100, y}, {200, y}});
    lane.left_boundary = dp::geometry::Polyline({{0, l}, {200, l}});
    lane.right_boundary = dp::geometry::Polyline({{0, r}, {200, r}});
    lane.speed_limit_mps = 15.0;
    lane.roadblock_id = 10;
    data.lanes.push_back(lane);
  }
  data.lanes[0].right_neighbor = 2;
  data.lanes[1].left_neighbor = 1;
  dp::scenario::Roadblock block;
  block.id = 10;
  block.lane_ids = {1, 2};
  data.roadblocks.push_back(block);
  const dp::scenario::Map map(std::move(data));

  dp::sim::PlannerInitialization init;
  init.map = &map;
  init.route.roadblock_ids = {10};
  init.route.lane_ids = {2};
  dp::planners::PlannerOptions options;
  options.checkpoint = DPLAN_MODEL_FILE;  // the model the package installed
  auto planner = dp::planners::make_planner("diffusion", options);
  planner->initialize(init);

  // 2.1 s of history at 0.1 s: the ego on lane 2 at 10 m/s, a car ahead at 8 m/s.
  std::deque<dp::sim::EgoDynamicState> ego;
  std::deque<dp::sim::Detections> objects;
  for (int k = 0; k <= 21; ++k) {
    const std::int64_t t = k * 100000;
    dp::sim::EgoDynamicState s;
    s.time_us = t;
    s.rear_axle = {20.0 + 1.0 * k, -3.5, 0.0};
    s.v_lon = 10.0;
    ego.push_back(s);
    dp::sim::TrackedObject car;
    car.track_id = 7;
    car.box = {{45.0 + 0.8 * k, -3.5, 0.0}, 4.8, 2.0};
    car.velocity = {8.0, 0.0};
    objects.push_back({t, {car}});
  }
  dp::sim::PlannerInput input;
  input.iteration = 0;
  input.time_us = ego.back().time_us;
  input.ego_history = &ego;
  input.observation_history = &objects;
  const dp::sim::PlannerOutput out = planner->compute_trajectory(input);
  std::printf("status %s, %zu poses\n", dp::sim::to_string(out.status), out.trajectory.size());
  for (std::size_t i = 0; i < out.trajectory.size(); i += 20) {
    const auto& s = out.trajectory.states()[i];
    std::printf("  t %.1f s  x %.2f  y %.2f  heading %+.3f  speed %.2f\n",
                s.time_s() - input.time_us * 1e-6, s.rear_axle.x, s.rear_axle.y,
                s.rear_axle.heading, s.speed());
  }
  return out.status == dp::sim::PlanStatus::kFailed ? 1 : 0;
}

// One Diffusion Planner plan from a C++ stack's own data: a 200 m two-lane road built in code,
// the ego at 10 m/s on the right lane, one car 25 m ahead; prints the 8-s plan's status and
// a few of its poses. Built against the installed package (see CMakeLists.txt, docs/api.md).
#include <cstdio>

#include "dplan/deploy/planner.hpp"

namespace dd = dplan::deploy;

int main() {
  // The map: two parallel 3.5-m lanes along +x in one lane group (10), which is the route.
  dd::RoadMap road;
  for (int i = 0; i < 2; ++i) {
    const double y = -3.5 * i;
    dd::Lane lane;
    lane.id = i + 1;
    lane.centerline = {{0, y}, {100, y}, {200, y}};
    lane.left_boundary = {{0, y + 1.75}, {200, y + 1.75}};
    lane.right_boundary = {{0, y - 1.75}, {200, y - 1.75}};
    lane.speed_limit_mps = 15.0;
    lane.group = 10;
    road.lanes.push_back(lane);
  }
  road.lanes[0].right_neighbor = 2;
  road.lanes[1].left_neighbor = 1;

  dd::Config config;
  config.model_path = DPLAN_MODEL_FILE;  // the model the package installed
  dd::Planner planner(config);
  planner.set_map(road);
  planner.set_route({10});

  // Every 0.1 s: the ego on lane 2 at 10 m/s and a car ahead at 8 m/s; the planner keeps the
  // 2.1 s of history the model reads, so the 22nd call plans from a full history.
  dd::Plan plan;
  for (int k = 0; k <= 21; ++k) {
    const dd::EgoState ego{0.1 * k, 20.0 + 1.0 * k, -3.5, 0.0, 10.0};
    const dd::Object car{7, dd::ObjectType::kVehicle, 45.0 + 0.8 * k, -3.5, 0.0, 8.0, 0.0, 4.8};
    plan = planner.plan(ego, {car});
  }
  std::printf("status %s, %zu poses\n", plan.status == dd::Status::kOk ? "ok" : "fallback",
              plan.trajectory.size());
  for (std::size_t i = 0; i < plan.trajectory.size(); i += 20) {
    const auto& p = plan.trajectory[i];
    std::printf("  t %.1f s  x %.2f  y %.2f  heading %+.3f  speed %.2f\n", p.t_s, p.x, p.y,
                p.heading, p.speed_mps);
  }
  return plan.status == dd::Status::kOk ? 0 : 1;
}

#include "io/scene_assembly.hpp"

#include <fmt/format.h>

#include <algorithm>

#include "dplan/scenario/route_inference.hpp"

namespace dplan::io {

void attach_inferred_map(scenario::Scenario& sc, const RawMap& raw, std::vector<RawSignal> signals,
                         const LaneInferenceOptions& options, ImportReport& report,
                         const std::string& file) {
  InferredMap inferred = infer_map(raw, options);
  for (const auto& [lane, why] : inferred.dropped_lanes) {
    report.skip(file, sc.id, fmt::format("lane {}: {}", lane, why));
  }
  sc.map = scenario::Map(std::move(inferred.data));
  for (RawSignal& s : signals) {
    auto it = inferred.lane_ids.find(s.lane);
    if (it == inferred.lane_ids.end()) {
      report.skip(file, sc.id, "traffic light on lane " + s.lane + ": the lane is not in the map");
      continue;
    }
    sc.traffic_lights.push_back({it->second, std::move(s.states)});
  }
  std::sort(sc.traffic_lights.begin(), sc.traffic_lights.end(),
            [](const auto& a, const auto& b) { return a.lane_connector_id < b.lane_connector_id; });

  const auto route = scenario::infer_route(sc.map, sc.ego, scenario::RouteInferenceOptions{});
  sc.route = route.route;
  sc.notes.push_back(
      fmt::format("route: inferred from the ego's motion (on a route lane at {} of {} valid steps)",
                  route.matched_steps, route.valid_steps));
  for (const auto& n : route.notes) sc.notes.push_back(n);
  for (std::size_t t = sc.ego.states.size(); t-- > 0;) {
    if (sc.ego.states[t].valid) {
      sc.mission_goal = sc.ego.states[t].rear_axle();
      sc.notes.emplace_back("mission goal: the ego's last valid rear-axle pose");
      break;
    }
  }
}

}  // namespace dplan::io

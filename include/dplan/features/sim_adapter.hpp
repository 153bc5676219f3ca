// The closed-loop adapter: a FeatureInput from what a sim::Planner receives (the official
// `DataProcessor.observation_adapter`). It reads the sim types, so dplan_features links
// dplan_sim (features <- sim in the module graph; sim does not know features).
//
//   void initialize_impl(const sim::PlannerInitialization& init) override { init_ = init; }
//   sim::PlannerOutput compute_impl(const sim::PlannerInput& in) override {
//     FeatureSample s = build_features(from_planner_input(in, init_, cfg_), cfg_);
//     ...
//   }
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "dplan/core/error.hpp"
#include "dplan/features/feature_input.hpp"
#include "dplan/sim/planner.hpp"

namespace dplan::features {

/// The last time_len entries of the history buffer become the past frames (missing earlier
/// frames when the buffer is shorter: padded by the builder from later ones, as the official
/// code pads). Agents are the vehicles, pedestrians and bicycles detected now; static objects
/// those detected now. No futures. The official planner passes the constant ego state: set
/// FeatureConfig::inference_ego_state to reproduce that. Throws dplan::Error when the input
/// has no history or the initialisation no map.
inline FeatureInput from_planner_input(const sim::PlannerInput& input,
                                       const sim::PlannerInitialization& init,
                                       const FeatureConfig& config = {}) {
  if (input.ego_history == nullptr || input.ego_history->empty() ||
      input.observation_history == nullptr || input.observation_history->empty()) {
    throw Error("from_planner_input: the planner input has no history");
  }
  if (init.map == nullptr) throw Error("from_planner_input: the initialisation has no map");
  const auto& egos = *input.ego_history;
  const auto& frames = *input.observation_history;
  FeatureInput in;
  const sim::EgoDynamicState& ego = egos.back();
  in.ego.rear_axle = ego.rear_axle;
  in.ego.vx = ego.v_lon;
  in.ego.vy = ego.v_lat;
  in.ego.ax = ego.a_lon;
  in.ego.ay = ego.a_lat;
  in.ego.prev_heading = ego.rear_axle.heading;
  if (egos.size() >= 2) {
    const sim::EgoDynamicState& prev = egos[egos.size() - 2];
    in.ego.prev_heading = prev.rear_axle.heading;
    in.ego.prev_dt_s = static_cast<double>(ego.time_us - prev.time_us) * 1e-6;
  }
  in.wheelbase_m = init.vehicle.wheelbase_m;

  const std::size_t t_len = config.time_len;
  const std::size_t have = std::min(t_len, frames.size());
  const std::size_t first = frames.size() - have;  // oldest frame used
  const std::size_t offset = t_len - have;         // leading frames that are missing
  // Only the agents the builder can select get a history: it keeps the agent_num nearest
  // (vehicles, and pedestrians/bicycles capped separately), so the nearest agent_num of each
  // kind, plus a margin for distance ties, are all it can use. Far-away traffic then costs one
  // distance per object instead of a history of time_len frames.
  const std::vector<sim::TrackedObject>& now = frames.back().objects;
  std::vector<bool> candidate(now.size(), true);
  {
    const std::size_t keep = config.agent_num + 8;
    std::vector<std::pair<double, std::size_t>> vehicles, ped_bike;
    for (std::size_t i = 0; i < now.size(); ++i) {
      if (scenario::is_static(now[i].category)) continue;
      double d =
          std::hypot(now[i].box.center.x - ego.rear_axle.x, now[i].box.center.y - ego.rear_axle.y);
      if (!std::isfinite(d)) d = std::numeric_limits<double>::infinity();  // a strict weak order
      (now[i].category == scenario::AgentCategory::kVehicle ? vehicles : ped_bike)
          .emplace_back(d, i);
    }
    for (auto* group : {&vehicles, &ped_bike}) {
      if (group->size() <= keep) continue;
      std::nth_element(group->begin(), group->begin() + static_cast<std::ptrdiff_t>(keep),
                       group->end());
      for (auto it = group->begin() + static_cast<std::ptrdiff_t>(keep); it != group->end(); ++it)
        candidate[it->second] = false;
    }
  }
  std::unordered_map<std::int64_t, std::size_t> row_of;
  for (std::size_t i = 0; i < now.size(); ++i) {
    const sim::TrackedObject& o = now[i];
    if (!candidate[i]) continue;
    if (scenario::is_static(o.category)) {
      StaticObject s;
      s.id = o.track_id;
      s.category = o.category;
      s.state = {o.box.center.x, o.box.center.y, o.box.center.heading,
                 o.velocity.x,   o.velocity.y,   o.box.length,
                 o.box.width,    o.height,       true};
      in.static_objects.push_back(s);
      continue;
    }
    if (row_of.count(o.track_id) != 0) continue;  // one row per track
    row_of.emplace(o.track_id, in.agents.size());
    AgentHistory a;
    a.id = o.track_id;
    a.category = o.category;
    a.past.resize(t_len);
    in.agents.push_back(std::move(a));
  }
  for (std::size_t k = 0; k < have; ++k) {
    for (const sim::TrackedObject& o : frames[first + k].objects) {
      const auto it = row_of.find(o.track_id);
      if (it == row_of.end() || scenario::is_static(o.category)) continue;
      in.agents[it->second].past[offset + k] = {
          o.box.center.x, o.box.center.y, o.box.center.heading,
          o.velocity.x,   o.velocity.y,   o.box.length,
          o.box.width,    o.height,       true};
    }
  }
  in.map = *init.map;
  in.route_roadblock_ids = init.route.roadblock_ids;
  for (const sim::TrafficLightStatus& t : input.traffic_lights) {
    in.traffic_lights.emplace_back(t.lane_connector_id, t.state);
  }
  in.map_name = in.map.name();
  in.token = "iteration_" + std::to_string(input.iteration);
  return in;
}

}  // namespace dplan::features

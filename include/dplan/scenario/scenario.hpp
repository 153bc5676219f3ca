// A recorded (or generated) driving scenario: map, ego, tracked objects, route, traffic lights
// and the time base, in a local metric frame. See docs/scenario_model.md.
//
//   Scenario sc = store.load("2a173b334be3d32c");
//   const EgoState& now = sc.ego.states[sc.current_step];
//   for (const Track& t : sc.tracks) if (const AgentState* s = t.at(sc.current_step)) ...;
//   auto light = sc.traffic_light_state(connector_id, sc.current_step);
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "dplan/geometry/vec2.hpp"
#include "dplan/scenario/agents.hpp"
#include "dplan/scenario/map.hpp"

namespace dplan::scenario {

enum class TrafficLightState : std::uint8_t { kGreen = 0, kYellow = 1, kRed = 2, kUnknown = 3 };
const char* to_string(TrafficLightState s);

/// The signal state of one lane connector at every step.
struct TrafficLightTimeline {
  ElementId lane_connector_id = kNoId;
  std::vector<TrafficLightState> states;  ///< one per scenario step
};

/// The route as nuPlan gives it: ordered roadblock (and roadblock-connector) ids, plus the
/// lanes/connectors the expert drove, in order.
struct Route {
  std::vector<ElementId> roadblock_ids;
  std::vector<ElementId> lane_ids;
  bool empty() const { return roadblock_ids.empty() && lane_ids.empty(); }
};

/// How the local frame relates to the source's global frame: global = local + origin.
struct Frame {
  std::string crs;        ///< "EPSG:32619", "womd-global", "nuscenes:boston-seaport", ...
  double origin_x = 0.0;  ///< m, in the source frame
  double origin_y = 0.0;
};

struct Scenario {
  std::string id;
  std::string source;   ///< importer / generator: "womd", "scenarionet", "nuplan", "sumo"
  std::string dataset;  ///< upstream dataset: "waymo", "nuscenes", "nuplan", "sumo"
  std::string split;    ///< "", "train", "val", "test", ...
  std::string city;     ///< map / location name
  std::vector<std::string> tags;
  Frame frame;

  double dt_s = 0.1;                        ///< nominal step
  std::vector<std::int64_t> timestamps_us;  ///< actual time of every step
  int current_step = 0;                     ///< the step the source calls "now" (WOMD: 10)
  /// Last step a closed-loop simulation may reach; later steps are the expert's future, kept for
  /// open-loop metrics. -1: the last step.
  int end_step = -1;

  Map map;
  EgoTrack ego;
  std::vector<Track> tracks;  ///< every other object, static ones included
  Route route;
  std::optional<geometry::Pose2> mission_goal;
  std::vector<TrafficLightTimeline> traffic_lights;

  /// What the importer inferred, repaired or skipped, one line each.
  std::vector<std::string> notes;

  std::size_t num_steps() const { return timestamps_us.size(); }
  /// end_step resolved: the last step a simulation may reach.
  std::size_t last_simulation_step() const {
    return end_step < 0 ? num_steps() - 1 : static_cast<std::size_t>(end_step);
  }
  double duration_s() const;
  /// Ego plus tracks: the manifest's "num_agents".
  std::size_t num_agents() const { return tracks.size() + 1; }
  /// kUnknown when the connector has no signal data at that step.
  TrafficLightState traffic_light_state(ElementId lane_connector_id, std::size_t step) const;

  /// Checks internal consistency (array lengths, finite valid states, sorted timestamps).
  /// Throws dplan::DataError naming `id` and the offending field.
  void validate() const;
};

}  // namespace dplan::scenario

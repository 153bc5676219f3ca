// The last step shared by the importers of centerline-only maps (Waymo, ScenarioNet): infer the
// map, attach the traffic lights to its connectors, infer the route and goal from the logged ego
// (private to dplan_io).
#pragma once

#include <string>
#include <vector>

#include "dplan/io/importer.hpp"
#include "io/lane_inference.hpp"

namespace dplan::io {

/// One signal's state per scenario step, keyed by the source id of the lane it controls.
struct RawSignal {
  std::string lane;
  std::vector<scenario::TrafficLightState> states;
};

/// Fills sc.map, sc.traffic_lights, sc.route and sc.mission_goal (the ego's last valid rear-axle
/// pose) from the raw map; dropped lanes and unattachable signals go to the report, inferences to
/// sc.notes. sc.ego must be complete.
void attach_inferred_map(scenario::Scenario& sc, const RawMap& raw, std::vector<RawSignal> signals,
                         const LaneInferenceOptions& options, ImportReport& report,
                         const std::string& file);

}  // namespace dplan::io

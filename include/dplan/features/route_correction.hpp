// The route repair the official code applies before selecting route lanes
// (`roadblock_utils.route_roadblock_correction`, from tuplan_garage / PlanTF): when the ego starts
// off the route, connect it by a backward (then forward) breadth-first search of the roadblock
// graph; fill gaps between consecutive roadblocks that are not linked; cut the route where it
// loops back over an earlier roadblock connector.
//
//   auto ids = correct_route_roadblocks(map, ego.rear_axle(), scenario.route.roadblock_ids);
#pragma once

#include <vector>

#include "dplan/geometry/vec2.hpp"
#include "dplan/scenario/map.hpp"

namespace dplan::features {

struct RouteCorrectionConfig {
  int search_depth_backward = 15;
  int search_depth_forward = 30;
  double heading_error_thresh_rad = 3.14159265358979323846 / 4.0;
  double displacement_error_thresh_m = 3.0;
};

/// The corrected route. Ids that are neither roadblocks nor roadblock connectors of `map` are
/// dropped first (the official code would fail on them), and repeated ids are kept once, at
/// their first position (the official code keys a dict by id). An empty route, or a map without
/// roadblocks, is returned as it is.
std::vector<scenario::ElementId> correct_route_roadblocks(
    const scenario::Map& map, const geometry::Pose2& ego,
    const std::vector<scenario::ElementId>& route_in, const RouteCorrectionConfig& cfg = {});

/// One breadth-first search of nuPlan's BreadthFirstSearchRoadBlock (no visited set; the path
/// is rebuilt through the last parent seen at each depth). Depth 1 is the start. `forward`:
/// along outgoing edges, the path from start to target; otherwise along incoming edges, the
/// path from target back to start (the official order). Exposed for tests.
struct RoadblockSearchResult {
  std::vector<scenario::ElementId> path;
  bool found = false;
};
RoadblockSearchResult search_roadblocks(const scenario::Map& map, scenario::ElementId start,
                                        const std::vector<scenario::ElementId>& targets,
                                        int max_depth, bool forward);

}  // namespace dplan::features

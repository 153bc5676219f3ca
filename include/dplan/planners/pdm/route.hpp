// PDM's route: the on-route roadblocks and their lanes (tuplan_garage's route dictionaries) and the
// route correction applied at the first iteration (route_utils.py): fix an off-route start by a
// backward or forward roadblock search, link unconnected consecutive roadblocks, cut loops
// (../shared/spec/nuplan_closed_loop.md, section 4.2).
//
//   pdm::PdmRoute route = pdm::PdmRoute::load(map, init.route.roadblock_ids);
//   std::vector<ElementId> ids = pdm::correct_route(map, ego.rear_axle, route);
//   route = pdm::PdmRoute::load(map, ids);
//   bool on = route.contains_lane(lane_id);
#pragma once

#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "dplan/geometry/vec2.hpp"
#include "dplan/scenario/map.hpp"

namespace dplan::planners::pdm {

/// The route as PDM keeps it: roadblocks (and roadblock connectors) in order, without repeats,
/// and every interior lane (or lane connector) of them.
struct PdmRoute {
  std::vector<const scenario::Roadblock*> roadblocks;
  std::vector<const scenario::Lane*> lanes;  ///< roadblock by roadblock, interior lane order
  std::unordered_set<scenario::ElementId> roadblock_ids;
  std::unordered_set<scenario::ElementId> lane_ids;
  std::unordered_map<scenario::ElementId, const scenario::Lane*> lane_by_id;

  /// De-duplicates `ids` (keeping the first occurrence) and resolves them as roadblocks or
  /// roadblock connectors; unknown ids are skipped.
  static PdmRoute load(const scenario::Map& map, const std::vector<scenario::ElementId>& ids);

  bool empty() const { return roadblocks.empty(); }
  bool contains_lane(scenario::ElementId id) const { return lane_ids.count(id) != 0; }
  bool contains_roadblock(scenario::ElementId id) const { return roadblock_ids.count(id) != 0; }
  /// The route lane (or connector) with this id; nullptr when it is not on the route.
  const scenario::Lane* lane(scenario::ElementId id) const;
  std::vector<scenario::ElementId> ids() const;
};

struct RouteCorrectionConfig {
  double candidate_radius_m = 1.0;  ///< box half-size around the rear axle
  double heading_error_threshold_rad = 0.78539816339744830962;  ///< pi / 4
  double displacement_error_threshold_m = 3.0;
  int backward_search_depth = 15;
  int forward_search_depth = 30;
  double loop_overlap_area_m2 = 1.0;  ///< connector overlap that counts as a loop
  void validate() const;
  std::string to_string() const;
};

/// get_current_roadblock_candidates: the roadblock the ego (rear axle pose) is most likely in,
/// and the candidates it was chosen from.
struct RoadblockCandidates {
  const scenario::Roadblock* best = nullptr;
  std::vector<const scenario::Roadblock*> candidates;
};
RoadblockCandidates current_roadblock_candidates(const scenario::Map& map,
                                                 const geometry::Pose2& rear_axle,
                                                 const PdmRoute& route,
                                                 const RouteCorrectionConfig& config = {});

/// BreadthFirstSearchRoadBlock: from `start` along outgoing (forward) or incoming roadblock edges
/// until one of `targets` is reached within `max_depth`. The path runs start -> target for a
/// forward search and target -> start (start last) for a backward one, as in tuplan_garage;
/// when nothing is found it ends at the last roadblock queued and `found` is false.
std::vector<const scenario::Roadblock*> roadblock_bfs(
    const scenario::Map& map, const scenario::Roadblock* start,
    const std::vector<scenario::ElementId>& targets, int max_depth, bool forward, bool* found);

/// route_roadblock_correction: the corrected roadblock ids for an ego at `rear_axle`.
std::vector<scenario::ElementId> correct_route(const scenario::Map& map,
                                               const geometry::Pose2& rear_axle,
                                               const PdmRoute& route,
                                               const RouteCorrectionConfig& config = {});

/// remove_route_loops: cuts the route at the first roadblock connector whose polygon overlaps an
/// earlier connector's polygon by more than `min_overlap_m2`.
std::vector<const scenario::Roadblock*> remove_route_loops(
    const std::vector<const scenario::Roadblock*>& route, double min_overlap_m2 = 1.0);

}  // namespace dplan::planners::pdm

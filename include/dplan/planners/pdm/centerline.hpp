// PDM's centerline and proposal paths: the starting lane of the ego, tuplan_garage's Dijkstra over
// the route lanes, the concatenated discrete baseline paths and their lateral offsets
// (../shared/spec/nuplan_closed_loop.md, section 4.2).
//
//   const Lane* start = pdm::starting_lane(map, route, drivable, ego, vehicle);
//   std::vector<Pose2> centerline = pdm::discrete_centerline(map, route, *start);
//   std::vector<pdm::PdmPath> paths = pdm::proposal_paths(centerline, {-1.0, 1.0});
//   // paths[0] = centerline, paths[1] = 1 m to the right, paths[2] = 1 m to the left
#pragma once

#include <vector>

#include "dplan/planners/pdm/drivable_area.hpp"
#include "dplan/planners/pdm/path.hpp"
#include "dplan/planners/pdm/route.hpp"
#include "dplan/sim/ego_state.hpp"
#include "dplan/sim/path_geometry.hpp"

namespace dplan::planners::pdm {

/// nuPlan's baseline_path.discrete_path: the centerline vertices, each with the heading to the
/// next vertex (the last repeats the previous one).
std::vector<geometry::Pose2> discrete_path(const scenario::Lane& lane);

/// tuplan_garage's Dijkstra over lane edges restricted to `candidates`: edge cost = the next
/// lane's baseline length (the start costs 1), goal = any lane of `target_roadblock`. When the goal
/// is unreachable, the path ends at the expanded lane of maximum depth with the lowest cost and
/// `found` is false. Ties go to the earliest queued lane, as Python's min over lists does.
std::vector<const scenario::Lane*> dijkstra_lanes(
    const scenario::Map& map, const scenario::Lane& start,
    const std::unordered_set<scenario::ElementId>& candidates, scenario::ElementId target_roadblock,
    bool* found);

/// _get_discrete_centerline: Dijkstra from `start` to the last roadblock of the route window
/// [start's roadblock, +search_depth), then the lanes' discrete paths end to end (joint vertices
/// are kept twice, as in tuplan_garage).
std::vector<geometry::Pose2> discrete_centerline(
    const scenario::Map& map, const PdmRoute& route, const scenario::Lane& start,
    int search_depth = 30, std::vector<const scenario::Lane*>* lanes = nullptr);

/// _get_starting_lane: the on-route lane (or connector) of the drivable-area map touching the rear
/// axle with the smallest heading error at its nearest baseline vertex; else the first route lane
/// containing the ego centre, else the route lane closest to the ego footprint. nullptr only for
/// a route without lanes.
const scenario::Lane* starting_lane(const PdmRoute& route, const DrivableAreaMap& drivable,
                                    const sim::EgoDynamicState& ego,
                                    const scenario::VehicleParameters& vehicle);

/// The centerline followed by its parallel copies, one per offset (> 0 left), shifted at every
/// vertex along heading + pi/2 (parallel_discrete_path).
std::vector<PdmPath> proposal_paths(const std::vector<geometry::Pose2>& centerline,
                                    const std::vector<double>& lateral_offsets_m);

}  // namespace dplan::planners::pdm

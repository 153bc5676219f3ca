// nuPlan's route extractor (nuplan/planning/metrics/utils/route_extractor.py): which lanes or
// lane connectors a point is in, with candidate tracking, the per-frame route of a trajectory
// (get_route), the per-corner route of the ego footprint and the "common or connected" test.
// Private to dplan_metrics; the tests include it directly.
#pragma once

#include <array>
#include <memory>
#include <optional>
#include <vector>

#include "dplan/core/error.hpp"
#include "dplan/geometry/polyline.hpp"
#include "dplan/geometry/vec2.hpp"
#include "dplan/scenario/map.hpp"

namespace dplan::metrics::detail {

/// The lanes or lane connectors assigned to a point (nuPlan's List[GraphEdgeMapObject]).
using RouteObjects = std::vector<const scenario::Lane*>;
/// Per footprint corner, in nuPlan's order FL, RL, RR, FR.
using CornerRouteObjects = std::array<RouteObjects, 4>;

/// Thrown (only with fail_on_ambiguous_lane) where nuPlan's get_one_map_object raises.
class AmbiguousLaneError : public Error {
 public:
  using Error::Error;
};

/// Point queries against the map, with the lane and roadblock polygons converted once.
class RouteQuery {
 public:
  RouteQuery(const scenario::Map& map, bool fail_on_ambiguous_lane);
  ~RouteQuery();
  RouteQuery(const RouteQuery&) = delete;
  RouteQuery& operator=(const RouteQuery&) = delete;
  RouteQuery(RouteQuery&&) = delete;
  RouteQuery& operator=(RouteQuery&&) = delete;

  const scenario::Map& map() const { return map_; }
  /// get_current_route_objects: the one lane containing p, else every connector containing it.
  RouteObjects current_route_objects(const geometry::Vec2& p) const;
  /// get_route_obj_with_candidates: the candidates containing p; when none does and there is
  /// exactly one candidate, its outgoing edges containing p.
  RouteObjects with_candidates(const geometry::Vec2& p, const RouteObjects& candidates) const;
  /// Strict interior (shapely contains).
  bool contains(const scenario::Lane& lane, const geometry::Vec2& p) const;
  bool contains(const scenario::Roadblock& block, const geometry::Vec2& p) const;
  /// Distance to the lane polygon (0 inside); infinity without a polygon.
  double distance(const scenario::Lane& lane, const geometry::Vec2& p) const;
  bool in_intersection(const geometry::Vec2& p) const;
  /// Points found in more than one lane (get_one_map_object's failure case).
  std::size_t ambiguous_lookups() const { return ambiguous_; }

 private:
  struct Cache;
  const scenario::Map& map_;
  bool fail_on_ambiguous_;
  std::unique_ptr<Cache> cache_;
  mutable std::size_t ambiguous_ = 0;
};

/// get_route: per pose, its lanes/connectors, with candidate tracking, the 5 m "stay on the
/// previous connector" smoothing and remove_extra_lane_connectors.
std::vector<RouteObjects> get_route(const RouteQuery& query,
                                    const std::vector<geometry::Vec2>& poses);
/// The backward pass of get_route on its own.
std::vector<RouteObjects> remove_extra_lane_connectors(std::vector<RouteObjects> route);
/// get_route_simplified: drops empty frames and frames sharing an object with the previous kept
/// one.
std::vector<RouteObjects> get_route_simplified(const std::vector<RouteObjects>& route);

/// extract_corners_route, including nuPlan's quirk at frame 1 (objects found by a map query
/// join the candidate set of the same frame).
std::vector<CornerRouteObjects> extract_corners_route(
    const RouteQuery& query, const std::vector<std::array<geometry::Vec2, 4>>& corners);

/// extract_common_or_connecting_route_objs: nullopt for nuPlan's None (corners in lanes that do
/// not connect, or some corner outside every lane), an empty list when all four corners are
/// outside, else the ids of the common or connecting objects.
std::optional<std::vector<scenario::ElementId>> common_or_connected(
    const CornerRouteObjects& corners);
/// Per frame; recomputed only when the corner lists change (as nuPlan).
std::vector<std::optional<std::vector<scenario::ElementId>>> common_or_connected_history(
    const std::vector<CornerRouteObjects>& corners);

/// One entry of nuPlan's RouteRoadBlockLinkedList: a roadblock (or roadblock connector) and the
/// baseline of the first route object found in it.
struct RouteBlock {
  scenario::ElementId key = scenario::kNoId;   ///< roadblock id (the lane id when it has none)
  const scenario::Roadblock* block = nullptr;  ///< nullptr when the lane names no known roadblock
  const scenario::Lane* lane = nullptr;        ///< the first route object (its baseline)
};

/// get_route_baseline_roadblock_linkedlist on a simplified route.
std::vector<RouteBlock> route_blocks(const std::vector<RouteObjects>& simplified,
                                     const scenario::Map& map);

/// PerFrameProgressAlongRouteComputer: progress per pose along the route blocks (first entry 0).
std::vector<double> progress_along_route(const RouteQuery& query,
                                         const std::vector<RouteBlock>& blocks,
                                         const std::vector<geometry::Vec2>& poses);

/// shapely's LineString.project: arc length of the nearest point (0 for an empty line).
double project_distance(const geometry::Polyline& line, const geometry::Vec2& p);

}  // namespace dplan::metrics::detail

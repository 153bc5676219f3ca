#include "dplan/planners/pdm/route.hpp"

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <map>
#include <sstream>

#include "dplan/core/error.hpp"
#include "dplan/scenario/graph_search.hpp"
#include "geometry/detail/boost_types.hpp"
#include "planners/pdm/detail/lane_geometry.hpp"

namespace dplan::planners::pdm {

using scenario::ElementId;
using scenario::Lane;
using scenario::Roadblock;

PdmRoute PdmRoute::load(const scenario::Map& map, const std::vector<ElementId>& ids) {
  PdmRoute route;
  for (ElementId id : ids) {
    if (route.roadblock_ids.count(id) != 0) continue;
    const Roadblock* block = map.roadblock(id);
    if (block == nullptr) continue;
    route.roadblocks.push_back(block);
    route.roadblock_ids.insert(id);
    for (ElementId lane_id : block->lane_ids) {
      const Lane* lane = map.lane(lane_id);
      if (lane == nullptr || route.lane_ids.count(lane_id) != 0) continue;
      route.lanes.push_back(lane);
      route.lane_ids.insert(lane_id);
      route.lane_by_id.emplace(lane_id, lane);
    }
  }
  return route;
}

std::vector<ElementId> PdmRoute::ids() const {
  std::vector<ElementId> out;
  out.reserve(roadblocks.size());
  for (const Roadblock* b : roadblocks) out.push_back(b->id);
  return out;
}

const Lane* PdmRoute::lane(ElementId id) const {
  auto it = lane_by_id.find(id);
  return it == lane_by_id.end() ? nullptr : it->second;
}

void RouteCorrectionConfig::validate() const {
  if (!(candidate_radius_m > 0.0))
    throw ConfigError("pdm route correction", "candidate_radius_m", "must be > 0");
  if (!(heading_error_threshold_rad > 0.0)) {
    throw ConfigError("pdm route correction", "heading_error_threshold_rad", "must be > 0");
  }
  if (!(displacement_error_threshold_m > 0.0)) {
    throw ConfigError("pdm route correction", "displacement_error_threshold_m", "must be > 0");
  }
  if (backward_search_depth < 1 || forward_search_depth < 1) {
    throw ConfigError("pdm route correction", "search_depth", "must be >= 1");
  }
  if (!(loop_overlap_area_m2 >= 0.0))
    throw ConfigError("pdm route correction", "loop_overlap_area_m2", "must be >= 0");
}

std::string RouteCorrectionConfig::to_string() const {
  std::ostringstream s;
  s << "RouteCorrectionConfig(candidate_radius_m=" << candidate_radius_m
    << ", heading_error_threshold_rad=" << heading_error_threshold_rad
    << ", displacement_error_threshold_m=" << displacement_error_threshold_m
    << ", backward_search_depth=" << backward_search_depth
    << ", forward_search_depth=" << forward_search_depth
    << ", loop_overlap_area_m2=" << loop_overlap_area_m2 << ")";
  return s.str();
}

namespace {

// nuPlan's get_proximal_map_objects: the elements of a layer intersecting the square patch.
std::vector<const Roadblock*> roadblocks_in_patch(const scenario::Map& map, const geometry::Vec2& p,
                                                  double r, scenario::Layer layer) {
  const geometry::Polygon patch{
      {{p.x - r, p.y - r}, {p.x + r, p.y - r}, {p.x + r, p.y + r}, {p.x - r, p.y + r}}, {}};
  std::vector<const Roadblock*> out;
  for (ElementId id : map.elements_within(p, r * std::sqrt(2.0) + 1e-9, layer)) {
    const Roadblock* b = map.roadblock(id);
    if (b != nullptr && b->polygon.intersects(patch)) out.push_back(b);
  }
  return out;
}

// nuPlan's get_distance_to_nearest_map_object for a roadblock layer.
const Roadblock* nearest_roadblock(const std::vector<Roadblock>& blocks, const geometry::Vec2& p) {
  const Roadblock* best = nullptr;
  double best_d = std::numeric_limits<double>::infinity();
  for (const Roadblock& b : blocks) {
    if (b.polygon.empty()) continue;
    const double d = b.polygon.distance(p);
    if (d < best_d) {
      best_d = d;
      best = &b;
    }
  }
  return best;
}

std::size_t first_argmin(const std::vector<double>& v) {
  return static_cast<std::size_t>(std::distance(v.begin(), std::min_element(v.begin(), v.end())));
}

}  // namespace

RoadblockCandidates current_roadblock_candidates(const scenario::Map& map,
                                                 const geometry::Pose2& rear_axle,
                                                 const PdmRoute& route,
                                                 const RouteCorrectionConfig& config) {
  const geometry::Vec2 p = rear_axle.position();
  std::vector<const Roadblock*> candidates =
      roadblocks_in_patch(map, p, config.candidate_radius_m, scenario::Layer::kRoadblock);
  for (const Roadblock* b : roadblocks_in_patch(map, p, config.candidate_radius_m,
                                                scenario::Layer::kRoadblockConnector)) {
    candidates.push_back(b);
  }
  if (candidates.empty()) {
    for (const auto* blocks : {&map.data().roadblocks, &map.data().roadblock_connectors}) {
      if (const Roadblock* b = nearest_roadblock(*blocks, p))
        candidates.push_back(map.roadblock(b->id));
    }
  }
  RoadblockCandidates out;
  if (candidates.empty()) return out;

  std::vector<const Roadblock*> on_route;
  std::vector<double> on_route_errors;
  std::vector<const Roadblock*> others;
  std::vector<double> other_errors;
  std::vector<double> block_displacement;
  for (const Roadblock* block : candidates) {
    double lane_displacement = std::numeric_limits<double>::infinity();
    for (ElementId lane_id : block->lane_ids) {
      const Lane* lane = map.lane(lane_id);
      if (lane == nullptr || lane->centerline.empty()) continue;
      const detail::NearestVertex v = detail::nearest_vertex(*lane, p);
      const double heading_error = std::abs(geometry::wrap_angle(v.heading - rear_axle.heading));
      if (v.distance < lane_displacement) lane_displacement = v.distance;
      if (heading_error < config.heading_error_threshold_rad &&
          v.distance < config.displacement_error_threshold_m) {
        // Appended once per matching lane, as tuplan does.
        if (route.contains_roadblock(block->id)) {
          on_route.push_back(block);
          on_route_errors.push_back(v.distance);
        } else {
          others.push_back(block);
          other_errors.push_back(v.distance);
        }
      }
    }
    block_displacement.push_back(lane_displacement);
  }
  if (!on_route.empty()) {
    out.best = on_route[first_argmin(on_route_errors)];
    out.candidates = on_route;
  } else if (!others.empty()) {
    out.best = others[first_argmin(other_errors)];
    out.candidates = others;
  } else {
    out.best = candidates[first_argmin(block_displacement)];
    out.candidates = candidates;
  }
  return out;
}

std::vector<const Roadblock*> roadblock_bfs(const scenario::Map& map, const Roadblock* start,
                                            const std::vector<ElementId>& targets, int max_depth,
                                            bool forward, bool* found) {
  auto path = scenario::layered_bfs<Roadblock>(
      start, max_depth,
      [&](const Roadblock* block, const auto& push) {
        for (ElementId id : forward ? block->outgoing : block->incoming) push(map.roadblock(id));
      },
      [&](const Roadblock* block, int depth) {
        return std::find(targets.begin(), targets.end(), block->id) != targets.end() &&
               depth <= max_depth;
      },
      found);
  // A backward search's path runs against the driving direction: turn it back.
  if (!forward) std::reverse(path.begin(), path.end());
  return path;
}

std::vector<const Roadblock*> remove_route_loops(const std::vector<const Roadblock*>& route,
                                                 double min_overlap_m2) {
  namespace bg = boost::geometry;
  using geometry::detail::BMultiPolygon;
  using geometry::detail::BPolygon;
  std::vector<BPolygon> seen;
  std::size_t loop_idx = 0;
  for (std::size_t idx = 0; idx < route.size() && loop_idx == 0; ++idx) {
    const Roadblock* block = route[idx];
    if (!block->is_connector || block->polygon.empty()) continue;
    const BPolygon poly = geometry::detail::to_boost(block->polygon);
    if (seen.empty()) {
      seen.push_back(poly);
      continue;
    }
    const auto box = bg::return_envelope<geometry::detail::BBox>(poly);
    for (const BPolygon& other : seen) {
      if (bg::disjoint(box, bg::return_envelope<geometry::detail::BBox>(other))) continue;
      BMultiPolygon overlap;
      bg::intersection(poly, other, overlap);
      if (bg::area(overlap) > min_overlap_m2) {
        loop_idx = idx;
        break;
      }
    }
    seen.push_back(poly);
  }
  if (loop_idx == 0) return route;
  return {route.begin(), route.begin() + static_cast<long>(loop_idx)};
}

std::vector<ElementId> correct_route(const scenario::Map& map, const geometry::Pose2& rear_axle,
                                     const PdmRoute& route, const RouteCorrectionConfig& config) {
  config.validate();
  std::vector<const Roadblock*> blocks = route.roadblocks;
  if (blocks.empty()) return {};
  const RoadblockCandidates start = current_roadblock_candidates(map, rear_axle, route, config);
  auto ids_of = [](const std::vector<const Roadblock*>& v) {
    std::vector<ElementId> out;
    out.reserve(v.size());
    for (const Roadblock* b : v) out.push_back(b->id);
    return out;
  };

  // Fix 1: the ego starts off-route.
  if (start.best != nullptr && !route.contains_roadblock(start.best->id)) {
    bool found = false;
    const std::vector<ElementId> start_ids = ids_of(start.candidates);
    std::vector<const Roadblock*> path = roadblock_bfs(
        map, blocks.front(), start_ids, config.backward_search_depth, /*forward=*/false, &found);
    if (found) {
      // The path runs from the ego's roadblock back to route[0]; prepend all but route[0].
      blocks.insert(blocks.begin(), path.begin(), path.end() - 1);
    } else {
      const std::vector<ElementId> first_ids =
          ids_of({blocks.begin(),
                  blocks.begin() + static_cast<long>(std::min<std::size_t>(3, blocks.size()))});
      path = roadblock_bfs(map, start.best, first_ids, config.forward_search_depth,
                           /*forward=*/true, &found);
      if (found) {
        const ElementId joint = path.back()->id;
        std::size_t end_idx = 0;
        for (std::size_t i = 0; i < blocks.size(); ++i) {
          if (blocks[i]->id == joint) {
            end_idx = i;
            break;
          }
        }
        std::vector<const Roadblock*> rest(blocks.begin() + static_cast<long>(end_idx) + 1,
                                           blocks.end());
        blocks = path;
        blocks.insert(blocks.end(), rest.begin(), rest.end());
      }
    }
  }

  // Fix 2: link consecutive roadblocks that are not connected.
  std::vector<std::pair<std::size_t, std::vector<const Roadblock*>>> to_insert;
  for (std::size_t i = 0; i + 1 < blocks.size(); ++i) {
    const auto& incoming = blocks[i + 1]->incoming;
    if (std::find(incoming.begin(), incoming.end(), blocks[i]->id) != incoming.end()) continue;
    bool found = false;
    const std::vector<const Roadblock*> path = roadblock_bfs(
        map, blocks[i], {blocks[i + 1]->id}, config.forward_search_depth, /*forward=*/true, &found);
    if (found && path.size() >= 3)
      to_insert.emplace_back(i, std::vector<const Roadblock*>(path.begin() + 1, path.end() - 1));
  }
  std::size_t offset = 1;
  for (const auto& [i, path] : to_insert) {
    blocks.insert(blocks.begin() + static_cast<long>(i + offset), path.begin(), path.end());
    offset += path.size();
  }

  // Fix 3: cut loops.
  blocks = remove_route_loops(blocks, config.loop_overlap_area_m2);
  return ids_of(blocks);
}

}  // namespace dplan::planners::pdm

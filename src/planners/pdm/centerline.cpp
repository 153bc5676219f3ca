#include "dplan/planners/pdm/centerline.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_map>

#include "planners/pdm/detail/lane_geometry.hpp"

namespace dplan::planners::pdm {

using geometry::Pose2;
using scenario::ElementId;
using scenario::Lane;

std::vector<Pose2> discrete_path(const Lane& lane) {
  const auto& pts = lane.centerline.points();
  std::vector<Pose2> out;
  out.reserve(pts.size());
  for (std::size_t k = 0; k < pts.size(); ++k) {
    out.push_back({pts[k].x, pts[k].y, detail::vertex_heading(lane.centerline, k)});
  }
  return out;
}

std::vector<const Lane*> dijkstra_lanes(const scenario::Map& map, const Lane& start,
                                        const std::unordered_set<ElementId>& candidates,
                                        ElementId target_roadblock, bool* found) {
  *found = false;
  // The frontier as parallel lists, so that ties resolve like Python's min over (value, index).
  std::vector<const Lane*> queue{&start};
  std::vector<double> dist{1.0};
  std::vector<int> depth{1};
  std::unordered_map<ElementId, const Lane*> parent{{start.id, nullptr}};
  std::vector<const Lane*> expanded;
  std::vector<double> expanded_dist;
  std::vector<int> expanded_depth;
  std::unordered_set<ElementId> expanded_ids;
  const Lane* end_edge = &start;

  while (!queue.empty()) {
    const auto idx = static_cast<std::size_t>(
        std::distance(dist.begin(), std::min_element(dist.begin(), dist.end())));
    const Lane* current = queue[idx];
    const double d = dist[idx];
    const int current_depth = depth[idx];
    queue.erase(queue.begin() + static_cast<long>(idx));
    dist.erase(dist.begin() + static_cast<long>(idx));
    depth.erase(depth.begin() + static_cast<long>(idx));

    if (current->roadblock_id == target_roadblock) {
      end_edge = current;
      *found = true;
      break;
    }
    expanded.push_back(current);
    expanded_dist.push_back(d);
    expanded_depth.push_back(current_depth);
    expanded_ids.insert(current->id);

    for (ElementId next_id : current->outgoing) {
      if (candidates.count(next_id) == 0) continue;
      const Lane* next = map.lane(next_id);
      if (next == nullptr) continue;
      const double alt = d + next->centerline.length();
      auto in_frontier =
          std::find_if(queue.begin(), queue.end(), [&](const Lane* l) { return l->id == next_id; });
      if (expanded_ids.count(next_id) == 0 && in_frontier == queue.end()) {
        parent[next_id] = current;
        queue.push_back(next);
        dist.push_back(alt);
        depth.push_back(current_depth + 1);
        end_edge = next;
      } else if (in_frontier != queue.end()) {
        const auto i = static_cast<std::size_t>(std::distance(queue.begin(), in_frontier));
        if (alt < dist[i]) {
          parent[next_id] = current;
          dist[i] = alt;
          depth[i] = current_depth + 1;
        }
      }
    }
  }
  if (!*found && !expanded.empty()) {
    const int max_depth = *std::max_element(expanded_depth.begin(), expanded_depth.end());
    double best = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < expanded.size(); ++i) {
      if (expanded_depth[i] == max_depth && expanded_dist[i] < best) {
        best = expanded_dist[i];
        end_edge = expanded[i];
      }
    }
  }
  std::vector<const Lane*> path{end_edge};
  for (std::size_t guard = 0; guard <= parent.size(); ++guard) {
    auto it = parent.find(path.back()->id);
    if (it == parent.end() || it->second == nullptr) break;
    path.push_back(it->second);
  }
  std::reverse(path.begin(), path.end());
  return path;
}

std::vector<Pose2> discrete_centerline(const scenario::Map& map, const PdmRoute& route,
                                       const Lane& start, int search_depth,
                                       std::vector<const Lane*>* lanes) {
  std::vector<const Lane*> plan{&start};
  if (!route.roadblocks.empty()) {
    // numpy.argmax of a boolean mask: the first match, or 0 when there is none.
    std::size_t start_idx = 0;
    for (std::size_t i = 0; i < route.roadblocks.size(); ++i) {
      if (route.roadblocks[i]->id == start.roadblock_id) {
        start_idx = i;
        break;
      }
    }
    const std::size_t end_idx = std::min(
        route.roadblocks.size(), start_idx + static_cast<std::size_t>(std::max(search_depth, 1)));
    bool found = false;
    plan = dijkstra_lanes(map, start, route.lane_ids, route.roadblocks[end_idx - 1]->id, &found);
  }
  std::vector<Pose2> out;
  for (const Lane* lane : plan) {
    const auto part = discrete_path(*lane);
    out.insert(out.end(), part.begin(), part.end());
  }
  if (lanes != nullptr) *lanes = plan;
  return out;
}

const Lane* starting_lane(const PdmRoute& route, const DrivableAreaMap& drivable,
                          const sim::EgoDynamicState& ego,
                          const scenario::VehicleParameters& vehicle) {
  const geometry::Vec2 rear = ego.rear_axle.position();
  const Lane* best = nullptr;
  double best_error = std::numeric_limits<double>::infinity();
  for (std::size_t i : drivable.intersecting(rear)) {
    const Lane* lane = route.lane(drivable.id(i));
    if (lane == nullptr || lane->centerline.empty()) continue;
    const detail::NearestVertex v = detail::nearest_vertex(*lane, rear);
    const double error = std::abs(geometry::wrap_angle(v.heading - ego.rear_axle.heading));
    if (error < best_error) {
      best_error = error;
      best = lane;
    }
  }
  if (best != nullptr) return best;

  const geometry::Vec2 center = ego.center(vehicle).position();
  const geometry::Polygon footprint = ego.footprint(vehicle).polygon();
  double closest = std::numeric_limits<double>::infinity();
  for (const Lane* lane : route.lanes) {
    if (lane->polygon.contains(center)) return lane;
    if (lane->polygon.empty()) continue;
    const double d = sim::polygon_distance(lane->polygon, footprint);
    if (d < closest) {
      closest = d;
      best = lane;
    }
  }
  return best != nullptr ? best : (route.lanes.empty() ? nullptr : route.lanes.front());
}

std::vector<PdmPath> proposal_paths(const std::vector<Pose2>& centerline,
                                    const std::vector<double>& lateral_offsets_m) {
  std::vector<PdmPath> out;
  out.reserve(lateral_offsets_m.size() + 1);
  out.emplace_back(centerline);
  for (double offset : lateral_offsets_m) out.push_back(out.front().offset(offset));
  return out;
}

}  // namespace dplan::planners::pdm

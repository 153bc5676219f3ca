#include "metrics/detail/route_objects.hpp"

#include <algorithm>
#include <limits>
#include <set>
#include <unordered_map>

#include "geometry/detail/boost_types.hpp"

namespace dplan::metrics::detail {

namespace bg = boost::geometry;
using geometry::Vec2;
using geometry::detail::BPoint;
using geometry::detail::BPolygon;
using scenario::ElementId;
using scenario::Lane;

namespace {

// get_route keeps a pose on the previous frame's connector(s) when it is this close to them.
constexpr double kStayOnConnectorM = 5.0;

using IdSet = std::set<ElementId>;

IdSet ids_of(const RouteObjects& objs) {
  IdSet out;
  for (const Lane* l : objs) out.insert(l->id);
  return out;
}

bool has_id(const RouteObjects& objs, ElementId id) {
  return std::any_of(objs.begin(), objs.end(), [id](const Lane* l) { return l->id == id; });
}

void append_unique(RouteObjects& to, const RouteObjects& from) {
  for (const Lane* l : from) {
    if (!has_id(to, l->id)) to.push_back(l);
  }
}

IdSet intersect(const IdSet& a, const IdSet& b) {
  IdSet out;
  std::set_intersection(a.begin(), a.end(), b.begin(), b.end(), std::inserter(out, out.begin()));
  return out;
}

IdSet unite(const IdSet& a, const IdSet& b) {
  IdSet out = a;
  out.insert(b.begin(), b.end());
  return out;
}

IdSet edge_ids(const RouteObjects& objs, bool outgoing) {
  IdSet out;
  for (const Lane* l : objs) {
    const auto& edges = outgoing ? l->outgoing : l->incoming;
    out.insert(edges.begin(), edges.end());
  }
  return out;
}

bool same_objects(const CornerRouteObjects& a, const CornerRouteObjects& b) { return a == b; }

}  // namespace

struct RouteQuery::Cache {
  std::unordered_map<const void*, BPolygon> polygons;

  const BPolygon* get(const void* key, const geometry::Polygon& poly) {
    if (poly.empty()) return nullptr;
    auto it = polygons.find(key);
    if (it == polygons.end()) it = polygons.emplace(key, geometry::detail::to_boost(poly)).first;
    return &it->second;
  }
};

RouteQuery::RouteQuery(const scenario::Map& map, bool fail_on_ambiguous_lane)
    : map_(map), fail_on_ambiguous_(fail_on_ambiguous_lane), cache_(std::make_unique<Cache>()) {}

RouteQuery::~RouteQuery() = default;

RouteObjects RouteQuery::current_route_objects(const Vec2& p) const {
  RouteObjects lanes = map_.lanes_containing(p, scenario::Layer::kLane);
  if (lanes.size() > 1) {
    ++ambiguous_;
    if (fail_on_ambiguous_) {
      throw AmbiguousLaneError("get_one_map_object: point (" + std::to_string(p.x) + ", " +
                               std::to_string(p.y) + ") lies in " + std::to_string(lanes.size()) +
                               " lanes");
    }
    lanes.resize(1);
  }
  if (!lanes.empty()) return lanes;
  return map_.lanes_containing(p, scenario::Layer::kLaneConnector);
}

RouteObjects RouteQuery::with_candidates(const Vec2& p, const RouteObjects& candidates) const {
  RouteObjects out;
  for (const Lane* c : candidates) {
    if (contains(*c, p)) out.push_back(c);
  }
  if (out.empty() && candidates.size() == 1) {
    for (ElementId id : candidates.front()->outgoing) {
      const Lane* next = map_.lane(id);
      if (next != nullptr && contains(*next, p)) out.push_back(next);
    }
  }
  return out;
}

bool RouteQuery::contains(const Lane& lane, const Vec2& p) const {
  const BPolygon* poly = cache_->get(&lane, lane.polygon);
  return poly != nullptr && bg::within(BPoint(p.x, p.y), *poly);
}

bool RouteQuery::contains(const scenario::Roadblock& block, const Vec2& p) const {
  const BPolygon* poly = cache_->get(&block, block.polygon);
  return poly != nullptr && bg::within(BPoint(p.x, p.y), *poly);
}

double RouteQuery::distance(const Lane& lane, const Vec2& p) const {
  const BPolygon* poly = cache_->get(&lane, lane.polygon);
  if (poly == nullptr) return std::numeric_limits<double>::infinity();
  return bg::distance(BPoint(p.x, p.y), *poly);
}

bool RouteQuery::in_intersection(const Vec2& p) const { return map_.in_intersection(p); }

std::vector<RouteObjects> get_route(const RouteQuery& query, const std::vector<Vec2>& poses) {
  std::vector<RouteObjects> route;
  route.reserve(poses.size());
  RouteObjects current;
  for (std::size_t ind = 0; ind < poses.size(); ++ind) {
    const Vec2& pose = poses[ind];
    if (!current.empty()) current = query.with_candidates(pose, current);
    if (current.empty()) {
      current = query.current_route_objects(pose);
      // A pose that slipped out of the previous connector into another connector (or into the
      // intersection) stays on the previous one while it is within 5 m of it. nuPlan tests
      // ind > 1, not ind > 0.
      if (ind > 1 && !route.back().empty() && route.back().front()->is_connector &&
          ((!current.empty() && current.front()->is_connector) ||
           (current.empty() && query.in_intersection(pose)))) {
        RouteObjects proximal;
        for (const Lane* obj : route.back()) {
          if (query.distance(*obj, pose) < kStayOnConnectorM) proximal.push_back(obj);
        }
        if (!proximal.empty()) current = proximal;
      }
    }
    route.push_back(current);
  }
  return remove_extra_lane_connectors(std::move(route));
}

std::vector<RouteObjects> remove_extra_lane_connectors(std::vector<RouteObjects> route) {
  std::reverse(route.begin(), route.end());
  for (std::size_t ind = 1; ind < route.size(); ++ind) {
    const RouteObjects current = route[ind];  // nuPlan keeps the list it started with
    if (current.size() <= 1) continue;
    const RouteObjects& later = route[ind - 1];
    // Cull to the later frame's objects when they are a subset (an empty later frame is a
    // subset too, so the candidates collapse to nothing: nuPlan's all([]) is True).
    if (current.size() > later.size()) {
      const IdSet ids = ids_of(current);
      if (std::all_of(later.begin(), later.end(),
                      [&ids](const Lane* l) { return ids.count(l->id) > 0; })) {
        route[ind] = later;
      }
    }
    // Then keep the connectors leading into the lane the ego ends up in.
    if (!later.empty() && !later.front()->is_connector) {
      const auto& incoming = later.front()->incoming;
      RouteObjects keep;
      for (const Lane* obj : current) {
        if (std::find(incoming.begin(), incoming.end(), obj->id) != incoming.end())
          keep.push_back(obj);
      }
      if (!keep.empty()) route[ind] = keep;
    }
  }
  std::reverse(route.begin(), route.end());
  return route;
}

std::vector<RouteObjects> get_route_simplified(const std::vector<RouteObjects>& route) {
  std::vector<RouteObjects> out;
  auto first =
      std::find_if(route.begin(), route.end(), [](const RouteObjects& r) { return !r.empty(); });
  if (first == route.end()) return out;
  out.push_back(*first);
  for (auto it = first + 1; it != route.end(); ++it) {
    bool repeated = false;
    for (const Lane* prev : out.back()) repeated = repeated || has_id(*it, prev->id);
    if (!it->empty() && !repeated) out.push_back(*it);
  }
  return out;
}

std::vector<CornerRouteObjects> extract_corners_route(
    const RouteQuery& query, const std::vector<std::array<Vec2, 4>>& corners) {
  std::vector<CornerRouteObjects> out;
  out.reserve(corners.size());
  RouteObjects candidates;
  for (std::size_t ind = 0; ind < corners.size(); ++ind) {
    CornerRouteObjects frame;
    RouteObjects next_candidates;
    for (std::size_t k = 0; k < 4; ++k) {
      RouteObjects objs;
      if (!candidates.empty()) objs = query.with_candidates(corners[ind][k], candidates);
      if (objs.empty()) {
        objs = query.current_route_objects(corners[ind][k]);
        // nuPlan's quirk: on frame 1 (not 0) a map query also feeds this frame's candidates.
        if (ind == 1) append_unique(candidates, objs);
      }
      append_unique(next_candidates, objs);
      frame[k] = std::move(objs);
    }
    out.push_back(std::move(frame));
    candidates = std::move(next_candidates);
  }
  return out;
}

std::optional<std::vector<ElementId>> common_or_connected(const CornerRouteObjects& corners) {
  const bool all_empty =
      std::all_of(corners.begin(), corners.end(), [](const auto& c) { return c.empty(); });
  if (all_empty) return std::vector<ElementId>{};
  const bool any_empty =
      std::any_of(corners.begin(), corners.end(), [](const auto& c) { return c.empty(); });
  if (any_empty) return std::nullopt;

  const auto& [fl, rl, rr, fr] = corners;
  const IdSet fl_ids = ids_of(fl), rl_ids = ids_of(rl), rr_ids = ids_of(rr), fr_ids = ids_of(fr);
  const IdSet common = intersect(intersect(fl_ids, rl_ids), intersect(rr_ids, fr_ids));
  if (!common.empty()) return std::vector<ElementId>(common.begin(), common.end());

  // Connected: a rear corner in the other rear corner's object or one of its outgoing edges,
  // and each front corner (or an incoming edge of it) in the opposite rear corner's object or
  // outgoing edges.
  const IdSet rr_or_out = unite(rr_ids, edge_ids(rr, true));
  const IdSet rl_or_out = unite(rl_ids, edge_ids(rl, true));
  const IdSet rear = unite(intersect(rl_ids, rr_or_out), intersect(rr_ids, rl_or_out));
  if (rear.empty()) return std::nullopt;
  const IdSet fl_rr = intersect(unite(fl_ids, edge_ids(fl, false)), rr_or_out);
  const IdSet fr_rl = intersect(unite(fr_ids, edge_ids(fr, false)), rl_or_out);
  const IdSet connected = intersect(fl_rr, fr_rl);
  if (connected.empty()) return std::nullopt;
  return std::vector<ElementId>(connected.begin(), connected.end());
}

std::vector<std::optional<std::vector<ElementId>>> common_or_connected_history(
    const std::vector<CornerRouteObjects>& corners) {
  std::vector<std::optional<std::vector<ElementId>>> out;
  out.reserve(corners.size());
  for (std::size_t i = 0; i < corners.size(); ++i) {
    if (i == 0 || !same_objects(corners[i], corners[i - 1])) {
      out.push_back(common_or_connected(corners[i]));
    } else {
      out.push_back(out.back());
    }
  }
  return out;
}

std::vector<RouteBlock> route_blocks(const std::vector<RouteObjects>& simplified,
                                     const scenario::Map& map) {
  std::vector<RouteBlock> out;
  std::optional<ElementId> previous;
  for (const RouteObjects& objs : simplified) {
    if (objs.empty()) continue;
    const Lane* lane = objs.front();
    const scenario::Roadblock* block = map.roadblock(lane->roadblock_id);
    const ElementId key = block != nullptr ? block->id : lane->id;
    if (previous && *previous == key) continue;
    previous = key;
    out.push_back({key, block, lane});
  }
  return out;
}

double project_distance(const geometry::Polyline& line, const Vec2& p) {
  return line.empty() ? 0.0 : line.project(p).s;
}

namespace {

// The roadblock polygon; without one, any of its lanes; without a roadblock, the lane itself.
bool block_contains(const RouteQuery& query, const RouteBlock& b, const Vec2& p) {
  if (b.block != nullptr) {
    if (!b.block->polygon.empty()) return query.contains(*b.block, p);
    return std::any_of(b.block->lane_ids.begin(), b.block->lane_ids.end(), [&](ElementId id) {
      const Lane* lane = query.map().lane(id);
      return lane != nullptr && query.contains(*lane, p);
    });
  }
  return query.contains(*b.lane, p);
}

Vec2 first_point(const RouteBlock& b) {
  return b.lane->centerline.empty() ? Vec2{} : b.lane->centerline.front();
}
Vec2 last_point(const RouteBlock& b) {
  return b.lane->centerline.empty() ? Vec2{} : b.lane->centerline.back();
}
const geometry::Polyline& baseline(const RouteBlock& b) { return b.lane->centerline; }

}  // namespace

std::vector<double> progress_along_route(const RouteQuery& query,
                                         const std::vector<RouteBlock>& blocks,
                                         const std::vector<Vec2>& poses) {
  std::vector<double> progress;
  if (poses.empty() || blocks.empty()) return progress;
  progress.reserve(poses.size());
  progress.push_back(0.0);
  std::size_t current = 0;
  double prev_distance = project_distance(baseline(blocks[current]), poses[0]);
  for (std::size_t i = 1; i < poses.size(); ++i) {
    const Vec2& pose = poses[i];
    if (block_contains(query, blocks[current], pose)) {
      const double d = project_distance(baseline(blocks[current]), pose);
      progress.push_back(d - prev_distance);
      prev_distance = d;
      continue;
    }
    // Walk the later blocks until one contains the pose; the skipped ones contribute the
    // stretch of their baseline between the neighbours' end and start points.
    double multi_block = 0.0;
    double skipped_progress = 0.0;
    std::optional<std::size_t> skipped;
    std::size_t next = current + 1;
    while (next < blocks.size()) {
      if (block_contains(query, blocks[next], pose)) {
        const double in_previous = baseline(blocks[current]).length() - prev_distance;
        const Vec2 prev_last = last_point(blocks[current]);
        current = next;
        const double d = project_distance(baseline(blocks[current]), pose);
        const double last_d = project_distance(baseline(blocks[current]), prev_last);
        multi_block = in_previous + (d - last_d) + skipped_progress;
        prev_distance = d;
        break;
      }
      if (next + 1 >= blocks.size()) break;
      const Vec2 prev_last = skipped ? last_point(blocks[*skipped]) : last_point(blocks[current]);
      skipped = next;
      const double skipped_d = project_distance(baseline(blocks[*skipped]), prev_last);
      next = next + 1;
      const double next_first_d =
          project_distance(baseline(blocks[*skipped]), first_point(blocks[next]));
      skipped_progress += next_first_d - skipped_d;
    }
    progress.push_back(multi_block);
  }
  return progress;
}

}  // namespace dplan::metrics::detail

#include "io/nuplan/assembly.hpp"

namespace dplan::io::nuplan {

std::vector<Vec2> shifted(const std::vector<Vec2>& pts, const Vec2& origin) {
  std::vector<Vec2> out;
  out.reserve(pts.size());
  for (const Vec2& p : pts) out.push_back(p - origin);
  return out;
}

Polygon shifted(const Polygon& p, const Vec2& origin) {
  Polygon out;
  out.outer = shifted(p.outer, origin);
  for (const auto& h : p.holes) out.holes.push_back(shifted(h, origin));
  return out;
}

bool near_path(const geometry::Aabb& b, const PathSamples& path, double r) {
  return b.valid() && b.max.x >= path.bounds.min.x - r && b.min.x <= path.bounds.max.x + r &&
         b.max.y >= path.bounds.min.y - r && b.min.y <= path.bounds.max.y + r;
}

bool polygon_near(const Polygon& poly, const PathSamples& path, double r) {
  if (poly.empty() || !near_path(poly.bounds(), path, r)) return false;
  return std::any_of(path.points.begin(), path.points.end(),
                     [&](const Vec2& p) { return poly.distance(p) <= r; });
}

bool line_near(const std::vector<Vec2>& pts, const PathSamples& path, double r) {
  if (pts.empty()) return false;
  geometry::Aabb b{pts.front(), pts.front()};
  for (const Vec2& p : pts) {
    b.min = {std::min(b.min.x, p.x), std::min(b.min.y, p.y)};
    b.max = {std::max(b.max.x, p.x), std::max(b.max.y, p.y)};
  }
  if (!near_path(b, path, r)) return false;
  const Polyline line(pts);
  return std::any_of(path.points.begin(), path.points.end(),
                     [&](const Vec2& p) { return line.project(p).distance <= r; });
}

std::vector<Vec2> oriented(std::vector<Vec2> b, const std::vector<Vec2>& center) {
  if (b.size() < 2 || center.size() < 2) return b;
  const double same =
      geometry::distance(b.front(), center.front()) + geometry::distance(b.back(), center.back());
  const double flip =
      geometry::distance(b.front(), center.back()) + geometry::distance(b.back(), center.front());
  if (flip < same) std::reverse(b.begin(), b.end());
  return b;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

double lane_width(const scenario::Lane& l, double fallback) {
  if (l.left_boundary.size() >= 2 && l.right_boundary.size() >= 2) {
    std::vector<double> w;
    for (const Vec2& p : l.centerline.points()) {
      w.push_back(l.left_boundary.project(p).distance + l.right_boundary.project(p).distance);
    }
    const double m = median(w);
    if (m > 0.0) return m;
  }
  if (!l.polygon.empty() && l.centerline.length() > 0.0)
    return l.polygon.area() / l.centerline.length();
  return fallback;
}

Polygon offset_polygon(const std::vector<Vec2>& center, double half_width) {
  std::vector<Vec2> left, right;
  for (std::size_t i = 0; i < center.size(); ++i) {
    const Vec2 a = center[i == 0 ? 0 : i - 1];
    const Vec2 b = center[i + 1 < center.size() ? i + 1 : i];
    const Vec2 n = (b - a).normalized().left_normal();
    left.push_back(center[i] + n * half_width);
    right.push_back(center[i] - n * half_width);
  }
  return geometry::polygon_from_boundaries(left, right).normalized();
}

std::vector<ElementId> expert_lanes(const scenario::Map& map, const scenario::EgoTrack& ego,
                                    std::size_t from, const std::unordered_set<ElementId>& route) {
  std::vector<ElementId> out;
  const scenario::Lane* prev = nullptr;
  for (std::size_t s = from; s < ego.states.size(); ++s) {
    const scenario::EgoState& e = ego.states[s];
    if (!e.valid) continue;
    const Vec2 p{e.x, e.y};
    auto cands = map.lanes_containing(p, scenario::Layer::kLane);
    for (const auto* c : map.lanes_containing(p, scenario::Layer::kLaneConnector))
      cands.push_back(c);
    if (cands.empty()) continue;
    if (prev != nullptr && std::find(cands.begin(), cands.end(), prev) != cands.end()) continue;
    const scenario::Lane* best = nullptr;
    std::tuple<int, int, double> best_key{2, 2, 1e9};
    for (const scenario::Lane* c : cands) {
      const bool successor =
          prev != nullptr &&
          std::find(prev->outgoing.begin(), prev->outgoing.end(), c->id) != prev->outgoing.end();
      const bool on_route = route.count(c->roadblock_id) != 0;
      double dh = geometry::kPi;
      if (c->centerline.size() >= 2) {
        dh = std::abs(
            geometry::angle_diff(c->centerline.heading_at(c->centerline.project(p).s), e.heading));
      }
      const std::tuple<int, int, double> key{successor ? 0 : 1, on_route ? 0 : 1, dh};
      if (key < best_key) {
        best_key = key;
        best = c;
      }
    }
    out.push_back(best->id);
    prev = best;
  }
  return out;
}

// The entries of `key` in one of the index's maps; none when it has no entry.
template <class V>
const std::vector<V>& entries(const std::unordered_map<Fid, std::vector<V>>& map, Fid key) {
  static const std::vector<V> none;
  const auto it = map.find(key);
  return it == map.end() ? none : it->second;
}

namespace {

// crop_map's steps: which elements lie near the path, then each layer's elements in the local
// frame, their links restricted to what was kept.
struct MapCropper {
  const RawMap& raw;
  const RawMapIndex& index;
  const PathSamples& path;
  double radius;
  Vec2 origin;
  double default_lane_width_m;
  ImportReport& report;
  const std::string& file;
  const std::string& scenario_id;

  MapCropper(const RawMap& raw_map, const RawMapIndex& map_index, const PathSamples& samples,
             double radius_m, Vec2 frame_origin, double default_width_m, ImportReport& out,
             const std::string& file_name, const std::string& id)
      : raw(raw_map),
        index(map_index),
        path(samples),
        radius(radius_m),
        origin(frame_origin),
        default_lane_width_m(default_width_m),
        report(out),
        file(file_name),
        scenario_id(id) {}

  std::unordered_set<Fid> kept_lanes, kept_conns, kept_blocks, kept_rbcs, kept_stops, kept_inters;
  scenario::MapData md;

  void select() {
    std::size_t lanes_without_baseline = 0;
    for (const GLane& l : raw.lanes) {
      const auto bl = raw.lane_baselines.find(l.fid);
      if (bl == raw.lane_baselines.end()) {
        if (polygon_near(l.polygon, path, radius)) ++lanes_without_baseline;
        continue;
      }
      if (l.polygon.empty() ? line_near(bl->second.points, path, radius)
                            : polygon_near(l.polygon, path, radius)) {
        kept_lanes.insert(l.fid);
      }
    }
    if (lanes_without_baseline > 0) {
      report.skip(file, scenario_id,
                  fmt::format("{} lanes have no baseline path (their centerline); left out",
                              lanes_without_baseline));
    }
    for (const GConnector& c : raw.connectors) {
      const auto bl = raw.connector_baselines.find(c.fid);
      const auto& pts = bl != raw.connector_baselines.end() ? bl->second.points : c.line;
      if (pts.size() >= 2 && line_near(pts, path, radius)) kept_conns.insert(c.fid);
    }
    for (const GBlock& b : raw.roadblocks) {
      if (polygon_near(b.polygon, path, radius)) kept_blocks.insert(b.fid);
    }
    for (const GBlock& b : raw.roadblock_connectors) {
      if (polygon_near(b.polygon, path, radius)) kept_rbcs.insert(b.fid);
    }
    for (const GStop& s : raw.stop_lines) {
      if (polygon_near(s.polygon, path, radius)) kept_stops.insert(s.fid);
    }
    for (const GArea& a : raw.intersections) {
      if (std::any_of(a.parts.begin(), a.parts.end(),
                      [&](const Polygon& p) { return polygon_near(p, path, radius); })) {
        kept_inters.insert(a.fid);
      }
    }
  }

  void add_boundaries(scenario::Lane& lane, std::optional<Fid> left, std::optional<Fid> right,
                      const std::vector<Vec2>& center_global) const {
    for (auto [fid, target] :
         {std::pair{left, &lane.left_boundary}, std::pair{right, &lane.right_boundary}}) {
      if (!fid) continue;
      auto it = raw.boundaries.find(*fid);
      if (it == raw.boundaries.end() || it->second.size() < 2) continue;
      *target = Polyline(shifted(oriented(it->second, center_global), origin));
    }
  }

  void add_lanes() {
    const IdMap& ids = raw.ids;
    for (const GLane& g : raw.lanes) {
      if (kept_lanes.count(g.fid) == 0) continue;
      const auto& center = raw.lane_baselines.at(g.fid).points;
      scenario::Lane l;
      l.id = ids.id(kLanes, g.fid);
      l.source_id = std::to_string(g.fid);
      l.type = scenario::LaneType::kSurfaceStreet;
      l.centerline = Polyline(shifted(center, origin));
      add_boundaries(l, g.left, g.right, center);
      l.polygon = shifted(g.polygon, origin);
      if (l.polygon.empty() && l.left_boundary.size() >= 2 && l.right_boundary.size() >= 2) {
        l.polygon =
            geometry::polygon_from_boundaries(l.left_boundary.points(), l.right_boundary.points())
                .normalized();
      }
      l.width_m = lane_width(l, default_lane_width_m);
      if (g.speed && *g.speed > 0.0) l.speed_limit_mps = *g.speed;
      if (g.group) l.roadblock_id = ids.id(kRoadblocks, *g.group);
      // Topology is explicit: a lane's outgoing connectors leave it (exit_lane_fid), its
      // incoming ones enter it (entry_lane_fid); devkit lane.py.
      for (const GConnector* c : entries(index.conn_by_entry, g.fid))
        l.incoming.push_back(ids.id(kConnectors, c->fid));
      for (const GConnector* c : entries(index.conn_by_exit, g.fid))
        l.outgoing.push_back(ids.id(kConnectors, c->fid));
      if (g.group && g.index) {
        for (const GLane* o : entries(index.lanes_by_group, *g.group)) {
          if (!o->index || kept_lanes.count(o->fid) == 0) continue;
          if (*o->index == *g.index - 1) l.left_neighbor = ids.id(kLanes, o->fid);
          if (*o->index == *g.index + 1) l.right_neighbor = ids.id(kLanes, o->fid);
        }
      }
      md.lanes.push_back(std::move(l));
    }
  }

  void add_connectors() {
    const IdMap& ids = raw.ids;
    std::size_t inferred_polygons = 0;
    for (const GConnector& g : raw.connectors) {
      if (kept_conns.count(g.fid) == 0) continue;
      const auto bl = raw.connector_baselines.find(g.fid);
      const bool own_line = bl == raw.connector_baselines.end();
      const auto& center = own_line ? g.line : bl->second.points;
      if (own_line) {
        report.infer(file, scenario_id,
                     fmt::format("lane connector {}: no baseline path; its own LINESTRING is the "
                                 "centerline",
                                 g.fid));
      }
      scenario::Lane l;
      l.id = ids.id(kConnectors, g.fid);
      l.source_id = std::to_string(g.fid);
      l.is_connector = true;
      l.type = scenario::LaneType::kSurfaceStreet;
      l.centerline = Polyline(shifted(center, origin));
      const auto poly = raw.connector_polygons.find(g.fid);
      if (poly != raw.connector_polygons.end()) {
        add_boundaries(l, poly->second.left, poly->second.right, center);
        l.polygon = shifted(poly->second.polygon, origin);
      }
      if (l.polygon.empty()) {
        ++inferred_polygons;
        l.polygon = l.left_boundary.size() >= 2 && l.right_boundary.size() >= 2
                        ? geometry::polygon_from_boundaries(l.left_boundary.points(),
                                                            l.right_boundary.points())
                              .normalized()
                        : offset_polygon(l.centerline.points(), 0.5 * default_lane_width_m);
      }
      l.width_m = lane_width(l, default_lane_width_m);
      if (g.speed && *g.speed > 0.0) l.speed_limit_mps = *g.speed;
      if (g.group) l.roadblock_id = ids.id(kRoadblockConnectors, *g.group);
      // exit_lane_fid is the lane the connector leaves (its incoming edge), entry_lane_fid the
      // lane it enters (its outgoing edge).
      if (g.exit_lane) l.incoming.push_back(ids.id(kLanes, *g.exit_lane));
      if (g.entry_lane) l.outgoing.push_back(ids.id(kLanes, *g.entry_lane));
      if (!g.stop_lines.empty() || index.signalised.count(g.fid) != 0)
        l.traffic_light_link = std::to_string(g.fid);
      for (Fid s : g.stop_lines) {
        if (kept_stops.count(s) != 0) l.stop_line_ids.push_back(ids.id(kStopLines, s));
      }
      md.lane_connectors.push_back(std::move(l));
    }
    if (inferred_polygons > 0) {
      report.infer(file, scenario_id,
                   fmt::format("{} lane connectors have no scaled-width polygon; built from their "
                               "boundaries or centerline",
                               inferred_polygons));
    }
  }

  void add_roadblocks() {
    const IdMap& ids = raw.ids;
    for (const GBlock& g : raw.roadblocks) {
      if (kept_blocks.count(g.fid) == 0) continue;
      scenario::Roadblock b;
      b.id = ids.id(kRoadblocks, g.fid);
      b.source_id = std::to_string(g.fid);
      b.polygon = shifted(g.polygon, origin);
      std::vector<const GLane*> members = entries(index.lanes_by_group, g.fid);
      std::sort(members.begin(), members.end(), [](const GLane* a, const GLane* c) {
        return std::make_pair(a->index.value_or(0), a->fid) <
               std::make_pair(c->index.value_or(0), c->fid);
      });
      for (const GLane* l : members) b.lane_ids.push_back(ids.id(kLanes, l->fid));
      for (const GBlock* c : entries(index.rbc_by_to, g.fid))
        b.incoming.push_back(ids.id(kRoadblockConnectors, c->fid));
      for (const GBlock* c : entries(index.rbc_by_from, g.fid))
        b.outgoing.push_back(ids.id(kRoadblockConnectors, c->fid));
      md.roadblocks.push_back(std::move(b));
    }
    for (const GBlock& g : raw.roadblock_connectors) {
      if (kept_rbcs.count(g.fid) == 0) continue;
      scenario::Roadblock b;
      b.id = ids.id(kRoadblockConnectors, g.fid);
      b.source_id = std::to_string(g.fid);
      b.is_connector = true;
      b.polygon = shifted(g.polygon, origin);
      std::vector<const GConnector*> members = entries(index.conn_by_group, g.fid);
      std::sort(members.begin(), members.end(),
                [](const GConnector* a, const GConnector* c) { return a->fid < c->fid; });
      for (const GConnector* c : members) b.lane_ids.push_back(ids.id(kConnectors, c->fid));
      if (g.from) b.incoming.push_back(ids.id(kRoadblocks, *g.from));
      if (g.to) b.outgoing.push_back(ids.id(kRoadblocks, *g.to));
      if (g.intersection && kept_inters.count(*g.intersection) != 0) {
        b.intersection_id = ids.id(kIntersections, *g.intersection);
      }
      md.roadblock_connectors.push_back(std::move(b));
    }
  }

  void add_stop_lines_and_intersections() {
    const IdMap& ids = raw.ids;
    for (const GStop& g : raw.stop_lines) {
      if (kept_stops.count(g.fid) == 0) continue;
      scenario::StopLine s;
      s.id = ids.id(kStopLines, g.fid);
      s.source_id = std::to_string(g.fid);
      s.type = g.type;
      s.polygon = shifted(g.polygon, origin);
      std::set<ElementId> lanes;
      for (Fid f : g.lanes) {
        if (kept_lanes.count(f) != 0) lanes.insert(ids.id(kLanes, f));
      }
      for (Fid c : g.connectors) {
        if (kept_conns.count(c) != 0) lanes.insert(ids.id(kConnectors, c));
      }
      for (Fid c : entries(index.conns_by_stop, g.fid)) {
        if (kept_conns.count(c) != 0) lanes.insert(ids.id(kConnectors, c));
      }
      s.lane_ids.assign(lanes.begin(), lanes.end());
      md.stop_lines.push_back(std::move(s));
    }
    for (const GArea& g : raw.intersections) {
      if (kept_inters.count(g.fid) == 0) continue;
      scenario::Intersection x;
      x.id = ids.id(kIntersections, g.fid);
      x.source_id = std::to_string(g.fid);
      x.type = g.type >= 0 && g.type <= 5 ? static_cast<scenario::IntersectionType>(g.type)
                                          : scenario::IntersectionType::kDefault;
      x.polygon = shifted(
          *std::max_element(g.parts.begin(), g.parts.end(),
                            [](const Polygon& a, const Polygon& b) { return a.area() < b.area(); }),
          origin);
      md.intersections.push_back(std::move(x));
    }
  }

  // Crosswalks, the drivable area (road segments, intersections, generic drivable areas and
  // car parks: every part of a multi-polygon near the path; the parts share the element's id)
  // and the boundaries as road lines.
  void add_areas_and_lines() {
    const IdMap& ids = raw.ids;
    for (const GArea& g : raw.crosswalks) {
      for (const Polygon& p : g.parts) {
        if (!polygon_near(p, path, radius)) continue;
        md.crosswalks.push_back(
            {ids.id(kCrosswalks, g.fid), std::to_string(g.fid), shifted(p, origin)});
      }
    }
    auto drivable = [&](const std::vector<GArea>& areas, MapLayer layer, const char* kind) {
      for (const GArea& g : areas) {
        for (const Polygon& p : g.parts) {
          if (!polygon_near(p, path, radius)) continue;
          md.drivable_areas.push_back(
              {ids.id(layer, g.fid), std::to_string(g.fid), kind, shifted(p, origin)});
        }
      }
    };
    drivable(raw.road_segments, kRoadSegments, "road_segment");
    drivable(raw.intersections, kIntersections, "intersection");
    drivable(raw.generic_areas, kGenericAreas, "generic_drivable_area");
    drivable(raw.carparks, kCarparks, "carpark");
    for (const auto& [fid, pts] : raw.boundaries) {
      if (pts.size() < 2 || !line_near(pts, path, radius)) continue;
      md.road_lines.push_back({ids.id(kBoundaries, fid), std::to_string(fid),
                               scenario::RoadLineType::kUnknown, Polyline(shifted(pts, origin))});
    }
    std::sort(md.road_lines.begin(), md.road_lines.end(),
              [](const scenario::RoadLine& a, const scenario::RoadLine& b) { return a.id < b.id; });
  }
};

}  // namespace

scenario::MapData crop_map(const RawMap& raw, const RawMapIndex& index, const PathSamples& path,
                           double radius, Vec2 origin, double default_lane_width_m,
                           ImportReport& report, const std::string& file,
                           const std::string& scenario_id) {
  MapCropper c(raw, index, path, radius, origin, default_lane_width_m, report, file, scenario_id);
  c.select();
  c.add_lanes();
  c.add_connectors();
  c.add_roadblocks();
  c.add_stop_lines_and_intersections();
  c.add_areas_and_lines();
  return std::move(c.md);
}

}  // namespace dplan::io::nuplan

#include "world/detail/world_map.hpp"

#include <algorithm>
#include <boost/geometry.hpp>
#include <boost/geometry/index/rtree.hpp>
#include <cmath>
#include <set>
#include <unordered_map>
#include <unordered_set>

#include "dplan/geometry/polygon.hpp"
#include "dplan/geometry/polyline.hpp"

namespace dplan::world::detail {

namespace bg = boost::geometry;
namespace bgi = boost::geometry::index;
using geometry::Polygon;
using geometry::Polyline;
using scenario::kNoId;

namespace {

using BPoint = bg::model::point<double, 2, bg::cs::cartesian>;
using BBox = bg::model::box<BPoint>;
enum Kind : int { kLaneKind = 0, kConnectorKind = 1, kCrosswalkKind = 2, kIntersectionKind = 3 };
using Value = std::pair<BBox, std::pair<int, int>>;

BBox bounds_of(const std::vector<Vec2>& pts) {
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  for (const Vec2& p : pts) {
    x0 = std::min(x0, p.x);
    y0 = std::min(y0, p.y);
    x1 = std::max(x1, p.x);
    y1 = std::max(y1, p.y);
  }
  return {BPoint(x0, y0), BPoint(x1, y1)};
}

Polygon band(const std::vector<Vec2>& center, double width) {
  return geometry::polygon_from_boundaries(geometry::offset_polyline(center, 0.5 * width),
                                           geometry::offset_polyline(center, -0.5 * width))
      .normalized();
}

std::vector<Vec2> shifted(const std::vector<Vec2>& pts, const Vec2& o) {
  std::vector<Vec2> out;
  out.reserve(pts.size());
  for (const Vec2& p : pts) out.push_back(p - o);
  return out;
}
Polyline shifted(const Polyline& l, const Vec2& o) {
  return l.empty() ? Polyline() : Polyline(shifted(l.points(), o));
}
Polygon shifted(const Polygon& p, const Vec2& o) {
  Polygon out;
  out.outer = shifted(p.outer, o);
  for (const auto& h : p.holes) out.holes.push_back(shifted(h, o));
  return out;
}

void keep_known(std::vector<ElementId>& ids, const std::unordered_set<ElementId>& kept) {
  ids.erase(std::remove_if(ids.begin(), ids.end(), [&](ElementId i) { return kept.count(i) == 0; }),
            ids.end());
}

}  // namespace

struct WorldMap::Index {
  bgi::rtree<Value, bgi::quadratic<16>> tree;
  std::unordered_map<ElementId, std::pair<int, int>> where;  // id -> (kind, index)
};

// The constructor's steps. Ids come first (lanes, connectors, roadblocks, roadblock connectors,
// stop lines, intersections, crosswalks, drivable areas), so references are filled in one pass.
struct WorldMap::Build {
  const RoadNetwork& net;
  WorldMap& m;
  scenario::MapData& data;
  ElementId next = 1;
  std::vector<int> lane_edge;  // SUMO lane -> its edge (car lanes of normal edges), else -1
  std::vector<int> conns;      // connections between two such lanes
  std::map<std::pair<int, int>, std::vector<int>> rbc_members;  // (from edge, to edge) -> conns
  std::map<int, ElementId> stop_of_lane;                        // signalised approach lanes
  std::map<std::string, std::vector<int>> junction_conns;
  std::map<std::string, ElementId> intersection_of;
  std::unordered_map<ElementId, std::size_t> lane_pos;  // element id -> index in data.lanes
  std::unordered_map<ElementId, std::size_t> conn_pos;  // ... in data.lane_connectors

  Build(const RoadNetwork& network, WorldMap& map) : net(network), m(map), data(map.data_) {}

  void assign_ids() {
    m.lane_element_.assign(net.lanes.size(), kNoId);
    m.connection_element_.assign(net.connections.size(), kNoId);
    m.edge_roadblock_.assign(net.edges.size(), kNoId);
    lane_edge.assign(net.lanes.size(), -1);
    for (std::size_t e = 0; e < net.edges.size(); ++e) {
      for (int l : net.edges[e].car_lanes) lane_edge[l] = static_cast<int>(e);
    }
    for (std::size_t i = 0; i < net.lanes.size(); ++i) {
      if (lane_edge[i] >= 0) m.lane_element_[i] = next++;
    }
    for (std::size_t c = 0; c < net.connections.size(); ++c) {
      const auto& sc = net.connections[c];
      if (m.lane_element_[sc.from_lane] == kNoId || m.lane_element_[sc.to_lane] == kNoId) continue;
      m.connection_element_[c] = next++;
      m.connector_connection_[m.connection_element_[c]] = static_cast<int>(c);
      conns.push_back(static_cast<int>(c));
      for (int k : sc.chain) {
        if (m.lane_element_[k] == kNoId) m.lane_element_[k] = m.connection_element_[c];
      }
    }
    for (std::size_t e = 0; e < net.edges.size(); ++e) m.edge_roadblock_[e] = next++;
    for (int c : conns) {
      const auto& sc = net.connections[c];
      rbc_members[{lane_edge[sc.from_lane], lane_edge[sc.to_lane]}].push_back(c);
    }
    for (const auto& [key, members] : rbc_members) m.edge_pair_rbc_[key] = next++;
    for (int c : conns) {
      if (net.connections[c].tls >= 0 && !stop_of_lane.count(net.connections[c].from_lane))
        stop_of_lane[net.connections[c].from_lane] = 0;
    }
    for (auto& [lane, id] : stop_of_lane) id = next++;
    for (int c : conns) {
      if (!net.connections[c].junction.empty())
        junction_conns[net.connections[c].junction].push_back(c);
    }
    for (const auto& [j, members] : junction_conns) {
      const int ji = net.junction_index.count(j) ? net.junction_index.at(j) : -1;
      if (ji < 0 || net.junctions[ji].shape.size() < 3) continue;
      intersection_of[j] = next++;
    }
  }

  void add_lanes() {
    for (std::size_t e = 0; e < net.edges.size(); ++e) {
      const auto& lanes = net.edges[e].car_lanes;
      for (std::size_t k = 0; k < lanes.size(); ++k) {
        const SumoLane& sl = net.lanes[lanes[k]];
        scenario::Lane l;
        l.id = m.lane_element_[lanes[k]];
        l.source_id = sl.id;
        l.type = sl.speed_mps >= 22.0 ? scenario::LaneType::kFreeway
                                      : scenario::LaneType::kSurfaceStreet;
        l.centerline = Polyline(sl.shape);
        l.left_boundary = Polyline(geometry::offset_polyline(sl.shape, 0.5 * sl.width_m));
        l.right_boundary = Polyline(geometry::offset_polyline(sl.shape, -0.5 * sl.width_m));
        l.polygon =
            geometry::polygon_from_boundaries(l.left_boundary.points(), l.right_boundary.points())
                .normalized();
        l.width_m = sl.width_m;
        l.speed_limit_mps = sl.speed_mps;
        l.roadblock_id = m.edge_roadblock_[e];
        if (k + 1 < lanes.size()) l.left_neighbor = m.lane_element_[lanes[k + 1]];
        if (k > 0) l.right_neighbor = m.lane_element_[lanes[k - 1]];
        data.lanes.push_back(std::move(l));
      }
    }
    for (std::size_t i = 0; i < data.lanes.size(); ++i) lane_pos[data.lanes[i].id] = i;
  }

  void add_connectors() {
    for (int c : conns) {
      const SumoConnection& sc = net.connections[c];
      scenario::Lane l;
      l.id = m.connection_element_[c];
      l.source_id = sc.chain.empty() ? net.lanes[sc.from_lane].id + "->" + net.lanes[sc.to_lane].id
                                     : net.lanes[sc.chain.front()].id;
      l.is_connector = true;
      l.type = scenario::LaneType::kSurfaceStreet;
      l.centerline = Polyline(sc.shape);
      l.left_boundary = Polyline(geometry::offset_polyline(sc.shape, 0.5 * sc.width_m));
      l.right_boundary = Polyline(geometry::offset_polyline(sc.shape, -0.5 * sc.width_m));
      l.polygon =
          geometry::polygon_from_boundaries(l.left_boundary.points(), l.right_boundary.points())
              .normalized();
      l.width_m = sc.width_m;
      l.speed_limit_mps = sc.speed_mps;
      l.roadblock_id = m.edge_pair_rbc_.at({lane_edge[sc.from_lane], lane_edge[sc.to_lane]});
      l.incoming = {m.lane_element_[sc.from_lane]};
      l.outgoing = {m.lane_element_[sc.to_lane]};
      if (sc.tls >= 0) {
        l.traffic_light_link = net.tls[sc.tls] + ":" + std::to_string(sc.link_index);
        l.stop_line_ids = {stop_of_lane.at(sc.from_lane)};
      }
      data.lanes[lane_pos.at(l.incoming[0])].outgoing.push_back(l.id);
      data.lanes[lane_pos.at(l.outgoing[0])].incoming.push_back(l.id);
      data.lane_connectors.push_back(std::move(l));
    }
    for (std::size_t i = 0; i < data.lane_connectors.size(); ++i)
      conn_pos[data.lane_connectors[i].id] = i;
  }

  void add_roadblocks() {
    for (std::size_t e = 0; e < net.edges.size(); ++e) {
      const auto& lanes = net.edges[e].car_lanes;
      scenario::Roadblock b;
      b.id = m.edge_roadblock_[e];
      b.source_id = net.edges[e].id;
      for (auto it = lanes.rbegin(); it != lanes.rend(); ++it)
        b.lane_ids.push_back(m.lane_element_[*it]);
      const auto& left = data.lanes[lane_pos.at(m.lane_element_[lanes.back()])].left_boundary;
      const auto& right = data.lanes[lane_pos.at(m.lane_element_[lanes.front()])].right_boundary;
      b.polygon = geometry::polygon_from_boundaries(left.points(), right.points()).normalized();
      for (const auto& [key, id] : m.edge_pair_rbc_) {
        if (key.first == static_cast<int>(e)) b.outgoing.push_back(id);
        if (key.second == static_cast<int>(e)) b.incoming.push_back(id);
      }
      data.roadblocks.push_back(std::move(b));
    }
  }

  void add_roadblock_connectors() {
    for (const auto& [key, members] : rbc_members) {
      scenario::Roadblock b;
      b.id = m.edge_pair_rbc_.at(key);
      b.source_id = net.edges[key.first].id + "->" + net.edges[key.second].id;
      b.is_connector = true;
      std::vector<Polygon> polys;
      for (int c : members) {
        b.lane_ids.push_back(m.connection_element_[c]);
        polys.push_back(data.lane_connectors[conn_pos.at(m.connection_element_[c])].polygon);
      }
      std::sort(b.lane_ids.begin(), b.lane_ids.end());
      b.incoming = {m.edge_roadblock_[key.first]};
      b.outgoing = {m.edge_roadblock_[key.second]};
      const std::string& j = net.connections[members.front()].junction;
      if (auto it = intersection_of.find(j); it != intersection_of.end())
        b.intersection_id = it->second;
      if (polys.size() == 1) {
        b.polygon = polys.front();
      } else {
        auto parts = geometry::polygon_union(polys);
        if (!parts.empty()) {
          b.polygon = *std::max_element(
              parts.begin(), parts.end(),
              [](const Polygon& a, const Polygon& c) { return a.area() < c.area(); });
        }
      }
      data.roadblock_connectors.push_back(std::move(b));
    }
  }

  // Stop lines: the last metre of each signalised approach lane.
  void add_stop_lines() {
    for (const auto& [lane, id] : stop_of_lane) {
      const scenario::Lane& l = data.lanes[lane_pos.at(m.lane_element_[lane])];
      scenario::StopLine s;
      s.id = id;
      s.source_id = net.lanes[lane].id;
      s.type = scenario::StopLineType::kTrafficLight;
      const double len = l.centerline.length();
      const Polyline piece = l.centerline.slice(std::max(0.0, len - 1.0), len);
      s.polygon = band(piece.points(), l.width_m);
      for (ElementId c : l.outgoing) {
        const auto& conn = data.lane_connectors[conn_pos.at(c)];
        if (!conn.traffic_light_link.empty()) s.lane_ids.push_back(c);
      }
      data.stop_lines.push_back(std::move(s));
    }
  }

  // Intersections (and the same junction areas as drivable area), then crosswalks.
  void add_intersections_and_crosswalks() {
    for (const auto& [j, id] : intersection_of) {
      const auto& members = junction_conns.at(j);
      scenario::Intersection x;
      x.id = id;
      x.source_id = j;
      std::set<int> from_edges, to_edges;
      bool signalised = false;
      for (int c : members) {
        from_edges.insert(lane_edge[net.connections[c].from_lane]);
        to_edges.insert(lane_edge[net.connections[c].to_lane]);
        signalised = signalised || net.connections[c].tls >= 0;
      }
      x.type = signalised ? scenario::IntersectionType::kTrafficLight
               : from_edges.size() == 1 && to_edges.size() == 1
                   ? scenario::IntersectionType::kPassThrough
                   : scenario::IntersectionType::kDefault;
      Polygon p;
      p.outer = net.junctions[net.junction_index.at(j)].shape;
      x.polygon = p.normalized();
      data.intersections.push_back(x);
    }
    for (const auto& x : data.intersections) {
      data.drivable_areas.push_back({next++, x.source_id, "intersection", x.polygon});
    }
    for (const auto& sl : net.lanes) {
      if (!sl.crossing || sl.shape.size() < 2) continue;
      data.crosswalks.push_back({next++, sl.id, band(sl.shape, sl.width_m)});
    }
  }

  // The spatial index for cropping.
  void index() const {
    Index& ix = *m.index_;
    for (std::size_t i = 0; i < data.lanes.size(); ++i) {
      ix.tree.insert({bounds_of(data.lanes[i].centerline.points()), {kLaneKind, int(i)}});
      ix.where[data.lanes[i].id] = {kLaneKind, int(i)};
    }
    for (std::size_t i = 0; i < data.lane_connectors.size(); ++i) {
      ix.tree.insert(
          {bounds_of(data.lane_connectors[i].centerline.points()), {kConnectorKind, int(i)}});
      ix.where[data.lane_connectors[i].id] = {kConnectorKind, int(i)};
    }
    for (std::size_t i = 0; i < data.crosswalks.size(); ++i) {
      if (!data.crosswalks[i].polygon.empty())
        ix.tree.insert({bounds_of(data.crosswalks[i].polygon.outer), {kCrosswalkKind, int(i)}});
    }
    for (std::size_t i = 0; i < data.intersections.size(); ++i) {
      if (!data.intersections[i].polygon.empty())
        ix.tree.insert(
            {bounds_of(data.intersections[i].polygon.outer), {kIntersectionKind, int(i)}});
    }
  }
};

WorldMap::WorldMap(const RoadNetwork& net, const std::string& name)
    : index_(std::make_unique<Index>()) {
  data_.name = name;
  Build b(net, *this);
  b.assign_ids();
  b.add_lanes();
  b.add_connectors();
  b.add_roadblocks();
  b.add_roadblock_connectors();
  b.add_stop_lines();
  b.add_intersections_and_crosswalks();
  b.index();
}

WorldMap::~WorldMap() = default;

ElementId WorldMap::roadblock_connector(int from_edge, int to_edge) const {
  auto it = edge_pair_rbc_.find({from_edge, to_edge});
  return it == edge_pair_rbc_.end() ? kNoId : it->second;
}

int WorldMap::connection_of(ElementId id) const {
  auto it = connector_connection_.find(id);
  return it == connector_connection_.end() ? -1 : it->second;
}

scenario::MapData WorldMap::crop(const std::vector<Vec2>& path, double radius_m,
                                 const std::vector<ElementId>& route, const Vec2& origin) const {
  std::vector<char> lane_keep(data_.lanes.size(), 0), conn_keep(data_.lane_connectors.size(), 0),
      cw_keep(data_.crosswalks.size(), 0), ix_keep(data_.intersections.size(), 0);
  std::vector<Value> hits;
  for (const Vec2& p : path) {
    hits.clear();
    const BBox q(BPoint(p.x - radius_m, p.y - radius_m), BPoint(p.x + radius_m, p.y + radius_m));
    index_->tree.query(bgi::intersects(q), std::back_inserter(hits));
    for (const auto& [box, what] : hits) {
      const auto [kind, i] = what;
      switch (kind) {
        case kLaneKind:
          if (!lane_keep[i] && data_.lanes[i].centerline.project(p).distance <= radius_m)
            lane_keep[i] = 1;
          break;
        case kConnectorKind:
          if (!conn_keep[i] && data_.lane_connectors[i].centerline.project(p).distance <= radius_m)
            conn_keep[i] = 1;
          break;
        case kCrosswalkKind:
          if (!cw_keep[i] && data_.crosswalks[i].polygon.distance(p) <= radius_m) cw_keep[i] = 1;
          break;
        case kIntersectionKind:
          if (!ix_keep[i] && data_.intersections[i].polygon.distance(p) <= radius_m) ix_keep[i] = 1;
          break;
      }
    }
  }
  std::unordered_set<ElementId> kept;
  for (std::size_t i = 0; i < lane_keep.size(); ++i)
    if (lane_keep[i]) kept.insert(data_.lanes[i].id);
  for (std::size_t i = 0; i < conn_keep.size(); ++i)
    if (conn_keep[i]) kept.insert(data_.lane_connectors[i].id);
  // Whole roadblocks and roadblock connectors, and the route's.
  std::unordered_set<ElementId> route_set(route.begin(), route.end());
  std::unordered_set<ElementId> blocks;
  auto take_block = [&](const scenario::Roadblock& b) {
    blocks.insert(b.id);
    for (ElementId l : b.lane_ids) kept.insert(l);
  };
  for (const auto& b : data_.roadblocks) {
    bool any = route_set.count(b.id) != 0;
    for (ElementId l : b.lane_ids) any = any || kept.count(l) != 0;
    if (any) take_block(b);
  }
  for (const auto& b : data_.roadblock_connectors) {
    bool any = route_set.count(b.id) != 0;
    for (ElementId l : b.lane_ids) any = any || kept.count(l) != 0;
    if (any) take_block(b);
  }
  for (const auto& b : data_.roadblock_connectors) {
    if (blocks.count(b.id) && b.intersection_id != kNoId) {
      for (std::size_t i = 0; i < data_.intersections.size(); ++i)
        if (data_.intersections[i].id == b.intersection_id) ix_keep[i] = 1;
    }
  }

  scenario::MapData out;
  out.name = data_.name;
  std::unordered_set<ElementId> all = kept;
  for (ElementId b : blocks) all.insert(b);
  for (const auto& s : data_.stop_lines) {
    for (ElementId l : s.lane_ids) {
      if (kept.count(l)) {
        all.insert(s.id);
        break;
      }
    }
  }
  for (std::size_t i = 0; i < data_.intersections.size(); ++i)
    if (ix_keep[i]) all.insert(data_.intersections[i].id);

  auto copy_lane = [&](const scenario::Lane& src) {
    scenario::Lane l = src;
    l.centerline = shifted(src.centerline, origin);
    l.left_boundary = shifted(src.left_boundary, origin);
    l.right_boundary = shifted(src.right_boundary, origin);
    l.polygon = shifted(src.polygon, origin);
    keep_known(l.incoming, all);
    keep_known(l.outgoing, all);
    keep_known(l.stop_line_ids, all);
    if (!all.count(l.left_neighbor)) l.left_neighbor = kNoId;
    if (!all.count(l.right_neighbor)) l.right_neighbor = kNoId;
    if (!all.count(l.roadblock_id)) l.roadblock_id = kNoId;
    return l;
  };
  for (const auto& l : data_.lanes)
    if (kept.count(l.id)) out.lanes.push_back(copy_lane(l));
  for (const auto& l : data_.lane_connectors)
    if (kept.count(l.id)) out.lane_connectors.push_back(copy_lane(l));
  auto copy_block = [&](const scenario::Roadblock& src) {
    scenario::Roadblock b = src;
    b.polygon = shifted(src.polygon, origin);
    keep_known(b.lane_ids, all);
    keep_known(b.incoming, all);
    keep_known(b.outgoing, all);
    if (!all.count(b.intersection_id)) b.intersection_id = kNoId;
    return b;
  };
  for (const auto& b : data_.roadblocks)
    if (blocks.count(b.id)) out.roadblocks.push_back(copy_block(b));
  for (const auto& b : data_.roadblock_connectors)
    if (blocks.count(b.id)) out.roadblock_connectors.push_back(copy_block(b));
  for (const auto& s : data_.stop_lines) {
    if (!all.count(s.id)) continue;
    scenario::StopLine c = s;
    c.polygon = shifted(s.polygon, origin);
    keep_known(c.lane_ids, all);
    out.stop_lines.push_back(std::move(c));
  }
  std::unordered_set<std::string> ix_names;
  for (std::size_t i = 0; i < data_.intersections.size(); ++i) {
    if (!ix_keep[i]) continue;
    scenario::Intersection x = data_.intersections[i];
    x.polygon = shifted(x.polygon, origin);
    ix_names.insert(x.source_id);
    out.intersections.push_back(std::move(x));
  }
  for (const auto& d : data_.drivable_areas) {
    if (!ix_names.count(d.source_id)) continue;
    scenario::DrivableArea a = d;
    a.polygon = shifted(d.polygon, origin);
    out.drivable_areas.push_back(std::move(a));
  }
  for (std::size_t i = 0; i < data_.crosswalks.size(); ++i) {
    if (!cw_keep[i]) continue;
    scenario::Crosswalk c = data_.crosswalks[i];
    c.polygon = shifted(c.polygon, origin);
    out.crosswalks.push_back(std::move(c));
  }
  return out;
}

}  // namespace dplan::world::detail

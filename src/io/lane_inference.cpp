#include "io/lane_inference.hpp"

#include <algorithm>
#include <boost/geometry/index/rtree.hpp>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <set>

#include "dplan/geometry/box.hpp"
#include "dplan/geometry/polyline.hpp"
#include "dplan/scenario/map.hpp"
#include "geometry/detail/boost_types.hpp"

namespace dplan::io {

namespace bgi = boost::geometry::index;
using geometry::Polygon;
using geometry::Polyline;
using geometry::Vec2;
using geometry::detail::BBox;
using geometry::detail::BPoint;
using geometry::detail::BSegment;
using scenario::ElementId;
using scenario::kNoId;
using scenario::Lane;

namespace {

using SegmentTree = bgi::rtree<std::pair<BBox, std::pair<Vec2, Vec2>>, bgi::quadratic<16>>;
using PointTree = bgi::rtree<std::pair<BPoint, std::size_t>, bgi::quadratic<16>>;

// Unit normals (left) at each vertex: the mean of the adjacent segment directions.
std::vector<Vec2> vertex_normals(const std::vector<Vec2>& pts) {
  const std::size_t n = pts.size();
  std::vector<Vec2> out(n);
  for (std::size_t i = 0; i < n; ++i) {
    Vec2 d;
    if (i > 0) d += (pts[i] - pts[i - 1]).normalized();
    if (i + 1 < n) d += (pts[i + 1] - pts[i]).normalized();
    if (d.squared_norm() < 1e-12 && i + 1 < n) d = pts[i + 1] - pts[i];
    out[i] = d.normalized().left_normal();
  }
  return out;
}

// Ray p + t*dir (t in [t_min, t_max]) against segment ab: the parameter t of the hit or +inf.
double ray_hit(const Vec2& p, const Vec2& dir, const Vec2& a, const Vec2& b, double t_min,
               double t_max) {
  const Vec2 e = b - a;
  const double denom = dir.cross(e);
  if (std::abs(denom) < 1e-12) return std::numeric_limits<double>::infinity();
  const Vec2 ap = a - p;
  const double t = ap.cross(e) / denom;
  const double u = ap.cross(dir) / denom;
  if (t < t_min || t > t_max || u < 0.0 || u > 1.0) return std::numeric_limits<double>::infinity();
  return t;
}

double cast(const SegmentTree& tree, const Vec2& p, const Vec2& dir, double t_min, double t_max) {
  if (tree.empty()) return std::numeric_limits<double>::infinity();
  const Vec2 q = p + dir * t_max;
  const BBox box(BPoint(std::min(p.x, q.x), std::min(p.y, q.y)),
                 BPoint(std::max(p.x, q.x), std::max(p.y, q.y)));
  double best = std::numeric_limits<double>::infinity();
  for (auto it = tree.qbegin(bgi::intersects(box)); it != tree.qend(); ++it) {
    best = std::min(best, ray_hit(p, dir, it->second.first, it->second.second, t_min, t_max));
  }
  return best;
}

SegmentTree segment_tree(const std::vector<std::vector<Vec2>>& lines) {
  std::vector<std::pair<BBox, std::pair<Vec2, Vec2>>> values;
  for (const auto& line : lines) {
    for (std::size_t k = 0; k + 1 < line.size(); ++k) {
      const Vec2& a = line[k];
      const Vec2& b = line[k + 1];
      values.emplace_back(BBox(BPoint(std::min(a.x, b.x), std::min(a.y, b.y)),
                               BPoint(std::max(a.x, b.x), std::max(a.y, b.y))),
                          std::make_pair(a, b));
    }
  }
  return {values.begin(), values.end()};
}

// Median filter over a window of 5, so that one stray hit does not notch the lane.
std::vector<double> median5(const std::vector<double>& v) {
  std::vector<double> out(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) {
    const std::size_t lo = i >= 2 ? i - 2 : 0;
    const std::size_t hi = std::min(v.size(), i + 3);
    std::vector<double> w(v.begin() + static_cast<long>(lo), v.begin() + static_cast<long>(hi));
    std::nth_element(w.begin(), w.begin() + static_cast<long>(w.size() / 2), w.end());
    out[i] = w[w.size() / 2];
  }
  return out;
}

// Offsets beyond the local radius of curvature on the inside of a bend fold the offset line
// over itself; keep each inner offset below 90 % of that radius (radius ~ segment length / turn).
void clamp_inner_offsets(const std::vector<Vec2>& pts, std::vector<double>& left,
                         std::vector<double>& right) {
  for (std::size_t i = 1; i + 1 < pts.size(); ++i) {
    const Vec2 a = pts[i] - pts[i - 1];
    const Vec2 b = pts[i + 1] - pts[i];
    const double turn = geometry::angle_diff(b.angle(), a.angle());
    if (std::abs(turn) < 1e-6) continue;
    const double radius = 0.5 * (a.norm() + b.norm()) / std::abs(turn);
    std::vector<double>& inner = turn > 0 ? left : right;
    inner[i] = std::min(inner[i], 0.9 * radius);
  }
}

// The lane area: the polygon between the boundaries, repaired if it self-intersects (tight
// curves with wide lanes) by uniting per-segment quads.
Polygon lane_area(const std::vector<Vec2>& left, const std::vector<Vec2>& right) {
  Polygon poly = geometry::polygon_from_boundaries(left, right);
  if (poly.empty() || poly.is_valid()) return poly;
  std::vector<Polygon> quads;
  for (std::size_t k = 0; k + 1 < left.size(); ++k) {
    Polygon q = geometry::polygon_from_boundaries({left[k], left[k + 1]}, {right[k], right[k + 1]});
    if (!q.empty()) quads.push_back(q.normalized());
  }
  auto parts = geometry::polygon_union(quads);
  if (parts.empty()) return poly;
  std::size_t best = 0;
  for (std::size_t i = 1; i < parts.size(); ++i) {
    if (parts[i].area() > parts[best].area()) best = i;
  }
  return parts[best];
}

struct UnionFind {
  std::vector<std::size_t> parent;
  explicit UnionFind(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  std::size_t find(std::size_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(std::size_t a, std::size_t b) {
    a = find(a);
    b = find(b);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  }
};

double start_heading(const Polyline& l) { return l.heading_at(0.0); }
double end_heading(const Polyline& l) { return l.heading_at(l.length()); }

Polygon stop_line_polygon(const geometry::Pose2& at, double width) {
  geometry::OrientedBox box{at.advanced(0.25), 0.5, std::max(width, 1.0)};
  return box.polygon();
}

// The area of a group of parallel lanes, ordered left to right: between the leftmost lane's left
// boundary and the rightmost lane's right boundary; the convex hull of all lane polygons when
// that outline is not a valid polygon.
Polygon group_area(const std::vector<const Lane*>& lanes_left_to_right) {
  if (lanes_left_to_right.size() == 1) return lanes_left_to_right.front()->polygon;
  Polygon outline =
      geometry::polygon_from_boundaries(lanes_left_to_right.front()->left_boundary.points(),
                                        lanes_left_to_right.back()->right_boundary.points());
  if (!outline.empty() && outline.is_valid()) return outline;
  std::vector<Vec2> pts;
  for (const Lane* l : lanes_left_to_right)
    pts.insert(pts.end(), l->polygon.outer.begin(), l->polygon.outer.end());
  return geometry::convex_hull(pts);
}

scenario::RoadLineType canonical(scenario::RoadLineType t) { return t; }

struct Work {
  const RawLane* raw;
  Polyline center;
  ElementId id = kNoId;
  bool connector = false;
  std::vector<std::size_t> succ;
  std::vector<std::size_t> pred;
  std::size_t left = SIZE_MAX;
  std::size_t right = SIZE_MAX;
  std::vector<double> wl;
  std::vector<double> wr;
  std::vector<double> road_l;  // distance to the road edge (the drivable surface), >= wl
  std::vector<double> road_r;
  bool signalised = false;
};

// One lane-inference run over a raw map: the steps of infer_map, each reading what the
// steps before it left in these fields.
struct Inference {
  Inference(const RawMap& raw_map, const LaneInferenceOptions& options)
      : raw(raw_map), opt(options) {}

  const RawMap& raw;
  const LaneInferenceOptions& opt;
  InferredMap out;
  std::vector<Work> lanes;
  std::unordered_map<std::string, std::size_t> by_source;
  ElementId next_id = 1;  // non-lane elements are numbered after the largest lane id
  std::vector<Lane> built;
  std::vector<ElementId> block_of;
  std::vector<scenario::Roadblock> blocks;
  std::unordered_map<ElementId, std::size_t> block_index;

  ElementId new_id() { return next_id++; }
  void clean_centerlines();      // 1. clean centerlines, assign ids
  void topology();               // 2. topology
  void connectors();             // 3. connectors
  void widths_and_boundaries();  // 4. widths and boundaries
  void neighbours();             // 5. neighbours (lanes only)
  void lanes_into_map();         // 6. lanes into MapData
  void roadblocks();             // 7. roadblocks
  void intersections();          // 8. intersections: clusters of overlapping connectors
  void stop_lines();             // 9. stop lines
  void areas_and_lines();        // 10. areas and lines
};

// 1. clean centerlines, assign ids
void Inference::clean_centerlines() {
  for (const RawLane& rl : raw.lanes) {
    auto pts = geometry::remove_duplicate_points(rl.centerline, 1e-3);
    if (pts.size() < 2) {
      out.dropped_lanes.emplace_back(
          rl.source_id, pts.empty() ? "lane has no points" : "lane has a single point");
      continue;
    }
    if (by_source.count(rl.source_id) != 0) {
      out.dropped_lanes.emplace_back(rl.source_id, "duplicate lane id");
      continue;
    }
    by_source[rl.source_id] = lanes.size();
    Work w;
    w.raw = &rl;
    w.center = Polyline(std::move(pts));
    lanes.push_back(std::move(w));
  }
  // Keep integer source ids as element ids when they are unique; otherwise number from 1.
  bool numeric = true;
  std::set<ElementId> used;
  for (const Work& w : lanes) {
    const std::string& s = w.raw->source_id;
    if (s.empty() || s.size() > 15 || !std::all_of(s.begin(), s.end(), ::isdigit) ||
        !used.insert(std::stoll(s)).second) {
      numeric = false;
      break;
    }
  }
  next_id = 1;
  for (Work& w : lanes) {
    w.id = numeric ? std::stoll(w.raw->source_id) : next_id++;
    next_id = std::max(next_id, w.id + 1);
  }
  // Non-lane elements are numbered after the largest lane id.
}

// 2. topology
void Inference::topology() {
  std::set<std::pair<std::size_t, std::size_t>> edges;
  for (std::size_t i = 0; i < lanes.size(); ++i) {
    if (!lanes[i].raw->has_topology) continue;
    for (const auto& s : lanes[i].raw->exit_lanes) {
      auto it = by_source.find(s);
      if (it != by_source.end() && it->second != i) edges.insert({i, it->second});
    }
    for (const auto& s : lanes[i].raw->entry_lanes) {
      auto it = by_source.find(s);
      if (it != by_source.end() && it->second != i) edges.insert({it->second, i});
    }
  }
  {
    // Endpoint proximity and heading for lanes whose source gives no topology.
    std::vector<std::pair<BPoint, std::size_t>> starts;
    for (std::size_t i = 0; i < lanes.size(); ++i) {
      starts.emplace_back(BPoint(lanes[i].center.front().x, lanes[i].center.front().y), i);
    }
    PointTree tree(starts.begin(), starts.end());
    const double tol = opt.endpoint_tolerance_m;
    for (std::size_t i = 0; i < lanes.size(); ++i) {
      const Vec2 e = lanes[i].center.back();
      const double he = end_heading(lanes[i].center);
      const BBox box(BPoint(e.x - tol, e.y - tol), BPoint(e.x + tol, e.y + tol));
      for (auto it = tree.qbegin(bgi::intersects(box)); it != tree.qend(); ++it) {
        const std::size_t j = it->second;
        if (j == i) continue;
        if (lanes[i].raw->has_topology && lanes[j].raw->has_topology) continue;
        if (geometry::distance(e, lanes[j].center.front()) > tol) continue;
        if (std::abs(geometry::angle_diff(start_heading(lanes[j].center), he)) >
            opt.max_connection_angle_rad) {
          continue;
        }
        edges.insert({i, j});
      }
    }
  }
  for (const auto& [a, b] : edges) {
    lanes[a].succ.push_back(b);
    lanes[b].pred.push_back(a);
  }
}

// 3. connectors
void Inference::connectors() {
  std::set<std::string> signalised(raw.signalised_lanes.begin(), raw.signalised_lanes.end());
  for (Work& w : lanes) w.signalised = signalised.count(w.raw->source_id) != 0;
  for (Work& w : lanes) {
    if (w.raw->is_connector) {
      w.connector = *w.raw->is_connector;
      continue;
    }
    bool branch = false;
    for (std::size_t p : w.pred) branch = branch || lanes[p].succ.size() >= 2;
    for (std::size_t s : w.succ) branch = branch || lanes[s].pred.size() >= 2;
    w.connector =
        w.signalised || (branch && w.center.length() <= opt.max_branch_connector_length_m);
  }
}

// 4. widths and boundaries
void Inference::widths_and_boundaries() {
  std::vector<std::vector<Vec2>> line_pts;
  for (const RawRoadLine& l : raw.road_lines) {
    if (l.points.size() >= 2) line_pts.push_back(l.points);
  }
  const SegmentTree lines = segment_tree(line_pts);
  std::vector<std::vector<Vec2>> edge_pts;
  for (const RawRoadLine& l : raw.road_lines) {
    if (l.points.size() >= 2 && (l.type == scenario::RoadLineType::kRoadEdge ||
                                 l.type == scenario::RoadLineType::kMedian)) {
      edge_pts.push_back(l.points);
    }
  }
  const SegmentTree road_edges = segment_tree(edge_pts);
  const double def_half = 0.5 * opt.default_lane_width_m;
  const double t_min = 0.3;
  for (Work& w : lanes) {
    const auto& pts = w.center.points();
    const auto normals = vertex_normals(pts);
    const std::size_t n = pts.size();
    w.wl.assign(n, 0.0);
    w.wr.assign(n, 0.0);
    // Given widths (ScenarioNet Waymo) win; a given polygon (nuScenes) is the next best bound.
    const bool given = w.raw->left_width_m.size() == w.raw->centerline.size() &&
                       w.raw->right_width_m.size() == w.raw->centerline.size() &&
                       w.raw->centerline.size() == n;
    SegmentTree own_outline;
    if (!w.raw->polygon.empty()) {
      auto ring = w.raw->polygon.outer;
      ring.push_back(ring.front());
      own_outline = segment_tree({ring});
    }
    for (std::size_t i = 0; i < n; ++i) {
      double l = given ? w.raw->left_width_m[i] : 0.0;
      double r = given ? w.raw->right_width_m[i] : 0.0;
      if (!(l > 0.0)) {
        l = !own_outline.empty()
                ? cast(own_outline, pts[i], normals[i], 0.05, 3 * opt.max_half_width_m)
                : cast(lines, pts[i], normals[i], t_min, opt.max_half_width_m);
      }
      if (!(r > 0.0)) {
        r = !own_outline.empty()
                ? cast(own_outline, pts[i], -normals[i], 0.05, 3 * opt.max_half_width_m)
                : cast(lines, pts[i], -normals[i], t_min, opt.max_half_width_m);
      }
      w.wl[i] = std::isfinite(l) ? std::clamp(l, opt.min_half_width_m, 3 * opt.max_half_width_m)
                                 : def_half;
      w.wr[i] = std::isfinite(r) ? std::clamp(r, opt.min_half_width_m, 3 * opt.max_half_width_m)
                                 : def_half;
    }
    if (!given) {
      w.wl = median5(w.wl);
      w.wr = median5(w.wr);
    }
    // The road surface reaches the nearest road edge (kerb or median) within road_reach_m:
    // shoulders, parking strips and turning areas are drivable though no lane covers them.
    w.road_l = w.wl;
    w.road_r = w.wr;
    if (!road_edges.empty()) {
      std::vector<double> el(n);
      std::vector<double> er(n);
      for (std::size_t i = 0; i < n; ++i) {
        const double l = cast(road_edges, pts[i], normals[i], t_min, opt.road_reach_m);
        const double r = cast(road_edges, pts[i], -normals[i], t_min, opt.road_reach_m);
        el[i] = std::isfinite(l) ? std::max(l, w.wl[i]) : w.wl[i];
        er[i] = std::isfinite(r) ? std::max(r, w.wr[i]) : w.wr[i];
      }
      w.road_l = median5(el);
      w.road_r = median5(er);
    }
  }
}

// 5. neighbours (lanes only)
void Inference::neighbours() {
  {
    scenario::MapData probe;
    for (const Work& w : lanes) {
      Lane l;
      l.id = w.id;
      l.is_connector = w.connector;
      l.centerline = w.center;
      (w.connector ? probe.lane_connectors : probe.lanes).push_back(std::move(l));
    }
    const scenario::Map index(std::move(probe));
    std::unordered_map<ElementId, std::size_t> by_id;
    for (std::size_t i = 0; i < lanes.size(); ++i) by_id[lanes[i].id] = i;
    for (std::size_t i = 0; i < lanes.size(); ++i) {
      Work& w = lanes[i];
      if (w.connector) continue;
      if (w.raw->has_topology &&
          (!w.raw->left_neighbors.empty() || !w.raw->right_neighbors.empty())) {
        auto pick = [&](const std::vector<std::string>& ids) {
          for (const auto& s : ids) {
            auto it = by_source.find(s);
            if (it != by_source.end() && !lanes[it->second].connector) return it->second;
          }
          return SIZE_MAX;
        };
        w.left = pick(w.raw->left_neighbors);
        w.right = pick(w.raw->right_neighbors);
        continue;
      }
      const double mid = 0.5 * w.center.length();
      const geometry::Pose2 pose = w.center.pose_at(mid);
      double best_left = std::numeric_limits<double>::infinity();
      double best_right = best_left;
      for (const auto& m : index.lanes_near(pose.position(), 6.0, false)) {
        const std::size_t j = by_id.at(m.lane->id);
        if (j == i) continue;
        const double h = m.lane->centerline.heading_at(m.s_m);
        if (std::abs(geometry::angle_diff(h, pose.heading)) > 0.5) continue;
        if (m.s_m <= 0.0 || m.s_m >= m.lane->centerline.length()) continue;  // not alongside
        const Vec2 local = pose.to_local(m.lane->centerline.point_at(m.s_m));
        if (std::abs(local.y) < 2.0 || std::abs(local.y) > 6.0) continue;
        if (local.y > 0 && local.y < best_left) {
          best_left = local.y;
          w.left = j;
        } else if (local.y < 0 && -local.y < best_right) {
          best_right = -local.y;
          w.right = j;
        }
      }
    }
  }
}

// 6. lanes into MapData
void Inference::lanes_into_map() {
  built = std::vector<Lane>(lanes.size());
  for (std::size_t i = 0; i < lanes.size(); ++i) {
    const Work& w = lanes[i];
    Lane& l = built[i];
    l.id = w.id;
    l.source_id = w.raw->source_id;
    l.is_connector = w.connector;
    l.type = w.raw->type;
    l.centerline = w.center;
    l.speed_limit_mps = w.raw->speed_limit_mps;
    const auto& pts = w.center.points();
    const auto normals = vertex_normals(pts);
    std::vector<Vec2> left(pts.size());
    std::vector<Vec2> right(pts.size());
    std::vector<double> widths(pts.size());
    for (std::size_t k = 0; k < pts.size(); ++k) {
      left[k] = pts[k] + normals[k] * w.wl[k];
      right[k] = pts[k] - normals[k] * w.wr[k];
      widths[k] = w.wl[k] + w.wr[k];
    }
    std::nth_element(widths.begin(), widths.begin() + static_cast<long>(widths.size() / 2),
                     widths.end());
    l.width_m = widths[widths.size() / 2];
    l.polygon = !w.raw->polygon.empty() ? w.raw->polygon.normalized() : lane_area(left, right);
    l.left_boundary = Polyline(std::move(left));
    l.right_boundary = Polyline(std::move(right));
    for (std::size_t p : w.pred) l.incoming.push_back(lanes[p].id);
    for (std::size_t s : w.succ) l.outgoing.push_back(lanes[s].id);
    if (w.left != SIZE_MAX) l.left_neighbor = lanes[w.left].id;
    if (w.right != SIZE_MAX) l.right_neighbor = lanes[w.right].id;
    if (w.signalised) l.traffic_light_link = "signal:" + w.raw->source_id;
    out.lane_ids[w.raw->source_id] = w.id;
  }
}

// 7. roadblocks
void Inference::roadblocks() {
  UnionFind uf(lanes.size());
  for (std::size_t i = 0; i < lanes.size(); ++i) {
    if (lanes[i].connector) continue;
    for (std::size_t j : {lanes[i].left, lanes[i].right}) {
      if (j == SIZE_MAX || lanes[j].connector) continue;
      // Only lanes that run alongside each other over (nearly) their whole length.
      const Polyline& a = lanes[i].center;
      const Polyline& b = lanes[j].center;
      const double s0 = a.project(b.front()).s;
      const double s1 = a.project(b.back()).s;
      const double slack = std::max(5.0, 0.15 * a.length());
      if (s0 <= slack && s1 >= a.length() - slack) uf.unite(i, j);
    }
  }
  // Connectors group by (roadblock they leave, roadblock they enter), like nuPlan's lane group
  // connectors.
  std::map<std::pair<std::size_t, std::size_t>, std::size_t> connector_groups;
  for (std::size_t i = 0; i < lanes.size(); ++i) {
    if (!lanes[i].connector) continue;
    const std::size_t from = lanes[i].pred.empty() ? SIZE_MAX : uf.find(lanes[i].pred.front());
    const std::size_t to = lanes[i].succ.empty() ? SIZE_MAX : uf.find(lanes[i].succ.front());
    if (from == SIZE_MAX || to == SIZE_MAX) continue;  // dangling connectors stay alone
    auto [it, inserted] = connector_groups.try_emplace({from, to}, i);
    if (!inserted) uf.unite(it->second, i);
  }
  std::map<std::size_t, std::vector<std::size_t>> groups;
  for (std::size_t i = 0; i < lanes.size(); ++i) groups[uf.find(i)].push_back(i);
  block_of.assign(lanes.size(), kNoId);
  for (auto& [root, members] : groups) {
    scenario::Roadblock b;
    b.id = new_id();
    b.is_connector = lanes[members.front()].connector;
    // Left to right: sort by lateral offset from the first member's middle.
    const geometry::Pose2 ref =
        lanes[members.front()].center.pose_at(0.5 * lanes[members.front()].center.length());
    std::sort(members.begin(), members.end(), [&](std::size_t x, std::size_t y) {
      const double lx =
          ref.to_local(lanes[x].center.point_at(lanes[x].center.project(ref.position()).s)).y;
      const double ly =
          ref.to_local(lanes[y].center.point_at(lanes[y].center.project(ref.position()).s)).y;
      return lx > ly;
    });
    std::vector<const Lane*> parts;
    for (std::size_t m : members) {
      b.lane_ids.push_back(lanes[m].id);
      parts.push_back(&built[m]);
      block_of[m] = b.id;
    }
    b.polygon = group_area(parts);
    b.source_id = lanes[members.front()].raw->source_id;
    blocks.push_back(std::move(b));
  }
  for (std::size_t k = 0; k < blocks.size(); ++k) block_index[blocks[k].id] = k;
  for (std::size_t i = 0; i < lanes.size(); ++i) {
    built[i].roadblock_id = block_of[i];
    auto& b = blocks[block_index[block_of[i]]];
    for (std::size_t s : lanes[i].succ) {
      if (block_of[s] != b.id &&
          std::find(b.outgoing.begin(), b.outgoing.end(), block_of[s]) == b.outgoing.end()) {
        b.outgoing.push_back(block_of[s]);
      }
    }
    for (std::size_t p : lanes[i].pred) {
      if (block_of[p] != b.id &&
          std::find(b.incoming.begin(), b.incoming.end(), block_of[p]) == b.incoming.end()) {
        b.incoming.push_back(block_of[p]);
      }
    }
  }
}

// 8. intersections: clusters of overlapping connectors
void Inference::intersections() {
  {
    std::vector<std::size_t> conn;
    for (std::size_t i = 0; i < lanes.size(); ++i) {
      if (lanes[i].connector && !built[i].polygon.empty()) conn.push_back(i);
    }
    UnionFind cuf(conn.size());
    std::vector<std::pair<BBox, std::size_t>> boxes;
    for (std::size_t k = 0; k < conn.size(); ++k) {
      const auto b = built[conn[k]].polygon.bounds();
      boxes.emplace_back(BBox(BPoint(b.min.x, b.min.y), BPoint(b.max.x, b.max.y)), k);
    }
    bgi::rtree<std::pair<BBox, std::size_t>, bgi::quadratic<16>> tree(boxes.begin(), boxes.end());
    for (std::size_t k = 0; k < conn.size(); ++k) {
      for (auto it = tree.qbegin(bgi::intersects(boxes[k].first)); it != tree.qend(); ++it) {
        if (it->second > k && built[conn[k]].polygon.intersects(built[conn[it->second]].polygon)) {
          cuf.unite(k, it->second);
        }
      }
    }
    std::map<std::size_t, std::vector<std::size_t>> clusters;
    for (std::size_t k = 0; k < conn.size(); ++k) clusters[cuf.find(k)].push_back(conn[k]);
    for (const auto& [root, members] : clusters) {
      // A lone connector of a lane split is a branch, not a junction.
      scenario::Intersection x;
      x.id = new_id();
      std::vector<Vec2> pts;
      bool signal = false;
      for (std::size_t m : members) {
        pts.insert(pts.end(), built[m].polygon.outer.begin(), built[m].polygon.outer.end());
        signal = signal || lanes[m].signalised;
      }
      x.type = signal ? scenario::IntersectionType::kTrafficLight
                      : (members.size() == 1 ? scenario::IntersectionType::kLaneBranch
                                             : scenario::IntersectionType::kDefault);
      x.polygon = geometry::convex_hull(pts);
      x.source_id = "junction:" + lanes[members.front()].raw->source_id;
      for (std::size_t m : members) {
        auto& b = blocks[block_index[block_of[m]]];
        b.intersection_id = x.id;
      }
      out.data.intersections.push_back(std::move(x));
    }
  }
}

// 9. stop lines
void Inference::stop_lines() {
  for (std::size_t i = 0; i < lanes.size(); ++i) {
    if (!lanes[i].signalised) continue;
    scenario::StopLine s;
    s.id = new_id();
    s.source_id = "signal:" + lanes[i].raw->source_id;
    s.type = scenario::StopLineType::kTrafficLight;
    s.polygon = stop_line_polygon(lanes[i].center.pose_at(0.0), built[i].width_m);
    s.lane_ids.push_back(lanes[i].id);
    built[i].stop_line_ids.push_back(s.id);
    out.data.stop_lines.push_back(std::move(s));
  }
  for (const RawStopSign& sign : raw.stop_signs) {
    // The controlled lanes if the source names them, else the lane ending nearest the sign.
    std::vector<std::size_t> targets;
    for (const auto& s : sign.lanes) {
      auto it = by_source.find(s);
      if (it != by_source.end()) targets.push_back(it->second);
    }
    if (targets.empty()) {
      double best = 8.0;
      std::size_t pick = SIZE_MAX;
      for (std::size_t i = 0; i < lanes.size(); ++i) {
        if (lanes[i].connector) continue;
        const double d = geometry::distance(lanes[i].center.back(), sign.position);
        if (d < best) {
          best = d;
          pick = i;
        }
      }
      if (pick != SIZE_MAX) targets.push_back(pick);
    }
    for (std::size_t i : targets) {
      scenario::StopLine s;
      s.id = new_id();
      s.source_id = sign.source_id;
      s.type = scenario::StopLineType::kStopSign;
      const geometry::Pose2 end = lanes[i].center.pose_at(lanes[i].center.length());
      s.polygon = stop_line_polygon(end.advanced(-0.5), built[i].width_m);
      s.lane_ids.push_back(lanes[i].id);
      for (std::size_t k : lanes[i].succ) s.lane_ids.push_back(lanes[k].id);
      built[i].stop_line_ids.push_back(s.id);
      out.data.stop_lines.push_back(std::move(s));
    }
  }
}

// 10. areas and lines
void Inference::areas_and_lines() {
  for (const RawArea& c : raw.crosswalks) {
    Polygon p = c.polygon.normalized();
    if (!p.empty()) out.data.crosswalks.push_back({new_id(), c.source_id, std::move(p)});
  }
  for (auto& w : lanes) {
    bool wider = false;
    for (std::size_t k = 0; k < w.wl.size(); ++k) {
      wider = wider || w.road_l[k] > w.wl[k] + 0.2 || w.road_r[k] > w.wr[k] + 0.2;
    }
    if (!wider) continue;
    const auto& pts = w.center.points();
    const auto normals = vertex_normals(pts);
    std::vector<double> reach_l = w.road_l;
    std::vector<double> reach_r = w.road_r;
    clamp_inner_offsets(pts, reach_l, reach_r);
    std::vector<Vec2> left(pts.size());
    std::vector<Vec2> right(pts.size());
    for (std::size_t k = 0; k < pts.size(); ++k) {
      left[k] = pts[k] + normals[k] * reach_l[k];
      right[k] = pts[k] - normals[k] * reach_r[k];
    }
    Polygon surface = lane_area(left, right);
    if (!surface.empty()) {
      out.data.drivable_areas.push_back(
          {new_id(), "road:" + w.raw->source_id, "road_segment", std::move(surface)});
    }
  }
  for (const auto& x : out.data.intersections) {
    out.data.drivable_areas.push_back({new_id(), x.source_id, "intersection", x.polygon});
  }
  for (const RawArea& d : raw.driveways) {
    Polygon p = d.polygon.normalized();
    if (!p.empty())
      out.data.drivable_areas.push_back({new_id(), d.source_id, "driveway", std::move(p)});
  }
  for (const RawRoadLine& l : raw.road_lines) {
    auto pts = geometry::remove_duplicate_points(l.points, 1e-3);
    if (pts.size() < 2) continue;
    out.data.road_lines.push_back(
        {new_id(), l.source_id, canonical(l.type), Polyline(std::move(pts))});
  }
  for (std::size_t i = 0; i < lanes.size(); ++i) {
    (built[i].is_connector ? out.data.lane_connectors : out.data.lanes)
        .push_back(std::move(built[i]));
  }
  for (auto& b : blocks)
    (b.is_connector ? out.data.roadblock_connectors : out.data.roadblocks).push_back(std::move(b));
}

}  // namespace

InferredMap infer_map(const RawMap& raw, const LaneInferenceOptions& opt) {
  Inference in(raw, opt);
  in.out.data.name = raw.name;
  in.lanes.reserve(raw.lanes.size());
  in.clean_centerlines();
  in.topology();
  in.connectors();
  in.widths_and_boundaries();
  in.neighbours();
  in.lanes_into_map();
  in.roadblocks();
  in.intersections();
  in.stop_lines();
  in.areas_and_lines();
  return std::move(in.out);
}

}  // namespace dplan::io

#include "dplan/scenario/map.hpp"

#include <algorithm>
#include <boost/geometry/index/rtree.hpp>
#include <limits>
#include <unordered_map>
#include <unordered_set>

#include "dplan/core/error.hpp"
#include "geometry/detail/boost_types.hpp"

namespace dplan::scenario {

namespace bg = boost::geometry;
namespace bgi = boost::geometry::index;
using geometry::Vec2;
using geometry::detail::BBox;
using geometry::detail::BPoint;
using geometry::detail::BPolygon;
using geometry::detail::BSegment;
using geometry::detail::to_boost;

const char* to_string(Layer layer) {
  switch (layer) {
    case Layer::kLane:
      return "lane";
    case Layer::kLaneConnector:
      return "lane_connector";
    case Layer::kRoadblock:
      return "roadblock";
    case Layer::kRoadblockConnector:
      return "roadblock_connector";
    case Layer::kStopLine:
      return "stop_line";
    case Layer::kCrosswalk:
      return "crosswalk";
    case Layer::kIntersection:
      return "intersection";
    case Layer::kDrivableArea:
      return "drivable_area";
  }
  return "?";
}

namespace {

constexpr std::size_t kNumLayers = 8;

using BoxValue = std::pair<BBox, std::size_t>;
using BoxTree = bgi::rtree<BoxValue, bgi::quadratic<16>>;
struct SegmentRef {
  std::uint32_t lane;     // index into Impl::all_lanes
  std::uint32_t segment;  // segment index along the centerline
};
using SegmentValue = std::pair<BSegment, SegmentRef>;
using SegmentTree = bgi::rtree<SegmentValue, bgi::quadratic<16>>;

// One polygon layer: the element ids, their Boost polygons and an R-tree of bounding boxes.
struct PolygonLayer {
  std::vector<ElementId> ids;
  std::vector<BPolygon> polygons;
  BoxTree tree;

  void build(std::vector<ElementId> element_ids, std::vector<BPolygon> element_polygons) {
    ids = std::move(element_ids);
    polygons = std::move(element_polygons);
    std::vector<BoxValue> values;
    values.reserve(polygons.size());
    for (std::size_t i = 0; i < polygons.size(); ++i) {
      if (polygons[i].outer().size() < 4) continue;  // closed ring of at least 3 vertices
      values.emplace_back(bg::return_envelope<BBox>(polygons[i]), i);
    }
    tree = BoxTree(values.begin(), values.end());  // packing constructor
  }

  template <typename Fn>
  void for_each_containing(const Vec2& p, Fn&& fn) const {
    const BPoint bp = to_boost(p);
    for (auto it = tree.qbegin(bgi::intersects(bp)); it != tree.qend(); ++it) {
      if (bg::within(bp, polygons[it->second])) fn(it->second);
    }
  }

  template <typename Fn>
  void for_each_within(const Vec2& p, double r, Fn&& fn) const {
    const BPoint bp = to_boost(p);
    const BBox query(BPoint(p.x - r, p.y - r), BPoint(p.x + r, p.y + r));
    for (auto it = tree.qbegin(bgi::intersects(query)); it != tree.qend(); ++it) {
      if (bg::distance(bp, polygons[it->second]) <= r) fn(it->second);
    }
  }

  double distance(const Vec2& p) const {
    if (tree.empty()) return std::numeric_limits<double>::infinity();
    const BPoint bp = to_boost(p);
    // Nearest boxes in growing batches: once the farthest box of a batch is farther than the
    // best exact distance found, no other polygon can be closer.
    for (std::size_t k = 8;; k *= 4) {
      double best = std::numeric_limits<double>::infinity();
      double farthest_box = 0.0;
      std::size_t seen = 0;
      for (auto it = tree.qbegin(bgi::nearest(bp, static_cast<unsigned>(k))); it != tree.qend();
           ++it) {
        ++seen;
        farthest_box = std::max(farthest_box, static_cast<double>(bg::distance(bp, it->first)));
        best = std::min(best, static_cast<double>(bg::distance(bp, polygons[it->second])));
      }
      if (best == 0.0 || seen < k || farthest_box >= best) return best;
    }
  }
};

}  // namespace

struct Map::Impl {
  MapData data;
  std::size_t dangling = 0;
  std::vector<const Lane*> all_lanes;  // lanes then connectors
  std::size_t lanes_without_polygon = 0;
  std::unordered_map<ElementId, const Lane*> lane_by_id;
  std::unordered_map<ElementId, const Roadblock*> roadblock_by_id;
  std::unordered_map<ElementId, const StopLine*> stop_line_by_id;
  std::unordered_map<ElementId, const Intersection*> intersection_by_id;
  std::array<PolygonLayer, kNumLayers> layers;
  SegmentTree segments;

  const PolygonLayer& layer(Layer l) const { return layers[static_cast<std::size_t>(l)]; }
};

namespace {

// Removes references to unknown ids; returns how many were dropped.
std::size_t prune_references(MapData& data) {
  std::unordered_set<ElementId> lanes;
  std::unordered_set<ElementId> blocks;
  for (const auto& l : data.lanes) lanes.insert(l.id);
  for (const auto& l : data.lane_connectors) lanes.insert(l.id);
  for (const auto& b : data.roadblocks) blocks.insert(b.id);
  for (const auto& b : data.roadblock_connectors) blocks.insert(b.id);
  std::size_t dropped = 0;
  auto prune = [&dropped](std::vector<ElementId>& ids, const std::unordered_set<ElementId>& known) {
    const auto before = ids.size();
    ids.erase(std::remove_if(ids.begin(), ids.end(),
                             [&known](ElementId id) { return known.count(id) == 0; }),
              ids.end());
    dropped += before - ids.size();
  };
  auto prune_one = [&dropped](ElementId& id, const std::unordered_set<ElementId>& known) {
    if (id != kNoId && known.count(id) == 0) {
      id = kNoId;
      ++dropped;
    }
  };
  for (auto* list : {&data.lanes, &data.lane_connectors}) {
    for (auto& l : *list) {
      prune(l.incoming, lanes);
      prune(l.outgoing, lanes);
      prune_one(l.left_neighbor, lanes);
      prune_one(l.right_neighbor, lanes);
      prune_one(l.roadblock_id, blocks);
    }
  }
  for (auto* list : {&data.roadblocks, &data.roadblock_connectors}) {
    for (auto& b : *list) {
      prune(b.lane_ids, lanes);
      prune(b.incoming, blocks);
      prune(b.outgoing, blocks);
    }
  }
  return dropped;
}

template <typename T>
void index_ids(const std::vector<T>& items, std::unordered_map<ElementId, const T*>& out,
               std::unordered_set<ElementId>& seen, const char* what) {
  for (const T& item : items) {
    if (!seen.insert(item.id).second) {
      throw Error("Map: duplicate element id " + std::to_string(item.id) + " (" + what + ")");
    }
    out.emplace(item.id, &item);
  }
}

template <typename T>
void build_polygon_layer(PolygonLayer& layer, const std::vector<T>& items) {
  std::vector<ElementId> ids;
  std::vector<BPolygon> polys;
  ids.reserve(items.size());
  polys.reserve(items.size());
  for (const T& item : items) {
    ids.push_back(item.id);
    polys.push_back(item.polygon.empty() ? BPolygon{} : to_boost(item.polygon));
  }
  layer.build(std::move(ids), std::move(polys));
}

}  // namespace

Map::Map() : impl_(std::make_shared<Impl>()) {}

Map::Map(MapData data) {
  auto impl = std::make_shared<Impl>();
  impl->dangling = prune_references(data);
  impl->data = std::move(data);
  const MapData& d = impl->data;

  std::unordered_set<ElementId> seen;
  index_ids(d.lanes, impl->lane_by_id, seen, "lane");
  index_ids(d.lane_connectors, impl->lane_by_id, seen, "lane connector");
  index_ids(d.roadblocks, impl->roadblock_by_id, seen, "roadblock");
  index_ids(d.roadblock_connectors, impl->roadblock_by_id, seen, "roadblock connector");
  index_ids(d.stop_lines, impl->stop_line_by_id, seen, "stop line");
  index_ids(d.intersections, impl->intersection_by_id, seen, "intersection");

  for (const Lane& l : d.lanes) impl->all_lanes.push_back(&l);
  for (const Lane& l : d.lane_connectors) impl->all_lanes.push_back(&l);
  for (const Lane* l : impl->all_lanes) impl->lanes_without_polygon += l->polygon.empty() ? 1 : 0;

  build_polygon_layer(impl->layers[static_cast<std::size_t>(Layer::kLane)], d.lanes);
  build_polygon_layer(impl->layers[static_cast<std::size_t>(Layer::kLaneConnector)],
                      d.lane_connectors);
  build_polygon_layer(impl->layers[static_cast<std::size_t>(Layer::kRoadblock)], d.roadblocks);
  build_polygon_layer(impl->layers[static_cast<std::size_t>(Layer::kRoadblockConnector)],
                      d.roadblock_connectors);
  build_polygon_layer(impl->layers[static_cast<std::size_t>(Layer::kStopLine)], d.stop_lines);
  build_polygon_layer(impl->layers[static_cast<std::size_t>(Layer::kCrosswalk)], d.crosswalks);
  build_polygon_layer(impl->layers[static_cast<std::size_t>(Layer::kIntersection)],
                      d.intersections);
  {
    // The drivable area is the explicit areas plus every lane and connector polygon, so that
    // sources without road-segment polygons (Waymo, nuScenes) need not store lanes twice.
    std::vector<ElementId> ids;
    std::vector<BPolygon> polys;
    auto add = [&](ElementId id, const geometry::Polygon& p) {
      if (p.empty()) return;
      ids.push_back(id);
      polys.push_back(to_boost(p));
    };
    for (const auto& a : d.drivable_areas) add(a.id, a.polygon);
    for (const auto& l : d.lanes) add(l.id, l.polygon);
    for (const auto& l : d.lane_connectors) add(l.id, l.polygon);
    impl->layers[static_cast<std::size_t>(Layer::kDrivableArea)].build(std::move(ids),
                                                                       std::move(polys));
  }

  std::vector<SegmentValue> segs;
  for (std::size_t li = 0; li < impl->all_lanes.size(); ++li) {
    const auto& pts = impl->all_lanes[li]->centerline.points();
    if (pts.size() == 1) {
      segs.emplace_back(BSegment(to_boost(pts[0]), to_boost(pts[0])),
                        SegmentRef{static_cast<std::uint32_t>(li), 0});
    }
    for (std::size_t k = 0; k + 1 < pts.size(); ++k) {
      segs.emplace_back(BSegment(to_boost(pts[k]), to_boost(pts[k + 1])),
                        SegmentRef{static_cast<std::uint32_t>(li), static_cast<std::uint32_t>(k)});
    }
  }
  impl->segments = SegmentTree(segs.begin(), segs.end());
  impl_ = std::move(impl);
}

const MapData& Map::data() const { return impl_->data; }

bool Map::empty() const {
  return impl_->data.lanes.empty() && impl_->data.lane_connectors.empty() &&
         impl_->data.drivable_areas.empty();
}

std::size_t Map::dangling_references() const { return impl_->dangling; }

const Lane* Map::lane(ElementId id) const {
  auto it = impl_->lane_by_id.find(id);
  return it == impl_->lane_by_id.end() ? nullptr : it->second;
}

const Roadblock* Map::roadblock(ElementId id) const {
  auto it = impl_->roadblock_by_id.find(id);
  return it == impl_->roadblock_by_id.end() ? nullptr : it->second;
}

const StopLine* Map::stop_line(ElementId id) const {
  auto it = impl_->stop_line_by_id.find(id);
  return it == impl_->stop_line_by_id.end() ? nullptr : it->second;
}

const Intersection* Map::intersection(ElementId id) const {
  auto it = impl_->intersection_by_id.find(id);
  return it == impl_->intersection_by_id.end() ? nullptr : it->second;
}

std::vector<const Lane*> Map::lanes_containing(const Vec2& p, Layer layer) const {
  if (layer != Layer::kLane && layer != Layer::kLaneConnector) {
    throw Error(std::string("Map::lanes_containing: layer must be lane or lane_connector, got ") +
                to_string(layer));
  }
  const auto& items = layer == Layer::kLane ? impl_->data.lanes : impl_->data.lane_connectors;
  std::vector<const Lane*> out;
  impl_->layer(layer).for_each_containing(p, [&](std::size_t i) { out.push_back(&items[i]); });
  std::sort(out.begin(), out.end(), [](const Lane* a, const Lane* b) { return a->id < b->id; });
  return out;
}

std::vector<const Roadblock*> Map::roadblocks_containing(const Vec2& p, Layer layer) const {
  if (layer != Layer::kRoadblock && layer != Layer::kRoadblockConnector) {
    throw Error(std::string("Map::roadblocks_containing: layer must be roadblock or "
                            "roadblock_connector, got ") +
                to_string(layer));
  }
  const auto& items =
      layer == Layer::kRoadblock ? impl_->data.roadblocks : impl_->data.roadblock_connectors;
  std::vector<const Roadblock*> out;
  impl_->layer(layer).for_each_containing(p, [&](std::size_t i) { out.push_back(&items[i]); });
  std::sort(out.begin(), out.end(), [](const auto* a, const auto* b) { return a->id < b->id; });
  return out;
}

std::vector<ElementId> Map::elements_within(const Vec2& p, double radius_m, Layer layer) const {
  std::vector<ElementId> out;
  const PolygonLayer& pl = impl_->layer(layer);
  pl.for_each_within(p, radius_m, [&](std::size_t i) { out.push_back(pl.ids[i]); });
  if ((layer == Layer::kLane || layer == Layer::kLaneConnector) &&
      impl_->lanes_without_polygon > 0) {
    // Lanes without a polygon are found through their centerline.
    const bool want_connector = layer == Layer::kLaneConnector;
    for (const LaneMatch& m : lanes_near(p, radius_m, true)) {
      if (m.lane->is_connector == want_connector && m.lane->polygon.empty())
        out.push_back(m.lane->id);
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

bool Map::layer_contains(Layer layer, const Vec2& p) const {
  bool found = false;
  const PolygonLayer& pl = impl_->layer(layer);
  const BPoint bp = to_boost(p);
  for (auto it = pl.tree.qbegin(bgi::intersects(bp)); it != pl.tree.qend() && !found; ++it) {
    found = bg::within(bp, pl.polygons[it->second]);
  }
  return found;
}

double Map::distance_to_layer(Layer layer, const Vec2& p) const {
  return impl_->layer(layer).distance(p);
}

std::vector<LaneMatch> Map::lanes_near(const Vec2& p, double radius_m,
                                       bool include_connectors) const {
  std::vector<LaneMatch> out;
  if (impl_->segments.empty()) return out;
  const BBox query(BPoint(p.x - radius_m, p.y - radius_m), BPoint(p.x + radius_m, p.y + radius_m));
  // Best segment per lane.
  std::unordered_map<std::uint32_t, std::pair<double, std::uint32_t>> best;
  const BPoint bp = to_boost(p);
  for (auto it = impl_->segments.qbegin(bgi::intersects(query)); it != impl_->segments.qend();
       ++it) {
    const Lane* lane = impl_->all_lanes[it->second.lane];
    if (!include_connectors && lane->is_connector) continue;
    const double d = bg::distance(bp, it->first);
    if (d > radius_m) continue;
    auto [pos, inserted] = best.try_emplace(it->second.lane, d, it->second.segment);
    if (!inserted && d < pos->second.first) pos->second = {d, it->second.segment};
  }
  out.reserve(best.size());
  for (const auto& [li, ds] : best) {
    const Lane* lane = impl_->all_lanes[li];
    const auto proj = lane->centerline.project(p, ds.second, ds.second + 1);
    out.push_back({lane, proj.distance, proj.s, proj.lateral});
  }
  std::sort(out.begin(), out.end(), [](const LaneMatch& a, const LaneMatch& b) {
    return a.distance_m != b.distance_m ? a.distance_m < b.distance_m : a.lane->id < b.lane->id;
  });
  return out;
}

std::optional<LaneMatch> Map::nearest_lane(const Vec2& p, double max_distance_m,
                                           bool include_connectors) const {
  if (impl_->segments.empty()) return std::nullopt;
  const BPoint bp = to_boost(p);
  // The R-tree returns segments by exact distance; ask for a few and widen the batch only when
  // all of them are connectors the caller does not want.
  for (std::size_t k = include_connectors ? 1 : 16;; k *= 4) {
    std::size_t seen = 0;
    for (auto it = impl_->segments.qbegin(bgi::nearest(bp, static_cast<unsigned>(k)));
         it != impl_->segments.qend(); ++it) {
      ++seen;
      const double d = bg::distance(bp, it->first);
      if (d > max_distance_m) return std::nullopt;
      const Lane* lane = impl_->all_lanes[it->second.lane];
      if (!include_connectors && lane->is_connector) continue;
      // Ties at equal distance: the iteration order is by distance, so the first is nearest.
      const auto proj = lane->centerline.project(p, it->second.segment, it->second.segment + 1);
      return LaneMatch{lane, proj.distance, proj.s, proj.lateral};
    }
    if (seen < k) return std::nullopt;
  }
}

}  // namespace dplan::scenario

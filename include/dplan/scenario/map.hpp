// An immutable, spatially indexed scenario map: the queries the simulator, metrics and feature
// builder call many times per step. Copies are cheap (shared, read-only state).
//
//   Map map(std::move(data));
//   for (const Lane* l : map.lanes_containing({x, y})) ...;        // strict interior
//   auto near = map.nearest_lane({x, y}, /*max_distance_m=*/10.0);  // by centerline distance
//   auto ids = map.elements_within({x, y}, 100.0, Layer::kLane);     // R-tree radius query
//   bool ok = map.in_drivable_area({x, y});
#pragma once

#include <memory>
#include <optional>
#include <vector>

#include "dplan/geometry/vec2.hpp"
#include "dplan/scenario/map_elements.hpp"

namespace dplan::scenario {

enum class Layer : std::uint8_t {
  kLane,
  kLaneConnector,
  kRoadblock,
  kRoadblockConnector,
  kStopLine,
  kCrosswalk,
  kIntersection,
  kDrivableArea,
};

const char* to_string(Layer layer);

/// A lane (or connector) found near a point, with the projection onto its centerline.
struct LaneMatch {
  const Lane* lane = nullptr;
  double distance_m = 0.0;  ///< point to centerline
  double s_m = 0.0;         ///< arc length of the foot point along the centerline
  double lateral_m = 0.0;   ///< signed, > 0 left of the centerline
};

class Map {
 public:
  /// An empty map.
  Map();
  /// Validates ids (unique, references resolvable) and builds the indexes.
  /// Throws dplan::Error on duplicate ids; dangling references are removed and counted.
  explicit Map(MapData data);

  const MapData& data() const;
  const std::string& name() const { return data().name; }
  bool empty() const;

  /// Lane or lane connector by id; nullptr when unknown.
  const Lane* lane(ElementId id) const;
  /// Roadblock or roadblock connector by id; nullptr when unknown.
  const Roadblock* roadblock(ElementId id) const;
  const StopLine* stop_line(ElementId id) const;
  const Intersection* intersection(ElementId id) const;

  /// Lanes (kLane) or connectors (kLaneConnector) whose polygon strictly contains p.
  std::vector<const Lane*> lanes_containing(const geometry::Vec2& p,
                                            Layer layer = Layer::kLane) const;
  /// Roadblocks (kRoadblock) or roadblock connectors (kRoadblockConnector) containing p.
  std::vector<const Roadblock*> roadblocks_containing(const geometry::Vec2& p,
                                                      Layer layer = Layer::kRoadblock) const;
  /// Ids of elements of `layer` whose geometry lies within `radius_m` of p (exact distance).
  std::vector<ElementId> elements_within(const geometry::Vec2& p, double radius_m,
                                         Layer layer) const;
  /// True when any element of the polygon layer contains p (strict interior).
  bool layer_contains(Layer layer, const geometry::Vec2& p) const;
  /// Distance from p to the nearest polygon of the layer (0 inside); infinity if none.
  double distance_to_layer(Layer layer, const geometry::Vec2& p) const;

  /// Nearest lane (and, if `include_connectors`, connector) by centerline distance.
  std::optional<LaneMatch> nearest_lane(const geometry::Vec2& p, double max_distance_m,
                                        bool include_connectors = true) const;
  /// All lanes/connectors whose centerline passes within `radius_m` of p, nearest first.
  std::vector<LaneMatch> lanes_near(const geometry::Vec2& p, double radius_m,
                                    bool include_connectors = true) const;

  bool in_drivable_area(const geometry::Vec2& p) const {
    return layer_contains(Layer::kDrivableArea, p);
  }
  bool in_intersection(const geometry::Vec2& p) const {
    return layer_contains(Layer::kIntersection, p);
  }

  /// Number of references (incoming/outgoing/neighbour/roadblock ids) dropped because they
  /// pointed at elements that are not in the map.
  std::size_t dangling_references() const;

  struct Impl;

 private:
  std::shared_ptr<const Impl> impl_;
};

}  // namespace dplan::scenario

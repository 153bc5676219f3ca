// The vector map of a scenario, as plain data: lanes, lane connectors, roadblocks, crosswalks,
// stop lines, intersections and the drivable area. Mirrors nuPlan's map layers (see
// docs/scenario_model.md). All geometry is in the scenario's local metric frame.
//
//   MapData data;
//   Lane lane; lane.id = 1; lane.centerline = Polyline({{0, 0}, {50, 0}}); ...
//   data.lanes.push_back(std::move(lane));
//   Map map(std::move(data));              // builds the spatial indexes
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "dplan/geometry/polygon.hpp"
#include "dplan/geometry/polyline.hpp"

namespace dplan::scenario {

/// Map element ids are unique within one map across all layers.
using ElementId = std::int64_t;
inline constexpr ElementId kNoId = -1;

enum class LaneType : std::uint8_t {
  kUndefined = 0,
  kSurfaceStreet = 1,
  kFreeway = 2,
  kBikeLane = 3
};

/// A lane or a lane connector (a lane through a junction; `is_connector`).
struct Lane {
  ElementId id = kNoId;
  std::string source_id;  ///< the id in the source data, verbatim
  bool is_connector = false;
  LaneType type = LaneType::kUndefined;
  geometry::Polyline centerline;      ///< baseline path, in the driving direction
  geometry::Polyline left_boundary;   ///< in the driving direction
  geometry::Polyline right_boundary;  ///< in the driving direction
  geometry::Polygon polygon;          ///< lane area (from the boundaries when not given)
  double width_m = 0.0;               ///< median width along the lane
  std::optional<double> speed_limit_mps;
  ElementId roadblock_id = kNoId;   ///< parent roadblock (or roadblock connector)
  std::vector<ElementId> incoming;  ///< lanes/connectors that lead into this one
  std::vector<ElementId> outgoing;  ///< lanes/connectors this one leads to
  ElementId left_neighbor = kNoId;  ///< adjacent lane, same direction, to the left
  ElementId right_neighbor = kNoId;
  // Lane connectors only.
  std::string traffic_light_link;  ///< signal link controlling it ("" = unsignalised)
  std::vector<ElementId> stop_line_ids;
};

/// A group of parallel lanes (roadblock) or of parallel connectors (roadblock connector).
struct Roadblock {
  ElementId id = kNoId;
  std::string source_id;
  bool is_connector = false;
  std::vector<ElementId> lane_ids;  ///< interior lanes / connectors, left to right if known
  std::vector<ElementId> incoming;  ///< roadblocks leading in
  std::vector<ElementId> outgoing;
  geometry::Polygon polygon;
  ElementId intersection_id = kNoId;  ///< connectors: the junction they cross
};

enum class StopLineType : std::uint8_t {
  kPedCrossing = 0,
  kStopSign = 1,
  kTrafficLight = 2,
  kTurnStop = 3,
  kYield = 4,
  kUnknown = 5,
};

struct StopLine {
  ElementId id = kNoId;
  std::string source_id;
  StopLineType type = StopLineType::kUnknown;
  geometry::Polygon polygon;
  std::vector<ElementId> lane_ids;  ///< lanes/connectors it applies to
};

enum class IntersectionType : std::uint8_t {
  kDefault = 0,
  kTrafficLight = 1,
  kStopSign = 2,
  kLaneBranch = 3,
  kLaneMerge = 4,
  kPassThrough = 5,
};

struct Intersection {
  ElementId id = kNoId;
  std::string source_id;
  IntersectionType type = IntersectionType::kDefault;
  geometry::Polygon polygon;
};

struct Crosswalk {
  ElementId id = kNoId;
  std::string source_id;
  geometry::Polygon polygon;
};

enum class RoadLineType : std::uint8_t {
  kUnknown = 0,
  kRoadEdge = 1,  ///< curb or road boundary
  kMedian = 2,
  kSolidWhite = 3,
  kBrokenWhite = 4,
  kSolidYellow = 5,
  kBrokenYellow = 6,
  kDoubleYellow = 7,
};

/// Painted lines and road edges (kept for rendering and lane-width inference).
struct RoadLine {
  ElementId id = kNoId;
  std::string source_id;
  RoadLineType type = RoadLineType::kUnknown;
  geometry::Polyline line;
};

/// Other areas that count as drivable (car parks, driveways, generic drivable areas).
struct DrivableArea {
  ElementId id = kNoId;
  std::string source_id;
  std::string kind;  ///< "road_segment", "intersection", "carpark", "driveway", "lane", ...
  geometry::Polygon polygon;
};

struct MapData {
  std::string name;  ///< city / map name ("us-nv-las-vegas-strip", "boston-seaport", ...)
  std::vector<Lane> lanes;
  std::vector<Lane> lane_connectors;
  std::vector<Roadblock> roadblocks;
  std::vector<Roadblock> roadblock_connectors;
  std::vector<StopLine> stop_lines;
  std::vector<Crosswalk> crosswalks;
  std::vector<Intersection> intersections;
  std::vector<RoadLine> road_lines;
  /// Drivable areas besides the lanes: the DRIVABLE_AREA layer of Map is these polygons plus
  /// every lane and lane-connector polygon.
  std::vector<DrivableArea> drivable_areas;
};

const char* to_string(LaneType t);
const char* to_string(StopLineType t);
const char* to_string(IntersectionType t);
const char* to_string(RoadLineType t);

}  // namespace dplan::scenario

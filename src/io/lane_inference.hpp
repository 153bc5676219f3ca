// Builds a nuPlan-style map (lanes with boundaries and polygons, connectors, roadblocks,
// intersections, stop lines, drivable area) from sources that only give lane centerlines and
// painted lines: Waymo Open Motion and ScenarioNet (private to dplan_io; rules in
// docs/importers.md).
//
//   RawMap raw;  raw.lanes.push_back({...});  raw.road_lines.push_back({...});
//   InferredMap m = infer_map(raw, options, report_skip);
//   scenario::Map map(std::move(m.data));
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "dplan/scenario/map_elements.hpp"

namespace dplan::io {

struct RawLane {
  std::string source_id;
  std::vector<geometry::Vec2> centerline;
  scenario::LaneType type = scenario::LaneType::kUndefined;
  std::optional<double> speed_limit_mps;
  /// Topology stated by the source (ScenarioNet Waymo); otherwise inferred from endpoints.
  bool has_topology = false;
  std::vector<std::string> entry_lanes;
  std::vector<std::string> exit_lanes;
  std::vector<std::string> left_neighbors;
  std::vector<std::string> right_neighbors;
  /// Distances from each centerline point to the left / right boundary (0 = unknown).
  std::vector<double> left_width_m;
  std::vector<double> right_width_m;
  /// Lane outline given by the source (nuScenes), used as the lane polygon.
  geometry::Polygon polygon;
  /// Whether the source says this is a junction lane; unset: inferred.
  std::optional<bool> is_connector;
};

struct RawRoadLine {
  std::string source_id;
  scenario::RoadLineType type = scenario::RoadLineType::kUnknown;
  std::vector<geometry::Vec2> points;
};

struct RawArea {
  std::string source_id;
  geometry::Polygon polygon;
};

struct RawStopSign {
  std::string source_id;
  geometry::Vec2 position;
  std::vector<std::string> lanes;  ///< controlled lanes, if the source says
};

struct RawMap {
  std::string name;
  std::vector<RawLane> lanes;
  std::vector<RawRoadLine> road_lines;
  std::vector<RawArea> crosswalks;
  std::vector<RawArea> driveways;
  std::vector<RawStopSign> stop_signs;
  /// Lanes controlled by a traffic signal (source lane ids); they start at the stop point.
  std::vector<std::string> signalised_lanes;
};

struct LaneInferenceOptions {
  double default_lane_width_m = 3.7;
  double min_half_width_m = 1.0;
  double max_half_width_m = 2.6;
  double endpoint_tolerance_m = 1.5;
  double max_connection_angle_rad = 1.05;  ///< 60 degrees
  double max_branch_connector_length_m = 60.0;
  /// The drivable road surface extends from each lane to a road edge up to this far away.
  double road_reach_m = 10.0;
};

struct InferredMap {
  scenario::MapData data;
  /// Source lane id -> element id, for lanes that were kept.
  std::unordered_map<std::string, scenario::ElementId> lane_ids;
  /// Source lane id -> why it was dropped.
  std::vector<std::pair<std::string, std::string>> dropped_lanes;
};

InferredMap infer_map(const RawMap& raw, const LaneInferenceOptions& options);

}  // namespace dplan::io

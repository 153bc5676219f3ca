// A scenario's map from the raw map: the elements near the ego path in the scenario frame, and
// the lanes the expert drove.
#pragma once

#include "io/nuplan/common.hpp"
#include "io/nuplan/gpkg_map.hpp"

namespace dplan::io::nuplan {

struct Plan {
  std::size_t anchor = 0;           // lidar row of the first tag
  std::vector<std::string> types;   // scenario types, sorted
  std::vector<std::size_t> merged;  // other tagged rows merged into this scenario
  std::vector<std::size_t> rows;    // lidar row of every step
  int current_step = 0;
  std::size_t window_steps = 0;
  bool clipped_start = false;
  bool clipped_end = false;
};

std::vector<Vec2> shifted(const std::vector<Vec2>& pts, const Vec2& origin);

Polygon shifted(const Polygon& p, const Vec2& origin);

// Points along the ego path no more than kPathSampleM apart (plus the last one).
struct PathSamples {
  std::vector<Vec2> points;
  geometry::Aabb bounds;
};

bool near_path(const geometry::Aabb& b, const PathSamples& path, double r);

bool polygon_near(const Polygon& poly, const PathSamples& path, double r);

bool line_near(const std::vector<Vec2>& pts, const PathSamples& path, double r);

// A boundary in the driving direction of `center` (nuPlan stores shared boundaries either way).
std::vector<Vec2> oriented(std::vector<Vec2> b, const std::vector<Vec2>& center);

double median(std::vector<double> v);

double lane_width(const scenario::Lane& l, double fallback);

Polygon offset_polygon(const std::vector<Vec2>& center, double half_width);

// The lanes and connectors the expert drove, in order: at each step the lane containing the rear
// axle, preferring the current one, then its successors, then route roadblocks, then heading.
std::vector<ElementId> expert_lanes(const scenario::Map& map, const scenario::EgoTrack& ego,
                                    std::size_t from, const std::unordered_set<ElementId>& route);

using LightRows =
    std::unordered_map<std::size_t, std::vector<std::pair<Fid, scenario::TrafficLightState>>>;

// Indexes over a raw map for the crop of each scenario (read-only once built).
struct RawMapIndex {
  std::unordered_map<Fid, std::vector<const GConnector*>> conn_by_exit, conn_by_entry,
      conn_by_group;
  std::unordered_map<Fid, std::vector<const GLane*>> lanes_by_group;
  std::unordered_map<Fid, std::vector<const GBlock*>> rbc_by_from, rbc_by_to;
  std::unordered_map<Fid, std::vector<Fid>> conns_by_stop;
  std::unordered_set<Fid> signalised;  // connectors with a traffic_light_status row in this log

  RawMapIndex(const RawMap& raw, const LightRows& lights) {
    for (const GConnector& c : raw.connectors) {
      if (c.exit_lane) conn_by_exit[*c.exit_lane].push_back(&c);
      if (c.entry_lane) conn_by_entry[*c.entry_lane].push_back(&c);
      if (c.group) conn_by_group[*c.group].push_back(&c);
      for (Fid s : c.stop_lines) conns_by_stop[s].push_back(c.fid);
    }
    for (const GLane& l : raw.lanes) {
      if (l.group) lanes_by_group[*l.group].push_back(&l);
    }
    for (const GBlock& b : raw.roadblock_connectors) {
      if (b.from) rbc_by_from[*b.from].push_back(&b);
      if (b.to) rbc_by_to[*b.to].push_back(&b);
    }
    for (const auto& [row, list] : lights) {
      for (const auto& [fid, state] : list) signalised.insert(fid);
    }
  }
};

// The map elements within `radius` of the ego path, in the scenario frame (`origin` subtracted).
scenario::MapData crop_map(const RawMap& raw, const RawMapIndex& index, const PathSamples& path,
                           double radius, Vec2 origin, double default_lane_width_m,
                           ImportReport& report, const std::string& file,
                           const std::string& scenario_id);

}  // namespace dplan::io::nuplan

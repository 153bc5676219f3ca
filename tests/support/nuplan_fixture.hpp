// A tiny but schema-faithful nuPlan log (.db) and map (.gpkg), written from scratch: the nuPlan
// importer's test input (no real nuPlan file is available on these machines). The tables use the
// devkit's DDL (nuplan/database/nuplan_db/test/minimal_db_test_utils.py), tokens are 8-byte BLOBs,
// the map is a real GeoPackage in EPSG:4326 with a `meta` table naming the city's UTM zone.
//
//   NuplanFixture fx = write_nuplan_fixture(dir, NuplanFixtureOptions{});
//   ImportOptions opt;  opt.nuplan_maps_root = fx.maps_root;
//   auto scenarios = make_importer("nuplan", opt)->import_file(fx.db_path, report);
//   // fx.frames[i] is what lidar_pc i and its ego_pose hold, in global UTM metres.
//
// The scene: a signalised 4-way intersection (2 lanes per direction, left/straight/right lane
// connectors), the ego stopping behind a lead car at a red light and turning left on green, cross
// traffic, a cyclist, a pedestrian on a crosswalk, a parked car and four kinds of static object.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace dplan::test {

struct NuplanFixtureOptions {
  std::string log_name = "2021.07.16.20.45.29_veh-35_01095_01486";
  std::string location = "boston";           ///< log.location (a loose label in real logs)
  std::string map_name = "us-ma-boston";     ///< log.map_version: the maps/<name>/ directory
  std::string map_version = "9.12.1817";     ///< maps/<name>/<version>/map.gpkg
  std::string projected_crs = "epsg:32619";  ///< meta.projectedCoordSystem, as the devkit writes it
  int utm_epsg = 32619;                      ///< the CRS the geometry is built in
  double center_x = 330000.0;                ///< intersection centre, UTM metres
  double center_y = 4690000.0;
  double duration_s = 26.0;                  ///< log length; lidar_pc at 20 Hz, ego_pose at 100 Hz
  std::int64_t start_us = 1626468329000000;  ///< first lidar_pc timestamp
  /// lane_groups_polygons fids overlap lanes_polygons fids (as fids of different GPKG tables
  /// may), to exercise the importer's id remapping.
  bool colliding_fids = false;
  bool write_map = true;
  bool write_version_json = true;  ///< maps/nuplan-maps-v1.0.json
};

struct NuplanFixture {
  std::filesystem::path db_path;    ///< <dir>/<log_name>.db
  std::filesystem::path maps_root;  ///< <dir>/maps
  std::filesystem::path gpkg_path;  ///< <dir>/maps/<map_name>/<map_version>/map.gpkg

  /// One lidar_pc row and the ego_pose row it links to (rear axle, UTM, body-frame rates).
  struct Frame {
    std::string token;  ///< hex
    std::int64_t timestamp_us = 0;
    double x = 0, y = 0, heading = 0;
    double vx = 0, vy = 0, ax = 0, ay = 0, yaw_rate = 0;
  };
  std::vector<Frame> frames;

  /// One lidar_box row (box centre, world velocity).
  struct Box {
    std::size_t frame = 0;  ///< index into frames
    double x = 0, y = 0, yaw = 0, vx = 0, vy = 0, length = 0, width = 0, height = 0;
  };
  struct Agent {
    std::string track_token;  ///< hex
    std::string category;     ///< category.name
    std::vector<Box> boxes;   ///< frames where perception saw it, in order
  };
  std::vector<Agent> agents;

  struct Tag {
    std::size_t frame = 0;
    std::string type;
  };
  std::vector<Tag> tags;

  /// traffic_light_status rows: lane connector fid -> status per frame ("green", ...).
  std::map<std::int64_t, std::vector<std::string>> lights;

  // Map fids the tests refer to.
  std::vector<std::int64_t> route_roadblock_fids;  ///< scene.roadblock_ids
  std::int64_t ego_start_lane_fid = 0;             ///< west approach, inner lane
  std::int64_t ego_connector_fid = 0;              ///< its left-turn connector
  std::int64_t ego_end_lane_fid = 0;               ///< north exit, inner lane
  std::int64_t far_lane_fid = 0;                   ///< a lane 1.5 km away (cropped out)
  std::int64_t unknown_connector_id = 0;           ///< in traffic_light_status, not in the map
  /// Centerlines (baseline paths) of every lane and connector, UTM metres, by fid.
  std::map<std::int64_t, std::vector<std::pair<double, double>>> centerlines;
  std::size_t goal_frame = 0;  ///< the frame whose ego pose is scene 0's goal
};

/// Writes the log and map under `dir` (created if needed; existing fixture files are replaced).
/// Throws std::runtime_error on any SQLite or GDAL failure.
NuplanFixture write_nuplan_fixture(const std::filesystem::path& dir,
                                   const NuplanFixtureOptions& options);

}  // namespace dplan::test

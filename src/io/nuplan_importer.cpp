// nuPlan log (.db, SQLite) + map (.gpkg, GeoPackage) importer.
//
// What it reads, and how (following nuplan-devkit's queries and column semantics):
//   lidar_pc      the 20 Hz time base; scenarios take every 2nd row (10 Hz), as the devkit does
//   ego_pose      rear axle, global UTM, quaternion; vx/vy and accelerations are body-frame
//   lidar_box     box centres, world velocities, per-box sizes; joined with track and category
//   scenario_tag  one scenario per tagged lidar_pc (tags at nearby rows merge), extracted 15 s
//                 long starting 3 s before the tag, plus 2.1 s of history and 8 s of future
//   scene         roadblock_ids (the route) and goal_ego_pose_token (the mission goal)
//   traffic_light_status   per lane connector and lidar_pc
//   map.gpkg      vector layers in EPSG:4326, reprojected with PROJ to meta.projectedCoordSystem;
//                 found at <maps root>/<log.map_version>/<version>/map.gpkg (log.location is
//                 tried second), the version from nuplan-maps-v1.0.json or the only one there
//
// Each scenario's map is cropped to nuplan_map_radius_m around its ego path (all steps); its
// frame is the projected CRS minus the ego position at the first planning step, rounded to 1 m.
//
// Map ids are the GPKG fids. fids are unique per table, not across tables, while a scenario map
// needs ids unique across its layers: each table keeps its fids unless they collide with a table
// taken before it (order: lane_connectors, lanes_polygons, lane_groups_polygons,
// lane_group_connectors, stop_polygons, intersections, crosswalks, road_segments,
// generic_drivable_areas, carpark_areas, boundaries); a colliding table is remapped as a whole to
// rank * 10^k + fid, where 10^k exceeds every fid of the map. source_id always holds the fid.
#include "io/nuplan_importer.hpp"

#include <cpl_error.h>
#include <fmt/format.h>
#include <gdal_priv.h>
#include <ogr_spatialref.h>
#include <ogrsf_frmts.h>
#include <sqlite3.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <tuple>
#include <unordered_map>
#include <unordered_set>

#include "dplan/core/error.hpp"

namespace dplan::io {

using geometry::Polygon;
using geometry::Polyline;
using geometry::Vec2;
using scenario::ElementId;
using scenario::kNoId;
using scenario::Scenario;

namespace {

namespace fs = std::filesystem;

constexpr double kExtractionOffsetS = -3.0;  // nuPlan extracts every scenario type 3 s early
constexpr std::size_t kSubsample = 2;        // lidar_pc at 20 Hz -> scenario steps at 10 Hz
constexpr double kStepS = 0.1;
constexpr double kNearbyTagS = 0.5;   // tags this close to a scenario's first tag join it
constexpr double kMapMarginM = 50.0;  // read the map this much beyond the crop radius
constexpr double kPathSampleM = 5.0;  // ego path sampling for the crop distance

using Fid = std::int64_t;

std::string hex(const std::string& bytes) {
  static const char* digits = "0123456789abcdef";
  std::string out;
  out.reserve(2 * bytes.size());
  for (unsigned char c : bytes) {
    out += digits[c >> 4];
    out += digits[c & 15];
  }
  return out;
}

double quaternion_yaw(double qw, double qx, double qy, double qz) {
  // Scale-invariant, so unnormalised quaternions give the same yaw as pyquaternion's.
  return std::atan2(2.0 * (qw * qz + qx * qy), qw * qw + qx * qx - qy * qy - qz * qz);
}

// ============================================================================================
// SQLite: the log
// ============================================================================================

struct SqliteCloser {
  void operator()(sqlite3* db) const { sqlite3_close_v2(db); }
};
struct StmtFinalizer {
  void operator()(sqlite3_stmt* s) const { sqlite3_finalize(s); }
};

std::uint32_t be32(const unsigned char* p) {
  return (std::uint32_t{p[0]} << 24) | (std::uint32_t{p[1]} << 16) | (std::uint32_t{p[2]} << 8) |
         p[3];
}

// The SQLite header says how many pages the file has; a shorter file was cut off (a partial
// download or copy), which SQLite itself only notices when it reads a missing page.
void check_sqlite_header(const fs::path& path, const std::string& file) {
  std::error_code ec;
  const auto size = fs::file_size(path, ec);
  if (ec) throw DataError(file, "", "cannot read the file: " + ec.message());
  if (size == 0)
    throw DataError(file, "", "file is empty, expected a nuPlan log (an SQLite database)");
  std::ifstream in(path, std::ios::binary);
  std::array<unsigned char, 100> h{};
  in.read(reinterpret_cast<char*>(h.data()), h.size());
  if (in.gcount() < 100 || std::memcmp(h.data(), "SQLite format 3\0", 16) != 0) {
    throw DataError(file, "", "not an SQLite database (a nuPlan log .db is one)");
  }
  std::uint64_t page_size = (std::uint64_t{h[16]} << 8) | h[17];
  if (page_size == 1) page_size = 65536;
  const std::uint32_t change_counter = be32(&h[24]);
  const std::uint32_t pages = be32(&h[28]);
  const std::uint32_t valid_for = be32(&h[92]);
  if (pages > 0 && change_counter == valid_for && size < page_size * pages) {
    throw DataError(file, "",
                    fmt::format("file is truncated: its SQLite header says {} pages of {} bytes "
                                "({} bytes), the file has {} bytes",
                                pages, page_size, page_size * pages, size));
  }
}

const char* sqlite_type_name(int t) {
  switch (t) {
    case SQLITE_INTEGER:
      return "INTEGER";
    case SQLITE_FLOAT:
      return "REAL";
    case SQLITE_TEXT:
      return "TEXT";
    case SQLITE_BLOB:
      return "BLOB";
    case SQLITE_NULL:
      return "NULL";
  }
  return "?";
}

class LogDb {
 public:
  LogDb(const fs::path& path, std::string file) : file_(std::move(file)) {
    check_sqlite_header(path, file_);
    sqlite3* raw = nullptr;
    const int rc = sqlite3_open_v2(path.c_str(), &raw, SQLITE_OPEN_READONLY, nullptr);
    db_.reset(raw);
    if (rc != SQLITE_OK) {
      throw DataError(file_, "",
                      std::string("cannot open the SQLite database: ") +
                          (raw != nullptr ? sqlite3_errmsg(raw) : "out of memory"));
    }
  }

  sqlite3* get() const { return db_.get(); }
  const std::string& file() const { return file_; }

  [[noreturn]] void fail(const std::string& what, int rc) const {
    const std::string msg = sqlite3_errmsg(db_.get());
    if (rc == SQLITE_CORRUPT || rc == SQLITE_NOTADB || rc == SQLITE_IOERR) {
      throw DataError(file_, what, "the database is corrupt or truncated (SQLite: " + msg + ")");
    }
    throw DataError(file_, what, "SQLite error: " + msg);
  }

  bool has_table(const std::string& table) const;
  std::set<std::string> columns(const std::string& table) const;

  /// Throws DataError naming the table, or "table.column", when something is missing.
  void require(const std::string& table, const std::vector<const char*>& cols) const {
    if (!has_table(table)) throw DataError(file_, table, "table is missing (not a nuPlan log?)");
    const auto have = columns(table);
    for (const char* c : cols) {
      if (have.count(c) == 0) throw DataError(file_, table + "." + c, "column is missing");
    }
  }

 private:
  std::string file_;
  std::unique_ptr<sqlite3, SqliteCloser> db_;
};

// One prepared statement; column readers check SQLite's dynamic type of every value.
class Query {
 public:
  Query(const LogDb& db, const std::string& sql, std::string what)
      : db_(db), what_(std::move(what)) {
    sqlite3_stmt* raw = nullptr;
    const int rc = sqlite3_prepare_v2(db.get(), sql.c_str(), -1, &raw, nullptr);
    stmt_.reset(raw);
    if (rc != SQLITE_OK) db.fail(what_, rc);
  }

  void bind_blob(int i, const std::string& bytes) {
    sqlite3_bind_blob(stmt_.get(), i, bytes.data(), static_cast<int>(bytes.size()),
                      SQLITE_TRANSIENT);
  }
  void bind_text(int i, const std::string& text) {
    sqlite3_bind_text(stmt_.get(), i, text.c_str(), static_cast<int>(text.size()),
                      SQLITE_TRANSIENT);
  }
  bool step() {
    const int rc = sqlite3_step(stmt_.get());
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    db_.fail(what_, rc);
  }

  int type(int col) const { return sqlite3_column_type(stmt_.get(), col); }
  bool is_null(int col) const { return type(col) == SQLITE_NULL; }

  std::string raw_blob(int col) const {
    const void* p = sqlite3_column_blob(stmt_.get(), col);
    const int n = sqlite3_column_bytes(stmt_.get(), col);
    return p != nullptr ? std::string(static_cast<const char*>(p), static_cast<std::size_t>(n))
                        : std::string();
  }

  /// A token: an 8-byte BLOB (HexLen8 in the devkit). `row` names the row for messages.
  template <typename Row>
  std::string token(int col, const std::string& field, Row&& row) const {
    const int t = type(col);
    if (t == SQLITE_NULL) throw DataError(db_.file(), field, "NULL " + std::string(row()));
    if (t != SQLITE_BLOB) {
      throw DataError(db_.file(), field,
                      std::string("expected a BLOB token, got ") + sqlite_type_name(t) + " " +
                          std::string(row()));
    }
    std::string b = raw_blob(col);
    if (b.empty()) throw DataError(db_.file(), field, "empty token " + std::string(row()));
    return b;
  }
  /// A token or "" for NULL.
  template <typename Row>
  std::string opt_token(int col, const std::string& field, Row&& row) const {
    return is_null(col) ? std::string() : token(col, field, row);
  }

  template <typename Row>
  double number(int col, const std::string& field, Row&& row) const {
    const int t = type(col);
    if (t == SQLITE_NULL) throw DataError(db_.file(), field, "NULL " + std::string(row()));
    if (t != SQLITE_INTEGER && t != SQLITE_FLOAT) {
      throw DataError(
          db_.file(), field,
          std::string("expected a number, got ") + sqlite_type_name(t) + " " + std::string(row()));
    }
    const double v = sqlite3_column_double(stmt_.get(), col);
    if (!std::isfinite(v))
      throw DataError(db_.file(), field,
                      fmt::format("value {} is not finite {}", v, std::string(row())));
    return v;
  }
  template <typename Row>
  std::optional<double> opt_number(int col, const std::string& field, Row&& row) const {
    if (is_null(col)) return std::nullopt;
    return number(col, field, row);
  }

  template <typename Row>
  std::int64_t integer(int col, const std::string& field, Row&& row) const {
    const int t = type(col);
    if (t == SQLITE_INTEGER) return sqlite3_column_int64(stmt_.get(), col);
    if (t == SQLITE_FLOAT) {
      const double v = sqlite3_column_double(stmt_.get(), col);
      if (std::isfinite(v) && v == std::floor(v) && std::abs(v) < 9e18)
        return static_cast<std::int64_t>(v);
    }
    if (t == SQLITE_NULL) throw DataError(db_.file(), field, "NULL " + std::string(row()));
    throw DataError(
        db_.file(), field,
        std::string("expected an integer, got ") + sqlite_type_name(t) + " " + std::string(row()));
  }

  std::optional<std::string> opt_text(int col) const {
    if (type(col) != SQLITE_TEXT) return std::nullopt;
    const unsigned char* p = sqlite3_column_text(stmt_.get(), col);
    return p != nullptr ? std::optional<std::string>(reinterpret_cast<const char*>(p))
                        : std::nullopt;
  }

 private:
  const LogDb& db_;
  std::string what_;
  std::unique_ptr<sqlite3_stmt, StmtFinalizer> stmt_;
};

bool LogDb::has_table(const std::string& table) const {
  Query q(*this, "SELECT 1 FROM sqlite_master WHERE type IN ('table', 'view') AND name = ?",
          "sqlite_master");
  q.bind_text(1, table);
  return q.step();
}

std::set<std::string> LogDb::columns(const std::string& table) const {
  Query q(*this, "PRAGMA table_info(" + table + ")", table);
  std::set<std::string> out;
  while (q.step()) {
    if (auto name = q.opt_text(1)) out.insert(*name);
  }
  return out;
}

struct EgoPose {
  double x = 0, y = 0, heading = 0, vx = 0, vy = 0, ax = 0, ay = 0, yaw_rate = 0;
};

struct LidarRow {
  std::string token;
  std::int64_t timestamp_us = 0;
  std::string scene;
  EgoPose ego;
};

struct SceneRow {
  std::string name;
  std::string goal_pose;  // ego_pose token or ""
  std::optional<std::string> roadblock_ids;
};

struct BoxRow {
  std::size_t track = 0;  // index into LogData::track_tokens
  scenario::AgentCategory category = scenario::AgentCategory::kVehicle;
  double x = 0, y = 0, yaw = 0, vx = 0, vy = 0, length = 0, width = 0, height = 0;
};

struct LogInfo {
  std::string logfile;
  std::string location;
  std::string map_version;
};

scenario::TrafficLightState light_state(const std::optional<std::string>& status) {
  // The devkit's CASE: green 0, yellow 1, red 2, anything else unknown.
  using S = scenario::TrafficLightState;
  if (!status) return S::kUnknown;
  if (*status == "green") return S::kGreen;
  if (*status == "yellow") return S::kYellow;
  if (*status == "red") return S::kRed;
  return S::kUnknown;
}

LogInfo read_log_info(const LogDb& db) {
  db.require("log", {"token", "logfile", "location", "map_version"});
  Query q(db, "SELECT logfile, location, map_version FROM log", "log");
  if (!q.step()) throw DataError(db.file(), "log", "table has no row");
  LogInfo info;
  info.logfile = q.opt_text(0).value_or("");
  info.location = q.opt_text(1).value_or("");
  info.map_version = q.opt_text(2).value_or("");
  if (info.location.empty() && info.map_version.empty()) {
    throw DataError(db.file(), "log.map_version",
                    "NULL or empty, and so is log.location: the map is unknown");
  }
  return info;
}

// The lidar whose point clouds form the time base: the only one, else MergedPointCloud, else the
// one with the most rows.
std::string choose_lidar(const LogDb& db, ImportReport& report, const std::string& file) {
  Query q(db,
          "SELECT lp.lidar_token, COUNT(*), l.channel FROM lidar_pc AS lp "
          "LEFT JOIN lidar AS l ON l.token = lp.lidar_token GROUP BY lp.lidar_token",
          "lidar_pc");
  struct Cand {
    std::string token;
    std::int64_t rows;
    std::string channel;
  };
  std::vector<Cand> cands;
  while (q.step()) {
    auto where = [] { return std::string("in a lidar_pc row"); };
    cands.push_back({q.token(0, "lidar_pc.lidar_token", where), q.integer(1, "lidar_pc", where),
                     q.opt_text(2).value_or("")});
  }
  if (cands.empty()) {
    throw DataError(file, "lidar_pc",
                    "table has no rows: the log has no lidar point clouds (its time base)");
  }
  if (cands.size() == 1) return cands[0].token;
  auto it = std::find_if(cands.begin(), cands.end(),
                         [](const Cand& c) { return c.channel == "MergedPointCloud"; });
  if (it == cands.end()) {
    it = std::max_element(cands.begin(), cands.end(),
                          [](const Cand& a, const Cand& b) { return a.rows < b.rows; });
  }
  report.infer(file, "",
               fmt::format("{} lidars in lidar_pc; the time base is lidar {} ('{}', {} rows)",
                           cands.size(), hex(it->token), it->channel, it->rows));
  return it->token;
}

std::vector<LidarRow> read_lidar_rows(const LogDb& db, const std::string& lidar) {
  Query q(
      db,
      "SELECT lp.token, lp.timestamp, lp.scene_token, lp.ego_pose_token, ep.token, ep.x, ep.y, "
      "ep.qw, "
      "ep.qx, ep.qy, ep.qz, ep.vx, ep.vy, ep.acceleration_x, ep.acceleration_y, ep.angular_rate_z "
      "FROM lidar_pc AS lp LEFT JOIN ego_pose AS ep ON ep.token = lp.ego_pose_token "
      "WHERE lp.lidar_token = ? ORDER BY lp.timestamp ASC",
      "lidar_pc");
  q.bind_blob(1, lidar);
  std::vector<LidarRow> rows;
  while (q.step()) {
    LidarRow r;
    r.token = q.token(0, "lidar_pc.token", [] { return std::string("in a lidar_pc row"); });
    auto where = [&] { return "in the row of lidar_pc token " + hex(r.token); };
    r.timestamp_us = q.integer(1, "lidar_pc.timestamp", where);
    r.scene = q.opt_token(2, "lidar_pc.scene_token", where);
    const std::string pose = q.token(3, "lidar_pc.ego_pose_token", where);
    if (q.is_null(4)) {
      throw DataError(db.file(), "lidar_pc.ego_pose_token",
                      "lidar_pc " + hex(r.token) + " refers to ego_pose " + hex(pose) +
                          ", which does not exist");
    }
    auto ep = [&] { return "in the row of ego_pose token " + hex(pose); };
    const double qw = q.number(7, "ego_pose.qw", ep);
    const double qx = q.number(8, "ego_pose.qx", ep);
    const double qy = q.number(9, "ego_pose.qy", ep);
    const double qz = q.number(10, "ego_pose.qz", ep);
    if (qw == 0.0 && qx == 0.0 && qy == 0.0 && qz == 0.0) {
      throw DataError(db.file(), "ego_pose.qw", "zero quaternion " + ep());
    }
    r.ego.x = q.number(5, "ego_pose.x", ep);
    r.ego.y = q.number(6, "ego_pose.y", ep);
    r.ego.heading = quaternion_yaw(qw, qx, qy, qz);
    r.ego.vx = q.number(11, "ego_pose.vx", ep);
    r.ego.vy = q.number(12, "ego_pose.vy", ep);
    r.ego.ax = q.number(13, "ego_pose.acceleration_x", ep);
    r.ego.ay = q.number(14, "ego_pose.acceleration_y", ep);
    r.ego.yaw_rate = q.opt_number(15, "ego_pose.angular_rate_z", ep).value_or(0.0);
    if (!rows.empty() && r.timestamp_us == rows.back().timestamp_us) {
      throw DataError(db.file(), "lidar_pc.timestamp",
                      fmt::format("lidar_pc {} and {} have the same timestamp {}",
                                  hex(rows.back().token), hex(r.token), r.timestamp_us));
    }
    rows.push_back(std::move(r));
  }
  if (rows.empty()) {
    throw DataError(db.file(), "lidar_pc",
                    "table has no rows: the log has no lidar point clouds (its time base)");
  }
  return rows;
}

// ============================================================================================
// GDAL/OGR: the map
// ============================================================================================

void gdal_init() {
  static std::once_flag once;
  std::call_once(once, [] { GDALAllRegister(); });
}

// GDAL prints errors to stderr by default; inside the importer they become DataErrors.
class QuietGdal {
 public:
  QuietGdal() : pusher_(CPLQuietErrorHandler) { CPLErrorReset(); }
  static std::string last_error() {
    const char* msg = CPLGetLastErrorMsg();
    return msg != nullptr && *msg != '\0' ? std::string(msg) : std::string("no detail from GDAL");
  }

 private:
  CPLErrorHandlerPusher pusher_;
};

struct CtDeleter {
  void operator()(OGRCoordinateTransformation* ct) const {
    OGRCoordinateTransformation::DestroyCT(ct);
  }
};
using CtPtr = std::unique_ptr<OGRCoordinateTransformation, CtDeleter>;

class ResultSet {
 public:
  ResultSet(GDALDataset& ds, OGRLayer* layer) : ds_(ds), layer_(layer) {}
  ResultSet(const ResultSet&) = delete;
  ResultSet& operator=(const ResultSet&) = delete;
  ResultSet(ResultSet&&) = delete;
  ResultSet& operator=(ResultSet&&) = delete;
  ~ResultSet() {
    if (layer_ != nullptr) ds_.ReleaseResultSet(layer_);
  }
  OGRLayer* get() const { return layer_; }

 private:
  GDALDataset& ds_;
  OGRLayer* layer_;
};

// Map element rows as the GPKG holds them, reprojected to the projected (UTM) frame.
struct GLane {
  Fid fid = 0;
  std::optional<Fid> group, left, right;
  std::optional<std::int64_t> index;
  std::optional<double> speed;
  Polygon polygon;
};
struct GConnector {
  Fid fid = 0;
  std::optional<Fid> exit_lane, entry_lane, group, intersection;
  std::optional<double> speed;
  std::vector<Fid> stop_lines;
  std::vector<Vec2> line;  // the layer's own geometry (fallback centerline)
};
struct GBaseline {
  std::optional<Fid> lane, connector;
  std::vector<Vec2> points;
};
struct GConnectorPolygon {
  std::optional<Fid> left, right;
  Polygon polygon;
};
struct GBlock {
  Fid fid = 0;
  std::optional<Fid> from, to, intersection;
  Polygon polygon;
};
struct GStop {
  Fid fid = 0;
  scenario::StopLineType type = scenario::StopLineType::kUnknown;
  std::vector<Fid> lanes;
  std::vector<Fid> connectors;
  Polygon polygon;
};
struct GArea {
  Fid fid = 0;
  int type = 0;
  std::vector<Polygon> parts;
};

enum MapLayer : std::size_t {
  kConnectors = 0,
  kLanes,
  kRoadblocks,
  kRoadblockConnectors,
  kStopLines,
  kIntersections,
  kCrosswalks,
  kRoadSegments,
  kGenericAreas,
  kCarparks,
  kBoundaries,
  kNumMapLayers
};
constexpr std::array<const char*, kNumMapLayers> kLayerNames = {"lane_connectors",
                                                                "lanes_polygons",
                                                                "lane_groups_polygons",
                                                                "lane_group_connectors",
                                                                "stop_polygons",
                                                                "intersections",
                                                                "crosswalks",
                                                                "road_segments",
                                                                "generic_drivable_areas",
                                                                "carpark_areas",
                                                                "boundaries"};

// GPKG fid -> scenario element id, per layer (see the file comment).
struct IdMap {
  std::array<ElementId, kNumMapLayers> offset{};
  std::array<std::unordered_set<Fid>, kNumMapLayers> fids;  // every fid of the layer, whole map
  std::vector<std::string> notes;

  ElementId id(MapLayer layer, Fid fid) const { return offset[layer] + fid; }
  bool has(MapLayer layer, Fid fid) const { return fids[layer].count(fid) != 0; }

  void build() {
    Fid max_fid = 0;
    for (const auto& s : fids) {
      for (Fid f : s) max_fid = std::max(max_fid, f);
    }
    ElementId base = 10;
    while (base <= max_fid) base *= 10;
    std::unordered_set<ElementId> taken;
    for (std::size_t l = 0; l < kNumMapLayers; ++l) {
      const bool collides =
          std::any_of(fids[l].begin(), fids[l].end(), [&](Fid f) { return taken.count(f) != 0; });
      offset[l] = collides ? static_cast<ElementId>(l + 1) * base : 0;
      if (collides) {
        notes.push_back(
            fmt::format("ids: {} fids collide with an earlier layer's; its ids are {} + fid",
                        kLayerNames[l], offset[l]));
      }
      for (Fid f : fids[l]) taken.insert(offset[l] + f);
    }
  }
};

struct RawMap {
  std::string crs;  // "EPSG:32619"
  std::vector<GLane> lanes;
  std::vector<GConnector> connectors;
  std::unordered_map<Fid, GBaseline> lane_baselines;       // by lane fid
  std::unordered_map<Fid, GBaseline> connector_baselines;  // by connector fid
  std::unordered_map<Fid, std::vector<Vec2>> boundaries;
  std::unordered_map<Fid, GConnectorPolygon> connector_polygons;  // by connector fid
  std::vector<GBlock> roadblocks;
  std::vector<GBlock> roadblock_connectors;
  std::vector<GStop> stop_lines;
  std::vector<GArea> intersections, crosswalks, road_segments, generic_areas, carparks;
  IdMap ids;
  std::vector<std::string> notes;
};

class GpkgReader {
 public:
  explicit GpkgReader(const fs::path& path) : file_(path.string()) {
    gdal_init();
    QuietGdal quiet;
    const char* drivers[] = {"GPKG", nullptr};
    ds_.reset(GDALDataset::Open(path.c_str(), GDAL_OF_VECTOR | GDAL_OF_READONLY, drivers, nullptr,
                                nullptr));
    if (!ds_)
      throw DataError(file_, "",
                      "cannot open as a GeoPackage (GDAL: " + QuietGdal::last_error() + ")");
    read_meta();
  }

  const std::string& file() const { return file_; }
  const std::string& crs() const { return crs_; }

  /// Every map element whose envelope meets `region` (projected metres).
  RawMap read(const geometry::Aabb& region, ImportReport& report, const std::string& log_file);

 private:
  void read_meta();
  OGRLayer* layer(const char* name, bool required) {
    OGRLayer* l = nullptr;
    {
      QuietGdal quiet;
      l = ds_->GetLayerByName(name);
    }
    if (l == nullptr && required) {
      throw DataError(file_, name, "layer is missing (not a nuPlan map?)");
    }
    return l;
  }
  int field(OGRLayer* l, const char* name, bool required) const {
    const int i = l->GetLayerDefn()->GetFieldIndex(name);
    if (i < 0 && required) {
      throw DataError(file_, std::string(l->GetName()) + "." + name, "field is missing");
    }
    return i;
  }

  // Source CRS (the layer's, or EPSG:4326 when it has none) -> projected CRS, and back.
  struct Transforms {
    CtPtr forward;
    CtPtr inverse;
  };
  Transforms& transforms(OGRLayer* l);

  // Features of `l` intersecting the region, reprojected; calls fn(feature, geometry).
  template <typename Fn>
  void for_each(OGRLayer* l, const geometry::Aabb& region, Fn&& fn);

  std::optional<Fid> fid_field(OGRFeature& f, int i, const char* layer, const char* name) const;
  std::vector<Fid> fid_list(OGRFeature& f, int i, const char* layer, const char* name) const;
  std::optional<double> real_field(OGRFeature& f, int i) const;

  std::vector<Vec2> line(const OGRGeometry* g, const char* layer, GIntBig fid) const;
  std::vector<Polygon> polygons(const OGRGeometry* g, const char* layer, GIntBig fid) const;
  Polygon largest(const std::vector<Polygon>& parts) const;

  std::string file_;
  GDALDatasetUniquePtr ds_;
  std::string crs_;
  OGRSpatialReference target_;
  std::map<std::string, Transforms> transforms_;  // by source CRS WKT
  std::vector<std::string> notes_;
};

void GpkgReader::read_meta() {
  OGRLayer* meta = ds_->GetLayerByName("meta");
  std::unique_ptr<ResultSet> rs;
  if (meta == nullptr) {
    QuietGdal quiet;
    rs = std::make_unique<ResultSet>(
        *ds_, ds_->ExecuteSQL("SELECT key, value FROM meta", nullptr, nullptr));
    meta = rs->get();
  }
  if (meta == nullptr) {
    throw DataError(file_, "meta",
                    "table is missing (it names the map's projected coordinate system)");
  }
  const int key = meta->GetLayerDefn()->GetFieldIndex("key");
  const int value = meta->GetLayerDefn()->GetFieldIndex("value");
  if (key < 0) throw DataError(file_, "meta.key", "column is missing");
  if (value < 0) throw DataError(file_, "meta.value", "column is missing");
  std::optional<std::string> projected;
  meta->ResetReading();
  for (OGRFeatureUniquePtr f(meta->GetNextFeature()); f; f.reset(meta->GetNextFeature())) {
    if (f->IsFieldSetAndNotNull(key) &&
        std::string(f->GetFieldAsString(key)) == "projectedCoordSystem") {
      projected = f->IsFieldSetAndNotNull(value) ? f->GetFieldAsString(value) : "";
    }
  }
  if (!projected) throw DataError(file_, "meta.projectedCoordSystem", "key is missing");
  if (projected->empty()) throw DataError(file_, "meta.projectedCoordSystem", "value is empty");
  {
    QuietGdal quiet;
    if (target_.SetFromUserInput(projected->c_str()) != OGRERR_NONE) {
      throw DataError(file_, "meta.projectedCoordSystem",
                      "'" + *projected + "' is not a coordinate system PROJ knows (" +
                          QuietGdal::last_error() + ")");
    }
  }
  if (!target_.IsProjected()) {
    throw DataError(file_, "meta.projectedCoordSystem",
                    "'" + *projected + "' is not a projected (metric) coordinate system");
  }
  target_.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  const char* auth = target_.GetAuthorityName(nullptr);
  const char* code = target_.GetAuthorityCode(nullptr);
  crs_ = auth != nullptr && code != nullptr ? std::string(auth) + ":" + code : *projected;
}

GpkgReader::Transforms& GpkgReader::transforms(OGRLayer* l) {
  OGRSpatialReference src;
  const OGRSpatialReference* layer_srs = l->GetSpatialRef();
  if (layer_srs != nullptr) {
    src = *layer_srs;
  } else {
    src.importFromEPSG(4326);
    notes_.push_back(std::string("map: layer ") + l->GetName() +
                     " has no CRS; read as EPSG:4326 lon/lat");
  }
  src.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  char* wkt_raw = nullptr;
  src.exportToWkt(&wkt_raw);
  const std::string wkt = wkt_raw != nullptr ? wkt_raw : "";
  CPLFree(wkt_raw);
  auto it = transforms_.find(wkt);
  if (it != transforms_.end()) return it->second;
  QuietGdal quiet;
  Transforms t;
  t.forward.reset(OGRCreateCoordinateTransformation(&src, &target_));
  t.inverse.reset(OGRCreateCoordinateTransformation(&target_, &src));
  if (!t.forward || !t.inverse) {
    throw DataError(file_, "meta.projectedCoordSystem",
                    std::string("no transformation from layer ") + l->GetName() + "'s CRS to " +
                        crs_ + " (" + QuietGdal::last_error() + ")");
  }
  return transforms_.emplace(wkt, std::move(t)).first->second;
}

template <typename Fn>
void GpkgReader::for_each(OGRLayer* l, const geometry::Aabb& region, Fn&& fn) {
  Transforms& t = transforms(l);
  // The region in the layer's own CRS: the box's outline, densified, transformed back.
  std::vector<double> xs, ys;
  for (int i = 0; i <= 8; ++i) {
    const double u = i / 8.0;
    const double x = region.min.x + u * (region.max.x - region.min.x);
    const double y = region.min.y + u * (region.max.y - region.min.y);
    xs.insert(xs.end(), {x, x, region.min.x, region.max.x});
    ys.insert(ys.end(), {region.min.y, region.max.y, y, y});
  }
  {
    QuietGdal quiet;
    if (!t.inverse->Transform(static_cast<int>(xs.size()), xs.data(), ys.data())) {
      throw DataError(
          file_, "meta.projectedCoordSystem",
          fmt::format(
              "the log's area (x {:.0f}..{:.0f}, y {:.0f}..{:.0f} in {}) cannot be mapped to "
              "layer {}'s CRS: wrong projected coordinate system?",
              region.min.x, region.max.x, region.min.y, region.max.y, crs_, l->GetName()));
    }
  }
  const auto [x0, x1] = std::minmax_element(xs.begin(), xs.end());
  const auto [y0, y1] = std::minmax_element(ys.begin(), ys.end());
  const double pad_x = 0.05 * (*x1 - *x0) + 1e-9;
  const double pad_y = 0.05 * (*y1 - *y0) + 1e-9;
  l->SetSpatialFilterRect(*x0 - pad_x, *y0 - pad_y, *x1 + pad_x, *y1 + pad_y);
  l->ResetReading();
  QuietGdal quiet;
  for (OGRFeatureUniquePtr f(l->GetNextFeature()); f; f.reset(l->GetNextFeature())) {
    OGRGeometry* g = f->GetGeometryRef();
    if (g == nullptr || g->IsEmpty()) {
      notes_.push_back(
          fmt::format("map: {} fid {} has no geometry; skipped", l->GetName(), f->GetFID()));
      continue;
    }
    if (g->transform(t.forward.get()) != OGRERR_NONE) {
      throw DataError(file_, l->GetName(),
                      fmt::format("fid {}: reprojection to {} failed ({})", f->GetFID(), crs_,
                                  QuietGdal::last_error()));
    }
    fn(*f, *g);
  }
  l->SetSpatialFilter(nullptr);
  if (CPLGetLastErrorType() >= CE_Failure) {
    throw DataError(file_, l->GetName(),
                    "cannot read the layer (GDAL: " + QuietGdal::last_error() + ")");
  }
}

std::optional<Fid> GpkgReader::fid_field(OGRFeature& f, int i, const char* layer,
                                         const char* name) const {
  if (i < 0 || !f.IsFieldSetAndNotNull(i)) return std::nullopt;
  const OGRFieldType t = f.GetFieldDefnRef(i)->GetType();
  if (t == OFTInteger || t == OFTInteger64) return f.GetFieldAsInteger64(i);
  auto bad = [&](const std::string& got) {
    return DataError(file_, std::string(layer) + "." + name,
                     fmt::format("fid {}: expected an integer id, got '{}'", f.GetFID(), got));
  };
  if (t == OFTReal) {
    const double v = f.GetFieldAsDouble(i);
    if (!std::isfinite(v) || v != std::floor(v)) throw bad(f.GetFieldAsString(i));
    return static_cast<Fid>(v);
  }
  std::string s = f.GetFieldAsString(i);
  s.erase(std::remove_if(s.begin(), s.end(), [](unsigned char c) { return std::isspace(c); }),
          s.end());
  if (s.empty()) return std::nullopt;
  Fid v = 0;
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size()) throw bad(s);
  return v;
}

// "12,13, 14" (the devkit splits on commas after removing spaces); also accepts spaces alone.
std::vector<Fid> GpkgReader::fid_list(OGRFeature& f, int i, const char* layer,
                                      const char* name) const {
  std::vector<Fid> out;
  if (i < 0 || !f.IsFieldSetAndNotNull(i)) return out;
  const OGRFieldType t = f.GetFieldDefnRef(i)->GetType();
  if (t != OFTString) {
    if (auto v = fid_field(f, i, layer, name)) out.push_back(*v);
    return out;
  }
  const std::string s = f.GetFieldAsString(i);
  std::size_t k = 0;
  while (k < s.size()) {
    while (k < s.size() && (s[k] == ',' || std::isspace(static_cast<unsigned char>(s[k])))) ++k;
    std::size_t e = k;
    while (e < s.size() && s[e] != ',' && !std::isspace(static_cast<unsigned char>(s[e]))) ++e;
    if (e > k) {
      Fid v = 0;
      const auto [p, ec] = std::from_chars(s.data() + k, s.data() + e, v);
      if (ec != std::errc() || p != s.data() + e) {
        throw DataError(
            file_, std::string(layer) + "." + name,
            fmt::format("fid {}: expected a comma-separated list of ids, got '{}'", f.GetFID(), s));
      }
      out.push_back(v);
    }
    k = e;
  }
  return out;
}

std::optional<double> GpkgReader::real_field(OGRFeature& f, int i) const {
  if (i < 0 || !f.IsFieldSetAndNotNull(i)) return std::nullopt;
  const double v = f.GetFieldAsDouble(i);
  if (!std::isfinite(v)) return std::nullopt;  // the devkit reads NaN as "no value"
  return v;
}

std::vector<Vec2> GpkgReader::line(const OGRGeometry* g, const char* layer, GIntBig fid) const {
  const OGRwkbGeometryType t = wkbFlatten(g->getGeometryType());
  const OGRLineString* ls = nullptr;
  if (t == wkbLineString) {
    ls = g->toLineString();
  } else if (t == wkbMultiLineString) {
    // Several parts: the longest carries the path.
    double best = -1.0;
    for (const OGRLineString* part : *g->toMultiLineString()) {
      if (part->get_Length() > best) {
        best = part->get_Length();
        ls = part;
      }
    }
  }
  if (ls == nullptr) {
    throw DataError(
        file_, layer,
        fmt::format("fid {}: expected a LINESTRING, got {}", fid, g->getGeometryName()));
  }
  std::vector<Vec2> out;
  for (int i = 0; i < ls->getNumPoints(); ++i) {
    const Vec2 p{ls->getX(i), ls->getY(i)};
    if (!geometry::is_finite(p))
      throw DataError(file_, layer, fmt::format("fid {}: non-finite coordinate", fid));
    out.push_back(p);
  }
  return geometry::remove_duplicate_points(out);
}

std::vector<Polygon> GpkgReader::polygons(const OGRGeometry* g, const char* layer,
                                          GIntBig fid) const {
  auto ring = [&](const OGRLinearRing* r) {
    std::vector<Vec2> pts;
    for (int i = 0; i < r->getNumPoints(); ++i) {
      const Vec2 p{r->getX(i), r->getY(i)};
      if (!geometry::is_finite(p))
        throw DataError(file_, layer, fmt::format("fid {}: non-finite coordinate", fid));
      pts.push_back(p);
    }
    return pts;
  };
  auto convert = [&](const OGRPolygon* p) {
    Polygon out;
    if (p->getExteriorRing() != nullptr) out.outer = ring(p->getExteriorRing());
    for (int k = 0; k < p->getNumInteriorRings(); ++k)
      out.holes.push_back(ring(p->getInteriorRing(k)));
    return out.normalized();
  };
  std::vector<Polygon> out;
  const OGRwkbGeometryType t = wkbFlatten(g->getGeometryType());
  if (t == wkbPolygon) {
    out.push_back(convert(g->toPolygon()));
  } else if (t == wkbMultiPolygon) {
    for (const OGRPolygon* p : *g->toMultiPolygon()) out.push_back(convert(p));
  } else {
    throw DataError(file_, layer,
                    fmt::format("fid {}: expected a POLYGON, got {}", fid, g->getGeometryName()));
  }
  out.erase(std::remove_if(out.begin(), out.end(), [](const Polygon& p) { return p.empty(); }),
            out.end());
  return out;
}

Polygon GpkgReader::largest(const std::vector<Polygon>& parts) const {
  if (parts.empty()) return {};
  return *std::max_element(parts.begin(), parts.end(),
                           [](const Polygon& a, const Polygon& b) { return a.area() < b.area(); });
}

RawMap GpkgReader::read(const geometry::Aabb& region, ImportReport& report,
                        const std::string& log_file) {
  RawMap m;
  m.crs = crs_;
  std::array<OGRLayer*, kNumMapLayers> layers{};
  const std::array<bool, kNumMapLayers> required = {true,  true,  true,  true,  false, false,
                                                    false, false, false, false, false};
  for (std::size_t l = 0; l < kNumMapLayers; ++l) {
    layers[l] = layer(kLayerNames[l], required[l]);
    if (layers[l] == nullptr) notes_.push_back(std::string("map: no ") + kLayerNames[l] + " layer");
  }
  OGRLayer* baselines = layer("baseline_paths", true);
  OGRLayer* connector_polys = layer("gen_lane_connectors_scaled_width_polygons", false);
  if (connector_polys == nullptr) {
    notes_.emplace_back(
        "map: no gen_lane_connectors_scaled_width_polygons layer; connector polygons built "
        "from their boundaries");
  }

  // Every fid of the id-carrying layers (whole map), to keep the id mapping map-wide.
  {
    QuietGdal quiet;
    for (std::size_t l = 0; l < kNumMapLayers; ++l) {
      OGRLayer* lyr = layers[l];
      if (lyr == nullptr) continue;
      CPLStringList ignored;
      ignored.AddString("OGR_GEOMETRY");
      ignored.AddString("OGR_STYLE");
      OGRFeatureDefn* defn = lyr->GetLayerDefn();
      for (int i = 0; i < defn->GetFieldCount(); ++i)
        ignored.AddString(defn->GetFieldDefn(i)->GetNameRef());
      lyr->SetIgnoredFields(const_cast<const char**>(ignored.List()));
      lyr->SetSpatialFilter(nullptr);
      lyr->ResetReading();
      for (OGRFeatureUniquePtr f(lyr->GetNextFeature()); f; f.reset(lyr->GetNextFeature())) {
        m.ids.fids[l].insert(f->GetFID());
      }
      lyr->SetIgnoredFields(nullptr);
    }
  }
  m.ids.build();

  // ---- lanes ----
  {
    OGRLayer* l = layers[kLanes];
    const char* n = kLayerNames[kLanes];
    const int group = field(l, "lane_group_fid", true);
    const int index = field(l, "lane_index", false);
    const int speed = field(l, "speed_limit_mps", false);
    const int left = field(l, "left_boundary_fid", false);
    const int right = field(l, "right_boundary_fid", false);
    for_each(l, region, [&](OGRFeature& f, const OGRGeometry& g) {
      GLane lane;
      lane.fid = f.GetFID();
      lane.group = fid_field(f, group, n, "lane_group_fid");
      lane.index = fid_field(f, index, n, "lane_index");
      lane.speed = real_field(f, speed);
      lane.left = fid_field(f, left, n, "left_boundary_fid");
      lane.right = fid_field(f, right, n, "right_boundary_fid");
      lane.polygon = largest(polygons(&g, n, lane.fid));
      m.lanes.push_back(std::move(lane));
    });
  }
  // ---- lane connectors ----
  {
    OGRLayer* l = layers[kConnectors];
    const char* n = kLayerNames[kConnectors];
    const int exit = field(l, "exit_lane_fid", true);
    const int entry = field(l, "entry_lane_fid", true);
    const int group = field(l, "lane_group_connector_fid", true);
    const int inter = field(l, "intersection_fid", false);
    const int speed = field(l, "speed_limit_mps", false);
    const int stops = field(l, "traffic_light_stop_line_fids", false);
    for_each(l, region, [&](OGRFeature& f, const OGRGeometry& g) {
      GConnector c;
      c.fid = f.GetFID();
      c.exit_lane = fid_field(f, exit, n, "exit_lane_fid");
      c.entry_lane = fid_field(f, entry, n, "entry_lane_fid");
      c.group = fid_field(f, group, n, "lane_group_connector_fid");
      c.intersection = fid_field(f, inter, n, "intersection_fid");
      c.speed = real_field(f, speed);
      c.stop_lines = fid_list(f, stops, n, "traffic_light_stop_line_fids");
      c.line = line(&g, n, c.fid);
      m.connectors.push_back(std::move(c));
    });
  }
  // ---- baseline paths ----
  {
    const char* n = "baseline_paths";
    const int lane = field(baselines, "lane_fid", true);
    const int conn = field(baselines, "lane_connector_fid", true);
    for_each(baselines, region, [&](OGRFeature& f, const OGRGeometry& g) {
      GBaseline b;
      b.lane = fid_field(f, lane, n, "lane_fid");
      b.connector = fid_field(f, conn, n, "lane_connector_fid");
      b.points = line(&g, n, f.GetFID());
      if (b.points.size() < 2) {
        notes_.push_back(
            fmt::format("map: baseline_paths fid {} has fewer than 2 points; skipped", f.GetFID()));
        return;
      }
      if (b.lane) m.lane_baselines.emplace(*b.lane, b);
      if (b.connector) m.connector_baselines.emplace(*b.connector, b);
    });
  }
  // ---- boundaries ----
  if (OGRLayer* l = layers[kBoundaries]) {
    for_each(l, region, [&](OGRFeature& f, const OGRGeometry& g) {
      m.boundaries.emplace(f.GetFID(), line(&g, kLayerNames[kBoundaries], f.GetFID()));
    });
  }
  // ---- connector polygons ----
  if (connector_polys != nullptr) {
    const char* n = "gen_lane_connectors_scaled_width_polygons";
    const int conn = field(connector_polys, "lane_connector_fid", true);
    const int left = field(connector_polys, "left_boundary_fid", false);
    const int right = field(connector_polys, "right_boundary_fid", false);
    for_each(connector_polys, region, [&](OGRFeature& f, const OGRGeometry& g) {
      const auto c = fid_field(f, conn, n, "lane_connector_fid");
      if (!c) return;
      GConnectorPolygon p;
      p.left = fid_field(f, left, n, "left_boundary_fid");
      p.right = fid_field(f, right, n, "right_boundary_fid");
      p.polygon = largest(polygons(&g, n, f.GetFID()));
      m.connector_polygons.emplace(*c, std::move(p));
    });
  }
  // ---- roadblocks and roadblock connectors ----
  for_each(layers[kRoadblocks], region, [&](OGRFeature& f, const OGRGeometry& g) {
    GBlock b;
    b.fid = f.GetFID();
    b.polygon = largest(polygons(&g, kLayerNames[kRoadblocks], b.fid));
    m.roadblocks.push_back(std::move(b));
  });
  {
    OGRLayer* l = layers[kRoadblockConnectors];
    const char* n = kLayerNames[kRoadblockConnectors];
    const int from = field(l, "from_lane_group_fid", true);
    const int to = field(l, "to_lane_group_fid", true);
    const int inter = field(l, "intersection_fid", false);
    for_each(l, region, [&](OGRFeature& f, const OGRGeometry& g) {
      GBlock b;
      b.fid = f.GetFID();
      b.from = fid_field(f, from, n, "from_lane_group_fid");
      b.to = fid_field(f, to, n, "to_lane_group_fid");
      b.intersection = fid_field(f, inter, n, "intersection_fid");
      b.polygon = largest(polygons(&g, n, b.fid));
      m.roadblock_connectors.push_back(std::move(b));
    });
  }
  // ---- stop lines ----
  if (OGRLayer* l = layers[kStopLines]) {
    const char* n = kLayerNames[kStopLines];
    const int type = field(l, "stop_polygon_type_fid", false);
    const int lanes = field(l, "lane_fids", false);
    const int conns = field(l, "lane_connector_fids", false);
    for_each(l, region, [&](OGRFeature& f, const OGRGeometry& g) {
      GStop s;
      s.fid = f.GetFID();
      const auto t = fid_field(f, type, n, "stop_polygon_type_fid");
      s.type = t && *t >= 0 && *t <= 5 ? static_cast<scenario::StopLineType>(*t)
                                       : scenario::StopLineType::kUnknown;
      s.lanes = fid_list(f, lanes, n, "lane_fids");
      s.connectors = fid_list(f, conns, n, "lane_connector_fids");
      s.polygon = largest(polygons(&g, n, s.fid));
      m.stop_lines.push_back(std::move(s));
    });
  }
  // ---- areas ----
  auto areas = [&](MapLayer which, std::vector<GArea>& out, const char* type_field) {
    OGRLayer* l = layers[which];
    if (l == nullptr) return;
    const int type = type_field != nullptr ? field(l, type_field, false) : -1;
    for_each(l, region, [&](OGRFeature& f, const OGRGeometry& g) {
      GArea a;
      a.fid = f.GetFID();
      if (auto t =
              fid_field(f, type, kLayerNames[which], type_field != nullptr ? type_field : "")) {
        a.type = static_cast<int>(*t);
      }
      a.parts = polygons(&g, kLayerNames[which], a.fid);
      if (!a.parts.empty()) out.push_back(std::move(a));
    });
  };
  areas(kIntersections, m.intersections, "intersection_type_fid");
  areas(kCrosswalks, m.crosswalks, nullptr);
  areas(kRoadSegments, m.road_segments, nullptr);
  areas(kGenericAreas, m.generic_areas, nullptr);
  areas(kCarparks, m.carparks, nullptr);

  // A log whose ego never comes near a lane of the map was paired with the wrong map, or the map
  // names the wrong projected CRS.
  if (m.lanes.empty() && !m.ids.fids[kLanes].empty()) {
    OGREnvelope env;
    std::string where;
    QuietGdal quiet;
    if (layers[kLanes]->GetExtent(&env, TRUE) == OGRERR_NONE) {
      double x = 0.5 * (env.MinX + env.MaxX);
      double y = 0.5 * (env.MinY + env.MaxY);
      if (transforms(layers[kLanes]).forward->Transform(1, &x, &y)) {
        where = fmt::format(
            " (its lanes lie around x {:.0f}, y {:.0f}; the log's ego around x {:.0f}, y {:.0f})",
            x, y, 0.5 * (region.min.x + region.max.x), 0.5 * (region.min.y + region.max.y));
      }
    }
    throw DataError(file_, "meta.projectedCoordSystem",
                    "no lane of the map lies near the log's ego path in " + crs_ + where +
                        ": wrong map for this log, or a wrong projected coordinate system");
  }
  for (const auto& n : m.ids.notes) m.notes.push_back(n);
  for (const auto& n : notes_) {
    m.notes.push_back(n);
    if (n.find("skipped") != std::string::npos) report.skip(log_file, "", n);
  }
  return m;
}

// ============================================================================================
// Map resolution
// ============================================================================================

fs::path resolve_map(const ImportOptions& options, const LogInfo& log, const std::string& db_file,
                     std::vector<std::string>& notes) {
  std::error_code ec;
  if (options.nuplan_map) {
    const fs::path& p = *options.nuplan_map;
    if (!fs::is_regular_file(p, ec))
      throw DataError(p.string(), "", "no such map file (--nuplan-map)");
    notes.push_back("map: " + p.string() + " (given)");
    return p;
  }
  fs::path root;
  std::string root_from;
  if (options.nuplan_maps_root) {
    root = *options.nuplan_maps_root;
    root_from = "--nuplan-maps-root";
  } else {
    throw DataError(db_file, "log.map_version",
                    "no map for map '" +
                        (log.map_version.empty() ? log.location : log.map_version) +
                        "': give --nuplan-map, --nuplan-maps-root or set $NUPLAN_MAPS_ROOT");
  }
  if (!fs::is_directory(root, ec))
    throw DataError(root.string(), "", "maps root is not a directory (" + root_from + ")");

  // Maps are filed under log.map_version (e.g. us-nv-las-vegas-strip); log.location is a looser
  // label (las_vegas), tried second.
  std::vector<std::string> names;
  for (const std::string& n : {log.map_version, log.location}) {
    if (!n.empty() && std::find(names.begin(), names.end(), n) == names.end()) names.push_back(n);
  }
  const fs::path json_path = root / "nuplan-maps-v1.0.json";
  nlohmann::json versions;
  if (fs::is_regular_file(json_path, ec)) {
    std::ifstream in(json_path);
    try {
      versions = nlohmann::json::parse(in);
    } catch (const nlohmann::json::exception& e) {
      throw DataError(json_path.string(), "", std::string("not valid JSON: ") + e.what());
    }
    if (!versions.is_object())
      throw DataError(json_path.string(), "", "expected a JSON object keyed by map name");
  }
  std::vector<std::string> tried;
  for (const std::string& name : names) {
    if (versions.is_object() && versions.contains(name)) {
      const auto& entry = versions[name];
      if (!entry.is_object() || !entry.contains("version") || !entry["version"].is_string()) {
        throw DataError(json_path.string(), name + ".version", "expected a string");
      }
      fs::path p = root / name / entry["version"].get<std::string>() / "map.gpkg";
      if (fs::is_regular_file(p, ec)) {
        notes.push_back("map: " + p.string() + " (version from nuplan-maps-v1.0.json)");
        return p;
      }
      tried.push_back(p.string());
    }
    // No version file, or it does not list the map: use the only version directory there is.
    std::vector<fs::path> found;
    if (fs::is_directory(root / name, ec)) {
      for (const auto& e : fs::directory_iterator(root / name, ec)) {
        if (e.is_directory() && fs::is_regular_file(e.path() / "map.gpkg", ec))
          found.push_back(e.path() / "map.gpkg");
      }
    }
    if (found.size() == 1) {
      notes.push_back("map: " + found[0].string() + " (the only version of " + name + ")");
      return found[0];
    }
    if (found.size() > 1) {
      throw DataError(
          db_file, "log.map_version",
          fmt::format("{} versions of map '{}' under {} and {} does not say which to use",
                      found.size(), name, root.string(), json_path.string()));
    }
    tried.push_back((root / name / "<version>" / "map.gpkg").string());
  }
  std::string list;
  for (const auto& t : tried) list += (list.empty() ? "" : ", ") + t;
  throw DataError(db_file, "log.map_version",
                  "map '" + names.front() + "' not found under " + root.string() + " (" +
                      root_from + "); looked for " + list);
}

// ============================================================================================
// Scenario assembly
// ============================================================================================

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

// Points along the ego path no more than kPathSampleM apart (plus the last one).
struct PathSamples {
  std::vector<Vec2> points;
  geometry::Aabb bounds;
};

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

// A boundary in the driving direction of `center` (nuPlan stores shared boundaries either way).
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

// The lanes and connectors the expert drove, in order: at each step the lane containing the rear
// axle, preferring the current one, then its successors, then route roadblocks, then heading.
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

// The entries of `key` in one of the index's maps; none when it has no entry.
template <class V>
const std::vector<V>& entries(const std::unordered_map<Fid, std::vector<V>>& map, Fid key) {
  static const std::vector<V> none;
  const auto it = map.find(key);
  return it == map.end() ? none : it->second;
}

// The map elements within `radius` of the ego path, in the scenario frame (`origin` subtracted).
scenario::MapData crop_map(const RawMap& raw, const RawMapIndex& index, const PathSamples& path,
                           double radius, Vec2 origin, double default_lane_width_m,
                           ImportReport& report, const std::string& file,
                           const std::string& scenario_id) {
  const IdMap& ids = raw.ids;
  scenario::MapData md;
  std::unordered_set<Fid> kept_lanes, kept_conns, kept_blocks, kept_rbcs, kept_stops, kept_inters;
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

  auto add_boundaries = [&](scenario::Lane& lane, std::optional<Fid> left, std::optional<Fid> right,
                            const std::vector<Vec2>& center_global) {
    for (auto [fid, target] :
         {std::pair{left, &lane.left_boundary}, std::pair{right, &lane.right_boundary}}) {
      if (!fid) continue;
      auto it = raw.boundaries.find(*fid);
      if (it == raw.boundaries.end() || it->second.size() < 2) continue;
      *target = Polyline(shifted(oriented(it->second, center_global), origin));
    }
  };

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
  for (const GArea& g : raw.crosswalks) {
    for (const Polygon& p : g.parts) {
      if (!polygon_near(p, path, radius)) continue;
      md.crosswalks.push_back(
          {ids.id(kCrosswalks, g.fid), std::to_string(g.fid), shifted(p, origin)});
    }
  }
  // Drivable area: road segments, intersections, generic drivable areas and car parks (every
  // part of a multi-polygon; the parts share the element's id).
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
  return md;
}

}  // namespace

// ============================================================================================
// The importer
// ============================================================================================

std::vector<Scenario> NuplanImporter::import_file_impl(const std::filesystem::path& path,
                                                       ImportReport& report) {
  const std::string file = path.string();
  const LogDb db(path, file);
  db.require("lidar_pc", {"token", "ego_pose_token", "lidar_token", "scene_token", "timestamp"});
  db.require("ego_pose", {"token", "x", "y", "qw", "qx", "qy", "qz", "vx", "vy", "acceleration_x",
                          "acceleration_y", "angular_rate_z"});
  db.require("lidar_box", {"token", "lidar_pc_token", "track_token", "x", "y", "yaw", "vx", "vy",
                           "length", "width", "height"});
  db.require("track", {"token", "category_token", "length", "width", "height"});
  db.require("category", {"token", "name"});
  db.require("scene", {"token", "goal_ego_pose_token", "roadblock_ids"});
  db.require("scenario_tag", {"lidar_pc_token", "type"});
  db.require("traffic_light_status", {"lidar_pc_token", "lane_connector_id", "status"});
  db.require("lidar", {"token", "channel"});
  const LogInfo log = read_log_info(db);
  const std::string log_name = path.stem().string();

  // ---- time base and ego ----
  const std::string lidar = choose_lidar(db, report, file);
  const std::vector<LidarRow> rows = read_lidar_rows(db, lidar);
  const std::size_t n_rows = rows.size();
  std::unordered_map<std::string, std::size_t> row_of;
  row_of.reserve(n_rows);
  for (std::size_t i = 0; i < n_rows; ++i) row_of.emplace(rows[i].token, i);

  // ---- scenario tags -> plans ----
  std::map<std::size_t, std::set<std::string>> tagged;  // lidar row -> types
  {
    Query q(db, "SELECT lidar_pc_token, type FROM scenario_tag", "scenario_tag");
    std::size_t unknown = 0;
    while (q.step()) {
      const std::string tk = q.token(0, "scenario_tag.lidar_pc_token",
                                     [] { return std::string("in a scenario_tag row"); });
      const auto type = q.opt_text(1);
      auto it = row_of.find(tk);
      if (it == row_of.end()) {
        ++unknown;
        continue;
      }
      if (!type || type->empty()) {
        report.skip(file, "", "a scenario_tag row at lidar_pc " + hex(tk) + " has no type");
        continue;
      }
      tagged[it->second].insert(*type);
    }
    if (unknown > 0) {
      report.skip(file, "",
                  fmt::format("{} scenario_tag rows refer to lidar_pc tokens not in the time base",
                              unknown));
    }
  }
  if (tagged.empty()) {
    report.skip(file, "", "no scenario_tag rows: nothing to extract");
    return {};
  }

  const std::int64_t duration_us = std::llround(options_.nuplan_scenario_duration_s * 1e6);
  const std::int64_t offset_us = std::llround(kExtractionOffsetS * 1e6);
  const auto history_steps =
      static_cast<std::size_t>(std::floor(options_.nuplan_history_s / kStepS + 1e-6));
  const auto future_steps =
      static_cast<std::size_t>(std::floor(options_.nuplan_future_s / kStepS + 1e-6));
  std::vector<Plan> plans;
  for (const auto& [row, types] : tagged) {
    if (!plans.empty() && rows[row].timestamp_us - rows[plans.back().anchor].timestamp_us <=
                              std::llround(kNearbyTagS * 1e6)) {
      Plan& p = plans.back();
      p.merged.push_back(row);
      for (const auto& t : types) {
        if (std::find(p.types.begin(), p.types.end(), t) == p.types.end()) p.types.push_back(t);
      }
      std::sort(p.types.begin(), p.types.end());
      continue;
    }
    Plan p;
    p.anchor = row;
    p.types.assign(types.begin(), types.end());
    plans.push_back(std::move(p));
  }
  for (Plan& p : plans) {
    const std::int64_t t0 = rows[p.anchor].timestamp_us + offset_us;
    const auto first =
        std::lower_bound(rows.begin(), rows.end(), t0,
                         [](const LidarRow& r, std::int64_t t) { return r.timestamp_us < t; });
    const std::size_t i0 = static_cast<std::size_t>(first - rows.begin());
    p.clipped_start = t0 < rows.front().timestamp_us;
    std::vector<std::size_t> window;
    for (std::size_t i = i0; i < n_rows && rows[i].timestamp_us <= t0 + duration_us;
         i += kSubsample)
      window.push_back(i);
    p.clipped_end = t0 + duration_us > rows.back().timestamp_us;
    std::vector<std::size_t> history;
    for (std::size_t k = 1; k <= history_steps && i0 >= k * kSubsample; ++k)
      history.push_back(i0 - k * kSubsample);
    std::reverse(history.begin(), history.end());
    p.current_step = static_cast<int>(history.size());
    p.window_steps = window.size();
    p.rows = history;
    p.rows.insert(p.rows.end(), window.begin(), window.end());
    if (!window.empty()) {
      for (std::size_t k = 1; k <= future_steps && window.back() + k * kSubsample < n_rows; ++k) {
        p.rows.push_back(window.back() + k * kSubsample);
      }
    }
  }
  plans.erase(std::remove_if(plans.begin(), plans.end(),
                             [&](const Plan& p) {
                               if (p.window_steps >= 2) return false;
                               report.skip(
                                   file, log_name + "-" + hex(rows[p.anchor].token),
                                   "the log has less than 2 steps of this scenario's window");
                               return true;
                             }),
              plans.end());
  if (plans.empty()) return {};

  // Rows any scenario uses.
  std::vector<char> needed(n_rows, 0);
  for (const Plan& p : plans) {
    for (std::size_t r : p.rows) needed[r] = 1;
  }

  // ---- tracked objects (one pass over lidar_box) ----
  std::vector<std::string> track_tokens;
  std::unordered_map<std::string, std::size_t> track_index;
  std::unordered_map<std::size_t, std::vector<BoxRow>> boxes;  // lidar row -> boxes
  {
    Query q(db,
            "SELECT lb.lidar_pc_token, lb.token, lb.track_token, c.name, lb.x, lb.y, lb.yaw, "
            "lb.vx, lb.vy, "
            "lb.length, lb.width, lb.height, t.length, t.width, t.height, t.token "
            "FROM lidar_box AS lb LEFT JOIN track AS t ON t.token = lb.track_token "
            "LEFT JOIN category AS c ON c.token = t.category_token",
            "lidar_box");
    std::map<std::string, std::size_t> unknown_categories;
    std::size_t orphans = 0;
    while (q.step()) {
      if (q.type(0) != SQLITE_BLOB) {
        q.token(0, "lidar_box.lidar_pc_token", [] { return std::string("in a lidar_box row"); });
      }
      auto it = row_of.find(q.raw_blob(0));
      if (it == row_of.end() || !needed[it->second]) continue;
      const std::string box =
          q.token(1, "lidar_box.token", [] { return std::string("in a lidar_box row"); });
      auto where = [&] { return "in the row of lidar_box token " + hex(box); };
      const std::string track = q.token(2, "lidar_box.track_token", where);
      if (q.is_null(15)) {
        ++orphans;
        continue;
      }
      const auto name = q.opt_text(3);
      const auto cat = name ? scenario::parse_agent_category(*name) : std::nullopt;
      if (!cat) {
        ++unknown_categories[name.value_or("<none>")];
        continue;
      }
      BoxRow b;
      b.category = *cat;
      b.x = q.number(4, "lidar_box.x", where);
      b.y = q.number(5, "lidar_box.y", where);
      b.yaw = geometry::wrap_angle(q.number(6, "lidar_box.yaw", where));
      b.vx = q.number(7, "lidar_box.vx", where);
      b.vy = q.number(8, "lidar_box.vy", where);
      auto size = [&](int col, int track_col, const char* field) {
        if (!q.is_null(col)) return q.number(col, std::string("lidar_box.") + field, where);
        return q.number(track_col, std::string("track.") + field, [&] {
          return "for lidar_box " + hex(box) + " (and lidar_box." + field + " is NULL)";
        });
      };
      b.length = size(9, 12, "length");
      b.width = size(10, 13, "width");
      b.height = q.is_null(11) && q.is_null(14) ? 0.0 : size(11, 14, "height");
      if (b.length < 0.0 || b.width < 0.0 || b.height < 0.0) {
        throw DataError(file, "lidar_box.length", "negative box size " + where());
      }
      auto [ti, inserted] = track_index.emplace(track, track_tokens.size());
      if (inserted) track_tokens.push_back(track);
      b.track = ti->second;
      boxes[it->second].push_back(b);
    }
    for (const auto& [name, count] : unknown_categories) {
      report.skip(file, "", fmt::format("{} lidar_box rows of unknown category '{}'", count, name));
    }
    if (orphans > 0)
      report.skip(file, "",
                  fmt::format("{} lidar_box rows whose track is not in the track table", orphans));
  }

  // ---- traffic lights (one pass) ----
  LightRows lights;
  {
    Query q(db, "SELECT lidar_pc_token, lane_connector_id, status FROM traffic_light_status",
            "traffic_light_status");
    while (q.step()) {
      if (q.type(0) != SQLITE_BLOB) {
        q.token(0, "traffic_light_status.lidar_pc_token",
                [] { return std::string("in a traffic_light_status row"); });
      }
      auto it = row_of.find(q.raw_blob(0));
      if (it == row_of.end() || !needed[it->second]) continue;
      if (q.is_null(1)) continue;
      const Fid lc = q.integer(1, "traffic_light_status.lane_connector_id", [&] {
        return "in a row of lidar_pc " + hex(rows[it->second].token);
      });
      lights[it->second].push_back({lc, light_state(q.opt_text(2))});
    }
  }

  // ---- scenes ----
  std::unordered_map<std::string, SceneRow> scenes;
  {
    Query q(db, "SELECT token, name, goal_ego_pose_token, roadblock_ids FROM scene", "scene");
    while (q.step()) {
      const std::string tk =
          q.token(0, "scene.token", [] { return std::string("in a scene row"); });
      auto where = [&] { return "in the row of scene token " + hex(tk); };
      SceneRow s;
      s.name = q.opt_text(1).value_or("");
      s.goal_pose = q.opt_token(2, "scene.goal_ego_pose_token", where);
      s.roadblock_ids = q.opt_text(3);
      scenes.emplace(tk, std::move(s));
    }
  }

  // ---- map ----
  std::vector<std::string> map_notes;
  const fs::path gpkg_path = resolve_map(options_, log, file, map_notes);
  GpkgReader gpkg(gpkg_path);
  const double radius = options_.nuplan_map_radius_m;
  geometry::Aabb region{
      {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()},
      {-std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()}};
  for (const Plan& p : plans) {
    for (std::size_t r : p.rows) {
      region.min = {std::min(region.min.x, rows[r].ego.x), std::min(region.min.y, rows[r].ego.y)};
      region.max = {std::max(region.max.x, rows[r].ego.x), std::max(region.max.y, rows[r].ego.y)};
    }
  }
  const double pad = radius + kMapMarginM;
  region.min = region.min - Vec2{pad, pad};
  region.max = region.max + Vec2{pad, pad};
  const RawMap raw = gpkg.read(region, report, file);
  const std::string map_name = !log.map_version.empty() ? log.map_version : log.location;

  const RawMapIndex index(raw, lights);
  {
    std::set<Fid> unknown;
    for (Fid f : index.signalised) {
      if (!raw.ids.has(kConnectors, f)) unknown.insert(f);
    }
    for (Fid f : unknown) {
      report.skip(
          file, "",
          fmt::format("traffic_light_status.lane_connector_id {}: no such lane connector in {}", f,
                      gpkg_path.string()));
    }
  }

  const IdMap& ids = raw.ids;
  std::vector<Scenario> out;
  for (const Plan& plan : plans) {
    Scenario sc;
    const LidarRow& anchor = rows[plan.anchor];
    sc.id = log_name + "-" + hex(anchor.token);
    sc.source = "nuplan";
    sc.dataset = "nuplan";
    sc.split = options_.split;
    sc.city = map_name;
    sc.tags = plan.types;
    for (const auto& t : options_.tags) {
      if (std::find(sc.tags.begin(), sc.tags.end(), t) == sc.tags.end()) sc.tags.push_back(t);
    }
    sc.dt_s = kStepS;
    sc.current_step = plan.current_step;
    // The closed loop ends with the 15 s window; the steps after it are the expert's future.
    sc.end_step = plan.current_step + static_cast<int>(plan.window_steps) - 1;
    const std::size_t n = plan.rows.size();
    const LidarRow& start = rows[plan.rows[static_cast<std::size_t>(plan.current_step)]];
    const Vec2 origin{std::round(start.ego.x), std::round(start.ego.y)};
    sc.frame = {raw.crs, origin.x, origin.y};
    sc.notes.push_back(
        fmt::format("nuplan: log {}, tag at lidar_pc {} ({:.2f} s into the log); window {} steps "
                    "from {:.1f} s before it, "
                    "{} history and {} future steps",
                    log_name, hex(anchor.token),
                    1e-6 * static_cast<double>(anchor.timestamp_us - rows.front().timestamp_us),
                    plan.window_steps, -kExtractionOffsetS, plan.current_step,
                    n - plan.window_steps - plan.current_step));
    for (std::size_t m : plan.merged) {
      sc.notes.push_back(
          fmt::format("tags: also tagged at lidar_pc {} ({:+.2f} s), merged into this scenario",
                      hex(rows[m].token),
                      1e-6 * static_cast<double>(rows[m].timestamp_us - anchor.timestamp_us)));
    }
    if (plan.clipped_start) {
      report.infer(
          file, sc.id,
          "the tag is less than 3 s into the log: the window starts at the log's first lidar_pc");
    }
    if (plan.clipped_end) {
      report.infer(file, sc.id,
                   fmt::format("the log ends before the {:.1f} s window does",
                               options_.nuplan_scenario_duration_s));
    }
    for (const auto& note : map_notes) sc.notes.push_back(note);
    for (const auto& note : raw.notes) sc.notes.push_back(note);

    // ---- time, ego ----
    sc.timestamps_us.resize(n);
    sc.ego.states.resize(n);
    sc.ego.source_id = "ego";
    for (std::size_t s = 0; s < n; ++s) {
      const LidarRow& r = rows[plan.rows[s]];
      sc.timestamps_us[s] = r.timestamp_us;
      scenario::EgoState& e = sc.ego.states[s];
      e.x = r.ego.x - origin.x;
      e.y = r.ego.y - origin.y;
      e.heading = geometry::wrap_angle(r.ego.heading);
      e.v_lon = r.ego.vx;
      e.v_lat = r.ego.vy;
      e.a_lon = r.ego.ax;
      e.a_lat = r.ego.ay;
      e.yaw_rate = r.ego.yaw_rate;
      e.steering_angle = 0.0;
      e.valid = true;
    }

    // ---- tracks: every object seen in the scenario, in order of first appearance ----
    {
      std::unordered_map<std::size_t, std::size_t> slot;  // track index -> sc.tracks index
      std::size_t duplicates = 0;
      for (std::size_t s = 0; s < n; ++s) {
        auto it = boxes.find(plan.rows[s]);
        if (it == boxes.end()) continue;
        std::vector<const BoxRow*> here;
        for (const BoxRow& b : it->second) here.push_back(&b);
        std::sort(here.begin(), here.end(), [&](const BoxRow* a, const BoxRow* b) {
          return track_tokens[a->track] < track_tokens[b->track];
        });
        for (const BoxRow* b : here) {
          auto [si, inserted] = slot.emplace(b->track, sc.tracks.size());
          if (inserted) {
            scenario::Track t;
            t.id = static_cast<std::int64_t>(sc.tracks.size()) + 1;
            t.source_id = hex(track_tokens[b->track]);
            t.category = b->category;
            t.states.resize(n);
            sc.tracks.push_back(std::move(t));
          }
          scenario::AgentState& a = sc.tracks[si->second].states[s];
          if (a.valid) {
            ++duplicates;
            continue;
          }
          a = {b->x - origin.x, b->y - origin.y, b->yaw,    b->vx, b->vy,
               b->length,       b->width,        b->height, true};
        }
      }
      if (duplicates > 0) {
        report.skip(
            file, sc.id,
            fmt::format("{} duplicate boxes of a track in one lidar_pc (first kept)", duplicates));
      }
    }

    // ---- map crop ----
    PathSamples path;
    for (std::size_t s = 0; s < n; ++s) {
      const Vec2 p{rows[plan.rows[s]].ego.x, rows[plan.rows[s]].ego.y};
      if (path.points.empty() || geometry::distance(path.points.back(), p) >= kPathSampleM ||
          s + 1 == n) {
        path.points.push_back(p);
      }
    }
    path.bounds = {path.points.front(), path.points.front()};
    for (const Vec2& p : path.points) {
      path.bounds.min = {std::min(path.bounds.min.x, p.x), std::min(path.bounds.min.y, p.y)};
      path.bounds.max = {std::max(path.bounds.max.x, p.x), std::max(path.bounds.max.y, p.y)};
    }

    scenario::MapData md = crop_map(raw, index, path, radius, origin, options_.default_lane_width_m,
                                    report, file, sc.id);
    md.name = map_name;
    sc.notes.push_back(
        fmt::format("map: cropped to {:.0f} m around the ego path: {} lanes, {} connectors, "
                    "{} roadblocks, {} roadblock connectors, {} stop lines, {} crosswalks, "
                    "{} intersections, {} drivable areas",
                    radius, md.lanes.size(), md.lane_connectors.size(), md.roadblocks.size(),
                    md.roadblock_connectors.size(), md.stop_lines.size(), md.crosswalks.size(),
                    md.intersections.size(), md.drivable_areas.size()));
    try {
      sc.map = scenario::Map(std::move(md));
    } catch (const DataError&) {
      throw;
    } catch (const Error& e) {
      throw DataError(gpkg_path.string(), "",
                      std::string("the cropped map is inconsistent: ") + e.what());
    }

    // ---- traffic lights ----
    {
      std::map<ElementId, scenario::TrafficLightTimeline> timelines;
      for (std::size_t s = 0; s < n; ++s) {
        auto it = lights.find(plan.rows[s]);
        if (it == lights.end()) continue;
        for (const auto& [fid, state] : it->second) {
          if (!ids.has(kConnectors, fid)) continue;
          const ElementId id = ids.id(kConnectors, fid);
          const scenario::Lane* lane = sc.map.lane(id);
          if (lane == nullptr || !lane->is_connector) continue;
          auto [tl, inserted] = timelines.try_emplace(id);
          if (inserted) {
            tl->second.lane_connector_id = id;
            tl->second.states.assign(n, scenario::TrafficLightState::kUnknown);
          }
          tl->second.states[s] = state;
        }
      }
      for (auto& [id, tl] : timelines) sc.traffic_lights.push_back(std::move(tl));
    }

    // ---- route and goal, from the scene of the first planning step ----
    const auto scene_it = scenes.find(start.scene);
    if (scene_it == scenes.end()) {
      sc.notes.emplace_back(
          "route: the start lidar_pc has no scene; no route roadblocks or mission goal");
      report.skip(file, sc.id,
                  "lidar_pc " + hex(start.token) + " has no scene row: no route, no mission goal");
    } else {
      const SceneRow& scene = scene_it->second;
      // The devkit splits roadblock_ids on spaces; its schema doc says commas: accept both.
      std::vector<Fid> route_fids;
      if (scene.roadblock_ids) {
        const std::string& s = *scene.roadblock_ids;
        std::size_t k = 0;
        while (k < s.size()) {
          while (k < s.size() && (s[k] == ',' || std::isspace(static_cast<unsigned char>(s[k]))))
            ++k;
          std::size_t e = k;
          while (e < s.size() && s[e] != ',' && !std::isspace(static_cast<unsigned char>(s[e])))
            ++e;
          if (e > k) {
            Fid v = 0;
            const auto [p, ec] = std::from_chars(s.data() + k, s.data() + e, v);
            if (ec != std::errc() || p != s.data() + e) {
              throw DataError(
                  file, "scene.roadblock_ids",
                  "scene " + hex(scene_it->first) + ": expected roadblock ids, got '" + s + "'");
            }
            route_fids.push_back(v);
          }
          k = e;
        }
      }
      std::size_t unknown = 0;
      std::size_t outside = 0;
      for (Fid f : route_fids) {
        // A roadblock first, else a roadblock connector (as the planners look them up).
        ElementId id = kNoId;
        if (ids.has(kRoadblocks, f))
          id = ids.id(kRoadblocks, f);
        else if (ids.has(kRoadblockConnectors, f))
          id = ids.id(kRoadblockConnectors, f);
        if (id == kNoId) {
          ++unknown;
          continue;
        }
        if (sc.map.roadblock(id) == nullptr) {
          ++outside;
          continue;
        }
        if (sc.route.roadblock_ids.empty() || sc.route.roadblock_ids.back() != id)
          sc.route.roadblock_ids.push_back(id);
      }
      if (unknown > 0) {
        report.skip(file, sc.id,
                    fmt::format("{} of {} scene.roadblock_ids are neither roadblocks nor roadblock "
                                "connectors of the map",
                                unknown, route_fids.size()));
      }
      if (outside > 0) {
        sc.notes.push_back(
            fmt::format("route: {} of {} roadblocks lie outside the {:.0f} m crop and are left out",
                        outside, route_fids.size(), radius));
      }
      if (route_fids.empty()) sc.notes.emplace_back("route: scene.roadblock_ids is empty");

      if (scene.goal_pose.empty()) {
        sc.notes.emplace_back("goal: the scene has no goal_ego_pose_token");
      } else {
        Query q(db, "SELECT x, y, qw, qx, qy, qz FROM ego_pose WHERE token = ?", "ego_pose");
        q.bind_blob(1, scene.goal_pose);
        if (q.step()) {
          auto where = [&] {
            return "in the row of ego_pose token " + hex(scene.goal_pose) + " (a scene goal)";
          };
          const double x = q.number(0, "ego_pose.x", where);
          const double y = q.number(1, "ego_pose.y", where);
          const double h =
              quaternion_yaw(q.number(2, "ego_pose.qw", where), q.number(3, "ego_pose.qx", where),
                             q.number(4, "ego_pose.qy", where), q.number(5, "ego_pose.qz", where));
          sc.mission_goal = geometry::Pose2{x - origin.x, y - origin.y, geometry::wrap_angle(h)};
        } else {
          report.skip(file, sc.id,
                      "scene.goal_ego_pose_token " + hex(scene.goal_pose) + " is not in ego_pose");
        }
      }
    }
    std::unordered_set<ElementId> route_set(sc.route.roadblock_ids.begin(),
                                            sc.route.roadblock_ids.end());
    sc.route.lane_ids =
        expert_lanes(sc.map, sc.ego, static_cast<std::size_t>(sc.current_step), route_set);
    out.push_back(std::move(sc));
  }
  return out;
}

}  // namespace dplan::io

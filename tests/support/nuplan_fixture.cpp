#include "support/nuplan_fixture.hpp"

#include <gdal_priv.h>
#include <ogr_spatialref.h>
#include <ogrsf_frmts.h>
#include <sqlite3.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <utility>
#include <variant>

namespace dplan::test {

namespace {

namespace fs = std::filesystem;

constexpr double kPi = 3.14159265358979323846;

// ---- geometry in the intersection's local frame (metres, x east, y north) -------------------

struct P {
  double x = 0.0;
  double y = 0.0;
};
using Line = std::vector<P>;

// The map is built for the west approach (traffic heading east into the junction) and turned
// by k quarter turns counter-clockwise for the south (k=1), east (k=2) and north (k=3) ones.
P turn(P p, int k) {
  for (int i = 0; i < ((k % 4) + 4) % 4; ++i) p = {-p.y, p.x};
  return p;
}
Line turn(const Line& l, int k) {
  Line out;
  for (const P& p : l) out.push_back(turn(p, k));
  return out;
}

Line straight(P a, P b, double step = 10.0) {
  const double len = std::hypot(b.x - a.x, b.y - a.y);
  const int n = std::max(1, static_cast<int>(std::ceil(len / step)));
  Line out;
  for (int i = 0; i <= n; ++i) {
    const double u = static_cast<double>(i) / n;
    out.push_back({a.x + u * (b.x - a.x), a.y + u * (b.y - a.y)});
  }
  return out;
}

Line arc(P c, double r, double th0, double th1, int n = 16) {
  Line out;
  for (int i = 0; i <= n; ++i) {
    const double th = th0 + (th1 - th0) * i / n;
    out.push_back({c.x + r * std::cos(th), c.y + r * std::sin(th)});
  }
  return out;
}

// Parallel curve `d` metres to the left of the driving direction (vertex normals).
Line offset(const Line& l, double d) {
  Line out;
  for (std::size_t i = 0; i < l.size(); ++i) {
    const P a = l[i == 0 ? 0 : i - 1];
    const P b = l[i + 1 < l.size() ? i + 1 : i];
    const double n = std::hypot(b.x - a.x, b.y - a.y);
    out.push_back({l[i].x - d * (b.y - a.y) / n, l[i].y + d * (b.x - a.x) / n});
  }
  return out;
}

Line reversed(Line l) {
  std::reverse(l.begin(), l.end());
  return l;
}

// Outer ring (open) enclosed by a left and a right boundary in driving direction.
Line ring_between(const Line& left, const Line& right) {
  Line ring = left;
  for (auto it = right.rbegin(); it != right.rend(); ++it) ring.push_back(*it);
  return ring;
}

Line rect(double x0, double y0, double x1, double y1) {
  return {{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}};
}

// ---- motion -----------------------------------------------------------------------------

constexpr double kHalf = 17.0;  // intersection half size; lanes end at |x| = 17
constexpr double kArm = 150.0;  // arm length from the centre
constexpr double kLaneW = 3.5;
constexpr double kLeftR = kHalf + 0.5 * kLaneW;     // left-turn radius (inner lane)
constexpr double kRightR = kHalf - 1.5 * kLaneW;    // right-turn radius (outer lane)
constexpr double kPathStartX = -38.0;               // ego rear axle at t = 0
constexpr double kArcStart = -kHalf - kPathStartX;  // s where the left turn begins (21 m)
constexpr double kArcEnd = kArcStart + 0.5 * kPi * kLeftR;

struct PathPose {
  P p;
  double heading = 0.0;
  double kappa = 0.0;
};

// The left turn from the west approach's inner lane into the north exit's inner lane.
PathPose left_turn_path(double s) {
  if (s < kArcStart) return {{kPathStartX + s, -0.5 * kLaneW}, 0.0, 0.0};
  if (s < kArcEnd) {
    const double th = -0.5 * kPi + (s - kArcStart) / kLeftR;
    return {{-kHalf + kLeftR * std::cos(th), kHalf + kLeftR * std::sin(th)},
            th + 0.5 * kPi,
            1.0 / kLeftR};
  }
  return {{0.5 * kLaneW, kHalf + (s - kArcEnd)}, 0.5 * kPi, 0.0};
}

struct Motion {
  double s = 0.0;
  double v = 0.0;
  double a = 0.0;
};

// Ego: brakes from 8 m/s to a stop behind the lead at the red light, waits, pulls away on green.
Motion ego_motion(double t) {
  if (t < 2.5) return {8.0 * t - 1.6 * t * t, 8.0 - 3.2 * t, -3.2};
  if (t < 7.0) return {10.0, 0.0, 0.0};
  const double t_cruise = 7.0 + 8.0 / 1.5;
  if (t < t_cruise) return {10.0 + 0.75 * (t - 7.0) * (t - 7.0), 1.5 * (t - 7.0), 1.5};
  return {10.0 + 0.75 * (t_cruise - 7.0) * (t_cruise - 7.0) + 8.0 * (t - t_cruise), 8.0, 0.0};
}

// Lead car (box centre on the same path): first at the stop line, first away.
Motion lead_motion(double t) {
  if (t < 2.0) return {12.5 + 6.0 * t - 1.5 * t * t, 6.0 - 3.0 * t, -3.0};
  if (t < 6.5) return {18.5, 0.0, 0.0};
  if (t < 11.0) return {18.5 + (t - 6.5) * (t - 6.5), 2.0 * (t - 6.5), 2.0};
  return {18.5 + 20.25 + 9.0 * (t - 11.0), 9.0, 0.0};
}

// Signal plan: east-west green from 6.5 s to 20 s (yellow to 23 s); north-south the complement.
std::string light(int approach, double t) {
  const bool east_west = approach % 2 == 0;
  if (east_west) {
    if (t < 6.5) return "red";
    if (t < 20.0) return "green";
    if (t < 23.0) return "yellow";
    return "red";
  }
  if (t < 3.5) return "green";
  if (t < 6.5) return "yellow";
  if (t < 23.0) return "red";
  return "green";
}

// ---- tokens -----------------------------------------------------------------------------

std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// 8 random-looking bytes, distinct per (table, index): a nuPlan token.
std::string token(std::uint32_t table, std::uint32_t index) {
  const std::uint64_t v = splitmix64((static_cast<std::uint64_t>(table) << 32) | index);
  std::string out(8, '\0');
  for (int i = 0; i < 8; ++i) out[i] = static_cast<char>((v >> (56 - 8 * i)) & 0xff);
  return out;
}

std::string to_hex(const std::string& bytes) {
  static const char* digits = "0123456789abcdef";
  std::string out;
  for (unsigned char c : bytes) {
    out += digits[c >> 4];
    out += digits[c & 15];
  }
  return out;
}

enum Table : std::uint32_t {
  kLog = 1,
  kLidar,
  kLidarPc,
  kEgoPose,
  kTrack,
  kCategory,
  kLidarBox,
  kScene,
  kTag,
  kLight,
  kCamera,
  kImage
};

// Python pickle (protocol 2) of a list of floats or a list of such lists, as the devkit stores
// translations, rotations and intrinsics.
std::string pickle_floats(const std::vector<double>& v, bool top = true) {
  std::string out = top ? std::string("\x80\x02", 2) : std::string();
  out += "](";
  for (double d : v) {
    out += 'G';
    std::uint64_t bits;
    std::memcpy(&bits, &d, 8);
    for (int i = 7; i >= 0; --i) out += static_cast<char>((bits >> (8 * i)) & 0xff);
  }
  out += 'e';
  if (top) out += '.';
  return out;
}
std::string pickle_matrix(const std::vector<std::vector<double>>& m) {
  std::string out("\x80\x02](", 4);
  for (const auto& row : m) out += pickle_floats(row, false);
  return out + "e.";
}

// ---- SQLite -----------------------------------------------------------------------------

struct Blob {
  std::string bytes;
};
using Value = std::variant<std::monostate, std::int64_t, double, std::string, Blob>;

Value tok(const std::string& bytes) { return bytes.empty() ? Value{} : Value{Blob{bytes}}; }

class Db {
 public:
  explicit Db(const fs::path& path) {
    if (sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr) !=
        SQLITE_OK) {
      const std::string msg = db_ != nullptr ? sqlite3_errmsg(db_) : "out of memory";
      sqlite3_close_v2(db_);
      throw std::runtime_error("nuplan fixture: cannot create " + path.string() + ": " + msg);
    }
  }
  Db(const Db&) = delete;
  Db& operator=(const Db&) = delete;
  ~Db() { sqlite3_close_v2(db_); }

  void exec(const std::string& sql) {
    char* err = nullptr;
    if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK) {
      const std::string msg = err != nullptr ? err : "?";
      sqlite3_free(err);
      throw std::runtime_error("nuplan fixture: " + msg + " in: " + sql.substr(0, 80));
    }
  }

  void insert(const std::string& table, const std::vector<std::string>& cols,
              const std::vector<std::vector<Value>>& rows) {
    std::string sql = "INSERT INTO " + table + " (";
    for (std::size_t i = 0; i < cols.size(); ++i) sql += (i ? ", " : "") + cols[i];
    sql += ") VALUES (";
    for (std::size_t i = 0; i < cols.size(); ++i) sql += i ? ", ?" : "?";
    sql += ")";
    sqlite3_stmt* raw = nullptr;
    if (sqlite3_prepare_v2(db_, sql.c_str(), -1, &raw, nullptr) != SQLITE_OK) {
      throw std::runtime_error("nuplan fixture: " + std::string(sqlite3_errmsg(db_)) +
                               " in: " + sql);
    }
    std::unique_ptr<sqlite3_stmt, int (*)(sqlite3_stmt*)> stmt(raw, sqlite3_finalize);
    for (const auto& row : rows) {
      if (row.size() != cols.size())
        throw std::logic_error("nuplan fixture: row size for " + table);
      sqlite3_reset(raw);
      for (std::size_t i = 0; i < row.size(); ++i) {
        const int k = static_cast<int>(i) + 1;
        const Value& v = row[i];
        if (std::holds_alternative<std::monostate>(v))
          sqlite3_bind_null(raw, k);
        else if (auto* n = std::get_if<std::int64_t>(&v))
          sqlite3_bind_int64(raw, k, *n);
        else if (auto* d = std::get_if<double>(&v))
          sqlite3_bind_double(raw, k, *d);
        else if (auto* s = std::get_if<std::string>(&v))
          sqlite3_bind_text(raw, k, s->c_str(), -1, SQLITE_TRANSIENT);
        else {
          const std::string& b = std::get<Blob>(v).bytes;
          sqlite3_bind_blob(raw, k, b.data(), static_cast<int>(b.size()), SQLITE_TRANSIENT);
        }
      }
      if (sqlite3_step(raw) != SQLITE_DONE) {
        throw std::runtime_error("nuplan fixture: insert into " + table + ": " +
                                 sqlite3_errmsg(db_));
      }
    }
  }

 private:
  sqlite3* db_ = nullptr;
};

// The devkit's DDL (minimal_db_test_utils.py), which matches the ORM models.
constexpr const char* kSchema = R"sql(
CREATE TABLE log (
    token BLOB NOT NULL, vehicle_name VARCHAR(64), date VARCHAR(64), timestamp INTEGER,
    logfile VARCHAR(64), location VARCHAR(64), map_version VARCHAR(64), PRIMARY KEY (token));
CREATE TABLE lidar (
    token BLOB NOT NULL, log_token BLOB NOT NULL, channel VARCHAR(64), model VARCHAR(64),
    translation BLOB, rotation BLOB, PRIMARY KEY (token));
CREATE TABLE lidar_pc (
    token BLOB NOT NULL, next_token BLOB, prev_token BLOB, ego_pose_token BLOB NOT NULL,
    lidar_token BLOB NOT NULL, scene_token BLOB, filename VARCHAR(128), timestamp INTEGER,
    PRIMARY KEY (token));
CREATE TABLE ego_pose (
    token BLOB NOT NULL, timestamp INTEGER, x FLOAT, y FLOAT, z FLOAT, qw FLOAT, qx FLOAT,
    qy FLOAT, qz FLOAT, vx FLOAT, vy FLOAT, vz FLOAT, acceleration_x FLOAT, acceleration_y FLOAT,
    acceleration_z FLOAT, angular_rate_x FLOAT, angular_rate_y FLOAT, angular_rate_z FLOAT,
    epsg INTEGER, log_token BLOB NOT NULL, PRIMARY KEY (token));
CREATE TABLE scene (
    token BLOB NOT NULL, log_token BLOB NOT NULL, name TEXT, goal_ego_pose_token BLOB,
    roadblock_ids TEXT, PRIMARY KEY (token));
CREATE TABLE traffic_light_status (
    token BLOB NOT NULL, lidar_pc_token BLOB NOT NULL, lane_connector_id INTEGER,
    status VARCHAR(8), PRIMARY KEY (token));
CREATE TABLE lidar_box (
    token BLOB NOT NULL, lidar_pc_token BLOB NOT NULL, track_token BLOB NOT NULL, next_token BLOB,
    prev_token BLOB, x FLOAT, y FLOAT, z FLOAT, width FLOAT, length FLOAT, height FLOAT, vx FLOAT,
    vy FLOAT, vz FLOAT, yaw FLOAT, confidence FLOAT, PRIMARY KEY (token));
CREATE TABLE category (
    token BLOB NOT NULL, name VARCHAR(64), description TEXT, PRIMARY KEY (token));
CREATE TABLE scenario_tag (
    token BLOB NOT NULL, lidar_pc_token BLOB NOT NULL, type TEXT, agent_track_token BLOB,
    PRIMARY KEY (token));
CREATE TABLE track (
    token BLOB NOT NULL, category_token BLOB NOT NULL, width FLOAT, length FLOAT, height FLOAT,
    PRIMARY KEY (token));
CREATE TABLE image (
    token BLOB NOT NULL, next_token BLOB, prev_token BLOB, ego_pose_token BLOB NOT NULL,
    camera_token BLOB NOT NULL, filename_jpg VARCHAR(128), timestamp INTEGER, PRIMARY KEY (token));
CREATE TABLE camera (
    token BLOB NOT NULL, log_token BLOB NOT NULL, channel VARCHAR(64), model VARCHAR(64),
    translation BLOB, rotation BLOB, intrinsic BLOB, distortion BLOB, width FLOAT, height FLOAT,
    PRIMARY KEY (token));
)sql";

// ---- map model (local frame) --------------------------------------------------------------

struct MapLane {
  std::int64_t fid = 0;
  std::int64_t group = 0;
  int index = 0;
  std::optional<double> speed_limit;
  Line center;
  std::int64_t left = 0;  // boundary fids
  std::int64_t right = 0;
  Line polygon;
};

struct MapConnector {
  std::int64_t fid = 0;
  std::int64_t exit_lane = 0;   // the lane it leaves
  std::int64_t entry_lane = 0;  // the lane it enters
  std::int64_t exit_group = 0;
  std::int64_t entry_group = 0;
  std::int64_t group_connector = 0;
  int turn_type = 0;
  std::int64_t stop_line = 0;
  double speed_limit = 0.0;
  Line center;
  std::int64_t left = 0;
  std::int64_t right = 0;
  Line polygon;
};

struct MapArea {
  std::int64_t fid = 0;
  Line ring;
  std::vector<std::pair<std::string, Value>> attributes;
};

struct MapModel {
  std::vector<MapLane> lanes;
  std::vector<MapConnector> connectors;
  std::vector<std::pair<std::int64_t, Line>> boundaries;
  std::vector<MapArea> roadblocks;            // lane_groups_polygons
  std::vector<MapArea> roadblock_connectors;  // lane_group_connectors
  std::vector<MapArea> stop_polygons, intersections, crosswalks, walkways, road_segments,
      generic_areas, carparks;
  std::vector<std::pair<std::int64_t, P>> traffic_lights;
  std::vector<double> traffic_light_yaw;
};

std::int64_t lane_fid(int k, int j) { return 1000 + 4 * k + j; }       // j: in0, in1, out0, out1
std::int64_t connector_fid(int k, int c) { return 3000 + 4 * k + c; }  // straight0/1, left, right
std::int64_t group_connector_fid(int k, int c) {
  return 4000 + 3 * k + c;
}  // straight, left, right

MapModel build_map(const NuplanFixtureOptions& opt) {
  auto group_fid = [&](int k, bool out) -> std::int64_t {
    return (opt.colliding_fids ? 1000 : 2000) + 2 * k + (out ? 1 : 0);
  };
  MapModel m;
  const double L = kArm;
  const double A = kHalf;
  const double w = kLaneW;
  for (int k = 0; k < 4; ++k) {
    // Five boundary lines along the arm, all stored pointing towards the junction: the out lanes
    // see theirs backwards, as shared boundaries in nuPlan are.
    const double ys[5] = {-2 * w, -w, 0.0, w, 2 * w};
    std::int64_t bnd[5];
    for (int b = 0; b < 5; ++b) {
      bnd[b] = 5000 + 10 * k + b;
      m.boundaries.push_back({bnd[b], turn(straight({-L, ys[b]}, {-A, ys[b]}), k)});
    }
    const auto& bline = [&](int b) {
      return m.boundaries[static_cast<std::size_t>(5 * k + b)].second;
    };
    for (int j = 0; j < 4; ++j) {
      MapLane l;
      l.fid = lane_fid(k, j);
      const bool out = j >= 2;
      l.index = j % 2;
      l.group = group_fid(k, out);
      l.speed_limit = 11.18;
      if (l.fid == lane_fid(2, 3)) l.speed_limit.reset();  // one lane without a posted limit
      const double yc = out ? (0.5 + l.index) * w : -(0.5 + l.index) * w;
      l.center =
          turn(out ? straight({-A, yc}, {-L, yc}, 5.0) : straight({-L, yc}, {-A, yc}, 5.0), k);
      const int lb = out ? 2 + l.index : 2 - l.index;
      const int rb = out ? 3 + l.index : 1 - l.index;
      l.left = bnd[lb];
      l.right = bnd[rb];
      const Line left = out ? reversed(bline(lb)) : bline(lb);
      const Line right = out ? reversed(bline(rb)) : bline(rb);
      l.polygon = ring_between(left, right);
      m.lanes.push_back(l);
    }
    m.roadblocks.push_back({group_fid(k, false),
                            turn(rect(-L, -2 * w, -A, 0.0), k),
                            {{"from_edge_fid", Value{}}, {"to_edge_fid", Value{}}}});
    m.roadblocks.push_back({group_fid(k, true),
                            turn(rect(-L, 0.0, -A, 2 * w), k),
                            {{"from_edge_fid", Value{}}, {"to_edge_fid", Value{}}}});
    m.stop_polygons.push_back(
        {1 + k,
         turn(rect(-A - 1.0, -2 * w, -A, 0.0), k),
         {{"stop_polygon_type_fid", std::int64_t{2}},
          {"lane_group_fid", group_fid(k, false)},
          {"lane_fids", std::to_string(lane_fid(k, 0)) + "," + std::to_string(lane_fid(k, 1))},
          {"lane_connector_fids",
           std::to_string(connector_fid(k, 0)) + "," + std::to_string(connector_fid(k, 1)) + "," +
               std::to_string(connector_fid(k, 2)) + "," + std::to_string(connector_fid(k, 3))},
          {"traffic_light_fids", std::to_string(1 + k)}}});
    m.crosswalks.push_back(
        {1 + k,
         turn(rect(-A + 0.5, -2 * w, -A + 4.0, 2 * w), k),
         {{"intersection_fids", std::string("1")}, {"is_marked", std::int64_t{1}}}});
    m.walkways.push_back({1 + 2 * k, turn(rect(-L, 2 * w, -A - 3.0, 2 * w + 3.0), k), {}});
    m.walkways.push_back({2 + 2 * k, turn(rect(-L, -2 * w - 3.0, -A - 3.0, -2 * w), k), {}});
    m.road_segments.push_back({1 + k,
                               turn(rect(-L, -2 * w, -A, 2 * w), k),
                               {{"lane_group_fids", std::to_string(group_fid(k, false)) + "," +
                                                        std::to_string(group_fid(k, true))}}});
    m.traffic_lights.push_back({1 + k, turn(P{-A - 1.5, -2 * w - 1.0}, k)});
    m.traffic_light_yaw.push_back(std::fmod(kPi + 0.5 * kPi * k, 2 * kPi));
  }
  // Connectors: straight from both lanes, left from the inner, right from the outer lane.
  for (int k = 0; k < 4; ++k) {
    for (int c = 0; c < 4; ++c) {
      MapConnector lc;
      lc.fid = connector_fid(k, c);
      lc.exit_group = group_fid(k, false);
      lc.stop_line = 1 + k;
      if (c < 2) {
        const double y = -(0.5 + c) * kLaneW;
        lc.center = turn(straight({-A, y}, {A, y}, 5.0), k);
        lc.exit_lane = lane_fid(k, c);
        lc.entry_lane = lane_fid((k + 2) % 4, 2 + c);
        lc.entry_group = group_fid((k + 2) % 4, true);
        lc.group_connector = group_connector_fid(k, 0);
        lc.turn_type = 1;
        lc.speed_limit = 11.18;
      } else if (c == 2) {
        lc.center = turn(arc({-A, A}, kLeftR, -0.5 * kPi, 0.0), k);
        lc.exit_lane = lane_fid(k, 0);
        lc.entry_lane = lane_fid((k + 3) % 4, 2);
        lc.entry_group = group_fid((k + 3) % 4, true);
        lc.group_connector = group_connector_fid(k, 1);
        lc.turn_type = 2;
        lc.speed_limit = 6.7;
      } else {
        lc.center = turn(arc({-A, -A}, kRightR, 0.5 * kPi, 0.0), k);
        lc.exit_lane = lane_fid(k, 1);
        lc.entry_lane = lane_fid((k + 1) % 4, 3);
        lc.entry_group = group_fid((k + 1) % 4, true);
        lc.group_connector = group_connector_fid(k, 2);
        lc.turn_type = 3;
        lc.speed_limit = 6.7;
      }
      const Line left = offset(lc.center, 0.5 * kLaneW);
      const Line right = offset(lc.center, -0.5 * kLaneW);
      lc.left = 5100 + 2 * (lc.fid - 3000);
      lc.right = lc.left + 1;
      m.boundaries.push_back({lc.left, left});
      m.boundaries.push_back({lc.right, right});
      lc.polygon = ring_between(left, right);
      m.connectors.push_back(lc);
    }
    const std::int64_t in_group = group_fid(k, false);
    auto rbc = [&](int c, std::int64_t to, Line ring) {
      m.roadblock_connectors.push_back({group_connector_fid(k, c),
                                        std::move(ring),
                                        {{"intersection_fid", std::int64_t{1}},
                                         {"from_lane_group_fid", in_group},
                                         {"to_lane_group_fid", to}}});
    };
    rbc(0, group_fid((k + 2) % 4, true), turn(rect(-A, -2 * kLaneW, A, 0.0), k));
    rbc(1, group_fid((k + 3) % 4, true), m.connectors[static_cast<std::size_t>(4 * k + 2)].polygon);
    rbc(2, group_fid((k + 1) % 4, true), m.connectors[static_cast<std::size_t>(4 * k + 3)].polygon);
  }
  m.intersections.push_back(
      {1,
       rect(-A, -A, A, A),
       {{"intersection_type_fid", std::int64_t{1}}, {"is_mini", std::int64_t{0}}}});
  m.generic_areas.push_back({1, rect(40.0, -20.0, 52.0, -2 * kLaneW), {}});
  m.carparks.push_back({1, rect(35.0, -50.0, 75.0, -20.0), {{"heading", 0.5 * kPi}}});

  // A road 1.5 km away: outside any sensible crop.
  {
    MapLane far;
    far.fid = 1100;
    far.group = opt.colliding_fids ? 1100 : 2100;
    far.speed_limit = 15.0;
    far.center = straight({1500.0, -1.75}, {1600.0, -1.75});
    far.left = 5200;
    far.right = 5201;
    m.boundaries.push_back({5200, straight({1500.0, 0.0}, {1600.0, 0.0})});
    m.boundaries.push_back({5201, straight({1500.0, -3.5}, {1600.0, -3.5})});
    far.polygon = rect(1500.0, -3.5, 1600.0, 0.0);
    m.lanes.push_back(far);
    m.roadblocks.push_back({far.group,
                            rect(1500.0, -3.5, 1600.0, 0.0),
                            {{"from_edge_fid", Value{}}, {"to_edge_fid", Value{}}}});
    m.road_segments.push_back(
        {5, rect(1500.0, -3.5, 1600.0, 3.5), {{"lane_group_fids", std::to_string(far.group)}}});
  }
  return m;
}

// ---- GeoPackage writer -----------------------------------------------------------------------

struct DatasetCloser {
  void operator()(GDALDataset* ds) const { GDALClose(ds); }
};

class GpkgWriter {
 public:
  GpkgWriter(const fs::path& path, const NuplanFixtureOptions& opt)
      : center_{opt.center_x, opt.center_y} {
    static std::once_flag once;
    std::call_once(once, [] { GDALAllRegister(); });
    GDALDriver* driver = GetGDALDriverManager()->GetDriverByName("GPKG");
    if (driver == nullptr) throw std::runtime_error("nuplan fixture: GDAL has no GPKG driver");
    ds_.reset(driver->Create(path.c_str(), 0, 0, 0, GDT_Unknown, nullptr));
    if (!ds_)
      throw std::runtime_error("nuplan fixture: cannot create " + path.string() + ": " +
                               CPLGetLastErrorMsg());
    wgs84_.importFromEPSG(4326);
    wgs84_.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
    OGRSpatialReference utm;
    utm.importFromEPSG(opt.utm_epsg);
    utm.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
    to_lonlat_.reset(OGRCreateCoordinateTransformation(&utm, &wgs84_));
    if (!to_lonlat_) throw std::runtime_error("nuplan fixture: no UTM -> EPSG:4326 transformation");
    ds_->StartTransaction();
  }

  void commit() {
    if (ds_->CommitTransaction() != OGRERR_NONE)
      throw std::runtime_error("nuplan fixture: GPKG commit failed");
    ds_.reset();
  }

  OGRLayer* layer(const std::string& name, OGRwkbGeometryType type,
                  const std::vector<std::pair<std::string, OGRFieldType>>& fields) {
    const char* options[] = {"FID=fid", "GEOMETRY_NAME=geom", nullptr};
    OGRLayer* l = ds_->CreateLayer(name.c_str(), type == wkbNone ? nullptr : &wgs84_, type,
                                   const_cast<char**>(options));
    if (l == nullptr) throw std::runtime_error("nuplan fixture: cannot create layer " + name);
    for (const auto& [field, ftype] : fields) {
      OGRFieldDefn defn(field.c_str(), ftype);
      if (field.find("has_reflectors") != std::string::npos || field == "is_mini" ||
          field == "is_marked") {
        defn.SetSubType(OFSTBoolean);
      }
      if (l->CreateField(&defn) != OGRERR_NONE)
        throw std::runtime_error("nuplan fixture: field " + field);
    }
    return l;
  }

  void add(OGRLayer* layer, std::int64_t fid,
           const std::vector<std::pair<std::string, Value>>& attributes,
           std::unique_ptr<OGRGeometry> geometry) {
    OGRFeature f(layer->GetLayerDefn());
    if (fid > 0) f.SetFID(fid);
    for (const auto& [name, v] : attributes) {
      const int i = f.GetFieldIndex(name.c_str());
      if (i < 0) throw std::logic_error("nuplan fixture: no field " + name);
      if (std::holds_alternative<std::monostate>(v))
        f.SetFieldNull(i);
      else if (auto* n = std::get_if<std::int64_t>(&v))
        f.SetField(i, static_cast<GIntBig>(*n));
      else if (auto* d = std::get_if<double>(&v))
        f.SetField(i, *d);
      else if (auto* s = std::get_if<std::string>(&v))
        f.SetField(i, s->c_str());
      else
        throw std::logic_error("nuplan fixture: blob field");
    }
    if (geometry) f.SetGeometryDirectly(geometry.release());
    if (layer->CreateFeature(&f) != OGRERR_NONE) {
      throw std::runtime_error("nuplan fixture: cannot write feature " + std::to_string(fid) +
                               ": " + CPLGetLastErrorMsg());
    }
  }

  // Local metres -> UTM -> lon/lat.
  void to_lonlat(const Line& pts, std::vector<double>& lon, std::vector<double>& lat) const {
    lon.clear();
    lat.clear();
    for (const P& p : pts) {
      lon.push_back(center_.x + p.x);
      lat.push_back(center_.y + p.y);
    }
    if (!to_lonlat_->Transform(static_cast<int>(lon.size()), lon.data(), lat.data())) {
      throw std::runtime_error("nuplan fixture: reprojection failed");
    }
  }

  std::unique_ptr<OGRGeometry> polygon(const Line& ring_pts) const {
    std::vector<double> lon, lat;
    to_lonlat(ring_pts, lon, lat);
    auto ring = std::make_unique<OGRLinearRing>();
    for (std::size_t i = 0; i < lon.size(); ++i) ring->addPoint(lon[i], lat[i]);
    ring->closeRings();
    auto poly = std::make_unique<OGRPolygon>();
    poly->addRingDirectly(ring.release());
    return poly;
  }

  std::unique_ptr<OGRGeometry> line(const Line& pts) const {
    std::vector<double> lon, lat;
    to_lonlat(pts, lon, lat);
    auto ls = std::make_unique<OGRLineString>();
    for (std::size_t i = 0; i < lon.size(); ++i) ls->addPoint(lon[i], lat[i]);
    return ls;
  }

  std::unique_ptr<OGRGeometry> point(P p) const {
    std::vector<double> lon, lat;
    to_lonlat({p}, lon, lat);
    return std::make_unique<OGRPoint>(lon[0], lat[0]);
  }

 private:
  P center_;
  std::unique_ptr<GDALDataset, DatasetCloser> ds_;
  OGRSpatialReference wgs84_;
  std::unique_ptr<OGRCoordinateTransformation> to_lonlat_;
};

void write_map(const fs::path& path, const MapModel& m, const NuplanFixtureOptions& opt) {
  fs::remove(path);
  GpkgWriter w(path, opt);
  using T = OGRFieldType;
  const T kInt = OFTInteger64;   // GPKG INTEGER
  const T kMedium = OFTInteger;  // GPKG MEDIUMINT
  const T kReal = OFTReal;
  const T kText = OFTString;
  const Value null{};
  auto text = [](std::int64_t v) { return Value{std::to_string(v)}; };

  {
    OGRLayer* l = w.layer("meta", wkbNone, {{"key", kText}, {"value", kText}});
    w.add(l, 0, {{"key", std::string("projectedCoordSystem")}, {"value", opt.projected_crs}},
          nullptr);
    w.add(l, 0,
          {{"key", std::string("geographicCoordSystem")}, {"value", std::string("epsg:4326")}},
          nullptr);
    w.add(l, 0, {{"key", std::string("version")}, {"value", opt.map_version}}, nullptr);
  }
  {
    OGRLayer* l = w.layer("lanes_polygons", wkbPolygon,
                          {{"lane_group_fid", kInt},
                           {"lane_fid", kInt},
                           {"lane_index", kMedium},
                           {"creator_id", kText},
                           {"name", kText},
                           {"road_type_fid", kInt},
                           {"lane_type_fid", kInt},
                           {"width", kMedium},
                           {"left_offset", kReal},
                           {"right_offset", kReal},
                           {"min_speed", kReal},
                           {"max_speed", kReal},
                           {"stops", kMedium},
                           {"left_boundary_fid", kInt},
                           {"right_boundary_fid", kInt},
                           {"speed_limit_mps", kReal},
                           {"left_has_reflectors", kMedium},
                           {"right_has_reflectors", kMedium},
                           {"from_edge_fid", kInt},
                           {"to_edge_fid", kInt}});
    for (const MapLane& lane : m.lanes) {
      w.add(l, lane.fid,
            {{"lane_group_fid", lane.group},
             {"lane_fid", lane.fid},
             {"lane_index", std::int64_t{lane.index}},
             {"creator_id", std::string("dplan-fixture")},
             {"road_type_fid", std::int64_t{1}},
             {"lane_type_fid", std::int64_t{1}},
             {"width", std::int64_t{4}},
             {"left_boundary_fid", lane.left},
             {"right_boundary_fid", lane.right},
             {"speed_limit_mps", lane.speed_limit ? Value{*lane.speed_limit} : null},
             {"left_has_reflectors", std::int64_t{0}},
             {"right_has_reflectors", std::int64_t{0}}},
            w.polygon(lane.polygon));
    }
  }
  {
    OGRLayer* l = w.layer("lane_connectors", wkbLineString,
                          {{"exit_lane_group_fid", kInt},
                           {"exit_lane_fid", kInt},
                           {"entry_lane_group_fid", kInt},
                           {"lane_group_connector_fid", kInt},
                           {"entry_lane_fid", kInt},
                           {"intersection_fid", kInt},
                           {"turn_type_fid", kInt},
                           {"bulb_fids", kText},
                           {"traffic_light_stop_line_fids", kText},
                           {"overlap", kMedium},
                           {"creator_id", kText},
                           {"reflector_side_fid", kInt},
                           {"left_has_reflectors", kMedium},
                           {"right_has_reflectors", kMedium},
                           {"speed_limit_mps", kReal}});
    for (const MapConnector& c : m.connectors) {
      w.add(l, c.fid,
            {{"exit_lane_group_fid", c.exit_group},
             {"exit_lane_fid", c.exit_lane},
             {"entry_lane_group_fid", c.entry_group},
             {"lane_group_connector_fid", c.group_connector},
             {"entry_lane_fid", c.entry_lane},
             {"intersection_fid", std::int64_t{1}},
             {"turn_type_fid", std::int64_t{c.turn_type}},
             {"traffic_light_stop_line_fids", text(c.stop_line)},
             {"creator_id", std::string("dplan-fixture")},
             {"speed_limit_mps", c.speed_limit}},
            w.line(c.center));
    }
  }
  {
    OGRLayer* l = w.layer("baseline_paths", wkbLineString,
                          {{"path_type_fid", kInt},
                           {"creator_id", kText},
                           {"lane_fid", kInt},
                           {"lane_connector_fid", kInt},
                           {"dubins_node_fids", kText}});
    std::int64_t fid = 6000;
    for (const MapLane& lane : m.lanes) {
      w.add(l, fid++,
            {{"path_type_fid", std::int64_t{0}},
             {"lane_fid", lane.fid},
             {"lane_connector_fid", null}},
            w.line(lane.center));
    }
    fid = 6100;
    for (const MapConnector& c : m.connectors) {
      w.add(l, fid++,
            {{"path_type_fid", std::int64_t{1}}, {"lane_fid", null}, {"lane_connector_fid", c.fid}},
            w.line(c.center));
    }
  }
  {
    OGRLayer* l = w.layer("boundaries", wkbLineString,
                          {{"boundary_segment_fids", kText},
                           {"has_reflectors", kMedium},
                           {"boundary_type_fid", kInt},
                           {"creator_id", kText}});
    for (const auto& [fid, line] : m.boundaries) {
      w.add(l, fid, {{"boundary_type_fid", std::int64_t{fid % 10 == 2 ? 3 : 2}}}, w.line(line));
    }
  }
  {
    OGRLayer* l = w.layer("gen_lane_connectors_scaled_width_polygons", wkbPolygon,
                          {{"baseline_path_fid", kInt},
                           {"lane_connector_fid", kInt},
                           {"from_edge_fid", kInt},
                           {"to_edge_fid", kInt},
                           {"left_boundary_fid", kInt},
                           {"right_boundary_fid", kInt}});
    for (std::size_t i = 0; i < m.connectors.size(); ++i) {
      const MapConnector& c = m.connectors[i];
      w.add(l, 7000 + static_cast<std::int64_t>(i),
            {{"baseline_path_fid", 6100 + static_cast<std::int64_t>(i)},
             {"lane_connector_fid", c.fid},
             {"left_boundary_fid", c.left},
             {"right_boundary_fid", c.right}},
            w.polygon(c.polygon));
    }
  }
  auto areas = [&](const std::string& name, const std::vector<MapArea>& items,
                   const std::vector<std::pair<std::string, OGRFieldType>>& fields) {
    std::vector<std::pair<std::string, OGRFieldType>> all = fields;
    all.push_back({"creator_id", kText});
    OGRLayer* l = w.layer(name, wkbPolygon, all);
    for (const MapArea& a : items) w.add(l, a.fid, a.attributes, w.polygon(a.ring));
  };
  areas("lane_groups_polygons", m.roadblocks,
        {{"left_boundary_fid", kInt},
         {"right_boundary_fid", kInt},
         {"from_edge_fid", kInt},
         {"to_edge_fid", kInt}});
  areas("lane_group_connectors", m.roadblock_connectors,
        {{"intersection_fid", kInt},
         {"from_lane_group_fid", kInt},
         {"to_lane_group_fid", kInt},
         {"from_edge_fid", kInt},
         {"to_edge_fid", kInt},
         {"left_boundary_fid", kInt},
         {"right_boundary_fid", kInt}});
  areas("stop_polygons", m.stop_polygons,
        {{"stop_polygon_type_fid", kInt},
         {"lane_group_fid", kInt},
         {"lane_fids", kText},
         {"lane_connector_fids", kText},
         {"traffic_light_fids", kText},
         {"crosswalk_fids", kText},
         {"precedence_area_fids", kText}});
  areas("intersections", m.intersections, {{"intersection_type_fid", kInt}, {"is_mini", kMedium}});
  areas("crosswalks", m.crosswalks,
        {{"intersection_fids", kText}, {"lane_fids", kText}, {"is_marked", kMedium}});
  areas("walkways", m.walkways, {});
  areas("carpark_areas", m.carparks, {{"heading", kReal}});
  areas("generic_drivable_areas", m.generic_areas, {});
  areas("road_segments", m.road_segments, {{"lane_group_fids", kText}});
  {
    OGRLayer* l =
        w.layer("traffic_lights", wkbPoint, {{"ori_mean_yaw", kReal}, {"creator_id", kText}});
    for (std::size_t i = 0; i < m.traffic_lights.size(); ++i) {
      w.add(l, m.traffic_lights[i].first, {{"ori_mean_yaw", m.traffic_light_yaw[i]}},
            w.point(m.traffic_lights[i].second));
    }
  }
  w.commit();
}

void write_version_json(const fs::path& path, const NuplanFixtureOptions& opt) {
  // The devkit reads [location]["version"] and the raster layers' shape and transform.
  std::ostringstream j;
  j.precision(12);
  const double x0 = opt.center_x - 200.0;
  const double y1 = opt.center_y + 200.0;
  j << "{\n  \"" << opt.map_name << "\": {\n    \"version\": \"" << opt.map_version << "\",\n"
    << "    \"layers\": {\n";
  const char* layers[] = {"Intensity", "drivable_area", "drivable_area_distance_px"};
  for (int i = 0; i < 3; ++i) {
    j << "      \"" << layers[i] << "\": {\"shape\": [4000, 4000], \"transform_matrix\": "
      << "[[0.1, 0.0, 0.0, " << x0 << "], [0.0, -0.1, 0.0, " << y1 << "], [0.0, 0.0, 1.0, 0.0], "
      << "[0.0, 0.0, 0.0, 1.0]]}" << (i < 2 ? "," : "") << "\n";
  }
  j << "    }\n  }\n}\n";
  std::ofstream out(path);
  out << j.str();
  if (!out) throw std::runtime_error("nuplan fixture: cannot write " + path.string());
}

// ---- agents -----------------------------------------------------------------------------

struct AgentSpec {
  std::string category;
  double length, width, height;
  // Box at time t: centre, yaw, world velocity; nullopt = not observed.
  std::function<NuplanFixture::Box(double t)> at;
  std::function<bool(std::size_t frame)> occluded = [](std::size_t) { return false; };
};

NuplanFixture::Box moving(double x, double y, double yaw, double v) {
  NuplanFixture::Box b;
  b.x = x;
  b.y = y;
  b.yaw = yaw;
  b.vx = v * std::cos(yaw);
  b.vy = v * std::sin(yaw);
  return b;
}

std::vector<AgentSpec> agent_specs() {
  std::vector<AgentSpec> specs;
  specs.push_back({"vehicle", 4.9, 1.95, 1.7, [](double t) {
                     const Motion m = lead_motion(t);
                     const PathPose p = left_turn_path(m.s);
                     return moving(p.p.x, p.p.y, p.heading, m.v);
                   }});
  specs.push_back({"vehicle", 4.5, 1.8, 1.5, [](double t) {
                     return moving(-0.5 * kLaneW, 40.0 - 10.0 * t, -0.5 * kPi, 10.0);
                   }});
  specs.push_back({"bicycle", 1.8, 0.6, 1.7,
                   [](double t) { return moving(20.0 + 5.0 * t, -1.5 * kLaneW, 0.0, 5.0); }});
  specs.push_back({"pedestrian", 0.6, 0.7, 1.75,
                   [](double t) {
                     const double x = std::min(-9.0 + 1.3 * t, 9.0);
                     return moving(x, kHalf - 2.25, 0.0, x < 9.0 ? 1.3 : 0.0);
                   },
                   [](std::size_t frame) { return frame >= 150 && frame <= 155; }});
  specs.push_back(
      {"vehicle", 4.7, 1.9, 1.6, [](double) { return moving(50.0, -30.0, 0.5 * kPi, 0.0); }});
  specs.push_back(
      {"traffic_cone", 0.4, 0.4, 0.7, [](double) { return moving(-60.0, -7.6, 0.0, 0.0); }});
  specs.push_back({"barrier", 2.0, 0.5, 1.0, [](double) { return moving(30.0, -7.8, 0.0, 0.0); }});
  specs.push_back(
      {"czone_sign", 0.6, 0.3, 1.2, [](double) { return moving(25.0, -7.5, 0.3, 0.0); }});
  specs.push_back(
      {"generic_object", 1.0, 1.0, 0.8, [](double) { return moving(-9.0, 25.0, 0.0, 0.0); }});
  return specs;
}

}  // namespace

NuplanFixture write_nuplan_fixture(const fs::path& dir, const NuplanFixtureOptions& opt) {
  NuplanFixture fx;
  fs::create_directories(dir);
  fx.db_path = dir / (opt.log_name + ".db");
  fx.maps_root = dir / "maps";
  fx.gpkg_path = fx.maps_root / opt.map_name / opt.map_version / "map.gpkg";
  const P c{opt.center_x, opt.center_y};

  // ---- map ----
  const MapModel map = build_map(opt);
  for (const MapLane& l : map.lanes) {
    auto& out = fx.centerlines[l.fid];
    for (const P& p : l.center) out.push_back({c.x + p.x, c.y + p.y});
  }
  for (const MapConnector& l : map.connectors) {
    auto& out = fx.centerlines[l.fid];
    for (const P& p : l.center) out.push_back({c.x + p.x, c.y + p.y});
  }
  const std::int64_t group_base = opt.colliding_fids ? 1000 : 2000;
  fx.route_roadblock_fids = {group_base + 0, group_connector_fid(0, 1), group_base + 2 * 3 + 1};
  fx.ego_start_lane_fid = lane_fid(0, 0);
  fx.ego_connector_fid = connector_fid(0, 2);
  fx.ego_end_lane_fid = lane_fid(3, 2);
  fx.far_lane_fid = 1100;
  fx.unknown_connector_id = 99999;
  if (opt.write_map) {
    fs::create_directories(fx.gpkg_path.parent_path());
    write_map(fx.gpkg_path, map, opt);
    if (opt.write_version_json) write_version_json(fx.maps_root / "nuplan-maps-v1.0.json", opt);
  }

  // ---- log ----
  fs::remove(fx.db_path);
  Db db(fx.db_path);
  db.exec(kSchema);
  db.exec("BEGIN");
  const std::string log_token = token(kLog, 0);
  const std::string lidar_token = token(kLidar, 0);
  const std::size_t num_frames = static_cast<std::size_t>(std::llround(opt.duration_s * 20.0)) + 1;
  const std::size_t num_poses = 5 * num_frames;
  db.insert("log",
            {"token", "vehicle_name", "date", "timestamp", "logfile", "location", "map_version"},
            {{Blob{log_token}, std::string("veh-35"), std::string("2021-07-16"), opt.start_us,
              opt.log_name, opt.location, opt.map_name}});
  db.insert(
      "lidar", {"token", "log_token", "channel", "model", "translation", "rotation"},
      {{Blob{lidar_token}, Blob{log_token}, std::string("MergedPointCloud"), std::string("Merged"),
        Blob{pickle_floats({1.5, 0.0, 1.9})}, Blob{pickle_floats({1.0, 0.0, 0.0, 0.0})}}});

  // Ego poses at 100 Hz; lidar_pc i links to pose 5 i, whose timestamp is 180 us earlier (the
  // importer must use the lidar_pc timestamp, as the devkit does).
  std::vector<std::vector<Value>> poses;
  std::vector<NuplanFixture::Frame> pose_truth(num_poses);
  for (std::size_t j = 0; j < num_poses; ++j) {
    const std::int64_t ts = opt.start_us + static_cast<std::int64_t>(j) * 10000 - 180;
    const double t = static_cast<double>(ts - opt.start_us) * 1e-6;
    const Motion mo = ego_motion(t);
    const PathPose pp = left_turn_path(mo.s);
    NuplanFixture::Frame& f = pose_truth[j];
    f.x = c.x + pp.p.x;
    f.y = c.y + pp.p.y;
    f.heading = pp.heading;
    f.vx = mo.v;
    f.vy = 0.02 * std::sin(1.3 * t);
    f.ax = mo.a;
    f.ay = mo.v * mo.v * pp.kappa;
    f.yaw_rate = mo.v * pp.kappa;
    poses.push_back({Blob{token(kEgoPose, static_cast<std::uint32_t>(j))},
                     ts,
                     f.x,
                     f.y,
                     5.0,
                     std::cos(0.5 * f.heading),
                     0.0,
                     0.0,
                     std::sin(0.5 * f.heading),
                     f.vx,
                     f.vy,
                     0.0,
                     f.ax,
                     f.ay,
                     0.0,
                     0.0,
                     0.0,
                     f.yaw_rate,
                     std::int64_t{opt.utm_epsg},
                     Blob{log_token}});
  }
  db.insert("ego_pose",
            {"token",
             "timestamp",
             "x",
             "y",
             "z",
             "qw",
             "qx",
             "qy",
             "qz",
             "vx",
             "vy",
             "vz",
             "acceleration_x",
             "acceleration_y",
             "acceleration_z",
             "angular_rate_x",
             "angular_rate_y",
             "angular_rate_z",
             "epsg",
             "log_token"},
            poses);

  // Scenes of 20 s; scene 0's goal is the last logged pose, scene 1 (the tail) has none.
  const std::size_t scene_frames = 400;
  const std::size_t num_scenes = (num_frames + scene_frames - 1) / scene_frames;
  std::string roadblocks;
  for (std::int64_t id : fx.route_roadblock_fids)
    roadblocks += (roadblocks.empty() ? "" : " ") + std::to_string(id);
  std::vector<std::vector<Value>> scenes;
  fx.goal_frame = num_frames - 1;
  for (std::size_t s = 0; s < num_scenes; ++s) {
    char name[32];
    std::snprintf(name, sizeof(name), "scene-%04zu", s);
    scenes.push_back(
        {Blob{token(kScene, static_cast<std::uint32_t>(s))}, Blob{log_token}, std::string(name),
         s == 0 ? tok(token(kEgoPose, static_cast<std::uint32_t>(5 * fx.goal_frame))) : Value{},
         roadblocks});
  }
  db.insert("scene", {"token", "log_token", "name", "goal_ego_pose_token", "roadblock_ids"},
            scenes);

  std::vector<std::vector<Value>> pcs;
  for (std::size_t i = 0; i < num_frames; ++i) {
    const std::string tk = token(kLidarPc, static_cast<std::uint32_t>(i));
    NuplanFixture::Frame f = pose_truth[5 * i];
    f.token = to_hex(tk);
    f.timestamp_us = opt.start_us + static_cast<std::int64_t>(i) * 50000;
    fx.frames.push_back(f);
    pcs.push_back(
        {Blob{tk},
         i + 1 < num_frames ? tok(token(kLidarPc, static_cast<std::uint32_t>(i + 1))) : Value{},
         i > 0 ? tok(token(kLidarPc, static_cast<std::uint32_t>(i - 1))) : Value{},
         Blob{token(kEgoPose, static_cast<std::uint32_t>(5 * i))}, Blob{lidar_token},
         Blob{token(kScene, static_cast<std::uint32_t>(i / scene_frames))},
         opt.log_name + "/MergedPointCloud/" + f.token + ".pcd", f.timestamp_us});
  }
  db.insert("lidar_pc",
            {"token", "next_token", "prev_token", "ego_pose_token", "lidar_token", "scene_token",
             "filename", "timestamp"},
            pcs);

  // Cameras and images: metadata only (every 10th lidar_pc).
  const char* channels[] = {"CAM_F0", "CAM_B0", "CAM_L0", "CAM_L1",
                            "CAM_L2", "CAM_R0", "CAM_R1", "CAM_R2"};
  std::vector<std::vector<Value>> cams;
  std::vector<std::vector<Value>> images;
  for (std::uint32_t k = 0; k < 8; ++k) {
    const std::string cam = token(kCamera, k);
    cams.push_back(
        {Blob{cam}, Blob{log_token}, std::string(channels[k]), std::string("Sekonix"),
         Blob{pickle_floats({1.6, 0.0, 1.5})}, Blob{pickle_floats({0.5, -0.5, 0.5, -0.5})},
         Blob{pickle_matrix({{1545.0, 0.0, 960.0}, {0.0, 1545.0, 560.0}, {0.0, 0.0, 1.0}})},
         Blob{pickle_floats({-0.35, 0.1, 0.0, 0.0, 0.0})}, 1920.0, 1080.0});
    std::vector<std::size_t> frames;
    for (std::size_t i = 0; i < num_frames; i += 10) frames.push_back(i);
    for (std::size_t n = 0; n < frames.size(); ++n) {
      auto img = [&](std::size_t m) {
        return token(kImage, static_cast<std::uint32_t>(100000 * k + m));
      };
      images.push_back({Blob{img(n)}, n + 1 < frames.size() ? tok(img(n + 1)) : Value{},
                        n > 0 ? tok(img(n - 1)) : Value{},
                        Blob{token(kEgoPose, static_cast<std::uint32_t>(5 * frames[n]))}, Blob{cam},
                        opt.log_name + "/" + channels[k] + "/" + to_hex(img(n)) + ".jpg",
                        fx.frames[frames[n]].timestamp_us + 3000 + 1000 * k});
    }
  }
  db.insert("camera",
            {"token", "log_token", "channel", "model", "translation", "rotation", "intrinsic",
             "distortion", "width", "height"},
            cams);
  db.insert("image",
            {"token", "next_token", "prev_token", "ego_pose_token", "camera_token", "filename_jpg",
             "timestamp"},
            images);

  // Categories, tracks and boxes. Perception sees objects within 80 m of the ego.
  const char* categories[] = {"vehicle", "bicycle",    "pedestrian",    "traffic_cone",
                              "barrier", "czone_sign", "generic_object"};
  std::vector<std::vector<Value>> cat_rows;
  std::map<std::string, std::string> cat_token;
  for (std::uint32_t k = 0; k < 7; ++k) {
    cat_token[categories[k]] = token(kCategory, k);
    cat_rows.push_back({Blob{cat_token[categories[k]]}, std::string(categories[k]),
                        std::string(categories[k]) + "."});
  }
  db.insert("category", {"token", "name", "description"}, cat_rows);

  const auto specs = agent_specs();
  std::vector<std::vector<Value>> tracks;
  std::vector<std::vector<Value>> boxes;
  std::uint32_t box_index = 0;
  for (std::uint32_t a = 0; a < specs.size(); ++a) {
    const AgentSpec& spec = specs[a];
    const std::string track = token(kTrack, a);
    tracks.push_back(
        {Blob{track}, Blob{cat_token.at(spec.category)}, spec.width, spec.length, spec.height});
    NuplanFixture::Agent agent;
    agent.track_token = to_hex(track);
    agent.category = spec.category;
    for (std::size_t i = 0; i < num_frames; ++i) {
      const double t = static_cast<double>(i) * 0.05;
      NuplanFixture::Box b = spec.at(t);
      b.x += c.x;
      b.y += c.y;
      b.frame = i;
      b.length = spec.length;
      b.width = spec.width;
      b.height = spec.height;
      if (spec.category == "pedestrian") {  // per-frame box sizes vary, as perception's do
        b.length += 0.03 * std::sin(3.0 * t);
        b.width += 0.02 * std::cos(2.0 * t);
      }
      if (std::hypot(b.x - fx.frames[i].x, b.y - fx.frames[i].y) > 80.0 || spec.occluded(i))
        continue;
      agent.boxes.push_back(b);
    }
    const std::uint32_t first = box_index;
    for (std::size_t n = 0; n < agent.boxes.size(); ++n) {
      const NuplanFixture::Box& b = agent.boxes[n];
      boxes.push_back({Blob{token(kLidarBox, box_index)},
                       Blob{token(kLidarPc, static_cast<std::uint32_t>(b.frame))}, Blob{track},
                       n + 1 < agent.boxes.size() ? tok(token(kLidarBox, box_index + 1)) : Value{},
                       n > 0 ? tok(token(kLidarBox, box_index - 1)) : Value{}, b.x, b.y, 5.8,
                       b.width, b.length, b.height, b.vx, b.vy, 0.0, b.yaw, 0.9});
      ++box_index;
    }
    (void)first;
    fx.agents.push_back(std::move(agent));
  }
  db.insert("track", {"token", "category_token", "width", "length", "height"}, tracks);
  db.insert("lidar_box",
            {"token", "lidar_pc_token", "track_token", "next_token", "prev_token", "x", "y", "z",
             "width", "length", "height", "vx", "vy", "vz", "yaw", "confidence"},
            boxes);

  // Scenario tags: two types at one lidar_pc, a third 0.2 s later, and a lead-following tag.
  const std::string lead = token(kTrack, 0);
  struct TagSpec {
    std::size_t frame;
    const char* type;
    bool with_lead;
  };
  const TagSpec tag_specs[] = {{110, "starting_left_turn", false},
                               {110, "stationary_at_traffic_light_with_lead", true},
                               {114, "on_traffic_light_intersection", false},
                               {240, "following_lane_with_lead", true}};
  std::vector<std::vector<Value>> tags;
  std::uint32_t tag_index = 0;
  for (const TagSpec& t : tag_specs) {
    if (t.frame >= num_frames) continue;
    tags.push_back({Blob{token(kTag, tag_index++)},
                    Blob{token(kLidarPc, static_cast<std::uint32_t>(t.frame))}, std::string(t.type),
                    t.with_lead ? Value{Blob{lead}} : Value{}});
    fx.tags.push_back({t.frame, t.type});
  }
  db.insert("scenario_tag", {"token", "lidar_pc_token", "type", "agent_track_token"}, tags);

  // Traffic lights per lane connector and lidar_pc, plus one connector the map does not have.
  std::vector<std::vector<Value>> lights;
  std::uint32_t light_index = 0;
  for (std::size_t i = 0; i < num_frames; ++i) {
    const double t = static_cast<double>(i) * 0.05;
    const std::string pc = token(kLidarPc, static_cast<std::uint32_t>(i));
    for (int k = 0; k < 4; ++k) {
      for (int cc = 0; cc < 4; ++cc) {
        const std::string status = light(k, t);
        lights.push_back(
            {Blob{token(kLight, light_index++)}, Blob{pc}, connector_fid(k, cc), status});
        fx.lights[connector_fid(k, cc)].push_back(status);
      }
    }
    lights.push_back({Blob{token(kLight, light_index++)}, Blob{pc}, fx.unknown_connector_id,
                      std::string("unknown")});
  }
  db.insert("traffic_light_status", {"token", "lidar_pc_token", "lane_connector_id", "status"},
            lights);
  db.exec("COMMIT");
  return fx;
}

}  // namespace dplan::test

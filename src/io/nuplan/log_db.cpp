#include "io/nuplan/log_db.hpp"

namespace dplan::io::nuplan {

std::uint32_t be32(const unsigned char* p) {
  return (std::uint32_t{p[0]} << 24) | (std::uint32_t{p[1]} << 16) | (std::uint32_t{p[2]} << 8) |
         p[3];
}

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

}  // namespace dplan::io::nuplan

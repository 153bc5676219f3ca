// The nuPlan log (.db, SQLite): the checked connection, prepared queries that check every
// value's type, and the rows the importer reads.
#pragma once

#include <sqlite3.h>

#include "io/nuplan/common.hpp"

namespace dplan::io::nuplan {

struct SqliteCloser {
  void operator()(sqlite3* db) const { sqlite3_close_v2(db); }
};

struct StmtFinalizer {
  void operator()(sqlite3_stmt* s) const { sqlite3_finalize(s); }
};

std::uint32_t be32(const unsigned char* p);

// The SQLite header says how many pages the file has; a shorter file was cut off (a partial
// download or copy), which SQLite itself only notices when it reads a missing page.
void check_sqlite_header(const fs::path& path, const std::string& file);

const char* sqlite_type_name(int t);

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

scenario::TrafficLightState light_state(const std::optional<std::string>& status);

LogInfo read_log_info(const LogDb& db);

// The lidar whose point clouds form the time base: the only one, else MergedPointCloud, else the
// one with the most rows.
std::string choose_lidar(const LogDb& db, ImportReport& report, const std::string& file);

std::vector<LidarRow> read_lidar_rows(const LogDb& db, const std::string& lidar);

}  // namespace dplan::io::nuplan

#include "dplan/scenario/store.hpp"

#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <limits>

#include "dplan/core/error.hpp"
#include "dplan/core/version.hpp"

namespace dplan::scenario {

namespace {

constexpr const char* kStoreFormat = "dplan-scenario-store";

// A prepared statement that finalizes itself.
class Statement {
 public:
  Statement(sqlite3* db, const char* sql, std::string origin)
      : db_(db), origin_(std::move(origin)) {
    if (sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr) != SQLITE_OK) {
      throw StoreError(origin_, "", std::string("SQLite: ") + sqlite3_errmsg(db));
    }
  }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  Statement(Statement&&) = delete;
  Statement& operator=(Statement&&) = delete;
  ~Statement() { sqlite3_finalize(stmt_); }

  Statement& bind(int i, const std::string& v) {
    check(sqlite3_bind_text(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT));
    return *this;
  }
  Statement& bind(int i, std::int64_t v) {
    check(sqlite3_bind_int64(stmt_, i, v));
    return *this;
  }
  Statement& bind(int i, double v) {
    check(sqlite3_bind_double(stmt_, i, v));
    return *this;
  }
  Statement& bind_blob(int i, const std::string& v) {
    check(sqlite3_bind_blob64(stmt_, i, v.data(), v.size(), SQLITE_STATIC));
    return *this;
  }
  /// true while a row is available.
  bool step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throw StoreError(origin_, "", std::string("SQLite: ") + sqlite3_errmsg(db_));
  }
  void run() {
    while (step()) {
    }
  }
  std::string text(int col) const {
    const auto* p = sqlite3_column_text(stmt_, col);
    return p ? std::string(reinterpret_cast<const char*>(p),
                           static_cast<std::size_t>(sqlite3_column_bytes(stmt_, col)))
             : std::string();
  }
  std::string blob(int col) const {
    const void* p = sqlite3_column_blob(stmt_, col);
    return p ? std::string(static_cast<const char*>(p),
                           static_cast<std::size_t>(sqlite3_column_bytes(stmt_, col)))
             : std::string();
  }
  std::int64_t int64(int col) const { return sqlite3_column_int64(stmt_, col); }
  double real(int col) const { return sqlite3_column_double(stmt_, col); }

 private:
  void check(int rc) {
    if (rc != SQLITE_OK)
      throw StoreError(origin_, "", std::string("SQLite: ") + sqlite3_errmsg(db_));
  }
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
  std::string origin_;
};

void exec(sqlite3* db, const char* sql, const std::string& origin) {
  char* err = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    std::string msg = err ? err : sqlite3_errmsg(db);
    sqlite3_free(err);
    throw StoreError(origin, "", "SQLite: " + msg);
  }
}

constexpr const char* kSchemaSql = R"sql(
CREATE TABLE meta (
  key   TEXT PRIMARY KEY,
  value TEXT NOT NULL
);
CREATE TABLE scenarios (
  id            TEXT PRIMARY KEY,
  source        TEXT NOT NULL,
  dataset       TEXT NOT NULL,
  split         TEXT NOT NULL DEFAULT '',
  city          TEXT NOT NULL DEFAULT '',
  num_steps     INTEGER NOT NULL,
  dt_s          REAL NOT NULL,
  duration_s    REAL NOT NULL,
  num_agents    INTEGER NOT NULL,
  current_step  INTEGER NOT NULL,
  imported_at   TEXT NOT NULL,
  payload_bytes INTEGER NOT NULL,
  content_hash  TEXT NOT NULL
);
CREATE INDEX scenarios_source ON scenarios(source);
CREATE INDEX scenarios_split ON scenarios(split);
CREATE TABLE scenario_tags (
  scenario_id TEXT NOT NULL REFERENCES scenarios(id) ON DELETE CASCADE,
  tag         TEXT NOT NULL,
  PRIMARY KEY (scenario_id, tag)
);
CREATE INDEX scenario_tags_tag ON scenario_tags(tag);
CREATE TABLE scenario_payloads (
  scenario_id TEXT PRIMARY KEY REFERENCES scenarios(id) ON DELETE CASCADE,
  codec       TEXT NOT NULL,
  data        BLOB NOT NULL
);
CREATE TABLE import_log (
  seq     INTEGER PRIMARY KEY AUTOINCREMENT,
  at      TEXT NOT NULL,
  command TEXT NOT NULL,
  details TEXT NOT NULL
);
)sql";

std::string now_iso8601() {
  const std::time_t t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

bool table_exists(sqlite3* db, const char* name, const std::string& origin) {
  Statement st(db, "SELECT 1 FROM sqlite_master WHERE type='table' AND name=?", origin);
  st.bind(1, std::string(name));
  return st.step();
}

}  // namespace

ScenarioStore::ScenarioStore(std::filesystem::path path, sqlite3* db, Mode mode)
    : path_(std::move(path)), db_(db), mode_(mode) {}

ScenarioStore::ScenarioStore(ScenarioStore&& o) noexcept
    : path_(std::move(o.path_)), db_(o.db_), mode_(o.mode_), codec_(o.codec_) {
  o.db_ = nullptr;
}

ScenarioStore& ScenarioStore::operator=(ScenarioStore&& o) noexcept {
  if (this != &o) {
    if (db_) sqlite3_close(db_);
    path_ = std::move(o.path_);
    db_ = o.db_;
    mode_ = o.mode_;
    codec_ = o.codec_;
    o.db_ = nullptr;
  }
  return *this;
}

ScenarioStore::~ScenarioStore() {
  if (db_) sqlite3_close(db_);
}

ScenarioStore ScenarioStore::open(const std::filesystem::path& path, Mode mode) {
  const std::string origin = path.string();
  const bool exists = std::filesystem::exists(path);
  if (!exists && mode == Mode::kReadOnly) {
    throw StoreError(origin, "", "no such scenario store (create one with 'dplan import')");
  }
  if (exists && std::filesystem::is_directory(path)) {
    throw StoreError(origin, "", "is a directory, not a scenario store file");
  }
  sqlite3* db = nullptr;
  // Even read-only users open read-write when they can, so that SQLite can roll back the hot
  // journal left by an interrupted writer; writes are still refused by this class.
  int flags = SQLITE_OPEN_READWRITE | (mode == Mode::kReadWrite ? SQLITE_OPEN_CREATE : 0);
  int rc = sqlite3_open_v2(origin.c_str(), &db, flags, nullptr);
  if (rc != SQLITE_OK && mode == Mode::kReadOnly) {
    sqlite3_close(db);
    db = nullptr;
    rc = sqlite3_open_v2(origin.c_str(), &db, SQLITE_OPEN_READONLY, nullptr);
  }
  if (rc != SQLITE_OK) {
    std::string msg = db ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    throw StoreError(origin, "", "cannot open: " + msg);
  }
  ScenarioStore store(path, db, mode);
  sqlite3_busy_timeout(db, 10000);
  exec(db, "PRAGMA foreign_keys = ON", origin);
  try {
    if (!table_exists(db, "meta", origin)) {
      // An empty file (or a new one) becomes a store; anything else is refused.
      Statement count(db, "SELECT count(*) FROM sqlite_master", origin);
      count.step();
      if (count.int64(0) != 0) {
        throw StoreError(origin, "meta", "not a dplan scenario store (no meta table)");
      }
      if (mode == Mode::kReadOnly)
        throw StoreError(origin, "meta", "empty file, not a scenario store");
      exec(db, "BEGIN IMMEDIATE", origin);
      try {
        exec(db, kSchemaSql, origin);
        for (const auto& [k, v] : std::vector<std::pair<std::string, std::string>>{
                 {"format", kStoreFormat},
                 {"schema_version", std::to_string(kStoreSchemaVersion)},
                 {"created_by", std::string("dplan ") + kVersion + " (" + kGitRevision + ")"},
                 {"created_at", now_iso8601()}}) {
          Statement one(db, "INSERT INTO meta(key, value) VALUES (?, ?)", origin);
          one.bind(1, k).bind(2, v).run();
        }
        exec(db, "COMMIT", origin);
      } catch (...) {
        sqlite3_exec(db, "ROLLBACK", nullptr, nullptr, nullptr);
        throw;
      }
    }
    Statement fmt(db, "SELECT value FROM meta WHERE key='format'", origin);
    if (!fmt.step() || fmt.text(0) != kStoreFormat) {
      throw StoreError(origin, "meta.format", "not a dplan scenario store");
    }
    Statement ver(db, "SELECT value FROM meta WHERE key='schema_version'", origin);
    if (!ver.step()) throw StoreError(origin, "meta.schema_version", "missing");
    const std::string v = ver.text(0);
    if (v != std::to_string(kStoreSchemaVersion)) {
      throw StoreError(origin, "meta.schema_version",
                       "store has schema version " + v + ", this dplan reads version " +
                           std::to_string(kStoreSchemaVersion) +
                           " (re-import the data, or use the dplan release that wrote it)");
    }
  } catch (const StoreError&) {
    throw;
  } catch (const Error& e) {
    throw StoreError(origin, "", e.what());
  }
  return store;
}

std::vector<StoreEntry> ScenarioStore::list(const StoreFilter& filter) const {
  const std::string origin = path_.string();
  std::string sql =
      "SELECT s.id, s.source, s.dataset, s.split, s.city, s.num_steps, s.dt_s, s.duration_s, "
      "s.num_agents, s.payload_bytes, s.content_hash FROM scenarios s WHERE 1=1";
  if (filter.split) sql += " AND s.split = ?1";
  if (filter.source) sql += " AND s.source = ?2";
  if (filter.tag)
    sql += " AND EXISTS (SELECT 1 FROM scenario_tags t WHERE t.scenario_id = s.id AND t.tag = ?3)";
  sql += " ORDER BY s.id";
  Statement st(db_, sql.c_str(), origin);
  if (filter.split) st.bind(1, *filter.split);
  if (filter.source) st.bind(2, *filter.source);
  if (filter.tag) st.bind(3, *filter.tag);
  std::vector<StoreEntry> out;
  std::map<std::string, std::size_t> index;
  while (st.step()) {
    StoreEntry e;
    e.id = st.text(0);
    e.source = st.text(1);
    e.dataset = st.text(2);
    e.split = st.text(3);
    e.city = st.text(4);
    e.num_steps = st.int64(5);
    e.dt_s = st.real(6);
    e.duration_s = st.real(7);
    e.num_agents = st.int64(8);
    e.payload_bytes = st.int64(9);
    e.content_hash = st.text(10);
    if (!filter.ids.empty() &&
        std::find(filter.ids.begin(), filter.ids.end(), e.id) == filter.ids.end()) {
      continue;
    }
    index[e.id] = out.size();
    out.push_back(std::move(e));
  }
  Statement tags(db_, "SELECT scenario_id, tag FROM scenario_tags ORDER BY scenario_id, tag",
                 origin);
  while (tags.step()) {
    auto it = index.find(tags.text(0));
    if (it != index.end()) out[it->second].tags.push_back(tags.text(1));
  }
  if (!filter.ids.empty()) {
    // Keep the caller's order, and report ids that are not in the store.
    std::vector<StoreEntry> ordered;
    for (const auto& id : filter.ids) {
      auto it = index.find(id);
      if (it == index.end()) throw StoreError(origin, "id", "no scenario with id '" + id + "'");
      ordered.push_back(out[it->second]);
    }
    out = std::move(ordered);
  }
  if (filter.limit && out.size() > *filter.limit) out.resize(*filter.limit);
  return out;
}

bool ScenarioStore::contains(const std::string& id) const {
  Statement st(db_, "SELECT 1 FROM scenarios WHERE id = ?", path_.string());
  st.bind(1, id);
  return st.step();
}

std::size_t ScenarioStore::size() const {
  Statement st(db_, "SELECT count(*) FROM scenarios", path_.string());
  st.step();
  return static_cast<std::size_t>(st.int64(0));
}

Scenario ScenarioStore::load(const std::string& id) const {
  const std::string origin = path_.string();
  Statement st(db_, "SELECT codec, data FROM scenario_payloads WHERE scenario_id = ?", origin);
  st.bind(1, id);
  if (!st.step()) throw StoreError(origin, "id", "no scenario with id '" + id + "'");
  const Codec codec = parse_codec(st.text(0), origin + ":" + id);
  const std::string data = st.blob(1);
  try {
    return decode_scenario(data, codec, origin + ":" + id);
  } catch (const DataError& e) {
    throw StoreError(e.file(), e.field(), e.message());
  }
}

StoreSummary ScenarioStore::summary() const {
  const std::string origin = path_.string();
  StoreSummary s;
  Statement st(db_, "SELECT source, split, duration_s, num_agents FROM scenarios", origin);
  double agents = 0;
  s.min_duration_s = std::numeric_limits<double>::infinity();
  s.min_agents = std::numeric_limits<std::int64_t>::max();
  while (st.step()) {
    ++s.num_scenarios;
    ++s.by_source[st.text(0)];
    ++s.by_split[st.text(1)];
    const double d = st.real(2);
    s.total_duration_s += d;
    s.min_duration_s = std::min(s.min_duration_s, d);
    s.max_duration_s = std::max(s.max_duration_s, d);
    const std::int64_t a = st.int64(3);
    agents += static_cast<double>(a);
    s.min_agents = std::min(s.min_agents, a);
    s.max_agents = std::max(s.max_agents, a);
  }
  if (s.num_scenarios == 0) {
    s.min_duration_s = 0;
    s.min_agents = 0;
  } else {
    s.mean_agents = agents / static_cast<double>(s.num_scenarios);
  }
  Statement tags(db_, "SELECT tag, count(*) FROM scenario_tags GROUP BY tag", origin);
  while (tags.step()) s.by_tag[tags.text(0)] = static_cast<std::size_t>(tags.int64(1));
  return s;
}

ScenarioStore::Transaction ScenarioStore::begin() {
  if (mode_ != Mode::kReadWrite) {
    throw StoreError(path_.string(), "", "store was opened read-only");
  }
  return Transaction(this);
}

ScenarioStore::Transaction::Transaction(ScenarioStore* store) : store_(store) {
  exec(store_->db_, "BEGIN IMMEDIATE", store_->path_.string());
  active_ = true;
}

ScenarioStore::Transaction::Transaction(Transaction&& o) noexcept
    : store_(o.store_), active_(o.active_) {
  o.active_ = false;
}

ScenarioStore::Transaction::~Transaction() {
  if (active_) sqlite3_exec(store_->db_, "ROLLBACK", nullptr, nullptr, nullptr);
}

void ScenarioStore::Transaction::put(const Scenario& sc, bool replace) {
  const std::string origin = store_->path_.string();
  if (!active_) throw Error("ScenarioStore::Transaction::put after commit");
  if (sc.id.empty()) throw StoreError(origin, "id", "scenario has an empty id");
  sc.validate();
  sqlite3* db = store_->db_;
  {
    Statement exists(db, "SELECT 1 FROM scenarios WHERE id = ?", origin);
    exists.bind(1, sc.id);
    if (exists.step()) {
      if (!replace) {
        throw StoreError(
            origin, "id",
            "scenario '" + sc.id + "' is already in the store (use --replace to overwrite)");
      }
      remove(sc.id);
    }
  }
  const std::string raw = encode_scenario(sc, Codec::kProtobuf);
  const std::string hash = sha256_hex(raw);
  const std::string payload = compress_payload(raw, store_->codec_);
  Statement ins(
      db,
      "INSERT INTO scenarios(id, source, dataset, split, city, num_steps, dt_s, duration_s, "
      "num_agents, current_step, imported_at, payload_bytes, content_hash) "
      "VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)",
      origin);
  ins.bind(1, sc.id)
      .bind(2, sc.source)
      .bind(3, sc.dataset)
      .bind(4, sc.split)
      .bind(5, sc.city)
      .bind(6, static_cast<std::int64_t>(sc.num_steps()))
      .bind(7, sc.dt_s)
      .bind(8, sc.duration_s())
      .bind(9, static_cast<std::int64_t>(sc.num_agents()))
      .bind(10, static_cast<std::int64_t>(sc.current_step))
      .bind(11, now_iso8601())
      .bind(12, static_cast<std::int64_t>(raw.size()))
      .bind(13, hash)
      .run();
  Statement pay(db, "INSERT INTO scenario_payloads(scenario_id, codec, data) VALUES (?,?,?)",
                origin);
  pay.bind(1, sc.id).bind(2, std::string(to_string(store_->codec_))).bind_blob(3, payload).run();
  for (const auto& tag : sc.tags) {
    Statement t(db, "INSERT OR IGNORE INTO scenario_tags(scenario_id, tag) VALUES (?,?)", origin);
    t.bind(1, sc.id).bind(2, tag).run();
  }
}

void ScenarioStore::Transaction::set_split(const std::string& id, const std::string& split) {
  const std::string origin = store_->path_.string();
  Statement st(store_->db_, "UPDATE scenarios SET split = ? WHERE id = ?", origin);
  st.bind(1, split).bind(2, id).run();
  if (sqlite3_changes(store_->db_) == 0) {
    throw StoreError(origin, "id", "no scenario with id '" + id + "'");
  }
}

void ScenarioStore::Transaction::remove(const std::string& id) {
  const std::string origin = store_->path_.string();
  for (const char* sql : {"DELETE FROM scenario_tags WHERE scenario_id = ?",
                          "DELETE FROM scenario_payloads WHERE scenario_id = ?",
                          "DELETE FROM scenarios WHERE id = ?"}) {
    Statement st(store_->db_, sql, origin);
    st.bind(1, id).run();
  }
}

void ScenarioStore::Transaction::log(const std::string& command, const std::string& details) {
  Statement st(store_->db_, "INSERT INTO import_log(at, command, details) VALUES (?,?,?)",
               store_->path_.string());
  st.bind(1, now_iso8601()).bind(2, command).bind(3, details).run();
}

void ScenarioStore::Transaction::commit() {
  if (!active_) throw Error("ScenarioStore::Transaction::commit called twice");
  exec(store_->db_, "COMMIT", store_->path_.string());
  active_ = false;
}

}  // namespace dplan::scenario

// The scenario store: many scenarios in one SQLite file (schema in docs/store.md).
// Every write happens inside a transaction; an interrupted or failed write leaves the file
// exactly as it was. Opening a file with an unknown schema version fails with a clear message.
//
//   auto store = ScenarioStore::open("world.db", ScenarioStore::Mode::kReadWrite);
//   {
//     auto tx = store.begin();
//     tx.put(scenario);          // any number of puts
//     tx.commit();               // nothing is visible (or written) before this
//   }
//   for (const auto& e : store.list({.split = "test"})) Scenario sc = store.load(e.id);
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "dplan/scenario/codec.hpp"
#include "dplan/scenario/scenario.hpp"

struct sqlite3;

namespace dplan::scenario {

inline constexpr int kStoreSchemaVersion = 1;

/// One row of the scenario index (everything but the payload).
struct StoreEntry {
  std::string id;
  std::string source;
  std::string dataset;
  std::string split;
  std::string city;
  std::vector<std::string> tags;
  std::int64_t num_steps = 0;
  double dt_s = 0.0;
  double duration_s = 0.0;
  std::int64_t num_agents = 0;
  std::int64_t payload_bytes = 0;
  std::string content_hash;  ///< SHA-256 of the uncompressed payload
};

struct StoreFilter {
  std::optional<std::string> split;
  std::optional<std::string> source;
  std::optional<std::string> tag;
  std::vector<std::string> ids;  ///< empty: all
  std::optional<std::size_t> limit;
};

struct StoreSummary {
  std::size_t num_scenarios = 0;
  std::map<std::string, std::size_t> by_source;
  std::map<std::string, std::size_t> by_split;
  std::map<std::string, std::size_t> by_tag;
  double total_duration_s = 0.0;
  double min_duration_s = 0.0;
  double max_duration_s = 0.0;
  double mean_agents = 0.0;
  std::int64_t min_agents = 0;
  std::int64_t max_agents = 0;
};

class ScenarioStore {
 public:
  enum class Mode { kReadOnly, kReadWrite };

  /// Opens (kReadWrite: creates if missing) a store. Throws dplan::StoreError naming the path
  /// when the file is not a dplan store, has another schema version, or cannot be opened.
  static ScenarioStore open(const std::filesystem::path& path, Mode mode = Mode::kReadOnly);

  ScenarioStore(ScenarioStore&&) noexcept;
  ScenarioStore& operator=(ScenarioStore&&) noexcept;
  ScenarioStore(const ScenarioStore&) = delete;
  ScenarioStore& operator=(const ScenarioStore&) = delete;
  ~ScenarioStore();

  const std::filesystem::path& path() const { return path_; }

  std::vector<StoreEntry> list(const StoreFilter& filter = {}) const;
  bool contains(const std::string& id) const;
  std::size_t size() const;
  /// Throws dplan::StoreError when the id is unknown or the payload is corrupt.
  Scenario load(const std::string& id) const;
  StoreSummary summary() const;

  /// A write transaction. Destroying it without commit() rolls everything back.
  class Transaction {
   public:
    Transaction(Transaction&&) noexcept;
    Transaction& operator=(Transaction&&) = delete;
    Transaction(const Transaction&) = delete;
    Transaction& operator=(const Transaction&) = delete;
    ~Transaction();

    /// Inserts a scenario. With `replace` an existing id is overwritten; otherwise an existing
    /// id throws dplan::StoreError.
    void put(const Scenario& scenario, bool replace = false);
    /// Sets the split of existing scenarios.
    void set_split(const std::string& id, const std::string& split);
    void remove(const std::string& id);
    /// Appends a line to the store's import log.
    void log(const std::string& command, const std::string& details);
    void commit();

   private:
    friend class ScenarioStore;
    explicit Transaction(ScenarioStore* store);
    ScenarioStore* store_;
    bool active_ = false;
  };

  /// Starts a write transaction (the store must be open kReadWrite).
  Transaction begin();

  /// Payload codec for new writes (default: protobuf+zstd).
  void set_codec(Codec codec) { codec_ = codec; }

 private:
  ScenarioStore(std::filesystem::path path, sqlite3* db, Mode mode);

  std::filesystem::path path_;
  sqlite3* db_ = nullptr;
  Mode mode_ = Mode::kReadOnly;
  Codec codec_ = Codec::kProtobufZstd;
};

}  // namespace dplan::scenario

#include "fuzz/fuzz_targets.hpp"

#include <sqlite3.h>
#include <sys/types.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdlib>
#include <fstream>
#include <stdexcept>
#include <string_view>

#include "dplan/core/error.hpp"
#include "dplan/io/importer.hpp"
#include "dplan/io/npz.hpp"
#include "dplan/model/config.hpp"
#include "dplan/scenario/codec.hpp"
#include "dplan/scenario/store.hpp"
#include "dplan/train/config.hpp"
#include "support/nuplan_fixture.hpp"

namespace dplan::fuzz {
namespace {

namespace fs = std::filesystem;

fs::path write_input(const std::string& name, const std::uint8_t* data, std::size_t size) {
  const fs::path p = scratch_dir() / name;
  fs::create_directories(p.parent_path());
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  if (!out) throw std::runtime_error("fuzz: cannot write " + p.string());
  return p;
}

void import(const std::string& format, const fs::path& path, const io::ImportOptions& options) {
  io::ImportReport report;
  (void)io::make_importer(format, options)->import_file(path, report);
}

// A valid nuPlan log and map, written once per process: each nuPlan target fuzzes one of the two
// files and pairs it with the other.
const test::NuplanFixture& nuplan_fixture() {
  static const test::NuplanFixture fx =
      test::write_nuplan_fixture(scratch_dir() / "nuplan_fixture", test::NuplanFixtureOptions{});
  return fx;
}

void womd_json(const std::uint8_t* data, std::size_t size) {
  import("womd", write_input("womd/scene.json", data, size), {});
}

void scenarionet_json(const std::uint8_t* data, std::size_t size) {
  import("scenarionet", write_input("scenarionet/scene.json", data, size), {});
}

void nuplan_db(const std::uint8_t* data, std::size_t size) {
  io::ImportOptions options;
  options.nuplan_map = nuplan_fixture().gpkg_path;
  import("nuplan", write_input("nuplan_db/log.db", data, size), options);
}

void nuplan_map(const std::uint8_t* data, std::size_t size) {
  io::ImportOptions options;
  const fs::path db = nuplan_fixture().db_path;
  options.nuplan_map = write_input("nuplan_map/map.gpkg", data, size);
  import("nuplan", db, options);
}

// Copies `db` to `name` and runs the fuzz input on the copy as SQL (errors ignored): mutations
// that keep the file a valid database, which byte flips almost never do. Statements that would
// touch other files (ATTACH, VACUUM INTO) are refused and long queries interrupted.
fs::path mutate_db(const fs::path& db, const std::string& name, const std::uint8_t* data,
                   std::size_t size) {
  const fs::path p = scratch_dir() / name;
  fs::create_directories(p.parent_path());
  fs::copy_file(db, p, fs::copy_options::overwrite_existing);
  sqlite3* raw = nullptr;
  if (sqlite3_open_v2(p.c_str(), &raw, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) {
    sqlite3_close(raw);
    throw std::runtime_error("fuzz: cannot open " + p.string());
  }
  sqlite3_limit(raw, SQLITE_LIMIT_ATTACHED, 0);
  sqlite3_set_authorizer(
      raw,
      [](void*, int action, const char*, const char*, const char*, const char*) {
        return action == SQLITE_ATTACH || action == SQLITE_DETACH ? SQLITE_DENY : SQLITE_OK;
      },
      nullptr);
  int ticks = 0;
  sqlite3_progress_handler(
      raw, 1000, [](void* n) { return ++*static_cast<int*>(n) > 20000 ? 1 : 0; }, &ticks);
  const std::string sql(reinterpret_cast<const char*>(data), size);
  sqlite3_exec(raw, sql.c_str(), nullptr, nullptr, nullptr);
  sqlite3_close(raw);
  return p;
}

void nuplan_sql(const std::uint8_t* data, std::size_t size) {
  io::ImportOptions options;
  options.nuplan_map = nuplan_fixture().gpkg_path;
  import("nuplan", mutate_db(nuplan_fixture().db_path, "nuplan_sql/log.db", data, size), options);
}

// The conversions a reader of the arrays calls; each may refuse a dtype with dplan::Error.
void use_array(const io::NpyArray& a) {
  const auto guarded = [](auto&& fn) {
    try {
      fn();
    } catch (const Error&) {
    }
  };
  guarded([&] { (void)a.to_float32(); });
  guarded([&] { (void)a.to_float64(); });
  guarded([&] { (void)a.to_int64(); });
  guarded([&] { (void)a.as_string(); });
}

void npz(const std::uint8_t* data, std::size_t size) {
  for (const auto& [name, array] : io::parse_npz(data, size, "fuzz.npz")) use_array(array);
}

void npy(const std::uint8_t* data, std::size_t size) {
  const io::NpyArray a = io::parse_npy(data, size, "fuzz.npy");
  use_array(a);
  // What was read must survive a write and a read unchanged.
  const auto bytes = io::serialize_npy(a);
  const io::NpyArray b = io::parse_npy(bytes.data(), bytes.size(), "fuzz.npy (rewritten)");
  if (b.dtype != a.dtype || b.shape != a.shape || b.data != a.data)
    throw std::logic_error("npy: serialize_npy/parse_npy round trip changed the array");
}

// First byte: the codec; the rest: the payload.
void codec(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return;
  static constexpr scenario::Codec kCodecs[] = {
      scenario::Codec::kProtobuf, scenario::Codec::kProtobufZlib, scenario::Codec::kProtobufZstd};
  const std::string_view payload(reinterpret_cast<const char*>(data + 1), size - 1);
  const scenario::Scenario sc = scenario::decode_scenario(payload, kCodecs[data[0] % 3], "fuzz");
  sc.validate();
}

void read_store(const fs::path& p) {
  const auto s = scenario::ScenarioStore::open(p, scenario::ScenarioStore::Mode::kReadOnly);
  (void)s.size();
  (void)s.summary();
  scenario::StoreFilter filter;
  filter.limit = 8;
  for (const auto& e : s.list(filter)) {
    (void)s.contains(e.id);
    try {
      (void)s.load(e.id);
    } catch (const Error&) {  // one corrupt payload does not hide the others
    }
  }
}

void store(const std::uint8_t* data, std::size_t size) {
  read_store(write_input("store/store.db", data, size));
}

// A valid store holding one scenario of the nuPlan fixture, written once per process.
const fs::path& seed_store() {
  static const fs::path p = [] {
    io::ImportOptions options;
    options.nuplan_map = nuplan_fixture().gpkg_path;
    io::ImportReport report;
    const auto scenes =
        io::make_importer("nuplan", options)->import_file(nuplan_fixture().db_path, report);
    const fs::path path = scratch_dir() / "seed_store.db";
    auto s = scenario::ScenarioStore::open(path, scenario::ScenarioStore::Mode::kReadWrite);
    auto tx = s.begin();
    tx.put(scenes.at(0));
    tx.log("fuzz", "seed store");
    tx.commit();
    return path;
  }();
  return p;
}

void store_sql(const std::uint8_t* data, std::size_t size) {
  read_store(mutate_db(seed_store(), "store_sql/store.db", data, size));
}

// The JSON configs a user hands dplan: a training config (`dplan train --config FILE`, a run's
// config.json) and a model config (a checkpoint's or an official args.json). The same bytes go
// to both, then through validate() and back through to_json().
void config(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    train::TrainConfig t = train::TrainConfig::from_json(text, "fuzz.json");
    t.validate();
    (void)train::TrainConfig::from_json(t.to_json(), "fuzz.json (round trip)");
  } catch (const Error&) {
  }
  model::ModelConfig m = model::ModelConfig::from_json(text, "args.json");
  m.validate();
  (void)model::ModelConfig::from_json(m.to_json(), "args.json (round trip)");
}

}  // namespace

void remove_dead_scratch_dirs(const fs::path& tmp) {
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(tmp, ec)) {
    const std::string name = entry.path().filename().string();
    const std::string prefix = "dplan_fuzz.";
    if (name.rfind(prefix, 0) != 0 || !entry.is_directory(ec)) continue;
    const auto dot = name.find('.', prefix.size());
    if (dot == std::string::npos) continue;
    const std::string pid_text = name.substr(prefix.size(), dot - prefix.size());
    if (pid_text.empty() || pid_text.size() > 9 ||
        pid_text.find_first_not_of("0123456789") != std::string::npos)
      continue;
    const auto pid = static_cast<pid_t>(std::stol(pid_text));
    if (::kill(pid, 0) == 0 || errno != ESRCH) continue;  // alive, or not ours to judge
    fs::remove_all(entry.path(), ec);
  }
}

const fs::path& scratch_dir() {
  static const fs::path dir = [] {
    const fs::path tmp = fs::temp_directory_path();
    remove_dead_scratch_dirs(tmp);
    std::string tmpl = (tmp / ("dplan_fuzz." + std::to_string(::getpid()) + ".XXXXXX")).string();
    if (::mkdtemp(tmpl.data()) == nullptr) throw std::runtime_error("fuzz: mkdtemp failed");
    std::atexit([] {
      std::error_code ec;
      fs::remove_all(scratch_dir(), ec);
    });
    return fs::path(tmpl);
  }();
  return dir;
}

const std::vector<FuzzTarget>& fuzz_targets() {
  static const std::vector<FuzzTarget> targets = {
      {"womd_json", womd_json},
      {"scenarionet_json", scenarionet_json},
      {"nuplan_db", nuplan_db},
      {"nuplan_map", nuplan_map},
      {"npz", npz},
      {"npy", npy},
      {"codec", codec},
      {"store", store},
      {"nuplan_sql", nuplan_sql},
      {"store_sql", store_sql},
      {"config", config},
  };
  return targets;
}

const FuzzTarget& fuzz_target(const std::string& name) {
  for (const auto& t : fuzz_targets())
    if (name == t.name) return t;
  throw std::invalid_argument("no fuzz target named '" + name + "'");
}

void run_input(const FuzzTarget& target, const std::uint8_t* data, std::size_t size) {
  try {
    target.run(data, size);
  } catch (const Error&) {
    // Bad data named as such: the contract.
  }
}

}  // namespace dplan::fuzz

#include "fuzz/fuzz_targets.hpp"

#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <stdexcept>
#include <string_view>

#include "dplan/core/error.hpp"
#include "dplan/io/importer.hpp"
#include "dplan/io/npz.hpp"
#include "dplan/scenario/codec.hpp"
#include "dplan/scenario/store.hpp"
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
  static constexpr scenario::Codec kCodecs[] = {scenario::Codec::kProtobuf,
                                                scenario::Codec::kProtobufZlib,
                                                scenario::Codec::kProtobufZstd};
  const std::string_view payload(reinterpret_cast<const char*>(data + 1), size - 1);
  const scenario::Scenario sc = scenario::decode_scenario(payload, kCodecs[data[0] % 3], "fuzz");
  sc.validate();
}

void store(const std::uint8_t* data, std::size_t size) {
  const fs::path p = write_input("store/store.db", data, size);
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

}  // namespace

const fs::path& scratch_dir() {
  static const fs::path dir = [] {
    std::string tmpl = (fs::temp_directory_path() / "dplan_fuzz.XXXXXX").string();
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
      {"womd_json", womd_json}, {"scenarionet_json", scenarionet_json},
      {"nuplan_db", nuplan_db}, {"nuplan_map", nuplan_map},
      {"npz", npz},             {"npy", npy},
      {"codec", codec},         {"store", store},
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

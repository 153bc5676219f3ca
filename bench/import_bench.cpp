// Import speed: WOMD and ScenarioNet scenes per second on one core (parse, map inference,
// route), and the cost of encoding and writing them to a store.
#include <benchmark/benchmark.h>

#include <filesystem>

#include "bench_data.hpp"
#include "dplan/io/importer.hpp"
#include "dplan/scenario/store.hpp"

namespace {

using namespace dplan;

void import_all(benchmark::State& state, const char* format, const char* folder) {
  const auto files = bench::files_in(bench::shared_data() / folder, ".json");
  if (files.empty()) {
    state.SkipWithError("shared data not found (set DPLAN_SHARED_DATA)");
    return;
  }
  auto importer = io::make_importer(format, {});
  std::size_t scenes = 0;
  std::size_t bytes = 0;
  for (auto _ : state) {
    for (const auto& f : files) {
      io::ImportReport report;
      auto sc = importer->import_file(f, report);
      benchmark::DoNotOptimize(sc);
      scenes += sc.size();
      bytes += std::filesystem::file_size(f);
    }
  }
  state.counters["scenes/s"] =
      benchmark::Counter(static_cast<double>(scenes), benchmark::Counter::kIsRate);
  state.counters["MB/s"] =
      benchmark::Counter(static_cast<double>(bytes) / 1e6, benchmark::Counter::kIsRate);
}

void BM_ImportWomd(benchmark::State& state) { import_all(state, "womd", "womd"); }
void BM_ImportScenarioNet(benchmark::State& state) {
  import_all(state, "scenarionet", "scenarionet");
}

// Encoding + one transaction per iteration writing every WOMD scene.
void BM_StoreWriteWomd(benchmark::State& state) {
  const auto files = bench::files_in(bench::shared_data() / "womd", ".json");
  if (files.empty()) {
    state.SkipWithError("shared data not found");
    return;
  }
  auto importer = io::make_importer("womd", {});
  std::vector<scenario::Scenario> scenes;
  for (const auto& f : files) {
    io::ImportReport report;
    for (auto& s : importer->import_file(f, report)) scenes.push_back(std::move(s));
  }
  const auto path = std::filesystem::temp_directory_path() / "dplan_bench_store.db";
  std::size_t n = 0;
  for (auto _ : state) {
    std::filesystem::remove(path);
    auto store = scenario::ScenarioStore::open(path, scenario::ScenarioStore::Mode::kReadWrite);
    store.set_codec(static_cast<scenario::Codec>(state.range(0)));
    auto tx = store.begin();
    for (const auto& s : scenes) tx.put(s);
    tx.commit();
    n += scenes.size();
  }
  std::filesystem::remove(path);
  state.counters["scenes/s"] =
      benchmark::Counter(static_cast<double>(n), benchmark::Counter::kIsRate);
}

void BM_StoreLoadWomd(benchmark::State& state) {
  const auto files = bench::files_in(bench::shared_data() / "womd", ".json");
  if (files.empty()) {
    state.SkipWithError("shared data not found");
    return;
  }
  const auto path = std::filesystem::temp_directory_path() / "dplan_bench_load.db";
  std::filesystem::remove(path);
  std::vector<std::string> ids;
  {
    auto importer = io::make_importer("womd", {});
    auto store = scenario::ScenarioStore::open(path, scenario::ScenarioStore::Mode::kReadWrite);
    auto tx = store.begin();
    for (const auto& f : files) {
      io::ImportReport report;
      for (auto& s : importer->import_file(f, report)) {
        ids.push_back(s.id);
        tx.put(s);
      }
    }
    tx.commit();
  }
  auto store = scenario::ScenarioStore::open(path);
  std::size_t n = 0;
  for (auto _ : state) {
    for (const auto& id : ids) {
      auto sc = store.load(id);
      benchmark::DoNotOptimize(sc);
      ++n;
    }
  }
  std::filesystem::remove(path);
  state.counters["scenes/s"] =
      benchmark::Counter(static_cast<double>(n), benchmark::Counter::kIsRate);
}

BENCHMARK(BM_ImportWomd)->Unit(benchmark::kMillisecond)->MinTime(3.0);
BENCHMARK(BM_ImportScenarioNet)->Unit(benchmark::kMillisecond)->MinTime(3.0);
// Arg: 0 protobuf, 1 protobuf+zlib, 2 protobuf+zstd.
BENCHMARK(BM_StoreWriteWomd)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->MinTime(3.0);
BENCHMARK(BM_StoreLoadWomd)->Unit(benchmark::kMillisecond)->MinTime(3.0);

}  // namespace

BENCHMARK_MAIN();

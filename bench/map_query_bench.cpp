// Map-query throughput on a real WOMD map (the largest in ../shared/data): the queries the
// simulator, metrics and feature builder issue every step.
#include <benchmark/benchmark.h>

#include <random>

#include "bench_data.hpp"
#include "dplan/io/importer.hpp"

namespace {

using namespace dplan;

struct Fixture {
  scenario::Scenario scenario;
  std::vector<geometry::Vec2> points;  // random query points around the ego's path
  bool ok = false;

  Fixture() {
    const auto file = bench::shared_data() / "womd" / "womd_2d84b1ab55ab81d3.json";  // 175 agents
    std::error_code ec;
    if (!std::filesystem::exists(file, ec)) return;
    io::ImportReport report;
    scenario = io::make_importer("womd", {})->import_file(file, report).front();
    std::mt19937 rng(42);
    std::normal_distribution<double> noise(0.0, 20.0);
    for (int i = 0; i < 4096; ++i) {
      const auto& s = scenario.ego.states[static_cast<std::size_t>(i) % scenario.num_steps()];
      points.push_back({s.x + noise(rng), s.y + noise(rng)});
    }
    ok = true;
  }
};

const Fixture& fixture() {
  static const Fixture f;
  return f;
}

template <typename Fn>
void run(benchmark::State& state, Fn&& fn) {
  const Fixture& f = fixture();
  if (!f.ok) {
    state.SkipWithError("shared data not found (set DPLAN_SHARED_DATA)");
    return;
  }
  std::size_t i = 0;
  for (auto _ : state) {
    fn(f.scenario.map, f.points[i++ & 4095]);
  }
  state.counters["queries/s"] =
      benchmark::Counter(static_cast<double>(i), benchmark::Counter::kIsRate);
}

void BM_LanesContaining(benchmark::State& s) {
  run(s, [](const scenario::Map& m, geometry::Vec2 p) {
    benchmark::DoNotOptimize(m.lanes_containing(p));
  });
}
void BM_NearestLane(benchmark::State& s) {
  run(s, [](const scenario::Map& m, geometry::Vec2 p) {
    benchmark::DoNotOptimize(m.nearest_lane(p, 50.0));
  });
}
void BM_LanesNear10m(benchmark::State& s) {
  run(s, [](const scenario::Map& m, geometry::Vec2 p) {
    benchmark::DoNotOptimize(m.lanes_near(p, 10.0));
  });
}
void BM_ElementsWithin100m(benchmark::State& s) {
  run(s, [](const scenario::Map& m, geometry::Vec2 p) {
    benchmark::DoNotOptimize(m.elements_within(p, 100.0, scenario::Layer::kLane));
  });
}
void BM_InDrivableArea(benchmark::State& s) {
  run(s, [](const scenario::Map& m, geometry::Vec2 p) {
    benchmark::DoNotOptimize(m.in_drivable_area(p));
  });
}
void BM_DistanceToDrivableArea(benchmark::State& s) {
  run(s, [](const scenario::Map& m, geometry::Vec2 p) {
    benchmark::DoNotOptimize(m.distance_to_layer(scenario::Layer::kDrivableArea, p));
  });
}
void BM_ProjectOnBaseline(benchmark::State& s) {
  run(s, [](const scenario::Map& m, geometry::Vec2 p) {
    benchmark::DoNotOptimize(m.data().lanes.front().centerline.project(p));
  });
}
void BM_PoseAtArcLength(benchmark::State& s) {
  run(s, [](const scenario::Map& m, geometry::Vec2 p) {
    const auto& l = m.data().lanes.front().centerline;
    benchmark::DoNotOptimize(
        l.pose_at(std::abs(p.x) - std::floor(std::abs(p.x) / l.length()) * l.length()));
  });
}

BENCHMARK(BM_LanesContaining);
BENCHMARK(BM_NearestLane);
BENCHMARK(BM_LanesNear10m);
BENCHMARK(BM_ElementsWithin100m);
BENCHMARK(BM_InDrivableArea);
BENCHMARK(BM_DistanceToDrivableArea);
BENCHMARK(BM_ProjectOnBaseline);
BENCHMARK(BM_PoseAtArcLength);

}  // namespace

BENCHMARK_MAIN();

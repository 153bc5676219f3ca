// The closed loop's own cost: simulated seconds per CPU second for each baseline planner in
// both observation modes, and the share of that time spent in nuPlan's metrics. Runs on the
// real scenes of ../shared/data (imported in-process).
//
//   build/release/bench/sim_bench            # prints one row per planner and mode
#include <time.h>

#include <algorithm>
#include <cstdio>
#include <vector>

#include "bench_data.hpp"
#include "dplan/io/importer.hpp"
#include "dplan/metrics/score.hpp"
#include "dplan/planners/registry.hpp"
#include "dplan/sim/simulator.hpp"

namespace {

using namespace dplan;

double cpu_now() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

}  // namespace

int main() {
  std::vector<scenario::Scenario> scenes;
  for (const auto& [format, folder] :
       {std::pair{"womd", "womd"}, std::pair{"scenarionet", "scenarionet"}}) {
    auto importer = io::make_importer(format, {});
    for (const auto& f : bench::files_in(bench::shared_data() / folder, ".json")) {
      io::ImportReport report;
      for (auto& s : importer->import_file(f, report)) {
        if (s.last_simulation_step() > static_cast<std::size_t>(s.current_step))
          scenes.push_back(std::move(s));
      }
    }
  }
  if (scenes.empty()) {
    std::fprintf(stderr, "sim_bench: no scenes (set DPLAN_SHARED_DATA)\n");
    return 1;
  }
  std::printf("%zu real scenes (WOMD + ScenarioNet), one thread\n\n", scenes.size());
  std::printf("%-18s %-13s %12s %12s %12s %10s\n", "planner", "mode", "sim s/CPU s", "median",
              "ms/step", "metrics");
  for (const char* name : {"log-replay", "constant-velocity", "idm", "pdm-closed"}) {
    for (auto mode : {sim::ObservationMode::kNonReactive, sim::ObservationMode::kReactive}) {
      double sim_s = 0.0;
      double cpu_s = 0.0;
      double metric_s = 0.0;
      std::size_t steps = 0;
      std::vector<double> rates;
      for (const auto& sc : scenes) {
        auto planner = planners::make_planner(name, {});
        sim::SimulationConfig cfg;
        cfg.mode = mode;
        const double t0 = cpu_now();
        const auto h = sim::simulate(sc, *planner, cfg);
        const double t1 = cpu_now();
        const auto score = metrics::score_scenario(h, sc);
        const double t2 = cpu_now();
        const double simulated = static_cast<double>(h.ego.size()) * sc.dt_s;
        sim_s += simulated;
        cpu_s += t2 - t0;
        metric_s += t2 - t1;
        steps += h.ego.size();
        rates.push_back(simulated / (t2 - t0));
        (void)score;
      }
      std::printf("%-18s %-13s %12.0f %12.0f %12.3f %9.0f%%\n", name, sim::to_string(mode),
                  sim_s / cpu_s, median(rates), 1e3 * cpu_s / static_cast<double>(steps),
                  100.0 * metric_s / cpu_s);
    }
  }
  return 0;
}

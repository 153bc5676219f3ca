#include "world/detail/task.hpp"

#include <fmt/format.h>
#include <libsumo/libsumo.h>

#include <algorithm>
#include <cstdlib>
#include <ctime>
#include <functional>
#include <map>
#include <set>

#include "dplan/core/error.hpp"
#include "dplan/scenario/store.hpp"
#include "world/detail/cutter.hpp"
#include "world/detail/demand.hpp"
#include "world/detail/networks.hpp"
#include "world/detail/recorder.hpp"
#include "world/detail/road_network.hpp"
#include "world/detail/subprocess.hpp"
#include "world/detail/world_map.hpp"

namespace dplan::world::detail {

namespace fs = std::filesystem;

namespace {

double cpu_seconds() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }

// Every k-th of n items, at most `cap` of them (nuPlan's equi-sampling).
template <typename T>
std::vector<T> equi_sample(const std::vector<T>& items, int cap) {
  if (cap <= 0) return {};
  if (static_cast<int>(items.size()) <= cap) return items;
  std::vector<T> out;
  const std::size_t step = items.size() / static_cast<std::size_t>(cap);
  for (std::size_t i = 0; i < items.size() && static_cast<int>(out.size()) < cap; i += step)
    out.push_back(items[i]);
  return out;
}

std::vector<std::string> tags_within(const std::vector<Event>& events, int from, int to) {
  std::set<std::string> tags;
  for (const Event& e : events) {
    if (e.step >= from && e.step <= to) tags.insert(kScenarioTypes[e.type]);
  }
  return {tags.begin(), tags.end()};
}

// SUMO's command line for one run.
std::vector<std::string> sumo_args(const TaskSpec& spec, const fs::path& net_file,
                                   const fs::path& vtypes, const fs::path& errors) {
  return {"-n", net_file.string(), "-a", vtypes.string(), "--step-length",
          fmt::format("{}", spec.sim.step_s), "--seed", std::to_string(spec.seed % 2147483647ULL),
          "--no-step-log", "true", "--duration-log.disable", "true", "--no-warnings", "true",
          "--xml-validation", "never", "--xml-validation.net", "never", "--error-log",
          errors.string(), "--lanechange.duration",
          fmt::format("{}", spec.sim.lane_change_duration_s), "--step-method.ballistic", "true",
          "--collision.action", "warn", "--collision.check-junctions", "true", "--time-to-teleport",
          fmt::format("{}", spec.sim.time_to_teleport_s), "--ignore-route-errors", "true",
          "--max-depart-delay", "60", "--pedestrian.model", "striping", "--threads", "1",
          // Debian's libsumo keeps SUMO's assertions. After a halt EIDM opens a startup window
          // as long as its pending reaction steps (MSCFModel_EIDM::finalizeSpeed ->
          // applyStartupDelay), and a vehicle already faster than SUMO's halting speed inside it
          // aborts the process (`veh->getSpeed() <= SUMO_const_haltingSpeed`; cf. SUMO #11067):
          // one tiny run in 30 did. Never arming the window avoids it; EIDM keeps its reaction
          // time while driving and its drive-off (slow-to-start) term.
          "--startup-wait-threshold", "1e6"};
}

// What one SUMO run leaves: the network as SUMO read it, the recording, the vehicle types it
// used and the demand's description.
struct SimulatedRun {
  RoadNetwork net;
  Recording rec;
  std::vector<VehicleTypeInfo> types;
  std::string demand_note;
};

// Runs SUMO (libsumo, in this process; SUMO_HOME lets it find its schemas offline).
SimulatedRun simulate_run(const TaskSpec& spec, const fs::path& net_file,
                          const std::vector<VehicleTypeInfo>& types, const fs::path& vtypes) {
  ::setenv("SUMO_HOME", spec.sumo_home.c_str(), 1);
  const fs::path errors = spec.dir / "sumo-errors.log";
  auto sumo_failure = [&](const std::string& what, const std::exception& e) {
    const std::string tail = tail_of(errors);
    return DataError(net_file.string(), "",
                     fmt::format("SUMO {} (network {}, run {}): {}{}", what, spec.network.name,
                                 spec.run, e.what(), tail.empty() ? "" : "\n" + tail));
  };
  try {
    libsumo::Simulation::load(sumo_args(spec, net_file, vtypes, errors));
  } catch (const std::exception& e) {
    throw sumo_failure("could not load the network", e);
  }
  SimulatedRun out;
  try {
    out.net = read_road_network();
    limit_turn_speeds(out.net, spec.sim.turn_lateral_accel_mps2);
    Demand demand(out.net, spec.demand, types, spec.density_per_lane_km, mix_seed(spec.seed, 17));
    out.demand_note = demand.describe();
    out.rec = record_simulation(out.net, demand, spec.sim);
    out.types = demand.types();
    libsumo::Simulation::close();
  } catch (const DataError&) {
    throw;
  } catch (const std::exception& e) {
    throw sumo_failure("failed while simulating", e);
  }
  return out;
}

// Builds and stores a window's scenario; false when the cutter refuses it.
using PutWindow = std::function<bool(const Window&)>;

// Closed-loop scenarios around tagged events: start event_offset_s before the event, run
// closed_loop_s, with history before and the expert's future after; equi-sampled per type.
void cut_test_scenarios(const TaskSpec& spec, const Cutter& cutter, const Recording& rec,
                        const std::vector<int>& candidates, const PutWindow& put,
                        TaskSummary& summary) {
  const int hist = cutter.steps(spec.cut.history_s);
  const int fut = cutter.steps(spec.cut.future_s);
  const int offset = cutter.steps(spec.cut.event_offset_s);
  const int loop = cutter.steps(spec.cut.closed_loop_s);
  std::vector<std::vector<std::pair<int, int>>> by_type(kNumScenarioTypes);  // (step, ego)
  for (int ego : candidates) {
    const ObjectTrack& o = rec.objects[ego];
    for (const Event& e : cutter.events(ego)) {
      const int first = e.step - offset - hist;
      const int last = e.step - offset + loop + fut;
      if (first < o.first || last > cutter.last_usable_step(ego)) continue;
      by_type[e.type].push_back({e.step, ego});
    }
  }
  std::map<std::pair<int, int>, std::set<std::string>> chosen;  // (ego, anchor) -> types
  for (int t = 0; t < kNumScenarioTypes; ++t) {
    auto& list = by_type[t];
    std::sort(list.begin(), list.end());
    for (const auto& [step, ego] : equi_sample(list, spec.cut.max_test_per_type_per_run))
      chosen[{ego, step}].insert(kScenarioTypes[t]);
  }
  // Events of one ego within a second of each other make one scenario.
  std::vector<std::pair<std::pair<int, int>, std::set<std::string>>> merged;
  for (const auto& [key, tags] : chosen) {
    if (!merged.empty() && merged.back().first.first == key.first &&
        key.second - merged.back().first.second <= cutter.steps(1.0)) {
      merged.back().second.insert(tags.begin(), tags.end());
      continue;
    }
    merged.emplace_back(key, tags);
  }
  for (const auto& [key, tags] : merged) {
    Window w;
    w.ego = key.first;
    w.current = key.second - offset;
    w.first = w.current - hist;
    w.end = w.current + loop;
    w.last = w.end + fut;
    w.tags.assign(tags.begin(), tags.end());
    if (!put(w)) ++summary.dropped_windows;
  }
}

// Training / validation recordings: up to train_window_s per scenario, consecutive windows
// overlapping by history + future so that their planning steps join up.
void cut_training_scenarios(const TaskSpec& spec, const Cutter& cutter, const Recording& rec,
                            const std::vector<int>& candidates, const PutWindow& put,
                            TaskSummary& summary) {
  const int hist = cutter.steps(spec.cut.history_s);
  const int fut = cutter.steps(spec.cut.future_s);
  const int window = cutter.steps(spec.cut.train_window_s) + 1;
  const int min_window = cutter.steps(spec.cut.min_train_window_s) + 1;
  std::vector<int> usable;
  for (int ego : candidates) {
    const int steps = cutter.last_usable_step(ego) - rec.objects[ego].first + 1;
    if (steps >= min_window) usable.push_back(ego);
  }
  for (int ego : equi_sample(usable, spec.cut.max_egos_per_run)) {
    const ObjectTrack& o = rec.objects[ego];
    const std::vector<Event> events = cutter.events(ego);
    const int usable_last = cutter.last_usable_step(ego);
    int first = o.first;
    for (int k = 0; k < 3 && usable_last - first + 1 >= min_window; ++k) {
      bool done = false;
      for (int attempt = 0; attempt < 4 && !done; ++attempt) {
        const int start = first + attempt * cutter.steps(0.5);
        const int len = std::min(window, usable_last - start + 1);
        if (len < min_window) break;
        Window w;
        w.ego = ego;
        w.first = start;
        w.current = start + hist;
        w.last = start + len - 1;
        w.end = w.last - fut;
        w.tags = tags_within(events, w.current, w.end);
        done = put(w);
        if (done) first = w.end - hist + 1;
      }
      if (!done) {
        ++summary.dropped_windows;
        break;
      }
    }
  }
}

}  // namespace

TaskSummary run_task(const TaskSpec& spec) {
  const double cpu0 = cpu_seconds();
  TaskSummary summary;
  summary.network = spec.network.name;
  summary.split = spec.network.split;
  summary.run = spec.run;
  summary.seed = spec.seed;
  fs::create_directories(spec.dir);

  const fs::path net_file = prepare_network(spec.network, spec.sumo_home, spec.dir / "net");
  Rng rng(spec.seed);
  const fs::path vtypes = spec.dir / "vtypes.add.xml";
  const std::vector<VehicleTypeInfo> types = write_vehicle_types(spec.demand, rng, vtypes);
  const SimulatedRun run = simulate_run(spec, net_file, types, vtypes);
  summary.sim_s = run.rec.sim_cpu_s;
  const double cut0 = cpu_seconds();
  for (const auto& o : run.rec.objects) (o.person ? summary.persons : summary.vehicles) += 1;

  const WorldMap map(run.net, spec.network.name);
  const Cutter cutter(spec.network, spec.run, run.net, map, run.rec, run.types, spec.cut,
                      spec.rules);
  const std::vector<int> candidates = cutter.ego_candidates();
  auto store = scenario::ScenarioStore::open(spec.store, scenario::ScenarioStore::Mode::kReadWrite);
  auto tx = store.begin();
  const PutWindow put = [&](const Window& w) {
    scenario::Scenario sc;
    if (!cutter.build(w, spec.network.split, sc)) return false;
    sc.notes.push_back(run.demand_note);
    tx.put(sc);
    ++summary.scenarios;
    summary.training_samples += static_cast<std::size_t>(w.end - w.current + 1);
    return true;
  };
  if (spec.network.split == "test") {
    cut_test_scenarios(spec, cutter, run.rec, candidates, put, summary);
  } else {
    cut_training_scenarios(spec, cutter, run.rec, candidates, put, summary);
  }
  tx.log("world task",
         fmt::format("{} run {}: {} scenarios", spec.network.name, spec.run, summary.scenarios));
  tx.commit();
  summary.cut_s = cpu_seconds() - cut0;
  summary.cpu_s = cpu_seconds() - cpu0;
  return summary;
}

}  // namespace dplan::world::detail

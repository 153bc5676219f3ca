#include "dplan/runner/runner.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <ctime>
#include <fstream>
#include <iostream>
#include <mutex>
#include <set>
#include <thread>

#include "dplan/core/atomic_file.hpp"
#include "dplan/core/error.hpp"
#include "dplan/core/progress.hpp"

namespace dplan::runner {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

double thread_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

json metrics_json(const metrics::ScenarioScore& s) {
  json m = json::object();
  for (const auto& r : s.metrics) {
    json e;
    e["score"] = r.score ? json(*r.score) : json(nullptr);
    e["stats"] = r.stats;
    if (!r.error.empty()) e["error"] = r.error;
    m[r.name] = e;
  }
  return m;
}

json scenario_json(const scenario::Scenario& sc, const sim::SimulationHistory& h,
                   const ScenarioResult& o, const std::string& planner) {
  json j;
  j["id"] = sc.id;
  j["planner"] = planner;
  j["mode"] = to_string(h.mode);
  j["tags"] = sc.tags;
  j["frame"] = {
      {"crs", sc.frame.crs}, {"origin_x", sc.frame.origin_x}, {"origin_y", sc.frame.origin_y}};
  j["start_step"] = h.start_step;
  j["score"] = o.score.score;
  j["metrics"] = metrics_json(o.score);
  j["failure_onsets"] = to_json(o.score.onsets);
  j["vehicle"] = {{"name", h.vehicle.name},
                  {"length_m", h.vehicle.length_m},
                  {"width_m", h.vehicle.width_m},
                  {"wheelbase_m", h.vehicle.wheelbase_m}};
  json ego = json::array();
  const std::int64_t t0 = h.ego.empty() ? 0 : h.ego.front().time_us;
  for (std::size_t i = 0; i < h.ego.size(); ++i) {
    const auto& s = h.ego[i];
    ego.push_back({{"t", static_cast<double>(s.time_us - t0) * 1e-6},
                   {"x", s.rear_axle.x},
                   {"y", s.rear_axle.y},
                   {"heading", s.rear_axle.heading},
                   {"v", s.v_lon},
                   {"a", s.a_lon},
                   {"steering", s.steering_angle},
                   {"plan_status", sim::to_string(h.plan_status[i])}});
  }
  j["ego"] = std::move(ego);
  json messages = json::array();
  for (std::size_t i = 0; i < h.plan_messages.size(); ++i) {
    if (!h.plan_messages[i].empty())
      messages.push_back({{"iteration", i}, {"message", h.plan_messages[i]}});
  }
  j["plan_messages"] = std::move(messages);
  if (!h.plans.empty()) {
    json plans = json::array();
    for (const auto& p : h.plans) {
      json poses = json::array();
      if (!p.trajectory.empty()) {
        for (const auto& s : p.trajectory.states()) {
          poses.push_back({static_cast<double>(s.time_us - t0) * 1e-6, s.rear_axle.x, s.rear_axle.y,
                           s.rear_axle.heading});
        }
      }
      plans.push_back({{"status", sim::to_string(p.status)}, {"poses", std::move(poses)}});
    }
    j["plans"] = std::move(plans);
    j["plans_columns"] = {"t", "x", "y", "heading"};
  }
  return j;
}

json row_json(const ScenarioResult& o, bool with_open_loop) {
  json m = json::object();
  for (const auto& r : o.score.metrics) m[r.name] = r.score ? json(*r.score) : json(nullptr);
  json row = {{"id", o.id},
              {"tags", o.tags},
              {"score", o.score.score},
              {"metrics", m},
              {"fallback_plans", o.fallback_plans},
              {"failed_plans", o.failed_plans}};
  if (with_open_loop) {
    json ol = json::object();
    for (const auto& e : o.open_loop.ego) {
      ol[fmt::format("ego_ade_{:g}s", e.horizon_s)] = e.ade_m;
      ol[fmt::format("ego_fde_{:g}s", e.horizon_s)] = e.fde_m;
    }
    for (const auto& e : o.open_loop.predictions) {
      if (e.count == 0) continue;
      ol[fmt::format("pred_ade_{:g}s", e.horizon_s)] = e.ade_m;
      ol[fmt::format("pred_fde_{:g}s", e.horizon_s)] = e.fde_m;
      ol[fmt::format("pred_miss_{:g}s", e.horizon_s)] = e.miss_rate;
    }
    row["open_loop"] = ol;
  }
  return row;
}

// The score fields of a summary (CLS, metric means, per type) from its scenario rows.
void score_fields(json& summary, const std::vector<metrics::ScenarioScore>& scores) {
  const metrics::Aggregate agg = metrics::aggregate(scores);
  summary["num_scenarios"] = scores.size();
  summary["score"] = agg.cls();
  json means = json::object();
  for (const auto& [k, v] : agg.metric_means) means[k] = v;
  summary["metrics"] = means;
  json by_type = json::object();
  for (const auto& [k, v] : agg.by_type)
    by_type[k] = {{"score", 100.0 * v}, {"count", agg.type_counts.at(k)}};
  summary["by_type"] = by_type;
}

}  // namespace

json to_json(const metrics::FailureOnsets& o) {
  auto v = [](const std::optional<std::size_t>& x) { return x ? json(*x) : json(nullptr); };
  return {{"at_fault_collision", v(o.at_fault_collision)},
          {"off_drivable_area", v(o.off_drivable_area)},
          {"off_route", v(o.off_route)}};
}

std::pair<std::size_t, std::size_t> parse_shard(const std::string& text, const std::string& field) {
  const auto slash = text.find('/');
  std::size_t k = 0, n = 0;
  try {
    if (slash == std::string::npos) throw std::invalid_argument("no slash");
    std::size_t used = 0;
    k = std::stoul(text.substr(0, slash), &used);
    if (used != slash) throw std::invalid_argument("trailing");
    const std::string rest = text.substr(slash + 1);
    n = std::stoul(rest, &used);
    if (used != rest.size()) throw std::invalid_argument("trailing");
  } catch (const std::exception&) {
    throw ConfigError("command line", field, "'" + text + "' is not K/N");
  }
  if (n < 1 || k < 1 || k > n)
    throw ConfigError("command line", field, "'" + text + "' needs 1 <= K <= N");
  return {k, n};
}

std::vector<scenario::StoreEntry> select(const std::string& store_path, const Selection& sel) {
  if (sel.shard.second < 1 || sel.shard.first < 1 || sel.shard.first > sel.shard.second)
    throw ConfigError("selection", "shard", "needs 1 <= K <= N");
  const auto store = scenario::ScenarioStore::open(store_path);
  scenario::StoreFilter f;
  if (!sel.split.empty()) f.split = sel.split;
  if (!sel.tag.empty()) f.tag = sel.tag;
  f.ids = sel.ids;
  if (sel.limit > 0) f.limit = sel.limit;
  const std::vector<scenario::StoreEntry> all = store.list(f);
  if (all.empty()) throw DataError(store_path, "", "no scenario matches the selection");
  std::vector<scenario::StoreEntry> out;
  for (std::size_t i = sel.shard.first - 1; i < all.size(); i += sel.shard.second)
    out.push_back(all[i]);
  return out;
}

RunResult run(const RunSpec& spec) {
  if (spec.jobs < 1) throw ConfigError("command line", "--jobs", "must be >= 1");
  if (!spec.make_planner)
    (void)planners::make_planner(spec.planner, spec.planner_options);  // fail early on a bad name
  if (spec.entries.empty()) throw DataError(spec.store, "", "no scenario matches the selection");
  spec.sim.validate();
  const fs::path& out = spec.out;
  if (!out.empty()) fs::create_directories(out / "scenarios");

  RunResult result;
  std::vector<ScenarioResult>& outcomes = result.scenarios;
  outcomes.resize(spec.entries.size());
  std::atomic<std::size_t> next{0};
  std::mutex mu;
  ProgressLine progress(fmt::format("simulate {} ({})", spec.planner, to_string(spec.sim.mode)),
                        spec.entries.size());
  progress.set_quiet(spec.quiet);
  auto worker = [&]() {
    const auto store = scenario::ScenarioStore::open(spec.store);
    for (;;) {
      const std::size_t i = next++;
      if (i >= spec.entries.size()) return;
      ScenarioResult& o = outcomes[i];
      o.id = spec.entries[i].id;
      o.tags = spec.entries[i].tags;
      try {
        const scenario::Scenario sc = store.load(o.id);
        auto planner = spec.make_planner
                           ? spec.make_planner(spec.entries[i])
                           : planners::make_planner(spec.planner, spec.planner_options);
        const double c0 = thread_cpu_seconds();
        const sim::SimulationHistory h = sim::simulate(sc, *planner, spec.sim);
        const double c1 = thread_cpu_seconds();
        o.score = metrics::score_scenario(h, sc);
        if (spec.sim.record_plans) o.open_loop = metrics::open_loop_metrics(h, sc);
        const double c2 = thread_cpu_seconds();
        o.cpu_s = c2 - c0;
        o.metrics_cpu_s = c2 - c1;
        o.simulated_s =
            h.ego.empty()
                ? 0.0
                : static_cast<double>(h.ego.back().time_us - h.ego.front().time_us) * 1e-6 +
                      sc.dt_s;
        for (double s : h.plan_seconds) o.planner_s += s;
        for (auto st : h.plan_status) {
          o.fallback_plans += st == sim::PlanStatus::kFallback ? 1 : 0;
          o.failed_plans += st == sim::PlanStatus::kFailed ? 1 : 0;
        }
        o.ok = true;
        if (!out.empty()) {
          write_file_atomic(out / "scenarios" / (safe_file_name(o.id) + ".json"),
                            scenario_json(sc, h, o, spec.planner).dump(1));
        }
        if (spec.on_scenario) {
          std::lock_guard<std::mutex> lock(mu);
          spec.on_scenario(sc, h, o.score);
        }
      } catch (const std::exception& e) {
        o.ok = false;
        o.error = e.what();
      }
      std::lock_guard<std::mutex> lock(mu);
      progress.advance(1, o.ok ? fmt::format("{} {:.2f}", o.id, o.score.score) : o.id + " FAILED");
    }
  };
  std::vector<std::thread> threads;
  const int n_threads = std::min<int>(spec.jobs, static_cast<int>(spec.entries.size()));
  threads.reserve(static_cast<std::size_t>(n_threads));
  for (int k = 0; k < n_threads; ++k) threads.emplace_back(worker);
  for (auto& t : threads) t.join();
  progress.finish();

  std::vector<metrics::ScenarioScore> scores;
  json per = json::array();
  json failed = json::array();
  double sim_s = 0.0, cpu_s = 0.0, metrics_s = 0.0, planner_s = 0.0;
  for (const ScenarioResult& o : outcomes) {
    if (!o.ok) {
      failed.push_back({{"id", o.id}, {"tags", o.tags}, {"reason", o.error}});
      continue;
    }
    metrics::ScenarioScore s = o.score;
    s.tags = o.tags;
    scores.push_back(s);
    per.push_back(row_json(o, spec.sim.record_plans));
    sim_s += o.simulated_s;
    cpu_s += o.cpu_s;
    metrics_s += o.metrics_cpu_s;
    planner_s += o.planner_s;
  }
  json& summary = result.summary;
  const planners::PlannerOptions& po = spec.planner_options;
  summary["planner"] = spec.planner;
  if (!po.guide.empty()) {
    summary["guidance"] = {{"guide", po.guide}, {"scale", po.guide_scale}, {"mode", po.guide_mode}};
  }
  if (!po.use_speed_limits) summary["use_speed_limits"] = false;
  if (spec.planner.rfind("diffusion", 0) == 0) {
    summary["sampler"] = {{"temperature", po.temperature}, {"solver_steps", po.solver_steps}};
  }
  // Which weights planned: the run names its model even when it fell back to the shipped one.
  if (const std::string ck = planners::planner_checkpoint(spec.planner, po); !ck.empty())
    summary["checkpoint"] = ck;
  summary["mode"] = to_string(spec.sim.mode);
  summary["store"] = spec.store;
  score_fields(summary, scores);
  summary["num_failed"] = failed.size();
  summary["per_scenario"] = per;
  summary["failed"] = failed;
  summary["timing"] = {{"simulated_s", sim_s},
                       {"cpu_s", cpu_s},
                       {"simulated_s_per_cpu_s", cpu_s > 0 ? sim_s / cpu_s : 0.0},
                       {"metrics_share", cpu_s > 0 ? metrics_s / cpu_s : 0.0},
                       {"planner_wall_s", planner_s}};
  if (spec.shard) {
    summary["shard"] = {spec.shard->first, spec.shard->second};
    json order = json::array();
    for (const ScenarioResult& o : outcomes) order.push_back(o.id);
    summary["order"] = order;
  }
  if (!out.empty()) write_file_atomic(out / "summary.json", summary.dump(2));
  return result;
}

json read_json(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw DataError(path.string(), "", "cannot be read");
  try {
    return json::parse(in);
  } catch (const std::exception& e) {
    throw DataError(path.string(), "", std::string("malformed JSON: ") + e.what());
  }
}

json merge(const std::vector<fs::path>& shards, const fs::path& out) {
  if (shards.empty()) throw ConfigError("command line", "--merge", "needs run directories");
  struct Shard {
    fs::path dir;
    json summary;
    std::size_t k = 1, n = 1;
  };
  std::vector<Shard> parts;
  for (const fs::path& d : shards) {
    Shard s{d, read_json(d / "summary.json")};
    const fs::path file = d / "summary.json";
    for (const char* key : {"planner", "mode", "per_scenario", "failed", "timing"}) {
      if (!s.summary.contains(key)) throw DataError(file.string(), key, "missing");
    }
    if (s.summary.contains("shard")) {
      s.k = s.summary["shard"].at(0).get<std::size_t>();
      s.n = s.summary["shard"].at(1).get<std::size_t>();
    }
    parts.push_back(std::move(s));
  }
  const json& first = parts.front().summary;
  for (const Shard& s : parts) {
    for (const char* key :
         {"planner", "mode", "guidance", "sampler", "use_speed_limits", "checkpoint"}) {
      if (s.summary.value(key, json()) != first.value(key, json()))
        throw DataError((s.dir / "summary.json").string(), key,
                        "differs from " + (parts.front().dir / "summary.json").string());
    }
  }
  // Rows back in the order of the unsharded selection: shard k holds positions k-1, k-1+N, ...
  std::sort(parts.begin(), parts.end(), [](const Shard& a, const Shard& b) { return a.k < b.k; });
  const std::size_t n = parts.front().n;
  bool complete = parts.size() == n;
  for (std::size_t i = 0; i < parts.size(); ++i)
    complete = complete && parts[i].k == i + 1 && parts[i].n == n;
  // Every scenario (ok or failed) takes its position; rows by position.
  struct Row {
    std::size_t position;
    json row;
    bool ok;
  };
  std::vector<Row> rows;
  std::set<std::string> seen;
  for (const Shard& s : parts) {
    const json& order = s.summary.contains("order") ? s.summary["order"] : json::array();
    std::map<std::string, std::size_t> local;
    for (std::size_t j = 0; j < order.size(); ++j) local[order[j].get<std::string>()] = j;
    auto add = [&](const json& r, bool ok) {
      const std::string id = r.at("id").get<std::string>();
      if (!seen.insert(id).second)
        throw DataError((s.dir / "summary.json").string(), "per_scenario",
                        "scenario '" + id + "' is in two shards");
      const auto it = local.find(id);
      const std::size_t j = it != local.end() ? it->second : rows.size();
      rows.push_back({complete ? (s.k - 1) + j * n : rows.size(), r, ok});
    };
    for (const json& r : s.summary["per_scenario"]) add(r, true);
    for (const json& r : s.summary["failed"]) add(r, false);
  }
  std::stable_sort(rows.begin(), rows.end(),
                   [](const Row& a, const Row& b) { return a.position < b.position; });

  std::vector<metrics::ScenarioScore> scores;
  json per = json::array();
  json failed = json::array();
  for (const Row& r : rows) {
    if (!r.ok) {
      failed.push_back(r.row);
      continue;
    }
    metrics::ScenarioScore s;
    s.scenario_id = r.row.at("id").get<std::string>();
    s.tags = r.row.at("tags").get<std::vector<std::string>>();
    s.score = r.row.at("score").get<double>();
    for (const auto& [name, v] : r.row.at("metrics").items()) {
      metrics::MetricResult m;
      m.name = name;
      if (!v.is_null()) m.score = v.get<double>();
      s.metrics.push_back(m);
    }
    scores.push_back(std::move(s));
    per.push_back(r.row);
  }
  json summary = first;
  summary.erase("shard");
  summary.erase("order");
  score_fields(summary, scores);
  summary["num_failed"] = failed.size();
  summary["per_scenario"] = per;
  summary["failed"] = failed;
  double sim_s = 0.0, cpu_s = 0.0, planner_s = 0.0, metrics_s = 0.0;
  for (const Shard& s : parts) {
    const json& t = s.summary["timing"];
    sim_s += t.value("simulated_s", 0.0);
    cpu_s += t.value("cpu_s", 0.0);
    planner_s += t.value("planner_wall_s", 0.0);
    metrics_s += t.value("metrics_share", 0.0) * t.value("cpu_s", 0.0);
  }
  summary["timing"] = {{"simulated_s", sim_s},
                       {"cpu_s", cpu_s},
                       {"simulated_s_per_cpu_s", cpu_s > 0 ? sim_s / cpu_s : 0.0},
                       {"metrics_share", cpu_s > 0 ? metrics_s / cpu_s : 0.0},
                       {"planner_wall_s", planner_s}};
  if (!complete) summary["merged_incomplete_shards"] = true;
  fs::create_directories(out / "scenarios");
  for (const Shard& s : parts) {
    if (!fs::exists(s.dir / "scenarios")) continue;
    for (const auto& e : fs::directory_iterator(s.dir / "scenarios")) {
      fs::copy_file(e.path(), out / "scenarios" / e.path().filename(),
                    fs::copy_options::overwrite_existing);
    }
  }
  write_file_atomic(out / "summary.json", summary.dump(2));
  return summary;
}

void print_result(const json& summary, const fs::path& out) {
  const double cpu_s = summary["timing"].value("cpu_s", 0.0);
  const double sim_s = summary["timing"].value("simulated_s", 0.0);
  const double share = summary["timing"].value("metrics_share", 0.0);
  std::cout << fmt::format("{} ({}): CLS {:.2f} over {} scenarios",
                           summary["planner"].get<std::string>(),
                           summary["mode"].get<std::string>(), summary["score"].get<double>(),
                           summary["num_scenarios"].get<std::size_t>());
  if (!summary["failed"].empty()) std::cout << fmt::format(", {} failed", summary["failed"].size());
  std::cout << fmt::format("\n  {:.0f} simulated s per CPU s ({:.0f}% in metrics); summary: {}\n",
                           cpu_s > 0 ? sim_s / cpu_s : 0.0, 100.0 * share,
                           (out / "summary.json").string());
  for (const auto& f : summary["failed"])
    std::cout << "  failed: " << f["id"].get<std::string>() << ": "
              << f["reason"].get<std::string>() << '\n';
}

}  // namespace dplan::runner

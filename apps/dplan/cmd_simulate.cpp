// dplan simulate: nuPlan-style closed-loop simulation of a planner on scenarios from a store,
// scored with nuPlan's closed-loop metrics. Results do not depend on --jobs.
#include <fmt/format.h>
#include <time.h>

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <iostream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "commands.hpp"
#include "dplan/core/atomic_file.hpp"
#include "dplan/core/error.hpp"
#include "dplan/core/progress.hpp"
#include "dplan/metrics/open_loop.hpp"
#include "dplan/metrics/score.hpp"
#include "dplan/planners/registry.hpp"
#include "dplan/scenario/store.hpp"
#include "dplan/sim/simulator.hpp"

namespace dplan::cli {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct SimulateOptions {
  std::string store;
  std::string split;
  std::string scenarios;  // comma-separated ids
  std::string tag;
  std::size_t limit = 0;
  std::string planner;
  planners::PlannerOptions planner_options;
  std::string mode = "non-reactive";
  int jobs = 1;
  std::string out;
  bool record_plans = false;
  double max_duration_s = 0.0;
  std::string vehicle = "log";
  bool quiet = false;
};

double thread_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

std::vector<std::string> split_ids(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

struct Outcome {
  std::string id;
  std::vector<std::string> tags;
  bool ok = false;
  std::string error;
  metrics::ScenarioScore score;
  metrics::OpenLoopResult open_loop;
  double simulated_s = 0.0;
  double cpu_s = 0.0;
  double metrics_cpu_s = 0.0;
  double planner_s = 0.0;
  std::size_t fallback_plans = 0;
  std::size_t failed_plans = 0;
};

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

json scenario_json(const scenario::Scenario& sc, const sim::SimulationHistory& h, const Outcome& o,
                   const SimulateOptions& opt) {
  json j;
  j["id"] = sc.id;
  j["planner"] = opt.planner;
  j["mode"] = to_string(h.mode);
  j["tags"] = sc.tags;
  j["frame"] = {
      {"crs", sc.frame.crs}, {"origin_x", sc.frame.origin_x}, {"origin_y", sc.frame.origin_y}};
  j["start_step"] = h.start_step;
  j["score"] = o.score.score;
  j["metrics"] = metrics_json(o.score);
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

int run_simulate(const SimulateOptions& opt) {
  if (opt.jobs < 1) throw ConfigError("command line", "--jobs", "must be >= 1");
  const auto mode = sim::parse_observation_mode(opt.mode);
  (void)planners::make_planner(opt.planner, opt.planner_options);  // fail early on a bad name
  std::vector<scenario::StoreEntry> entries;
  {
    const auto store = scenario::ScenarioStore::open(opt.store);
    scenario::StoreFilter f;
    if (!opt.split.empty()) f.split = opt.split;
    if (!opt.tag.empty()) f.tag = opt.tag;
    f.ids = split_ids(opt.scenarios);
    if (opt.limit > 0) f.limit = opt.limit;
    entries = store.list(f);
  }
  if (entries.empty()) throw DataError(opt.store, "", "no scenario matches the selection");
  const fs::path out(opt.out);
  fs::create_directories(out / "scenarios");

  sim::SimulationConfig cfg;
  cfg.mode = mode;
  cfg.record_plans = opt.record_plans;
  if (opt.max_duration_s > 0.0) cfg.max_duration_s = opt.max_duration_s;
  if (opt.vehicle == "pacifica") cfg.vehicle = scenario::VehicleParameters::pacifica();
  if (opt.vehicle == "delivery") cfg.vehicle = scenario::VehicleParameters::delivery_vehicle();
  cfg.validate();

  std::vector<Outcome> outcomes(entries.size());
  std::atomic<std::size_t> next{0};
  std::mutex mu;
  ProgressLine progress(fmt::format("simulate {} ({})", opt.planner, opt.mode), entries.size());
  progress.set_quiet(opt.quiet);
  auto worker = [&]() {
    const auto store = scenario::ScenarioStore::open(opt.store);
    for (;;) {
      const std::size_t i = next++;
      if (i >= entries.size()) return;
      Outcome& o = outcomes[i];
      o.id = entries[i].id;
      o.tags = entries[i].tags;
      try {
        const scenario::Scenario sc = store.load(o.id);
        auto planner = planners::make_planner(opt.planner, opt.planner_options);
        const double c0 = thread_cpu_seconds();
        const sim::SimulationHistory h = sim::simulate(sc, *planner, cfg);
        const double c1 = thread_cpu_seconds();
        o.score = metrics::score_scenario(h, sc);
        if (opt.record_plans) o.open_loop = metrics::open_loop_metrics(h, sc);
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
        write_file_atomic(out / "scenarios" / (safe_file_name(o.id) + ".json"),
                          scenario_json(sc, h, o, opt).dump(1));
      } catch (const std::exception& e) {
        o.ok = false;
        o.error = e.what();
      }
      std::lock_guard<std::mutex> lock(mu);
      progress.advance(1, o.ok ? fmt::format("{} {:.2f}", o.id, o.score.score) : o.id + " FAILED");
    }
  };
  std::vector<std::thread> threads;
  const int n_threads = std::min<int>(opt.jobs, static_cast<int>(entries.size()));
  for (int k = 0; k < n_threads; ++k) threads.emplace_back(worker);
  for (auto& t : threads) t.join();
  progress.finish();

  std::vector<metrics::ScenarioScore> scores;
  json per = json::array();
  json failed = json::array();
  double sim_s = 0.0;
  double cpu_s = 0.0;
  double metrics_s = 0.0;
  double planner_s = 0.0;
  for (const Outcome& o : outcomes) {
    if (!o.ok) {
      failed.push_back({{"id", o.id}, {"tags", o.tags}, {"reason", o.error}});
      continue;
    }
    metrics::ScenarioScore s = o.score;
    s.tags = o.tags;
    scores.push_back(s);
    json m = json::object();
    for (const auto& r : s.metrics) m[r.name] = r.score ? json(*r.score) : json(nullptr);
    json row = {{"id", o.id},
                {"tags", o.tags},
                {"score", s.score},
                {"metrics", m},
                {"fallback_plans", o.fallback_plans},
                {"failed_plans", o.failed_plans}};
    if (opt.record_plans) {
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
    per.push_back(row);
    sim_s += o.simulated_s;
    cpu_s += o.cpu_s;
    metrics_s += o.metrics_cpu_s;
    planner_s += o.planner_s;
  }
  const metrics::Aggregate agg = metrics::aggregate(scores);
  json summary;
  summary["planner"] = opt.planner;
  if (!opt.planner_options.guide.empty()) {
    summary["guidance"] = {{"guide", opt.planner_options.guide},
                           {"scale", opt.planner_options.guide_scale},
                           {"mode", opt.planner_options.guide_mode}};
  }
  if (!opt.planner_options.use_speed_limits) summary["use_speed_limits"] = false;
  if (opt.planner.rfind("diffusion", 0) == 0) {
    summary["sampler"] = {{"temperature", opt.planner_options.temperature},
                          {"solver_steps", opt.planner_options.solver_steps}};
  }
  summary["mode"] = opt.mode == "reactive" ? "reactive" : "non-reactive";
  summary["store"] = opt.store;
  summary["num_scenarios"] = scores.size();
  summary["num_failed"] = failed.size();
  summary["score"] = agg.cls();
  json means = json::object();
  for (const auto& [k, v] : agg.metric_means) means[k] = v;
  summary["metrics"] = means;
  json by_type = json::object();
  for (const auto& [k, v] : agg.by_type)
    by_type[k] = {{"score", 100.0 * v}, {"count", agg.type_counts.at(k)}};
  summary["by_type"] = by_type;
  summary["per_scenario"] = per;
  summary["failed"] = failed;
  summary["timing"] = {{"simulated_s", sim_s},
                       {"cpu_s", cpu_s},
                       {"simulated_s_per_cpu_s", cpu_s > 0 ? sim_s / cpu_s : 0.0},
                       {"metrics_share", cpu_s > 0 ? metrics_s / cpu_s : 0.0},
                       {"planner_wall_s", planner_s}};
  write_file_atomic(out / "summary.json", summary.dump(2));
  if (!opt.quiet) {
    std::cout << fmt::format("{} ({}): CLS {:.2f} over {} scenarios", opt.planner,
                             summary["mode"].get<std::string>(), agg.cls(), scores.size());
    if (!failed.empty()) std::cout << fmt::format(", {} failed", failed.size());
    std::cout << fmt::format("\n  {:.0f} simulated s per CPU s ({:.0f}% in metrics); summary: {}\n",
                             cpu_s > 0 ? sim_s / cpu_s : 0.0,
                             cpu_s > 0 ? 100.0 * metrics_s / cpu_s : 0.0,
                             (out / "summary.json").string());
    for (const auto& f : failed)
      std::cout << "  failed: " << f["id"].get<std::string>() << ": "
                << f["reason"].get<std::string>() << '\n';
  }
  return failed.empty() || !scores.empty() ? kOk : kFailure;
}

}  // namespace

namespace {

void register_simulate(CLI::App& app, Action& action) {
  auto opt = std::make_shared<SimulateOptions>();
  auto* cmd = app.add_subcommand("simulate", "Closed-loop simulation with nuPlan's metrics (CLS)");
  cmd->add_option("--store", opt->store, "Scenario store")->required();
  cmd->add_option("--split", opt->split, "Only scenarios of this split");
  cmd->add_option("--tag", opt->tag, "Only scenarios with this tag");
  cmd->add_option("--scenarios", opt->scenarios, "Comma-separated scenario ids");
  cmd->add_option("--limit", opt->limit, "At most this many scenarios");
  cmd->add_option("--planner", opt->planner, "Planner")
      ->required()
      ->check(CLI::IsMember(planners::planner_names()));
  cmd->add_option("--checkpoint", opt->planner_options.checkpoint,
                  "Learned planners: the checkpoint");
  cmd->add_option("--device", opt->planner_options.device, "cpu or cuda")->default_val("cpu");
  cmd->add_option("--threads", opt->planner_options.threads,
                  "Learned planners: intra-op threads per simulation")
      ->default_val(1);
  cmd->add_option("--samples", opt->planner_options.samples,
                  "Learned planners: samples per plan (diffusion: 1, the first is driven; "
                  "diffusion-refine: 8, the best by PDM's scorer is driven)")
      ->check(CLI::NonNegativeNumber)
      ->default_val(0);
  cmd->add_option("--seed", opt->planner_options.seed, "Learned planners: noise seed")
      ->default_val(0);
  cmd->add_option("--temperature", opt->planner_options.temperature,
                  "Diffusion planner: x_T = temperature * noise (official 0.5)")
      ->check(CLI::Range(0.0, 10.0))
      ->default_val(0.5);
  cmd->add_option("--solver-steps", opt->planner_options.solver_steps,
                  "Diffusion planner: DPM-Solver++ steps (official 10)")
      ->check(CLI::Range(1, 100))
      ->default_val(10);
  cmd->add_option("--guide", opt->planner_options.guide,
                  "Diffusion planner: a guidance energy NAME[:WEIGHT][,KEY=VALUE...], repeatable "
                  "(collision, collision-official, speed, comfort, drivable; docs/guidance.md)")
      ->expected(1)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);  // repeatable
  cmd->add_option("--guide-scale", opt->planner_options.guide_scale,
                  "Diffusion planner: guidance scale (multiplies every weight)")
      ->default_val(1.0);
  cmd->add_option("--guide-mode", opt->planner_options.guide_mode,
                  "Diffusion planner: guidance gradient through the network or straight through x0")
      ->check(CLI::IsMember({"network", "x0"}))
      ->default_val("network");
  cmd->add_flag(
      "--no-speed-limits", [opt](std::int64_t) { opt->planner_options.use_speed_limits = false; },
      "Diffusion planner: mask the lane speed limits from the model");
  cmd->add_option("--mode", opt->mode, "Observation model")
      ->check(CLI::IsMember({"non-reactive", "reactive"}))
      ->default_val("non-reactive");
  cmd->add_option("--jobs,-j", opt->jobs, "Scenarios simulated in parallel")->default_val(1);
  cmd->add_option("--out", opt->out, "Output directory (summary.json, scenarios/<id>.json)")
      ->required();
  cmd->add_flag("--record-plans", opt->record_plans,
                "Keep every plan in scenarios/<id>.json and report open-loop errors");
  cmd->add_option("--max-duration", opt->max_duration_s,
                  "Simulate at most this many seconds per scenario");
  cmd->add_flag("-q,--quiet", opt->quiet, "No progress or summary");
  cmd->callback([opt, &action] { action = [opt] { return run_simulate(*opt); }; });
}

const CommandRegistrar kRegisterSimulate(40, register_simulate);

}  // namespace

}  // namespace dplan::cli

// dplan demo: the one-command tour. With the shipped model and the embedded world (built on the
// fly with the tiny preset when DIR has no store), closed-loop runs of the Diffusion Planner, IDM
// and PDM-Closed on benchmark scenarios, the score table, scene renders with the plan, sampled
// plans and predictions, animations, and the HTML report.
//
// dplan demo multimodal: K samples at an intersection without the route (distinct manoeuvres)
// and with it (they follow it), as two pictures.
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "commands.hpp"
#include "dplan/core/error.hpp"
#include "dplan/features/feature_builder.hpp"
#include "dplan/features/feature_input.hpp"
#include "dplan/planners/diffusion_planner.hpp"
#include "dplan/runner/runner.hpp"
#include "dplan/scenario/store.hpp"
#include "dplan/viz/renderer.hpp"
#include "dplan/viz/report.hpp"
#include "dplan/viz/scene.hpp"
#include "dplan/world/world_builder.hpp"

namespace dplan::cli {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct DemoOptions {
  std::string out = "dplan-demo";
  std::string checkpoint;
  std::string store;
  int scenarios = 6;
  int jobs = 2;
  std::int64_t samples = 8;
  bool multimodal = false;
};

// DIR/world.db, built with the tiny preset's benchmark split when missing.
fs::path ensure_store(const DemoOptions& o) {
  if (!o.store.empty()) {
    if (!fs::exists(o.store)) throw DataError(o.store, "", "no such scenario store");
    return o.store;
  }
  const fs::path store = fs::path(o.out) / "world.db";
  if (fs::exists(store)) {
    std::cerr << fmt::format("demo: using the world in {}\n", store.string());
    return store;
  }
  std::cerr << "demo: building the embedded world (tiny preset, SUMO) ...\n";
  auto s = scenario::ScenarioStore::open(store, scenario::ScenarioStore::Mode::kReadWrite);
  world::BuildOptions b;
  b.jobs = std::max(1, o.jobs);
  b.splits = {"bench14"};
  b.sumo_home = env_or("SUMO_HOME");
  world::build_world(world::world_preset("tiny"), b, s);
  return store;
}

// A handful of benchmark scenarios of different types.
std::vector<scenario::StoreEntry> pick_scenarios(const fs::path& store, int n) {
  const auto s = scenario::ScenarioStore::open(store);
  scenario::StoreFilter f;
  f.split = "bench14";
  auto all = s.list(f);
  if (all.empty()) all = s.list();
  std::vector<scenario::StoreEntry> picked;
  std::vector<std::string> seen_tags;
  for (const auto& e : all) {  // one per type first
    const std::string tag = e.tags.empty() ? "" : e.tags.front();
    if (std::find(seen_tags.begin(), seen_tags.end(), tag) != seen_tags.end()) continue;
    seen_tags.push_back(tag);
    picked.push_back(e);
    if (static_cast<int>(picked.size()) >= n) return picked;
  }
  for (const auto& e : all) {
    if (static_cast<int>(picked.size()) >= n) break;
    if (std::none_of(picked.begin(), picked.end(), [&](const auto& p) { return p.id == e.id; }))
      picked.push_back(e);
  }
  return picked;
}

viz::Path path_of(const std::vector<geometry::Pose2>& poses) {
  viz::Path p;
  for (const auto& q : poses) p.push_back({q.x, q.y});
  return p;
}

// The logged scene at the scenario's current step with the Diffusion Planner's plan, K samples
// and the neighbours' predictions.
void render_plan(const scenario::Scenario& sc, planners::DiffusionPlanner& planner,
                 const fs::path& file, const std::string& subtitle) {
  const features::FeatureConfig& fc = planner.config().features;
  const auto step = static_cast<std::size_t>(sc.current_step);
  const auto sample = features::build_features(features::from_scenario(sc, step, false, fc), fc);
  const planners::DiffusionPlan plan = planner.plan_sample(sample, sc.timestamps_us[step]);
  viz::Scene scene = viz::scene_at_step(sc, step);
  scene.title = sc.id;
  scene.subtitle = subtitle;
  if (plan.status == sim::PlanStatus::kOk) {
    scene.overlay.plan = path_of(plan.ego);
    for (std::size_t k = 1; k < plan.samples.size(); ++k)
      scene.overlay.candidates.push_back(path_of(plan.samples[k]));
    for (const auto& p : plan.predictions) scene.overlay.predictions.push_back(path_of(p.poses));
  } else {
    scene.subtitle += " (plan: " + plan.message + ")";
  }
  viz::render_file(scene, viz::RenderOptions{}, file);
}

int run_demo(const DemoOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  const fs::path out(o.out);
  fs::create_directories(out);
  planners::DiffusionPlannerConfig pc;
  pc.checkpoint = o.checkpoint;
  pc.samples = o.samples;
  planners::DiffusionPlanner planner(pc);  // fails early and clearly without a model
  const std::string checkpoint = planner.config().checkpoint;
  const fs::path store = ensure_store(o);
  const auto picked = pick_scenarios(store, o.scenarios);
  if (picked.empty()) throw DataError(store.string(), "", "the store holds no scenarios");
  std::string ids;
  for (const auto& e : picked) ids += (ids.empty() ? "" : ",") + e.id;

  // Closed loop per planner, through the library runner `dplan simulate` uses.
  std::vector<fs::path> runs;
  for (const std::string planner_name : {"diffusion", "pdm-closed", "idm"}) {
    const fs::path run = out / "runs" / planner_name;
    fs::remove_all(run);
    runner::RunSpec spec;
    spec.store = store.string();
    spec.entries = picked;
    spec.planner = planner_name;
    if (planner_name == "diffusion") spec.planner_options.checkpoint = checkpoint;
    spec.sim.record_plans = true;
    spec.jobs = std::max(1, o.jobs);
    spec.out = run;
    std::cerr << fmt::format("demo: closed loop, {} on {} scenarios ...\n", planner_name,
                             picked.size());
    (void)runner::run(spec);
    runs.push_back(run);
  }

  // Scene renders with the plan, the samples and the predictions.
  fs::create_directories(out / "scenes");
  {
    const auto s = scenario::ScenarioStore::open(store);
    for (std::size_t i = 0; i < std::min<std::size_t>(3, picked.size()); ++i) {
      const scenario::Scenario sc = s.load(picked[i].id);
      render_plan(sc, planner, out / "scenes" / (picked[i].id + ".png"),
                  fmt::format("Diffusion Planner, {} samples", o.samples));
    }
  }

  viz::ReportOptions ro;
  ro.runs = runs;
  ro.out = out / "report";
  ro.store = store;
  ro.render_missing_gifs = true;
  ro.title = "dplan demo: Diffusion Planner vs PDM-Closed vs IDM";
  const viz::ReportResult report = viz::write_report(ro);

  std::cout << fmt::format("\n{:<12} {:>8} {:>10}\n", "planner", "CLS", "scenarios");
  for (const auto& run : runs) {
    std::ifstream in(run / "summary.json");
    const json j = json::parse(in);
    std::cout << fmt::format("{:<12} {:>8.2f} {:>10}\n",
                             j.value("planner", run.filename().string()), j.value("score", 0.0),
                             j.value("num_scenarios", 0));
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::cout << fmt::format("\nnon-reactive closed loop on {} benchmark scenarios of {}; model {}\n",
                           picked.size(), store.string(), checkpoint);
  std::cout << fmt::format(
      "scenes:  {}\nreport:  {}  ({} scenarios, {} animations)\ndone in {:.0f} s\n",
      (out / "scenes").string(), report.index.string(), report.scenarios, report.animations, secs);
  return kOk;
}

// K samples without and with the route at a turn.
int run_multimodal(const DemoOptions& o) {
  const fs::path out(o.out);
  fs::create_directories(out);
  const fs::path store = ensure_store(o);
  const auto s = scenario::ScenarioStore::open(store);
  std::vector<scenario::StoreEntry> candidates;
  for (const char* tag : {"starting_left_turn", "starting_right_turn",
                          "starting_straight_traffic_light_intersection_traversal"}) {
    scenario::StoreFilter f;
    f.tag = tag;
    for (const auto& e : s.list(f)) candidates.push_back(e);
  }
  if (candidates.empty())
    throw DataError(store.string(), "tags", "no scenario at an intersection (starting_*_turn)");
  const scenario::Scenario sc = s.load(candidates.front().id);
  for (const bool route : {false, true}) {
    planners::DiffusionPlannerConfig pc;
    pc.checkpoint = o.checkpoint;
    pc.samples = o.samples;
    pc.use_route = route;
    planners::DiffusionPlanner planner(pc);
    const fs::path file = out / (route ? "multimodal_route.png" : "multimodal_no_route.png");
    render_plan(sc, planner, file,
                fmt::format("{} samples, temperature {}, {}", o.samples, pc.temperature,
                            route ? "with the route" : "route hidden"));
    std::cout << file.string() << "\n";
  }
  return kOk;
}

void register_demo(CLI::App& app, Action& action) {
  auto opt = std::make_shared<DemoOptions>();
  auto* cmd =
      app.add_subcommand("demo", "The one-command tour: closed loop, renders, videos, HTML report");
  auto common = [&](CLI::App* c) {
    c->add_option("--out", opt->out, "Output directory")->capture_default_str();
    c->add_option("--checkpoint", opt->checkpoint,
                  "Model (default: $DPLAN_MODEL, else the shipped one)")
        ->envname("DPLAN_MODEL");
    c->add_option("--store", opt->store,
                  "Scenario store (default: OUT/world.db, built if missing)");
    c->add_option("--samples", opt->samples, "Sampled plans drawn per scene")
        ->capture_default_str();
    c->add_option("--jobs,-j", opt->jobs, "Parallel simulations")->capture_default_str();
  };
  common(cmd);
  cmd->add_option("--scenarios", opt->scenarios, "Benchmark scenarios per planner")
      ->capture_default_str();
  auto* mm =
      cmd->add_subcommand("multimodal", "K samples at an intersection without and with the route");
  common(mm);
  cmd->callback([opt, cmd, &action] {
    if (cmd->got_subcommand("multimodal")) return;
    action = [opt] { return run_demo(*opt); };
  });
  mm->callback([opt, &action] { action = [opt] { return run_multimodal(*opt); }; });
}

const CommandRegistrar kRegisterDemo(5, register_demo);

}  // namespace

}  // namespace dplan::cli

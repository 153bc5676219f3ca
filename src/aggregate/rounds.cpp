#include "dplan/aggregate/rounds.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <ctime>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "aggregate/detail/mix.hpp"
#include "dplan/aggregate/teacher.hpp"
#include "dplan/core/atomic_file.hpp"
#include "dplan/core/error.hpp"
#include "dplan/core/hash.hpp"
#include "dplan/core/progress.hpp"
#include "dplan/io/npz.hpp"
#include "dplan/planners/registry.hpp"
#include "dplan/runner/runner.hpp"
#include "dplan/train/config.hpp"
#include "dplan/train/data.hpp"
#include "dplan/train/trainer.hpp"

namespace dplan::aggregate {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

using detail::mix64;
using detail::uniform;

double process_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}
double since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

using runner::read_json;

// The held-out benchmarks judge models; they never choose or train one.
void refuse_held_out(const char* field, const std::string& split) {
  if (split == "bench14" || split == "test")
    throw ConfigError(
        "aggregate", field,
        "'" + split + "' is a held-out benchmark; models are chosen on the val split");
}

// Copies `from` to `to` through a temporary file and a rename: `to` is whole or absent.
void copy_atomic(const fs::path& from, const fs::path& to) {
  fs::path tmp = to;
  tmp += ".tmp";
  fs::copy_file(from, tmp, fs::copy_options::overwrite_existing);
  fs::rename(tmp, to);
}

fs::path round_dir(const fs::path& run, int r) { return run / fmt::format("round_{}", r); }

struct RolloutJob {
  std::string key;  // file name of the rollout
  std::string scenario_id;
  sim::ObservationMode mode;
  std::optional<sim::StartPerturbation> perturbation;
};

// The rollouts of round r: scenarios_per_round training scenarios drawn by (seed, r), each in
// every mode; perturbed starts by a coin per rollout.
std::vector<RolloutJob> plan_rollouts(const AggregateConfig& cfg, int r) {
  const auto store = scenario::ScenarioStore::open(cfg.store);
  scenario::StoreFilter f;
  f.split = cfg.train_split;
  std::vector<scenario::StoreEntry> all = store.list(f);
  if (all.empty())
    throw DataError(cfg.store, "train_split", "no scenario in split '" + cfg.train_split + "'");
  for (std::size_t i = all.size(); i > 1; --i) {  // Fisher-Yates by (seed, round)
    const auto j = static_cast<std::size_t>(uniform(cfg.seed, static_cast<std::uint64_t>(r), i) *
                                            static_cast<double>(i));
    std::swap(all[i - 1], all[std::min(j, i - 1)]);
  }
  all.resize(std::min(all.size(), cfg.scenarios_per_round));
  std::vector<RolloutJob> jobs;
  for (const auto& e : all) {
    for (const std::string& m : cfg.modes) {
      RolloutJob j;
      j.scenario_id = e.id;
      j.mode = sim::parse_observation_mode(m);
      j.key = safe_file_name(e.id) + "__" + to_string(j.mode);
      const std::uint64_t h = fnv1a(j.key) ^ static_cast<std::uint64_t>(r) * 0x51ED27ULL;
      if (uniform(cfg.seed, h, 1) < cfg.perturbed_share) {
        auto sym = [&](std::uint64_t k, double a) {
          return a * (2.0 * uniform(cfg.seed, h, k) - 1.0);
        };
        j.perturbation =
            sim::StartPerturbation{sym(2, cfg.perturb_lateral_m), sym(3, cfg.perturb_heading_rad),
                                   sym(4, cfg.perturb_speed_mps)};
      }
      jobs.push_back(std::move(j));
    }
  }
  return jobs;
}

// One rollout: samples to data/<key>/<iteration>.npz, then rollouts/<key>.json (the marker of
// a finished rollout; written last and atomically).
void run_rollout(const AggregateConfig& cfg, const fs::path& dir, const RolloutJob& job,
                 double beta, const std::string& learner_model, const scenario::Scenario& sc) {
  json j = {{"key", job.key},
            {"scenario", job.scenario_id},
            {"mode", to_string(job.mode)},
            {"beta", beta}};
  if (job.perturbation) {
    j["perturbation"] = {{"lateral_m", job.perturbation->lateral_m},
                         {"heading_rad", job.perturbation->heading_rad},
                         {"speed_mps", job.perturbation->speed_mps}};
  }
  try {
    std::unique_ptr<sim::Planner> learner;
    if (beta < 1.0) {
      planners::PlannerOptions po;
      po.checkpoint = learner_model;
      po.seed = cfg.seed;
      learner = planners::make_planner(cfg.learner, po);
    }
    MixingPlanner mix(std::move(learner), planners::make_planner("pdm-closed", {}), beta,
                      mix64(cfg.seed ^ fnv1a(job.key)));
    RolloutSpec spec;
    spec.sim.mode = job.mode;
    spec.sim.start_perturbation = job.perturbation;
    if (cfg.max_duration_s > 0.0) spec.sim.max_duration_s = cfg.max_duration_s;
    spec.record_every = cfg.record_every;
    spec.failure_window_s = cfg.failure_window_s;
    spec.failure_weight = cfg.failure_weight;
    const RolloutResult r = rollout(sc, mix, spec);
    const fs::path data = dir / "data" / job.key;
    fs::create_directories(data);
    json samples = json::array();
    for (const LabelledSample& s : r.samples) {
      const std::string name = fmt::format("{:05d}.npz", s.iteration);
      io::write_npz(features::to_npz(s.sample), data / name);
      samples.push_back({{"file", "data/" + job.key + "/" + name},
                         {"iteration", s.iteration},
                         {"weight", s.weight},
                         {"teacher_drove", s.teacher_drove}});
    }
    j["samples"] = samples;
    j["score"] = r.score.score;
    j["onsets"] = runner::to_json(r.score.onsets);
    j["teacher_steps"] = r.teacher_steps;
    j["learner_steps"] = r.learner_steps;
    j["skipped_states"] = r.skipped_states;
  } catch (const DataError& e) {
    // A scenario the simulation cannot run (too short, a broken start) is recorded and skipped.
    j["error"] = e.what();
    j["samples"] = json::array();
  }
  write_file_atomic(dir / "rollouts" / (job.key + ".json"), j.dump(1));
}

void write_round_mix(const AggregateConfig& cfg, const fs::path& run, int r) {
  const fs::path dir = round_dir(run, r);
  json index = json::array();
  json mix = json::object();
  std::size_t logged = 0;
  if (!cfg.logged.empty()) {
    for (const fs::path& f : train::npz_sample_files(fs::absolute(cfg.logged).string()))
      index.push_back(f.string());
    logged = index.size();
  }
  mix["logged"] = logged;
  json rounds = json::array();
  std::size_t total = logged, weighted = logged;
  for (int k = 1; k <= r; ++k) {
    const fs::path rd = round_dir(run, k);
    std::size_t n = 0, w = 0, by_teacher = 0, failing = 0;
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(rd / "rollouts")) files.push_back(e.path());
    std::sort(files.begin(), files.end());
    for (const fs::path& f : files) {
      const json j = read_json(f);
      for (const json& s : j["samples"]) {
        const int weight = s["weight"].get<int>();
        const std::string rel =
            (fs::path("..") / rd.filename() / s["file"].get<std::string>()).string();
        for (int c = 0; c < weight; ++c) index.push_back(rel);
        ++n;
        w += static_cast<std::size_t>(weight);
        by_teacher += s["teacher_drove"].get<bool>() ? 1 : 0;
        failing += weight > 1 ? 1 : 0;
      }
    }
    rounds.push_back({{"round", k},
                      {"samples", n},
                      {"weighted", w},
                      {"states_teacher_drove", by_teacher},
                      {"states_before_failure", failing}});
    total += n;
    weighted += w;
  }
  mix["rounds"] = rounds;
  mix["total_samples"] = total;
  mix["total_weighted"] = weighted;
  write_file_atomic(dir / "index.json", index.dump());
  write_file_atomic(dir / "mix.json", mix.dump(2));
}

json val_run(const AggregateConfig& cfg, const fs::path& model, const fs::path& out,
             const std::vector<scenario::StoreEntry>& val, bool quiet) {
  json scores = json::object();
  double sum = 0.0;
  for (const std::string& m : cfg.modes) {
    const fs::path d = out / m;
    json summary;
    if (fs::exists(d / "summary.json")) {
      summary = read_json(d / "summary.json");
    } else {
      runner::RunSpec spec;
      spec.store = cfg.store;
      spec.entries = val;
      spec.planner = "diffusion";
      spec.planner_options.checkpoint = model.string();
      spec.sim.mode = sim::parse_observation_mode(m);
      spec.jobs = cfg.jobs;
      spec.out = d;
      spec.quiet = quiet;
      summary = runner::run(spec).summary;
    }
    scores[m] = summary["score"];
    sum += summary["score"].get<double>();
  }
  scores["mean"] = sum / static_cast<double>(cfg.modes.size());
  return scores;
}

}  // namespace

void AggregateConfig::validate() const {
  auto bad = [](const char* field, const std::string& why) {
    throw ConfigError("aggregate", field, why);
  };
  if (store.empty()) bad("store", "is required");
  if (init_model.empty()) bad("init_model", "is required");
  refuse_held_out("val_split", val_split);
  refuse_held_out("train_split", train_split);
  if (!output_normalization.empty() && output_normalization != "official" &&
      output_normalization != "per-step")
    bad("output_normalization", "'" + output_normalization + "' is not official or per-step");
  if (learner != "diffusion" && learner != "log-replay")
    bad("learner", "'" + learner + "' is not diffusion or log-replay");
  if (rounds < 1) bad("rounds", "must be >= 1");
  if (betas.empty()) bad("betas", "needs at least one value");
  for (double b : betas)
    if (!(b >= 0.0 && b <= 1.0)) bad("betas", fmt::format("{} is not in [0, 1]", b));
  if (scenarios_per_round < 1) bad("scenarios_per_round", "must be >= 1");
  if (modes.empty()) bad("modes", "needs at least one mode");
  for (const auto& m : modes) (void)sim::parse_observation_mode(m);
  if (!(perturbed_share >= 0.0 && perturbed_share <= 1.0))
    bad("perturbed_share", "must be in [0, 1]");
  if (record_every < 1) bad("record_every", "must be >= 1");
  if (failure_weight < 1) bad("failure_weight", "must be >= 1");
  if (steps_per_round < 0) bad("steps_per_round", "must be >= 0");
  if (val_per_type < 1) bad("val_per_type", "must be >= 1");
  if (jobs < 1) bad("jobs", "must be >= 1");
}

std::string AggregateConfig::to_json() const {
  json j = {{"store", store},
            {"train_split", train_split},
            {"val_split", val_split},
            {"logged", logged},
            {"init_model", init_model},
            {"train_config", train_config},
            {"val_data", val_data},
            {"output_normalization", output_normalization},
            {"learner", learner},
            {"rounds", rounds},
            {"betas", betas},
            {"scenarios_per_round", scenarios_per_round},
            {"modes", modes},
            {"perturbed_share", perturbed_share},
            {"perturb_lateral_m", perturb_lateral_m},
            {"perturb_heading_rad", perturb_heading_rad},
            {"perturb_speed_mps", perturb_speed_mps},
            {"record_every", record_every},
            {"failure_window_s", failure_window_s},
            {"failure_weight", failure_weight},
            {"max_duration_s", max_duration_s},
            {"steps_per_round", steps_per_round},
            {"val_per_type", val_per_type},
            {"jobs", jobs},
            {"seed", seed}};
  return j.dump(2);
}

AggregateConfig AggregateConfig::from_json(const std::string& text, const std::string& origin) {
  json j;
  try {
    j = json::parse(text);
  } catch (const std::exception& e) {
    throw ConfigError(origin, "", std::string("malformed JSON: ") + e.what());
  }
  AggregateConfig c;
  const json known = json::parse(c.to_json());
  for (const auto& [k, v] : j.items()) {
    if (!known.contains(k)) throw ConfigError(origin, k, "unknown key");
  }
  auto get = [&](const char* k, auto& field) {
    if (!j.contains(k)) return;
    try {
      j.at(k).get_to(field);
    } catch (const std::exception& e) {
      throw ConfigError(origin, k, std::string("wrong type: ") + e.what());
    }
  };
  get("store", c.store);
  get("train_split", c.train_split);
  get("val_split", c.val_split);
  get("logged", c.logged);
  get("init_model", c.init_model);
  get("train_config", c.train_config);
  get("val_data", c.val_data);
  get("output_normalization", c.output_normalization);
  get("learner", c.learner);
  get("rounds", c.rounds);
  get("betas", c.betas);
  get("scenarios_per_round", c.scenarios_per_round);
  get("modes", c.modes);
  get("perturbed_share", c.perturbed_share);
  get("perturb_lateral_m", c.perturb_lateral_m);
  get("perturb_heading_rad", c.perturb_heading_rad);
  get("perturb_speed_mps", c.perturb_speed_mps);
  get("record_every", c.record_every);
  get("failure_window_s", c.failure_window_s);
  get("failure_weight", c.failure_weight);
  get("max_duration_s", c.max_duration_s);
  get("steps_per_round", c.steps_per_round);
  get("val_per_type", c.val_per_type);
  get("jobs", c.jobs);
  get("seed", c.seed);
  return c;
}

std::vector<scenario::StoreEntry> val_selection(const std::string& store_path,
                                                const std::string& split, std::size_t per_type) {
  refuse_held_out("val_split", split);
  const auto store = scenario::ScenarioStore::open(store_path);
  scenario::StoreFilter f;
  f.split = split;
  std::vector<scenario::StoreEntry> all = store.list(f);
  if (all.empty()) throw DataError(store_path, "val_split", "no scenario in split '" + split + "'");
  // In the order of a hash of the id, not the store's (sorted by id: the first of each type
  // would come from one network).
  std::stable_sort(all.begin(), all.end(),
                   [](const auto& a, const auto& b) { return fnv1a(a.id) < fnv1a(b.id); });
  std::map<std::string, std::size_t> taken;  // store ids are unique: each entry comes once
  std::vector<scenario::StoreEntry> out;
  for (const auto& e : all) {
    bool want = false;
    for (const auto& t : e.tags) want = want || taken[t] < per_type;
    if (!want) continue;
    for (const auto& t : e.tags) ++taken[t];
    out.push_back(e);
  }
  return out;
}

namespace {

// A run directory's saved config must match this one, but for the rounds and jobs (a resume may
// run more rounds, on more cores); then the config is (re)written.
void check_and_save_config(const AggregateConfig& cfg, const fs::path& run, bool resume) {
  const fs::path cfg_path = run / "aggregate.json";
  if (fs::exists(cfg_path)) {
    if (!resume)
      throw ConfigError(run.string(), "", "the directory holds an aggregation run (use --resume)");
    std::ifstream in(cfg_path);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    json saved = json::parse(AggregateConfig::from_json(text, cfg_path.string()).to_json());
    json now = json::parse(cfg.to_json());
    for (const char* k : {"rounds", "jobs"}) {
      saved.erase(k);
      now.erase(k);
    }
    if (saved != now)
      throw ConfigError(cfg_path.string(), "", "--resume with a different config than the run's");
  }
  fs::create_directories(run);
  write_file_atomic(cfg_path, cfg.to_json() + "\n");
}

// Runs the round's rollouts not yet on disk on cfg.jobs threads (the first error stops them).
void run_rollout_jobs(const AggregateConfig& cfg, const fs::path& dir, int r, double beta,
                      const std::string& learner, const RoundHooks& hooks,
                      const std::vector<RolloutJob>& jobs) {
  std::vector<const RolloutJob*> todo;
  for (const auto& j : jobs)
    if (!fs::exists(dir / "rollouts" / (j.key + ".json"))) todo.push_back(&j);
  ProgressLine progress(fmt::format("round {} rollouts (beta {:g})", r, beta), jobs.size());
  progress.set_quiet(hooks.quiet);
  progress.skip(jobs.size() - todo.size());
  std::atomic<std::size_t> next{0};
  std::atomic<std::size_t> done{jobs.size() - todo.size()};
  std::mutex mu;
  std::exception_ptr error;
  bool stopped = false;
  auto worker = [&]() {
    const auto store = scenario::ScenarioStore::open(cfg.store);
    for (;;) {
      {
        std::lock_guard<std::mutex> lock(mu);
        if (error || stopped) return;
      }
      const std::size_t i = next++;
      if (i >= todo.size()) return;
      try {
        const scenario::Scenario sc = store.load(todo[i]->scenario_id);
        run_rollout(cfg, dir, *todo[i], beta, learner, sc);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mu);
        if (!error) error = std::current_exception();
        return;
      }
      std::lock_guard<std::mutex> lock(mu);
      const std::size_t d = ++done;
      progress.advance(1, todo[i]->key);
      if (hooks.on_rollout && !hooks.on_rollout(r, d)) stopped = true;
    }
  };
  std::vector<std::thread> threads;
  for (int k = 0;
       k < std::min<int>(cfg.jobs, static_cast<int>(std::max<std::size_t>(1, todo.size()))); ++k)
    threads.emplace_back(worker);
  for (auto& t : threads) t.join();
  progress.finish();
  if (error) std::rethrow_exception(error);
  if (stopped) throw Error("stopped by hook");
}

// Step 1 of a round: the rollouts, labelled by the teacher (resumable per rollout), and their
// totals in round.json.
void rollouts_step(const AggregateConfig& cfg, const fs::path& dir, int r, double beta,
                   const std::string& learner, const RoundHooks& hooks, json& round) {
  if (round.contains("rollout_wall_s")) return;
  const auto t0 = std::chrono::steady_clock::now();
  const double c0 = process_cpu_seconds();
  const std::vector<RolloutJob> jobs = plan_rollouts(cfg, r);
  run_rollout_jobs(cfg, dir, r, beta, learner, hooks, jobs);
  round["rollout_wall_s"] = since(t0);
  round["rollout_cpu_s"] = process_cpu_seconds() - c0;
  double score = 0.0;
  std::size_t n = 0, teacher = 0, learner_steps = 0, failed = 0;
  for (const auto& j : jobs) {
    const json rj = read_json(dir / "rollouts" / (j.key + ".json"));
    if (rj.contains("error")) {
      ++failed;
      continue;
    }
    score += rj["score"].get<double>();
    teacher += rj["teacher_steps"].get<std::size_t>();
    learner_steps += rj["learner_steps"].get<std::size_t>();
    ++n;
  }
  round["rollouts"] = n;
  round["rollouts_skipped"] = failed;
  round["rollout_mean_score"] = n > 0 ? 100.0 * score / static_cast<double>(n) : 0.0;
  round["teacher_share_driven"] =
      teacher + learner_steps > 0
          ? static_cast<double>(teacher) / static_cast<double>(teacher + learner_steps)
          : 0.0;
  write_file_atomic(dir / "round.json", round.dump(2));
}

// Step 2: train on from the learner's weights over the round's mix (resumable: the trainer's own
// --resume); leaves dir/model.dpt.
void train_step(const AggregateConfig& cfg, const train::TrainConfig& base, const fs::path& dir,
                int r, const std::string& learner, const json& mix, const RoundHooks& hooks,
                json& round) {
  if (fs::exists(dir / "model.dpt")) return;
  const auto t0 = std::chrono::steady_clock::now();
  const double c0 = process_cpu_seconds();
  train::TrainConfig tc = base;
  tc.data = dir.string();
  tc.init_weights = learner;
  if (!cfg.output_normalization.empty()) tc.output_normalization = cfg.output_normalization;
  tc.val_data = cfg.val_data;
  if (cfg.val_data.empty()) tc.max_val_samples = 0;
  tc.warmup_epochs = 0;
  tc.seed = base.seed + static_cast<std::uint64_t>(r);
  tc.max_steps = cfg.steps_per_round;
  const std::size_t n = mix["total_weighted"].get<std::size_t>();
  const std::size_t per_epoch =
      std::max<std::size_t>(1, n / static_cast<std::size_t>(tc.batch_size));
  tc.epochs = static_cast<int>(static_cast<std::size_t>(cfg.steps_per_round) / per_epoch + 1);
  train::TrainHooks th;
  th.quiet = hooks.quiet;
  const bool again = fs::exists(dir / "train" / "checkpoints" / "state.pt");
  const train::TrainResult tr = train::train(tc, dir / "train", again, th);
  copy_atomic(dir / "train" / "model.dpt", dir / "model.dpt");
  round["train_wall_s"] = round.value("train_wall_s", 0.0) + since(t0);
  round["train_cpu_s"] = round.value("train_cpu_s", 0.0) + process_cpu_seconds() - c0;
  round["train_steps"] = tr.steps;
  round["train_last_loss"] = tr.last_loss;
  write_file_atomic(dir / "round.json", round.dump(2));
}

}  // namespace

int run_rounds(const AggregateConfig& cfg, const fs::path& run, bool resume,
               const RoundHooks& hooks) {
  cfg.validate();
  check_and_save_config(cfg, run, resume);
  const std::vector<scenario::StoreEntry> val =
      val_selection(cfg.store, cfg.val_split, cfg.val_per_type);
  auto say = [&](const std::string& s) {
    if (!hooks.quiet) std::cerr << "aggregate: " << s << '\n';
  };

  // Round 0: the initial model on the val mini-benchmark, for reference and as the first best.
  json best = {{"round", 0}, {"model", fs::absolute(cfg.init_model).string()}};
  {
    const auto t0 = std::chrono::steady_clock::now();
    const json v = val_run(cfg, cfg.init_model, run / "round_0" / "val", val, hooks.quiet);
    best["val"] = v;
    say(fmt::format("round 0 (initial model): val CLS {:.2f} ({} scenarios, {:.0f} s)",
                    v["mean"].get<double>(), val.size(), since(t0)));
  }

  const train::TrainConfig base = fs::exists(cfg.train_config)
                                      ? train::TrainConfig::load(cfg.train_config)
                                      : train::TrainConfig::named(cfg.train_config);
  std::string current = fs::absolute(cfg.init_model).string();
  for (int r = 1; r <= cfg.rounds; ++r) {
    const fs::path dir = round_dir(run, r);
    const double beta =
        cfg.betas[std::min<std::size_t>(static_cast<std::size_t>(r - 1), cfg.betas.size() - 1)];
    fs::create_directories(dir / "rollouts");
    json round = fs::exists(dir / "round.json") ? read_json(dir / "round.json") : json::object();
    round["round"] = r;
    round["beta"] = beta;
    round["learner_model"] = current;

    rollouts_step(cfg, dir, r, beta, current, hooks, round);
    write_round_mix(cfg, run, r);
    const json mix = read_json(dir / "mix.json");
    round["mix"] = mix;
    say(fmt::format("round {}: {} new samples, {} in all ({} with weights)", r,
                    mix["rounds"].back()["samples"].get<std::size_t>(),
                    mix["total_samples"].get<std::size_t>(),
                    mix["total_weighted"].get<std::size_t>()));
    train_step(cfg, base, dir, r, current, mix, hooks, round);
    current = fs::absolute(dir / "model.dpt").string();

    // Step 3: the val mini-benchmark (resumable per mode).
    if (!round.contains("val")) {
      const auto t0 = std::chrono::steady_clock::now();
      const double c0 = process_cpu_seconds();
      round["val"] = val_run(cfg, current, dir / "val", val, hooks.quiet);
      round["val_wall_s"] = since(t0);
      round["val_cpu_s"] = process_cpu_seconds() - c0;
      write_file_atomic(dir / "round.json", round.dump(2));
    }
    say(fmt::format("round {}: val CLS {:.2f} (best so far {:.2f}, round {})", r,
                    round["val"]["mean"].get<double>(), best["val"]["mean"].get<double>(),
                    best["round"].get<int>()));
    if (round["val"]["mean"].get<double>() > best["val"]["mean"].get<double>())
      best = {{"round", r}, {"model", current}, {"val", round["val"]}};
  }
  write_file_atomic(run / "best.json", best.dump(2));
  copy_atomic(best["model"].get<std::string>(), run / "best.dpt");
  say(fmt::format("best: round {} (val CLS {:.2f}): {}", best["round"].get<int>(),
                  best["val"]["mean"].get<double>(), (run / "best.dpt").string()));
  return best["round"].get<int>();
}

}  // namespace dplan::aggregate

// dplan bench train: training-step throughput against the GEMM ceiling (dplan/train/bench.hpp).
#include <fmt/format.h>

#include <algorithm>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "dplan/train/bench.hpp"
#include "dplan/train/config.hpp"
#include "training_env.hpp"

namespace dplan::cli {

namespace {

struct BenchTrainOptions {
  std::string config = "cpu";
  train::TrainBenchOptions bench;
  bool json = false;
  int nproc = 1;
};

nlohmann::json rows_json(const std::vector<train::ProfileRow>& rows) {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& row : rows) {
    a.push_back({{"name", row.name}, {"ms", row.ms}, {"calls", row.calls}});
    if (row.gflops > 0) a.back()["gflops"] = row.gflops;
  }
  return a;
}

nlohmann::json profile_json(const train::TrainProfile& p) {
  return {{"profiled_step_ms", p.profiled_step_ms},
          {"phases", rows_json(p.phases)},
          {"scopes", rows_json(p.scopes)},
          {"forward_ops", rows_json(p.forward_ops)},
          {"scope_ops", rows_json(p.scope_ops)},
          {"backward_nodes", rows_json(p.backward_nodes)},
          {"gemms", rows_json(p.gemms)}};
}

// Markdown tables, ready for docs/training.md.
std::string profile_markdown(const train::TrainBenchResult& r) {
  const train::TrainProfile& p = r.profile;
  std::string s;
  auto table = [&](const char* title, const std::vector<train::ProfileRow>& rows, double of) {
    s += fmt::format("\n{}\n\n| | ms per step | share | calls per step |\n|---|---|---|---|\n",
                     title);
    for (const auto& row : rows)
      s += fmt::format("| {} | {:.1f} | {:.0f}% | {:g} |\n", row.name, row.ms, 100.0 * row.ms / of,
                       row.calls);
  };
  table("Phases (median of the timed steps)", p.phases, r.median_step_ms);
  table("Modules (inclusive wall time)", p.scopes, r.median_step_ms);
  table("Backward: autograd functions", p.backward_nodes, r.median_step_ms);
  s += fmt::format(
      "\nOperators, under libtorch's profiler: {:.1f} ms per step there ({:.1f} ms without), "
      "shares of the profiled step.\n",
      p.profiled_step_ms, r.median_step_ms);
  table("Forward: outermost ATen operators", p.forward_ops, p.profiled_step_ms);
  table("Forward: operators per module", p.scope_ops, p.profiled_step_ms);
  s += fmt::format(
      "\nMatrix products by operand shapes (forward and backward; GEMM rate now {:.0f} "
      "GFLOP/s):\n\n| | ms per step | share | calls per step | GFLOP/s |\n|---|---|---|---|---|\n",
      r.gemm_gflops);
  double ms = 0.0, calls = 0.0, flops = 0.0;
  for (const auto& row : p.gemms) {
    ms += row.ms;
    calls += row.calls;
    flops += row.ms * 1e-3 * row.gflops * 1e9;
  }
  const std::size_t shown = std::min<std::size_t>(p.gemms.size(), 25);
  for (std::size_t i = 0; i < shown; ++i) {
    const auto& row = p.gemms[i];
    s += fmt::format("| {} | {:.1f} | {:.0f}% | {:g} | {:.0f} |\n", row.name, row.ms,
                     100.0 * row.ms / r.median_step_ms, row.calls, row.gflops);
  }
  s += fmt::format("| **all {} shapes** ({:.2f} GFLOP) | {:.1f} | {:.0f}% | {:g} | {:.0f} |\n",
                   p.gemms.size(), flops * 1e-9, ms, 100.0 * ms / r.median_step_ms, calls,
                   ms > 0 ? flops / (ms * 1e6) : 0.0);
  return s;
}

int run_bench_train(const BenchTrainOptions& o) {
  apply_training_environment();
  if (o.nproc > 1) return relaunch_as_ranks(o.nproc);
  train::TrainConfig cfg = train::TrainConfig::named(o.config);
  cfg.data = "(synthetic)";  // the benchmark makes its own batches
  const train::TrainBenchResult r = train::bench_train(cfg, o.bench);
  const double ratio = r.samples_per_s / r.ceiling_samples_per_s;
  if (o.json) {
    nlohmann::json j = {{"config", r.config},
                        {"model", r.model},
                        {"parameters", r.parameters},
                        {"batch_size", r.batch_size},
                        {"threads", r.threads},
                        {"ranks", r.ranks},
                        {"allreduce_ms", r.allreduce_ms},
                        {"steps", r.steps},
                        {"median_step_ms", r.median_step_ms},
                        {"p90_step_ms", r.p90_step_ms},
                        {"samples_per_s", r.samples_per_s},
                        {"data_ms", r.data_ms},
                        {"forward_ms", r.forward_ms},
                        {"backward_ms", r.backward_ms},
                        {"optimizer_ms", r.optimizer_ms},
                        {"step_flops", r.step_flops},
                        {"gemm_gflops", r.gemm_gflops},
                        {"floor_ms", r.floor_ms},
                        {"ceiling_samples_per_s", r.ceiling_samples_per_s},
                        {"fraction_of_ceiling", ratio}};
    if (o.bench.profile) j["profile"] = profile_json(r.profile);
    std::cout << j.dump() << "\n";
    return kOk;
  }
  std::cout << fmt::format(
      "train step, config {} (model {}, {} parameters), batch {}, {} rank(s) x {} thread(s), "
      "median of {} steps:\n"
      "  {:.1f} ms per step (p90 {:.1f}): {:.1f} samples/s\n"
      "  data {:.1f} ms, forward {:.1f} ms, backward {:.1f} ms, clip+AdamW+EMA {:.1f} ms\n"
      "  {:.2f} GFLOP per step; GEMM {:.1f} GFLOP/s now: floor {:.1f} ms, ceiling {:.1f} "
      "samples/s; "
      "{:.0f}% of the ceiling\n",
      r.config, r.model, r.parameters, r.batch_size, r.ranks, r.threads, r.steps, r.median_step_ms,
      r.p90_step_ms, r.samples_per_s, r.data_ms, r.forward_ms, r.backward_ms, r.optimizer_ms,
      r.step_flops * 1e-9, r.gemm_gflops, r.floor_ms, r.ceiling_samples_per_s, 100.0 * ratio);
  if (o.bench.profile) std::cout << profile_markdown(r);
  return kOk;
}

void register_bench_train(CLI::App& app, Action& action) {
  CLI::App* bench = nullptr;
  try {
    bench = app.get_subcommand("bench");
  } catch (const CLI::OptionNotFound&) {
    bench = app.add_subcommand("bench", "Benchmarks");
  }
  auto opt = std::make_shared<BenchTrainOptions>();
  auto* cmd = bench->add_subcommand(
      "train",
      "Training-step throughput (augmentation, forward, backward, AdamW, EMA) vs the GEMM ceiling");
  cmd->add_option("--config", opt->config, "Training config (paper, cpu, tiny)")
      ->check(CLI::IsMember(train::TrainConfig::names()))
      ->capture_default_str();
  cmd->add_option("--batch-size", opt->bench.batch_size, "Batch size (default: the config's)");
  cmd->add_option("--threads", opt->bench.threads, "Intra-op and BLAS threads")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--steps", opt->bench.steps, "Timed steps")->check(CLI::PositiveNumber);
  cmd->add_option("--warmup", opt->bench.warmup, "Untimed steps first");
  cmd->add_flag("--json", opt->json, "Print one JSON object");
  cmd->add_option("--nproc", opt->nproc,
                  "Data-parallel ranks on this machine (Gloo over the loopback); the batch is "
                  "global")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--profile", opt->bench.profile,
                "Also profile steps: phases, modules, operators and autograd functions");
  cmd->add_option("--profile-steps", opt->bench.profile_steps,
                  "Steps profiled after the timed ones")
      ->check(CLI::PositiveNumber);
  cmd->callback([opt, &action] { action = [opt] { return run_bench_train(*opt); }; });
}

// After `bench` (90) registered itself.
const CommandRegistrar kRegisterBenchTrain(91, register_bench_train);

}  // namespace

}  // namespace dplan::cli

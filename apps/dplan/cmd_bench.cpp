// dplan bench plan: latency of one full plan (encoder once + 11 DiT evaluations) against the
// compute floor (the plan's operations / (threads x this machine's single-core GEMM rate),
// measured in the same run). Wall and process CPU time are both reported: on a shared machine
// the CPU time is the steadier of the two. A second floor uses the rate of dplan's own linear
// kernel, which with AVX-512 is about twice the BLAS's.
#include <ATen/Parallel.h>
#include <fmt/format.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <iostream>
#include <nlohmann/json.hpp>
#include <numeric>
#include <optional>
#include <vector>

#include "commands.hpp"
#include "dplan/core/error.hpp"
#include "dplan/io/npz.hpp"
#include "dplan/model/checkpoint.hpp"
#include "dplan/model/flops.hpp"
#include "dplan/model/inference.hpp"
#ifdef DPLAN_HAVE_GUIDANCE  // set by apps/dplan/CMakeLists.txt with the guidance module
#include "dplan/guidance/drivable_sdf.hpp"
#include "dplan/guidance/guidance.hpp"
#endif

// OpenBLAS keeps its own thread pool; set it too when the library is loaded (weak: absent
// with other BLAS implementations).
extern "C" void openblas_set_num_threads(int) __attribute__((weak));

namespace dplan::cli {

namespace {

struct BenchOptions {
  std::string checkpoint, config = "paper", scene = "full";
  std::int64_t samples = 1;
  int threads = 1;
  int iterations = 30;
  int warmup = 3;
  std::uint64_t seed = 1;
  bool json = false;
  bool no_tune_allocator = false;
  std::vector<std::string> guide;  ///< --guide specs (docs/guidance.md)
  double guide_scale = 1.0;
  std::string guide_mode = "network";
};

void set_threads(int n) {
  at::set_num_threads(n);
  if (openblas_set_num_threads != nullptr) openblas_set_num_threads(n);
}

double percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  if (v.empty()) return 0;
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(pos);
  const auto hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (v[hi] - v[lo]) * (pos - static_cast<double>(lo));
}

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// CPU time of the whole process (every thread), in ms.
double cpu_ms() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) * 1e-6;
}

// Single-core float32 GEMM rate (512^3, ATen's BLAS), median of 15, by wall and CPU time.
model::GemmRate gemm_rate() {
  set_threads(1);
  return model::blas_gemm_rate(512, 15);
}

model::ModelInputs load_scene(const BenchOptions& o, const model::ModelConfig& cfg) {
  auto gen = model::make_generator(o.seed);
  if (o.scene == "full") return model::synthetic_inputs(cfg, model::SyntheticScene::full(), gen);
  if (o.scene == "typical")
    return model::synthetic_inputs(cfg, model::SyntheticScene::typical(), gen);
  const auto npz = io::read_npz(o.scene);
  const bool batched =
      npz.count("ego_current_state") && npz.at("ego_current_state").shape.size() == 2;
  auto in = model::ModelInputs::from_npz(npz, o.scene, cfg, batched);
  return in.index_select(torch::tensor({0}));
}

int run_bench_plan(const BenchOptions& o) {
  const bool tuned = !o.no_tune_allocator && model::tune_allocator_for_inference();
  const model::GemmRate rate = gemm_rate();
  const double gflops = rate.wall_gflops;
  const double kernel_gflops = model::linear_gflops();  // one thread, as gemm_rate()
  set_threads(o.threads);
  model::Checkpoint ck;
  model::DiffusionPlanner net{nullptr};
  if (!o.checkpoint.empty()) {
    ck = model::load_any_weights(o.checkpoint, model::ModelConfig::named(o.config));
    net = ck.make_model();
  } else {
    ck.config = model::ModelConfig::named(o.config);
    net = model::DiffusionPlanner(ck.config, o.seed);
    net->eval();
  }
  const auto& cfg = ck.config;
  const auto raw = load_scene(o, cfg);
  model::PlanOptions opt;
  opt.samples = o.samples;
#ifdef DPLAN_HAVE_GUIDANCE
  std::optional<guidance::Guidance> guide;
  if (!o.guide.empty())
    guide.emplace(guidance::GuidanceConfig::from_specs(o.guide, o.guide_scale, o.guide_mode));
#else
  if (!o.guide.empty())
    throw ConfigError("dplan bench plan", "--guide", "this build has no guidance module");
#endif
  auto gen = model::make_generator(o.seed);
  std::vector<double> ms, cpu;
  torch::Tensor last;
  for (int i = 0; i < o.warmup + o.iterations; ++i) {
    auto t0 = Clock::now();
    const double c0 = cpu_ms();
    auto in = ck.normalization.observation.apply(raw);
#ifdef DPLAN_HAVE_GUIDANCE
    if (guide) {
      // The per-plan work of the closed loop: the scene rows and, for drivable-area guidance,
      // the distance field (here of a straight 7 m road along the ego's heading: the synthetic
      // scenes have no map polygons; rasterising and the distance transform cost the same).
      guidance::GuidanceScene scene = guidance::scene_from_inputs(raw);
      if (guide->needs_map()) {
        scene.grid = guide->sdf_grid();
        geometry::Polygon road;
        road.outer = {{-60.0, -3.5}, {260.0, -3.5}, {260.0, 3.5}, {-60.0, 3.5}};
        scene.sdf = guidance::sdf_from_mask(guidance::rasterize({road}, scene.grid), scene.grid)
                        .to(torch::kFloat)
                        .unsqueeze(0);
      }
      opt.guidance = guide->hook(std::move(scene));
    }
#endif
    auto r = model::plan(net, ck.normalization.state, in, opt, gen);
    last = r.prediction;
    const double t = ms_since(t0), c = cpu_ms() - c0;
    if (i >= o.warmup) {
      ms.push_back(t);
      cpu.push_back(c);
    }
  }
  const auto counts = model::count_scene(ck.normalization.observation.apply(raw), cfg);
  const auto evals = static_cast<std::int64_t>(diffusion::evaluation_times(opt.sampler).size());
  const auto flops = model::plan_flops(cfg, counts, o.samples, evals, opt.skip_missing_neighbors);
  const double median = percentile(ms, 0.5), p90 = percentile(ms, 0.9);
  const double median_cpu = percentile(cpu, 0.5);
  // The floor for the cores in use; by CPU time the threads' times add up, so one core's rate.
  const double floor_ms = flops.total() / (gflops * 1e9 * o.threads) * 1e3;
  const double floor_cpu_ms = flops.total() / (rate.cpu_gflops * 1e9) * 1e3;
  const double kernel_floor_cpu_ms = flops.total() / (kernel_gflops * 1e9) * 1e3;
  if (o.json) {
    nlohmann::ordered_json j;
    j["median_ms"] = median;
    j["p90_ms"] = p90;
    j["min_ms"] = percentile(ms, 0.0);
    j["mean_ms"] = std::accumulate(ms.begin(), ms.end(), 0.0) / static_cast<double>(ms.size());
    j["samples"] = o.samples;
    j["threads"] = o.threads;
    j["iterations"] = o.iterations;
    j["flops"] = flops.total();
    j["flops_encoder"] = flops.encoder;
    j["flops_decoder_setup"] = flops.setup;
    j["flops_per_evaluation"] = flops.per_eval;
    j["evaluations"] = evals;
    j["gemm_gflops"] = gflops;
    j["floor_ms"] = floor_ms;
    j["ratio_to_floor"] = median / floor_ms;
    j["median_cpu_ms"] = median_cpu;
    j["gemm_gflops_cpu"] = rate.cpu_gflops;
    j["floor_cpu_ms"] = floor_cpu_ms;
    j["ratio_to_floor_cpu"] = median_cpu / floor_cpu_ms;
    j["linear_gflops_cpu"] = kernel_gflops;
    j["linear_floor_cpu_ms"] = kernel_floor_cpu_ms;
    j["ratio_to_linear_floor_cpu"] = median_cpu / kernel_floor_cpu_ms;
    j["allocator_tuned"] = tuned;
    j["guide"] = o.guide;
    j["guide_scale"] = o.guide_scale;
    j["guide_mode"] = o.guide_mode;
    j["config"] = cfg.name;
    j["parameters"] = net->parameter_count();
    j["scene"] = {{"source", o.scene},
                  {"agents", counts.agents},
                  {"static_objects", counts.statics},
                  {"lanes", counts.lanes},
                  {"predicted_neighbors", counts.neighbors},
                  {"route", counts.route}};
    j["linear_kernel"] = model::linear_kernel_isa();
    j["torch"] = TORCH_VERSION;
    std::cout << j.dump(2) << '\n';
    return kOk;
  }
  if (!o.guide.empty()) {
    std::string specs;
    for (const auto& g : o.guide) specs += (specs.empty() ? "" : " ") + g;
    std::cout << fmt::format(
        "guidance: {} (scale {}, mode {}); the floors count the unguided "
        "plan's operations\n",
        specs, o.guide_scale, o.guide_mode);
  }
  std::cout << fmt::format(
      "plan ({} config, {} sample(s), {} thread(s), scene {}: {} agents, {} static, {} lanes)\n"
      "  median {:.2f} ms, p90 {:.2f} ms, min {:.2f} ms over {} runs\n"
      "  {:.3f} GFLOP ({} evaluations), GEMM {:.1f} GFLOP/s single-core -> floor {:.2f} ms, "
      "ratio {:.2f}\n"
      "  CPU time: median {:.2f} ms, GEMM {:.1f} GFLOP/s -> floor {:.2f} ms, ratio {:.2f}; "
      "dplan's linear ({}) {:.1f} GFLOP/s -> floor {:.2f} ms, ratio {:.2f}\n",
      cfg.name, o.samples, o.threads, o.scene, counts.agents, counts.statics, counts.lanes, median,
      p90, percentile(ms, 0.0), o.iterations, flops.total() / 1e9, evals, gflops, floor_ms,
      median / floor_ms, median_cpu, rate.cpu_gflops, floor_cpu_ms, median_cpu / floor_cpu_ms,
      model::linear_kernel_isa(), kernel_gflops, kernel_floor_cpu_ms,
      median_cpu / kernel_floor_cpu_ms);
  return kOk;
}

void register_bench(CLI::App& app, Action& action) {
  auto opt = std::make_shared<BenchOptions>();
  auto* cmd = app.add_subcommand("bench", "Benchmarks");
  cmd->require_subcommand(1);
  auto* p = cmd->add_subcommand(
      "plan", "Latency of one plan (normalization, encoder, DPM-Solver++ with 11 DiT calls)");
  p->add_option("--checkpoint", opt->checkpoint,
                "Weights (.dpt or official .npz); default: "
                "randomly initialized");
  p->add_option("--config", opt->config, "Model config without a checkpoint (paper, small, tiny)");
  p->add_option("--samples", opt->samples, "K samples per plan, one batch")
      ->check(CLI::PositiveNumber);
  p->add_option("--threads", opt->threads, "Intra-op and BLAS threads")->check(CLI::PositiveNumber);
  p->add_option("--iterations", opt->iterations, "Timed plans")->check(CLI::PositiveNumber);
  p->add_option("--warmup", opt->warmup, "Untimed plans first");
  p->add_option("--scene", opt->scene,
                "full (every slot filled: the worst case), typical, or an .npz of official keys");
  p->add_option("--seed", opt->seed, "Seed of the scene, the weights and the noise");
  p->add_flag("--json", opt->json,
              "One JSON object: median_ms, p90_ms, samples, threads, flops, gemm_gflops, ...");
  p->add_flag("--no-tune-allocator", opt->no_tune_allocator,
              "Leave glibc's allocator as it is (see tune_allocator_for_inference)");
  p->add_option("--guide", opt->guide,
                "Guidance energy NAME[:WEIGHT][,KEY=VALUE...], repeatable (docs/guidance.md)")
      ->expected(1)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);  // repeatable
  p->add_option("--guide-scale", opt->guide_scale, "Guidance scale (multiplies every weight)");
  p->add_option("--guide-mode", opt->guide_mode, "Guidance gradient: network or x0")
      ->check(CLI::IsMember({"network", "x0"}));
  p->callback([opt, &action] { action = [opt] { return run_bench_plan(*opt); }; });
}

const CommandRegistrar kRegisterBench(90, register_bench);

}  // namespace

}  // namespace dplan::cli

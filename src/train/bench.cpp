#include "dplan/train/bench.hpp"

#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <numeric>

#include "detail/step.hpp"
#include "dplan/core/error.hpp"
#include "dplan/model/flops.hpp"
#include "dplan/model/inputs.hpp"
#include "dplan/train/schedule.hpp"

namespace dplan::train {

namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(pos);
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (v[hi] - v[lo]) * (pos - static_cast<double>(lo));
}

// A raw training batch of B synthetic scenes with futures: the ego drives on at its speed, each
// neighbour on from its current state; missing neighbours keep all-zero futures.
TensorMap synthetic_batch(const model::ModelConfig& cfg, std::int64_t b, at::Generator& gen) {
  std::vector<model::ModelInputs> scenes;
  for (std::int64_t i = 0; i < b; ++i)
    scenes.push_back(model::synthetic_inputs(cfg, model::SyntheticScene::typical(), gen));
  TensorMap m;
  for (const auto& key : std::vector<std::string>{
           "ego_current_state", "neighbor_agents_past", "static_objects", "lanes",
           "lanes_speed_limit", "lanes_has_speed_limit", "route_lanes", "route_lanes_speed_limit",
           "route_lanes_has_speed_limit"}) {
    std::vector<torch::Tensor> parts;
    parts.reserve(scenes.size());
    for (const auto& s : scenes) parts.push_back(s.to_map().at(key));
    m[key] = torch::cat(parts);
  }
  const auto f = cfg.future_len;
  const auto t = torch::arange(1, f + 1, torch::kFloat32).mul(0.1);  // [F]
  const auto ego_v = m["ego_current_state"].select(1, 4).clamp_min(1.0);
  auto ego_future = torch::zeros({b, f, 3});
  ego_future.select(2, 0).copy_(ego_v.unsqueeze(1) * t);
  m["ego_agent_future"] = ego_future;
  const auto past = m["neighbor_agents_past"];  // [B, A, T, 11]
  const auto now = past.select(2, past.size(2) - 1);
  const auto valid = now.narrow(2, 0, 4).ne(0).any(-1).unsqueeze(-1);  // [B, A, 1]
  auto nb = torch::zeros({b, past.size(1), f, 3});
  nb.select(3, 0).copy_(now.select(2, 0).unsqueeze(-1) + now.select(2, 4).unsqueeze(-1) * t);
  nb.select(3, 1).copy_(now.select(2, 1).unsqueeze(-1) + now.select(2, 5).unsqueeze(-1) * t);
  nb.select(3, 2).copy_(
      torch::atan2(now.select(2, 3), now.select(2, 2)).unsqueeze(-1).expand({b, past.size(1), f}));
  m["neighbor_agents_future"] = nb * valid.unsqueeze(-1);
  return m;
}

}  // namespace

void TrainBenchOptions::validate() const {
  if (threads < 1) throw ConfigError("bench train", "threads", "must be >= 1");
  if (batch_size < 0) throw ConfigError("bench train", "batch_size", "must be >= 0");
  if (steps < 1) throw ConfigError("bench train", "steps", "must be >= 1");
  if (warmup < 0) throw ConfigError("bench train", "warmup", "must be >= 0");
}

double measure_gemm_gflops(int reps) {
  torch::NoGradGuard no_grad;
  const std::int64_t n = 512;
  const auto a = torch::randn({n, n});
  const auto bm = torch::randn({n, n});
  auto c = torch::empty({n, n});
  for (int i = 0; i < 3; ++i) torch::mm_out(c, a, bm);
  std::vector<double> rates;
  for (int i = 0; i < reps; ++i) {
    const auto t0 = Clock::now();
    torch::mm_out(c, a, bm);
    rates.push_back(2.0 * static_cast<double>(n * n * n) / (ms_since(t0) * 1e-3) * 1e-9);
  }
  return quantile(rates, 0.5);
}

TrainBenchResult bench_train(const TrainConfig& config, const TrainBenchOptions& options) {
  config.validate();
  options.validate();
  torch::set_num_threads(options.threads);
  const model::ModelConfig mcfg = detail::model_config(config);
  const std::int64_t b = options.batch_size > 0 ? options.batch_size : config.batch_size;
  const model::Normalization norm = model::Normalization::official();
  const torch::Device device(torch::kCPU);
  at::Generator gen = model::make_generator(options.seed);

  model::DiffusionPlanner net(mcfg, options.seed);
  // Non-zero adaLN and output layers, so that the backward pass does the work of a trained model.
  {
    torch::NoGradGuard no_grad;
    for (auto& p : net->parameters()) {
      if (p.abs().sum().item<double>() == 0.0) p.normal_(0.0, 0.02, gen);
    }
  }
  net->train();
  net->set_dropout_generator(model::make_generator(options.seed + 1));
  ModelEma ema(*net, config.ema_decay);
  torch::optim::AdamW opt(net->parameters(),
                          torch::optim::AdamWOptions(config.lr).weight_decay(config.weight_decay));
  const TensorMap batch = synthetic_batch(mcfg, b, gen);
  std::vector<std::size_t> ids(static_cast<std::size_t>(b));
  std::iota(ids.begin(), ids.end(), 0);

  std::vector<double> step_ms, fwd_ms, bwd_ms, opt_ms, data_ms;
  for (int it = 0; it < options.warmup + options.steps; ++it) {
    const auto t0 = Clock::now();
    TensorMap raw;
    for (const auto& [k, v] : batch) raw[k] = v.clone();
    const auto draws =
        detail::draw(ids, options.seed, it, mcfg.predicted_agents(), mcfg.future_len);
    augment_and_recenter(raw, config.augmentation, draws.coin, draws.uniform);
    const double t_data = ms_since(t0);
    const auto t1 = Clock::now();
    const auto terms =
        detail::batch_loss(net, norm, std::move(raw), device, draws, config.alpha_planning);
    const double t_fwd = ms_since(t1);
    const auto t2 = Clock::now();
    opt.zero_grad();
    terms.loss.backward();
    const double t_bwd = ms_since(t2);
    const auto t3 = Clock::now();
    if (config.grad_clip > 0.0)
      torch::nn::utils::clip_grad_norm_(net->parameters(), config.grad_clip);
    opt.step();
    if (config.ema) ema.update(*net);
    const double t_opt = ms_since(t3);
    if (it < options.warmup) continue;
    step_ms.push_back(ms_since(t0));
    data_ms.push_back(t_data);
    fwd_ms.push_back(t_fwd);
    bwd_ms.push_back(t_bwd);
    opt_ms.push_back(t_opt);
  }

  TrainBenchResult r;
  r.config = config.name;
  r.model = mcfg.name;
  r.parameters = net->parameter_count();
  r.batch_size = static_cast<int>(b);
  r.threads = options.threads;
  r.steps = options.steps;
  r.median_step_ms = quantile(step_ms, 0.5);
  r.p90_step_ms = quantile(step_ms, 0.9);
  r.samples_per_s = static_cast<double>(b) / (r.median_step_ms * 1e-3);
  r.forward_ms = quantile(fwd_ms, 0.5);
  r.backward_ms = quantile(bwd_ms, 0.5);
  r.optimizer_ms = quantile(opt_ms, 0.5);
  r.data_ms = quantile(data_ms, 0.5);
  // Training computes every slot, padded or not (no skipping): one encoder pass and one DiT
  // evaluation per sample; the backward pass costs about twice the forward.
  model::SceneCounts all;
  all.agents = mcfg.agent_num;
  all.statics = mcfg.static_objects_num;
  all.lanes = mcfg.lane_num;
  all.neighbors = mcfg.predicted_neighbor_num;
  const model::PlanFlops f = model::plan_flops(mcfg, all, 1, 1, false);
  r.step_flops = 3.0 * f.total() * static_cast<double>(b);
  r.gemm_gflops = measure_gemm_gflops();
  r.floor_ms = r.step_flops / (r.gemm_gflops * 1e9) * 1e3;
  r.ceiling_samples_per_s = static_cast<double>(b) / (r.floor_ms * 1e-3);
  return r;
}

}  // namespace dplan::train

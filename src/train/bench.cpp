#include "dplan/train/bench.hpp"

#include <ATen/record_function.h>
#include <fmt/format.h>
#include <torch/csrc/autograd/profiler_legacy.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <functional>
#include <map>
#include <numeric>

#include "detail/caching_allocator.hpp"
#include "detail/step.hpp"
#include "dplan/core/error.hpp"
#include "dplan/model/flops.hpp"
#include "dplan/model/inputs.hpp"
#include "dplan/train/distributed.hpp"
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

// Runs `body` under libtorch's (legacy, CPU) profiler and returns its events.
torch::autograd::profiler::thread_event_lists record_events(const std::function<void()>& body) {
  namespace prof = torch::autograd::profiler;
  prof::enableProfilerLegacy(torch::profiler::impl::ProfilerConfig(prof::ProfilerState::CPU));
  try {
    body();
  } catch (...) {
    (void)prof::disableProfilerLegacy();
    throw;
  }
  return prof::disableProfilerLegacy();
}

bool starts_with(const std::string& s, const char* prefix) { return s.rfind(prefix, 0) == 0; }

struct Acc {
  double us = 0;
  int calls = 0;
};

// Wall time of our scopes and of the autograd functions, through a RecordFunction callback on
// those two scope kinds only: ATen operators are not intercepted, so the timings hold
// without the profiler's overhead.
struct TimedContext : at::ObserverContext {
  Clock::time_point t0;
};
thread_local std::map<std::string, Acc>* timed_scopes = nullptr;

std::unique_ptr<at::ObserverContext> timed_start(const at::RecordFunction& /*fn*/) {
  auto c = std::make_unique<TimedContext>();
  c->t0 = Clock::now();
  return c;
}

void timed_end(const at::RecordFunction& fn, at::ObserverContext* ctx) {
  if (timed_scopes == nullptr || ctx == nullptr) return;
  auto& a = (*timed_scopes)[fn.name()];
  a.us += ms_since(static_cast<TimedContext*>(ctx)->t0) * 1e3;
  ++a.calls;
}

// Runs `body` with `callback` installed on this thread and `*sink` pointing at `target`; both
// are undone however `body` ends.
template <typename T>
void with_callback(const at::RecordFunctionCallback& callback, T** sink, T* target,
                   const std::function<void()>& body) {
  *sink = target;
  const auto handle = at::addThreadLocalCallback(callback);
  try {
    body();
  } catch (...) {
    at::removeCallback(handle);
    *sink = nullptr;
    throw;
  }
  at::removeCallback(handle);
  *sink = nullptr;
}

std::map<std::string, Acc> time_scopes(const std::function<void()>& body) {
  std::map<std::string, Acc> out;
  with_callback(at::RecordFunctionCallback(&timed_start, &timed_end)
                    .scopes({at::RecordScope::USER_SCOPE, at::RecordScope::BACKWARD_FUNCTION}),
                &timed_scopes, &out, body);
  return out;
}

// The matrix products by shape (aten::mm and aten::addmm, forward and backward) with the rate
// each reaches, through a callback on ATen operators that reads their inputs' sizes (a pass of
// its own: the callback sees every operator).
struct GemmContext : at::ObserverContext {
  Clock::time_point t0;
  std::string key;
  double flops = 0.0;
};
struct GemmAcc {
  double us = 0.0, flops = 0.0;
  int calls = 0;
};
thread_local std::map<std::string, GemmAcc>* timed_gemms = nullptr;

std::string size_text(const at::Tensor& t) {
  std::string s;
  for (std::int64_t i = 0; i < t.dim(); ++i) s += (i ? "x" : "") + std::to_string(t.size(i));
  return s;
}

std::unique_ptr<at::ObserverContext> gemm_start(const at::RecordFunction& fn) {
  const bool mm = std::strcmp(fn.name(), "aten::mm") == 0;
  if (timed_gemms == nullptr || (!mm && std::strcmp(fn.name(), "aten::addmm") != 0)) return nullptr;
  const auto inputs = fn.inputs();
  const std::size_t first = mm ? 0 : 1;  // addmm(bias, a, b, ...)
  if (inputs.size() < first + 2 || !inputs[first].isTensor() || !inputs[first + 1].isTensor())
    return nullptr;
  const auto& a = inputs[first].toTensor();
  const auto& b = inputs[first + 1].toTensor();
  if (a.dim() != 2 || b.dim() != 2) return nullptr;
  auto c = std::make_unique<GemmContext>();
  c->key = fmt::format("{} [{}] x [{}]", mm ? "mm" : "addmm", size_text(a), size_text(b));
  c->flops = 2.0 * static_cast<double>(a.size(0) * a.size(1)) * static_cast<double>(b.size(1));
  c->t0 = Clock::now();
  return c;
}

void gemm_end(const at::RecordFunction& /*fn*/, at::ObserverContext* ctx) {
  if (timed_gemms == nullptr || ctx == nullptr) return;
  const auto* c = static_cast<GemmContext*>(ctx);
  auto& a = (*timed_gemms)[c->key];
  a.us += ms_since(c->t0) * 1e3;
  a.flops += c->flops;
  ++a.calls;
}

std::vector<ProfileRow> time_gemms(const std::function<void()>& body, int steps,
                                   std::size_t limit) {
  std::map<std::string, GemmAcc> acc;
  with_callback(at::RecordFunctionCallback(&gemm_start, &gemm_end)
                    .needsInputs(true)
                    .scopes({at::RecordScope::FUNCTION}),
                &timed_gemms, &acc, body);
  std::vector<ProfileRow> rows;
  rows.reserve(acc.size());
  for (const auto& [name, a] : acc)
    rows.push_back({name, a.us * 1e-3 / steps, static_cast<double>(a.calls) / steps,
                    a.us > 0 ? a.flops / (a.us * 1e3) : 0.0});
  std::sort(rows.begin(), rows.end(),
            [](const ProfileRow& x, const ProfileRow& y) { return x.ms > y.ms; });
  if (rows.size() > limit) rows.resize(limit);
  return rows;
}

std::vector<ProfileRow> table(const std::map<std::string, Acc>& m, int steps, std::size_t limit) {
  std::vector<ProfileRow> rows;
  rows.reserve(m.size());
  for (const auto& [name, a] : m)
    rows.push_back({name, a.us * 1e-3 / steps, static_cast<double>(a.calls) / steps});
  std::sort(rows.begin(), rows.end(),
            [](const ProfileRow& x, const ProfileRow& y) { return x.ms > y.ms; });
  if (rows.size() > limit) rows.resize(limit);
  return rows;
}

// Push/pop pairs of the profiler's events into the operator tables: the outermost ATen
// operators of the forward pass, overall and per innermost scope of ours ("dplan/...").
void summarise_ops(const torch::autograd::profiler::thread_event_lists& lists, int steps,
                   TrainProfile& out) {
  using torch::autograd::profiler::EventKind;
  using torch::autograd::profiler::LegacyEvent;
  std::map<std::string, Acc> ops, scope_ops;
  for (const auto& list : lists) {
    struct Open {
      const LegacyEvent* e;
      std::string name;
      bool scope;
    };
    std::vector<Open> stack;
    for (const LegacyEvent& e : list) {
      if (e.kind() == EventKind::PushRange) {
        std::string name = e.name();
        const bool scope = starts_with(name, "dplan/");
        stack.push_back({&e, std::move(name), scope});
      } else if (e.kind() == EventKind::PopRange) {
        auto it = std::find_if(stack.rbegin(), stack.rend(),
                               [&](const Open& o) { return o.e->handle() == e.handle(); });
        if (it == stack.rend()) continue;
        const Open o = *it;
        stack.erase(std::next(it).base(), stack.end());
        if (o.scope) continue;
        const bool outermost =
            std::none_of(stack.begin(), stack.end(), [](const Open& s) { return !s.scope; });
        const bool in_backward = std::any_of(
            stack.begin(), stack.end(), [](const Open& s) { return s.name == "dplan/backward"; });
        if (!outermost || in_backward) continue;
        const double us = o.e->cpuElapsedUs(e);
        ops[o.name].us += us;
        ++ops[o.name].calls;
        const auto scope =
            std::find_if(stack.rbegin(), stack.rend(), [](const Open& s) { return s.scope; });
        if (scope != stack.rend()) {
          auto& a = scope_ops[scope->name + " " + o.name];
          a.us += us;
          ++a.calls;
        }
      }
    }
  }
  out.forward_ops = table(ops, steps, 20);
  out.scope_ops = table(scope_ops, steps, 30);
}

}  // namespace

void TrainBenchOptions::validate() const {
  if (threads < 1) throw ConfigError("bench train", "threads", "must be >= 1");
  if (batch_size < 0) throw ConfigError("bench train", "batch_size", "must be >= 0");
  if (steps < 1) throw ConfigError("bench train", "steps", "must be >= 1");
  if (warmup < 0) throw ConfigError("bench train", "warmup", "must be >= 0");
  if (profile_steps < 1) throw ConfigError("bench train", "profile_steps", "must be >= 1");
}

namespace {

// A freshly initialised network whose zero-initialised parameters (adaLN and output layers) are
// drawn too, so that the backward pass does the work of a trained model.
model::DiffusionPlanner bench_network(const model::ModelConfig& mcfg, std::uint64_t seed,
                                      at::Generator& gen) {
  model::DiffusionPlanner net(mcfg, seed);
  torch::NoGradGuard no_grad;
  for (auto& p : net->parameters()) {
    if (p.abs().sum().item<double>() == 0.0) p.normal_(0.0, 0.02, gen);
  }
  return net;
}

// One step's phases, in milliseconds.
struct StepTimes {
  double step = 0, data = 0, forward = 0, backward = 0, allreduce = 0, clip = 0, adamw = 0, ema = 0;
};

// The training step on the synthetic batch, phase by phase.
struct BenchStep {
  const TrainConfig& config;
  const TrainBenchOptions& options;
  const model::ModelConfig& mcfg;
  const model::Normalization& norm;
  const torch::Device& device;
  model::DiffusionPlanner& net;
  ModelEma& ema;
  torch::optim::AdamW& opt;
  DistributedContext& dist;
  const TensorMap& batch;
  const std::vector<std::size_t>& ids;

  StepTimes operator()(int it) {
    StepTimes st;
    const auto t0 = Clock::now();
    TensorMap raw;
    for (const auto& [k, v] : batch) raw[k] = v.clone();
    const auto draws =
        detail::draw(ids, options.seed, it, mcfg.predicted_agents(), mcfg.future_len);
    augment_and_recenter(raw, config.augmentation, draws.coin, draws.uniform);
    st.data = ms_since(t0);
    auto t = Clock::now();
    const auto terms =
        detail::batch_loss(net, norm, std::move(raw), device, draws, config.alpha_planning);
    st.forward = ms_since(t);
    t = Clock::now();
    {
      RECORD_USER_SCOPE("dplan/backward");
      opt.zero_grad();
      terms.loss.backward();
    }
    st.backward = ms_since(t);
    t = Clock::now();
    if (dist.distributed()) dist.average_gradients(net->parameters());
    st.allreduce = ms_since(t);
    t = Clock::now();
    if (config.grad_clip > 0.0)
      torch::nn::utils::clip_grad_norm_(net->parameters(), config.grad_clip);
    st.clip = ms_since(t);
    t = Clock::now();
    opt.step();
    st.adamw = ms_since(t);
    t = Clock::now();
    if (config.ema) ema.update(*net);
    st.ema = ms_since(t);
    st.step = ms_since(t0);
    return st;
  }
};

// One phase (or a sum of phases) over the timed steps.
std::vector<double> column(const std::vector<StepTimes>& times,
                           const std::function<double(const StepTimes&)>& of) {
  std::vector<double> v;
  v.reserve(times.size());
  for (const auto& st : times) v.push_back(of(st));
  return v;
}

double median_of(const std::vector<StepTimes>& times, double StepTimes::*field) {
  return quantile(column(times, [field](const StepTimes& st) { return st.*field; }), 0.5);
}

// The step's medians (and p90) into r.
void summarise_times(const std::vector<StepTimes>& times, std::int64_t global_b,
                     TrainBenchResult& r) {
  const std::vector<double> step_ms = column(times, [](const StepTimes& st) { return st.step; });
  r.median_step_ms = quantile(step_ms, 0.5);
  r.p90_step_ms = quantile(step_ms, 0.9);
  r.samples_per_s = static_cast<double>(global_b) / (r.median_step_ms * 1e-3);
  r.allreduce_ms = median_of(times, &StepTimes::allreduce);
  r.forward_ms = median_of(times, &StepTimes::forward);
  r.backward_ms = median_of(times, &StepTimes::backward);
  r.optimizer_ms =
      quantile(column(times, [](const StepTimes& st) { return st.clip + st.adamw + st.ema; }), 0.5);
  r.data_ms = median_of(times, &StepTimes::data);
}

// The GEMM ceiling. Training computes every slot, padded or not (no skipping): one encoder pass
// and one DiT evaluation per sample; the backward pass costs about twice the forward. Every rank
// measures its core's GEMM rate at once (they share the memory system); the ceiling is their
// sum.
void set_ceiling(const model::ModelConfig& mcfg, std::int64_t global_b, DistributedContext& dist,
                 TrainBenchResult& r) {
  model::SceneCounts all;
  all.agents = mcfg.agent_num;
  all.statics = mcfg.static_objects_num;
  all.lanes = mcfg.lane_num;
  all.neighbors = mcfg.predicted_neighbor_num;
  const model::PlanFlops f = model::plan_flops(mcfg, all, 1, 1, false);
  r.step_flops = 3.0 * f.total() * static_cast<double>(global_b);
  if (dist.distributed()) dist.barrier();
  r.gemm_gflops = model::blas_gemm_rate().wall_gflops;
  if (dist.distributed()) r.gemm_gflops = dist.average(r.gemm_gflops) * dist.world_size();
  r.floor_ms = r.step_flops / (r.gemm_gflops * 1e9) * 1e3;
  r.ceiling_samples_per_s = static_cast<double>(global_b) / (r.floor_ms * 1e-3);
}

// An autograd function's name as a table shows it: our custom functions
// ("torch::autograd::CppNode<dplan::model::detail::(anonymous namespace)::GeluDropoutFunction>")
// by their class name.
std::string node_name(const std::string& name) {
  const std::string node = "torch::autograd::CppNode<";
  if (!starts_with(name, node.c_str()) || name.back() != '>') return name;
  const std::string inner = name.substr(node.size(), name.size() - node.size() - 1);
  const auto colons = inner.rfind("::");
  return colons == std::string::npos ? inner : inner.substr(colons + 2);
}

// --profile: the phases, the scopes and backward nodes, and the operators of further steps.
void profile_steps(BenchStep& one_step, const TrainBenchOptions& options,
                   const std::vector<StepTimes>& times, TrainProfile& pr) {
  pr.phases = {{"data", median_of(times, &StepTimes::data), 1},
               {"forward (model + loss)", median_of(times, &StepTimes::forward), 1},
               {"backward", median_of(times, &StepTimes::backward), 1},
               {"all-reduce", median_of(times, &StepTimes::allreduce), 1},
               {"clip", median_of(times, &StepTimes::clip), 1},
               {"AdamW", median_of(times, &StepTimes::adamw), 1},
               {"EMA", median_of(times, &StepTimes::ema), 1}};
  const int first = options.warmup + options.steps;
  const std::string node_prefix = "autograd::engine::evaluate_function: ";
  std::map<std::string, Acc> scopes, nodes;
  for (const auto& [name, a] : time_scopes([&] {
         for (int i = 0; i < options.profile_steps; ++i) (void)one_step(first + i);
       })) {
    if (starts_with(name, "dplan/")) {
      scopes[name] = a;
    } else {
      nodes[node_name(starts_with(name, node_prefix.c_str()) ? name.substr(node_prefix.size())
                                                             : name)] = a;
    }
  }
  pr.scopes = table(scopes, options.profile_steps, 64);
  pr.backward_nodes = table(nodes, options.profile_steps, 20);
  double total_ms = 0.0;
  const auto events = record_events([&] {
    for (int i = 0; i < options.profile_steps; ++i)
      total_ms += one_step(first + options.profile_steps + i).step;
  });
  summarise_ops(events, options.profile_steps, pr);
  pr.profiled_step_ms = total_ms / options.profile_steps;
  const int gemm_first = first + 2 * options.profile_steps;
  pr.gemms = time_gemms(
      [&] {
        for (int i = 0; i < options.profile_steps; ++i) (void)one_step(gemm_first + i);
      },
      options.profile_steps, 1000);
}

}  // namespace

TrainBenchResult bench_train(const TrainConfig& config, const TrainBenchOptions& options) {
  config.validate();
  options.validate();
  torch::set_num_threads(options.threads);
  detail::install_caching_cpu_allocator();
  const model::ModelConfig mcfg = detail::model_config(config);
  // Ranks started by `--nproc` (or any launcher) share the global batch.
  DistributedContext dist = DistributedContext::from_environment(std::chrono::minutes(2));
  const std::int64_t global_b = options.batch_size > 0 ? options.batch_size : config.batch_size;
  if (global_b % dist.world_size() != 0)
    throw ConfigError("bench train", "batch_size",
                      fmt::format("{} does not split over {} ranks", global_b, dist.world_size()));
  const std::int64_t b = global_b / dist.world_size();
  const model::Normalization norm = model::Normalization::official();
  const torch::Device device(torch::kCPU);
  at::Generator gen = model::make_generator(options.seed);

  model::DiffusionPlanner net = bench_network(mcfg, options.seed, gen);
  net->train();
  net->set_dropout_generator(model::make_generator(options.seed + 1));
  ModelEma ema(*net, config.ema_decay);
  torch::optim::AdamW opt(net->parameters(),
                          torch::optim::AdamWOptions(config.lr).weight_decay(config.weight_decay));
  const TensorMap batch = synthetic_batch(mcfg, b, gen);
  std::vector<std::size_t> ids(static_cast<std::size_t>(b));
  std::iota(ids.begin(), ids.end(), static_cast<std::size_t>(dist.rank() * b));
  if (dist.distributed()) dist.broadcast(net->parameters());

  BenchStep one_step{config, options, mcfg, norm, device, net, ema, opt, dist, batch, ids};
  std::vector<StepTimes> times;
  for (int it = 0; it < options.warmup + options.steps; ++it) {
    const StepTimes st = one_step(it);
    if (it >= options.warmup) times.push_back(st);
  }
  TrainBenchResult r;
  r.config = config.name;
  r.model = mcfg.name;
  r.parameters = net->parameter_count();
  r.batch_size = static_cast<int>(global_b);
  r.ranks = dist.world_size();
  r.rank = dist.rank();
  r.threads = options.threads;
  r.steps = options.steps;
  summarise_times(times, global_b, r);
  set_ceiling(mcfg, global_b, dist, r);
  if (options.profile) profile_steps(one_step, options, times, r.profile);
  return r;
}

}  // namespace dplan::train

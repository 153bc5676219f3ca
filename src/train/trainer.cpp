#include "dplan/train/trainer.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <torch/torch.h>

#include <array>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <vector>

#include "detail/caching_allocator.hpp"
#include "detail/step.hpp"
#include "dplan/core/atomic_file.hpp"
#include "dplan/core/error.hpp"
#include "dplan/core/progress.hpp"
#include "dplan/diffusion/loss.hpp"
#include "dplan/model/checkpoint.hpp"
#include "dplan/model/diffusion_planner.hpp"
#include "dplan/model/normalizer.hpp"
#include "dplan/train/data.hpp"
#include "dplan/train/distributed.hpp"
#include "dplan/train/schedule.hpp"

namespace dplan::train {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

using detail::batch_loss;
using detail::draw;
using detail::model_config;
using detail::SampleDraws;

torch::Tensor scalar(std::int64_t v) { return torch::tensor({v}, torch::kInt64); }

struct RunState {
  std::int64_t step = 0;
  int epoch = 0;
  std::size_t batch_in_epoch = 0;  // batches of `epoch` already consumed
};

void save_state(const fs::path& path, const RunState& st, model::DiffusionPlanner& net,
                const ModelEma* ema, torch::optim::AdamW& opt, at::Generator& drop_gen) {
  torch::serialize::OutputArchive ar;
  ar.write("meta/step", scalar(st.step));
  ar.write("meta/epoch", scalar(st.epoch));
  ar.write("meta/batch_in_epoch", scalar(static_cast<std::int64_t>(st.batch_in_epoch)));
  for (const auto& p : net->named_parameters())
    ar.write("model/" + p.key(), p.value().detach().cpu());
  for (const auto& b : net->named_buffers())
    ar.write("buffer/" + b.key(), b.value().detach().cpu());
  if (ema != nullptr) {
    for (const auto& [k, v] : ema->tensors()) ar.write("ema/" + k, v.cpu());
  }
  torch::serialize::OutputArchive opt_ar;
  opt.save(opt_ar);
  ar.write("optimizer", opt_ar);
  ar.write("rng/dropout", drop_gen.get_state());
  std::ostringstream out;
  ar.save_to(out);
  write_file_atomic(path, out.str());
}

RunState load_state(const fs::path& path, model::DiffusionPlanner& net, ModelEma* ema,
                    torch::optim::AdamW& opt, at::Generator& drop_gen) {
  torch::serialize::InputArchive ar;
  try {
    ar.load_from(path.string());
  } catch (const std::exception& e) {
    throw DataError(path.string(), "", std::string("not a readable training state: ") + e.what());
  }
  auto read = [&](const std::string& key) {
    torch::Tensor t;
    if (!ar.try_read(key, t))
      throw DataError(path.string(), key, "missing from the training state");
    return t;
  };
  RunState st;
  st.step = read("meta/step").item<std::int64_t>();
  st.epoch = static_cast<int>(read("meta/epoch").item<std::int64_t>());
  st.batch_in_epoch = static_cast<std::size_t>(read("meta/batch_in_epoch").item<std::int64_t>());
  torch::NoGradGuard no_grad;
  for (auto& p : net->named_parameters()) {
    const auto t = read("model/" + p.key());
    if (t.sizes() != p.value().sizes())
      throw DataError(path.string(), "model/" + p.key(), "shape mismatch");
    p.value().copy_(t);
  }
  for (auto& b : net->named_buffers()) b.value().copy_(read("buffer/" + b.key()));
  if (ema != nullptr) {
    for (auto& [k, v] : ema->tensors()) v.copy_(read("ema/" + k));
  }
  torch::serialize::InputArchive opt_ar;
  if (!ar.try_read("optimizer", opt_ar)) throw DataError(path.string(), "optimizer", "missing");
  opt.load(opt_ar);
  drop_gen.set_state(read("rng/dropout"));
  return st;
}

// Keeps the metrics log consistent with a resumed run: lines after the checkpoint's step go.
// A torn last line (the run was killed while appending it) goes too, with a warning; a
// malformed line anywhere else is an error naming the file and the line.
void truncate_metrics(const fs::path& log, std::int64_t step) {
  std::ifstream in(log);
  if (!in) return;
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  std::string kept;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    if (lines[i].empty()) continue;
    json j;
    try {
      j = json::parse(lines[i]);
    } catch (const std::exception& e) {
      if (i + 1 == lines.size()) {
        spdlog::warn("{}: dropping a torn last line ({})", log.string(), e.what());
        continue;
      }
      throw DataError(log.string(), fmt::format("line {}", i + 1),
                      std::string("is not JSON: ") + e.what());
    }
    if (j.value("step", std::int64_t{0}) <= step) kept += lines[i] + "\n";
  }
  write_file_atomic(log, kept);
}

// Rank 0: the run directory for a new run or a resume (whose config must match but for its
// length), and config.json.
void prepare_run_dir(const TrainConfig& cfg, const fs::path& run, bool resume) {
  const fs::path state_path = run / "checkpoints" / "state.pt";
  const fs::path config_path = run / "config.json";
  fs::create_directories(run / "checkpoints");
  if (resume) {
    if (!fs::exists(state_path))
      throw DataError(state_path.string(), "", "nothing to resume: no training state");
    std::ifstream in(config_path);
    std::stringstream ss;
    ss << in.rdbuf();
    const TrainConfig saved = TrainConfig::from_json(ss.str(), config_path.string());
    // How long to train may change (extending a run); nothing that changes the arithmetic may.
    json a = json::parse(saved.to_json()), b = json::parse(cfg.to_json());
    for (const char* k : {"max_steps", "epochs"}) {
      a.erase(k);
      b.erase(k);
    }
    if (a != b) {
      throw ConfigError(config_path.string(), "",
                        "--resume with a different config than the run's config.json");
    }
  } else if (fs::exists(state_path)) {
    throw ConfigError(run.string(), "",
                      "the run directory already holds a training run (use --resume)");
  }
  write_file_atomic(config_path, cfg.to_json() + "\n");  // a resume records its new length
}

// The network: seeded weights, or the init_weights of a new run (a resume loads its state).
model::DiffusionPlanner make_network(const TrainConfig& cfg, const model::ModelConfig& mcfg,
                                     bool resume) {
  model::DiffusionPlanner net(mcfg, cfg.seed);
  if (!cfg.init_weights.empty() && !resume) {
    const model::Checkpoint init = model::load_checkpoint(cfg.init_weights);
    // A model without route tokens may start a run with them: the options are additions.
    model::ModelConfig base = mcfg;
    const bool adds_route_tokens = mcfg.route_tokens && !init.config.route_tokens;
    if (adds_route_tokens) base.route_tokens = false;
    if (!(init.config == base))
      throw ConfigError(cfg.init_weights, "config",
                        "the checkpoint's model config differs from the run's (" + cfg.model + ")");
    model::StateDict weights = init.inference_weights();
    if (adds_route_tokens) {
      // The new parameters keep their initialisation; every loaded one must exist.
      model::StateDict own = model::state_dict(*net);
      for (auto& [key, value] : weights) own[key] = value;
      weights = std::move(own);
    }
    model::load_state_dict(*net, weights, cfg.init_weights);
  }
  return net;
}

// RUN/model.dpt: the EMA weights (the training weights without EMA) with the run's metadata.
void save_model(const fs::path& path, const TrainConfig& cfg, const model::ModelConfig& mcfg,
                const model::Normalization& norm, model::DiffusionPlanner& net, const ModelEma* ema,
                const RunState& st) {
  model::DiffusionPlanner ema_model(mcfg, 0);
  if (ema) {
    ema->copy_to(*ema_model);
  } else {
    model::load_state_dict(*ema_model, model::state_dict(*net), "training");
  }
  auto ck = model::Checkpoint::from_model(net, norm, &ema_model);
  ck.metadata["train_config"] = cfg.name;
  ck.metadata["step"] = std::to_string(st.step);
  ck.metadata["epoch"] = std::to_string(st.epoch);
  model::save_checkpoint(ck, path);
}

// The validation loss with the EMA weights (the training weights without EMA) and fixed noise
// (epoch -1 draws: every epoch sees the same).
double validation_loss(const TrainConfig& cfg, const model::ModelConfig& mcfg,
                       const model::Normalization& norm, model::DiffusionPlanner& net,
                       const ModelEma* ema,
                       const std::function<std::unique_ptr<SampleSource>()>& val_source,
                       const torch::Device& device) {
  model::DiffusionPlanner eval(mcfg, 0);
  if (ema) {
    ema->copy_to(*eval);
  } else {
    model::load_state_dict(*eval, model::state_dict(*net), "training");
  }
  eval->to(device);
  eval->eval();
  torch::NoGradGuard no_grad;
  auto src = val_source();
  const std::size_t n = std::min(src->size(), cfg.max_val_samples);
  double sum = 0.0;
  std::size_t batches = 0;
  const std::size_t vb = static_cast<std::size_t>(std::min(cfg.batch_size, 32));
  for (std::size_t i = 0; i + vb <= std::max(n, vb) && i < n; i += vb) {
    std::vector<features::FeatureSample> ss;
    std::vector<std::size_t> ids;
    for (std::size_t k = i; k < std::min(n, i + vb); ++k) {
      ss.push_back(src->get(k));
      ids.push_back(k);
    }
    TensorMap vbatch = collate(ss);
    recenter(vbatch);
    // Fixed draws (epoch -1): the validation loss of every epoch sees the same noise.
    const SampleDraws vd = draw(ids, cfg.seed + 1, -1, mcfg.predicted_agents(), mcfg.future_len);
    sum += batch_loss(eval, norm, std::move(vbatch), device, vd, cfg.alpha_planning)
               .loss.item<double>();
    ++batches;
  }
  return batches > 0 ? sum / static_cast<double>(batches) : std::nan("");
}

// The training samples and, when the split has any, the validation samples.
struct TrainData {
  std::function<std::unique_ptr<SampleSource>()> train, val;
  std::size_t n_train = 0;
};

TrainData open_data(const TrainConfig& cfg, bool report) {
  TrainData d;
  SourceOptions so;
  so.split = cfg.split;
  so.stride_steps = cfg.stride_steps;
  so.max_scenarios = cfg.max_scenarios;
  d.train = open_sample_source(cfg.data, so);
  d.n_train = d.train()->size();
  SourceOptions vo = so;
  vo.split = cfg.val_split;
  const std::string vdata = cfg.val_data.empty() ? cfg.data : cfg.val_data;
  try {
    d.val = open_sample_source(vdata, vo);
  } catch (const DataError& e) {
    if (report) std::fprintf(stderr, "train: no validation data (%s)\n", e.what());
  }
  return d;
}

// One optimiser step on a batch: augmentation, the loss (the neighbour term weighted by this
// rank's share of the valid neighbour points when distributed), backward, the all-reduce, the
// clip, AdamW and the EMA.
struct StepResult {
  diffusion::LossTerms terms;
  double grad_norm = 0.0;
};

StepResult optimisation_step(const TrainConfig& cfg, const model::ModelConfig& mcfg,
                             const model::Normalization& norm, model::DiffusionPlanner& net,
                             ModelEma* ema, torch::optim::AdamW& opt, DistributedContext& dist,
                             const torch::Device& device, Batch& batch, int epoch) {
  const SampleDraws draws =
      draw(batch.indices, cfg.seed, epoch, mcfg.predicted_agents(), mcfg.future_len);
  augment_and_recenter(batch.tensors, cfg.augmentation, draws.coin, draws.uniform);
  // Valid neighbour future points of this rank's share: the neighbour loss is a mean over
  // them, so ranks weight theirs by their share of the global count and the all-reduced
  // gradient is that of one process on the whole global batch.
  const auto nb_valid = batch.tensors.at("neighbor_agents_future")
                            .narrow(1, 0, mcfg.predicted_neighbor_num)
                            .ne(0)
                            .any(-1)
                            .sum()
                            .item<double>();
  StepResult out;
  out.terms = batch_loss(net, norm, std::move(batch.tensors), device, draws, cfg.alpha_planning);
  torch::Tensor objective = out.terms.loss;
  if (dist.distributed()) {
    const double global = dist.average(nb_valid) * dist.world_size();
    const double w = global > 0.0 ? nb_valid * dist.world_size() / global : 0.0;
    objective =
        out.terms.neighbor_prediction_loss * w + cfg.alpha_planning * out.terms.ego_planning_loss;
  }
  opt.zero_grad();
  objective.backward();
  dist.average_gradients(net->parameters());
  if (cfg.grad_clip > 0.0)
    out.grad_norm = torch::nn::utils::clip_grad_norm_(net->parameters(), cfg.grad_clip);
  opt.step();
  if (ema) ema->update(*net);
  return out;
}

// Whether a parameter belongs to a model extension (route tokens), not the official model.
bool extension_parameter(const std::string& key) {
  return key.find("route_token_proj.") != std::string::npos ||
         key.find(".route_norm.") != std::string::npos ||
         key.find(".route_attn.") != std::string::npos ||
         key.find(".route_gate") != std::string::npos;
}

// AdamW over the network; with extension_lr_scale != 1 the extensions' parameters form a second
// group (its learning rate is set with the first's, times the scale).
torch::optim::AdamW make_optimizer(const TrainConfig& cfg, model::DiffusionPlanner& net) {
  const auto options = torch::optim::AdamWOptions(cfg.lr).weight_decay(cfg.weight_decay);
  std::vector<torch::Tensor> official, extension;
  for (const auto& p : net->named_parameters())
    (extension_parameter(p.key()) ? extension : official).push_back(p.value());
  if (cfg.extension_lr_scale == 1.0 || extension.empty())
    return torch::optim::AdamW(net->parameters(), options);
  auto scaled = options;
  scaled.lr(cfg.lr * cfg.extension_lr_scale);
  std::vector<torch::optim::OptimizerParamGroup> groups;
  groups.emplace_back(official, std::make_unique<torch::optim::AdamWOptions>(options));
  groups.emplace_back(extension, std::make_unique<torch::optim::AdamWOptions>(scaled));
  return torch::optim::AdamW(std::move(groups), options);
}

// A peer that dies makes the collectives time out with an error naming the rank, instead of
// hanging (validation runs on rank 0 while the others wait).
DistributedContext start_distributed(const TrainHooks& hooks) {
  if (!(hooks.dist_timeout_s > 0.0))
    throw ConfigError("settings", "dist_timeout_s", "must be a positive number of seconds");
  const std::chrono::milliseconds timeout(static_cast<std::int64_t>(hooks.dist_timeout_s * 1000.0));
  return DistributedContext::from_environment(timeout);
}

// The run's optimiser steps: every epoch's batches, or cfg.max_steps when fewer.
std::int64_t total_steps_for(const TrainConfig& cfg, std::size_t n_train) {
  const std::size_t per_epoch = n_train / static_cast<std::size_t>(cfg.batch_size);
  if (per_epoch == 0) {
    throw DataError(
        cfg.data, "",
        fmt::format("{} samples are fewer than one batch of {}", n_train, cfg.batch_size));
  }
  const auto all = static_cast<std::int64_t>(per_epoch) * cfg.epochs;
  return cfg.max_steps > 0 ? std::min<std::int64_t>(cfg.max_steps, all) : all;
}

// metrics.jsonl, written by rank 0 only.
class MetricsLog {
 public:
  MetricsLog(const fs::path& path, bool main) : main_(main) {
    if (main_) out_.open(path, std::ios::app);
  }
  void operator()(const json& j) {
    if (!main_) return;
    out_ << j.dump() << '\n';
    out_.flush();
  }

 private:
  bool main_;
  std::ofstream out_;
};

// What the optimisation loop works on.
struct Loop {
  const TrainConfig& cfg;
  const model::ModelConfig& mcfg;
  const model::Normalization& norm;
  model::DiffusionPlanner& net;
  ModelEma* ema;
  torch::optim::AdamW& opt;
  at::Generator& drop_gen;
  DistributedContext& dist;
  const torch::Device& device;
  const fs::path& run;
  RunState& st;
  MetricsLog& log;
  ProgressLine& progress;
  TrainResult& result;
  const TrainHooks& hooks;
  std::chrono::steady_clock::time_point t_start;
  std::int64_t total_steps;
};

// Writes the training state and model.dpt on every rank's barrier. The state last written
// (epoch, batch, step) is not written again: the end of the last epoch and the end of the run
// are the same state, written once.
class Checkpointer {
 public:
  explicit Checkpointer(const Loop& loop) : loop_(loop) {}
  void operator()() {
    const RunState& st = loop_.st;
    const std::array<std::int64_t, 3> now{st.epoch, static_cast<std::int64_t>(st.batch_in_epoch),
                                          st.step};
    if (now == saved_) return;
    saved_ = now;
    loop_.dist.barrier();
    if (loop_.dist.is_main()) {
      save_state(loop_.run / "checkpoints" / "state.pt", st, loop_.net, loop_.ema, loop_.opt,
                 loop_.drop_gen);
      save_model(loop_.run / "model.dpt", loop_.cfg, loop_.mcfg, loop_.norm, loop_.net, loop_.ema,
                 st);
    }
    loop_.dist.barrier();
  }

 private:
  const Loop& loop_;
  std::array<std::int64_t, 3> saved_{-1, -1, -1};
};

// The losses and samples since the last metrics line.
struct LossWindow {
  double loss = 0.0;
  std::int64_t steps = 0;
  std::size_t samples = 0;
  std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();

  double samples_per_second() const {
    const double s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return s > 0 ? static_cast<double>(samples) / s : 0.0;
  }
  void reset() {
    loss = 0.0;
    steps = 0;
    samples = 0;
    start = std::chrono::steady_clock::now();
  }
};

// One epoch's batches (from where a resumed run stopped); returns whether the run ends here
// (the last step, or a hook asking to stop).
bool train_batches(Loop& c, Checkpointer& checkpoint, LossWindow& window, DataLoader& loader,
                   double lr) {
  RunState& st = c.st;
  while (auto batch = loader.next()) {
    const StepResult step = optimisation_step(c.cfg, c.mcfg, c.norm, c.net, c.ema, c.opt, c.dist,
                                              c.device, *batch, st.epoch);
    const auto& terms = step.terms;
    ++st.step;
    ++st.batch_in_epoch;
    const auto loss = terms.loss.item<double>();
    if (!std::isfinite(loss))
      throw Error(fmt::format("training diverged: loss {} at step {}", loss, st.step));
    window.loss += loss;
    ++window.steps;
    window.samples += static_cast<std::size_t>(c.cfg.batch_size);
    c.result.last_loss = loss;
    const double rate = window.samples_per_second();
    c.progress.advance(1, fmt::format("epoch {} loss {:.4f} {:.1f} samples/s lr {:.2e}", st.epoch,
                                      loss, rate, lr));
    if (st.step % c.cfg.log_every == 0) {
      const double mean_loss = c.dist.average(window.loss / static_cast<double>(window.steps));
      c.log(
          {{"step", st.step},
           {"epoch", st.epoch},
           {"loss", mean_loss},
           {"ego_loss", terms.ego_planning_loss.item<double>()},
           {"neighbor_loss", terms.neighbor_prediction_loss.item<double>()},
           {"grad_norm", step.grad_norm},
           {"lr", lr},
           {"samples_per_s", rate},
           {"elapsed_s",
            std::chrono::duration<double>(std::chrono::steady_clock::now() - c.t_start).count()}});
      c.result.samples_per_second = rate;
      window.reset();
    }
    if (st.step % c.cfg.checkpoint_every == 0) checkpoint();
    const bool hook_stops = c.hooks.on_step && !c.hooks.on_step(st.step, loss);
    if (st.step >= c.total_steps || hook_stops) return true;
  }
  return false;
}

// The end of an epoch: the validation loss with the EMA weights and fixed noise, logged, and a
// checkpoint.
void end_epoch(Loop& c, Checkpointer& checkpoint, const TrainData& data, double lr) {
  double val_loss = std::nan("");
  if (data.val && c.dist.is_main()) {
    val_loss = validation_loss(c.cfg, c.mcfg, c.norm, c.net, c.ema, data.val, c.device);
    c.result.last_val_loss = val_loss;
  }
  c.log({{"event", "epoch"},
         {"step", c.st.step},
         {"epoch", c.st.epoch},
         {"val_loss", std::isfinite(val_loss) ? json(val_loss) : json(nullptr)},
         {"lr", lr}});
  ++c.st.epoch;
  c.st.batch_in_epoch = 0;
  c.result.epochs_completed = c.st.epoch;
  checkpoint();
}

}  // namespace

TrainResult train(const TrainConfig& cfg, const fs::path& run, bool resume,
                  const TrainHooks& hooks) {
  cfg.validate();
  const auto t_start = std::chrono::steady_clock::now();
  DistributedContext dist = start_distributed(hooks);
  const torch::Device device(cfg.device);
  torch::set_num_threads(cfg.threads);
  detail::install_caching_cpu_allocator();
  const fs::path metrics_path = run / "metrics.jsonl";
  if (dist.is_main()) prepare_run_dir(cfg, run, resume);
  dist.barrier();

  const model::ModelConfig mcfg = model_config(cfg);
  model::Normalization norm = model::Normalization::official();
  norm.state.per_step = cfg.output_normalization == "per-step";
  // Seeds per the official code: 3407 + rank for the stochastic parts; the same weights everywhere.
  model::DiffusionPlanner net = make_network(cfg, mcfg, resume);
  net->to(device);
  net->train();
  at::Generator drop_gen =
      model::make_generator(cfg.seed * 3 + 3 + static_cast<std::uint64_t>(dist.rank()));
  net->set_dropout_generator(drop_gen);
  std::unique_ptr<ModelEma> ema =
      cfg.ema ? std::make_unique<ModelEma>(*net, cfg.ema_decay) : nullptr;
  torch::optim::AdamW opt = make_optimizer(cfg, net);
  RunState st;
  if (resume) st = load_state(run / "checkpoints" / "state.pt", net, ema.get(), opt, drop_gen);
  if (dist.is_main() && resume) truncate_metrics(metrics_path, st.step);

  const TrainData data = open_data(cfg, dist.is_main() && !hooks.quiet);
  const std::int64_t total_steps = total_steps_for(cfg, data.n_train);
  const WarmupSchedule schedule{cfg.lr, cfg.warmup_epochs};
  MetricsLog log(metrics_path, dist.is_main());
  if (dist.is_main() && !resume) {
    log({{"event", "start"},
         {"step", 0},
         {"train_samples", data.n_train},
         {"batches_per_epoch", data.n_train / static_cast<std::size_t>(cfg.batch_size)},
         {"parameters", net->parameter_count()},
         {"world_size", dist.world_size()}});
  }

  ProgressLine progress("train " + cfg.name, static_cast<std::size_t>(total_steps));
  progress.set_quiet(hooks.quiet || !dist.is_main());
  progress.skip(static_cast<std::size_t>(st.step));
  TrainResult result;
  Loop loop{cfg, mcfg, norm, net,      ema.get(), opt,   drop_gen, dist,       device,
            run, st,   log,  progress, result,    hooks, t_start,  total_steps};
  Checkpointer checkpoint(loop);
  LossWindow window;
  bool stop = st.step >= total_steps;
  while (!stop && st.epoch < cfg.epochs) {
    const double lr = schedule.at_epoch(st.epoch);
    for (std::size_t g = 0; g < opt.param_groups().size(); ++g) {
      static_cast<torch::optim::AdamWOptions&>(opt.param_groups()[g].options())
          .lr(g == 0 ? lr : lr * cfg.extension_lr_scale);
    }
    DataLoader loader(data.train, epoch_order(data.n_train, cfg.seed, st.epoch),
                      static_cast<std::size_t>(cfg.batch_size), cfg.workers, dist.rank(),
                      dist.world_size(), st.batch_in_epoch);
    stop = train_batches(loop, checkpoint, window, loader, lr);
    if (stop && st.batch_in_epoch < loader.num_batches()) break;
    end_epoch(loop, checkpoint, data, lr);
  }
  checkpoint();
  progress.finish();
  result.steps = st.step;
  result.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  result.model = run / "model.dpt";
  log({{"event", "end"}, {"step", st.step}, {"seconds", result.seconds}});
  return result;
}

}  // namespace dplan::train

// dplan train --data STORE|NPZ_DIR [--split train] --config NAME|FILE.json --out RUN [--resume]
//             [--device cpu|cuda]: the official training recipe in C++.
#include <fmt/format.h>

#include <cmath>
#include <iostream>

#include "commands.hpp"
#include "dplan/train/trainer.hpp"
#include "training_env.hpp"

namespace dplan::cli {

namespace {

struct TrainCliOptions {
  std::string data;
  std::string split;
  std::string config = "cpu";
  std::string out;
  bool resume = false;
  std::string device;
  int epochs = 0;
  std::int64_t max_steps = -1;
  int batch_size = 0;
  int threads = 0;
  int workers = 0;
  double lr = 0.0;
  std::string model;
  std::string val_data;
  std::string init_weights;
  std::string output_normalization;
  std::string val_split;
  std::size_t max_scenarios = 0;
  std::int64_t checkpoint_every = 0;
  std::uint64_t seed = 0;
  bool no_augmentation = false;
  bool no_interpolation = false;
  bool no_dropout = false;
  bool no_ema = false;
  int predicted_neighbors = -1;
  bool ego_state_input = false;
  bool route_tokens = false;
  double extension_lr_scale = 0.0;
  bool quiet = false;
  int nproc = 1;
};

int run_train(const TrainCliOptions& o) {
  apply_training_environment();
  // N ranks of this same command, one thread each unless --threads says.
  if (o.nproc > 1)
    return relaunch_as_ranks(o.nproc, o.threads > 0 ? std::vector<std::string>{}
                                                    : std::vector<std::string>{"--threads", "1"});
  train::TrainConfig cfg = o.config.size() > 5 && o.config.substr(o.config.size() - 5) == ".json"
                               ? train::TrainConfig::load(o.config)
                               : train::TrainConfig::named(o.config);
  if (!o.data.empty()) cfg.data = o.data;
  if (!o.split.empty()) cfg.split = o.split;
  if (!o.device.empty()) cfg.device = o.device;
  if (o.epochs > 0) cfg.epochs = o.epochs;
  if (o.max_steps >= 0) cfg.max_steps = o.max_steps;
  if (o.batch_size > 0) cfg.batch_size = o.batch_size;
  if (o.threads > 0) cfg.threads = o.threads;
  if (o.workers > 0) cfg.workers = o.workers;
  if (o.lr > 0.0) cfg.lr = o.lr;
  if (!o.model.empty()) cfg.model = o.model;
  if (!o.val_data.empty()) cfg.val_data = o.val_data;
  if (!o.init_weights.empty()) cfg.init_weights = o.init_weights;
  if (!o.output_normalization.empty()) cfg.output_normalization = o.output_normalization;
  if (!o.val_split.empty()) cfg.val_split = o.val_split;
  if (o.max_scenarios > 0) cfg.max_scenarios = o.max_scenarios;
  if (o.checkpoint_every > 0) cfg.checkpoint_every = o.checkpoint_every;
  if (o.seed > 0) cfg.seed = o.seed;
  if (o.no_augmentation) cfg.augmentation.enabled = false;
  if (o.no_interpolation) cfg.augmentation.interpolate = false;
  if (o.no_dropout) cfg.dropout = false;
  if (o.no_ema) cfg.ema = false;
  if (o.predicted_neighbors >= 0) cfg.predicted_neighbors = o.predicted_neighbors;
  if (o.ego_state_input) cfg.ego_state_input = true;
  if (o.route_tokens) cfg.route_tokens = true;
  if (o.extension_lr_scale > 0.0) cfg.extension_lr_scale = o.extension_lr_scale;
  train::TrainHooks hooks;
  hooks.quiet = o.quiet;
  apply_dist_timeout(hooks);
  const auto r = train::train(cfg, o.out, o.resume, hooks);
  if (!o.quiet) {
    const std::string val = std::isfinite(r.last_val_loss)
                                ? fmt::format("validation loss {:.4f}", r.last_val_loss)
                                : std::string("no validation loss (no val data or no epoch ended)");
    std::cout << fmt::format(
        "trained {} steps ({} epochs) in {:.1f} s; last loss {:.4f}, {}\n"
        "model (EMA weights): {}\n",
        r.steps, r.epochs_completed, r.seconds, r.last_loss, val, r.model.string());
  }
  return kOk;
}

void register_train(CLI::App& app, Action& action) {
  auto o = std::make_shared<TrainCliOptions>();
  auto* cmd = app.add_subcommand(
      "train", "Train Diffusion Planner with the official recipe (resumable, data-parallel)");
  cmd->add_option("--data", o->data, "Scenario store or directory of official-layout .npz samples")
      ->required();
  cmd->add_option("--split", o->split, "Training split of the store (default train)");
  cmd->add_option("--config", o->config, "Named config (paper, cpu, tiny) or a JSON file")
      ->default_val("cpu");
  cmd->add_option("--out", o->out,
                  "Run directory (config.json, metrics.jsonl, checkpoints/, model.dpt)")
      ->required();
  cmd->add_flag("--resume", o->resume, "Continue the run in --out exactly where it stopped");
  cmd->add_option("--device", o->device, "cpu or cuda[:N]");
  cmd->add_option("--epochs", o->epochs, "Override the config's epochs");
  cmd->add_option("--max-steps", o->max_steps, "Stop after this many optimiser steps");
  cmd->add_option("--batch-size", o->batch_size, "Global batch size");
  cmd->add_option("--threads", o->threads, "Intra-op threads per process");
  cmd->add_option("--workers", o->workers, "Feature-building threads");
  cmd->add_option("--lr", o->lr, "Base learning rate");
  cmd->add_option("--model", o->model, "Model config (paper, small, tiny)");
  cmd->add_option(
      "--init-weights", o->init_weights,
      "Start from this checkpoint's weights (its EMA copy when it has one), not random");
  cmd->add_option("--output-normalization", o->output_normalization,
                  "official ((x - 10) / 20 at every step) or per-step (displacements from the "
                  "current state, scaled per step; docs/training.md)")
      ->check(CLI::IsMember({"official", "per-step"}));
  cmd->add_option("--val-data", o->val_data,
                  "Validation store or .npz directory (default: the training store)");
  cmd->add_option("--val-split", o->val_split, "Validation split (default val)");
  cmd->add_option("--max-scenarios", o->max_scenarios,
                  "Use at most this many scenarios of the split");
  cmd->add_option("--checkpoint-every", o->checkpoint_every, "Steps between checkpoints");
  cmd->add_option("--seed", o->seed, "Random seed (default 3407)");
  cmd->add_flag("--no-augmentation", o->no_augmentation, "Ablation: no state perturbation");
  cmd->add_flag("--no-interpolation", o->no_interpolation,
                "Ablation: perturb without the quintic reconnection");
  cmd->add_flag("--no-dropout", o->no_dropout, "Ablation: no dropout / DropPath");
  cmd->add_flag("--no-ema", o->no_ema, "Plan with the raw weights instead of the EMA");
  cmd->add_option("--predicted-neighbors", o->predicted_neighbors,
                  "Ablation: jointly denoised neighbours (default 10)");
  cmd->add_flag(
      "--ego-state-input", o->ego_state_input,
      "Ablation: the ego's velocity, acceleration, steering and yaw rate as a model input");
  cmd->add_flag("--route-tokens", o->route_tokens,
                "Option: the DiT attends to the route lanes as tokens (gated, zero-initialised; "
                "--init-weights may name a model without them)");
  cmd->add_option("--extension-lr-scale", o->extension_lr_scale,
                  "Learning rate of the extensions' parameters (route tokens) relative to --lr "
                  "(default 1)")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("-q,--quiet", o->quiet, "No progress line");
  cmd->add_option("--nproc", o->nproc,
                  "Data-parallel ranks on this machine (c10d Gloo over the loopback, one thread "
                  "each unless --threads); --batch-size stays the global batch")
      ->check(CLI::PositiveNumber);
  cmd->callback([o, &action] { action = [o] { return run_train(*o); }; });
}

const CommandRegistrar kRegisterTrain(70, register_train);

}  // namespace

}  // namespace dplan::cli

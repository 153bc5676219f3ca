// dplan aggregate --store STORE --init-model M.dpt --out RUN [--logged NPZ_DIR] [--resume]:
// data-aggregation rounds (DAgger) for the Diffusion Planner, labelled by PDM-Closed
// (docs/training.md, "Learning on the planner's own states").
#include <fmt/format.h>

#include <fstream>
#include <iostream>
#include <sstream>

#include "commands.hpp"
#include "dplan/aggregate/rounds.hpp"
#include "dplan/core/error.hpp"
#include "training_env.hpp"

namespace dplan::cli {

namespace {

struct AggregateCliOptions {
  std::string config;  // AggregateConfig JSON (flags override it)
  aggregate::AggregateConfig cfg;
  std::string out;
  bool resume = false;
  bool quiet = false;
  std::string betas;
  std::string modes;
};

// A comma-separated list of numbers; an item that is not one throws naming `field`.
std::vector<double> split_numbers(const std::string& s, const char* field) {
  std::vector<double> out;
  for (const std::string& item : split_commas(s)) {
    try {
      std::size_t used = 0;
      out.push_back(std::stod(item, &used));
      if (used != item.size()) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      throw ConfigError("command line", field, "'" + item + "' is not a number");
    }
  }
  return out;
}

int run_aggregate(const AggregateCliOptions& o, CLI::App* cmd) {
  apply_training_environment();
  aggregate::AggregateConfig cfg;
  if (!o.config.empty()) {
    std::ifstream in(o.config);
    if (!in) throw ConfigError(o.config, "", "cannot be read");
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    cfg = aggregate::AggregateConfig::from_json(text, o.config);
  }
  // Flags given on the command line override the file.
  auto given = [&](const char* name) { return cmd->count(name) > 0; };
  if (given("--store")) cfg.store = o.cfg.store;
  if (given("--train-split")) cfg.train_split = o.cfg.train_split;
  if (given("--val-split")) cfg.val_split = o.cfg.val_split;
  if (given("--logged")) cfg.logged = o.cfg.logged;
  if (given("--init-model")) cfg.init_model = o.cfg.init_model;
  if (given("--train-config")) cfg.train_config = o.cfg.train_config;
  if (given("--val-data")) cfg.val_data = o.cfg.val_data;
  if (given("--output-normalization")) cfg.output_normalization = o.cfg.output_normalization;
  if (given("--learner")) cfg.learner = o.cfg.learner;
  if (given("--rounds")) cfg.rounds = o.cfg.rounds;
  if (given("--betas")) cfg.betas = split_numbers(o.betas, "--betas");
  if (given("--modes")) cfg.modes = split_commas(o.modes);
  if (given("--scenarios-per-round")) cfg.scenarios_per_round = o.cfg.scenarios_per_round;
  if (given("--perturbed-share")) cfg.perturbed_share = o.cfg.perturbed_share;
  if (given("--failure-weight")) cfg.failure_weight = o.cfg.failure_weight;
  if (given("--max-duration")) cfg.max_duration_s = o.cfg.max_duration_s;
  if (given("--steps-per-round")) cfg.steps_per_round = o.cfg.steps_per_round;
  if (given("--val-per-type")) cfg.val_per_type = o.cfg.val_per_type;
  if (given("--jobs")) cfg.jobs = o.cfg.jobs;
  if (given("--seed")) cfg.seed = o.cfg.seed;
  aggregate::RoundHooks hooks;
  hooks.quiet = o.quiet;
  (void)aggregate::run_rounds(cfg, o.out, o.resume, hooks);
  return kOk;
}

void register_aggregate(CLI::App& app, Action& action) {
  auto o = std::make_shared<AggregateCliOptions>();
  auto* cmd = app.add_subcommand(
      "aggregate",
      "Data-aggregation rounds: roll the model out, label its states with PDM-Closed, train on");
  cmd->add_option("--config", o->config, "An aggregation config (RUN/aggregate.json layout)");
  cmd->add_option("--store", o->cfg.store, "Scenario store with the training and val splits");
  cmd->add_option("--train-split", o->cfg.train_split, "Split the rollouts come from (train)");
  cmd->add_option("--val-split", o->cfg.val_split,
                  "Split of the closed-loop mini-benchmark that chooses the model (val)");
  cmd->add_option(
      "--logged", o->cfg.logged,
      "An .npz directory of logged samples (dplan features build) in every round's mix");
  cmd->add_option("--init-model", o->cfg.init_model, "The checkpoint round 1 starts from");
  cmd->add_option("--train-config", o->cfg.train_config,
                  "The training recipe: a config name or JSON (e.g. models/train_world.json)");
  cmd->add_option("--val-data", o->cfg.val_data, "An .npz directory for the validation loss");
  cmd->add_option("--output-normalization", o->cfg.output_normalization,
                  "official or per-step: overrides the recipe's (docs/training.md)")
      ->check(CLI::IsMember({"official", "per-step"}));
  cmd->add_option("--learner", o->cfg.learner,
                  "diffusion (the current model drives) or log-replay (teacher labels on the "
                  "logged states)")
      ->check(CLI::IsMember({"diffusion", "log-replay"}));
  cmd->add_option("--rounds", o->cfg.rounds, "Rounds to run (a resume may add rounds)");
  cmd->add_option("--betas", o->betas,
                  "Comma-separated probability per round that the teacher drives (the last "
                  "repeats; default 1,0.5,0)");
  cmd->add_option("--modes", o->modes, "Comma-separated modes (default non-reactive,reactive)");
  cmd->add_option("--scenarios-per-round", o->cfg.scenarios_per_round,
                  "Training scenarios rolled out per round, each in every mode");
  cmd->add_option("--perturbed-share", o->cfg.perturbed_share,
                  "Share of rollouts that start from a perturbed ego state");
  cmd->add_option("--failure-weight", o->cfg.failure_weight,
                  "How often a state in the 3 s before a failure counts");
  cmd->add_option("--max-duration", o->cfg.max_duration_s, "Rollout length cap, s");
  cmd->add_option("--steps-per-round", o->cfg.steps_per_round, "Optimiser steps per round");
  cmd->add_option("--val-per-type", o->cfg.val_per_type,
                  "Val mini-benchmark: scenarios per scenario type");
  cmd->add_option("--jobs,-j", o->cfg.jobs, "Rollouts and val simulations in parallel");
  cmd->add_option("--seed", o->cfg.seed, "Seed of the scenario draw, mixing and perturbations");
  cmd->add_option("--out", o->out, "Run directory (resumable)")->required();
  cmd->add_flag("--resume", o->resume, "Continue the run in --out");
  cmd->add_flag("-q,--quiet", o->quiet, "No progress lines");
  cmd->callback([o, cmd, &action] { action = [o, cmd] { return run_aggregate(*o, cmd); }; });
}

const CommandRegistrar kRegisterAggregate(72, register_aggregate);

}  // namespace

}  // namespace dplan::cli

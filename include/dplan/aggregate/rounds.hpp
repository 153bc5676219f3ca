// Data-aggregation rounds (`dplan aggregate`): each round rolls the current model out on
// training scenarios in both modes (beta-mixed with the teacher, some from perturbed starts),
// labels the visited states with PDM-Closed (teacher.hpp), adds them to every earlier round's
// samples and the logged ones, trains on from the current weights, and scores the result on a
// small closed-loop benchmark of the val split. bench14 is never read.
//
//   AggregateConfig cfg;  cfg.store = "world.db";  cfg.init_model = "models/dplan-world.dpt";
//   run_rounds(cfg, "runs/dagger", /*resume=*/true);
//   // runs/dagger/aggregate.json, round_1/{rollouts,data,index.json,mix.json,train,model.dpt,
//   //   val,round.json}, ..., best.json, best.dpt
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "dplan/scenario/store.hpp"

namespace dplan::aggregate {

struct AggregateConfig {
  std::string store;  ///< scenario store with the training and val splits
  std::string train_split = "train";
  std::string val_split = "val";     ///< the mini-benchmark that chooses (never bench14)
  std::string logged;                ///< .npz directory of logged samples in every round's mix
  std::string init_model;            ///< the weights round 1 rolls out and trains on from
  std::string train_config = "cpu";  ///< a TrainConfig name or JSON file (the recipe)
  std::string val_data;              ///< .npz directory for the trainer's validation loss
  /// Overrides the recipe's output normalisation ("official" or "per-step"; "" = the recipe's).
  std::string output_normalization;
  /// Who drives the rollouts besides the teacher: "diffusion" (the current model) or
  /// "log-replay" (the logged states, teacher-labelled: round 0's label comparison).
  std::string learner = "diffusion";
  int rounds = 3;
  std::vector<double> betas = {1.0, 0.5, 0.0};  ///< per round (the last repeats)
  std::size_t scenarios_per_round = 64;         ///< training scenarios, each in every mode
  std::vector<std::string> modes = {"non-reactive", "reactive"};
  double perturbed_share = 0.25;     ///< rollouts that start from a perturbed ego state
  double perturb_lateral_m = 1.0;    ///< uniform in +-this
  double perturb_heading_rad = 0.2;  ///< uniform in +-this
  double perturb_speed_mps = 1.5;    ///< uniform in +-this
  std::size_t record_every = 5;      ///< iterations between recorded states (0.5 s)
  double failure_window_s = 3.0;
  int failure_weight = 3;
  double max_duration_s = 0.0;         ///< rollout length cap (0: the whole scenario)
  std::int64_t steps_per_round = 600;  ///< optimiser steps per round
  std::size_t val_per_type = 3;        ///< val mini-benchmark: scenarios per scenario type
  int jobs = 1;
  std::uint64_t seed = 0;

  /// Throws dplan::ConfigError naming the field (a val split named like a benchmark among them).
  void validate() const;
  std::string to_json() const;
  static AggregateConfig from_json(const std::string& text, const std::string& origin);
};

/// The val mini-benchmark: per scenario type, the first `per_type` scenarios of `split` in the
/// order of a hash of their ids (spread over the split's networks; a scenario counted once). Throws
/// dplan::ConfigError for a benchmark split ("bench14", "test"), dplan::DataError when the split is
/// empty.
std::vector<scenario::StoreEntry> val_selection(const std::string& store, const std::string& split,
                                                std::size_t per_type);

struct RoundHooks {
  bool quiet = false;
  /// Called after each rollout is written (round, rollouts done); return false to stop (tests
  /// simulate a kill with it). Rounds stop with dplan::Error("stopped by hook").
  std::function<bool(int, std::size_t)> on_rollout;
};

/// Runs the rounds into `run_dir`, resuming what is there (finished rollouts, the training run,
/// finished val runs) when `resume`; without it the directory must not hold a run. Returns the
/// best round by val CLS (the mean over modes; 0 = the initial model).
int run_rounds(const AggregateConfig& cfg, const std::filesystem::path& run_dir, bool resume,
               const RoundHooks& hooks = {});

}  // namespace dplan::aggregate

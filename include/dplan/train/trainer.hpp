// `dplan train`: the official recipe (AdamW 5e-4 / wd 0.01, 5 warm-up epochs then constant,
// gradient clipping at 5, EMA 0.999, dropout and DropPath, StatePerturbation, loss = neighbour
// prediction + ego planning), resumable exactly, data-parallel over c10d.
//
//   TrainConfig cfg = TrainConfig::named("cpu");  cfg.data = "world.db";
//   TrainResult r = train(cfg, "runs/cpu", /*resume=*/false);
//   // runs/cpu: config.json, metrics.jsonl, checkpoints/state.pt, model.dpt (EMA weights)
#pragma once

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>

#include "dplan/train/config.hpp"

namespace dplan::train {

struct TrainResult {
  std::int64_t steps = 0;
  int epochs_completed = 0;
  double last_loss = 0.0;
  double last_val_loss = std::nan("");  ///< NaN: no validation ran (no val data, or no epoch ended)
  double samples_per_second = 0.0;
  double seconds = 0.0;
  std::filesystem::path model;  ///< RUN/model.dpt
};

struct TrainHooks {
  bool quiet = false;  ///< no progress line
  /// Distributed runs: a collective waiting longer than this fails naming the rank (a dead
  /// peer) instead of hanging. The CLI maps DPLAN_DIST_TIMEOUT_S onto it.
  double dist_timeout_s = 300.0;
  /// Called after every optimiser step with (step, loss); return false to stop (tests).
  std::function<bool(std::int64_t, double)> on_step;
};

/// Trains into `run_dir`. With `resume`, continues from RUN/checkpoints/state.pt exactly where it
/// stopped (weights, EMA, optimiser, schedule, random state, data order); the config must be the
/// one in RUN/config.json. Checkpoints are written atomically (temporary file, fsync, rename).
/// Distributed when WORLD_SIZE > 1 (see distributed.hpp); rank 0 writes the run directory.
/// The training step's CPU buffer cache (docs/training.md, "Speed"): at most `mb` MiB of freed
/// buffers kept for reuse; 0 turns the cache off; a negative value, the default (half the
/// physical memory). Takes effect if set before the first training step of the process.
void set_cpu_cache_limit_mb(std::int64_t mb);

TrainResult train(const TrainConfig& cfg, const std::filesystem::path& run_dir, bool resume,
                  const TrainHooks& hooks = {});

}  // namespace dplan::train

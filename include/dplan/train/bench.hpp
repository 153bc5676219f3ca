// `dplan bench train`: samples per second of the full training step (augmentation, forward,
// backward, clipping, AdamW, EMA) on synthetic batches, against the machine's GEMM ceiling
// measured in the same run.
//
//   TrainBenchResult r = bench_train(TrainConfig::named("cpu"), TrainBenchOptions{});
//   r.samples_per_s;  r.ceiling_samples_per_s;  // ratio = r.samples_per_s /
//   r.ceiling_samples_per_s
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "dplan/train/config.hpp"

namespace dplan::train {

struct TrainBenchOptions {
  int threads = 1;     ///< intra-op and BLAS threads
  int batch_size = 0;  ///< 0: the config's
  int steps = 8;       ///< timed steps
  int warmup = 2;      ///< untimed steps first
  std::uint64_t seed = 0;
  bool profile = false;  ///< also profile `profile_steps` steps (TrainBenchResult::profile)
  int profile_steps = 2;
  void validate() const;
};

/// One row of a profile: milliseconds and calls per training step.
struct ProfileRow {
  std::string name;
  double ms = 0.0;
  double calls = 0.0;
  double gflops = 0.0;  ///< the rate reached (gemms only)
};

/// Where a training step's time goes (`dplan bench train --profile`), per step:
/// - phases: data, forward (model and loss), backward, clip, AdamW, EMA (median wall times of
///   the timed steps);
/// - scopes: the model's modules, the loss and the backward pass (inclusive wall time; a
///   block's row sums its calls), and backward_nodes: the autograd functions, both timed
///   through a callback on those scopes alone, so they carry almost no overhead;
/// - forward_ops: ATen operators called outside any other operator in the forward pass, and
///   scope_ops: the same per innermost module scope ("dplan/decoder/dit_block aten::matmul"),
///   from further steps under libtorch's profiler, whose overhead inflates short operators
///   (profiled_step_ms against the median step says by how much);
/// - gemms: the matrix products (aten::mm, aten::addmm; forward and backward) by operand
///   shapes, with the GFLOP/s each reaches, from further steps.
struct TrainProfile {
  std::vector<ProfileRow> phases, scopes, forward_ops, scope_ops, backward_nodes, gemms;
  double profiled_step_ms = 0.0;
};

struct TrainBenchResult {
  std::string config;
  std::string model;
  std::int64_t parameters = 0;
  int batch_size = 0;  ///< global: split over the ranks
  int threads = 1;     ///< per rank
  int ranks = 1;       ///< data-parallel ranks (WORLD_SIZE)
  int rank = 0;        ///< this process's
  int steps = 0;
  double median_step_ms = 0.0;
  double p90_step_ms = 0.0;
  double samples_per_s = 0.0;  ///< batch / median step
  double forward_ms = 0.0;     ///< medians of the phases
  double backward_ms = 0.0;
  double optimizer_ms = 0.0;  ///< clipping + AdamW + EMA
  double data_ms = 0.0;       ///< augmentation + re-centring + normalisation of the batch
  double allreduce_ms = 0.0;  ///< the gradients' all-reduce (ranks > 1)
  double step_flops = 0.0;    ///< matrix-multiply operations of a step (3x the forward's)
  double gemm_gflops = 0.0;   ///< model::blas_gemm_rate now, `threads` threads, summed over ranks
  double floor_ms = 0.0;      ///< step_flops / gemm rate
  double ceiling_samples_per_s = 0.0;
  TrainProfile profile;  ///< filled when TrainBenchOptions::profile
};

TrainBenchResult bench_train(const TrainConfig& config, const TrainBenchOptions& options);

}  // namespace dplan::train

// Floating-point operation count of one plan as dplan computes it: 2*m*n*k for every matrix
// product (linears, attention scores and mixing), after the skips (invalid agents and lanes,
// padded fusion tokens computed once, missing neighbours, the fc2-after-mean) and the caching
// (route encoding, cross-attention keys and values, adaLN inputs) of dplan/model/inference.hpp.
// Element-wise work (GELU, LayerNorm, softmax) is not counted.
//
//   SceneCounts n = count_scene(normalized_inputs, cfg);     // B == 1
//   PlanFlops f = plan_flops(cfg, n, /*samples=*/1, /*evaluations=*/11, /*skip=*/true);
//   f.total();                                               // about 3.2e9 for a full scene
#pragma once

#include <cstdint>

#include "dplan/model/config.hpp"
#include "dplan/model/inputs.hpp"

namespace dplan::model {

struct SceneCounts {
  std::int64_t agents = 0;     ///< valid neighbour histories (of 32)
  std::int64_t statics = 0;    ///< valid static objects (of 5)
  std::int64_t lanes = 0;      ///< valid lanes (of 70)
  std::int64_t neighbors = 0;  ///< predicted neighbours with a current state (of 10)
  bool route = true;           ///< the route is not empty
};

/// Counts of sample 0 of normalized (or raw: the zero tests are the same) inputs.
SceneCounts count_scene(const ModelInputs& inputs, const ModelConfig& cfg);

struct PlanFlops {
  double encoder = 0;   ///< encoders + fusion transformer
  double setup = 0;     ///< route encoder, cross K/V, timestep embeddings and adaLN
  double per_eval = 0;  ///< one DiT evaluation for all K samples
  std::int64_t evaluations = 0;
  double total() const { return encoder + setup + per_eval * static_cast<double>(evaluations); }
};

PlanFlops plan_flops(const ModelConfig& config, const SceneCounts& counts, std::int64_t samples,
                     std::int64_t evaluations, bool skip_missing_neighbors);

/// ATen's float32 BLAS on an n x n x n product (torch::mm_out) with the current intra-op
/// thread count, median of `reps` after 3 untimed, by wall time and by process CPU time: the
/// GEMM ceiling that `dplan bench plan` and `dplan bench train` measure in the same run.
struct GemmRate {
  double wall_gflops = 0.0;
  double cpu_gflops = 0.0;
};
GemmRate blas_gemm_rate(std::int64_t n = 512, int reps = 15);

/// The rate of the model's own linear (model::linear: the prepacked kernel where this CPU has
/// it, else ATen's BLAS) on an n x n x n product with the current intra-op thread count, in
/// GFLOP/s of process CPU time, median of `reps`. The model's compute floor on this machine is
/// flops / this rate (the BLAS rate understates what the CPU does with AVX-512).
double linear_gflops(std::int64_t n = 512, int reps = 15);

}  // namespace dplan::model

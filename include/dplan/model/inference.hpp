// One plan: the encoder once, then DPM-Solver++ over the DiT with everything that does not
// depend on (x_t, t) computed once (route encoding, cross-attention keys/values, the adaLN
// inputs of all 11 timesteps), K samples of one scene in one batch.
//
//   model->eval();
//   PlanOptions opt;                       // 10 steps, order 2, temperature 0.5, 1 sample
//   auto gen = make_generator(42);
//   PlanResult r = plan(model, normalization.state, normalized_inputs, opt, gen);
//   r.prediction;                          // [B*K, 11, 80, 4] metres, row 0 = ego plan
//
// Guidance (dplan::guidance) plugs in through PlanOptions::guidance: a hook that replaces the
// network's x0 estimate at each solver evaluation (see GuidanceStep).
#pragma once

#include <ATen/core/Generator.h>
#include <torch/types.h>

#include <functional>

#include "dplan/diffusion/dpm_solver.hpp"
#include "dplan/model/diffusion_planner.hpp"
#include "dplan/model/normalizer.hpp"

namespace dplan::model {

/// One solver evaluation as a guidance hook sees it.
struct GuidanceStep {
  torch::Tensor x_t;       ///< [B*K, P', 81, 4] normalized, the solver's current state
  double t = 0.0;          ///< diffusion time of this evaluation
  std::int64_t index = 0;  ///< evaluation index (0 .. steps)
  double alpha = 1.0;      ///< alpha(t) and sigma(t) of the VP-SDE
  double sigma = 0.0;
  std::int64_t batch = 1;    ///< B scenes ...
  std::int64_t samples = 1;  ///< ... times K samples: rows b*K + k
  torch::Tensor agent_rows;  ///< [P'] int64: which of the 11 agent rows x_t holds (row 0 = ego)
  const StateNormalizer* state = nullptr;
  /// The network's x0 estimate for a state like x_t (same shape). Autograd follows the
  /// caller's grad mode: under torch::AutoGradMode(true) it differentiates through the DiT.
  std::function<torch::Tensor(const torch::Tensor&)> denoise;
};

/// Returns the x0 estimate the solver uses at this evaluation, x_t's shape. Plain sampling is
/// `return step.denoise(step.x_t);`.
using GuidanceFn = std::function<torch::Tensor(const GuidanceStep&)>;

struct PlanOptions {
  diffusion::SamplerConfig sampler;
  std::int64_t samples = 1;  ///< K samples per scene, batched (rows b*K + k)
  /// Drop neighbours whose current state is missing from the denoised set (B == 1 only).
  /// They are masked as keys, so the ego plan and the other predictions do not depend on
  /// them; their rows come back as zeros. false: compute them as the official code does.
  bool skip_missing_neighbors = true;
  /// Run under torch::NoGradGuard (false when a caller needs autograd, e.g. guidance).
  bool no_grad = true;
  /// Guidance hook, called at every solver evaluation (empty: unguided). The hook enables
  /// autograd itself where it needs it, so no_grad may stay true.
  GuidanceFn guidance;

  void validate() const;
};

struct PlanResult {
  torch::Tensor prediction;  ///< [B*K, 11, 80, 4] (x, y, cos, sin), metres, ego rear-axle frame
  torch::Tensor x0;          ///< [B*K, 11, 81, 4] normalized, index 0 = current state
  torch::Tensor encoding;    ///< [B, 107, D]
  torch::Tensor agent_rows;  ///< [P'] int64: the agent rows that were denoised
};

/// Samples x_T noise [B*K, 11, 80, 4] from `generator` (on the CPU, then moved to the model's
/// device: the same seed gives the same noise on every device). The model must be in eval().
PlanResult plan(DiffusionPlanner& model, const StateNormalizer& state,
                const ModelInputs& normalized, const PlanOptions& options,
                at::Generator& generator);
/// With the standard-normal noise given: x_T = [current | temperature * noise].
PlanResult plan_with_noise(DiffusionPlanner& model, const StateNormalizer& state,
                           const ModelInputs& normalized, const PlanOptions& options,
                           const torch::Tensor& noise);

/// Tunes the C allocator (glibc) for repeated plans: tensors of any size up to 256 MiB come
/// from the heap, and freed memory is kept rather than handed back to the kernel. Otherwise
/// every plan maps its few-MB Mixer activations afresh and page-faults them in, which costs
/// about as much as the arithmetic. Process-wide and idempotent: call it once at start-up in a
/// process that plans repeatedly (dplan bench plan and dplan model probe do). The price is that
/// the resident memory stays at its peak. Returns false where it is not supported.
bool tune_allocator_for_inference();

}  // namespace dplan::model

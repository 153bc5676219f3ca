#include "dplan/model/inference.hpp"

#include <torch/torch.h>

#include <cmath>
#include <optional>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include "dplan/core/error.hpp"

namespace dplan::model {

void PlanOptions::validate() const {
  sampler.validate();
  if (samples < 1) throw ConfigError("", "plan.samples", "must be at least 1");
}

namespace {

// Repeats every batch row of the context K times (rows b*K + k).
DecoderContext repeat_context(const DecoderContext& ctx, std::int64_t k) {
  DecoderContext out;
  out.batch = ctx.batch * k;
  out.route_encoding = ctx.route_encoding.repeat_interleave(k, 0);
  for (const auto& kv : ctx.cross_kv)
    out.cross_kv.push_back({kv.k.repeat_interleave(k, 0), kv.v.repeat_interleave(k, 0)});
  out.self_mask = ctx.self_mask.repeat_interleave(k, 0);
  return out;
}

}  // namespace

PlanResult plan_with_noise(DiffusionPlanner& model, const StateNormalizer& state,
                           const ModelInputs& normalized, const PlanOptions& options,
                           const torch::Tensor& noise) {
  options.validate();
  TORCH_CHECK(!model->is_training(), "plan(): call model->eval() before sampling");
  std::optional<torch::NoGradGuard> guard;
  if (options.no_grad) guard.emplace();
  const auto& cfg = model->config();
  const auto b = normalized.batch(), k = options.samples, bk = b * k;
  const auto p = cfg.predicted_agents();
  TORCH_CHECK(noise.dim() == 4 && noise.size(0) == bk && noise.size(1) == p &&
                  noise.size(2) == cfg.future_len && noise.size(3) == 4,
              "plan(): noise must be [", bk, ", ", p, ", ", cfg.future_len, ", 4], got ",
              noise.sizes());
  const auto device = normalized.ego_current_state.device();

  PlanResult out;
  auto encoded = model->encode(normalized);
  out.encoding = encoded.encoding;
  auto current = model->current_states(normalized);         // [B, 11, 4]
  auto missing = model->neighbor_current_mask(normalized);  // [B, 10]

  // Agent rows to denoise.
  auto rows = torch::arange(p, torch::TensorOptions().dtype(torch::kLong).device(device));
  if (options.skip_missing_neighbors && b == 1) {
    auto keep = torch::cat({torch::ones({1}, missing.options()), missing[0].logical_not()});
    rows = keep.nonzero().squeeze(1);
  }
  out.agent_rows = rows;
  const auto pk = rows.size(0);
  auto kept_missing = missing.index_select(1, (rows.slice(0, 1) - 1));  // [B, P'-1]

  auto& dit = model->dit();
  auto ctx = dit->prepare(encoded.encoding, normalized.route_lanes, kept_missing,
                          normalized.ego_current_state);
  if (b > 1 && k > 1) ctx = repeat_context(ctx, k);

  const auto times = diffusion::evaluation_times(options.sampler);
  std::optional<Conditioning> all_steps;
  if (ctx.batch == 1) {
    // One adaLN batch for every timestep of the plan.
    auto t = torch::tensor(std::vector<float>(times.begin(), times.end()),
                           torch::TensorOptions().dtype(torch::kFloat).device(device));
    all_steps = dit->condition(ctx, t);
  }

  auto cur = current.repeat_interleave(k, 0).index_select(1, rows);  // [BK, P', 4]
  auto x_initial = diffusion::initial_state(cur, noise.to(device).index_select(1, rows),
                                            options.sampler.temperature);
  const auto out_dim = cfg.output_dim();
  auto denoiser = [&](const torch::Tensor& x, double t, std::int64_t i) {
    TORCH_CHECK(i < static_cast<std::int64_t>(times.size()) &&
                    std::abs(times[static_cast<std::size_t>(i)] - t) < 1e-12,
                "plan(): unexpected evaluation ", i, " at t = ", t);
    Conditioning cond =
        all_steps
            ? all_steps->row(i)
            : dit->condition(
                  ctx,
                  torch::full({1}, t, torch::TensorOptions().dtype(torch::kFloat).device(device)));
    auto denoise = [&, cond](const torch::Tensor& xt) {
      return dit->denoise(ctx, cond, xt.reshape({bk, pk, out_dim})).view(xt.sizes());
    };
    if (!options.guidance) return denoise(x);
    GuidanceStep step;
    step.x_t = x;
    step.t = t;
    step.index = i;
    step.alpha = options.sampler.sde.alpha(t);
    step.sigma = options.sampler.sde.sigma(t);
    step.batch = b;
    step.samples = k;
    step.agent_rows = rows;
    step.state = &state;
    step.denoise = denoise;
    auto guided = options.guidance(step);
    TORCH_CHECK(guided.sizes() == x.sizes(), "plan(): the guidance hook returned ", guided.sizes(),
                " for x_t ", x.sizes());
    return guided;
  };
  auto x0 = diffusion::dpm_solver_sample(denoiser, x_initial, options.sampler,
                                         diffusion::impose_current_states(cur));
  if (pk == p) {
    out.x0 = x0;
    out.prediction = state.inverse(x0).slice(2, 1);
  } else {
    out.x0 = torch::zeros({bk, p, cfg.state_len(), 4}, x0.options()).index_copy(1, rows, x0);
    auto metres = state.inverse(x0).slice(2, 1);
    out.prediction =
        torch::zeros({bk, p, cfg.future_len, 4}, x0.options()).index_copy(1, rows, metres);
  }
  return out;
}

PlanResult plan(DiffusionPlanner& model, const StateNormalizer& state,
                const ModelInputs& normalized, const PlanOptions& options,
                at::Generator& generator) {
  const auto& cfg = model->config();
  auto noise = torch::randn(
      {normalized.batch() * options.samples, cfg.predicted_agents(), cfg.future_len, 4}, generator,
      torch::TensorOptions().dtype(torch::kFloat));
  return plan_with_noise(model, state, normalized, options, noise);
}

bool tune_allocator_for_inference() {
#if defined(__GLIBC__)
  // A fixed mmap threshold also stops glibc's dynamic threshold from moving back down.
  const bool mmap_ok = mallopt(M_MMAP_THRESHOLD, 256 * 1024 * 1024) == 1;
  const bool trim_ok = mallopt(M_TRIM_THRESHOLD, 1024 * 1024 * 1024) == 1;
  return mmap_ok && trim_ok;
#else
  return false;
#endif
}

}  // namespace dplan::model

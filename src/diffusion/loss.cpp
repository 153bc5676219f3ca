#include "dplan/diffusion/loss.hpp"

#include <ATen/record_function.h>
#include <torch/torch.h>

namespace dplan::diffusion {

LossTerms diffusion_loss(const X0Model& model, const LossBatch& b, const VpSde& sde,
                         double alpha_planning) {
  TORCH_CHECK(b.future.dim() == 4 && b.future.size(3) == 4, "diffusion_loss: future must be ",
              "[B, P, T, 4], got ", b.future.sizes());
  const auto batch = b.future.size(0), p = b.future.size(1), steps = b.future.size(2);
  TORCH_CHECK(b.current_states.sizes() == torch::IntArrayRef({batch, p, 4}),
              "diffusion_loss: current_states must be [B, P, 4], got ", b.current_states.sizes());
  TORCH_CHECK(b.neighbor_current_mask.sizes() == torch::IntArrayRef({batch, p - 1}),
              "diffusion_loss: neighbor_current_mask must be [B, P-1], got ",
              b.neighbor_current_mask.sizes());
  TORCH_CHECK(b.neighbor_future_mask.sizes() == torch::IntArrayRef({batch, p - 1, steps}),
              "diffusion_loss: neighbor_future_mask must be [B, P-1, T], got ",
              b.neighbor_future_mask.sizes());
  TORCH_CHECK(b.t.dim() == 1 && b.t.size(0) == batch, "diffusion_loss: t must be [B]");
  TORCH_CHECK(b.noise.sizes() == b.future.sizes(), "diffusion_loss: noise must match future");

  // all_gt = [current | future]; all_gt[:, 1:][neighbor_mask] = 0 with neighbor_mask =
  // [current missing | future missing] per neighbour.
  auto all_gt = torch::cat({b.current_states.unsqueeze(2), b.future}, 2);  // [B, P, T+1, 4]
  auto neighbor_mask = torch::cat({b.neighbor_current_mask.to(torch::kBool).unsqueeze(-1),
                                   b.neighbor_future_mask.to(torch::kBool)},
                                  -1);  // [B, P-1, T+1]
  auto keep =
      torch::cat({torch::zeros({batch, 1, steps + 1}, neighbor_mask.options()), neighbor_mask}, 1)
          .logical_not()
          .unsqueeze(-1);
  all_gt = all_gt * keep.to(all_gt.dtype());

  auto alpha = sde.alpha(b.t).to(all_gt.dtype()).view({batch, 1, 1, 1});
  auto sigma = sde.sigma(b.t).to(all_gt.dtype()).view({batch, 1, 1, 1});
  auto future_gt = all_gt.slice(2, 1);
  auto x_t = torch::cat({all_gt.slice(2, 0, 1), alpha * future_gt + sigma * b.noise}, 2);

  LossTerms out;
  out.x_t = x_t;
  out.target = all_gt;
  out.prediction = model(x_t, b.t);
  TORCH_CHECK(out.prediction.sizes() == x_t.sizes(), "diffusion_loss: the model returned ",
              out.prediction.sizes(), " for x_t ", x_t.sizes());
  RECORD_USER_SCOPE("dplan/loss");
  auto err = (out.prediction.slice(2, 1) - future_gt).pow(2).sum(-1);  // [B, P, T]
  out.ego_planning_loss = err.select(1, 0).mean();
  auto valid = b.neighbor_future_mask.to(torch::kBool).logical_not();  // [B, P-1, T]
  auto count = valid.sum();
  auto neighbor_err = err.slice(1, 1);
  if (count.item<std::int64_t>() > 0) {
    out.neighbor_prediction_loss =
        (neighbor_err * valid.to(err.dtype())).sum() / count.to(err.dtype());
  } else {
    out.neighbor_prediction_loss = torch::zeros({}, err.options());
  }
  out.loss = out.neighbor_prediction_loss + alpha_planning * out.ego_planning_loss;
  return out;
}

torch::Tensor sample_diffusion_time(std::int64_t batch, torch::Generator& generator,
                                    const torch::TensorOptions& options, double t_min) {
  auto u = torch::rand({batch}, generator, options.dtype(torch::kFloat).device(torch::kCPU));
  return (u * (1.0 - t_min) + t_min).to(options.device());
}

}  // namespace dplan::diffusion

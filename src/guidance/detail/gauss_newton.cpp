#include "guidance/detail/gauss_newton.hpp"

#include <torch/torch.h>

#include <tuple>

namespace dplan::guidance::detail {

torch::Tensor least_squares_step(const torch::Tensor& jacobian, const torch::Tensor& excess,
                                 double hold) {
  TORCH_CHECK(jacobian.dim() == 4 && jacobian.size(3) == 2 && excess.dim() == 2 &&
                  excess.size(0) == jacobian.size(0) && excess.size(1) == jacobian.size(1),
              "least_squares_step: jacobian [R, rows, T, 2] and excess [R, rows], got ",
              jacobian.sizes(), " and ", excess.sizes());
  torch::NoGradGuard no_grad;
  const auto r = jacobian.size(0), rows = jacobian.size(1), t = jacobian.size(2);
  auto e = excess.to(torch::kDouble);
  if (e.ne(0.0).sum().item<std::int64_t>() == 0) return torch::zeros({r, t, 2}, e.options());
  const auto w = torch::where(e.ne(0.0), torch::ones_like(e), torch::full_like(e, hold));
  auto jw = (jacobian.to(torch::kDouble) * w.unsqueeze(-1).unsqueeze(-1)).reshape({r, rows, 2 * t});
  auto h = torch::matmul(jw.transpose(1, 2), jw);                                 // [R, 2T, 2T]
  auto ridge = 1e-9 * std::get<0>(h.diagonal(0, 1, 2).max(-1)).clamp_min(1e-30);  // per row
  h = h + ridge.view({r, 1, 1}) * torch::eye(2 * t, h.options()).unsqueeze(0);
  auto rhs = torch::matmul(jw.transpose(1, 2), (e * w).unsqueeze(-1));  // [R, 2T, 1]
  return -torch::linalg_solve(h, rhs).reshape({r, t, 2});
}

torch::Tensor with_step_as_gradient(const torch::Tensor& value, const torch::Tensor& xy,
                                    const torch::Tensor& step, const torch::Tensor& metric) {
  auto d = (-step.to(xy.options()) / metric.to(xy.options())).detach();
  return value.detach() + ((xy - xy.detach()) * d).sum({1, 2});
}

}  // namespace dplan::guidance::detail

// The weighted least-squares (Gauss-Newton) step shared by the energies whose signals are
// linear in the plan's positions for fixed headings (comfort, the speed profile), and how such
// an energy hands that step to guidance as its gradient.
#pragma once

#include <torch/types.h>

namespace dplan::guidance::detail {

/// How far v lies beyond [lo, hi] (doubles or tensors broadcastable to v): v - hi above it,
/// v - lo (negative) below it, 0 inside.
template <class Lo, class Hi>
torch::Tensor band_excess(const torch::Tensor& v, const Lo& lo, const Hi& hi) {
  return torch::relu(v - hi) - torch::relu(lo - v);
}

/// [R, T, 2] the step of the T plan positions (double) from the Jacobian `jacobian`
/// [R, rows, T, 2] of the signals and their excess `excess` [R, rows] over their bounds:
/// the weighted least-squares solution that puts every signal beyond its bound onto it and
/// holds the others where they are (weight `hold`), with a tiny ridge (1e-9 of the largest
/// diagonal) for the directions no signal sees. Zero when nothing exceeds its bound.
torch::Tensor least_squares_step(const torch::Tensor& jacobian, const torch::Tensor& excess,
                                 double hold);

/// `value` [R] whose gradient with respect to `xy` [R, T, 2] (the plan's positions, part of the
/// graph) is -step / metric (`metric` [2], per-metre divisors of x and y): an energy moves the
/// plan along its Gauss-Newton step `step` [R, T, 2] this way (EnergyInput::newton_metric).
torch::Tensor with_step_as_gradient(const torch::Tensor& value, const torch::Tensor& xy,
                                    const torch::Tensor& step, const torch::Tensor& metric);

}  // namespace dplan::guidance::detail

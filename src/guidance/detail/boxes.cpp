#include "guidance/detail/boxes.hpp"

#include <torch/torch.h>

#include <limits>

namespace dplan::guidance::detail {

namespace {

// Unit axes [..., 4, 2] of both boxes: the first two edges of each.
torch::Tensor edge_axes(const torch::Tensor& a, const torch::Tensor& b) {
  auto both = torch::broadcast_tensors({a, b});
  const auto& ea = both[0];
  const auto& eb = both[1];
  auto axes =
      torch::stack({ea.select(-2, 1) - ea.select(-2, 0), ea.select(-2, 2) - ea.select(-2, 1),
                    eb.select(-2, 1) - eb.select(-2, 0), eb.select(-2, 2) - eb.select(-2, 1)},
                   -2);
  return axes / axes.pow(2).sum(-1, true).clamp_min(1e-24).sqrt();
}

// Projections [..., 4 axes, 4 corners] of corners [..., 4, 2] onto axes [..., 4, 2].
torch::Tensor project(const torch::Tensor& corners, const torch::Tensor& axes) {
  return torch::matmul(axes, corners.transpose(-1, -2));
}

// Distance [..., 4, 4] from each point p [..., 4, 2] to each segment of polygon q [..., 4, 2].
torch::Tensor point_segment_distances(const torch::Tensor& p, const torch::Tensor& q) {
  auto a = q.unsqueeze(-3);                       // [..., 1, 4, 2]
  auto b = torch::roll(q, -1, -2).unsqueeze(-3);  // next vertex
  auto pp = p.unsqueeze(-2);                      // [..., 4, 1, 2]
  auto ab = b - a;
  auto s = ((pp - a) * ab).sum(-1) / ab.pow(2).sum(-1).clamp_min(1e-24);
  auto foot = a + s.clamp(0.0, 1.0).unsqueeze(-1) * ab;
  return (pp - foot).pow(2).sum(-1).clamp_min(1e-24).sqrt();
}

}  // namespace

torch::Tensor unit(const torch::Tensor& cos_sin) {
  return cos_sin / cos_sin.pow(2).sum(-1, true).clamp_min(1e-12).sqrt();
}

torch::Tensor box_corners(const torch::Tensor& centre, const torch::Tensor& heading,
                          const torch::Tensor& length, const torch::Tensor& width) {
  const auto& u = heading;
  auto n = torch::stack({-u.select(-1, 1), u.select(-1, 0)}, -1);  // left normal
  auto hl = (0.5 * length).unsqueeze(-1), hw = (0.5 * width).unsqueeze(-1);
  auto fwd = u * hl, left = n * hw;
  return torch::stack(
      {centre + fwd + left, centre - fwd + left, centre - fwd - left, centre + fwd - left}, -2);
}

torch::Tensor box_signed_distance(const torch::Tensor& a, const torch::Tensor& b) {
  auto axes = edge_axes(a, b);
  auto pa = project(a, axes), pb = project(b, axes);  // [..., 4, 4]
  auto overlap = torch::minimum(std::get<0>(pa.max(-1)), std::get<0>(pb.max(-1))) -
                 torch::maximum(std::get<0>(pa.min(-1)), std::get<0>(pb.min(-1)));  // [..., 4]
  auto intersect = (overlap > 0).all(-1);
  auto depth = std::get<0>(overlap.min(-1));
  auto both = torch::broadcast_tensors({a, b});
  const auto& ea = both[0];
  const auto& eb = both[1];
  auto dist = torch::minimum(std::get<0>(point_segment_distances(ea, eb).flatten(-2).min(-1)),
                             std::get<0>(point_segment_distances(eb, ea).flatten(-2).min(-1)));
  return torch::where(intersect, -depth, dist);
}

torch::Tensor official_sat_distance(const torch::Tensor& a, const torch::Tensor& b) {
  auto axes = edge_axes(a, b);
  auto pa = project(a, axes), pb = project(b, axes);
  auto min_a = std::get<0>(pa.min(-1)), max_a = std::get<0>(pa.max(-1));
  auto min_b = std::get<0>(pb.min(-1)), max_b = std::get<0>(pb.max(-1));
  auto values = torch::cat({min_a - max_b, min_b - max_a}, -1);  // [..., 8]
  auto intersect = (values < 0).all(-1);
  auto largest = std::get<0>(values.max(-1));
  auto positive = torch::where(values > 0, values,
                               torch::full_like(values, std::numeric_limits<double>::infinity()));
  auto smallest_positive = std::get<0>(positive.min(-1));
  return torch::where(intersect, largest, smallest_positive);
}

}  // namespace dplan::guidance::detail

#include "dplan/train/augmentation.hpp"

#include <torch/torch.h>

#include <cmath>

#include "dplan/core/error.hpp"

namespace dplan::train {

namespace {

constexpr int kNumRefine = 20;          // future points replaced: t = 0.1 .. 2.0 s
constexpr double kRefineHorizon = 2.0;  // s
constexpr double kTimeInterval = 0.1;   // s

torch::Tensor& at(TensorMap& m, const char* key) {
  auto it = m.find(key);
  if (it == m.end() || !it->second.defined())
    throw Error(std::string("training batch has no '") + key + "'");
  return it->second;
}

// [B, 2, 2] rotation R(-yaw) from (cos, sin) columns: [[c, s], [-s, c]].
torch::Tensor transform_matrix(const torch::Tensor& cos, const torch::Tensor& sin) {
  return torch::stack({torch::stack({cos, sin}, -1), torch::stack({-sin, cos}, -1)}, -2);
}

// (v - bias) rotated by m: v [B, ..., 2], m [B, 2, 2], bias [B, 2] or undefined.
torch::Tensor vector_transform(torch::Tensor v, const torch::Tensor& m,
                               const torch::Tensor& bias = {}) {
  const auto shape = v.sizes().vec();
  const auto b = v.size(0);
  if (bias.defined()) {
    std::vector<int64_t> view{b};
    for (int64_t k = 1; k + 1 < v.dim(); ++k) view.push_back(1);
    view.push_back(2);
    v = v - bias.reshape(view);
  }
  return torch::bmm(m, v.reshape({b, -1, 2}).permute({0, 2, 1})).permute({0, 2, 1}).reshape(shape);
}

torch::Tensor heading_transform(const torch::Tensor& h, const torch::Tensor& m) {
  const auto shape = h.sizes().vec();
  const auto flat = h.reshape({h.size(0), -1});
  const auto mm = m.reshape({m.size(0), 1, 2, 2});
  const auto c = torch::cos(flat);
  const auto s = torch::sin(flat);
  return torch::atan2(c * mm.select(2, 1).select(2, 0) + s * mm.select(2, 1).select(2, 1),
                      c * mm.select(2, 0).select(2, 0) + s * mm.select(2, 0).select(2, 1))
      .reshape(shape);
}

// Rows whose first `k` features are all zero.
torch::Tensor zero_rows(const torch::Tensor& t, int64_t k) {
  return t.narrow(-1, 0, k).ne(0).sum(-1).eq(0);
}

torch::Tensor wrap(const torch::Tensor& a) { return torch::remainder(a + M_PI, 2 * M_PI) - M_PI; }

}  // namespace

torch::Tensor quintic_reconnection(const torch::Tensor& cur, const torch::Tensor& future) {
  const auto opts = future.options();
  const double T = kRefineHorizon + kTimeInterval;
  const auto coeff = torch::linalg::inv(
      torch::tensor({1.0, 0.0, 0.0,   0.0,       0.0,           0.0,             //
                     0.0, 1.0, 0.0,   0.0,       0.0,           0.0,             //
                     0.0, 0.0, 2.0,   0.0,       0.0,           0.0,             //
                     1.0, T,   T * T, T * T * T, T * T * T * T, std::pow(T, 5),  //
                     0.0, 1.0, 2 * T, 3 * T * T, 4 * T * T * T, 5 * std::pow(T, 4),
                     0.0, 0.0, 2.0,   6 * T,     12 * T * T,    20 * T * T * T},
                    opts)
          .reshape({6, 6}));
  const auto times = torch::linspace(kTimeInterval, kRefineHorizon, kNumRefine, opts).unsqueeze(1);
  const auto powers = torch::arange(6, opts).unsqueeze(0);
  const auto tm = torch::pow(times, powers);  // [20, 6]
  const int64_t p = kNumRefine;
  using torch::indexing::None;
  using torch::indexing::Slice;
  const auto x0 = cur.select(1, 0);
  const auto y0 = cur.select(1, 1);
  // The start heading points at the logged pose at 1.1 s, not along the perturbed heading.
  const auto th0 = torch::atan2(future.select(1, p / 2).select(1, 1) - y0,
                                future.select(1, p / 2).select(1, 0) - x0);
  const auto v0 = torch::norm(cur.index({Slice(), Slice(4, 6)}), 2, -1);
  const auto a0 = torch::norm(cur.index({Slice(), Slice(6, 8)}), 2, -1);
  const auto w0 = cur.select(1, 9);
  const auto pt = future.select(1, p);
  const auto pt1 = future.select(1, p - 1);
  const auto pt2 = future.select(1, p - 2);
  const auto x_end = pt.select(1, 0);
  const auto y_end = pt.select(1, 1);
  const auto th_end = pt.select(1, 2);
  const auto xy_end = pt.index({Slice(), Slice(0, 2)});
  const auto xy_end1 = pt1.index({Slice(), Slice(0, 2)});
  const auto xy_end2 = pt2.index({Slice(), Slice(0, 2)});
  const auto v_end = torch::norm(xy_end - xy_end1, 2, -1) / kTimeInterval;
  const auto a_end =
      torch::norm(xy_end - 2 * xy_end1 + xy_end2, 2, -1) / (kTimeInterval * kTimeInterval);
  const auto w_end = wrap(th_end - pt1.select(1, 2)) / kTimeInterval;
  const auto sx = torch::stack(
      {x0, v0 * torch::cos(th0), a0 * torch::cos(th0) - v0 * torch::sin(th0) * w0, x_end,
       v_end * torch::cos(th_end), a_end * torch::cos(th_end) - v_end * torch::sin(th_end) * w_end},
      -1);
  const auto sy = torch::stack(
      {y0, v0 * torch::sin(th0), a0 * torch::sin(th0) + v0 * torch::cos(th0) * w0, y_end,
       v_end * torch::sin(th_end), a_end * torch::sin(th_end) + v_end * torch::cos(th_end) * w_end},
      -1);
  const auto cx = torch::matmul(coeff, sx.unsqueeze(-1));  // [B, 6, 1]
  const auto cy = torch::matmul(coeff, sy.unsqueeze(-1));
  const auto tx = torch::matmul(tm, cx).squeeze(-1);  // [B, 20]
  const auto ty = torch::matmul(tm, cy).squeeze(-1);
  const auto first = torch::atan2(ty.index({Slice(), Slice(0, 1)}) - y0.unsqueeze(-1),
                                  tx.index({Slice(), Slice(0, 1)}) - x0.unsqueeze(-1));
  const auto rest =
      torch::atan2(ty.index({Slice(), Slice(1, None)}) - ty.index({Slice(), Slice(None, -1)}),
                   tx.index({Slice(), Slice(1, None)}) - tx.index({Slice(), Slice(None, -1)}));
  const auto heading = torch::cat({first, rest}, 1);
  return torch::cat({torch::stack({tx, ty, heading}, -1), future.index({Slice(), Slice(p, None)})},
                    1);
}

void recenter(TensorMap& batch) {
  using torch::indexing::None;
  using torch::indexing::Slice;
  torch::Tensor& ego = at(batch, "ego_current_state");
  const auto center = ego.index({Slice(), Slice(0, 2)}).clone();
  const auto m = transform_matrix(ego.select(1, 2).clone(), ego.select(1, 3).clone());
  auto apply = [&](torch::Tensor& t, int64_t col, bool with_bias) {
    auto part = t.narrow(-1, col, 2);
    part.copy_(vector_transform(part.clone(), m, with_bias ? center : torch::Tensor()));
  };
  apply(ego, 0, true);
  apply(ego, 2, false);
  apply(ego, 4, false);
  apply(ego, 6, false);

  torch::Tensor& ego_future = at(batch, "ego_agent_future");
  apply(ego_future, 0, true);
  ego_future.select(-1, 2).copy_(heading_transform(ego_future.select(-1, 2).clone(), m));

  torch::Tensor& past = at(batch, "neighbor_agents_past");
  {
    const auto mask = zero_rows(past, 6);
    apply(past, 0, true);
    apply(past, 2, false);
    apply(past, 4, false);
    past.masked_fill_(mask.unsqueeze(-1), 0.0);
  }
  torch::Tensor& nfut = at(batch, "neighbor_agents_future");
  {
    const auto mask = zero_rows(nfut, 2);
    apply(nfut, 0, true);
    nfut.select(-1, 2).copy_(heading_transform(nfut.select(-1, 2).clone(), m));
    nfut.masked_fill_(mask.unsqueeze(-1), 0.0);
  }
  for (const char* key : {"lanes", "route_lanes"}) {
    torch::Tensor& lanes = at(batch, key);
    const auto mask = zero_rows(lanes, 8);
    apply(lanes, 0, true);
    apply(lanes, 2, false);
    apply(lanes, 4, false);
    apply(lanes, 6, false);
    lanes.masked_fill_(mask.unsqueeze(-1), 0.0);
  }
  torch::Tensor& statics = at(batch, "static_objects");
  {
    const auto mask = zero_rows(statics, 10);
    apply(statics, 0, true);
    apply(statics, 2, false);
    statics.masked_fill_(mask.unsqueeze(-1), 0.0);
  }
}

torch::Tensor augment_and_recenter(TensorMap& batch, const AugmentationConfig& cfg,
                                   torch::Generator& gen) {
  const auto b = at(batch, "ego_current_state").size(0);
  const auto cpu = torch::TensorOptions().dtype(torch::kFloat32);
  const auto coin = torch::rand({b}, gen, cpu);
  const auto uniform = torch::rand({b, 9}, gen, cpu);
  return augment_and_recenter(batch, cfg, coin, uniform);
}

torch::Tensor augment_and_recenter(TensorMap& batch, const AugmentationConfig& cfg,
                                   const torch::Tensor& coin_in, const torch::Tensor& uniform) {
  cfg.validate();
  using torch::indexing::None;
  using torch::indexing::Slice;
  torch::Tensor& ego = at(batch, "ego_current_state");
  const auto b = ego.size(0);
  const auto dev = ego.device();
  auto flag = torch::zeros({b}, torch::TensorOptions().dtype(torch::kBool).device(dev));
  if (cfg.enabled) {
    const auto coin = coin_in.to(dev);
    const auto noise01 = uniform.to(ego.options());
    flag = coin.ge(cfg.probability) & ego.select(1, 4).abs().ge(cfg.min_speed_mps);
    const auto low =
        torch::tensor(std::vector<double>(cfg.low.begin(), cfg.low.end()), ego.options());
    const auto high =
        torch::tensor(std::vector<double>(cfg.high.begin(), cfg.high.end()), ego.options());
    auto state = torch::zeros({b, 9}, ego.options());
    state.index_put_({Slice(), Slice(3, None)}, ego.index({Slice(), Slice(4, 10)}));
    state = state + low + (high - low) * noise01;
    state.select(1, 3).clamp_min_(0.0);
    state.select(1, 8).clamp_(-cfg.yaw_rate_clip, cfg.yaw_rate_clip);
    auto aug = ego.clone();
    aug.index_put_({Slice(), Slice(0, 2)}, state.index({Slice(), Slice(0, 2)}));
    aug.select(1, 2).copy_(torch::cos(state.select(1, 2)));
    aug.select(1, 3).copy_(torch::sin(state.select(1, 2)));
    aug.index_put_({Slice(), Slice(4, 8)}, state.index({Slice(), Slice(3, 7)}));
    const auto v = aug.select(1, 4);
    const auto yaw_rate = state.select(1, 8);
    const auto moving = v.abs().ge(0.2);
    const auto steering =
        torch::where(moving,
                     torch::atan(yaw_rate * cfg.wheelbase_m / v.abs().clamp_min(0.2))
                         .clamp(-2.0 / 3 * M_PI, 2.0 / 3 * M_PI),
                     torch::zeros_like(v));
    aug.select(1, 8).copy_(steering);
    aug.select(1, 9).copy_(torch::where(moving, yaw_rate, torch::zeros_like(yaw_rate)));

    torch::Tensor& future = at(batch, "ego_agent_future");
    const auto f = flag.unsqueeze(-1);
    if (cfg.interpolate) {
      const auto refined = quintic_reconnection(aug, future);
      future.copy_(torch::where(flag.view({b, 1, 1}), refined, future));
    }
    ego.copy_(torch::where(f, aug, ego));
  }
  recenter(batch);
  return flag;
}

}  // namespace dplan::train

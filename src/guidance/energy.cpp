#include "dplan/guidance/energy.hpp"

#include <torch/torch.h>

#include <cmath>

#include "dplan/core/error.hpp"

namespace dplan::guidance {

void SdfGrid::validate() const {
  auto require = [](bool ok, const char* field, const char* what) {
    if (!ok) throw ConfigError("guidance", field, what);
  };
  require(std::isfinite(x_min_m) && std::isfinite(y_min_m), "grid.x_min_m", "must be finite");
  require(std::isfinite(resolution_m) && resolution_m > 0.0, "grid.resolution_m", "must be > 0");
  require(width >= 2 && width <= 8192, "grid.width", "must be in [2, 8192]");
  require(height >= 2 && height <= 8192, "grid.height", "must be in [2, 8192]");
}

std::int64_t GuidanceScene::rows() const {
  for (const auto* t : {&neighbor_size, &neighbor_valid, &sdf, &ego_motion}) {
    if (t->defined()) return t->size(0);
  }
  return 0;
}

GuidanceScene GuidanceScene::repeat_interleave(std::int64_t k) const {
  TORCH_CHECK(k >= 1, "GuidanceScene::repeat_interleave: k must be >= 1, got ", k);
  GuidanceScene out = *this;
  if (k == 1) return out;
  for (auto* t : {&out.neighbor_size, &out.neighbor_valid, &out.sdf, &out.ego_motion}) {
    if (t->defined()) *t = t->repeat_interleave(k, 0);
  }
  return out;
}

GuidanceScene GuidanceScene::to(const torch::Device& device) const {
  GuidanceScene out = *this;
  for (auto* t : {&out.neighbor_size, &out.neighbor_valid, &out.sdf, &out.ego_motion}) {
    if (t->defined()) *t = t->to(device);
  }
  return out;
}

torch::Tensor psi(const torch::Tensor& x) { return torch::expm1(x) - x; }

torch::Tensor psi_bounded(const torch::Tensor& x, double cap) {
  TORCH_CHECK(std::isfinite(cap) && cap > 0.0, "psi_bounded: cap must be finite and > 0, got ",
              cap);
  // Clamp first: expm1 of the raw x would overflow to inf (and its gradient to nan) far out.
  auto inside = x.clamp_max(cap);
  return psi(inside) + std::expm1(cap) * torch::relu(x - cap);
}

torch::Tensor acceleration_space_gradient(const torch::Tensor& ego) {
  TORCH_CHECK(ego.dim() == 3 && ego.size(-1) == 4,
              "acceleration_space_gradient: ego must be [R, T, 4], got ", ego.sizes());
  const auto t = ego.size(1);
  auto i = torch::arange(t, ego.options());
  auto m = (i.unsqueeze(1) - i.unsqueeze(0) + 1).clamp_min(0);  // M_ij = max(0, i - j + 1)
  auto p = torch::matmul(m, m.transpose(0, 1));
  p = p / p[t - 1][t - 1];  // [T, T], symmetric
  auto xy = ego.slice(-1, 0, 2);
  auto pxy = torch::matmul(p, xy);  // [R, T, 2]
  auto st = xy.detach() + (pxy - pxy.detach());
  return torch::cat({st, ego.slice(-1, 2, 4)}, -1);
}

torch::Tensor Energy::operator()(const EnergyInput& in) const {
  TORCH_CHECK(in.ego.defined() && in.ego.dim() == 3 && in.ego.size(2) == 4 && in.ego.size(1) >= 1,
              name(), " energy: ego must be [R, T, 4], got ",
              in.ego.defined() ? in.ego.sizes() : torch::IntArrayRef{});
  TORCH_CHECK(in.ego.is_floating_point(), name(), " energy: ego must be floating point");
  const auto r = in.ego.size(0), t = in.ego.size(1);
  if (needs_neighbors()) {
    TORCH_CHECK(in.neighbors.defined() && in.neighbors.dim() == 4 && in.neighbors.size(0) == r &&
                    in.neighbors.size(2) == t && in.neighbors.size(3) == 4,
                name(), " energy: neighbors must be [", r, ", N, ", t, ", 4]");
    TORCH_CHECK(in.scene != nullptr && in.scene->neighbor_size.defined() &&
                    in.scene->neighbor_valid.defined(),
                name(), " energy: needs the scene's neighbour sizes and presence");
    const auto n = in.neighbors.size(1);
    TORCH_CHECK(in.scene->neighbor_size.dim() == 3 && in.scene->neighbor_size.size(0) == r &&
                    in.scene->neighbor_size.size(1) == n && in.scene->neighbor_size.size(2) == 2,
                name(), " energy: scene.neighbor_size must be [", r, ", ", n, ", 2], got ",
                in.scene->neighbor_size.sizes());
    TORCH_CHECK(in.scene->neighbor_valid.dim() == 2 && in.scene->neighbor_valid.size(0) == r &&
                    in.scene->neighbor_valid.size(1) == n,
                name(), " energy: scene.neighbor_valid must be [", r, ", ", n, "], got ",
                in.scene->neighbor_valid.sizes());
  }
  if (needs_map()) {
    TORCH_CHECK(in.scene != nullptr && in.scene->sdf.defined(), name(),
                " energy: needs the drivable-area field (scene.sdf)");
    const auto& g = in.scene->grid;
    TORCH_CHECK(in.scene->sdf.dim() == 3 && in.scene->sdf.size(0) == r &&
                    in.scene->sdf.size(1) == g.height && in.scene->sdf.size(2) == g.width,
                name(), " energy: scene.sdf must be [", r, ", ", g.height, ", ", g.width, "], got ",
                in.scene->sdf.sizes());
  }
  auto e = evaluate(in);
  TORCH_CHECK(e.dim() == 1 && e.size(0) == r, name(), " energy returned ", e.sizes());
  return e;
}

}  // namespace dplan::guidance

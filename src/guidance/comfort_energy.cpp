#include <fmt/format.h>
#include <torch/torch.h>

#include <cmath>
#include <map>
#include <mutex>
#include <utility>

#include "dplan/core/error.hpp"
#include "dplan/guidance/energies.hpp"
#include "guidance/detail/boxes.hpp"
#include "guidance/detail/gauss_newton.hpp"

namespace dplan::guidance {

namespace {

// Finite-difference operators on n points, cached per (n, dt): `accel` the central second
// difference / dt^2 (rows 1 .. n-2; the end rows are 0), `jerk` the forward difference / dt of
// those accelerations (rows 1 .. n-3).
struct Differences {
  torch::Tensor accel, jerk;
};

Differences differences(std::int64_t n, double dt) {
  static std::mutex mutex;
  static std::map<std::pair<std::int64_t, double>, Differences> cache;
  const auto key = std::make_pair(n, dt);
  std::lock_guard<std::mutex> lock(mutex);
  if (auto it = cache.find(key); it != cache.end()) return it->second;
  auto a = torch::zeros({n, n}, torch::kDouble);
  auto j = torch::zeros({n, n}, torch::kDouble);
  auto aa = a.accessor<double, 2>();
  auto ja = j.accessor<double, 2>();
  for (std::int64_t i = 1; i + 1 < n; ++i) {
    aa[i][i - 1] = 1.0 / (dt * dt);
    aa[i][i] = -2.0 / (dt * dt);
    aa[i][i + 1] = 1.0 / (dt * dt);
  }
  for (std::int64_t i = 1; i + 2 < n; ++i) {
    ja[i][i] = -1.0 / dt;
    ja[i][i + 1] = 1.0 / dt;
  }
  Differences d{a, j};
  cache.emplace(key, d);
  return d;
}

// m [n, n] applied along dim 1 of x [R, n, C] (or [R, n]).
torch::Tensor apply(const torch::Tensor& m, const torch::Tensor& x) {
  return torch::matmul(m.to(x.options()), x);
}

}  // namespace

void ComfortConfig::validate() const {
  if (!(std::isfinite(j_max_mps3) && j_max_mps3 >= 0.0))
    throw ConfigError("comfort", "j_max", "must be finite and >= 0");
  if (!(std::isfinite(a_lat_max_mps2) && a_lat_max_mps2 >= 0.0))
    throw ConfigError("comfort", "a_lat_max", "must be finite and >= 0");
  if (!(std::isfinite(lat_weight) && lat_weight >= 0.0))
    throw ConfigError("comfort", "lat_weight", "must be finite and >= 0");
  if (!(std::isfinite(a_lon_min_mps2) && a_lon_min_mps2 <= 0.0))
    throw ConfigError("comfort", "a_lon_min", "must be finite and <= 0");
  if (!(std::isfinite(a_lon_max_mps2) && a_lon_max_mps2 >= 0.0))
    throw ConfigError("comfort", "a_lon_max", "must be finite and >= 0");
  if (!(std::isfinite(lon_accel_weight) && lon_accel_weight >= 0.0))
    throw ConfigError("comfort", "lon_accel_weight", "must be finite and >= 0");
  if (!(std::isfinite(dt_s) && dt_s > 0.0)) throw ConfigError("comfort", "dt", "must be > 0");
}

ComfortEnergy::ComfortEnergy(ComfortConfig config) : config_(config) { config_.validate(); }

std::string ComfortEnergy::to_string() const {
  return fmt::format(
      "comfort(|j_lon| <= {} m/s^3, |a_lat| <= {} m/s^2 x {}, a_lon in [{}, {}] m/s^2 x {}, "
      "start from {})",
      config_.j_max_mps3, config_.a_lat_max_mps2, config_.lat_weight, config_.a_lon_min_mps2,
      config_.a_lon_max_mps2, config_.lon_accel_weight,
      config_.use_ego_motion ? "the ego's motion" : "the pose");
}

ComfortEnergy::Signals ComfortEnergy::signals(const torch::Tensor& ego,
                                              const torch::Tensor& motion) const {
  return signals_of(operators(ego, motion));
}

ComfortEnergy::Signals ComfortEnergy::signals_of(const Operators& op) {
  auto accel = apply(op.accel, op.xy);  // [R, n, 2]
  auto a_lon = (accel * op.u).sum(-1);
  auto a_lat = (accel * op.nrm).sum(-1);
  auto jerk = apply(op.jerk_of_lon_accel, a_lon.unsqueeze(-1)).squeeze(-1);
  return {jerk, a_lat, a_lon};
}

ComfortEnergy::Operators ComfortEnergy::operators(const torch::Tensor& ego,
                                                  const torch::Tensor& motion) const {
  const double dt = config_.dt_s;
  auto origin = torch::zeros({ego.size(0), 1, 4}, ego.options());
  origin.select(-1, 2).fill_(1.0);
  std::vector<torch::Tensor> parts;
  if (motion.defined()) {
    TORCH_CHECK(motion.dim() == 2 && motion.size(0) == ego.size(0) && motion.size(1) == 4,
                "comfort energy: the ego motion must be [", ego.size(0), ", 4], got ",
                motion.sizes());
    // The ego 0.2 s and 0.1 s ago at its current velocity and acceleration (ego frame):
    // p(-tau) = -v tau + a tau^2 / 2, heading as now.
    auto m = motion.to(ego.options()).detach();
    for (const double tau : {2.0 * dt, dt}) {
      auto p = origin.clone();
      p.select(1, 0).slice(-1, 0, 2).copy_(-tau * m.slice(1, 0, 2) +
                                           0.5 * tau * tau * m.slice(1, 2, 4));
      parts.push_back(p);
    }
  }
  parts.push_back(origin);
  parts.push_back(ego);
  auto path = torch::cat(parts, 1);  // [R, n, 4], n = T + held
  const auto n = path.size(1);
  Operators op;
  op.held = static_cast<std::int64_t>(parts.size()) - 1;
  op.xy = path.slice(-1, 0, 2);
  op.u = detail::unit(path.slice(-1, 2, 4));
  op.nrm = torch::stack({-op.u.select(-1, 1), op.u.select(-1, 0)}, -1);
  const auto d = differences(n, dt);
  op.accel = d.accel.to(ego.options());
  op.jerk_of_lon_accel = d.jerk.to(ego.options());
  return op;
}

torch::Tensor ComfortEnergy::gauss_newton_step(const torch::Tensor& ego_in,
                                               const torch::Tensor& motion) const {
  TORCH_CHECK(ego_in.dim() == 3 && ego_in.size(2) == 4 && ego_in.size(1) >= 1,
              "comfort gauss_newton_step: ego must be [R, T, 4], got ", ego_in.sizes());
  torch::NoGradGuard no_grad;
  const auto ego = ego_in.detach().to(torch::kDouble);
  const auto op = operators(ego, motion);
  const auto s = signals_of(op);
  // Rows (headings fixed): d jerk_i / d (x_m, y_m) = sum_k G_ik A_km u_k, d a_lat_i = A_im n_i,
  // d a_lon_i = A_im u_i.
  std::vector<torch::Tensor> jac{
      torch::einsum("ik,km,rkc->rimc", {op.jerk_of_lon_accel, op.accel, op.u})};
  std::vector<torch::Tensor> res{
      detail::band_excess(s.lon_jerk, -config_.j_max_mps3, config_.j_max_mps3)};
  if (config_.lat_weight > 0.0) {
    const double w = std::sqrt(config_.lat_weight);
    jac.push_back(w * op.accel.unsqueeze(0).unsqueeze(-1) * op.nrm.unsqueeze(2));
    res.push_back(
        w * detail::band_excess(s.lat_accel, -config_.a_lat_max_mps2, config_.a_lat_max_mps2));
  }
  if (config_.lon_accel_weight > 0.0) {
    const double w = std::sqrt(config_.lon_accel_weight);
    jac.push_back(w * op.accel.unsqueeze(0).unsqueeze(-1) * op.u.unsqueeze(2));
    res.push_back(w *
                  detail::band_excess(s.lon_accel, config_.a_lon_min_mps2, config_.a_lon_max_mps2));
  }
  auto jp = torch::cat(jac, 1).slice(2, op.held);  // [R, rows, T, 2]: the held points drop
  // Holding the signals within their bounds (weight 0.3) matters: solving only for the
  // violating ones (the least change that fixes them) moved single points and pushed their
  // neighbours' jerk far out (measured: the energy of a hard brake 105 -> 198); holding the
  // others gives a smooth, earlier brake (105 -> 0.002 in one step).
  constexpr double kHold = 0.3;
  return detail::least_squares_step(jp, torch::cat(res, 1), kHold).to(ego_in.options());
}

torch::Tensor ComfortEnergy::evaluate(const EnergyInput& in) const {
  const torch::Tensor motion =
      config_.use_ego_motion && in.scene != nullptr ? in.scene->ego_motion : torch::Tensor();
  const auto s = signals(in.ego, motion);
  auto e = detail::band_excess(s.lon_jerk, -config_.j_max_mps3, config_.j_max_mps3).pow(2).mean(1);
  if (config_.lat_weight > 0.0) {
    e = e + config_.lat_weight *
                detail::band_excess(s.lat_accel, -config_.a_lat_max_mps2, config_.a_lat_max_mps2)
                    .pow(2)
                    .mean(1);
  }
  if (config_.lon_accel_weight > 0.0) {
    e = e + config_.lon_accel_weight *
                detail::band_excess(s.lon_accel, config_.a_lon_min_mps2, config_.a_lon_max_mps2)
                    .pow(2)
                    .mean(1);
  }
  if (!in.newton_metric.defined()) return e;
  // The value stays the energy; the gradient with respect to the positions becomes
  // -step / metric, so that guidance moves the plan along the Gauss-Newton step.
  return detail::with_step_as_gradient(e, in.ego.slice(-1, 0, 2), gauss_newton_step(in.ego, motion),
                                       in.newton_metric);
}

}  // namespace dplan::guidance

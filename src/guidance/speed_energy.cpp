#include <fmt/format.h>
#include <torch/torch.h>

#include <cmath>
#include <utility>

#include "dplan/core/error.hpp"
#include "dplan/guidance/energies.hpp"
#include "guidance/detail/boxes.hpp"
#include "guidance/detail/gauss_newton.hpp"

namespace dplan::guidance {

void SpeedConfig::validate() const {
  if (!(std::isfinite(v_low_mps) && v_low_mps >= 0.0))
    throw ConfigError("speed", "v_low", "must be finite and >= 0");
  if (!(std::isfinite(v_high_mps) && v_high_mps >= v_low_mps))
    throw ConfigError("speed", "v_high", "must be finite and >= v_low");
  if (!(std::isfinite(dt_s) && dt_s > 0.0)) throw ConfigError("speed", "dt", "must be > 0");
  if (!(std::isfinite(accel_mps2) && accel_mps2 > 0.0))
    throw ConfigError("speed", "accel", "must be finite and > 0");
  if (!(std::isfinite(jerk_mps3) && jerk_mps3 > 0.0))
    throw ConfigError("speed", "jerk", "must be finite and > 0");
}

SpeedEnergy::SpeedEnergy(SpeedConfig config) : config_(config) { config_.validate(); }

std::string SpeedEnergy::to_string() const {
  if (!config_.profile)
    return fmt::format("speed(mean v in [{}, {}] m/s)", config_.v_low_mps, config_.v_high_mps);
  return fmt::format(
      "speed(every step's v in [{}, {}] m/s, reached from {} at <= {} m/s^2, {} "
      "m/s^3)",
      config_.v_low_mps, config_.v_high_mps,
      config_.use_ego_motion ? "the ego's speed" : "anywhere", config_.accel_mps2,
      config_.jerk_mps3);
}

namespace {

// [R, T, 2] each step's displacement (current pose first) and [R, T, 2] the unit headings.
std::pair<torch::Tensor, torch::Tensor> steps_and_headings(const torch::Tensor& ego) {
  auto xy = ego.slice(-1, 0, 2);                                          // [R, T, 2]
  auto path = torch::cat({torch::zeros_like(xy.slice(1, 0, 1)), xy}, 1);  // current pose first
  return {path.slice(1, 1) - path.slice(1, 0, -1), detail::unit(ego.slice(-1, 2, 4))};
}

}  // namespace

torch::Tensor SpeedEnergy::mean_speed(const torch::Tensor& ego, double dt_s) {
  // Progress along each step's heading, not the path length, so that a guided plan cannot
  // gain speed by weaving.
  auto [step, u] = steps_and_headings(ego);
  return (step * u).sum(-1).sum(1) / (static_cast<double>(ego.size(1)) * dt_s);
}

torch::Tensor SpeedEnergy::step_speeds(const torch::Tensor& ego, double dt_s) {
  auto [step, u] = steps_and_headings(ego);
  return (step * u).sum(-1) / dt_s;
}

SpeedEnergy::Band SpeedEnergy::band(std::int64_t rows, std::int64_t steps,
                                    const torch::Tensor& motion,
                                    const torch::TensorOptions& options) const {
  auto low = torch::full({rows, steps}, config_.v_low_mps, options);
  auto high = torch::full({rows, steps}, config_.v_high_mps, options);
  if (!config_.use_ego_motion || !motion.defined()) return {low, high};
  TORCH_CHECK(motion.dim() == 2 && motion.size(0) == rows && motion.size(1) == 4,
              "speed energy: the ego motion must be [", rows, ", 4], got ", motion.sizes());
  // The speed change g(t) of a ramp from rest acceleration at jerk j up to acceleration a.
  const double a = config_.accel_mps2, j = config_.jerk_mps3;
  auto t = torch::arange(1, steps + 1, options) * config_.dt_s;
  auto g = torch::where(t <= a / j, 0.5 * j * t * t, a * t - a * a / (2.0 * j)).unsqueeze(0);
  auto v0 = motion.select(1, 0).to(options).detach().unsqueeze(1);  // [R, 1]
  // Below the band it slides up along the ramp, keeping its width (so the plan can neither lag
  // behind the ramp nor jump ahead of it by more than the width); above it, down.
  const double width = config_.v_high_mps - config_.v_low_mps;
  auto rising = torch::minimum(low, v0 + g), falling = torch::maximum(high, v0 - g);
  auto below = (v0 < config_.v_low_mps).expand_as(low),
       above = (v0 > config_.v_high_mps).expand_as(low);
  return {torch::where(below, rising, torch::where(above, falling - width, low)),
          torch::where(below, rising + width, torch::where(above, falling, high))};
}

torch::Tensor SpeedEnergy::gauss_newton_step(const torch::Tensor& ego_in,
                                             const torch::Tensor& motion) const {
  TORCH_CHECK(ego_in.dim() == 3 && ego_in.size(2) == 4 && ego_in.size(1) >= 1,
              "speed gauss_newton_step: ego must be [R, T, 4], got ", ego_in.sizes());
  torch::NoGradGuard no_grad;
  const auto ego = ego_in.detach().to(torch::kDouble);
  const auto r = ego.size(0), t = ego.size(1);
  const auto b = band(r, t, motion, ego.options());
  auto excess = detail::band_excess(step_speeds(ego, config_.dt_s), b.low, b.high);
  // d v_i / d p_i = u_i / dt, d v_i / d p_(i-1) = -u_i / dt (headings fixed; p_0 the pose).
  auto d = (torch::eye(t, ego.options()) - torch::diag(torch::ones({t - 1}, ego.options()), -1)) /
           config_.dt_s;
  auto jacobian = d.unsqueeze(0).unsqueeze(-1) * detail::unit(ego.slice(-1, 2, 4)).unsqueeze(2);
  // Every step's speed is a row: the step is exact (all of them onto their band or held).
  constexpr double kHold = 1.0;
  return detail::least_squares_step(jacobian, excess, kHold).to(ego_in.options());
}

torch::Tensor SpeedEnergy::evaluate(const EnergyInput& in) const {
  if (!config_.profile) {
    return detail::band_excess(mean_speed(in.ego, config_.dt_s), config_.v_low_mps,
                               config_.v_high_mps)
        .pow(2);
  }
  const torch::Tensor motion =
      config_.use_ego_motion && in.scene != nullptr ? in.scene->ego_motion : torch::Tensor();
  const auto b = band(in.ego.size(0), in.ego.size(1), motion, in.ego.options());
  auto e = detail::band_excess(step_speeds(in.ego, config_.dt_s), b.low, b.high).pow(2).mean(1);
  if (!in.newton_metric.defined()) return e;
  return detail::with_step_as_gradient(e, in.ego.slice(-1, 0, 2), gauss_newton_step(in.ego, motion),
                                       in.newton_metric);
}

}  // namespace dplan::guidance

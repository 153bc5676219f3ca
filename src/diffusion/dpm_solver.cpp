#include "dplan/diffusion/dpm_solver.hpp"

#include <fmt/format.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>

#include "dplan/core/error.hpp"

namespace dplan::diffusion {

void SamplerConfig::validate() const {
  if (steps < 1) throw ConfigError("", "sampler.steps", "must be at least 1");
  if (order < 1 || order > 3) throw ConfigError("", "sampler.order", "must be 1, 2 or 3");
  if (steps < order) throw ConfigError("", "sampler.steps", "must be at least the order");
  if (!std::isfinite(temperature) || temperature < 0)
    throw ConfigError("", "sampler.temperature", "must be finite and >= 0");
  if (!(t_end > 0) || !(t_start > t_end) || t_start > 1.0)
    throw ConfigError("", "sampler.t_end", "need 0 < t_end < t_start <= 1");
  sde.validate();
}

std::string SamplerConfig::to_string() const {
  return fmt::format(
      "DPM-Solver++ steps={} order={} temperature={} t=[{}, {}] lower_order_final={} "
      "denoise_to_zero={}",
      steps, order, temperature, t_start, t_end, lower_order_final, denoise_to_zero);
}

std::vector<double> time_grid(const SamplerConfig& c) {
  const double l0 = c.sde.lambda(c.t_start), l1 = c.sde.lambda(c.t_end);
  std::vector<double> ts(static_cast<std::size_t>(c.steps + 1));
  for (std::int64_t i = 0; i <= c.steps; ++i) {
    const double l = l0 + (l1 - l0) * static_cast<double>(i) / static_cast<double>(c.steps);
    ts[static_cast<std::size_t>(i)] = c.sde.inverse_lambda(l);
  }
  ts.front() = c.t_start;  // exact endpoints (the inverse is exact up to rounding)
  ts.back() = c.t_end;
  return ts;
}

std::vector<double> evaluation_times(const SamplerConfig& c) {
  auto ts = time_grid(c);
  ts.pop_back();  // the model is not evaluated after the last update ...
  if (c.denoise_to_zero) ts.push_back(c.t_end);  // ... except by denoise-to-zero
  return ts;
}

namespace {

struct Coeffs {
  const VpSde& sde;
  double lambda(double t) const { return sde.lambda(t); }
  double sigma(double t) const { return sde.sigma(t); }
  double alpha(double t) const { return sde.alpha(t); }
};

// DPM-Solver++ multistep updates of the given order from the history (oldest first).
torch::Tensor update(const Coeffs& c, const torch::Tensor& x, const std::vector<torch::Tensor>& m,
                     const std::vector<double>& ts, double t, int order) {
  const std::size_t n = ts.size();
  const double t0 = ts[n - 1];
  const double h = c.lambda(t) - c.lambda(t0);
  const double alpha_t = c.alpha(t);
  const double ratio = c.sigma(t) / c.sigma(t0);
  const double phi1 = std::expm1(-h);
  const auto& m0 = m[n - 1];
  if (order == 1) return ratio * x - (alpha_t * phi1) * m0;
  const double h0 = c.lambda(t0) - c.lambda(ts[n - 2]);
  const double r0 = h0 / h;
  const auto& m1 = m[n - 2];
  auto d1_0 = (1.0 / r0) * (m0 - m1);
  if (order == 2) {
    return ratio * x - (alpha_t * phi1) * m0 - 0.5 * (alpha_t * phi1) * d1_0;
  }
  const double h1 = c.lambda(ts[n - 2]) - c.lambda(ts[n - 3]);
  const double r1 = h1 / h;
  const auto& m2 = m[n - 3];
  auto d1_1 = (1.0 / r1) * (m1 - m2);
  auto d1 = d1_0 + (r0 / (r0 + r1)) * (d1_0 - d1_1);
  auto d2 = (1.0 / (r0 + r1)) * (d1_0 - d1_1);
  const double phi2 = phi1 / h + 1.0;
  const double phi3 = phi2 / h - 0.5;
  return ratio * x - (alpha_t * phi1) * m0 + (alpha_t * phi2) * d1 - (alpha_t * phi3) * d2;
}

}  // namespace

torch::Tensor dpm_solver_sample(const Denoiser& denoiser, torch::Tensor x,
                                const SamplerConfig& config, const Corrector& correct) {
  config.validate();
  const auto ts = time_grid(config);
  const Coeffs c{config.sde};
  std::int64_t index = 0;
  auto model_fn = [&](const torch::Tensor& xt, double t) {
    auto x0 = denoiser(xt, t, index++);
    TORCH_CHECK(x0.sizes() == xt.sizes(), "denoiser returned ", x0.sizes(), " for x_t ",
                xt.sizes());
    if (config.official_eps_roundtrip) {
      // model_wrapper (x_start): eps = (x - a x0) / s; data_prediction_fn: x0 = (x - s eps) / a,
      // with float32 coefficients.
      const double a = static_cast<float>(config.sde.alpha(t));
      const double s = static_cast<float>(config.sde.sigma(t));
      auto eps = (xt - a * x0) / s;
      x0 = (xt - s * eps) / a;
    }
    return x0;
  };
  const int order = config.order;
  const auto steps = config.steps;
  std::vector<double> t_prev{ts[0]};
  std::vector<torch::Tensor> m_prev{model_fn(x, ts[0])};
  if (correct) x = correct(x);
  // Warm-up with lower orders until the history holds `order` values.
  for (int step = 1; step < order; ++step) {
    const double t = ts[static_cast<std::size_t>(step)];
    x = update(c, x, m_prev, t_prev, t, step);
    if (correct) x = correct(x);
    t_prev.push_back(t);
    m_prev.push_back(model_fn(x, t));
  }
  for (std::int64_t step = order; step <= steps; ++step) {
    const double t = ts[static_cast<std::size_t>(step)];
    const int step_order = (config.lower_order_final && steps < 10)
                               ? static_cast<int>(std::min<std::int64_t>(order, steps + 1 - step))
                               : order;
    x = update(c, x, m_prev, t_prev, t, step_order);
    if (correct) x = correct(x);
    for (std::size_t i = 0; i + 1 < static_cast<std::size_t>(order); ++i) {
      t_prev[i] = t_prev[i + 1];
      m_prev[i] = m_prev[i + 1];
    }
    t_prev.back() = t;
    if (step < steps) m_prev.back() = model_fn(x, t);  // no evaluation after the last update
  }
  if (config.denoise_to_zero) {
    x = model_fn(x, config.t_end);
    if (correct) x = correct(x);
  }
  return x;
}

torch::Tensor initial_state(const torch::Tensor& current, const torch::Tensor& noise,
                            double temperature) {
  TORCH_CHECK(current.dim() == 3 && noise.dim() == 4 && current.size(0) == noise.size(0) &&
                  current.size(1) == noise.size(1) && current.size(2) == noise.size(3),
              "initial_state: current ", current.sizes(), " and noise ", noise.sizes(),
              " must be [B, P, 4] and [B, P, L, 4]");
  return torch::cat({current.unsqueeze(2), temperature * noise}, 2);
}

Corrector impose_current_states(torch::Tensor current) {
  return [current = std::move(current)](const torch::Tensor& x) {
    // Out of place, so that autograd through the sampler (guidance) stays valid.
    return torch::cat({current.unsqueeze(2).to(x.dtype()), x.slice(2, 1)}, 2);
  };
}

}  // namespace dplan::diffusion

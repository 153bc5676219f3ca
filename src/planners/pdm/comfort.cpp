#include "dplan/planners/pdm/comfort.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "dplan/core/error.hpp"

namespace dplan::planners::pdm {

namespace {

// Weights w such that sum_j w_j y_j is the deriv-th derivative, at x_eval, of the least-squares
// polynomial of order `polyorder` through (x_j, y_j), divided by delta^deriv.
std::vector<double> fit_weights(const std::vector<double>& x, double x_eval, int polyorder,
                                int deriv, double delta) {
  const auto n = static_cast<Eigen::Index>(x.size());
  const Eigen::Index m = polyorder + 1;
  Eigen::MatrixXd v(n, m);
  for (Eigen::Index j = 0; j < n; ++j) {
    double p = 1.0;
    for (Eigen::Index k = 0; k < m; ++k) {
      v(j, k) = p;
      p *= x[static_cast<std::size_t>(j)] - x_eval;
    }
  }
  // Row `deriv` of the pseudo-inverse: the coefficient of (x - x_eval)^deriv.
  const Eigen::MatrixXd pinv = v.completeOrthogonalDecomposition().pseudoInverse();
  double factorial = 1.0;
  for (int k = 2; k <= deriv; ++k) factorial *= k;
  const double scale = factorial / std::pow(delta, deriv);
  std::vector<double> w(static_cast<std::size_t>(n));
  for (Eigen::Index j = 0; j < n; ++j) w[static_cast<std::size_t>(j)] = scale * pinv(deriv, j);
  return w;
}

}  // namespace

SavgolOperator::SavgolOperator(int n, int window, int polyorder, int deriv, double delta) {
  if (window < 1 || window > n) throw Error("savgol_filter: window must be in [1, len(y)]");
  if (polyorder >= window) throw Error("savgol_filter: polyorder must be less than window");
  if (deriv < 0 || !(delta > 0.0)) throw Error("savgol_filter: need deriv >= 0 and delta > 0");
  rows_.resize(static_cast<std::size_t>(n));
  const int halflen = window / 2;
  std::vector<double> offsets(static_cast<std::size_t>(window));
  for (int j = 0; j < window; ++j) offsets[static_cast<std::size_t>(j)] = j;
  // Interior: scipy convolves with savgol_coeffs (pos = halflen, or halflen - 0.5 when even), so
  // output i fits samples [i - pos_floor, i - pos_floor + window) evaluated at i (odd) or i + 0.5.
  const double pos = window % 2 == 1 ? halflen : halflen - 0.5;
  const int first = window % 2 == 1 ? halflen : halflen - 1;
  const std::vector<double> interior = fit_weights(offsets, pos, polyorder, deriv, delta);
  for (int i = halflen; i < n - halflen; ++i)
    rows_[static_cast<std::size_t>(i)] = {i - first, interior};
  // Edges (mode='interp'): one fit to the first / last `window` samples, evaluated at each of
  // the first / last halflen samples.
  for (int i = 0; i < halflen; ++i) {
    rows_[static_cast<std::size_t>(i)] = {0, fit_weights(offsets, i, polyorder, deriv, delta)};
    const int j = n - halflen + i;
    rows_[static_cast<std::size_t>(j)] = {
        n - window, fit_weights(offsets, j - (n - window), polyorder, deriv, delta)};
  }
}

std::vector<double> SavgolOperator::apply(const std::vector<double>& y) const {
  if (y.size() != rows_.size()) throw Error("SavgolOperator::apply: signal length mismatch");
  std::vector<double> out(y.size(), 0.0);
  for (std::size_t i = 0; i < rows_.size(); ++i) {
    const Row& r = rows_[i];
    double acc = 0.0;
    for (std::size_t j = 0; j < r.weights.size(); ++j)
      acc += r.weights[j] * y[static_cast<std::size_t>(r.start) + j];
    out[i] = acc;
  }
  return out;
}

std::vector<double> savgol_filter(const std::vector<double>& y, int window, int polyorder,
                                  int deriv, double delta) {
  return SavgolOperator(static_cast<int>(y.size()), window, polyorder, deriv, delta).apply(y);
}

double round_to_decimals(double x, int decimals) {
  const double scale = std::pow(10.0, decimals);
  return std::nearbyint(x * scale) / scale;
}

void ComfortConfig::validate() const {
  if (!(min_lon_accel_mps2 < max_lon_accel_mps2))
    throw ConfigError("pdm comfort", "lon_accel", "min must be < max");
  if (!(max_abs_lat_accel_mps2 > 0.0) || !(max_abs_jerk_mps3 > 0.0) ||
      !(max_abs_lon_jerk_mps3 > 0.0) || !(max_abs_yaw_accel_radps2 > 0.0) ||
      !(max_abs_yaw_rate_radps > 0.0)) {
    throw ConfigError("pdm comfort", "bounds", "must be > 0");
  }
  if (acceleration_window < 3 || yaw_window < 4)
    throw ConfigError("pdm comfort", "window", "too small");
}

std::string ComfortConfig::to_string() const {
  std::ostringstream s;
  s << "ComfortConfig(lon_accel=(" << min_lon_accel_mps2 << ", " << max_lon_accel_mps2
    << "), max_abs_lat_accel=" << max_abs_lat_accel_mps2 << ", max_abs_jerk=" << max_abs_jerk_mps3
    << ", max_abs_lon_jerk=" << max_abs_lon_jerk_mps3
    << ", max_abs_yaw_accel=" << max_abs_yaw_accel_radps2
    << ", max_abs_yaw_rate=" << max_abs_yaw_rate_radps
    << ", acceleration_window=" << acceleration_window << ", yaw_window=" << yaw_window << ")";
  return s.str();
}

ComfortEvaluator::ComfortEvaluator(ComfortConfig config) : config_(config) { config_.validate(); }

const SavgolOperator& ComfortEvaluator::op(int n, int window, int polyorder, int deriv,
                                           double delta) {
  window = std::min(window, n);
  const auto key = std::make_tuple(n, window, polyorder, deriv, delta);
  auto it = cache_.find(key);
  if (it == cache_.end())
    it = cache_.emplace(key, SavgolOperator(n, window, polyorder, deriv, delta)).first;
  return it->second;
}

std::array<std::vector<double>, 6> ComfortEvaluator::signals(
    const std::vector<sim::EgoDynamicState>& states, double dt) {
  const int n = static_cast<int>(states.size());
  if (n < 4) throw Error("ComfortEvaluator: need at least 4 states");
  std::vector<double> ax(states.size());
  std::vector<double> ay(states.size());
  std::vector<double> mag(states.size());
  std::vector<double> heading(states.size());
  for (std::size_t i = 0; i < states.size(); ++i) {
    ax[i] = states[i].a_lon;
    ay[i] = states[i].a_lat;
    mag[i] = std::hypot(ax[i], ay[i]);
    heading[i] = states[i].rear_axle.heading;
  }
  // numpy: dx = diff(arange(n) * dt).mean()
  double delta = 0.0;
  for (int k = 1; k < n; ++k)
    delta += static_cast<double>(k) * dt - static_cast<double>(k - 1) * dt;
  delta /= static_cast<double>(n - 1);
  auto rounded = [](std::vector<double> v) {
    for (double& x : v) x = round_to_decimals(x, 8);
    return v;
  };
  // _phase_unwrap
  std::vector<double> unwrapped(states.size());
  double adjust = 0.0;
  for (std::size_t i = 0; i < states.size(); ++i) {
    if (i > 0) adjust += std::nearbyint((heading[i] - heading[i - 1]) / (2.0 * geometry::kPi));
    unwrapped[i] = heading[i] - 2.0 * geometry::kPi * adjust;
  }
  std::array<std::vector<double>, 6> out;
  out[0] = rounded(op(n, n, 2, 0, 1.0).apply(ax));
  out[1] = rounded(op(n, n, 2, 0, 1.0).apply(ay));
  const std::vector<double> mag_smooth =
      rounded(op(n, config_.acceleration_window, 2, 0, 1.0).apply(mag));
  out[2] = rounded(op(n, n, 2, 1, delta).apply(mag_smooth));
  const std::vector<double> ax_smooth =
      rounded(op(n, config_.acceleration_window, 2, 0, 1.0).apply(ax));
  out[3] = rounded(op(n, n, 2, 1, delta).apply(ax_smooth));
  out[4] = rounded(op(n, config_.yaw_window, 3, 2, delta).apply(unwrapped));
  out[5] = rounded(op(n, config_.yaw_window, 2, 1, delta).apply(unwrapped));
  return out;
}

std::array<bool, 6> ComfortEvaluator::checks(const std::vector<sim::EgoDynamicState>& states,
                                             double dt) {
  const auto s = signals(states, dt);
  auto within = [](const std::vector<double>& v, double lo, double hi) {
    return std::all_of(v.begin(), v.end(), [lo, hi](double x) { return x > lo && x < hi; });
  };
  const ComfortConfig& c = config_;
  return {within(s[0], c.min_lon_accel_mps2, c.max_lon_accel_mps2),
          within(s[1], -c.max_abs_lat_accel_mps2, c.max_abs_lat_accel_mps2),
          within(s[2], -c.max_abs_jerk_mps3, c.max_abs_jerk_mps3),
          within(s[3], -c.max_abs_lon_jerk_mps3, c.max_abs_lon_jerk_mps3),
          within(s[4], -c.max_abs_yaw_accel_radps2, c.max_abs_yaw_accel_radps2),
          within(s[5], -c.max_abs_yaw_rate_radps, c.max_abs_yaw_rate_radps)};
}

bool ComfortEvaluator::is_comfortable(const std::vector<sim::EgoDynamicState>& states, double dt) {
  const auto c = checks(states, dt);
  return std::all_of(c.begin(), c.end(), [](bool b) { return b; });
}

}  // namespace dplan::planners::pdm

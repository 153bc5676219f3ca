#include "dplan/metrics/savgol.hpp"

#include <Eigen/Dense>
#include <cmath>
#include <string>

#include "dplan/core/error.hpp"

namespace dplan::metrics {

namespace {

constexpr double kTwoPi = 6.283185307179586;

// Weights c with sum_j c_j y_j = d^deriv/dx^deriv at x = 0 of the least-squares polynomial of
// degree `polyorder` through the points (positions[j], y_j).
Eigen::VectorXd fit_weights(const Eigen::VectorXd& positions, int polyorder, int deriv) {
  const Eigen::Index w = positions.size();
  Eigen::MatrixXd vander(w, polyorder + 1);
  for (Eigen::Index j = 0; j < w; ++j) {
    double p = 1.0;
    for (int k = 0; k <= polyorder; ++k) {
      vander(j, k) = p;
      p *= positions(j);
    }
  }
  const Eigen::MatrixXd pinv = vander.completeOrthogonalDecomposition().pseudoInverse();
  double factorial = 1.0;
  for (int k = 2; k <= deriv; ++k) factorial *= k;
  return factorial * pinv.row(deriv).transpose();
}

}  // namespace

std::vector<double> savgol_filter(const std::vector<double>& x, int window, int polyorder,
                                  int deriv, double delta) {
  const auto n = static_cast<int>(x.size());
  if (n == 0) throw Error("savgol_filter: empty input");
  if (window < 1)
    throw Error("savgol_filter: window must be positive, got " + std::to_string(window));
  if (window > n) {
    throw Error("savgol_filter: window (" + std::to_string(window) +
                ") exceeds the input length (" + std::to_string(n) + ") in mode 'interp'");
  }
  if (polyorder >= window) {
    throw Error("savgol_filter: polyorder (" + std::to_string(polyorder) +
                ") must be less than window (" + std::to_string(window) + ")");
  }
  if (deriv < 0) throw Error("savgol_filter: deriv must be non-negative");
  std::vector<double> out(x.size(), 0.0);
  if (deriv > polyorder) return out;  // scipy: the derivative of the fitted polynomial is zero
  const double scale = 1.0 / std::pow(delta, deriv);
  const int half = window / 2;

  // Interior: one set of weights. Window [i - left, i - left + window - 1], evaluated at
  // i - left + pos where pos = half (odd window) or half - 0.5 (even window).
  const double pos = window % 2 == 1 ? half : half - 0.5;
  const int left = window % 2 == 1 ? half : half - 1;
  Eigen::VectorXd rel(window);
  for (int j = 0; j < window; ++j) rel(j) = j - pos;
  const Eigen::VectorXd interior = fit_weights(rel, polyorder, deriv);
  for (int i = half; i < n - half; ++i) {
    double acc = 0.0;
    for (int j = 0; j < window; ++j) acc += interior(j) * x[i - left + j];
    out[i] = acc * scale;
  }

  // Edges: polynomials fitted to the first and the last `window` samples.
  for (int e = 0; e < half; ++e) {
    for (int j = 0; j < window; ++j) rel(j) = j - e;
    const Eigen::VectorXd wl = fit_weights(rel, polyorder, deriv);
    double acc = 0.0;
    for (int j = 0; j < window; ++j) acc += wl(j) * x[j];
    out[e] = acc * scale;

    const int eval = window - half + e;  // position inside the last window
    for (int j = 0; j < window; ++j) rel(j) = j - eval;
    const Eigen::VectorXd wr = fit_weights(rel, polyorder, deriv);
    acc = 0.0;
    for (int j = 0; j < window; ++j) acc += wr(j) * x[n - window + j];
    out[n - half + e] = acc * scale;
  }
  return out;
}

double round_to_decimals(double x, int decimals) {
  const double f = std::pow(10.0, decimals);
  return std::nearbyint(x * f) / f;
}

std::vector<double> phase_unwrap(const std::vector<double>& headings) {
  std::vector<double> out(headings.size());
  double adjustment = 0.0;
  for (std::size_t i = 0; i < headings.size(); ++i) {
    if (i > 0) adjustment += std::nearbyint((headings[i] - headings[i - 1]) / kTwoPi);
    out[i] = headings[i] - kTwoPi * adjustment;
  }
  return out;
}

}  // namespace dplan::metrics

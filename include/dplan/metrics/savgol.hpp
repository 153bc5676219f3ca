// Savitzky-Golay smoothing and differentiation exactly as scipy.signal.savgol_filter with its
// default mode='interp' (what nuPlan's comfort metrics call), plus the two numpy helpers those
// metrics use around it: rounding to decimals and phase unwrapping.
//
//   std::vector<double> a = savgol_filter(accel, 8, 2);                  // smoothed, even window
//   std::vector<double> j = savgol_filter(a, 15, 2, /*deriv=*/1, dt_s);  // d/dt, per second
//   for (double& v : j) v = round_to_decimals(v, 8);                     // np.round(x, 8)
#pragma once

#include <vector>

namespace dplan::metrics {

/// scipy.signal.savgol_filter(x, window, polyorder, deriv, delta, mode='interp').
/// - interior samples (window // 2 <= i < n - window // 2): least-squares polynomial over the
///   window around i, evaluated (or differentiated) at i; for an even window the window is
///   [i - w/2 + 1, i + w/2] and the evaluation point i + 0.5 (scipy's half-sample shift);
/// - the first and last window // 2 samples: one polynomial fitted to the first (last) `window`
///   samples, evaluated at each sample's own position;
/// - derivatives are divided by delta^deriv; deriv > polyorder gives zeros.
/// Throws dplan::Error when x is empty, window < 1, window > x.size() or polyorder >= window
/// (scipy raises the same); callers that follow nuPlan pass min(window, x.size()).
std::vector<double> savgol_filter(const std::vector<double>& x, int window, int polyorder,
                                  int deriv = 0, double delta = 1.0);

/// numpy.round(x, decimals): rint(x * 10^decimals) / 10^decimals, ties to even.
double round_to_decimals(double x, int decimals);

/// nuPlan's phase_unwrap: h[i] - 2 pi * cumsum(round(diff(h) / 2 pi)), ties to even.
std::vector<double> phase_unwrap(const std::vector<double>& headings);

}  // namespace dplan::metrics

// PDM's comfort check (pdm_comfort_metrics.py) on the simulated states of one proposal, with
// scipy's Savitzky-Golay filter (mode='interp') reproduced: lon / lat acceleration smoothed over
// the whole horizon (window 41), jerks as the window-41 derivative of the window-8 smoothed
// acceleration, yaw rate and yaw acceleration with window 5
// (../shared/spec/nuplan_closed_loop.md, sections 1.9 and 4.6).
//
//   std::vector<double> smooth = pdm::savgol_filter(signal, /*window=*/8, /*polyorder=*/2);
//   pdm::ComfortEvaluator comfort;
//   bool ok = comfort.is_comfortable(states, 0.1);   // all six checks pass
#pragma once

#include <array>
#include <map>
#include <string>
#include <tuple>
#include <vector>

#include "dplan/sim/ego_state.hpp"

namespace dplan::planners::pdm {

/// scipy.signal.savgol_filter(y, window, polyorder, deriv, delta, mode='interp'): least-squares
/// polynomial fits over sliding windows (an even window is evaluated half a sample to the right),
/// the first and last window//2 outputs from one fit to the first / last `window` samples.
/// Throws dplan::Error when polyorder >= window or window > y.size().
std::vector<double> savgol_filter(const std::vector<double>& y, int window, int polyorder,
                                  int deriv = 0, double delta = 1.0);

/// The same filter as a reusable linear operator for a fixed signal length.
class SavgolOperator {
 public:
  SavgolOperator(int n, int window, int polyorder, int deriv, double delta);
  std::vector<double> apply(const std::vector<double>& y) const;

 private:
  struct Row {
    int start = 0;
    std::vector<double> weights;
  };
  std::vector<Row> rows_;
};

/// numpy.round(x, decimals).
double round_to_decimals(double x, int decimals);

struct ComfortConfig {
  double min_lon_accel_mps2 = -4.05;
  double max_lon_accel_mps2 = 2.40;
  double max_abs_lat_accel_mps2 = 4.89;
  double max_abs_jerk_mps3 = 8.37;
  double max_abs_lon_jerk_mps3 = 4.13;
  double max_abs_yaw_accel_radps2 = 1.93;
  double max_abs_yaw_rate_radps = 0.95;
  int acceleration_window = 8;  ///< the smoothing before the jerk derivative
  int yaw_window = 5;
  void validate() const;
  std::string to_string() const;
};

/// The six checks in tuplan's order.
enum class ComfortCheck { kLonAccel = 0, kLatAccel, kJerk, kLonJerk, kYawAccel, kYawRate };

class ComfortEvaluator {
 public:
  explicit ComfortEvaluator(ComfortConfig config = {});

  /// Each check over states sampled `dt` apart: every filtered value strictly within its bounds.
  /// Uses the rear-axle acceleration (a_lon, a_lat) and heading of the states, as tuplan does.
  std::array<bool, 6> checks(const std::vector<sim::EgoDynamicState>& states, double dt);
  bool is_comfortable(const std::vector<sim::EgoDynamicState>& states, double dt);

  /// The filtered signals behind the checks (for tests): lon accel, lat accel, jerk, lon jerk,
  /// yaw accel, yaw rate.
  std::array<std::vector<double>, 6> signals(const std::vector<sim::EgoDynamicState>& states,
                                             double dt);

 private:
  const SavgolOperator& op(int n, int window, int polyorder, int deriv, double delta);

  ComfortConfig config_;
  std::map<std::tuple<int, int, int, int, double>, SavgolOperator> cache_;
};

}  // namespace dplan::planners::pdm

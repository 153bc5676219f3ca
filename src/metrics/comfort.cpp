// ego_is_comfortable and its six within-bound metrics (nuPlan's ego_lon_acceleration,
// ego_lat_acceleration, ego_jerk, ego_lon_jerk, ego_yaw_rate, ego_yaw_acceleration and the
// extractors in state_extractors.py).
#include <algorithm>
#include <cmath>
#include <limits>

#include "dplan/core/error.hpp"
#include "dplan/metrics/savgol.hpp"
#include "metrics/detail/metric_impl.hpp"

namespace dplan::metrics::detail {

namespace {

constexpr int kDecimals = 8;
constexpr int kAccelWindow = 8;  // extract_ego_acceleration
constexpr int kAccelOrder = 2;
constexpr int kJerkWindow = 15;  // extract_ego_jerk
constexpr int kJerkOrder = 2;
constexpr int kYawWindow =
    5;  // approximate_derivatives' default: extract_ego_yaw_rate drops its 15

void round_all(std::vector<double>& v) {
  for (double& x : v) x = round_to_decimals(x, kDecimals);
}

// approximate_derivatives: window min(w, n), times strictly increasing, delta = mean(diff(t)).
std::vector<double> approximate_derivatives(const std::vector<double>& y,
                                            const std::vector<std::int64_t>& time_us, int window,
                                            int polyorder, int deriv) {
  window = std::min(window, static_cast<int>(y.size()));
  if (!(polyorder < window)) {
    throw Error("approximate_derivatives: " + std::to_string(polyorder) + " < " +
                std::to_string(window) + " does not hold");
  }
  double sum = 0.0;
  for (std::size_t i = 1; i < time_us.size(); ++i) {
    const double dx =
        static_cast<double>(time_us[i]) / 1e6 - static_cast<double>(time_us[i - 1]) / 1e6;
    if (!(dx > 0.0)) throw Error("approximate_derivatives: dx is not monotonically increasing");
    sum += dx;
  }
  const double delta = sum / static_cast<double>(time_us.size() - 1);
  return savgol_filter(y, window, polyorder, deriv, delta);
}

std::vector<double> filtered_acceleration(const std::vector<double>& a) {
  const int window = std::min(kAccelWindow, static_cast<int>(a.size()));
  std::vector<double> out = savgol_filter(a, window, kAccelOrder);
  round_all(out);
  return out;
}

}  // namespace

std::vector<double> comfort_signal(ComfortSignal signal, const EgoSeries& ego,
                                   const scenario::VehicleParameters& vehicle) {
  if (ego.size() == 0) throw Error("comfort signal: empty history");
  std::vector<double> raw;
  raw.reserve(ego.size());
  switch (signal) {
    case ComfortSignal::kLonAccel:
    case ComfortSignal::kLonJerk:
      for (const auto& s : ego.states) raw.push_back(s.center_acceleration(vehicle).x);
      break;
    case ComfortSignal::kLatAccel:
      for (const auto& s : ego.states) raw.push_back(s.center_acceleration(vehicle).y);
      break;
    case ComfortSignal::kMagJerk:
      // dynamic_car_state.acceleration: the magnitude of the rear-axle acceleration.
      for (const auto& s : ego.states) raw.push_back(std::hypot(s.a_lon, s.a_lat));
      break;
    case ComfortSignal::kYawRate:
    case ComfortSignal::kYawAccel:
      for (const auto& s : ego.states) raw.push_back(s.rear_axle.heading);
      break;
  }
  std::vector<double> out;
  switch (signal) {
    case ComfortSignal::kLonAccel:
    case ComfortSignal::kLatAccel:
      return filtered_acceleration(raw);
    case ComfortSignal::kMagJerk:
    case ComfortSignal::kLonJerk:
      out = approximate_derivatives(filtered_acceleration(raw), ego.time_us,
                                    std::min(kJerkWindow, static_cast<int>(ego.size())), kJerkOrder,
                                    1);
      break;
    case ComfortSignal::kYawRate:
      out = approximate_derivatives(phase_unwrap(raw), ego.time_us, kYawWindow, 2, 1);
      break;
    case ComfortSignal::kYawAccel:
      out = approximate_derivatives(phase_unwrap(raw), ego.time_us, kYawWindow, 3, 2);
      break;
  }
  round_all(out);
  return out;
}

MetricResult ego_is_comfortable(const EgoSeries& ego, const scenario::VehicleParameters& vehicle,
                                const MetricsConfig& cfg) {
  MetricResult r;
  r.name = kEgoIsComfortable;
  struct Check {
    ComfortSignal signal;
    const char* name;
    double lo;
    double hi;
  };
  const Check checks[] = {
      {ComfortSignal::kMagJerk, "ego_jerk", -cfg.max_abs_mag_jerk_mps3, cfg.max_abs_mag_jerk_mps3},
      {ComfortSignal::kLatAccel, "ego_lat_acceleration", -cfg.max_abs_lat_accel_mps2,
       cfg.max_abs_lat_accel_mps2},
      {ComfortSignal::kLonAccel, "ego_lon_acceleration", cfg.min_lon_accel_mps2,
       cfg.max_lon_accel_mps2},
      {ComfortSignal::kLonJerk, "ego_lon_jerk", -cfg.max_abs_lon_jerk_mps3,
       cfg.max_abs_lon_jerk_mps3},
      {ComfortSignal::kYawAccel, "ego_yaw_acceleration", -cfg.max_abs_yaw_accel_radps2,
       cfg.max_abs_yaw_accel_radps2},
      {ComfortSignal::kYawRate, "ego_yaw_rate", -cfg.max_abs_yaw_rate_radps,
       cfg.max_abs_yaw_rate_radps},
  };
  bool comfortable = true;
  for (const Check& c : checks) {
    // A low-level metric that raises keeps nuPlan's initial within_bound_status = False.
    bool within = false;
    try {
      const std::vector<double> v = comfort_signal(c.signal, ego, vehicle);
      within = std::all_of(v.begin(), v.end(), [&c](double x) { return x > c.lo && x < c.hi; });
      const auto [lo, hi] = std::minmax_element(v.begin(), v.end());
      r.stats[std::string("min_") + c.name] = *lo;
      r.stats[std::string("max_") + c.name] = *hi;
    } catch (const Error& e) {
      if (!r.error.empty()) r.error += "; ";
      r.error += std::string(c.name) + ": " + e.what();
    }
    r.stats[std::string(c.name) + "_within_bounds"] = within ? 1.0 : 0.0;
    comfortable = comfortable && within;
  }
  r.score = comfortable ? 1.0 : 0.0;
  return r;
}

}  // namespace dplan::metrics::detail

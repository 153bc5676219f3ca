#include "dplan/metrics/config.hpp"

#include <sstream>

#include "dplan/core/error.hpp"

namespace dplan::metrics {

void MetricsConfig::validate() const {
  auto positive = [](double v, const char* field) {
    if (!(v > 0.0)) throw ConfigError("metrics config", field, "must be positive");
  };
  auto non_negative = [](double v, const char* field) {
    if (!(v >= 0.0)) throw ConfigError("metrics config", field, "must not be negative");
  };
  non_negative(collision_stopped_speed_mps, "collision_stopped_speed_mps");
  if (max_collisions_vru < 0 || max_collisions_vehicle < 0 || max_collisions_object < 0) {
    throw ConfigError("metrics config", "max_collisions_*", "must not be negative");
  }
  non_negative(drivable_area_max_violation_m, "drivable_area_max_violation_m");
  non_negative(driving_direction_compliance_m, "driving_direction_compliance_m");
  if (!(driving_direction_violation_m >= driving_direction_compliance_m)) {
    throw ConfigError("metrics config", "driving_direction_violation_m",
                      "must be >= driving_direction_compliance_m");
  }
  positive(driving_direction_horizon_s, "driving_direction_horizon_s");
  non_negative(score_progress_threshold_m, "score_progress_threshold_m");
  non_negative(min_progress_ratio, "min_progress_ratio");
  positive(ttc_time_step_s, "ttc_time_step_s");
  positive(ttc_time_horizon_s, "ttc_time_horizon_s");
  non_negative(least_min_ttc_s, "least_min_ttc_s");
  non_negative(ttc_stopped_speed_mps, "ttc_stopped_speed_mps");
  non_negative(max_overspeed_mps, "max_overspeed_mps");
  if (!(min_lon_accel_mps2 < max_lon_accel_mps2)) {
    throw ConfigError("metrics config", "min_lon_accel_mps2", "must be below max_lon_accel_mps2");
  }
  positive(max_abs_lat_accel_mps2, "max_abs_lat_accel_mps2");
  positive(max_abs_mag_jerk_mps3, "max_abs_mag_jerk_mps3");
  positive(max_abs_lon_jerk_mps3, "max_abs_lon_jerk_mps3");
  positive(max_abs_yaw_rate_radps, "max_abs_yaw_rate_radps");
  positive(max_abs_yaw_accel_radps2, "max_abs_yaw_accel_radps2");
  non_negative(weight_progress, "weight_progress");
  non_negative(weight_ttc, "weight_ttc");
  non_negative(weight_speed_limit, "weight_speed_limit");
  non_negative(weight_comfort, "weight_comfort");
}

std::string MetricsConfig::to_string() const {
  std::ostringstream s;
  s << "MetricsConfig{collision_stopped_speed_mps=" << collision_stopped_speed_mps
    << ", max_collisions(vru,vehicle,object)=(" << max_collisions_vru << ","
    << max_collisions_vehicle << "," << max_collisions_object
    << "), drivable_area_max_violation_m=" << drivable_area_max_violation_m
    << ", driving_direction(compliance,violation,horizon)=(" << driving_direction_compliance_m
    << "," << driving_direction_violation_m << "," << driving_direction_horizon_s
    << "), score_progress_threshold_m=" << score_progress_threshold_m
    << ", min_progress_ratio=" << min_progress_ratio << ", ttc(step,horizon,least_min,stopped)=("
    << ttc_time_step_s << "," << ttc_time_horizon_s << "," << least_min_ttc_s << ","
    << ttc_stopped_speed_mps << "), max_overspeed_mps=" << max_overspeed_mps << ", lon_accel=("
    << min_lon_accel_mps2 << "," << max_lon_accel_mps2 << "), |lat_accel|<"
    << max_abs_lat_accel_mps2 << ", |jerk|<" << max_abs_mag_jerk_mps3 << ", |lon_jerk|<"
    << max_abs_lon_jerk_mps3 << ", |yaw_rate|<" << max_abs_yaw_rate_radps << ", |yaw_accel|<"
    << max_abs_yaw_accel_radps2 << ", weights(progress,ttc,speed,comfort)=(" << weight_progress
    << "," << weight_ttc << "," << weight_speed_limit << "," << weight_comfort
    << "), fail_on_ambiguous_lane=" << (fail_on_ambiguous_lane ? "true" : "false") << "}";
  return s.str();
}

}  // namespace dplan::metrics

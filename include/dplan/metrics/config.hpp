// Parameters of nuPlan's closed-loop metrics and of the CLS aggregator. The defaults are the
// values of nuPlan's `simulation_closed_loop_*_agents` metric configs and of the
// `closed_loop_*_weighted_average` aggregator (see shared/spec/nuplan_closed_loop.md, section 1).
//
//   MetricsConfig cfg;                       // nuPlan's CLS
//   cfg.fail_on_ambiguous_lane = true;       // nuPlan's get_one_map_object assertion
//   cfg.validate();
//   ScenarioScore s = score_scenario(history, scenario, cfg);
#pragma once

#include <string>

namespace dplan::metrics {

struct MetricsConfig {
  // no_ego_at_fault_collisions
  double collision_stopped_speed_mps = 0.05;  ///< ego and track "stopped" for the collision type
  int max_collisions_vru = 0;                 ///< group score max(0, 1 - n / (thr + 1))
  int max_collisions_vehicle = 0;
  int max_collisions_object = 1;
  // drivable_area_compliance
  double drivable_area_max_violation_m = 0.3;
  // driving_direction_compliance
  double driving_direction_compliance_m = 2.0;  ///< backwards up to this: score 1
  double driving_direction_violation_m = 6.0;   ///< backwards up to this: score 0.5, else 0
  double driving_direction_horizon_s = 1.0;
  // ego_progress_along_expert_route / ego_is_making_progress
  double score_progress_threshold_m = 2.0;
  double min_progress_ratio = 0.2;
  // time_to_collision_within_bound
  double ttc_time_step_s = 0.1;
  double ttc_time_horizon_s = 3.0;
  double least_min_ttc_s = 0.95;
  double ttc_stopped_speed_mps = 5e-3;
  // speed_limit_compliance
  double max_overspeed_mps = 2.23;
  // ego_is_comfortable (strict bounds, every sample)
  double min_lon_accel_mps2 = -4.05;
  double max_lon_accel_mps2 = 2.40;
  double max_abs_lat_accel_mps2 = 4.89;
  double max_abs_mag_jerk_mps3 = 8.37;
  double max_abs_lon_jerk_mps3 = 4.13;
  double max_abs_yaw_rate_radps = 0.95;
  double max_abs_yaw_accel_radps2 = 1.93;
  // Aggregator weights of the averaged metrics (the other four are multipliers).
  double weight_progress = 5.0;
  double weight_ttc = 5.0;
  double weight_speed_limit = 4.0;
  double weight_comfort = 2.0;
  /// nuPlan's get_one_map_object raises when a point lies in two lanes, and every metric that
  /// needs the lookup then fails (its score is None). Off: the lane with the lowest id is used
  /// and the lookups are counted (stat "ambiguous_lane_lookups"), which suits maps whose lane
  /// polygons overlap (inferred lanes).
  bool fail_on_ambiguous_lane = false;

  /// Throws dplan::ConfigError on a non-positive step, horizon or threshold.
  void validate() const;
  std::string to_string() const;
};

}  // namespace dplan::metrics

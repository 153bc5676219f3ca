// PDM's emergency brake (PDMEmergencyBrake): when the best proposal collides at fault within 2 s
// and the ego is slower than 5 m/s, replace the plan by a straight line along the current heading
// at a braking speed (../shared/spec/nuplan_closed_loop.md, section 4.7).
//
//   pdm::EmergencyBrakeConfig brake;
//   if (pdm::should_brake(brake, ego, scorer.time_to_at_fault_collision_s(best),
//                         scorer.time_to_ttc_infraction_s(best)))
//     plan = pdm::brake_trajectory(brake, ego, vehicle, 80, 0.1);
#pragma once

#include <string>

#include "dplan/sim/ego_state.hpp"

namespace dplan::planners::pdm {

struct EmergencyBrakeConfig {
  double time_to_infraction_threshold_s = 2.0;
  double max_ego_speed_mps = 5.0;
  double max_long_accel_mps2 = 2.40;
  double min_long_accel_mps2 = -4.05;
  enum class Infraction { kCollision, kTtc };
  Infraction infraction = Infraction::kCollision;
  void validate() const;
  std::string to_string() const;
};

/// The trigger: time to the configured infraction <= threshold and |rear-axle velocity| <= max.
bool should_brake(const EmergencyBrakeConfig& config, const sim::EgoDynamicState& ego,
                  double time_to_collision_s, double time_to_ttc_infraction_s);

/// The braking speed from the centre velocity v and centre acceleration a (x components):
/// v > 0.2: 1.1 (v + clip(-10 v)); else clip(4 (0 - v) - a), clips to the acceleration limits.
double brake_velocity(const EmergencyBrakeConfig& config, const sim::EgoDynamicState& ego,
                      const scenario::VehicleParameters& vehicle);

/// num_poses + 1 states every `interval_s`: centre poses on the line along the current heading,
/// brake_velocity * t ahead of the current centre, as rear-axle states with zero velocity.
sim::Trajectory brake_trajectory(const EmergencyBrakeConfig& config,
                                 const sim::EgoDynamicState& ego,
                                 const scenario::VehicleParameters& vehicle, int num_poses,
                                 double interval_s);

}  // namespace dplan::planners::pdm

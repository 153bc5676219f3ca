#include "dplan/planners/pdm/emergency_brake.hpp"

#include <algorithm>
#include <sstream>

#include "dplan/core/error.hpp"

namespace dplan::planners::pdm {

void EmergencyBrakeConfig::validate() const {
  if (!(time_to_infraction_threshold_s >= 0.0)) {
    throw ConfigError("pdm emergency brake", "time_to_infraction_threshold_s", "must be >= 0");
  }
  if (!(max_ego_speed_mps >= 0.0))
    throw ConfigError("pdm emergency brake", "max_ego_speed_mps", "must be >= 0");
  if (!(min_long_accel_mps2 < max_long_accel_mps2)) {
    throw ConfigError("pdm emergency brake", "long_accel", "min must be < max");
  }
}

std::string EmergencyBrakeConfig::to_string() const {
  std::ostringstream s;
  s << "EmergencyBrakeConfig(infraction="
    << (infraction == Infraction::kCollision ? "collision" : "ttc")
    << ", time_to_infraction_threshold_s=" << time_to_infraction_threshold_s
    << ", max_ego_speed_mps=" << max_ego_speed_mps << ", long_accel=(" << min_long_accel_mps2
    << ", " << max_long_accel_mps2 << "))";
  return s.str();
}

bool should_brake(const EmergencyBrakeConfig& config, const sim::EgoDynamicState& ego,
                  double time_to_collision_s, double time_to_ttc_infraction_s) {
  const double t = config.infraction == EmergencyBrakeConfig::Infraction::kCollision
                       ? time_to_collision_s
                       : time_to_ttc_infraction_s;
  return t <= config.time_to_infraction_threshold_s && ego.speed() <= config.max_ego_speed_mps;
}

double brake_velocity(const EmergencyBrakeConfig& config, const sim::EgoDynamicState& ego,
                      const scenario::VehicleParameters& vehicle) {
  const double v = ego.center_velocity(vehicle).x;
  if (v > 0.2) {
    const double u = 10.0 * -v;  // k_p = 10, k_d = 0
    const double error =
        std::max(std::min(u, config.max_long_accel_mps2), config.min_long_accel_mps2);
    return 11.0 / 10.0 * (v + error);
  }
  const double a = ego.center_acceleration(vehicle).x;
  const double u = 4.0 * (0.0 - v) + 1.0 * -a;  // k_p = 4, k_d = 1
  return std::max(std::min(u, config.max_long_accel_mps2), config.min_long_accel_mps2);
}

sim::Trajectory brake_trajectory(const EmergencyBrakeConfig& config,
                                 const sim::EgoDynamicState& ego,
                                 const scenario::VehicleParameters& vehicle, int num_poses,
                                 double interval_s) {
  if (num_poses < 1 || !(interval_s > 0.0))
    throw Error("brake_trajectory: need num_poses >= 1 and interval > 0");
  const double v = brake_velocity(config, ego, vehicle);
  const geometry::Pose2 center = ego.center(vehicle);
  const auto step_us = static_cast<std::int64_t>(interval_s * 1e6);
  std::vector<sim::EgoDynamicState> states(static_cast<std::size_t>(num_poses) + 1);
  for (std::size_t k = 0; k < states.size(); ++k) {
    const double t = interval_s * static_cast<double>(k);
    const geometry::Pose2 c = center.advanced(v * t);
    states[k].time_us = ego.time_us + static_cast<std::int64_t>(k) * step_us;
    states[k].rear_axle = c.advanced(-vehicle.rear_axle_to_center_m());
  }
  return sim::Trajectory(std::move(states));
}

}  // namespace dplan::planners::pdm

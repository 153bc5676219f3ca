// The simulated ego state (nuPlan's EgoState): rear-axle pose, body-frame velocity and
// acceleration, steering, yaw rate and yaw acceleration, at a time.
//
//   EgoDynamicState s = EgoDynamicState::from_log(scenario.ego.states[k],
//   scenario.timestamps_us[k]); geometry::Pose2 centre = s.center(vehicle); geometry::Vec2 a =
//   s.center_acceleration(vehicle);   // nuPlan's get_acceleration_shifted
#pragma once

#include <cstdint>
#include <vector>

#include "dplan/geometry/box.hpp"
#include "dplan/scenario/agents.hpp"

namespace dplan::sim {

struct EgoDynamicState {
  std::int64_t time_us = 0;
  geometry::Pose2 rear_axle;
  double v_lon = 0.0;  ///< rear-axle velocity, body frame, m/s
  double v_lat = 0.0;
  double a_lon = 0.0;  ///< rear-axle acceleration, body frame, m/s^2
  double a_lat = 0.0;
  double steering_angle = 0.0;  ///< tyre steering angle, rad
  double steering_rate = 0.0;   ///< rad/s
  double yaw_rate = 0.0;        ///< angular velocity, rad/s
  double yaw_accel = 0.0;       ///< angular acceleration, rad/s^2

  double time_s() const { return static_cast<double>(time_us) * 1e-6; }
  /// |rear-axle velocity|.
  double speed() const;
  geometry::Pose2 center(const scenario::VehicleParameters& v) const {
    return rear_axle.advanced(v.rear_axle_to_center_m());
  }
  geometry::OrientedBox footprint(const scenario::VehicleParameters& v) const {
    return {center(v), v.length_m, v.width_m};
  }
  /// Centre velocity, body frame: (v_lon, v_lat + yaw_rate * d), d = rear axle to centre.
  geometry::Vec2 center_velocity(const scenario::VehicleParameters& v) const;
  /// Centre acceleration, body frame, as nuPlan's get_acceleration_shifted computes it:
  /// (a_lon + d * yaw_rate^2 + d * yaw_accel, a_lat).
  geometry::Vec2 center_acceleration(const scenario::VehicleParameters& v) const;

  /// The initial simulation state from a logged state: nuPlan sets steering, yaw rate and yaw
  /// acceleration to 0 and keeps the logged velocity and acceleration.
  static EgoDynamicState from_log(const scenario::EgoState& s, std::int64_t time_us);
};

/// A planned trajectory: ego states at increasing times (world frame, rear axle).
class Trajectory {
 public:
  Trajectory() = default;
  /// Throws dplan::Error when times do not increase or a pose is not finite.
  explicit Trajectory(std::vector<EgoDynamicState> states);

  const std::vector<EgoDynamicState>& states() const { return states_; }
  bool empty() const { return states_.empty(); }
  std::size_t size() const { return states_.size(); }
  std::int64_t start_time_us() const { return states_.front().time_us; }
  std::int64_t end_time_us() const { return states_.back().time_us; }

  /// Linear interpolation in time of the pose (heading on the unwrapped sequence) and of the
  /// dynamic fields; clamps to the ends.
  EgoDynamicState at(std::int64_t time_us) const;

 private:
  std::vector<EgoDynamicState> states_;
  std::vector<double> unwrapped_heading_;
};

/// Braking in a straight line along the current heading at `decel_mps2` to a stop, `horizon_s`
/// at `dt_s` (speed clamped to [0, 70] m/s; a non-finite state brakes from the origin): what
/// the simulator drives when a plan fails, and the planners' fallback.
Trajectory braking_trajectory(const EgoDynamicState& now, double horizon_s = 8.0,
                              double decel_mps2 = 3.0, double dt_s = 0.1);

}  // namespace dplan::sim

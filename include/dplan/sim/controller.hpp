// nuPlan's ego controller: the LQR tracker (which refits speed and curvature from the plan's
// poses) and the kinematic bicycle model with its actuator filters
// (../shared/spec/nuplan_closed_loop.md, sections 2.2 and 2.3).
//
//   TwoStageController controller(vehicle);
//   EgoDynamicState next = controller.step(current, plan, next_time_us);
#pragma once

#include <string>
#include <vector>

#include "dplan/sim/ego_state.hpp"

namespace dplan::sim {

struct LqrTrackerConfig {
  double q_longitudinal = 10.0;
  double r_longitudinal = 1.0;
  double q_lateral_error = 1.0;
  double q_heading_error = 10.0;
  double q_steering = 0.0;
  double r_lateral = 1.0;
  double discretization_time_s = 0.1;
  int tracking_horizon = 10;
  double jerk_penalty = 1e-4;
  double curvature_rate_penalty = 1e-2;
  double initial_curvature_penalty = 1e-10;
  double stopping_proportional_gain = 0.5;
  double stopping_velocity_mps = 0.2;
  void validate() const;
};

struct BicycleModelConfig {
  double max_steering_angle_rad = 1.0471975511965976;  // pi / 3
  double accel_time_constant_s = 0.2;
  double steering_angle_time_constant_s = 0.05;
  void validate() const;
};

/// Commands from the tracker: rear-axle longitudinal acceleration and steering rate.
struct TrackerCommand {
  double accel = 0.0;
  double steering_rate = 0.0;
};

/// The tracking errors at the current time: lateral (m), heading (rad) and steering angle (rad).
struct LqrErrors {
  double lateral = 0.0;
  double heading = 0.0;
  double steering = 0.0;
};

/// Whose floating-point evaluation order lqr_command follows. The algorithm is one; nuPlan's
/// LQRTracker and tuplan's batched copy (PDM's proposal simulator) round differently in the last
/// bits (velocity v0 + a k dt against a running sum, wrap by fmod against atan2(sin, cos), the
/// gain's division order), and each caller keeps its reference's bits.
enum class LqrNumerics { kNuplan, kTuplan };

/// nuPlan's one-step LQR: below the stopping velocity (reference and ego) a proportional brake;
/// else the longitudinal gain with A = 1, B = horizon dt, and the lateral gain on the horizon's
/// composed linearised error dynamics along the curvatures `kappa` (one per step), at speeds
/// integrated with the new acceleration.
TrackerCommand lqr_command(const LqrTrackerConfig& config, double wheelbase_m, double v0,
                           double v_ref, const LqrErrors& errors, const std::vector<double>& kappa,
                           LqrNumerics numerics);

/// Velocity and curvature profiles fitted to poses sampled every dt (regularised least squares,
/// nuPlan's tracker_utils). M = poses - 1 entries each.
struct ReferenceProfiles {
  std::vector<double> times_s;         ///< sample times (M + 1)
  std::vector<double> velocity;        ///< M
  std::vector<double> acceleration;    ///< M - 1
  std::vector<double> curvature;       ///< M
  std::vector<double> curvature_rate;  ///< M - 1
};

/// poses: rear-axle (x, y, heading) every dt seconds, at least 3 of them.
ReferenceProfiles fit_reference_profiles(const std::vector<double>& times_s,
                                         const std::vector<geometry::Pose2>& poses, double dt,
                                         double jerk_penalty, double curvature_rate_penalty,
                                         double initial_curvature_penalty);

class LqrTracker {
 public:
  explicit LqrTracker(scenario::VehicleParameters vehicle, LqrTrackerConfig config = {});
  /// The command at `state.time_us` to follow `trajectory`.
  TrackerCommand track(const EgoDynamicState& state, const Trajectory& trajectory) const;
  const LqrTrackerConfig& config() const { return config_; }

 private:
  scenario::VehicleParameters vehicle_;
  LqrTrackerConfig config_;
};

class KinematicBicycleModel {
 public:
  explicit KinematicBicycleModel(scenario::VehicleParameters vehicle,
                                 BicycleModelConfig config = {});
  /// One forward-Euler step of dt seconds under the (filtered) commands.
  EgoDynamicState propagate(const EgoDynamicState& state, const TrackerCommand& cmd,
                            double dt) const;

 private:
  scenario::VehicleParameters vehicle_;
  BicycleModelConfig config_;
};

/// Tracker + motion model, as nuPlan's TwoStageController.
class TwoStageController {
 public:
  explicit TwoStageController(const scenario::VehicleParameters& vehicle,
                              LqrTrackerConfig tracker = {}, BicycleModelConfig model = {});
  /// The ego state at `next_time_us` after following `trajectory` from `state`.
  EgoDynamicState step(const EgoDynamicState& state, const Trajectory& trajectory,
                       std::int64_t next_time_us) const;

 private:
  LqrTracker tracker_;
  KinematicBicycleModel model_;
};

}  // namespace dplan::sim

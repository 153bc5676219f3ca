// PDM's batch of IDM policies (BatchIDMPolicy): one per speed-limit fraction, with tuplan's
// acceleration exponent 10, forward Euler and no clamp of the speed at 0
// (../shared/spec/nuplan_closed_loop.md, section 4.4).
//
//   pdm::BatchIdmPolicy idm;                      // fractions 0.2 .. 1.0 of the speed limit
//   idm.update(lane.speed_limit_mps);             // nullopt -> 15 m/s fallback
//   pdm::IdmState next = idm.propagate({progress, v}, lead, /*policy=*/4, 0.1);
#pragma once

#include <optional>
#include <string>
#include <vector>

namespace dplan::planners::pdm {

struct IdmPolicyConfig {
  std::vector<double> speed_limit_fractions = {0.2, 0.4, 0.6, 0.8, 1.0};
  double fallback_target_velocity_mps = 15.0;
  double min_gap_to_lead_agent_m = 1.0;
  double headway_time_s = 1.5;
  double accel_max_mps2 = 1.5;
  double decel_max_mps2 = 3.0;
  double acceleration_exponent = 10.0;
  void validate() const;
  std::string to_string() const;
};

/// Progress along the path (m) and speed (m/s).
struct IdmState {
  double progress = 0.0;
  double velocity = 0.0;
};

/// The leading obstacle as the IDM sees it: its progress along the path, its speed along the
/// ego's heading and the length behind its reference point (0 for objects, half the ego length
/// for the end of the path).
struct LeadState {
  double progress = 0.0;
  double velocity = 0.0;
  double length_rear = 0.0;
};

class BatchIdmPolicy {
 public:
  explicit BatchIdmPolicy(IdmPolicyConfig config = {});

  std::size_t size() const { return config_.speed_limit_fractions.size(); }
  const IdmPolicyConfig& config() const { return config_; }

  /// Target speeds = fraction * speed limit, or fraction * fallback when there is none.
  /// A non-positive limit counts as none (tuplan would divide by zero).
  void update(std::optional<double> speed_limit_mps);
  double target_velocity(std::size_t policy) const { return target_velocities_.at(policy); }
  double max_target_velocity() const;

  /// The clipped IDM acceleration: a (1 - (v / v0)^10 - (s* / s)^2), s = max(gap - l_r, s0).
  double acceleration(const IdmState& state, const LeadState& lead, std::size_t policy) const;
  /// One forward-Euler step: progress += dt v, v += dt a (v may become negative).
  IdmState propagate(const IdmState& state, const LeadState& lead, std::size_t policy,
                     double dt) const;

 private:
  IdmPolicyConfig config_;
  std::vector<double> target_velocities_;
};

}  // namespace dplan::planners::pdm

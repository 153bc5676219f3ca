#include "dplan/planners/pdm/proposal_simulator.hpp"

#include <algorithm>
#include <cmath>

#include "dplan/core/error.hpp"

namespace dplan::planners::pdm {

using geometry::Pose2;

ProposalSimulator::ProposalSimulator(scenario::VehicleParameters vehicle,
                                     sim::LqrTrackerConfig tracker, sim::BicycleModelConfig model)
    : vehicle_(vehicle), tracker_(tracker), model_(std::move(vehicle), model) {
  tracker_.validate();
}

sim::TrackerCommand ProposalSimulator::track(const sim::EgoDynamicState& state,
                                             const std::vector<Pose2>& poses,
                                             const sim::ReferenceProfiles& profiles,
                                             std::size_t index) const {
  const int horizon = tracker_.tracking_horizon;
  const std::size_t num = profiles.velocity.size();
  // Initial errors against the proposal pose at this step.
  const Pose2& ref = poses.at(index);
  const double ex = state.rear_axle.x - ref.x;
  const double ey = state.rear_axle.y - ref.y;
  const double lateral_error = -ex * std::sin(ref.heading) + ey * std::cos(ref.heading);
  const double heading_error = std::atan2(std::sin(state.rear_axle.heading - ref.heading),
                                          std::cos(state.rear_axle.heading - ref.heading));
  const double v0 = state.v_lon;

  // Reference by index: velocity at min(i + N, M - 1), curvatures [i, ref) padded with ref.
  const std::size_t ref_idx = std::min(index + static_cast<std::size_t>(horizon), num - 1);
  const double v_ref = profiles.velocity[ref_idx];
  std::vector<double> kappa(static_cast<std::size_t>(horizon));
  for (std::size_t k = 0; k < kappa.size(); ++k) {
    kappa[k] = index + k < ref_idx ? profiles.curvature[index + k] : profiles.curvature[ref_idx];
  }

  return sim::lqr_command(tracker_, vehicle_.wheelbase_m, v0, v_ref,
                          {lateral_error, heading_error, state.steering_angle}, kappa,
                          sim::LqrNumerics::kTuplan);
}

std::vector<sim::EgoDynamicState> ProposalSimulator::simulate(
    const std::vector<Pose2>& poses, const sim::EgoDynamicState& ego) const {
  if (poses.size() < 3)
    throw Error("ProposalSimulator::simulate: a proposal needs at least 3 poses");
  const double dt = tracker_.discretization_time_s;
  std::vector<double> times(poses.size());
  for (std::size_t i = 0; i < times.size(); ++i) times[i] = static_cast<double>(i) * dt;
  const sim::ReferenceProfiles profiles = sim::fit_reference_profiles(
      times, poses, dt, tracker_.jerk_penalty, tracker_.curvature_rate_penalty,
      tracker_.initial_curvature_penalty);
  const auto step_us = static_cast<std::int64_t>(std::llround(dt * 1e6));
  std::vector<sim::EgoDynamicState> states;
  states.reserve(poses.size());
  states.push_back(ego);
  for (std::size_t i = 0; i + 1 < poses.size(); ++i) {
    const sim::TrackerCommand cmd = track(states.back(), poses, profiles, i);
    sim::EgoDynamicState next = model_.propagate(states.back(), cmd, dt);
    next.time_us = ego.time_us + static_cast<std::int64_t>(i + 1) * step_us;
    states.push_back(next);
  }
  return states;
}

std::vector<std::vector<sim::EgoDynamicState>> ProposalSimulator::simulate(
    const std::vector<std::vector<Pose2>>& proposals, const sim::EgoDynamicState& ego) const {
  std::vector<std::vector<sim::EgoDynamicState>> out;
  out.reserve(proposals.size());
  for (const auto& poses : proposals) out.push_back(simulate(poses, ego));
  return out;
}

}  // namespace dplan::planners::pdm

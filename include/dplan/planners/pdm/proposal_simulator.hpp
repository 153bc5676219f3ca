// PDM's proposal simulation (PDMSimulator): each proposal is tracked by nuPlan's LQR and moved by
// its kinematic bicycle model for 40 steps of 0.1 s from the real ego state. The velocity and
// curvature profiles are fitted once per proposal on its 41 poses; the reference is then read by
// index (min(i + 10, 39)), as tuplan's BatchLQRTracker does. The motion model is
// sim::KinematicBicycleModel itself (../shared/spec/nuplan_closed_loop.md, sections 2.2-2.3, 4.5).
//
//   pdm::ProposalSimulator simulator(vehicle);
//   auto states = simulator.simulate(generator.all_poses(), ego);   // [15][41] EgoDynamicState
#pragma once

#include <vector>

#include "dplan/sim/controller.hpp"

namespace dplan::planners::pdm {

class ProposalSimulator {
 public:
  explicit ProposalSimulator(scenario::VehicleParameters vehicle,
                             sim::LqrTrackerConfig tracker = {},
                             sim::BicycleModelConfig model = {});

  /// The tracker command at step `index` of a proposal (poses 0.1 s apart) with its fitted
  /// profiles, for the current state.
  sim::TrackerCommand track(const sim::EgoDynamicState& state,
                            const std::vector<geometry::Pose2>& poses,
                            const sim::ReferenceProfiles& profiles, std::size_t index) const;

  /// Simulates one proposal: states[0] = ego, states[k] at ego.time_us + k * dt.
  std::vector<sim::EgoDynamicState> simulate(const std::vector<geometry::Pose2>& poses,
                                             const sim::EgoDynamicState& ego) const;
  /// All proposals, [proposal][step].
  std::vector<std::vector<sim::EgoDynamicState>> simulate(
      const std::vector<std::vector<geometry::Pose2>>& proposals,
      const sim::EgoDynamicState& ego) const;

 private:
  scenario::VehicleParameters vehicle_;
  sim::LqrTrackerConfig tracker_;
  sim::KinematicBicycleModel model_;
};

}  // namespace dplan::planners::pdm

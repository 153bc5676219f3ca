// PDM's proposal generator (PDMGenerator): every (path, IDM policy) pair is unrolled along its
// path at 0.1 s, with the leading obstacle searched in the path's corridor of the forecast every
// 0.2 s; the chosen proposal is then continued to the full 8 s trajectory
// (../shared/spec/nuplan_closed_loop.md, section 4.4).
//
//   pdm::ProposalGenerator gen(config, vehicle);
//   gen.generate(ego, observation, paths, idm);          // 15 proposals x 41 poses
//   const auto& poses = gen.poses(4);                    // centerline, fastest policy
//   sim::Trajectory plan = gen.trajectory(best, ego);    // 81 rear-axle states, 0.1 s apart
//
// Kept from tuplan: within one path, the lead record is shared by the policies in turn, so a
// field a policy does not write (length_rear when something is ahead, the speed behind a red
// light) keeps the previous policy's value.
//
// The observation, paths and policies passed to generate() must stay alive until trajectory().
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "dplan/planners/pdm/idm_policy.hpp"
#include "dplan/planners/pdm/observation.hpp"
#include "dplan/planners/pdm/path.hpp"
#include "dplan/sim/ego_state.hpp"

namespace dplan::planners::pdm {

struct GeneratorConfig {
  int proposal_num_poses = 40;
  int trajectory_num_poses = 80;
  double interval_s = 0.1;
  int leading_agent_update_rate = 2;  ///< lead search every 2 steps; copied in between
  /// false: the corridor follows the exact path substring [progress0, progress0 + v_max 8 s]
  /// (the spec). true: tuplan's PDMPath.substring fast path, which keeps only the path vertices
  /// inside that range and so drops the partial segments at both ends (the same on nuPlan's
  /// dense baselines, blind to leads on sparse ones).
  bool vertex_substring = false;
  void validate() const;
  std::string to_string() const;
};

class ProposalGenerator {
 public:
  ProposalGenerator(GeneratorConfig config, scenario::VehicleParameters vehicle);

  /// Unrolls paths.size() x policies.size() proposals, indexed lateral-major
  /// (index = lateral * policies.size() + longitudinal), for proposal_num_poses steps.
  void generate(const sim::EgoDynamicState& ego, const PdmObservation& observation,
                const std::vector<PdmPath>& paths, const BatchIdmPolicy& policies);

  std::size_t num_proposals() const { return lateral_of_.size(); }
  std::size_t lateral_index(std::size_t proposal) const { return lateral_of_.at(proposal); }
  std::size_t longitudinal_index(std::size_t proposal) const {
    return longitudinal_of_.at(proposal);
  }
  /// Rear-axle poses of a proposal at steps 0 .. proposal_num_poses (world frame).
  std::vector<geometry::Pose2> poses(std::size_t proposal) const;
  /// All proposals' poses, [proposal][step].
  std::vector<std::vector<geometry::Pose2>> all_poses() const;
  /// IDM state and lead of a proposal at a step (after generate / trajectory).
  const IdmState& idm_state(std::size_t proposal, int step) const;
  const LeadState& lead(std::size_t proposal, int step) const;
  /// The driving corridor of a path, built at its first lead search; empty before.
  const geometry::Polygon& corridor(std::size_t lateral) const;

  /// Continues `proposal` from proposal_num_poses to trajectory_num_poses with the same logic and
  /// returns its 81 rear-axle poses as a trajectory starting at ego.time_us (velocities and
  /// accelerations 0, as tuplan's state_array_to_ego_states leaves them).
  sim::Trajectory trajectory(std::size_t proposal, const sim::EgoDynamicState& ego);

  struct Corridor;  // defined in the .cpp

 private:
  void update_leading_agents(const std::vector<std::size_t>& batch, int step);
  void update_idm_states(const std::vector<std::size_t>& batch, int step);
  void update_poses(const std::vector<std::size_t>& batch, int step);
  const Corridor& corridor_for(std::size_t lateral, std::size_t proposal);

  GeneratorConfig config_;
  scenario::VehicleParameters vehicle_;
  const PdmObservation* observation_ = nullptr;
  const std::vector<PdmPath>* paths_ = nullptr;
  const BatchIdmPolicy* policies_ = nullptr;
  std::vector<std::size_t> lateral_of_;
  std::vector<std::size_t> longitudinal_of_;
  std::vector<std::vector<geometry::Pose2>> poses_;  // [proposal][step 0 .. trajectory poses]
  std::vector<std::vector<IdmState>> idm_;
  std::vector<std::vector<LeadState>> lead_;
  std::vector<std::shared_ptr<const Corridor>> corridors_;  // per lateral path, this call only
};

}  // namespace dplan::planners::pdm

// PDM-Closed (tuplan_garage, Dauner et al. 2023): a rule-based planner that unrolls 15 IDM
// proposals (3 lateral offsets of the route centerline x 5 speed-limit fractions), simulates them
// with nuPlan's LQR and bicycle model, scores them with a re-implementation of nuPlan's metrics
// against a constant-velocity forecast, and follows the best one, braking in an emergency
// (../shared/spec/nuplan_closed_loop.md, section 4).
//
//   planners::PdmClosedPlanner pdm;                   // tuplan's pdm_closed_planner.yaml
//   sim::SimulationHistory h = sim::simulate(scenario, pdm, config);
//   // after a call: pdm.last_scores(), pdm.last_best_proposal(), pdm.last_emergency_brake()
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "dplan/planners/pdm/centerline.hpp"
#include "dplan/planners/pdm/drivable_area.hpp"
#include "dplan/planners/pdm/emergency_brake.hpp"
#include "dplan/planners/pdm/idm_policy.hpp"
#include "dplan/planners/pdm/observation.hpp"
#include "dplan/planners/pdm/proposal_generator.hpp"
#include "dplan/planners/pdm/proposal_simulator.hpp"
#include "dplan/planners/pdm/route.hpp"
#include "dplan/planners/pdm/scorer.hpp"
#include "dplan/sim/planner.hpp"

namespace dplan::planners {

/// Every number of tuplan's pdm_closed_planner.yaml and of the PDM classes' defaults.
struct PdmClosedConfig {
  int trajectory_num_poses = 80;  ///< output: 80 poses x 0.1 s = 8 s
  int proposal_num_poses = 40;    ///< proposals: 40 poses x 0.1 s = 4 s
  double interval_s = 0.1;
  std::vector<double> lateral_offsets_m = {-1.0, 1.0};
  double map_radius_m = 50.0;
  int centerline_search_depth = 30;  ///< roadblocks ahead for the Dijkstra goal
  int leading_agent_update_rate = 2;
  /// tuplan's vertex-only corridor substring instead of the exact one (see GeneratorConfig).
  bool corridor_vertex_substring = false;
  int observation_sample_resolution = 2;
  pdm::IdmPolicyConfig idm;      ///< fractions 0.2..1.0, fallback 15, s0 1, T 1.5, a 1.5, b 3
  pdm::ForecastConfig forecast;  ///< caps 50 / 25 / 10 / 50 (sampling fields set from above)
  pdm::RouteCorrectionConfig route_correction;
  pdm::ScorerConfig scorer;
  pdm::EmergencyBrakeConfig emergency_brake;
  sim::LqrTrackerConfig tracker;  ///< the proposal simulation: nuPlan's lqr_tracker.yaml
  sim::BicycleModelConfig motion_model;

  /// Throws dplan::ConfigError naming the field.
  void validate() const;
  std::string to_string() const;
};

class PdmClosedPlanner final : public sim::Planner {
 public:
  explicit PdmClosedPlanner(PdmClosedConfig config = {});
  std::string name() const override { return "pdm-closed"; }

  const PdmClosedConfig& config() const { return config_; }
  // State after the last call, for tests and diagnostics.
  const pdm::PdmRoute& route() const { return route_; }
  const std::vector<pdm::PdmPath>& paths() const { return paths_; }
  const std::vector<const scenario::Lane*>& centerline_lanes() const { return centerline_lanes_; }
  const std::vector<double>& last_scores() const { return last_scores_; }
  std::size_t last_best_proposal() const { return last_best_; }
  bool last_emergency_brake() const { return last_brake_; }
  const pdm::PdmObservation& observation() const { return observation_; }
  const pdm::ProposalGenerator& generator() const { return generator_; }
  const pdm::PdmScorer& scorer() const { return scorer_; }
  const std::vector<std::vector<sim::EgoDynamicState>>& last_simulated() const {
    return last_simulated_;
  }

  /// Hybrid planners (diffusion-refine): instead of compute(), scores outside proposals —
  /// rear-axle poses 0.1 s apart from the current state, world frame, at least
  /// proposal_num_poses + 1 of them (the rest is ignored) — with PDM's LQR + bicycle
  /// simulation and scorer, in the situation of `input` (route, drivable area and forecast
  /// updated as compute() does). One score per proposal in [0, 1]; empty when PDM has no route
  /// or centerline to judge by (then `why`, if given, says so). Throws dplan::Error for a
  /// proposal with too few poses.
  std::vector<double> score_proposals(const sim::PlannerInput& input,
                                      const std::vector<std::vector<geometry::Pose2>>& proposals,
                                      std::string* why = nullptr);

 private:
  // Route, drivable area, forecast and (at the first call) the centerline paths for `input`;
  // the lane the ego starts on, or nullptr with out.status / out.message set.
  const scenario::Lane* update_context(const sim::PlannerInput& input, sim::PlannerOutput& out);
  void initialize_impl(const sim::PlannerInitialization& init) override;
  sim::PlannerOutput compute_impl(const sim::PlannerInput& input) override;
  void fallback_route(const sim::EgoDynamicState& ego);

  PdmClosedConfig config_;
  const scenario::Map* map_ = nullptr;
  scenario::VehicleParameters vehicle_;
  std::vector<scenario::ElementId> initial_route_ids_;
  std::size_t iteration_ = 0;
  pdm::PdmRoute route_;
  std::unique_ptr<pdm::DrivableAreaMap> drivable_;
  pdm::PdmObservation observation_;
  pdm::BatchIdmPolicy idm_;
  pdm::ProposalGenerator generator_;
  std::unique_ptr<pdm::ProposalSimulator> simulator_;
  pdm::PdmScorer scorer_;
  std::vector<pdm::PdmPath> paths_;
  std::vector<const scenario::Lane*> centerline_lanes_;
  std::vector<double> last_scores_;
  std::vector<std::vector<sim::EgoDynamicState>> last_simulated_;
  std::size_t last_best_ = 0;
  bool last_brake_ = false;
};

}  // namespace dplan::planners

// nuPlan's IDM planner (idm_planner.yaml): follows the route's centerline found by breadth-first
// search, with IDM longitudinal control against the nearest object in its corridor and red
// lights as obstacles (../shared/spec/nuplan_closed_loop.md, section 3).
//
//   planners::IdmPlanner idm;                 // nuPlan's defaults
//   sim::SimulationHistory h = sim::simulate(scenario, idm, config);
#pragma once

#include <optional>
#include <vector>

#include "dplan/sim/path_geometry.hpp"
#include "dplan/sim/planner.hpp"

namespace dplan::planners {

struct IdmPlannerConfig {
  double target_velocity_mps = 10.0;
  double min_gap_to_lead_agent_m = 1.0;
  double headway_time_s = 1.5;
  double accel_max_mps2 = 1.0;
  double decel_max_mps2 = 3.0;
  int planned_trajectory_samples = 16;
  double planned_trajectory_sample_interval_s = 0.5;
  double occupancy_map_radius_m = 40.0;
  void validate() const;
};

/// One IDM step (forward Euler, exponent `delta`) for an agent at speed v behind a lead `gap`
/// metres ahead (gap already reduced by the lead's rear length): returns the clipped acceleration.
double idm_acceleration(double v, double v_target, double gap, double v_lead, double s0,
                        double headway, double accel_max, double decel_max, double delta);

class IdmPlanner final : public sim::Planner {
 public:
  explicit IdmPlanner(IdmPlannerConfig config = {});
  std::string name() const override { return "idm"; }

  /// The lanes and connectors of the path (after the first call).
  const std::vector<const scenario::Lane*>& route_plan() const { return route_plan_; }

 private:
  void initialize_impl(const sim::PlannerInitialization& init) override;
  sim::PlannerOutput compute_impl(const sim::PlannerInput& input) override;
  void initialize_path(const sim::EgoDynamicState& ego);

  IdmPlannerConfig config_;
  sim::PlannerInitialization init_;
  std::vector<const scenario::Roadblock*> route_blocks_;
  std::vector<scenario::ElementId> candidate_lanes_;
  std::vector<const scenario::Lane*> route_plan_;
  sim::InterpolatedPath path_;
  double target_velocity_ = 10.0;
  bool path_ready_ = false;
};

/// nuPlan's BreadthFirstSearch over lane edges: from `start`, through `candidates` only, until
/// an edge of `target_roadblock` is reached at exactly `target_depth`. When that fails the path
/// to the last edge queued (the deepest) is returned and `found` is false.
std::vector<const scenario::Lane*> breadth_first_search(
    const scenario::Map& map, const scenario::Lane* start,
    const std::vector<scenario::ElementId>& candidates, scenario::ElementId target_roadblock,
    int target_depth, bool* found);

}  // namespace dplan::planners

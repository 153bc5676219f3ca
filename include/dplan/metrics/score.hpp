// nuPlan's closed-loop score (CLS): the 8 scored metrics of one simulated scenario, their
// combination into a scenario score, and the mean over scenarios.
//
//   SimulationHistory h = sim::simulate(scenario, planner, sim_cfg);
//   ScenarioScore s = score_scenario(h, scenario);            // s.score in [0, 1]
//   if (const MetricResult* m = s.find("drivable_area_compliance")) ... m->score ...;
//   Aggregate all = aggregate(scores);                         // all.cls() = 100 * mean score
#pragma once

#include <cstddef>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "dplan/metrics/config.hpp"
#include "dplan/scenario/scenario.hpp"
#include "dplan/sim/simulator.hpp"

namespace dplan::metrics {

// Metric names, exactly nuPlan's.
inline constexpr const char* kNoEgoAtFaultCollisions = "no_ego_at_fault_collisions";
inline constexpr const char* kDrivableAreaCompliance = "drivable_area_compliance";
inline constexpr const char* kDrivingDirectionCompliance = "driving_direction_compliance";
inline constexpr const char* kEgoIsMakingProgress = "ego_is_making_progress";
inline constexpr const char* kEgoProgressAlongExpertRoute = "ego_progress_along_expert_route";
inline constexpr const char* kTimeToCollisionWithinBound = "time_to_collision_within_bound";
inline constexpr const char* kSpeedLimitCompliance = "speed_limit_compliance";
inline constexpr const char* kEgoIsComfortable = "ego_is_comfortable";

/// The four metrics that multiply the score, and the averaged ones, in nuPlan's order.
const std::vector<std::string>& multiplier_metrics();
const std::vector<std::string>& averaged_metrics();

struct MetricResult {
  std::string name;
  /// nullopt when the metric could not be computed (nuPlan: the metric raised); such a metric
  /// is left out of both the product and the weighted sum.
  std::optional<double> score;
  std::map<std::string, double> stats;  ///< what nuPlan reports besides the score
  std::string error;                    ///< why the score is missing
};

/// Where a closed-loop run's failures began, as history iterations (0 .. N-2); nullopt where
/// the failure never happened. For diagnostics and for weighting aggregated training samples.
struct FailureOnsets {
  /// The first at-fault collision (the ones no_ego_at_fault_collisions counts).
  std::optional<std::size_t> at_fault_collision;
  /// The first frame with a footprint corner far outside the drivable area (the frames that
  /// fail drivable_area_compliance).
  std::optional<std::size_t> off_drivable_area;
  /// The first frame whose centre lies on no lane or connector of a route roadblock, after the
  /// ego had been on the route (a scenario with no route never leaves it).
  std::optional<std::size_t> off_route;
  /// The earliest of the three, nullopt when none happened.
  std::optional<std::size_t> first() const;
};

struct ScenarioScore {
  std::string scenario_id;
  std::vector<std::string> tags;  ///< the scenario's tags (its scenario types)
  std::vector<MetricResult> metrics;
  double score = 0.0;  ///< in [0, 1]
  /// About the inputs: "num_samples", "ambiguous_lane_lookups" (points in two lanes).
  std::map<std::string, double> stats;
  FailureOnsets onsets;

  const MetricResult* find(const std::string& name) const;
  /// The metric's score, nullopt when it is missing or None.
  std::optional<double> metric_score(const std::string& name) const;
};

/// Scores one closed-loop history. The history holds iterations 0 .. N-2 (nuPlan's metrics
/// never see the last scenario iteration); history.expert holds the logged ego at 0 .. N-1 (when
/// empty it is rebuilt from the scenario). Throws dplan::Error for an invalid config or a
/// history whose arrays disagree in length.
ScenarioScore score_scenario(const sim::SimulationHistory& history,
                             const scenario::Scenario& scenario, const MetricsConfig& cfg = {});

/// Π multipliers × Σ w·s / Σ w over the metrics whose score is not None (0 when no averaged
/// metric has a score), as nuPlan's WeightedAverageMetricAggregator.
double combine_scores(const std::vector<MetricResult>& metrics, const MetricsConfig& cfg = {});

struct Aggregate {
  double score = 0.0;  ///< mean scenario score in [0, 1] (nuPlan's final_score)
  /// nuPlan's final-score row for each metric: the sum of the non-None scores divided by the
  /// number of all scenarios (a None counts as 0, as in nuPlan's aggregator).
  std::map<std::string, double> metric_means;
  /// Mean scenario score per tag; a scenario counts once for each of its tags, untagged ones
  /// under "untagged".
  std::map<std::string, double> by_type;
  std::map<std::string, std::size_t> type_counts;
  std::size_t num_scenarios = 0;

  double cls() const { return 100.0 * score; }
};

Aggregate aggregate(const std::vector<ScenarioScore>& scores);

}  // namespace dplan::metrics

// Open-loop errors of recorded plans (sim::SimulationConfig::record_plans): the ego plan
// against the logged expert future and the neighbour predictions against the logged tracks,
// at fixed horizons.
//
//   cfg.record_plans = true;
//   SimulationHistory h = sim::simulate(scenario, planner, cfg);
//   OpenLoopResult r = open_loop_metrics(h, scenario);
//   for (const auto& e : r.ego) std::cout << e.horizon_s << " s: ADE " << e.ade_m << '\n';
#pragma once

#include <cstddef>
#include <vector>

#include "dplan/scenario/scenario.hpp"
#include "dplan/sim/simulator.hpp"

namespace dplan::metrics {

struct OpenLoopConfig {
  std::vector<double> horizons_s{1.0, 3.0, 5.0, 8.0};
  double miss_threshold_m = 2.0;  ///< a prediction misses when its FDE exceeds this
  void validate() const;
};

/// Ego plan errors at one horizon: the rear-axle position of the plan at every logged step
/// after the plan's iteration up to the horizon, against the logged ego at that step. Only plans
/// whose horizon the log covers (steps after end_step count: they are the expert future) and
/// that themselves reach the horizon are counted.
struct EgoHorizonError {
  double horizon_s = 0.0;
  std::size_t count = 0;  ///< plans evaluated
  double ade_m = 0.0;     ///< mean over plans of the mean displacement
  double fde_m = 0.0;     ///< mean over plans of the displacement at the horizon
};

/// Neighbour prediction errors at one horizon, over (plan, predicted track) pairs whose track is
/// logged and valid at the horizon step and whose prediction reaches it (matched by track_id).
struct PredictionHorizonError {
  double horizon_s = 0.0;
  std::size_t count = 0;
  double ade_m = 0.0;
  double fde_m = 0.0;
  double miss_rate = 0.0;  ///< share of pairs with FDE > miss_threshold_m
};

struct OpenLoopResult {
  std::size_t num_plans = 0;
  std::vector<EgoHorizonError> ego;
  std::vector<PredictionHorizonError> predictions;
};

/// Empty errors (count 0) when the history has no recorded plans.
OpenLoopResult open_loop_metrics(const sim::SimulationHistory& history,
                                 const scenario::Scenario& scenario,
                                 const OpenLoopConfig& cfg = {});

}  // namespace dplan::metrics

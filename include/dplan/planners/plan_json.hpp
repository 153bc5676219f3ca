// One Diffusion Planner plan for a logged scenario step, as the JSON document `dplan plan`
// writes (plan.json; docs/cli.md) and the Python module's DiffusionPlanner.plan() returns.
//
//   planners::DiffusionPlanner planner({});                 // the shipped model
//   nlohmann::json plan = planners::plan_scenario_step(planner, scenario, /*step=*/20);
//   plan["status"];   plan["ego"][0]["x"];   plan["neighbors"];
#pragma once

#include <cstddef>
#include <nlohmann/json.hpp>

#include "dplan/planners/diffusion_planner.hpp"
#include "dplan/scenario/scenario.hpp"

namespace dplan::planners {

/// Builds the features at `step` from the log, plans once and returns: scenario, step, time_us,
/// checkpoint, status, message, ego_pose, guidance (when the planner is guided), and for an ok
/// plan the ego trajectory (t, x, y, heading, v, a; world frame, Savitzky-Golay velocities over
/// the logged 2.1-s history as in the closed loop), the predicted neighbours and, for K > 1,
/// the K samples. Throws dplan::ConfigError naming `step` when it is outside the scenario and
/// dplan::DataError when the ego state at a needed step is invalid.
nlohmann::json plan_scenario_step(DiffusionPlanner& planner, const scenario::Scenario& scenario,
                                  std::size_t step);

}  // namespace dplan::planners

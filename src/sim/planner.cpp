#include "dplan/sim/planner.hpp"

#include <cmath>

#include "dplan/core/error.hpp"

namespace dplan::sim {

const char* to_string(PlanStatus s) {
  switch (s) {
    case PlanStatus::kOk:
      return "ok";
    case PlanStatus::kFallback:
      return "fallback";
    case PlanStatus::kFailed:
      return "failed";
  }
  return "?";
}

void Planner::initialize(const PlannerInitialization& init) {
  if (init.map == nullptr) throw Error(name() + ": initialize without a map");
  init.vehicle.validate();
  if (needs_log() && init.log == nullptr)
    throw Error(name() + ": this planner replays the log, which was not given");
  initialize_impl(init);
}

PlannerOutput Planner::compute_trajectory(const PlannerInput& input) {
  if (input.ego_history == nullptr || input.ego_history->empty() ||
      input.observation_history == nullptr ||
      input.observation_history->size() != input.ego_history->size()) {
    throw Error(name() + ": compute_trajectory needs aligned, non-empty histories");
  }
  PlannerOutput out = compute_impl(input);
  if (out.status != PlanStatus::kFailed) {
    if (out.trajectory.empty())
      throw Error(name() + ": returned an empty trajectory with status " + to_string(out.status));
    if (out.trajectory.start_time_us() > input.time_us) {
      throw Error(name() + ": trajectory starts after the current time");
    }
  }
  return out;
}

}  // namespace dplan::sim

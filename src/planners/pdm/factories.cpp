// The planners of the PDM module, for the registry (dplan_planner_module in CMakeLists.txt).
#include "dplan/planners/pdm_closed_planner.hpp"
#include "dplan/planners/registry.hpp"

namespace dplan::planners {

std::vector<PlannerFactory> pdm_planner_factories() {
  PlannerFactory f;
  f.name = "pdm-closed";
  f.order = 30;
  f.make = [](const PlannerOptions&) -> std::unique_ptr<sim::Planner> {
    return std::make_unique<PdmClosedPlanner>();
  };
  return {f};
}

}  // namespace dplan::planners

// The Diffusion Planner for the registry (dplan_planner_module in CMakeLists.txt), and its
// configuration from the planners' one options type.
#include "dplan/planners/diffusion_planner.hpp"
#include "dplan/planners/registry.hpp"

namespace dplan::planners {

DiffusionPlannerConfig diffusion_config_from(const PlannerOptions& options,
                                             std::int64_t default_samples) {
  DiffusionPlannerConfig cfg;
  cfg.checkpoint = options.checkpoint;
  cfg.device = options.device;
  cfg.threads = options.threads;
  cfg.samples = options.samples > 0 ? options.samples : default_samples;
  cfg.seed = options.seed;
  cfg.temperature = options.temperature;
  cfg.solver_steps = options.solver_steps;
  cfg.guide = options.guide;
  cfg.guide_scale = options.guide_scale;
  cfg.guide_mode = options.guide_mode;
  cfg.use_speed_limits = options.use_speed_limits;
  return cfg;
}

std::string diffusion_checkpoint(const PlannerOptions& options) {
  return options.checkpoint.empty() ? default_checkpoint() : options.checkpoint;
}

std::vector<PlannerFactory> diffusion_planner_factories() {
  PlannerFactory f;
  f.name = "diffusion";
  f.order = 40;
  f.make = [](const PlannerOptions& o) -> std::unique_ptr<sim::Planner> {
    return std::make_unique<DiffusionPlanner>(diffusion_config_from(o, 1));
  };
  f.checkpoint = diffusion_checkpoint;
  return {f};
}

}  // namespace dplan::planners

#include "dplan/planners/registry.hpp"

#include "dplan/core/error.hpp"
#include "dplan/planners/idm_planner.hpp"
#include "dplan/planners/log_replay_planner.hpp"
#ifdef DPLAN_HAVE_PDM  // set by src/planners/pdm/CMakeLists.txt
#include "dplan/planners/pdm_closed_planner.hpp"
#endif
#ifdef DPLAN_HAVE_DIFFUSION  // set by src/planners/diffusion/CMakeLists.txt
#include "dplan/planners/diffusion_planner.hpp"
#endif
#ifdef DPLAN_HAVE_DIFFUSION_REFINE  // both of the above
#include "dplan/planners/diffusion_refine_planner.hpp"
#endif

namespace dplan::planners {

std::vector<std::string> planner_names() {
  std::vector<std::string> names{"log-replay", "constant-velocity", "idm"};
#ifdef DPLAN_HAVE_PDM
  names.emplace_back("pdm-closed");
#endif
#ifdef DPLAN_HAVE_DIFFUSION
  names.emplace_back("diffusion");
#endif
#ifdef DPLAN_HAVE_DIFFUSION_REFINE
  names.emplace_back("diffusion-refine");
#endif
  return names;
}

std::string planner_checkpoint(const std::string& name, const PlannerOptions& options) {
#ifdef DPLAN_HAVE_DIFFUSION
  if (name.rfind("diffusion", 0) == 0)
    return options.checkpoint.empty() ? default_checkpoint() : options.checkpoint;
#endif
  (void)name;
  (void)options;
  return "";
}

std::unique_ptr<sim::Planner> make_planner(const std::string& name, const PlannerOptions& options) {
  if (name == "log-replay") return std::make_unique<LogReplayPlanner>();
  if (name == "constant-velocity") return std::make_unique<ConstantVelocityPlanner>();
  if (name == "idm") return std::make_unique<IdmPlanner>();
#ifdef DPLAN_HAVE_PDM
  if (name == "pdm-closed") return std::make_unique<PdmClosedPlanner>();
#endif
#ifdef DPLAN_HAVE_DIFFUSION
  auto diffusion_config = [&options](std::int64_t default_samples) {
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
  };
  if (name == "diffusion") return std::make_unique<DiffusionPlanner>(diffusion_config(1));
#endif
#ifdef DPLAN_HAVE_DIFFUSION_REFINE
  if (name == "diffusion-refine") {
    DiffusionRefineConfig cfg;
    cfg.diffusion = diffusion_config(cfg.diffusion.samples);
    return std::make_unique<DiffusionRefinePlanner>(cfg);
  }
#endif
  std::string known;
  for (const auto& n : planner_names()) known += (known.empty() ? "" : ", ") + n;
  throw ConfigError("command line", "--planner",
                    "unknown planner '" + name + "' (known: " + known + ")");
}

}  // namespace dplan::planners

// Planners by name, for the CLI and the benchmarks.
//
//   auto planner = planners::make_planner("pdm-closed", {});
//   sim::SimulationHistory h = sim::simulate(scenario, *planner, config);
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "dplan/sim/planner.hpp"

namespace dplan::planners {

struct PlannerOptions {
  std::string checkpoint;  ///< learned planners: the weights (empty: the shipped model)
  std::string device = "cpu";
  int threads = 1;
  std::int64_t samples = 0;  ///< learned planners: samples per plan (0: the planner's default)
  std::uint64_t seed = 0;    ///< learned planners: noise seed (per scenario)
  double temperature = 0.5;  ///< diffusion planner: x_T = temperature * N(0, I)
  std::int64_t solver_steps = 10;  ///< diffusion planner: DPM-Solver++ steps
  /// Diffusion planner: guidance specs (`--guide`), their scale and mode (docs/guidance.md).
  std::vector<std::string> guide;
  double guide_scale = 1.0;
  std::string guide_mode = "network";
  bool use_speed_limits = true;  ///< diffusion planner: false masks lane speed limits
};

/// "log-replay", "constant-velocity", "idm", and what the modules of this build add
/// ("pdm-closed", "diffusion", "diffusion-refine"). Throws dplan::ConfigError for an unknown
/// name, listing the known ones.
std::unique_ptr<sim::Planner> make_planner(const std::string& name, const PlannerOptions& options);
std::vector<std::string> planner_names();

/// How a module contributes planners: each planner module has a function
/// `std::vector<PlannerFactory> <module>_planner_factories()` that its CMakeLists.txt names
/// with dplan_planner_module(); the registry calls every one of them once (the generated
/// dplan/planners/modules.inc), so the registry knows no module by name.
struct PlannerFactory {
  std::string name;
  int order = 0;  ///< position in planner_names()
  std::function<std::unique_ptr<sim::Planner>(const PlannerOptions&)> make;
  /// The weights it plans with under these options (learned planners only).
  std::function<std::string(const PlannerOptions&)> checkpoint;
};

/// The weights a learned planner of this name plans with under these options: the
/// checkpoint option, or the shipped model it falls back to; "" for planners without weights.
std::string planner_checkpoint(const std::string& name, const PlannerOptions& options);

}  // namespace dplan::planners

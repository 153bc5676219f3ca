// Planners by name, for the CLI and the benchmarks.
//
//   auto planner = planners::make_planner("pdm-closed", {});
//   sim::SimulationHistory h = sim::simulate(scenario, *planner, config);
#pragma once

#include <cstdint>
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

/// "log-replay", "constant-velocity", "idm", "pdm-closed" (and the learned planners once
/// built). Throws dplan::ConfigError for an unknown name, listing the known ones.
std::unique_ptr<sim::Planner> make_planner(const std::string& name, const PlannerOptions& options);
std::vector<std::string> planner_names();

/// The weights a learned planner of this name plans with under these options: the
/// checkpoint option, or the shipped model it falls back to; "" for planners without weights.
std::string planner_checkpoint(const std::string& name, const PlannerOptions& options);

}  // namespace dplan::planners

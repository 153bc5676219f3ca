// "Diffusion Planner w/ refine" (the paper's hybrid row), as `diffusion-refine`: K (guided or
// unguided) Diffusion Planner samples and lateral offsets of each are tracked by PDM's LQR and
// bicycle model and scored with PDM-Closed's scorer in the current situation; the best one is
// driven. Only the selection is rule-based; every candidate is a diffusion sample.
//
//   DiffusionRefineConfig cfg;                  // 8 samples, offsets -1 / 0 / +1 m
//   cfg.diffusion.guide = {"collision"};        // optional guidance of the samples
//   DiffusionRefinePlanner planner(cfg);
//   sim::SimulationHistory h = sim::simulate(scenario, planner, sim_config);
//   planner.last_scores();                      // [candidate], candidate = sample * offsets + offset
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "dplan/planners/diffusion_planner.hpp"
#include "dplan/planners/pdm_closed_planner.hpp"

namespace dplan::planners {

struct DiffusionRefineConfig {
  DiffusionPlannerConfig diffusion = [] {
    DiffusionPlannerConfig c;
    c.samples = 8;
    return c;
  }();
  /// Candidates per sample: the sample shifted sideways by each offset (0 = the sample itself),
  /// metres to the left, blended in over `offset_blend_s` with a smoothstep (a shift from the
  /// first pose on would be a jump).
  std::vector<double> lateral_offsets_m = {0.0, -1.0, 1.0};
  double offset_blend_s = 2.0;
  PdmClosedConfig pdm;  ///< its scorer, tracker and forecast judge the candidates

  /// Throws dplan::ConfigError naming the field.
  void validate() const;
};

/// Sideways shift of rear-axle poses 0.1 s apart (the first at 0.1 s): pose i moves by
/// offset * smoothstep(min(1, (i + 1) * 0.1 / blend_s)) along its left normal.
std::vector<geometry::Pose2> shift_laterally(const std::vector<geometry::Pose2>& poses,
                                             double offset_m, double blend_s);

class DiffusionRefinePlanner final : public sim::Planner {
 public:
  explicit DiffusionRefinePlanner(DiffusionRefineConfig config = {});
  std::string name() const override { return "diffusion-refine"; }

  const DiffusionRefineConfig& config() const { return config_; }
  DiffusionPlanner& diffusion() { return diffusion_; }
  /// After a call: PDM's score of every candidate (empty when PDM could not judge: no route),
  /// and the index of the one driven.
  const std::vector<double>& last_scores() const { return last_scores_; }
  std::size_t last_choice() const { return last_choice_; }

 private:
  void initialize_impl(const sim::PlannerInitialization& init) override;
  sim::PlannerOutput compute_impl(const sim::PlannerInput& input) override;

  DiffusionRefineConfig config_;
  DiffusionPlanner diffusion_;
  PdmClosedPlanner pdm_;
  sim::PlannerInitialization init_;
  std::vector<double> last_scores_;
  std::size_t last_choice_ = 0;
};

}  // namespace dplan::planners

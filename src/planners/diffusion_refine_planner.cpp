// Compiled into dplan_planners when both PDM-Closed and the Diffusion Planner are built
// (src/planners/diffusion/CMakeLists.txt).
#include "dplan/planners/diffusion_refine_planner.hpp"

#include <algorithm>
#include <cmath>

#include "dplan/core/error.hpp"
#include "dplan/features/feature_builder.hpp"
#include "dplan/features/sim_adapter.hpp"
#include "dplan/planners/registry.hpp"

namespace dplan::planners {

void DiffusionRefineConfig::validate() const {
  diffusion.validate();
  pdm.validate();
  if (lateral_offsets_m.empty())
    throw ConfigError("diffusion-refine", "lateral_offsets_m", "must not be empty");
  for (double o : lateral_offsets_m) {
    if (!std::isfinite(o) || std::abs(o) > 5.0)
      throw ConfigError("diffusion-refine", "lateral_offsets_m", "must be finite, within 5 m");
  }
  if (!(offset_blend_s > 0.0) || !std::isfinite(offset_blend_s))
    throw ConfigError("diffusion-refine", "offset_blend_s", "must be > 0");
}

std::vector<geometry::Pose2> shift_laterally(const std::vector<geometry::Pose2>& poses,
                                             double offset_m, double blend_s) {
  std::vector<geometry::Pose2> out = poses;
  if (offset_m == 0.0) return out;
  for (std::size_t i = 0; i < out.size(); ++i) {
    const double u = std::min(1.0, static_cast<double>(i + 1) * 0.1 / blend_s);
    const double d = offset_m * u * u * (3.0 - 2.0 * u);
    out[i].x -= d * std::sin(out[i].heading);
    out[i].y += d * std::cos(out[i].heading);
  }
  return out;
}

DiffusionRefinePlanner::DiffusionRefinePlanner(DiffusionRefineConfig config)
    : config_([&] {
        config.validate();
        return std::move(config);
      }()),
      diffusion_(config_.diffusion),
      pdm_(config_.pdm) {}

void DiffusionRefinePlanner::initialize_impl(const sim::PlannerInitialization& init) {
  init_ = init;
  diffusion_.initialize(init);
  pdm_.initialize(init);
  last_scores_.clear();
  last_choice_ = 0;
}

sim::PlannerOutput DiffusionRefinePlanner::compute_impl(const sim::PlannerInput& input) {
  sim::PlannerOutput out;
  const sim::EgoDynamicState& now = input.ego();
  last_scores_.clear();
  last_choice_ = 0;
  DiffusionPlan plan;
  try {
    const auto& fc = diffusion_.config().features;
    const features::FeatureSample s =
        features::build_features(features::from_planner_input(input, init_, fc), fc);
    plan = diffusion_.plan_sample(s, now.time_us, init_.map);
  } catch (const std::exception& e) {
    plan.status = sim::PlanStatus::kFallback;
    plan.message = std::string("features: ") + e.what();
  }
  if (plan.status != sim::PlanStatus::kOk) {
    out.trajectory = sim::braking_trajectory(now);
    out.status = plan.status;
    out.message = plan.message;
    return out;
  }
  // Candidates, sample-major: PDM's proposals start at the current rear axle.
  std::vector<std::vector<geometry::Pose2>> futures, proposals;
  for (const auto& sample : plan.samples) {
    for (double offset : config_.lateral_offsets_m) {
      futures.push_back(shift_laterally(sample, offset, config_.offset_blend_s));
      std::vector<geometry::Pose2> p{now.rear_axle};
      p.insert(p.end(), futures.back().begin(), futures.back().end());
      proposals.push_back(std::move(p));
    }
  }
  std::string why;
  try {
    last_scores_ = pdm_.score_proposals(input, proposals, &why);
  } catch (const std::exception& e) {
    why = e.what();
  }
  if (!last_scores_.empty()) last_choice_ = pdm::argmax(last_scores_);
  try {
    const std::vector<sim::EgoDynamicState> history(input.ego_history->begin(),
                                                    input.ego_history->end());
    out.trajectory = trajectory_from_poses(futures.at(last_choice_), history, 0.1);
    out.predictions = std::move(plan.predictions);
    // Not a failure: the unrefined sample is driven (PDM had nothing to judge by).
    if (last_scores_.empty()) out.message = "diffusion-refine: unscored (" + why + ")";
  } catch (const std::exception& e) {
    out.trajectory = sim::braking_trajectory(now);
    out.status = sim::PlanStatus::kFallback;
    out.message = std::string("trajectory: ") + e.what();
  }
  return out;
}

std::vector<PlannerFactory> diffusion_refine_planner_factories() {
  PlannerFactory f;
  f.name = "diffusion-refine";
  f.order = 50;
  f.make = [](const PlannerOptions& o) -> std::unique_ptr<sim::Planner> {
    DiffusionRefineConfig cfg;
    cfg.diffusion = diffusion_config_from(o, cfg.diffusion.samples);
    return std::make_unique<DiffusionRefinePlanner>(cfg);
  };
  f.checkpoint = diffusion_checkpoint;
  return {f};
}

}  // namespace dplan::planners

// The Diffusion Planner in the closed loop (the official nuPlan wrapper, spec/official_model.md
// section 7): features from the history buffer, the observation normalizer, one encoder pass
// and DPM-Solver++, the ego plan turned into a world-frame trajectory with Savitzky-Golay
// velocities and accelerations (nuPlan's transform_predictions_to_states), and the neighbours'
// predictions.
//
//   DiffusionPlannerConfig cfg;                 // the shipped model, 1 sample, temperature 0.5
//   cfg.checkpoint = "run/model.dpt";
//   DiffusionPlanner planner(cfg);              // throws CheckpointError for a bad file
//   sim::SimulationHistory h = sim::simulate(scenario, planner, sim_config);
//
// Guidance (with the guidance module built): `cfg.guide = {"collision:1", "drivable"}` or
// planner.set_guidance({"speed:0.5,v_low=10,v_high=14"}) at run time; see docs/guidance.md.
//
// A plan that fails (bad input, non-finite output) becomes a braking fallback along the current
// heading with PlanStatus::kFallback and the reason; the simulator records it and carries on.
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "dplan/features/feature_config.hpp"
#include "dplan/features/feature_sample.hpp"
#include "dplan/sim/planner.hpp"

namespace dplan::planners {

struct DiffusionPlannerConfig {
  std::string checkpoint;  ///< .dpt or official-key .npz; empty: default_checkpoint()
  std::string device = "cpu";
  int threads = 1;  ///< intra-op threads while planning, then the caller's again (0: libtorch's)
  std::int64_t samples = 1;  ///< K samples per plan; the driven plan is sample 0
  double temperature = 0.5;  ///< x_T = temperature * N(0, I) (official 0.5)
  std::int64_t solver_steps = 10;
  std::uint64_t seed = 0;        ///< the noise generator is re-seeded at every initialisation
  bool use_route = true;         ///< false: route lanes zeroed (the multi-modality experiment)
  bool use_speed_limits = true;  ///< false: lane speed limits masked from the model
  features::FeatureConfig features;
  /// Classifier guidance: `--guide` specs ("collision:1", "speed:0.5,v_low=10,v_high=14",
  /// "comfort", "drivable", "collision-official"); empty: unguided. Needs the guidance module.
  std::vector<std::string> guide;
  double guide_scale = 1.0;            ///< multiplies every energy's weight
  std::string guide_mode = "network";  ///< "network" (through the DiT) or "x0" (straight through)

  void validate() const;
};

/// The shipped model (the CLI's --checkpoint defaults to $DPLAN_MODEL before this): for installed
/// code (PREFIX/bin/dplan, a program in PREFIX/bin, the Python module in
/// PREFIX/lib/python3/dist-packages/dplan), PREFIX/share/dplan/models/dplan-world.dpt when it
/// exists; else models/dplan-world.dpt of the source tree the library was built from.
std::string default_checkpoint();

struct PlannerOptions;  // dplan/planners/registry.hpp

/// The planner's configuration from the registry's options (`samples` 0: `default_samples`).
DiffusionPlannerConfig diffusion_config_from(const PlannerOptions& options,
                                             std::int64_t default_samples = 1);
/// The weights a diffusion planner plans with under these options: the checkpoint option, or
/// default_checkpoint().
std::string diffusion_checkpoint(const PlannerOptions& options);

/// One plan in the world frame.
struct DiffusionPlan {
  sim::PlanStatus status = sim::PlanStatus::kOk;
  std::string message;
  std::vector<std::int64_t> times_us;                 ///< [80] now + 0.1 s ... now + 8 s
  std::vector<geometry::Pose2> ego;                   ///< [80] rear axle, world frame
  std::vector<std::vector<geometry::Pose2>> samples;  ///< [K][80] (K >= 1; samples[0] == ego)
  std::vector<sim::Prediction> predictions;           ///< the predicted neighbours (world frame)
  /// With guidance: each term's (unweighted) energy of the driven plan (sample 0).
  std::vector<std::pair<std::string, double>> energies;
};

/// nuPlan's transform_predictions_to_states: a world-frame trajectory starting with the current
/// state (history.back()), then `poses` at history.back().time_us + (i + 1) * dt, with
/// velocities and accelerations from Savitzky-Golay derivatives (window 5, order 2) over the
/// history poses and the plan, in each pose's body frame.
sim::Trajectory trajectory_from_poses(const std::vector<geometry::Pose2>& poses,
                                      const std::vector<sim::EgoDynamicState>& history,
                                      double dt_s = 0.1);

class DiffusionPlanner final : public sim::Planner {
 public:
  explicit DiffusionPlanner(DiffusionPlannerConfig config);
  DiffusionPlanner(const DiffusionPlanner&) = delete;
  DiffusionPlanner& operator=(const DiffusionPlanner&) = delete;
  DiffusionPlanner(DiffusionPlanner&&) = delete;
  DiffusionPlanner& operator=(DiffusionPlanner&&) = delete;
  ~DiffusionPlanner() override;

  std::string name() const override { return "diffusion"; }
  const DiffusionPlannerConfig& config() const { return config_; }

  /// Plans from features already built (ego frame given by sample.ego_pose, which must be set),
  /// at time `now_us`. Never throws for bad values: returns a plan with a non-ok status.
  /// `map` is needed by drivable-area guidance only (without it such a plan falls back).
  DiffusionPlan plan_sample(const features::FeatureSample& sample, std::int64_t now_us,
                            const scenario::Map* map = nullptr);

  /// Replaces the guidance (specs as DiffusionPlannerConfig::guide; empty: none). Throws
  /// dplan::ConfigError naming the bad spec and field; the old guidance stays then.
  void set_guidance(const std::vector<std::string>& specs, double scale = 1.0,
                    const std::string& mode = "network");

  /// Re-seeds the noise generator (initialize() does this with config().seed).
  void reseed(std::uint64_t seed);

 private:
  void initialize_impl(const sim::PlannerInitialization& init) override;
  sim::PlannerOutput compute_impl(const sim::PlannerInput& input) override;

  struct Impl;
  DiffusionPlannerConfig config_;
  std::unique_ptr<Impl> impl_;
  sim::PlannerInitialization init_;
};

}  // namespace dplan::planners

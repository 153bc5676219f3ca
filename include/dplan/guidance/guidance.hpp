// Classifier guidance at inference: a weighted sum of energies steers DPM-Solver++ through the
// x0 estimate at each solver evaluation, without retraining. With energy E, scale s and
// g = dE/dx_t (through the network) or dE/dx0_hat (straight through), both in normalized
// space, the solver uses
//
//   x0_guided = x0_hat - s * (sigma_t^2 / alpha_t) * g
//
// which is eps_guided = eps + s * sigma_t * g (the official model_wrapper, spec section 4.1,
// with E = -reward). Each energy has its weight, diffusion-time window and mode.
//
//   Guidance g(GuidanceConfig::from_specs({"collision:1", "speed:0.5,v_low=10,v_high=14"}));
//   GuidanceScene scene = scene_from_inputs(raw_inputs);          // B rows, metres
//   model::PlanOptions opt;
//   opt.guidance = g.hook(scene);                                 // B*K rows handled inside
//   auto r = model::plan(net, norm.state, normalized_inputs, opt, gen);
#pragma once

#include <torch/types.h>

#include <memory>
#include <string>
#include <vector>

#include "dplan/guidance/energy.hpp"
#include "dplan/guidance/guide_spec.hpp"
#include "dplan/model/inference.hpp"
#include "dplan/model/inputs.hpp"

namespace dplan::guidance {

struct GuidanceConfig {
  std::vector<GuideSpec> energies;
  double scale = 1.0;  ///< s, multiplies every energy's weight
  /// Mode and window of the energies whose spec does not set them (t_min < t <= t_max).
  GuidanceMode mode = GuidanceMode::kThroughNetwork;
  double t_min = 0.0;
  double t_max = 0.5;
  /// Largest change of any plan point (x, y) per evaluation, metres (0: no limit).
  double max_shift_m = 0.0;

  /// From `--guide` strings; `mode` "network" or "x0". Throws dplan::ConfigError.
  static GuidanceConfig from_specs(const std::vector<std::string>& specs, double scale = 1.0,
                                   const std::string& mode = "network");
  bool empty() const { return energies.empty(); }
  void validate() const;
  std::string to_string() const;
};

/// What guidance did at each solver evaluation (for diagnostics and tests).
struct GuidanceTrace {
  struct Evaluation {
    std::int64_t index = 0;
    double t = 0.0;
    int active_terms = 0;
    double energy = 0.0;       ///< weighted energy of the x0 estimate, mean over rows
    double max_shift_m = 0.0;  ///< largest (x, y) change of a plan point, metres
  };
  std::vector<Evaluation> evaluations;
};

/// One term's energy of a set of plans.
struct TermEnergy {
  std::string name;
  double weight = 1.0;
  torch::Tensor energy;  ///< [R], unweighted
};

class Guidance {
 public:
  explicit Guidance(GuidanceConfig config);
  Guidance(const Guidance&) = delete;
  Guidance& operator=(const Guidance&) = delete;
  Guidance(Guidance&&) noexcept;
  Guidance& operator=(Guidance&&) noexcept;
  ~Guidance();

  const GuidanceConfig& config() const { return config_; }
  bool empty() const;
  /// True when an energy needs the drivable-area field (GuidanceScene::sdf).
  bool needs_map() const;
  /// The grid the drivable energy wants its field on (the first drivable term's).
  SdfGrid sdf_grid() const;

  /// The hook for model::PlanOptions::guidance. `scene` has one row per scene (B) or per plan
  /// row (B*K). `trace`, if given, receives one entry per evaluation.
  model::GuidanceFn hook(GuidanceScene scene,
                         const std::shared_ptr<GuidanceTrace>& trace = nullptr) const;

  /// Every term's energy of plans `prediction` [R, 11, 80, 4] (metres, the layout of
  /// model::PlanResult::prediction; scene rows as for hook()), at t = 0, without gradients.
  std::vector<TermEnergy> evaluate(const torch::Tensor& prediction,
                                   const GuidanceScene& scene) const;

 private:
  struct Term;
  GuidanceConfig config_;
  std::vector<std::shared_ptr<const Term>> terms_;
};

/// The scene rows of raw (un-normalized, metres) model inputs: neighbour sizes and presence of
/// the first `neighbors` neighbour rows (the predicted ones). No sdf.
GuidanceScene scene_from_inputs(const model::ModelInputs& raw, std::int64_t neighbors = 10);

}  // namespace dplan::guidance

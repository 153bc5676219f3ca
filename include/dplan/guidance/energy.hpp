// Guidance energies: differentiable costs of an ego plan that classifier guidance lowers at
// inference time (the paper's Section 3.3). One small interface; Guidance composes a weighted
// sum of them (see guidance.hpp).
//
//   SpeedEnergy speed({/*v_low_mps=*/10.0, /*v_high_mps=*/14.0});
//   EnergyInput in{plan, neighbors, &scene, /*t=*/0.0};     // plan [R, 80, 4] metres
//   torch::Tensor e = speed(in);                            // [R], 0 inside the band
//   auto g = torch::autograd::grad({e.sum()}, {plan})[0];   // d e / d plan
#pragma once

#include <torch/types.h>

#include <cstdint>
#include <string>

namespace dplan::guidance {

/// The grid of a drivable-area signed distance field: nodes (x_min + i res, y_min + j res),
/// i < width, j < height, in the ego frame of the plan (metres).
struct SdfGrid {
  double x_min_m = -40.0;
  double y_min_m = -80.0;
  double resolution_m = 0.5;
  std::int64_t width = 481;   ///< nodes along x (to x_min + 240 m)
  std::int64_t height = 321;  ///< nodes along y (to y_min + 160 m)

  void validate() const;  ///< throws dplan::ConfigError
};

/// What an energy may read about the scene besides the plan; one row per plan row R (scene
/// rows repeated for K samples: row b*K + k). Tensors may be undefined when no energy needs them.
struct GuidanceScene {
  torch::Tensor neighbor_size;   ///< [R, N, 2] length, width of the neighbours now, metres
  torch::Tensor neighbor_valid;  ///< [R, N] bool: the neighbour is present now
  torch::Tensor sdf;  ///< [R, H, W] signed distance to the drivable area, metres, > 0 outside
  /// [R, 4] the ego's velocity and acceleration now (vx, vy, ax, ay, ego frame, m/s and
  /// m/s^2): where the comfort energy's plan starts from. Undefined: from the current pose only.
  torch::Tensor ego_motion;
  SdfGrid grid;  ///< geometry of `sdf`

  /// Rows (the first dimension of whichever tensor is defined; 0 if none).
  std::int64_t rows() const;
  /// Every row repeated k times (rows b*k + j), for K samples per scene.
  GuidanceScene repeat_interleave(std::int64_t k) const;
  GuidanceScene to(const torch::Device& device) const;
};

struct EnergyInput {
  /// [R, T, 4] (x, y, cos, sin) of the ego rear axle at 0.1 s .. T * 0.1 s, ego frame at the
  /// current time (the current pose is the origin), metres. Differentiable.
  torch::Tensor ego;
  /// [R, N, T, 4] (x, y, cos, sin) predicted neighbour box centres, ego frame, metres.
  /// Constants to the energies (they detach them).
  torch::Tensor neighbors;
  const GuidanceScene* scene = nullptr;
  /// Diffusion time of the estimate the plan comes from (0 for a final sample).
  double t = 0.0;
  /// Set by guidance: [T, 2] per-metre divisors of x and y at each future point. Energies with a
  /// Gauss-Newton step (comfort) then keep their value but hand back -step / newton_metric as their
  /// gradient with respect to the positions; guidance sets it to std^2 f / min(1, f) (std: metres
  /// per normalized unit of the ego plan's x, y at each point, StateNormalizer::ego_position_scale;
  /// f = weight * scale * sigma^2 / alpha, the factor of its shift), so the shift is min(1, f)
  /// times the step in metres. Undefined: every energy gives its true gradient.
  torch::Tensor newton_metric = {};
};

/// Psi(x) = e^x - x - 1: the paper's barrier e^x - x less its constant, so that Psi(0) = 0 and
/// an energy is exactly 0 where its constraint holds (the gradient is the paper's).
torch::Tensor psi(const torch::Tensor& x);

/// Psi(x) up to x = cap, its tangent beyond: Psi(cap) + (e^cap - 1) (x - cap). Continuous with
/// a continuous slope, and the slope never exceeds e^cap - 1, so that a point far outside its
/// constraint (a plan 100 m off the road) is pulled back at a bounded rate instead of e^100.
torch::Tensor psi_bounded(const torch::Tensor& x, double cap);

/// The plan [R, T, 4] unchanged in value, with the gradient g of (x, y) that flows back
/// through it replaced by P g, P = M M^T / (M M^T)_TT, M = L L (L: the lower-triangular ones;
/// p = M a for accelerations a): the gradient with respect to the plan's accelerations, mapped
/// back to points. An end-point gradient becomes a smooth ramp (point i moves about
/// 1.5 (i / T)^2 as far as the end point early on, the end point exactly as far): the speed
/// changes gradually from the current one instead of the last point being pulled away.
torch::Tensor acceleration_space_gradient(const torch::Tensor& ego);

class Energy {
 public:
  Energy() = default;
  Energy(const Energy&) = delete;
  Energy& operator=(const Energy&) = delete;
  Energy(Energy&&) = delete;
  Energy& operator=(Energy&&) = delete;
  virtual ~Energy() = default;

  /// The spec name ("collision", "speed", ...).
  virtual std::string name() const = 0;
  /// The parameters, for logs and run directories.
  virtual std::string to_string() const = 0;
  /// True when the energy reads GuidanceScene::sdf.
  virtual bool needs_map() const { return false; }
  /// True when the energy reads the neighbours.
  virtual bool needs_neighbors() const { return false; }
  /// True when straight-through guidance should take this energy's gradient in acceleration
  /// space (acceleration_space_gradient): energies of the plan's overall pace, whose gradient
  /// with respect to the points sits at the end point alone (path length telescopes).
  virtual bool acceleration_space() const { return false; }

  /// [R] energies, differentiable with respect to input.ego. Checks shapes (c10::Error).
  torch::Tensor operator()(const EnergyInput& input) const;

 private:
  virtual torch::Tensor evaluate(const EnergyInput& input) const = 0;
};

}  // namespace dplan::guidance

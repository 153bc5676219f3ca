// The settings of the official training augmentation (see augmentation.hpp for what they do),
// apart from the tensors so that configs parse without libtorch.
#pragma once

#include <array>

namespace dplan::train {

struct AugmentationConfig {
  bool enabled = true;  ///< false: re-centring only (the paper's "w/o augmentation")
  bool interpolate =
      true;  ///< false: keep the logged future after perturbing ("w/o interpolation")
  double probability = 0.5;    ///< a sample is perturbed when rand >= probability (official)
  double min_speed_mps = 2.0;  ///< ... and |vx| >= this
  /// Uniform noise bounds on [x, y, yaw, vx, vy, ax, ay, steering, yaw_rate].
  std::array<double, 9> low{0.0, -0.75, -0.35, -1.0, -0.5, -0.2, -0.1, 0.0, 0.0};
  std::array<double, 9> high{0.0, 0.75, 0.35, 1.0, 0.5, 0.2, 0.1, 0.0, 0.0};
  double yaw_rate_clip = 0.85;  ///< rad/s, after the noise
  double wheelbase_m = 3.089;   ///< Pacifica, for the recomputed steering angle
  void validate() const;
};

}  // namespace dplan::train

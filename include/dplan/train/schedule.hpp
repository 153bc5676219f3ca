// The official learning-rate schedule (SequentialLR stepped per epoch): LinearLR from 0.1 x to
// 1 x the base rate over the warm-up epochs, then constant; and the EMA of the weights.
//
//   WarmupSchedule lr{5e-4, 5};          // 5e-5, 1.625e-4, 2.75e-4, 3.875e-4, 5e-4, 5e-4, ...
//   double rate = lr.at_epoch(epoch);
//   ModelEma ema(model, 0.999);  ...  ema.update(model);   // after every optimiser step
#pragma once

#include <torch/nn/module.h>

#include <memory>
#include <string>
#include <vector>

namespace dplan::train {

struct WarmupSchedule {
  double base_lr = 5e-4;
  int warmup_epochs = 5;  ///< the factor reaches 1 at epoch warmup_epochs - 1
  double start_factor = 0.1;
  /// The learning rate used during `epoch` (0-based).
  double at_epoch(int epoch) const;
};

/// timm's ModelEma: ema = decay * ema + (1 - decay) * param after every step; buffers are copied.
/// Holds a deep copy, never an alias, of the model's parameters.
class ModelEma {
 public:
  ModelEma(const torch::nn::Module& model, double decay);
  void update(const torch::nn::Module& model);
  /// Copies the averaged weights into `model` (for evaluation or export).
  void copy_to(torch::nn::Module& model) const;
  /// Named tensors (parameters then buffers), for checkpoints.
  const std::vector<std::pair<std::string, torch::Tensor>>& tensors() const { return tensors_; }
  std::vector<std::pair<std::string, torch::Tensor>>& tensors() { return tensors_; }
  double decay() const { return decay_; }

 private:
  double decay_;
  std::size_t num_parameters_ = 0;
  std::vector<std::pair<std::string, torch::Tensor>> tensors_;
};

}  // namespace dplan::train

#include "dplan/train/schedule.hpp"

#include <torch/torch.h>

#include <algorithm>

#include "dplan/core/error.hpp"

namespace dplan::train {

double WarmupSchedule::at_epoch(int epoch) const {
  if (warmup_epochs <= 1) return base_lr;
  const int total_iters = warmup_epochs - 1;  // LinearLR(total_iters = 4) for 5 warm-up epochs
  const double frac = static_cast<double>(std::clamp(epoch, 0, total_iters)) / total_iters;
  return base_lr * (start_factor + (1.0 - start_factor) * frac);
}

ModelEma::ModelEma(const torch::nn::Module& model, double decay) : decay_(decay) {
  if (!(decay >= 0.0 && decay <= 1.0)) throw Error("ModelEma: decay must be in [0, 1]");
  torch::NoGradGuard no_grad;
  for (const auto& p : model.named_parameters())
    tensors_.emplace_back(p.key(), p.value().detach().clone());
  num_parameters_ = tensors_.size();
  for (const auto& b : model.named_buffers())
    tensors_.emplace_back(b.key(), b.value().detach().clone());
}

void ModelEma::update(const torch::nn::Module& model) {
  torch::NoGradGuard no_grad;
  const auto params = model.named_parameters();
  const auto buffers = model.named_buffers();
  if (params.size() + buffers.size() != tensors_.size())
    throw Error("ModelEma::update: the model changed shape");
  std::size_t i = 0;
  for (const auto& p : params) {
    tensors_[i++].second.mul_(decay_).add_(p.value().detach(), 1.0 - decay_);
  }
  for (const auto& b : buffers) tensors_[i++].second.copy_(b.value());
}

void ModelEma::copy_to(torch::nn::Module& model) const {
  torch::NoGradGuard no_grad;
  std::size_t i = 0;
  for (auto& p : model.named_parameters()) p.value().copy_(tensors_[i++].second);
  for (auto& b : model.named_buffers()) b.value().copy_(tensors_[i++].second);
}

}  // namespace dplan::train

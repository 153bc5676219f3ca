// The whole network (official model/diffusion_planner.py): encoder + DiT denoiser, with the
// official module nesting so that named_parameters() are the official state_dict keys minus
// the DDP "module." prefix: encoder.encoder.* and decoder.decoder.dit.*.
//
//   DiffusionPlanner model(ModelConfig::named("paper"), /*init_seed=*/7);   // official init
//   model->parameter_count();                          // 6,042,628
//   EncoderOutput enc = model->encode(normalized_inputs);
//   torch::Tensor x0 = model->forward(normalized_inputs, x_t, t);   // training, x_t [B,11,81,4]
//
// Sampling lives in dplan/model/inference.hpp (plan()).
#pragma once

#include <ATen/core/Generator.h>
#include <torch/nn/module.h>
#include <torch/nn/pimpl.h>
#include <torch/types.h>

#include <cstdint>

#include "dplan/model/config.hpp"
#include "dplan/model/decoder.hpp"
#include "dplan/model/encoder.hpp"
#include "dplan/model/inputs.hpp"
#include "dplan/model/layers.hpp"

namespace dplan::model {

class DiffusionPlannerImpl : public torch::nn::Module {
 public:
  /// Builds the network and initializes it as the official code does, from `init_seed`.
  explicit DiffusionPlannerImpl(ModelConfig config, std::uint64_t init_seed = 0);

  const ModelConfig& config() const { return config_; }
  Encoder& encoder() { return encoder_; }  ///< encoder.encoder
  DiT& dit() { return dit_; }              ///< decoder.decoder.dit

  /// The official initialization: Xavier-uniform linears with zero bias (the attention's packed
  /// in_proj too), LayerNorm 1/0, embeddings N(0, 0.02); N(0, 0.02) for pos_emb, type_emb,
  /// speed_limit_emb, traffic_emb and the timestep MLP; zeros for every adaLN_modulation
  /// linear and the final projection. All random numbers come from `generator`.
  void reset_parameters(at::Generator generator);

  /// normalized inputs -> encoding [B, 107, D], token mask [B, 107].
  EncoderOutput encode(const ModelInputs& normalized);
  /// [B, 11, 4]: ego_current_state[:, :4] and neighbor_agents_past[:, :10, -1, :4].
  torch::Tensor current_states(const ModelInputs& in) const;
  /// [B, 10] bool: the neighbour's current (x, y, cos, sin) is all zero.
  torch::Tensor neighbor_current_mask(const ModelInputs& in) const;

  /// The official training forward: x0 = DiT(x_t, t | encoder(inputs)). x_t [B, 11, 81, 4]
  /// normalized (index 0 = current state), t [B] -> x0 [B, 11, 81, 4].
  torch::Tensor forward(const ModelInputs& normalized, const torch::Tensor& x_t,
                        const torch::Tensor& t);
  /// The same with the encoder output given (one encoder pass, several decoder calls).
  torch::Tensor denoise(const EncoderOutput& encoded, const ModelInputs& normalized,
                        const torch::Tensor& x_t, const torch::Tensor& t);

  /// Dropout / DropPath randomness for train() mode (nullopt: the default generator).
  void set_dropout_generator(const c10::optional<at::Generator>& generator);
  std::int64_t parameter_count() const;

 private:
  ModelConfig config_;
  Container encoder_wrapper_{nullptr}, decoder_wrapper_{nullptr}, decoder_inner_{nullptr};
  Encoder encoder_{nullptr};
  DiT dit_{nullptr};
};
TORCH_MODULE(DiffusionPlanner);

/// A CPU generator seeded with `seed` (the default for every seeded dplan API).
at::Generator make_generator(std::uint64_t seed);

}  // namespace dplan::model

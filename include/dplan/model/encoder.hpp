// The scene encoder (official model/module/encoder.py): neighbour and lane MLP-Mixers, the
// static-object MLP, a position embedding and a 3-block fusion transformer over 107 tokens
// (32 neighbours, 5 static objects, 70 lanes, in that order). Inputs are normalized.
//
//   Encoder enc(ModelConfig::named("paper"));
//   EncoderOutput out = enc->forward(normalized_inputs);
//   out.encoding;    // [B, 107, 192], the decoder's cross-attention context
//
// Invalid (all-zero) agents, objects and lanes skip their encoder MLPs and get a zero
// encoding, as in the official code. In eval mode with B == 1 the fusion transformer also
// computes padded tokens once: they all enter as the zero vector, so they stay identical.
#pragma once

#include <torch/nn/module.h>
#include <torch/nn/modules/container/modulelist.h>
#include <torch/nn/modules/embedding.h>
#include <torch/nn/modules/normalization.h>
#include <torch/nn/pimpl.h>
#include <torch/types.h>

#include "dplan/model/config.hpp"
#include "dplan/model/inputs.hpp"
#include "dplan/model/layers.hpp"

namespace dplan::model {

/// What one token group's encoder returns.
struct TokenGroup {
  torch::Tensor encoding;  ///< [B, P, D], zero rows for invalid items
  torch::Tensor mask;      ///< [B, P] bool, true = invalid (all-zero input)
  torch::Tensor pos;       ///< [B, P, 7] (x, y, cos, sin, one-hot token type), normalized
};

/// Neighbour history Mixer (AgentFusionEncoder). x [B, 32, 21, 11] normalized.
class AgentFusionEncoderImpl : public torch::nn::Module {
 public:
  explicit AgentFusionEncoderImpl(const ModelConfig& config);
  TokenGroup forward(const torch::Tensor& x);

  Dense type_emb{nullptr};
  Mlp channel_pre_project{nullptr}, token_pre_project{nullptr};
  torch::nn::ModuleList blocks{nullptr};
  torch::nn::LayerNorm norm{nullptr};
  Mlp emb_project{nullptr};
};
TORCH_MODULE(AgentFusionEncoder);

/// Static-object MLP (StaticFusionEncoder). x [B, 5, 10] normalized.
class StaticFusionEncoderImpl : public torch::nn::Module {
 public:
  explicit StaticFusionEncoderImpl(const ModelConfig& config);
  TokenGroup forward(const torch::Tensor& x);

  Mlp projection{nullptr};
  std::int64_t hidden_dim;
};
TORCH_MODULE(StaticFusionEncoder);

/// Lane Mixer (LaneFusionEncoder). lanes [B, 70, 20, 12], speed_limit [B, 70, 1] (normalized),
/// has_speed_limit [B, 70, 1] bool.
class LaneFusionEncoderImpl : public torch::nn::Module {
 public:
  explicit LaneFusionEncoderImpl(const ModelConfig& config);
  TokenGroup forward(const torch::Tensor& lanes, const torch::Tensor& speed_limit,
                     const torch::Tensor& has_speed_limit);

  Dense speed_limit_emb{nullptr};
  torch::nn::Embedding unknown_speed_emb{nullptr};
  Dense traffic_emb{nullptr};
  Mlp channel_pre_project{nullptr}, token_pre_project{nullptr};
  torch::nn::ModuleList blocks{nullptr};
  torch::nn::LayerNorm norm{nullptr};
  Mlp emb_project{nullptr};
  std::int64_t lane_len;
};
TORCH_MODULE(LaneFusionEncoder);

/// Pre-LN self-attention block with the official quirk: query = LN1(x), key = value = x.
class SelfAttentionBlockImpl : public torch::nn::Module, public Stochastic {
 public:
  SelfAttentionBlockImpl(std::int64_t dim, std::int64_t heads, double dropout, double mlp_ratio);
  /// x [B, N, D]; key_padding_mask [B, N] bool (true = ignore).
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& key_padding_mask);

  torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr};
  MultiheadAttention attn{nullptr};
  Mlp mlp{nullptr};
  double drop_path_rate;
};
TORCH_MODULE(SelfAttentionBlock);

/// FusionEncoder: blocks + final LayerNorm.
class FusionEncoderImpl : public torch::nn::Module {
 public:
  explicit FusionEncoderImpl(const ModelConfig& config);
  /// tokens [B, 107, D]; token_mask [B, 107] (true = padded). Key 0 is never masked (the
  /// official `mask[:, 0] = False`). Returns [B, 107, D]; padded tokens are not zeroed.
  torch::Tensor forward(const torch::Tensor& tokens, const torch::Tensor& token_mask);

  torch::nn::ModuleList blocks{nullptr};
  torch::nn::LayerNorm norm{nullptr};

 private:
  torch::Tensor run(torch::Tensor x, const torch::Tensor& key_mask);
};
TORCH_MODULE(FusionEncoder);

struct EncoderOutput {
  torch::Tensor encoding;    ///< [B, 107, D]
  torch::Tensor token_mask;  ///< [B, 107] bool, true = padded token
};

/// Encoder (encoder.encoder in the state_dict).
class EncoderImpl : public torch::nn::Module {
 public:
  explicit EncoderImpl(const ModelConfig& config);
  EncoderOutput forward(const ModelInputs& in);

  AgentFusionEncoder neighbor_encoder{nullptr};
  StaticFusionEncoder static_encoder{nullptr};
  LaneFusionEncoder lane_encoder{nullptr};
  FusionEncoder fusion{nullptr};
  Dense pos_emb{nullptr};
  ModelConfig config;
};
TORCH_MODULE(Encoder);

}  // namespace dplan::model

// The denoiser (official model/module/decoder.py and dit.py): a DiT over the 11 agent tokens
// (ego + 10 predicted neighbours), conditioned through adaLN on route encoding + timestep
// embedding and cross-attending to the 107 encoder tokens. Works in normalized space.
//
//   DiT dit(cfg);
//   DecoderContext ctx = dit->prepare(encoding, route_lanes, neighbor_current_mask);
//   Conditioning cond = dit->condition(ctx, t);          // t [S]: S timesteps at once
//   torch::Tensor x0 = dit->denoise(ctx, cond.row(s), x_t);   // [B, 11, 324] -> [B, 11, 324]
//
// prepare() holds everything that does not depend on (x_t, t): the route encoding, the
// cross-attention keys and values of every block and the self-attention mask, so the 11
// sampler evaluations of one plan pay for them once. forward() is prepare + condition +
// denoise in one call (training, official signature).
#pragma once

#include <torch/nn/module.h>
#include <torch/nn/modules/container/modulelist.h>
#include <torch/nn/modules/embedding.h>
#include <torch/nn/modules/normalization.h>
#include <torch/nn/pimpl.h>
#include <torch/types.h>

#include <vector>

#include "dplan/model/config.hpp"
#include "dplan/model/layers.hpp"

namespace dplan::model {

/// RouteEncoder: one Mixer over all 25 x 20 route points. route_lanes [B, 25, 20, 12]
/// normalized -> [B, D]; a sample whose route is empty gets 0.
class RouteEncoderImpl : public torch::nn::Module {
 public:
  explicit RouteEncoderImpl(const ModelConfig& config);
  torch::Tensor forward(const torch::Tensor& route_lanes);

  Mlp channel_pre_project{nullptr}, token_pre_project{nullptr};
  MixerBlock Mixer{nullptr};
  torch::nn::LayerNorm norm{nullptr};
  Mlp emb_project{nullptr};
};
TORCH_MODULE(RouteEncoder);

/// TimestepEmbedder: [cos(t f), sin(t f)] of the raw t in [1e-3, 1] (no x1000), then
/// Linear -> SiLU -> Linear (`mlp.0`, `mlp.2`).
class TimestepEmbedderImpl : public torch::nn::Module {
 public:
  TimestepEmbedderImpl(std::int64_t hidden, std::int64_t frequency_size);
  static torch::Tensor sinusoid(const torch::Tensor& t, std::int64_t dim);  // [B] -> [B, dim]
  torch::Tensor forward(const torch::Tensor& t);                            // [B] -> [B, D]

  Container mlp{nullptr};
  Dense fc0{nullptr}, fc2{nullptr};  // mlp.0, mlp.2
  std::int64_t frequency_size;
};
TORCH_MODULE(TimestepEmbedder);

/// The route tokens one block attends to (ModelConfig::route_tokens): projected keys and
/// values, which lanes to ignore, and which samples have a route at all.
struct RouteTokens {
  KeyValue kv;            ///< [Bc, heads, R, D/heads] each
  torch::Tensor mask;     ///< [Bc, R] bool, true = no such lane (never all true in a row)
  torch::Tensor present;  ///< [Bc, 1, 1] float: 0 for a sample without any route lane
};

/// DiTBlock with the official structure: adaLN-modulated self-attention and MLP1 with gated
/// residuals, then cross-attention and MLP2 WITHOUT residuals (x is replaced). With
/// `route_tokens`, a gated (zero-initialised) residual attention over the route tokens comes
/// between MLP1 and the cross-attention.
class DiTBlockImpl : public torch::nn::Module {
 public:
  DiTBlockImpl(std::int64_t dim, std::int64_t heads, double dropout, double mlp_ratio,
               bool route_tokens = false);
  /// x [B, P, D]; cross_kv: projected context (batch B or 1); mod [B or 1, 6D] =
  /// adaLN_modulation(y); self_mask [B or 1, P] bool (true = ignore); route: required with
  /// route tokens, else ignored. Returns [B, P, D].
  torch::Tensor forward(const torch::Tensor& x, const KeyValue& cross_kv, const torch::Tensor& mod,
                        const torch::Tensor& self_mask, const RouteTokens* route = nullptr);

  torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr}, norm3{nullptr}, norm4{nullptr};
  MultiheadAttention attn{nullptr}, cross_attn{nullptr};
  Mlp mlp1{nullptr}, mlp2{nullptr};
  Container adaLN_modulation{nullptr};
  Dense ada_linear{nullptr};  // adaLN_modulation.1 (index 0 is the SiLU)
  // Only with route tokens:
  torch::nn::LayerNorm route_norm{nullptr};
  MultiheadAttention route_attn{nullptr};
  torch::Tensor route_gate;  ///< [D], zero-initialised
};
TORCH_MODULE(DiTBlock);

/// FinalLayer: adaLN (shift, scale) then LN -> Linear -> GELU(tanh) -> LN -> Linear.
class FinalLayerImpl : public torch::nn::Module {
 public:
  FinalLayerImpl(std::int64_t hidden, std::int64_t output);
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& mod);  // mod [B|1, 2D]

  torch::nn::LayerNorm norm_final{nullptr};
  Container proj{nullptr};
  torch::nn::LayerNorm proj0{nullptr}, proj3{nullptr};  // proj.0, proj.3
  Dense proj1{nullptr}, proj4{nullptr};                 // proj.1, proj.4
  Container adaLN_modulation{nullptr};
  Dense ada_linear{nullptr};  // adaLN_modulation.1
};
TORCH_MODULE(FinalLayer);

/// What the 11 evaluations of one plan share.
struct DecoderContext {
  torch::Tensor route_encoding;    ///< [Bc, D]; + the ego-state embedding (ego_state_input)
  std::vector<KeyValue> cross_kv;  ///< per DiT block, [Bc, heads, 107, D/heads] each
  std::vector<RouteTokens> route;  ///< per DiT block, only with ModelConfig::route_tokens
  torch::Tensor self_mask;         ///< [Bc, P] bool (ego false, neighbours: current missing)
  std::int64_t batch = 0;          ///< Bc; denoise() accepts B == Bc, or any B when Bc == 1
};

/// adaLN inputs for S timesteps (rows): SiLU(route + t_emb(t)) through every adaLN linear.
struct Conditioning {
  std::vector<torch::Tensor> blocks;  ///< per block [S, 6D]
  torch::Tensor final;                ///< [S, 2D]
  /// Row s of every tensor, kept 2-d ([1, .]).
  Conditioning row(std::int64_t s) const;
};

/// DiT (decoder.decoder.dit in the state_dict).
class DiTImpl : public torch::nn::Module {
 public:
  explicit DiTImpl(const ModelConfig& config);

  /// encoding [Bc, 107, D]; route_lanes [Bc, 25, 20, 12]; neighbor_current_mask [Bc, P-1]
  /// bool (true = the neighbour's current state is all zero); ego_current_state [Bc, 10]
  /// normalized, read only when config.ego_state_input (and then required).
  DecoderContext prepare(const torch::Tensor& encoding, const torch::Tensor& route_lanes,
                         const torch::Tensor& neighbor_current_mask,
                         const torch::Tensor& ego_current_state = {});
  /// t [S]: with Bc == 1 one row per timestep; with Bc > 1, S must be 1 or Bc.
  Conditioning condition(const DecoderContext& ctx, const torch::Tensor& t);
  /// x [B, P, 324] (normalized states, flattened (81, 4) row-major) -> x0 [B, P, 324].
  /// `cond` has 1 row or B rows.
  torch::Tensor denoise(const DecoderContext& ctx, const Conditioning& cond,
                        const torch::Tensor& x);
  /// The official DiT.forward(x, t, cross_c, route_lanes, neighbor_current_mask).
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& t,
                        const torch::Tensor& cross_c, const torch::Tensor& route_lanes,
                        const torch::Tensor& neighbor_current_mask,
                        const torch::Tensor& ego_current_state = {});

  /// ctx.route: the route lanes as tokens, every block's keys and values (route_tokens only).
  void add_route_tokens(DecoderContext& ctx, const torch::Tensor& route_lanes);

  RouteEncoder route_encoder{nullptr};
  Mlp ego_state_proj{nullptr};    ///< only with config.ego_state_input: [.., 6] -> [.., D]
  Mlp route_token_proj{nullptr};  ///< only with config.route_tokens: [.., 20 * 4] -> [.., D]
  torch::nn::Embedding agent_embedding{nullptr};
  Mlp preproj{nullptr};
  TimestepEmbedder t_embedder{nullptr};
  torch::nn::ModuleList blocks{nullptr};
  FinalLayer final_layer{nullptr};
  ModelConfig config;
};
TORCH_MODULE(DiT);

}  // namespace dplan::model

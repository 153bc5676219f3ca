// Building blocks of the Diffusion Planner network, named like the official PyTorch modules so
// that state_dict keys match: timm's Mlp (fc1, fc2), the MLP-Mixer block (norm1, tokens_mlp,
// norm2, channels_mlp), nn.MultiheadAttention's packed projection (in_proj_weight,
// in_proj_bias, out_proj) and nn.Linear (weight, bias).
//
//   Mlp mlp(192, 768, 192, Gelu::kTanh, /*drop=*/0.0);
//   torch::Tensor y = mlp->forward(x);                 // [..., 192] -> [..., 192]
//   MultiheadAttention attn(192, 6, 0.1);
//   torch::Tensor o = attn->forward(q, kv, key_padding_mask);   // [B, L, 192]
//
// Mixer activations use a token-major layout [T, N, C] (tokens, items, channels): channel
// MLPs are then one GEMM over T*N rows and token MLPs one GEMM W[T',T] @ X[T, N*C], with no
// transposes. Dropout and DropPath draw from the generator set with set_dropout_generator()
// (the device's default generator when none is set) and are active only in train().
#pragma once

#include <ATen/core/Generator.h>
#include <c10/util/Optional.h>
#include <torch/nn/module.h>
#include <torch/nn/modules/container/modulelist.h>
#include <torch/nn/modules/embedding.h>
#include <torch/nn/modules/normalization.h>
#include <torch/nn/pimpl.h>
#include <torch/types.h>

#include <cstdint>
#include <memory>

namespace dplan::model {

/// GELU flavours of the official code: exact (erf) in the encoder, route encoder, preproj and
/// Mixers; tanh-approximate in the DiT MLPs and the final layer.
enum class Gelu { kExact, kTanh };

torch::Tensor gelu(const torch::Tensor& x, Gelu kind);

/// A module whose forward draws random numbers (dropout, DropPath) in training mode.
class Stochastic {
 public:
  virtual ~Stochastic() = default;
  void set_dropout_generator(c10::optional<at::Generator> generator) {
    generator_ = std::move(generator);
  }

 protected:
  /// Inverted dropout with probability p when `training`, else x.
  torch::Tensor dropout(const torch::Tensor& x, double p, bool training) const;
  /// dropout(gelu(x, kind), p, training); in training with autograd on an AVX-512 CPU one fused
  /// pass each way (model/detail/fused_ops.hpp), with the same dropout masks.
  torch::Tensor gelu_dropout(const torch::Tensor& x, Gelu kind, double p, bool training) const;
  /// timm DropPath: zeroes whole samples (dim 0) with probability p, scales the rest by 1/(1-p).
  torch::Tensor drop_path(const torch::Tensor& x, double p, bool training) const;

  c10::optional<at::Generator> generator_;
};

/// Sets the dropout generator of every Stochastic module below (and including) `root`.
void set_dropout_generator(torch::nn::Module& root, const c10::optional<at::Generator>& generator);

namespace detail {
class LinearKernel;
}

/// y = x W^T + b on the last dimension. Without autograd recording, CPU float inputs go through
/// a prepacked-weight kernel (every size with AVX-512; up to 48 rows with AVX2, such as the
/// decoder's 11 rows per evaluation); everything else through ATen's linear. `kernel` may be
/// null.
torch::Tensor linear(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias,
                     detail::LinearKernel* kernel);

/// The instruction set of that kernel: "avx512", "avx2" or "none".
const char* linear_kernel_isa();
/// Caps that instruction set: "avx512" (default: the best the CPU has), "avx2" or "off" (ATen
/// only); the CLI maps DPLAN_GEMM onto it. Call before the first plan: throws dplan::Error
/// once the kernel is in use with another cap, dplan::ConfigError for an unknown value.
void set_linear_kernel_isa(const std::string& cap);

/// The fused training kernels (dropout, GELU with its dropout, LayerNorm, the attention's small
/// products; docs/training.md, "Speed"): on by default; off routes training through plain ATen ops
/// with the same dropout masks. Process-wide.
void set_fused_training_kernels(bool on);
bool fused_training_kernels();
/// Another stream of dropout masks (default 0): to measure how much a training curve owes to
/// its random masks. Process-wide.
void set_dropout_stream(std::uint64_t stream);

/// nn.Linear(in, out): parameters `weight` [out, in] and `bias` [out].
class DenseImpl : public torch::nn::Module {
 public:
  DenseImpl(std::int64_t in_features, std::int64_t out_features, bool with_bias = true);
  ~DenseImpl() override;
  DenseImpl(const DenseImpl&) = delete;
  DenseImpl& operator=(const DenseImpl&) = delete;
  DenseImpl(DenseImpl&&) = delete;
  DenseImpl& operator=(DenseImpl&&) = delete;
  torch::Tensor forward(const torch::Tensor& x);  // [..., in] -> [..., out]
  /// Token mixing: out = W x + b[:, None] for x [in, R] -> [out, R] (the kernel's run_rows
  /// without autograd on AVX-512, else ATen's addmm).
  torch::Tensor forward_rows(const torch::Tensor& x);

  torch::Tensor weight, bias;

 private:
  std::unique_ptr<detail::LinearKernel> kernel_;
};
TORCH_MODULE(Dense);

/// timm Mlp(in, hidden, out, act, drop): fc1 -> act -> Dropout -> fc2 -> Dropout.
class MlpImpl : public torch::nn::Module, public Stochastic {
 public:
  MlpImpl(std::int64_t in, std::int64_t hidden, std::int64_t out, Gelu act, double drop);
  torch::Tensor forward(const torch::Tensor& x);  // [..., in] -> [..., out]
  /// fc1 -> act -> Dropout only: [..., in] -> [..., hidden].
  torch::Tensor forward_hidden(const torch::Tensor& x);
  /// The Mlp applied along dim 0 (token mixing): [in, R] -> [out, R].
  torch::Tensor forward_tokens(const torch::Tensor& x);

  Dense fc1{nullptr}, fc2{nullptr};
  Gelu act;
  double drop;
};
TORCH_MODULE(Mlp);

/// MixerBlock(tokens, channels, drop): x += T(LN1(x)) along tokens; x += Cmlp(LN2(x)).
class MixerBlockImpl : public torch::nn::Module {
 public:
  MixerBlockImpl(std::int64_t tokens, std::int64_t channels, double drop);
  torch::Tensor forward(const torch::Tensor& x);  // [T, N, C] -> [T, N, C]
  /// mean over tokens of forward(x): [T, N, C] -> [N, C]. In eval mode the channel MLP's fc2
  /// (affine) is applied after the mean, 64x fewer operations for the same value.
  torch::Tensor forward_mean(const torch::Tensor& x);

  torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr};
  Mlp channels_mlp{nullptr}, tokens_mlp{nullptr};

 private:
  torch::Tensor token_mix(const torch::Tensor& x);  // x + T(LN1(x))
};
TORCH_MODULE(MixerBlock);

/// Projected keys and values of one attention layer: [B, heads, N, head_dim] each.
struct KeyValue {
  torch::Tensor k, v;
};

/// nn.MultiheadAttention(dim, heads, dropout, batch_first=True).
class MultiheadAttentionImpl : public torch::nn::Module, public Stochastic {
 public:
  MultiheadAttentionImpl(std::int64_t dim, std::int64_t heads, double dropout);
  ~MultiheadAttentionImpl() override;
  MultiheadAttentionImpl(const MultiheadAttentionImpl&) = delete;
  MultiheadAttentionImpl& operator=(const MultiheadAttentionImpl&) = delete;
  MultiheadAttentionImpl(MultiheadAttentionImpl&&) = delete;
  MultiheadAttentionImpl& operator=(MultiheadAttentionImpl&&) = delete;

  /// query [B, L, D], key_value [B, N, D] (keys = values, as every official call uses);
  /// key_padding_mask [B, N] bool, true = ignore (undefined: none). Returns [B, L, D].
  torch::Tensor forward(const torch::Tensor& query, const torch::Tensor& key_value,
                        const torch::Tensor& key_padding_mask = {});
  /// Self-attention (query = key = value): one packed projection.
  torch::Tensor forward_self(const torch::Tensor& x, const torch::Tensor& key_padding_mask = {});
  /// Keys and values of `key_value` [Bk, N, D], reusable across queries (the decoder's
  /// cross-attention context is the same for all 11 evaluations).
  KeyValue project_kv(const torch::Tensor& key_value);
  /// Attention of query [Bq, L, D] over projected kv (Bk == Bq, or Bk == 1 shared by all Bq
  /// queries); key_padding_mask [Bk, N] or undefined. Returns [Bq, L, D] after out_proj.
  torch::Tensor attend(const torch::Tensor& query, const KeyValue& kv,
                       const torch::Tensor& key_padding_mask = {});

  std::int64_t dim, heads;
  double attn_dropout;
  torch::Tensor in_proj_weight, in_proj_bias;  // [3D, D], [3D]: q, k, v stacked
  Dense out_proj{nullptr};

 private:
  torch::Tensor split_heads(const torch::Tensor& x, std::int64_t batch) const;  // [B*L, D]
  torch::Tensor attend_heads(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                             const torch::Tensor& key_padding_mask, std::int64_t batch,
                             std::int64_t len);
  std::unique_ptr<detail::LinearKernel> qkv_kernel_, q_kernel_, kv_kernel_;
};
TORCH_MODULE(MultiheadAttention);

/// LayerNorm with the official eps (1e-5) and affine parameters.
torch::nn::LayerNorm make_layer_norm(std::int64_t dim);
/// norm(x); in training with autograd on an AVX-512 CPU through the fused kernel
/// (model/detail/fused_ops.hpp) where the last dimension is a multiple of 16.
torch::Tensor layer_norm(const torch::nn::LayerNorm& norm, const torch::Tensor& x, bool training);

/// A plain container module, used where the official code nests modules without a class of
/// its own (nn.Sequential indices such as `adaLN_modulation.1`, `t_embedder.mlp.2`).
class ContainerImpl : public torch::nn::Module {};
TORCH_MODULE(Container);

}  // namespace dplan::model

#include "dplan/model/layers.hpp"

#include <torch/torch.h>

#include <cmath>
#include <limits>

#include "model/detail/fused_ops.hpp"
#include "model/detail/linear_kernel.hpp"

namespace dplan::model {

torch::Tensor gelu(const torch::Tensor& x, Gelu kind) {
  return at::gelu(x, kind == Gelu::kTanh ? "tanh" : "none");
}

// ---- randomness ------------------------------------------------------------------------------

torch::Tensor Stochastic::dropout(const torch::Tensor& x, double p, bool training) const {
  if (!training || p <= 0.0) return x;
  if (x.is_cpu() && x.scalar_type() == torch::kFloat) {
    // A counter-based mask from one draw of the generator: one pass instead of a Mersenne
    // Twister draw per element and two more passes (model/detail/fused_ops.hpp).
    const std::uint64_t seed = detail::draw_seed(generator_);
    return detail::fused_supported(x) ? detail::fused_dropout(x, p, seed)
                                      : detail::reference_dropout(x, p, seed);
  }
  auto keep = torch::empty_like(x).bernoulli_(1.0 - p, generator_);
  return x * keep / (1.0 - p);
}

torch::Tensor Stochastic::gelu_dropout(const torch::Tensor& x, Gelu kind, double p,
                                       bool training) const {
  if (training && at::GradMode::is_enabled() && detail::fused_gelu_supported(x)) {
    // The seed drawn where dropout() would draw it: the same masks as the unfused path.
    const std::uint64_t seed = p > 0.0 ? detail::draw_seed(generator_) : 0;
    return detail::fused_gelu_dropout(x, kind == Gelu::kTanh, p, seed);
  }
  return dropout(gelu(x, kind), p, training);
}

torch::Tensor Stochastic::drop_path(const torch::Tensor& x, double p, bool training) const {
  if (!training || p <= 0.0) return x;
  std::vector<std::int64_t> shape(static_cast<std::size_t>(x.dim()), 1);
  shape[0] = x.size(0);
  auto keep = torch::empty(shape, x.options()).bernoulli_(1.0 - p, generator_);
  return x * (keep / (1.0 - p));
}

void set_dropout_generator(torch::nn::Module& root, const c10::optional<at::Generator>& generator) {
  if (auto* self = dynamic_cast<Stochastic*>(&root)) self->set_dropout_generator(generator);
  for (const auto& m : root.modules(/*include_self=*/false)) {
    if (auto* s = dynamic_cast<Stochastic*>(m.get())) s->set_dropout_generator(generator);
  }
}

// ---- linear ----------------------------------------------------------------------------------

torch::Tensor linear(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias,
                     detail::LinearKernel* kernel) {
  if (kernel != nullptr && !at::GradMode::is_enabled() && x.is_cpu() &&
      x.scalar_type() == torch::kFloat && weight.scalar_type() == torch::kFloat &&
      detail::LinearKernel::supported() && x.dim() >= 1 && x.size(-1) > 0) {
    const std::int64_t rows = x.numel() / x.size(-1);
    if (rows > 0 && rows <= detail::LinearKernel::max_rows()) {
      auto y = kernel->run(x.reshape({rows, x.size(-1)}), weight, bias);
      auto sizes = x.sizes().vec();
      sizes.back() = weight.size(0);
      return y.view(sizes);
    }
  }
  return at::linear(x, weight, bias);
}

const char* linear_kernel_isa() { return detail::LinearKernel::isa(); }
void set_linear_kernel_isa(const std::string& cap) { detail::LinearKernel::set_isa_cap(cap); }

void set_fused_training_kernels(bool on) { detail::set_fused_kernels(on); }
bool fused_training_kernels() { return detail::fused_kernels(); }
void set_dropout_stream(std::uint64_t stream) { detail::set_dropout_stream(stream); }

DenseImpl::DenseImpl(std::int64_t in_features, std::int64_t out_features, bool with_bias)
    : kernel_(std::make_unique<detail::LinearKernel>()) {
  // Values come from DiffusionPlannerImpl::reset_parameters (the official init) or a checkpoint.
  weight = register_parameter("weight", torch::zeros({out_features, in_features}));
  if (with_bias) bias = register_parameter("bias", torch::zeros({out_features}));
}

DenseImpl::~DenseImpl() = default;

torch::Tensor DenseImpl::forward(const torch::Tensor& x) {
  return linear(x, weight, bias, kernel_.get());
}

torch::Tensor DenseImpl::forward_rows(const torch::Tensor& x) {
  TORCH_CHECK(x.dim() == 2 && x.size(0) == weight.size(1), "Dense::forward_rows: expected [",
              weight.size(1), ", R], got ", x.sizes());
  if (!at::GradMode::is_enabled() && x.is_cpu() && x.scalar_type() == torch::kFloat &&
      weight.scalar_type() == torch::kFloat && detail::LinearKernel::token_mixing_supported() &&
      x.size(1) > 0) {
    return kernel_->run_rows(weight, x, bias);
  }
  if (bias.defined()) return torch::addmm(bias.unsqueeze(1), weight, x);
  return torch::mm(weight, x);
}

// ---- Mlp ---------------------------------------------------------------------------------------

MlpImpl::MlpImpl(std::int64_t in, std::int64_t hidden, std::int64_t out, Gelu act_kind,
                 double drop_rate)
    : act(act_kind), drop(drop_rate) {
  fc1 = register_module("fc1", Dense(in, hidden));
  fc2 = register_module("fc2", Dense(hidden, out));
}

torch::Tensor MlpImpl::forward_hidden(const torch::Tensor& x) {
  return gelu_dropout(fc1->forward(x), act, drop, is_training());
}

torch::Tensor MlpImpl::forward(const torch::Tensor& x) {
  return dropout(fc2->forward(forward_hidden(x)), drop, is_training());
}

torch::Tensor MlpImpl::forward_tokens(const torch::Tensor& x) {
  auto h = gelu_dropout(fc1->forward_rows(x), act, drop, is_training());
  return dropout(fc2->forward_rows(h), drop, is_training());
}

// ---- MixerBlock
// ----------------------------------------------------------------------------------

torch::Tensor layer_norm(const torch::nn::LayerNorm& norm, const torch::Tensor& x, bool training) {
  if (training && at::GradMode::is_enabled() && norm->options.elementwise_affine() &&
      detail::fused_layer_norm_supported(x)) {
    return detail::fused_layer_norm(x, norm->weight, norm->bias, norm->options.eps());
  }
  return norm.ptr()->forward(x);
}

torch::nn::LayerNorm make_layer_norm(std::int64_t dim) {
  return torch::nn::LayerNorm(
      torch::nn::LayerNormOptions({dim}).eps(1e-5).elementwise_affine(true));
}

MixerBlockImpl::MixerBlockImpl(std::int64_t tokens, std::int64_t channels, double drop) {
  norm1 = register_module("norm1", make_layer_norm(channels));
  channels_mlp =
      register_module("channels_mlp", Mlp(channels, channels, channels, Gelu::kExact, drop));
  norm2 = register_module("norm2", make_layer_norm(channels));
  tokens_mlp = register_module("tokens_mlp", Mlp(tokens, tokens, tokens, Gelu::kExact, drop));
}

torch::Tensor MixerBlockImpl::token_mix(const torch::Tensor& x) {
  const auto t = x.size(0), n = x.size(1), c = x.size(2);
  auto y = layer_norm(norm1, x, is_training()).view({t, n * c});
  return x + tokens_mlp->forward_tokens(y).view({t, n, c});
}

torch::Tensor MixerBlockImpl::forward(const torch::Tensor& x) {
  auto h = token_mix(x);
  return h + channels_mlp->forward(layer_norm(norm2, h, is_training()));
}

torch::Tensor MixerBlockImpl::forward_mean(const torch::Tensor& x) {
  auto h = token_mix(x);
  if (is_training()) return (h + channels_mlp->forward(layer_norm(norm2, h, true))).mean(0);
  // mean_t(h + fc2(a_t)) = mean_t(h) + fc2(mean_t(a_t)): fc2 is affine and dropout is off.
  auto a = channels_mlp->forward_hidden(norm2->forward(h));
  return h.mean(0) + channels_mlp->fc2->forward(a.mean(0));
}

// ---- MultiheadAttention ------------------------------------------------------------------------

MultiheadAttentionImpl::MultiheadAttentionImpl(std::int64_t dim_, std::int64_t heads_,
                                               double dropout_)
    : dim(dim_),
      heads(heads_),
      attn_dropout(dropout_),
      qkv_kernel_(std::make_unique<detail::LinearKernel>()),
      q_kernel_(std::make_unique<detail::LinearKernel>()),
      kv_kernel_(std::make_unique<detail::LinearKernel>()) {
  TORCH_CHECK(dim % heads == 0, "MultiheadAttention: dim ", dim, " not divisible by ", heads);
  in_proj_weight = register_parameter("in_proj_weight", torch::zeros({3 * dim, dim}));
  in_proj_bias = register_parameter("in_proj_bias", torch::zeros({3 * dim}));
  out_proj = register_module("out_proj", Dense(dim, dim));
}

MultiheadAttentionImpl::~MultiheadAttentionImpl() = default;

torch::Tensor MultiheadAttentionImpl::split_heads(const torch::Tensor& x,
                                                  std::int64_t batch) const {
  // [B, L, D] (possibly a strided chunk) -> [B, h, L, hd]
  const auto len = x.size(1);
  return x.view({batch, len, heads, dim / heads}).permute({0, 2, 1, 3});
}

torch::Tensor MultiheadAttentionImpl::attend_heads(const torch::Tensor& q, const torch::Tensor& k,
                                                   const torch::Tensor& v,
                                                   const torch::Tensor& key_padding_mask,
                                                   std::int64_t batch, std::int64_t len) {
  const auto hd = dim / heads;
  const auto nk = k.size(2);
  const bool shared = k.size(0) == 1 && batch > 1;
  TORCH_CHECK(shared || k.size(0) == batch, "MultiheadAttention: ", k.size(0),
              " key/value rows for ", batch, " queries");
  // nn.MultiheadAttention scales q by 1/sqrt(head_dim) before the product.
  const double scale = std::sqrt(static_cast<double>(hd));
  torch::Tensor scores, out;
  // With autograd (training, guidance) on AVX-512: one batched kernel call per product instead
  // of one ATen mm per (sample, head) (model/detail/fused_ops.hpp).
  const bool small = at::GradMode::is_enabled() && detail::small_bmm_supported(q);
  if (!shared) {
    scores = small ? detail::small_bmm(q.reshape({batch * heads, len, hd}),
                                       k.reshape({batch * heads, nk, hd}), true, 1.0 / scale)
                         .view({batch, heads, len, nk})
                   : torch::matmul(q / scale, k.transpose(-2, -1));  // [B, h, L, N]
    if (key_padding_mask.defined()) {
      scores = scores.masked_fill(key_padding_mask.reshape({batch, 1, 1, nk}),
                                  -std::numeric_limits<float>::infinity());
    }
  } else {
    // One context for every query batch (K samples of one scene): fold the batch into rows.
    auto qf = q.transpose(0, 1).reshape({heads, batch * len, hd});
    scores = torch::matmul(qf / scale, k[0].transpose(-2, -1));  // [h, B*L, N]
    if (key_padding_mask.defined()) {
      scores = scores.masked_fill(key_padding_mask.reshape({1, 1, nk}),
                                  -std::numeric_limits<float>::infinity());
    }
  }
  auto attn = dropout(torch::softmax(scores, -1), attn_dropout, is_training());
  if (!shared) {
    out = (small ? detail::small_bmm(attn.reshape({batch * heads, len, nk}),
                                     v.reshape({batch * heads, nk, hd}), false, 1.0)
                       .view({batch, heads, len, hd})
                 : torch::matmul(attn, v))
              .permute({0, 2, 1, 3})
              .reshape({batch * len, dim});
  } else {
    out = torch::matmul(attn, v[0])
              .view({heads, batch, len, hd})
              .permute({1, 2, 0, 3})
              .reshape({batch * len, dim});
  }
  return out_proj->forward(out).view({batch, len, dim});
}

torch::Tensor MultiheadAttentionImpl::forward_self(const torch::Tensor& x,
                                                   const torch::Tensor& key_padding_mask) {
  const auto batch = x.size(0), len = x.size(1);
  auto qkv = linear(x, in_proj_weight, in_proj_bias, qkv_kernel_.get());  // [B, L, 3D]
  auto parts = qkv.chunk(3, -1);
  return attend_heads(split_heads(parts[0], batch), split_heads(parts[1], batch),
                      split_heads(parts[2], batch), key_padding_mask, batch, len);
}

KeyValue MultiheadAttentionImpl::project_kv(const torch::Tensor& key_value) {
  const auto batch = key_value.size(0);
  auto kv = linear(key_value, in_proj_weight.slice(0, dim, 3 * dim),
                   in_proj_bias.slice(0, dim, 3 * dim), kv_kernel_.get());  // [B, N, 2D]
  auto parts = kv.chunk(2, -1);
  return {split_heads(parts[0], batch).contiguous(), split_heads(parts[1], batch).contiguous()};
}

torch::Tensor MultiheadAttentionImpl::attend(const torch::Tensor& query, const KeyValue& kv,
                                             const torch::Tensor& key_padding_mask) {
  const auto batch = query.size(0), len = query.size(1);
  auto q = linear(query, in_proj_weight.slice(0, 0, dim), in_proj_bias.slice(0, 0, dim),
                  q_kernel_.get());
  return attend_heads(split_heads(q, batch), kv.k, kv.v, key_padding_mask, batch, len);
}

torch::Tensor MultiheadAttentionImpl::forward(const torch::Tensor& query,
                                              const torch::Tensor& key_value,
                                              const torch::Tensor& key_padding_mask) {
  return attend(query, project_kv(key_value), key_padding_mask);
}

}  // namespace dplan::model

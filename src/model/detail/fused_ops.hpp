// Fused training kernels for the elementwise chains that dominate the training step on a CPU
// (docs/training.md, "Speed"): dropout, GELU with its dropout, LayerNorm, and the attention's
// small products. Each is one pass over memory forward and one backward, as an autograd
// function, where ATen needs several passes and a per-element Mersenne Twister draw.
//
//   std::uint64_t seed = draw_seed(generator);
//   torch::Tensor y = fused_dropout(x, 0.1, seed);            // training
//   torch::Tensor r = reference_dropout(x, 0.1, seed);        // the same values with ATen ops
//   torch::Tensor h = fused_gelu_dropout(x, false, 0.1, seed); // dropout(gelu(x)), same mask
//
// The dropout mask is counter-based: element i of a call keeps with probability 1 - p, decided
// by a 32-bit hash of (seed, i); it does not depend on the thread count or on the tensor's
// dtype, so the fused and the reference path draw the same mask. Only CPU float32 tensors go
// through the kernels (fused_supported()); the callers keep ATen's ops for the rest.
// set_fused_kernels(false) routes everything through the reference ops, for the
// gradient-match test and for measuring the gain (the CLI maps DPLAN_FUSED=off onto it).
#pragma once

#include <ATen/core/Generator.h>
#include <c10/util/Optional.h>
#include <torch/types.h>

#include <cstdint>

namespace dplan::model::detail {

/// Whether the fused kernels are in use (default: on).
bool fused_kernels();
void set_fused_kernels(bool on);
/// Another stream of dropout masks: every seed drawn is mixed with `stream` (default 0).
void set_dropout_stream(std::uint64_t stream);

/// Whether `x` can take the fused kernels (CPU float32, and fused_kernels()).
bool fused_supported(const torch::Tensor& x);

/// One 64-bit seed from `generator` (the CPU default generator when none is given).
std::uint64_t draw_seed(const c10::optional<at::Generator>& generator);

/// Keep mask of element i: hash32(seed, i) < round(keep * 2^32).
std::uint32_t dropout_threshold(double keep);

/// Inverted dropout: x * mask / (1 - p), autograd-aware; x CPU float32.
torch::Tensor fused_dropout(const torch::Tensor& x, double p, std::uint64_t seed);
/// The same values with ATen ops (mask materialised as a float tensor).
torch::Tensor reference_dropout(const torch::Tensor& x, double p, std::uint64_t seed);

/// GELU (exact, or tanh-approximate when `tanh`) followed by inverted dropout with probability
/// p (p = 0: none), autograd-aware: forward is one pass that writes the output and keeps the
/// derivative times the mask for backward, which is one multiply (ATen: GELU, its backward's
/// erf and exp again, and the dropout's passes each way). The mask is fused_dropout's for the
/// same seed. CPU float32 with fused_gelu_supported() (AVX-512); the caller keeps at::gelu and
/// dropout otherwise.
bool fused_gelu_supported(const torch::Tensor& x);
torch::Tensor fused_gelu_dropout(const torch::Tensor& x, bool tanh, double p, std::uint64_t seed);

/// torch::nn::LayerNorm over the last dimension with its affine weight and bias, autograd-aware:
/// one pass over each row forward (statistics in registers) and one backward, where ATen's CPU
/// kernels take several per row. CPU float32, the last dimension a multiple of 16, AVX-512
/// (fused_layer_norm_supported()); the caller keeps the module's forward otherwise.
bool fused_layer_norm_supported(const torch::Tensor& x);
torch::Tensor fused_layer_norm(const torch::Tensor& x, const torch::Tensor& weight,
                               const torch::Tensor& bias, double eps);

/// Batched alpha * a @ b (trans_b: alpha * a @ b^T) for the attention's many small products,
/// autograd-aware: a [Bt, M, K], b [Bt, K, N] (trans_b: [Bt, N, K]) -> [Bt, M, N]. ATen's CPU
/// bmm dispatches one mm per batch entry, about 15 us each at the DiT's 11 x 32 x 11 (0.5
/// GFLOP/s); this is one call with a register-blocked AVX-512 kernel. CPU float32 with
/// small_bmm_supported(); the caller keeps torch::matmul otherwise.
bool small_bmm_supported(const torch::Tensor& a);
torch::Tensor small_bmm(const torch::Tensor& a, const torch::Tensor& b, bool trans_b, double alpha);

}  // namespace dplan::model::detail

#include "model/detail/fused_ops.hpp"

#include <ATen/CPUGeneratorImpl.h>
#include <ATen/Parallel.h>
#include <torch/torch.h>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define DPLAN_X86_KERNELS 1
#include <immintrin.h>
#endif

#include <algorithm>
#include <atomic>
#include <cmath>
#include <mutex>

#include "dplan/core/hash.hpp"

namespace dplan::model::detail {

namespace {

std::atomic<bool>& fused_flag() {
  static std::atomic<bool> on{true};
  return on;
}

std::atomic<std::uint64_t>& dropout_salt() {
  static std::atomic<std::uint64_t> salt{0};
  return salt;
}

// Elements per parallel chunk (the mask depends on the element index only).
constexpr std::int64_t kGrain = 1 << 15;

// 32 bits of SplitMix64's output number i of a stream seeded with `seed`.
inline std::uint32_t hash32(std::uint64_t seed, std::uint64_t i) {
  return static_cast<std::uint32_t>(mix64(seed + i * 0x9E3779B97F4A7C15ULL) >> 32);
}

// The same loops in two builds, the AVX-512 one taken when the CPU has it (they vectorise).
// NOLINTBEGIN(bugprone-macro-parentheses): `attr` is an attribute, which takes no parentheses.
#define DPLAN_DROPOUT_KERNELS(suffix, attr)                                                    \
  attr void dropout_forward_##suffix(const float* x, float* y, std::uint8_t* m,                \
                                     std::int64_t begin, std::int64_t end, std::uint64_t seed, \
                                     std::uint32_t threshold, float scale) {                   \
    for (std::int64_t i = begin; i < end; ++i) {                                               \
      const bool keep = hash32(seed, static_cast<std::uint64_t>(i)) < threshold;               \
      m[i] = keep ? 1 : 0;                                                                     \
      y[i] = keep ? x[i] * scale : 0.0f;                                                       \
    }                                                                                          \
  }                                                                                            \
  attr void dropout_mask_##suffix(std::uint8_t* m, std::int64_t begin, std::int64_t end,       \
                                  std::uint64_t seed, std::uint32_t threshold) {               \
    for (std::int64_t i = begin; i < end; ++i)                                                 \
      m[i] = hash32(seed, static_cast<std::uint64_t>(i)) < threshold ? 1 : 0;                  \
  }                                                                                            \
  attr void masked_scale_##suffix(const float* g, const std::uint8_t* m, float* out,           \
                                  std::int64_t begin, std::int64_t end, float scale) {         \
    for (std::int64_t i = begin; i < end; ++i) out[i] = m[i] != 0 ? g[i] * scale : 0.0f;       \
  }

DPLAN_DROPOUT_KERNELS(generic, )
#ifdef DPLAN_X86_KERNELS
DPLAN_DROPOUT_KERNELS(avx512, __attribute__((target("avx512f,avx512dq,avx512bw,avx512vl"))))
#else
// Other CPUs: the generic loops under the same names (has_avx512() is false there anyway).
DPLAN_DROPOUT_KERNELS(avx512, )
#endif
#undef DPLAN_DROPOUT_KERNELS
// NOLINTEND(bugprone-macro-parentheses)

bool has_avx512() {
#ifdef DPLAN_X86_KERNELS
  static const bool yes = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
                          __builtin_cpu_supports("avx512bw");
  return yes;
#else
  return false;
#endif
}

template <typename F>
void for_chunks(std::int64_t n, F f) {
  at::parallel_for(0, (n + kGrain - 1) / kGrain, 1, [&](std::int64_t c0, std::int64_t c1) {
    for (std::int64_t c = c0; c < c1; ++c) f(c * kGrain, std::min(n, (c + 1) * kGrain));
  });
}

void dropout_forward(const float* x, float* y, std::uint8_t* m, std::int64_t n, std::uint64_t seed,
                     std::uint32_t threshold, float scale) {
  const bool wide = has_avx512();
  for_chunks(n, [&](std::int64_t b, std::int64_t e) {
    if (wide) {
      dropout_forward_avx512(x, y, m, b, e, seed, threshold, scale);
    } else {
      dropout_forward_generic(x, y, m, b, e, seed, threshold, scale);
    }
  });
}

// grad_in = grad_out * mask * scale.
void masked_scale(const float* g, const std::uint8_t* m, float* out, std::int64_t n, float scale) {
  const bool wide = has_avx512();
  for_chunks(n, [&](std::int64_t b, std::int64_t e) {
    if (wide) {
      masked_scale_avx512(g, m, out, b, e, scale);
    } else {
      masked_scale_generic(g, m, out, b, e, scale);
    }
  });
}

void dropout_mask_bytes(std::uint8_t* m, std::int64_t n, std::uint64_t seed,
                        std::uint32_t threshold) {
  const bool wide = has_avx512();
  for_chunks(n, [&](std::int64_t b, std::int64_t e) {
    if (wide) {
      dropout_mask_avx512(m, b, e, seed, threshold);
    } else {
      dropout_mask_generic(m, b, e, seed, threshold);
    }
  });
}

class DropoutFunction : public torch::autograd::Function<DropoutFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& x,
                               double p, std::int64_t seed) {
    const auto xc = x.contiguous();
    auto y = torch::empty_like(xc);
    auto mask = torch::empty(xc.sizes(), xc.options().dtype(torch::kUInt8));
    const auto scale = static_cast<float>(1.0 / (1.0 - p));
    dropout_forward(xc.data_ptr<float>(), y.data_ptr<float>(), mask.data_ptr<std::uint8_t>(),
                    xc.numel(), static_cast<std::uint64_t>(seed), dropout_threshold(1.0 - p),
                    scale);
    ctx->save_for_backward({mask});
    ctx->saved_data["scale"] = static_cast<double>(scale);
    return y;
  }

  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    const auto mask = ctx->get_saved_variables()[0];
    const auto g = grads[0].contiguous();
    auto out = torch::empty_like(g);
    masked_scale(g.data_ptr<float>(), mask.data_ptr<std::uint8_t>(), out.data_ptr<float>(),
                 g.numel(), static_cast<float>(ctx->saved_data["scale"].toDouble()));
    return {out, torch::Tensor(), torch::Tensor()};
  }
};

#ifdef DPLAN_X86_KERNELS
// ---- small batched GEMM ------------------------------------------------------------------------

// C [M, N] (row stride c_rs) = alpha * sum_k A(i, k) B[k, :], A(i, k) = a[i * a_rs + k * a_cs],
// B rows contiguous (row stride b_rs). Columns in panels of up to 128 (8 registers), rows
// one at a time: the panel's accumulators stay in registers over k.
constexpr std::ptrdiff_t kLanes = 16;  // floats per AVX-512 register

template <int NB>
__attribute__((target("avx512f"))) void gemm_panel(std::int64_t m, std::int64_t k, const float* a,
                                                   std::int64_t a_rs, std::int64_t a_cs,
                                                   const float* b, std::int64_t b_rs, float* c,
                                                   std::int64_t c_rs, float alpha, __mmask16 tail) {
  for (std::int64_t i = 0; i < m; ++i) {
    __m512 acc[NB];
    for (int j = 0; j < NB; ++j) acc[j] = _mm512_setzero_ps();
    const float* ai = a + i * a_rs;
    for (std::int64_t p = 0; p < k; ++p) {
      const __m512 av = _mm512_set1_ps(ai[p * a_cs]);
      const float* bp = b + p * b_rs;
      for (int j = 0; j + 1 < NB; ++j)
        acc[j] = _mm512_fmadd_ps(av, _mm512_loadu_ps(bp + kLanes * j), acc[j]);
      acc[NB - 1] =
          _mm512_fmadd_ps(av, _mm512_maskz_loadu_ps(tail, bp + kLanes * (NB - 1)), acc[NB - 1]);
    }
    const __m512 al = _mm512_set1_ps(alpha);
    float* ci = c + i * c_rs;
    for (int j = 0; j + 1 < NB; ++j) _mm512_storeu_ps(ci + kLanes * j, _mm512_mul_ps(al, acc[j]));
    _mm512_mask_storeu_ps(ci + kLanes * (NB - 1), tail, _mm512_mul_ps(al, acc[NB - 1]));
  }
}

__attribute__((target("avx512f"))) void gemm_rows(std::int64_t m, std::int64_t n, std::int64_t k,
                                                  const float* a, std::int64_t a_rs,
                                                  std::int64_t a_cs, const float* b,
                                                  std::int64_t b_rs, float* c, std::int64_t c_rs,
                                                  float alpha) {
  for (std::int64_t j0 = 0; j0 < n; j0 += 128) {
    const std::int64_t w = std::min<std::int64_t>(128, n - j0);
    const int nb = static_cast<int>((w + 15) / 16);
    const int rem = static_cast<int>(w - kLanes * (nb - 1));
    const auto tail = static_cast<__mmask16>(rem == 16 ? 0xFFFF : (1U << rem) - 1U);
    const float* bj = b + j0;
    float* cj = c + j0;
    switch (nb) {
      case 1:
        gemm_panel<1>(m, k, a, a_rs, a_cs, bj, b_rs, cj, c_rs, alpha, tail);
        break;
      case 2:
        gemm_panel<2>(m, k, a, a_rs, a_cs, bj, b_rs, cj, c_rs, alpha, tail);
        break;
      case 3:
        gemm_panel<3>(m, k, a, a_rs, a_cs, bj, b_rs, cj, c_rs, alpha, tail);
        break;
      case 4:
        gemm_panel<4>(m, k, a, a_rs, a_cs, bj, b_rs, cj, c_rs, alpha, tail);
        break;
      case 5:
        gemm_panel<5>(m, k, a, a_rs, a_cs, bj, b_rs, cj, c_rs, alpha, tail);
        break;
      case 6:
        gemm_panel<6>(m, k, a, a_rs, a_cs, bj, b_rs, cj, c_rs, alpha, tail);
        break;
      case 7:
        gemm_panel<7>(m, k, a, a_rs, a_cs, bj, b_rs, cj, c_rs, alpha, tail);
        break;
      default:
        gemm_panel<8>(m, k, a, a_rs, a_cs, bj, b_rs, cj, c_rs, alpha, tail);
        break;
    }
  }
}

#else
void gemm_rows(std::int64_t, std::int64_t, std::int64_t, const float*, std::int64_t, std::int64_t,
               const float*, std::int64_t, float*, std::int64_t, float) {
  TORCH_CHECK(false, "small_bmm: needs an x86-64 CPU with AVX-512");
}
#endif

// out[t] = alpha * op_a(a[t]) @ op_b(b[t]) for contiguous 3-D a, b; op_a(a) = a^T when
// trans_a, op_b(b) = b^T when trans_b (transposed into a scratch panel per entry).
torch::Tensor batched_gemm(const torch::Tensor& a, bool trans_a, const torch::Tensor& b,
                           bool trans_b, double alpha) {
  const auto bt = a.size(0);
  const auto m = trans_a ? a.size(2) : a.size(1);
  const auto k = trans_a ? a.size(1) : a.size(2);
  const auto n = trans_b ? b.size(1) : b.size(2);
  TORCH_CHECK((trans_b ? b.size(2) : b.size(1)) == k && b.size(0) == bt, "small_bmm: shapes ",
              a.sizes(), " and ", b.sizes(), " do not multiply");
  auto out = torch::empty({bt, m, n}, a.options());
  const auto* pa = a.data_ptr<float>();
  const auto* pb = b.data_ptr<float>();
  auto* pc = out.data_ptr<float>();
  const std::int64_t a_rs = trans_a ? 1 : a.size(2), a_cs = trans_a ? a.size(2) : 1;
  const std::int64_t sa = a.size(1) * a.size(2), sb = b.size(1) * b.size(2), sc = m * n;
  const auto al = static_cast<float>(alpha);
  at::parallel_for(0, bt, 1, [&](std::int64_t t0, std::int64_t t1) {
    std::vector<float> scratch(trans_b ? static_cast<std::size_t>(k * n) : 0);
    for (std::int64_t t = t0; t < t1; ++t) {
      const float* bt_ptr = pb + t * sb;
      if (trans_b) {  // b[t] [N, K] -> scratch [K, N]
        for (std::int64_t j = 0; j < n; ++j)
          for (std::int64_t p = 0; p < k; ++p) scratch[p * n + j] = bt_ptr[j * k + p];
        bt_ptr = scratch.data();
      }
      gemm_rows(m, n, k, pa + t * sa, a_rs, a_cs, bt_ptr, n, pc + t * sc, n, al);
    }
  });
  return out;
}

class SmallBmmFunction : public torch::autograd::Function<SmallBmmFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& a,
                               const torch::Tensor& b, bool trans_b, double alpha) {
    const auto ac = a.contiguous(), bc = b.contiguous();
    ctx->save_for_backward({ac, bc});
    ctx->saved_data["trans_b"] = trans_b;
    ctx->saved_data["alpha"] = alpha;
    return batched_gemm(ac, false, bc, trans_b, alpha);
  }

  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    const auto saved = ctx->get_saved_variables();
    const auto& a = saved[0];
    const auto& b = saved[1];
    const bool trans_b = ctx->saved_data["trans_b"].toBool();
    const double alpha = ctx->saved_data["alpha"].toDouble();
    const auto g = grads[0].contiguous();
    torch::Tensor ga, gb;
    if (trans_b) {
      // C = alpha A B^T: dA = alpha dC B, dB = alpha dC^T A.
      ga = batched_gemm(g, false, b, false, alpha);
      gb = batched_gemm(g, true, a, false, alpha);
    } else {
      // C = alpha A B: dA = alpha dC B^T, dB = alpha A^T dC.
      ga = batched_gemm(g, false, b, true, alpha);
      gb = batched_gemm(a, true, g, false, alpha);
    }
    return {ga, gb, torch::Tensor(), torch::Tensor()};
  }
};

}  // namespace

bool small_bmm_supported(const torch::Tensor& a) { return fused_supported(a) && has_avx512(); }

torch::Tensor small_bmm(const torch::Tensor& a, const torch::Tensor& b, bool trans_b,
                        double alpha) {
  TORCH_CHECK(a.dim() == 3 && b.dim() == 3 && a.is_cpu() && b.is_cpu() &&
                  a.scalar_type() == torch::kFloat && b.scalar_type() == torch::kFloat,
              "small_bmm: 3-D CPU float32 tensors, got ", a.sizes(), " and ", b.sizes());
  TORCH_CHECK(has_avx512(), "small_bmm: needs AVX-512");
  return SmallBmmFunction::apply(a, b, trans_b, alpha);
}

bool fused_kernels() { return fused_flag().load(std::memory_order_relaxed); }
void set_dropout_stream(std::uint64_t stream) {
  dropout_salt().store(stream, std::memory_order_relaxed);
}
void set_fused_kernels(bool on) { fused_flag().store(on, std::memory_order_relaxed); }

bool fused_supported(const torch::Tensor& x) {
  return fused_kernels() && x.is_cpu() && x.scalar_type() == torch::kFloat;
}

std::uint64_t draw_seed(const c10::optional<at::Generator>& generator) {
  const at::Generator& g =
      generator.has_value() ? *generator : at::detail::getDefaultCPUGenerator();
  auto* impl = at::check_generator<at::CPUGeneratorImpl>(g);
  std::lock_guard<std::mutex> lock(impl->mutex_);
  return impl->random64() ^
         (dropout_salt().load(std::memory_order_relaxed) * 0x9E3779B97F4A7C15ULL);
}

std::uint32_t dropout_threshold(double keep) {
  const double t = std::round(keep * 4294967296.0);
  if (t >= 4294967295.0) return 0xFFFFFFFFU;
  return t <= 0.0 ? 0U : static_cast<std::uint32_t>(t);
}

torch::Tensor fused_dropout(const torch::Tensor& x, double p, std::uint64_t seed) {
  TORCH_CHECK(x.is_cpu() && x.scalar_type() == torch::kFloat,
              "fused_dropout: CPU float32 only, got ", x.options());
  return DropoutFunction::apply(x, p, static_cast<std::int64_t>(seed));
}

torch::Tensor reference_dropout(const torch::Tensor& x, double p, std::uint64_t seed) {
  auto mask = torch::empty({x.numel()}, x.options().dtype(torch::kUInt8).device(torch::kCPU));
  dropout_mask_bytes(mask.data_ptr<std::uint8_t>(), x.numel(), seed, dropout_threshold(1.0 - p));
  const auto keep = mask.view(x.sizes()).to(x.options());
  return x * keep / (1.0 - p);
}

}  // namespace dplan::model::detail

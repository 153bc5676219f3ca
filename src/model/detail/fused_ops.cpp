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

// The scalar loops: CPUs without AVX-512, and the reference the vector kernels are tested on.
void dropout_forward_generic(const float* x, float* y, std::uint8_t* m, std::int64_t begin,
                             std::int64_t end, std::uint64_t seed, std::uint32_t threshold,
                             float scale) {
  for (std::int64_t i = begin; i < end; ++i) {
    const bool keep = hash32(seed, static_cast<std::uint64_t>(i)) < threshold;
    m[i] = keep ? 1 : 0;
    y[i] = keep ? x[i] * scale : 0.0f;
  }
}

void dropout_mask_generic(std::uint8_t* m, std::int64_t begin, std::int64_t end, std::uint64_t seed,
                          std::uint32_t threshold) {
  for (std::int64_t i = begin; i < end; ++i)
    m[i] = hash32(seed, static_cast<std::uint64_t>(i)) < threshold ? 1 : 0;
}

void masked_scale_generic(const float* g, const std::uint8_t* m, float* out, std::int64_t begin,
                          std::int64_t end, float scale) {
  for (std::int64_t i = begin; i < end; ++i) out[i] = m[i] != 0 ? g[i] * scale : 0.0f;
}

#ifdef DPLAN_X86_KERNELS
#define DPLAN_AVX512 __attribute__((target("avx512f,avx512dq,avx512bw,avx512vl")))

// The keep decisions of 16 consecutive elements, hash32 of eight 64-bit lanes at a time (the
// scalar loop does not vectorise its 64-bit multiplies: 2 ns an element, most of a dropout).
class KeepMask16 {
 public:
  DPLAN_AVX512 KeepMask16(std::uint64_t seed, std::int64_t begin, std::uint32_t threshold)
      : threshold_(_mm512_set1_epi64(static_cast<long long>(threshold))) {
    // SplitMix64's state for element i is seed + i G, advanced by G before the mix.
    const __m512i lanes = _mm512_setr_epi64(1, 2, 3, 4, 5, 6, 7, 8);
    const std::uint64_t start = seed + static_cast<std::uint64_t>(begin) * kGolden;  // mod 2^64
    lo_ = _mm512_add_epi64(
        _mm512_set1_epi64(static_cast<long long>(start)),
        _mm512_mullo_epi64(lanes, _mm512_set1_epi64(static_cast<long long>(kGolden))));
    hi_ = _mm512_add_epi64(lo_, _mm512_set1_epi64(static_cast<long long>(kGolden8)));
  }

  /// The next 16 decisions (bit j: element begin + 16 k + j is kept, at the k-th call).
  DPLAN_AVX512 __mmask16 next() {
    const auto m = static_cast<__mmask16>(keep8(lo_) | (static_cast<unsigned>(keep8(hi_)) << 8U));
    const __m512i step = _mm512_set1_epi64(static_cast<long long>(kGolden16));
    lo_ = _mm512_add_epi64(lo_, step);
    hi_ = _mm512_add_epi64(hi_, step);
    return m;
  }

 private:
  static constexpr std::uint64_t kGolden = 0x9E3779B97F4A7C15ULL;
  static constexpr std::uint64_t kGolden8 = 8 * kGolden, kGolden16 = 16 * kGolden;  // mod 2^64

  // splitmix64's mix of each lane, its high 32 bits compared with the threshold.
  DPLAN_AVX512 __mmask8 keep8(__m512i z) const {
    z = _mm512_mullo_epi64(_mm512_xor_si512(z, _mm512_srli_epi64(z, 30)),
                           _mm512_set1_epi64(static_cast<long long>(0xBF58476D1CE4E5B9ULL)));
    z = _mm512_mullo_epi64(_mm512_xor_si512(z, _mm512_srli_epi64(z, 27)),
                           _mm512_set1_epi64(static_cast<long long>(0x94D049BB133111EBULL)));
    z = _mm512_xor_si512(z, _mm512_srli_epi64(z, 31));
    return _mm512_cmplt_epu64_mask(_mm512_srli_epi64(z, 32), threshold_);
  }

  __m512i threshold_;
  __m512i lo_, hi_;
};

constexpr std::int64_t kFloatLanes = 16;  // floats per AVX-512 register

// The lanes of a register that hold one of `left` remaining elements.
inline __mmask16 tail_mask(std::int64_t left) {
  return static_cast<__mmask16>(left >= kFloatLanes ? 0xFFFFU
                                                    : (1U << static_cast<unsigned>(left)) - 1U);
}

DPLAN_AVX512 void dropout_forward_avx512(const float* x, float* y, std::uint8_t* m,
                                         std::int64_t begin, std::int64_t end, std::uint64_t seed,
                                         std::uint32_t threshold, float scale) {
  KeepMask16 keep(seed, begin, threshold);
  const __m512 s = _mm512_set1_ps(scale);
  for (std::int64_t i = begin; i < end; i += kFloatLanes) {
    const __mmask16 lanes = tail_mask(end - i);
    const __mmask16 k = keep.next();
    _mm512_mask_storeu_ps(y + i, lanes,
                          _mm512_maskz_mul_ps(k, _mm512_maskz_loadu_ps(lanes, x + i), s));
    _mm_mask_storeu_epi8(m + i, lanes, _mm_maskz_set1_epi8(k, 1));
  }
}

DPLAN_AVX512 void masked_scale_avx512(const float* g, const std::uint8_t* m, float* out,
                                      std::int64_t begin, std::int64_t end, float scale) {
  const __m512 s = _mm512_set1_ps(scale);
  for (std::int64_t i = begin; i < end; i += kFloatLanes) {
    const __mmask16 lanes = tail_mask(end - i);
    const __mmask16 k = _mm_test_epi8_mask(_mm_maskz_loadu_epi8(lanes, m + i), _mm_set1_epi8(1));
    _mm512_mask_storeu_ps(out + i, lanes,
                          _mm512_maskz_mul_ps(k, _mm512_maskz_loadu_ps(lanes, g + i), s));
  }
}
#else
// Other CPUs: the generic loops under the same names (has_avx512() is false there anyway).
void dropout_forward_avx512(const float* x, float* y, std::uint8_t* m, std::int64_t begin,
                            std::int64_t end, std::uint64_t seed, std::uint32_t threshold,
                            float scale) {
  dropout_forward_generic(x, y, m, begin, end, seed, threshold, scale);
}
void masked_scale_avx512(const float* g, const std::uint8_t* m, float* out, std::int64_t begin,
                         std::int64_t end, float scale) {
  masked_scale_generic(g, m, out, begin, end, scale);
}
#endif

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

// ---- GELU with its dropout ---------------------------------------------------------------------

#ifdef DPLAN_X86_KERNELS
// exp(x) to about 1 ulp (Cephes' expf: 2^n * (1 + r + r^2 p(r)), |r| <= ln2 / 2); scalef gives
// 0 below the float range.
DPLAN_AVX512 inline __m512 exp_ps(__m512 x) {
  x = _mm512_max_ps(_mm512_min_ps(x, _mm512_set1_ps(88.72f)), _mm512_set1_ps(-104.0f));
  const __m512 n = _mm512_roundscale_ps(_mm512_mul_ps(x, _mm512_set1_ps(1.44269504088896341f)),
                                        _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  __m512 r = _mm512_fnmadd_ps(n, _mm512_set1_ps(0.693359375f), x);
  r = _mm512_fnmadd_ps(n, _mm512_set1_ps(-2.12194440e-4f), r);
  __m512 p = _mm512_set1_ps(1.9875691500e-4f);
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.3981999507e-3f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(8.3334519073e-3f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(4.1665795894e-2f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.6666665459e-1f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(5.0000001201e-1f));
  p = _mm512_fmadd_ps(p, _mm512_mul_ps(r, r), r);
  return _mm512_scalef_ps(_mm512_add_ps(p, _mm512_set1_ps(1.0f)), n);
}

// Exact GELU y = x Phi(x) and its derivative Phi(x) + x phi(x), sharing one exp: erf as ATen's
// vectorised CPU kernel computes it (Abramowitz and Stegun 7.1.26, |error| < 1.5e-7), whose
// exp(-x^2 / 2) is also the density's.
DPLAN_AVX512 inline void gelu_exact_ps(__m512 x, __m512* y, __m512* d) {
  const __m512 a = _mm512_mul_ps(x, _mm512_set1_ps(0.70710678118654752f));
  const __m512 t = _mm512_div_ps(
      _mm512_set1_ps(1.0f),
      _mm512_fmadd_ps(_mm512_set1_ps(0.3275911f), _mm512_abs_ps(a), _mm512_set1_ps(1.0f)));
  __m512 r = _mm512_fmadd_ps(_mm512_set1_ps(1.061405429f), t, _mm512_set1_ps(-1.453152027f));
  r = _mm512_fmadd_ps(r, t, _mm512_set1_ps(1.421413741f));
  r = _mm512_fmadd_ps(r, t, _mm512_set1_ps(-0.284496736f));
  r = _mm512_fmadd_ps(r, t, _mm512_set1_ps(0.254829592f));
  const __m512 e = exp_ps(_mm512_mul_ps(_mm512_mul_ps(a, a), _mm512_set1_ps(-1.0f)));
  const __m512 erf_abs = _mm512_fnmadd_ps(_mm512_mul_ps(r, t), e, _mm512_set1_ps(1.0f));
  const __m512 sign = _mm512_and_ps(a, _mm512_set1_ps(-0.0f));
  const __m512 erf = _mm512_or_ps(erf_abs, sign);
  const __m512 cdf = _mm512_mul_ps(_mm512_set1_ps(0.5f), _mm512_add_ps(erf, _mm512_set1_ps(1.0f)));
  *y = _mm512_mul_ps(x, cdf);
  *d = _mm512_fmadd_ps(x, _mm512_mul_ps(e, _mm512_set1_ps(0.39894228040143268f)), cdf);
}

// tanh-approximate GELU y = x (1 + tanh u) / 2, u = b (x + k x^3), and its derivative
// (1 + tanh u) / 2 + x (1 - tanh^2 u) b (1 + 3 k x^2) / 2; tanh |u| = (1 - e) / (1 + e),
// e = exp(-2 |u|).
DPLAN_AVX512 inline void gelu_tanh_ps(__m512 x, __m512* y, __m512* d) {
  const __m512 b = _mm512_set1_ps(0.79788456080286536f), k = _mm512_set1_ps(0.044715f);
  const __m512 one = _mm512_set1_ps(1.0f), half = _mm512_set1_ps(0.5f);
  const __m512 x2 = _mm512_mul_ps(x, x);
  const __m512 u = _mm512_mul_ps(b, _mm512_fmadd_ps(_mm512_mul_ps(k, x2), x, x));
  const __m512 e = exp_ps(_mm512_mul_ps(_mm512_abs_ps(u), _mm512_set1_ps(-2.0f)));
  const __m512 th_abs = _mm512_div_ps(_mm512_sub_ps(one, e), _mm512_add_ps(one, e));
  const __m512 th = _mm512_or_ps(th_abs, _mm512_and_ps(u, _mm512_set1_ps(-0.0f)));
  const __m512 h = _mm512_mul_ps(half, _mm512_add_ps(one, th));
  *y = _mm512_mul_ps(x, h);
  const __m512 du =
      _mm512_mul_ps(b, _mm512_fmadd_ps(_mm512_mul_ps(_mm512_set1_ps(3.0f), k), x2, one));
  const __m512 sech2 = _mm512_fnmadd_ps(th, th, one);
  *d = _mm512_fmadd_ps(_mm512_mul_ps(_mm512_mul_ps(half, x), sech2), du, h);
}

// y = gelu(x) f, d = gelu'(x) f over [begin, end), f = scale where kept (no dropout: 1).
template <bool kTanh, bool kDrop>
DPLAN_AVX512 void gelu_block(const float* x, float* y, float* d, std::int64_t begin,
                             std::int64_t end, std::uint64_t seed, std::uint32_t threshold,
                             float scale) {
  KeepMask16 keep(seed, begin, threshold);
  const __m512 s = _mm512_set1_ps(scale);
  for (std::int64_t i = begin; i < end; i += kFloatLanes) {
    const __mmask16 lanes = tail_mask(end - i);
    const __m512 xv = _mm512_maskz_loadu_ps(lanes, x + i);
    __m512 yv, dv;
    if (kTanh) {
      gelu_tanh_ps(xv, &yv, &dv);
    } else {
      gelu_exact_ps(xv, &yv, &dv);
    }
    if (kDrop) {
      const __mmask16 k = keep.next();
      yv = _mm512_maskz_mul_ps(k, yv, s);
      dv = _mm512_maskz_mul_ps(k, dv, s);
    }
    _mm512_mask_storeu_ps(y + i, lanes, yv);
    _mm512_mask_storeu_ps(d + i, lanes, dv);
  }
}

void gelu_dropout_forward(const float* x, float* y, float* d, std::int64_t n, bool tanh, bool drop,
                          std::uint64_t seed, std::uint32_t threshold, float scale) {
  for_chunks(n, [&](std::int64_t b, std::int64_t e) {
    if (tanh) {
      (drop ? gelu_block<true, true> : gelu_block<true, false>)(x, y, d, b, e, seed, threshold,
                                                                scale);
    } else {
      (drop ? gelu_block<false, true> : gelu_block<false, false>)(x, y, d, b, e, seed, threshold,
                                                                  scale);
    }
  });
}
#else
void gelu_dropout_forward(const float*, float*, float*, std::int64_t, bool, bool, std::uint64_t,
                          std::uint32_t, float) {
  TORCH_CHECK(false, "fused_gelu_dropout: needs an x86-64 CPU with AVX-512");
}
#endif

class GeluDropoutFunction : public torch::autograd::Function<GeluDropoutFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& x,
                               bool tanh, double p, std::int64_t seed) {
    const auto xc = x.contiguous();
    auto y = torch::empty_like(xc);
    auto d = torch::empty_like(xc);
    const bool drop = p > 0.0;
    gelu_dropout_forward(xc.data_ptr<float>(), y.data_ptr<float>(), d.data_ptr<float>(), xc.numel(),
                         tanh, drop, static_cast<std::uint64_t>(seed),
                         drop ? dropout_threshold(1.0 - p) : 0U,
                         drop ? static_cast<float>(1.0 / (1.0 - p)) : 1.0f);
    ctx->save_for_backward({d});
    return y;
  }

  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    return {grads[0] * ctx->get_saved_variables()[0], torch::Tensor(), torch::Tensor(),
            torch::Tensor()};
  }
};

// ---- LayerNorm ---------------------------------------------------------------------------------

#ifdef DPLAN_X86_KERNELS
// Rows [r0, r1) of y = (x - mean) rstd w + b over the last dimension c (a multiple of 16); the
// row statistics two-pass in registers and L1, kept for backward.
DPLAN_AVX512 void layer_norm_rows(const float* x, const float* w, const float* b, float* y,
                                  float* mean, float* rstd, std::int64_t c, std::int64_t r0,
                                  std::int64_t r1, float eps) {
  const float inv_c = 1.0f / static_cast<float>(c);
  for (std::int64_t r = r0; r < r1; ++r) {
    const float* xr = x + r * c;
    __m512 s = _mm512_setzero_ps();
    for (std::int64_t j = 0; j < c; j += kFloatLanes) s = _mm512_add_ps(s, _mm512_loadu_ps(xr + j));
    const float mu = _mm512_reduce_add_ps(s) * inv_c;
    const __m512 m = _mm512_set1_ps(mu);
    __m512 v = _mm512_setzero_ps();
    for (std::int64_t j = 0; j < c; j += kFloatLanes) {
      const __m512 d = _mm512_sub_ps(_mm512_loadu_ps(xr + j), m);
      v = _mm512_fmadd_ps(d, d, v);
    }
    const float rs = 1.0f / std::sqrt(_mm512_reduce_add_ps(v) * inv_c + eps);
    const __m512 rv = _mm512_set1_ps(rs);
    float* yr = y + r * c;
    for (std::int64_t j = 0; j < c; j += kFloatLanes) {
      const __m512 xh = _mm512_mul_ps(_mm512_sub_ps(_mm512_loadu_ps(xr + j), m), rv);
      _mm512_storeu_ps(yr + j, _mm512_fmadd_ps(xh, _mm512_loadu_ps(w + j), _mm512_loadu_ps(b + j)));
    }
    mean[r] = mu;
    rstd[r] = rs;
  }
}

// Rows [r0, r1) of dx = rstd (g w - mean(g w) - xhat mean(g w xhat)), and their sums of g xhat
// and g added into dw and db.
DPLAN_AVX512 void layer_norm_backward_rows(const float* g, const float* x, const float* w,
                                           const float* mean, const float* rstd, float* dx,
                                           float* dw, float* db, std::int64_t c, std::int64_t r0,
                                           std::int64_t r1) {
  const float inv_c = 1.0f / static_cast<float>(c);
  for (std::int64_t r = r0; r < r1; ++r) {
    const float* gr = g + r * c;
    const float* xr = x + r * c;
    const __m512 m = _mm512_set1_ps(mean[r]), rv = _mm512_set1_ps(rstd[r]);
    __m512 s1 = _mm512_setzero_ps(), s2 = _mm512_setzero_ps();
    for (std::int64_t j = 0; j < c; j += kFloatLanes) {
      const __m512 gv = _mm512_loadu_ps(gr + j);
      const __m512 xh = _mm512_mul_ps(_mm512_sub_ps(_mm512_loadu_ps(xr + j), m), rv);
      const __m512 gw = _mm512_mul_ps(gv, _mm512_loadu_ps(w + j));
      s1 = _mm512_add_ps(s1, gw);
      s2 = _mm512_fmadd_ps(gw, xh, s2);
      _mm512_storeu_ps(dw + j, _mm512_fmadd_ps(gv, xh, _mm512_loadu_ps(dw + j)));
      _mm512_storeu_ps(db + j, _mm512_add_ps(gv, _mm512_loadu_ps(db + j)));
    }
    const __m512 a1 = _mm512_set1_ps(_mm512_reduce_add_ps(s1) * inv_c);
    const __m512 a2 = _mm512_set1_ps(_mm512_reduce_add_ps(s2) * inv_c);
    float* dr = dx + r * c;
    for (std::int64_t j = 0; j < c; j += kFloatLanes) {
      const __m512 xh = _mm512_mul_ps(_mm512_sub_ps(_mm512_loadu_ps(xr + j), m), rv);
      const __m512 gw = _mm512_mul_ps(_mm512_loadu_ps(gr + j), _mm512_loadu_ps(w + j));
      _mm512_storeu_ps(
          dr + j, _mm512_mul_ps(rv, _mm512_sub_ps(_mm512_sub_ps(gw, a1), _mm512_mul_ps(xh, a2))));
    }
  }
}
#undef DPLAN_AVX512
#else
void layer_norm_rows(const float*, const float*, const float*, float*, float*, float*, std::int64_t,
                     std::int64_t, std::int64_t, float) {
  TORCH_CHECK(false, "fused_layer_norm: needs an x86-64 CPU with AVX-512");
}
void layer_norm_backward_rows(const float*, const float*, const float*, const float*, const float*,
                              float*, float*, float*, std::int64_t, std::int64_t, std::int64_t) {
  TORCH_CHECK(false, "fused_layer_norm: needs an x86-64 CPU with AVX-512");
}
#endif

// Rows per parallel chunk; dw and db are summed per chunk, then over chunks in order.
constexpr std::int64_t kNormRows = 256;

class LayerNormFunction : public torch::autograd::Function<LayerNormFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& x,
                               const torch::Tensor& weight, const torch::Tensor& bias, double eps) {
    const auto xc = x.contiguous();
    const auto w = weight.contiguous(), b = bias.contiguous();
    const std::int64_t c = xc.size(-1), rows = xc.numel() / c;
    auto y = torch::empty_like(xc);
    auto mean = torch::empty({rows}, xc.options()), rstd = torch::empty({rows}, xc.options());
    at::parallel_for(0, rows, kNormRows, [&](std::int64_t r0, std::int64_t r1) {
      layer_norm_rows(xc.data_ptr<float>(), w.data_ptr<float>(), b.data_ptr<float>(),
                      y.data_ptr<float>(), mean.data_ptr<float>(), rstd.data_ptr<float>(), c, r0,
                      r1, static_cast<float>(eps));
    });
    ctx->save_for_backward({xc, w, mean, rstd});
    return y;
  }

  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    const auto saved = ctx->get_saved_variables();
    const auto& x = saved[0];
    const auto& w = saved[1];
    const auto g = grads[0].contiguous();
    const std::int64_t c = x.size(-1), rows = x.numel() / c;
    const std::int64_t chunks = (rows + kNormRows - 1) / kNormRows;
    auto dx = torch::empty_like(x);
    auto partial = torch::zeros({chunks, 2, c}, x.options());  // per chunk: dw, db
    at::parallel_for(0, chunks, 1, [&](std::int64_t k0, std::int64_t k1) {
      for (std::int64_t k = k0; k < k1; ++k) {
        float* p = partial.data_ptr<float>() + k * 2 * c;
        layer_norm_backward_rows(g.data_ptr<float>(), x.data_ptr<float>(), w.data_ptr<float>(),
                                 saved[2].data_ptr<float>(), saved[3].data_ptr<float>(),
                                 dx.data_ptr<float>(), p, p + c, c, k * kNormRows,
                                 std::min(rows, (k + 1) * kNormRows));
      }
    });
    auto sums = partial.sum(0);
    return {dx, sums[0], sums[1], torch::Tensor()};
  }
};

#ifdef DPLAN_X86_KERNELS
// ---- small batched GEMM ------------------------------------------------------------------------

// C [M, N] (row stride c_rs) = alpha * sum_k A(i, k) B[k, :], A(i, k) = a[i * a_rs + k * a_cs],
// B rows contiguous (row stride b_rs). Columns in panels of up to 128 (8 registers), rows
// one at a time: the panel's accumulators stay in registers over k.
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
        acc[j] = _mm512_fmadd_ps(av, _mm512_loadu_ps(bp + kFloatLanes * j), acc[j]);
      acc[NB - 1] = _mm512_fmadd_ps(av, _mm512_maskz_loadu_ps(tail, bp + kFloatLanes * (NB - 1)),
                                    acc[NB - 1]);
    }
    const __m512 al = _mm512_set1_ps(alpha);
    float* ci = c + i * c_rs;
    for (int j = 0; j + 1 < NB; ++j)
      _mm512_storeu_ps(ci + kFloatLanes * j, _mm512_mul_ps(al, acc[j]));
    _mm512_mask_storeu_ps(ci + kFloatLanes * (NB - 1), tail, _mm512_mul_ps(al, acc[NB - 1]));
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
    const int rem = static_cast<int>(w - kFloatLanes * (nb - 1));
    const __mmask16 tail = tail_mask(rem);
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

bool fused_gelu_supported(const torch::Tensor& x) { return fused_supported(x) && has_avx512(); }

torch::Tensor fused_gelu_dropout(const torch::Tensor& x, bool tanh, double p, std::uint64_t seed) {
  TORCH_CHECK(x.is_cpu() && x.scalar_type() == torch::kFloat,
              "fused_gelu_dropout: CPU float32 only, got ", x.options());
  TORCH_CHECK(has_avx512(), "fused_gelu_dropout: needs AVX-512");
  TORCH_CHECK(p >= 0.0 && p < 1.0, "fused_gelu_dropout: p = ", p, " outside [0, 1)");
  return GeluDropoutFunction::apply(x, tanh, p, static_cast<std::int64_t>(seed));
}

bool fused_layer_norm_supported(const torch::Tensor& x) {
  return fused_supported(x) && has_avx512() && x.dim() >= 1 && x.size(-1) > 0 &&
         x.size(-1) % 16 == 0 && x.numel() > 0;
}

torch::Tensor fused_layer_norm(const torch::Tensor& x, const torch::Tensor& weight,
                               const torch::Tensor& bias, double eps) {
  TORCH_CHECK(fused_layer_norm_supported(x), "fused_layer_norm: CPU float32 with the last ",
              "dimension a multiple of 16 and AVX-512, got ", x.sizes(), " ", x.options());
  TORCH_CHECK(weight.dim() == 1 && weight.size(0) == x.size(-1) && bias.sizes() == weight.sizes() &&
                  weight.scalar_type() == torch::kFloat && bias.scalar_type() == torch::kFloat,
              "fused_layer_norm: weight and bias of ", x.size(-1), " floats, got ", weight.sizes(),
              " and ", bias.sizes());
  return LayerNormFunction::apply(x, weight, bias, eps);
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
  // The scalar hash: the fused kernels' vector hash is tested against it.
  dropout_mask_generic(mask.data_ptr<std::uint8_t>(), 0, x.numel(), seed,
                       dropout_threshold(1.0 - p));
  const auto keep = mask.view(x.sizes()).to(x.options());
  return x * keep / (1.0 - p);
}

}  // namespace dplan::model::detail

#include "model/detail/linear_kernel.hpp"

#include <ATen/Parallel.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cstring>
#include <limits>
#include <string>
#include <utility>

#include "dplan/core/error.hpp"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define DPLAN_X86_KERNELS 1
#include <immintrin.h>
#endif

namespace dplan::model::detail {

namespace {

enum class Isa { kNone, kAvx2, kAvx512 };

// The highest instruction set allowed (set_isa_cap), latched at the kernel's first use: panels
// packed for one width must not meet the other's kernel.
std::atomic<int> g_cap{static_cast<int>(Isa::kAvx512)};
std::atomic<bool> g_latched{false};

Isa detect_isa() {
#ifdef DPLAN_X86_KERNELS
  __builtin_cpu_init();
  const bool avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  const bool avx512 = __builtin_cpu_supports("avx512f");
  const int cap = g_cap.load();
  if (avx512 && cap >= static_cast<int>(Isa::kAvx512)) return Isa::kAvx512;
  if (avx2 && cap >= static_cast<int>(Isa::kAvx2)) return Isa::kAvx2;
#endif
  return Isa::kNone;
}

Isa the_isa() {
  static const Isa isa = [] {
    g_latched = true;
    return detect_isa();
  }();
  return isa;
}

// Panel width in floats: two vector registers.
int panel_width(Isa isa) { return isa == Isa::kAvx512 ? 32 : 16; }

#ifdef DPLAN_X86_KERNELS

// ---- AVX-512: 12 rows x 32 columns of accumulators (24 zmm) ---------------------------------
constexpr int kMr512 = 12;

// ROW_BIAS: bias[i] is added to every column of row i (token mixing, y = W x + b[:, None]);
// otherwise bias[j] to column j (y = x W^T + b).
template <int MR, bool ROW_BIAS>
__attribute__((target("avx512f"))) void block_avx512(const float* x, std::int64_t ldx,
                                                     std::int64_t k_len, const float* panel,
                                                     const float* bias, float* y, std::int64_t ldy,
                                                     int ncols) {
  const __mmask16 m0 = ncols >= 16 ? __mmask16(0xFFFF) : __mmask16((1u << ncols) - 1u);
  const int rest = ncols - 16;
  const __mmask16 m1 =
      rest >= 16 ? __mmask16(0xFFFF) : (rest <= 0 ? __mmask16(0) : __mmask16((1u << rest) - 1u));
  __m512 acc0[MR], acc1[MR];
  if constexpr (ROW_BIAS) {
    for (int i = 0; i < MR; ++i) {
      acc0[i] = bias ? _mm512_set1_ps(bias[i]) : _mm512_setzero_ps();
      acc1[i] = acc0[i];
    }
  } else {
    const __m512 b0 = bias ? _mm512_maskz_loadu_ps(m0, bias) : _mm512_setzero_ps();
    const __m512 b1 = bias ? _mm512_maskz_loadu_ps(m1, bias + 16) : _mm512_setzero_ps();
    for (int i = 0; i < MR; ++i) {
      acc0[i] = b0;
      acc1[i] = b1;
    }
  }
  for (std::int64_t k = 0; k < k_len; ++k) {
    const __m512 w0 = _mm512_load_ps(panel + k * 32);
    const __m512 w1 = _mm512_load_ps(panel + k * 32 + 16);
    for (int i = 0; i < MR; ++i) {
      const __m512 xi = _mm512_set1_ps(x[i * ldx + k]);
      acc0[i] = _mm512_fmadd_ps(xi, w0, acc0[i]);
      acc1[i] = _mm512_fmadd_ps(xi, w1, acc1[i]);
    }
  }
  for (int i = 0; i < MR; ++i) {
    _mm512_mask_storeu_ps(y + i * ldy, m0, acc0[i]);
    _mm512_mask_storeu_ps(y + i * ldy + 16, m1, acc1[i]);
  }
}

using BlockFn = void (*)(const float*, std::int64_t, std::int64_t, const float*, const float*,
                         float*, std::int64_t, int);

template <bool ROW_BIAS, int... Is>
constexpr std::array<BlockFn, sizeof...(Is)> avx512_table(std::integer_sequence<int, Is...>) {
  return {&block_avx512<Is + 1, ROW_BIAS>...};
}

// ---- AVX2: 6 rows x 16 columns of accumulators (12 ymm) --------------------------------------
constexpr int kMr256 = 6;

template <int MR>
__attribute__((target("avx2,fma"))) void block_avx2(const float* x, std::int64_t ldx,
                                                    std::int64_t k_len, const float* panel,
                                                    const float* bias, float* y, std::int64_t ldy,
                                                    int ncols) {
  alignas(32) int lanes[16];
  for (int j = 0; j < 16; ++j) lanes[j] = j < ncols ? -1 : 0;
  const __m256i m0 = _mm256_load_si256(reinterpret_cast<const __m256i*>(lanes));
  const __m256i m1 = _mm256_load_si256(reinterpret_cast<const __m256i*>(lanes + 8));
  const __m256 b0 = bias ? _mm256_maskload_ps(bias, m0) : _mm256_setzero_ps();
  const __m256 b1 = bias ? _mm256_maskload_ps(bias + 8, m1) : _mm256_setzero_ps();
  __m256 acc0[MR], acc1[MR];
  for (int i = 0; i < MR; ++i) {
    acc0[i] = b0;
    acc1[i] = b1;
  }
  for (std::int64_t k = 0; k < k_len; ++k) {
    const __m256 w0 = _mm256_load_ps(panel + k * 16);
    const __m256 w1 = _mm256_load_ps(panel + k * 16 + 8);
    for (int i = 0; i < MR; ++i) {
      const __m256 xi = _mm256_broadcast_ss(x + i * ldx + k);
      acc0[i] = _mm256_fmadd_ps(xi, w0, acc0[i]);
      acc1[i] = _mm256_fmadd_ps(xi, w1, acc1[i]);
    }
  }
  for (int i = 0; i < MR; ++i) {
    _mm256_maskstore_ps(y + i * ldy, m0, acc0[i]);
    _mm256_maskstore_ps(y + i * ldy + 8, m1, acc1[i]);
  }
}

template <int... Is>
constexpr std::array<BlockFn, sizeof...(Is)> avx2_table(std::integer_sequence<int, Is...>) {
  return {&block_avx2<Is + 1>...};
}

#endif  // DPLAN_X86_KERNELS

}  // namespace

void LinearKernel::AlignedFree::operator()(float* p) const { std::free(p); }

struct LinearKernel::Packed {
  const void* source = nullptr;
  std::int64_t version = -1;
  std::int64_t n = 0, k = 0;
  int width = 0;
  std::int64_t panels = 0;
  std::unique_ptr<float[], AlignedFree> data;
};

LinearKernel::LinearKernel() = default;
LinearKernel::~LinearKernel() = default;

void LinearKernel::set_isa_cap(const std::string& cap) {
  Isa want = Isa::kAvx512;
  if (cap == "off" || cap == "none") {
    want = Isa::kNone;
  } else if (cap == "avx2") {
    want = Isa::kAvx2;
  } else if (cap != "avx512" && !cap.empty()) {
    throw ConfigError("settings", "linear kernel", "'" + cap + "' is not avx512, avx2 or off");
  }
  if (g_latched && g_cap.load() != static_cast<int>(want))
    throw Error("set_linear_kernel_isa: the kernel is already in use; set it before planning");
  g_cap = static_cast<int>(want);
}

const char* LinearKernel::isa() {
  switch (the_isa()) {
    case Isa::kAvx512:
      return "avx512";
    case Isa::kAvx2:
      return "avx2";
    default:
      return "none";
  }
}

bool LinearKernel::supported() { return the_isa() != Isa::kNone; }

// The AVX-512 kernel beats the BLAS (OpenBLAS's AVX2 kernels) at every size measured, by about
// 2x from 70 rows up; the AVX2 kernel only below ~50 rows, where BLAS's packing dominates.
std::int64_t LinearKernel::max_rows() {
  return the_isa() == Isa::kAvx512 ? std::numeric_limits<std::int64_t>::max() : 48;
}

bool LinearKernel::token_mixing_supported() { return the_isa() == Isa::kAvx512; }

void LinearKernel::pack(const torch::Tensor& weight) {
  const auto w = weight.contiguous();
  const std::int64_t n = w.size(0), k = w.size(1);
  auto p = std::make_unique<Packed>();
  p->width = panel_width(the_isa());
  p->n = n;
  p->k = k;
  p->panels = (n + p->width - 1) / p->width;
  const auto count = static_cast<std::size_t>(p->panels * k * p->width);
  const std::size_t bytes = ((count * sizeof(float) + 63) / 64) * 64;
  p->data.reset(static_cast<float*>(std::aligned_alloc(64, bytes)));
  TORCH_CHECK(p->data, "LinearKernel: out of memory packing a ", n, "x", k, " weight");
  std::memset(p->data.get(), 0, bytes);
  const float* src = w.data_ptr<float>();
  for (std::int64_t panel = 0; panel < p->panels; ++panel) {
    float* dst = p->data.get() + panel * k * p->width;
    for (int j = 0; j < p->width; ++j) {
      const std::int64_t row = panel * p->width + j;
      if (row >= n) break;
      for (std::int64_t kk = 0; kk < k; ++kk) dst[kk * p->width + j] = src[row * k + kk];
    }
  }
  p->source = weight.data_ptr();
  p->version = weight._version();
  packed_ = std::move(p);
}

torch::Tensor LinearKernel::run(const torch::Tensor& x, const torch::Tensor& weight,
                                const torch::Tensor& bias) {
  TORCH_CHECK(x.dim() == 2 && x.scalar_type() == torch::kFloat && x.is_cpu(),
              "LinearKernel: x must be a 2-d CPU float tensor");
  TORCH_CHECK(supported(), "LinearKernel: no supported instruction set");
  TORCH_CHECK(weight.dim() == 2 && weight.size(1) == x.size(1), "LinearKernel: weight ",
              weight.sizes(), " does not match x ", x.sizes());
  if (!packed_ || packed_->source != weight.data_ptr() || packed_->version != weight._version() ||
      packed_->n != weight.size(0) || packed_->k != weight.size(1)) {
    pack(weight);
  }
  const auto xc = x.stride(1) == 1 ? x : x.contiguous();
  const std::int64_t m = xc.size(0), k = packed_->k, n = packed_->n;
  auto y = torch::empty({m, n}, x.options());
  if (m == 0 || n == 0) return y;
  torch::Tensor bc;
  const float* bptr = nullptr;
  if (bias.defined()) {
    bc = bias.contiguous();
    bptr = bc.data_ptr<float>();
  }
  const float* xptr = xc.data_ptr<float>();
  const std::int64_t ldx = xc.stride(0);
  auto* yptr = y.data_ptr<float>();
  const Packed& pk = *packed_;
#ifdef DPLAN_X86_KERNELS
  const bool wide = pk.width == 32;
  const int mr = wide ? kMr512 : kMr256;
  static constexpr auto kTable512 = avx512_table<false>(std::make_integer_sequence<int, kMr512>{});
  static constexpr auto kTable256 = avx2_table(std::make_integer_sequence<int, kMr256>{});
  auto work = [&](std::int64_t begin, std::int64_t end) {
    for (std::int64_t panel = begin; panel < end; ++panel) {
      const float* pp = pk.data.get() + panel * k * pk.width;
      const std::int64_t n0 = panel * pk.width;
      const int ncols = static_cast<int>(std::min<std::int64_t>(pk.width, n - n0));
      const float* pb = bptr ? bptr + n0 : nullptr;
      for (std::int64_t r = 0; r < m; r += mr) {
        const int rows = static_cast<int>(std::min<std::int64_t>(mr, m - r));
        const BlockFn fn = wide ? kTable512[rows - 1] : kTable256[rows - 1];
        fn(xptr + r * ldx, ldx, k, pp, pb, yptr + r * n + n0, n, ncols);
      }
    }
  };
  // One panel is 2*m*k*width flops; keep at least ~0.25 MFLOP per task.
  const std::int64_t per_panel = std::max<std::int64_t>(1, 2 * m * k * pk.width);
  const std::int64_t grain = std::max<std::int64_t>(1, 250000 / per_panel);
  at::parallel_for(0, pk.panels, grain, work);
#else
  (void)xptr;
  (void)ldx;
  (void)yptr;
  (void)pk;
  TORCH_CHECK(false, "LinearKernel: not compiled for this platform");
#endif
  return y;
}

torch::Tensor LinearKernel::run_rows(const torch::Tensor& weight, const torch::Tensor& x,
                                     const torch::Tensor& bias) {
  TORCH_CHECK(x.dim() == 2 && x.scalar_type() == torch::kFloat && x.is_cpu(),
              "LinearKernel::run_rows: x must be a 2-d CPU float tensor");
  TORCH_CHECK(token_mixing_supported(), "LinearKernel::run_rows: needs AVX-512");
  TORCH_CHECK(
      weight.dim() == 2 && weight.size(1) == x.size(0) && weight.scalar_type() == torch::kFloat,
      "LinearKernel::run_rows: weight ", weight.sizes(), " does not match x ", x.sizes());
  const auto w = weight.contiguous();
  const auto xc = x.stride(1) == 1 ? x : x.contiguous();
  const std::int64_t m = w.size(0), k = w.size(1), r = xc.size(1), ldx = xc.stride(0);
  auto y = torch::empty({m, r}, x.options());
  if (m == 0 || r == 0) return y;
#ifdef DPLAN_X86_KERNELS
  // Here x is the operand that changes every call: pack it into 32-column panels
  // ([panel][k][32], zero-padded), a copy of rows of 32 floats.
  constexpr int kWidth = 32;
  const std::int64_t panels = (r + kWidth - 1) / kWidth;
  const auto count = static_cast<std::size_t>(panels * k * kWidth);
  if (scratch_size_ < count) {
    const std::size_t bytes = ((count * sizeof(float) + 63) / 64) * 64;
    scratch_.reset(static_cast<float*>(std::aligned_alloc(64, bytes)));
    TORCH_CHECK(scratch_, "LinearKernel: out of memory packing a ", k, "x", r, " operand");
    scratch_size_ = count;
  }
  const float* src = xc.data_ptr<float>();
  float* packed = scratch_.get();
  const float* wptr = w.data_ptr<float>();
  torch::Tensor bc;
  const float* bptr = nullptr;
  if (bias.defined()) {
    bc = bias.contiguous();
    bptr = bc.data_ptr<float>();
  }
  auto* yptr = y.data_ptr<float>();
  static constexpr auto kTable = avx512_table<true>(std::make_integer_sequence<int, kMr512>{});
  auto work = [&](std::int64_t begin, std::int64_t end) {
    for (std::int64_t panel = begin; panel < end; ++panel) {
      const std::int64_t c0 = panel * kWidth;
      const int ncols = static_cast<int>(std::min<std::int64_t>(kWidth, r - c0));
      float* pp = packed + panel * k * kWidth;
      for (std::int64_t kk = 0; kk < k; ++kk) {
        std::memcpy(pp + kk * kWidth, src + kk * ldx + c0, sizeof(float) * ncols);
        if (ncols < kWidth)
          std::memset(pp + kk * kWidth + ncols, 0, sizeof(float) * (kWidth - ncols));
      }
      for (std::int64_t row = 0; row < m; row += kMr512) {
        const int rows = static_cast<int>(std::min<std::int64_t>(kMr512, m - row));
        kTable[rows - 1](wptr + row * k, k, k, pp, bptr ? bptr + row : nullptr, yptr + row * r + c0,
                         r, ncols);
      }
    }
  };
  const std::int64_t per_panel = std::max<std::int64_t>(1, 2 * m * k * kWidth);
  const std::int64_t grain = std::max<std::int64_t>(1, 250000 / per_panel);
  at::parallel_for(0, panels, grain, work);
#else
  (void)ldx;
  TORCH_CHECK(false, "LinearKernel: not compiled for this platform");
#endif
  return y;
}

}  // namespace dplan::model::detail

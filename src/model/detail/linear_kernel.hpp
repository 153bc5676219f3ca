// A prepacked-weight GEMM for the model's linears. BLAS packs the weight matrix on every call,
// which costs as much as the product itself at the decoder's 11 rows; here the weight is
// packed once into column panels and each call streams the panels once. AVX-512 or AVX2+FMA,
// chosen at run time; callers fall back to ATen when supported() is false. With AVX-512 it is
// also about twice as fast as the BLAS (OpenBLAS's AVX2 kernels) on the encoder's large
// products, so it takes every row count there, and the Mixers' token mixing (run_rows).
// Not thread-safe: one model is used by one thread at a time.
#pragma once

#include <torch/types.h>

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

namespace dplan::model::detail {

class LinearKernel {
 public:
  LinearKernel();
  ~LinearKernel();
  LinearKernel(const LinearKernel&) = delete;
  LinearKernel& operator=(const LinearKernel&) = delete;

  /// The instruction set in use: "avx512", "avx2" or "none" (at most set_isa_cap's).
  static const char* isa();
  /// Caps the instruction set: "avx512" (default, the best the CPU has), "avx2", "off". Throws
  /// dplan::ConfigError for another value, dplan::Error once the kernel is in use with another.
  static void set_isa_cap(const std::string& cap);
  static bool supported();
  /// Largest row count routed here: 48 with AVX2 (more rows: BLAS is faster), no limit with
  /// AVX-512.
  static std::int64_t max_rows();
  /// Whether run_rows() is available (AVX-512).
  static bool token_mixing_supported();

  /// y [M, N] = x [M, K] @ weight[N, K]^T + bias [N] (bias may be undefined). x: CPU float,
  /// rows contiguous. Repacks when the weight's storage or version changed.
  torch::Tensor run(const torch::Tensor& x, const torch::Tensor& weight, const torch::Tensor& bias);
  /// y [M, R] = weight [M, K] @ x [K, R] + bias [M, None] (bias may be undefined): token mixing,
  /// where x changes every call and is packed each time. x: CPU float, rows contiguous.
  torch::Tensor run_rows(const torch::Tensor& weight, const torch::Tensor& x,
                         const torch::Tensor& bias);

 private:
  void pack(const torch::Tensor& weight);

  struct Packed;
  struct AlignedFree {
    void operator()(float* p) const;
  };
  std::unique_ptr<Packed> packed_;
  std::unique_ptr<float[], AlignedFree> scratch_;  // run_rows's packed x
  std::size_t scratch_size_ = 0;
};

}  // namespace dplan::model::detail

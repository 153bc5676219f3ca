// The fused training kernels (model/detail/fused_ops.hpp) against ATen: the counter-based
// dropout (its rate, its independence of the thread count, forward and backward), GELU with its
// dropout (both flavours, forward and backward, the same masks), the small batched GEMM (every
// transpose, panel tails), and one training step of the whole network with the kernels on and off:
// the gradients agree to 1e-4 relative.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "dplan/model/config.hpp"
#include "dplan/model/diffusion_planner.hpp"
#include "model/detail/fused_ops.hpp"
#include "unit/model/model_test_util.hpp"

namespace dplan::model {
namespace {

using test::all_close;
using test::normalized_scene;
using test::randomize_weights;

// Restores the kernels' switch when a test ends.
struct FusedSwitch {
  bool before = detail::fused_kernels();
  explicit FusedSwitch(bool on) { detail::set_fused_kernels(on); }
  ~FusedSwitch() { detail::set_fused_kernels(before); }
  FusedSwitch(const FusedSwitch&) = delete;
  FusedSwitch& operator=(const FusedSwitch&) = delete;
};

TEST(FusedDropout, KeepsTheRateAndMatchesTheReferenceForwardAndBackward) {
  for (double p : {0.1, 0.5}) {
    auto x = torch::randn({1000, 997}, make_generator(1)).requires_grad_();
    const std::uint64_t seed = 12345;
    auto y = detail::fused_dropout(x, p, seed);
    auto kept = y.ne(0).to(torch::kDouble).mean().item<double>();
    EXPECT_NEAR(kept, 1.0 - p, 0.003) << p;
    auto g = torch::randn({1000, 997}, make_generator(2));
    auto gx = torch::autograd::grad({y}, {x}, {g})[0];
    auto x2 = x.detach().clone().requires_grad_();
    auto r = detail::reference_dropout(x2, p, seed);
    EXPECT_TRUE(all_close(y, r, 1e-6, 1e-6));
    auto gr = torch::autograd::grad({r}, {x2}, {g})[0];
    EXPECT_TRUE(all_close(gx, gr, 1e-6, 1e-6));
    // Another seed, another mask; non-contiguous input.
    auto z = detail::fused_dropout(x.detach().t(), p, seed + 1);
    EXPECT_FALSE(torch::equal(z.ne(0), y.detach().t().ne(0)));
  }
}

TEST(FusedDropout, MaskDoesNotDependOnTheThreadCount) {
  const int before = torch::get_num_threads();
  auto x = torch::randn({3, 200003}, make_generator(3));
  torch::set_num_threads(1);
  auto one = detail::fused_dropout(x, 0.1, 77);
  torch::set_num_threads(2);
  auto two = detail::fused_dropout(x, 0.1, 77);
  torch::set_num_threads(before);
  EXPECT_TRUE(torch::equal(one, two));
}

TEST(FusedGelu, MatchesAtenGeluAndTheDropoutForwardAndBackward) {
  if (!detail::fused_gelu_supported(torch::zeros({1}))) GTEST_SKIP() << "no AVX-512 here";
  auto gen = make_generator(5);
  // Register tails (1, 17), a block tail (1,025), a chunk tail (70,001), a non-contiguous input;
  // values out to +-12, where the density underflows and the erf saturates.
  for (const bool tanh : {false, true}) {
    for (const double p : {0.0, 0.1}) {
      for (const auto& x0 : {torch::randn({1}, gen), torch::randn({17}, gen) * 4,
                             torch::randn({1025}, gen) * 3, torch::randn({70001}, gen) * 4,
                             torch::randn({40, 31}, gen).t() * 2, torch::linspace(-12, 12, 2001)}) {
        auto x = x0.clone().requires_grad_();
        const std::uint64_t seed = 99;
        auto y = detail::fused_gelu_dropout(x, tanh, p, seed);
        auto x2 = x0.clone().requires_grad_();
        auto r = at::gelu(x2, tanh ? "tanh" : "none");
        if (p > 0.0) r = detail::reference_dropout(r, p, seed);
        const auto what = ::testing::Message()
                          << "tanh " << tanh << " p " << p << " n " << x0.numel();
        EXPECT_TRUE(all_close(y, r, 5e-6, 1e-6)) << what;
        // The mask is fused_dropout's for the same seed (where GELU is clearly non-zero).
        if (p > 0.0) {
          auto drop = detail::fused_dropout(at::gelu(x0, tanh ? "tanh" : "none"), p, seed);
          auto sel = x0.abs().gt(1e-3) & x0.abs().lt(5);
          EXPECT_TRUE(
              torch::equal(y.detach().ne(0).masked_select(sel), drop.ne(0).masked_select(sel)))
              << what;
        }
        auto g = torch::randn(x0.sizes(), gen);
        auto gx = torch::autograd::grad({y}, {x}, {g})[0];
        auto gr = torch::autograd::grad({r}, {x2}, {g})[0];
        EXPECT_TRUE(all_close(gx, gr, 1e-5, 1e-5)) << what;
      }
    }
  }
}

TEST(FusedLayerNorm, MatchesAtenForwardAndBackward) {
  if (!detail::fused_layer_norm_supported(torch::zeros({16}))) GTEST_SKIP() << "no AVX-512 here";
  auto gen = make_generator(6);
  // The Mixers' 64 and 128 channels, one 16-float register, more rows than one parallel chunk
  // (256) with a partial last chunk, a non-contiguous input, an offset far from zero.
  for (const auto& x0 :
       {torch::randn({3, 5, 64}, gen), torch::randn({700, 128}, gen) * 3 + 5,
        torch::randn({1, 16}, gen), torch::randn({64, 40}, gen).t().reshape({40, 64}),
        torch::randn({33, 20, 32}, gen).transpose(0, 1)}) {
    const auto c = x0.size(-1);
    auto w = torch::randn({c}, gen), b = torch::randn({c}, gen);
    auto x = x0.clone().requires_grad_(), wf = w.clone().requires_grad_(),
         bf = b.clone().requires_grad_();
    auto y = detail::fused_layer_norm(x, wf, bf, 1e-5);
    auto x2 = x0.clone().requires_grad_(), w2 = w.clone().requires_grad_(),
         b2 = b.clone().requires_grad_();
    auto r = at::layer_norm(x2, {c}, w2, b2, 1e-5);
    const auto what = ::testing::Message() << x0.sizes();
    EXPECT_TRUE(all_close(y, r, 1e-5, 1e-5)) << what;
    auto g = torch::randn(x0.sizes(), gen);
    auto gf = torch::autograd::grad({y}, {x, wf, bf}, {g});
    auto gr = torch::autograd::grad({r}, {x2, w2, b2}, {g});
    for (int i = 0; i < 3; ++i) {
      const double scale = gr[i].abs().max().item<double>();
      EXPECT_LT(test::max_abs_diff(gf[i], gr[i]), 1e-5 * scale) << what << " input " << i;
    }
  }
}

TEST(SmallBmm, MatchesAtenForwardAndBackward) {
  if (!detail::small_bmm_supported(torch::zeros({1}))) GTEST_SKIP() << "no AVX-512 here";
  auto gen = make_generator(4);
  // (m, k, n): the DiT's 11 x 32 x 11 and 11 x 32 x 107, the fusion's 107 x 32 x 107, tails
  // on either side of a 16-float register and of the 128-column panel.
  for (const auto& [m, k, n] : std::vector<std::array<std::int64_t, 3>>{{11, 32, 11},
                                                                        {11, 32, 107},
                                                                        {107, 32, 107},
                                                                        {1, 1, 1},
                                                                        {5, 17, 16},
                                                                        {3, 7, 129},
                                                                        {2, 48, 300}}) {
    for (bool trans_b : {false, true}) {
      auto a = torch::randn({6, m, k}, gen).requires_grad_();
      auto b =
          (trans_b ? torch::randn({6, n, k}, gen) : torch::randn({6, k, n}, gen)).requires_grad_();
      const double alpha = 0.3;
      auto y = detail::small_bmm(a, b, trans_b, alpha);
      auto a2 = a.detach().clone().requires_grad_(), b2 = b.detach().clone().requires_grad_();
      auto ref = torch::bmm(a2, trans_b ? b2.transpose(1, 2) : b2) * alpha;
      EXPECT_TRUE(all_close(y, ref, 1e-4, 1e-4)) << m << " " << k << " " << n << " " << trans_b;
      auto g = torch::randn_like(ref);
      auto ga = torch::autograd::grad({y}, {a, b}, {g});
      auto gr = torch::autograd::grad({ref}, {a2, b2}, {g});
      EXPECT_TRUE(all_close(ga[0], gr[0], 1e-4, 1e-4)) << m << " " << k << " " << n;
      EXPECT_TRUE(all_close(ga[1], gr[1], 1e-4, 1e-4)) << m << " " << k << " " << n;
    }
  }
  // A strided (permuted) input, as split_heads gives it.
  auto q = torch::randn({2, 11, 4, 8}, gen).permute({0, 2, 1, 3}).reshape({8, 11, 8});
  auto kk = torch::randn({8, 13, 8}, gen);
  EXPECT_TRUE(all_close(detail::small_bmm(q, kk, true, 1.0), torch::bmm(q, kk.transpose(1, 2)),
                        1e-4, 1e-4));
}

// One training step's loss and gradients, with the fused kernels on or off; same seeds.
std::vector<torch::Tensor> step_gradients(bool fused, torch::Tensor* loss) {
  FusedSwitch sw(fused);
  auto cfg = ModelConfig::named("tiny");
  DiffusionPlanner m(cfg, 1);
  randomize_weights(*m, 21);
  m->train();
  m->set_dropout_generator(make_generator(22));
  auto in = test::concat(test::concat(normalized_scene(cfg, SyntheticScene::typical(), 23),
                                      normalized_scene(cfg, SyntheticScene{9, 2, 30, 4, 3}, 24)),
                         normalized_scene(cfg, SyntheticScene::full(), 25));
  auto x = torch::randn({3, 11, 81, 4}, make_generator(26));
  auto out = m->forward(in, x, torch::tensor({0.6f, 0.2f, 0.9f}));
  *loss = (out - x).pow(2).mean();
  loss->backward();
  std::vector<torch::Tensor> grads;
  for (const auto& p : m->named_parameters())
    grads.push_back(p.value().grad().defined() ? p.value().grad().clone()
                                               : torch::zeros_like(p.value()));
  return grads;
}

TEST(FusedKernels, OneTrainingStepHasTheUnfusedGradients) {
  torch::Tensor lf, lu;
  const auto fused = step_gradients(true, &lf);
  const auto unfused = step_gradients(false, &lu);
  std::vector<std::string> names;
  {
    DiffusionPlanner m(ModelConfig::named("tiny"), 1);
    for (const auto& p : m->named_parameters()) names.push_back(p.key());
  }
  EXPECT_NEAR(lf.item<double>(), lu.item<double>(), 1e-5 * std::abs(lu.item<double>()));
  ASSERT_EQ(fused.size(), unfused.size());
  // Per tensor, relative to its largest gradient; a tensor whose gradient vanishes in exact
  // arithmetic (a token-mixing bias ahead of a LayerNorm: 1e-9, float rounding) is measured
  // against a floor of 1e-2 of the largest gradient of the network.
  double global = 0.0;
  for (const auto& g : unfused) global = std::max(global, g.abs().max().item<double>());
  double worst = 0.0;
  for (std::size_t i = 0; i < fused.size(); ++i) {
    const double scale = std::max(unfused[i].abs().max().item<double>(), 1e-2 * global);
    const double rel = test::max_abs_diff(fused[i], unfused[i]) / scale;
    if (rel > 1e-4) ADD_FAILURE() << names[i] << ": " << rel << " of " << scale;
    worst = std::max(worst, rel);
  }
  EXPECT_LT(worst, 1e-4);
}

}  // namespace
}  // namespace dplan::model

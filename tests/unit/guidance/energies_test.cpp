// The guidance energies: closed-form values, zero energy and zero gradient where a constraint
// holds, and autograd gradients against central finite differences in double precision.
#include "dplan/guidance/energies.hpp"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>

#include "dplan/core/error.hpp"
#include "dplan/guidance/drivable_sdf.hpp"
#include "guidance/detail/boxes.hpp"
#include "unit/model/model_test_util.hpp"

namespace dplan::guidance {
namespace {

const auto kDouble = torch::TensorOptions().dtype(torch::kDouble);

// [1, 80, 4] straight plan along heading h at speed v from the origin (rear axle).
torch::Tensor straight_plan(double v, double h = 0.0, std::int64_t steps = 80) {
  auto k = torch::arange(1, steps + 1, kDouble) * 0.1 * v;
  return torch::stack({k * std::cos(h), k * std::sin(h), torch::full_like(k, std::cos(h)),
                       torch::full_like(k, std::sin(h))},
                      -1)
      .unsqueeze(0);
}

// [1, N, 80, 4] neighbours standing still at the given (x, y, heading).
torch::Tensor standing(const std::vector<std::array<double, 3>>& poses, std::int64_t steps = 80) {
  std::vector<torch::Tensor> rows;
  for (const auto& p : poses) {
    rows.push_back(torch::tensor({p[0], p[1], std::cos(p[2]), std::sin(p[2])}, kDouble)
                       .view({1, 4})
                       .expand({steps, 4}));
  }
  return torch::stack(rows).unsqueeze(0);
}

GuidanceScene scene_with(std::int64_t n, double length = 4.0, double width = 2.0) {
  GuidanceScene s;
  s.neighbor_size =
      torch::tensor({length, width}, kDouble).view({1, 1, 2}).expand({1, n, 2}).clone();
  s.neighbor_valid = torch::ones({1, n}, torch::kBool);
  return s;
}

// Max relative error of autograd vs central differences of sum(energy) w.r.t. ego.
double gradient_error(const Energy& e, EnergyInput in, double h = 1e-6) {
  auto ego = in.ego.detach().clone().requires_grad_(true);
  in.ego = ego;
  auto g = torch::autograd::grad({e(in).sum()}, {ego})[0];
  auto fd = torch::zeros_like(ego);
  auto flat = ego.detach().clone().view(-1);
  for (std::int64_t i = 0; i < flat.numel(); ++i) {
    auto plus = flat.clone(), minus = flat.clone();
    plus[i] += h;
    minus[i] -= h;
    EnergyInput a = in, b = in;
    a.ego = plus.view(ego.sizes());
    b.ego = minus.view(ego.sizes());
    torch::NoGradGuard ng;
    fd.view(-1)[i] = (e(a).sum() - e(b).sum()) / (2 * h);
  }
  const double scale = std::max(1.0, fd.abs().max().item<double>());
  return (g - fd).abs().max().item<double>() / scale;
}

// ---------------------------------------------------------------------------------------------

TEST(Psi, IsZeroWithZeroSlopeAtZeroAndConvex) {
  auto x = torch::tensor({0.0, 0.5, 1.0, 2.0}, kDouble);
  auto p = psi(x);
  EXPECT_DOUBLE_EQ(p[0].item<double>(), 0.0);
  EXPECT_NEAR(p[2].item<double>(), std::exp(1.0) - 2.0, 1e-12);
  EXPECT_NEAR(p[3].item<double>(), std::exp(2.0) - 3.0, 1e-12);
}

TEST(Psi, BoundedIsPsiUpToTheCapAndItsTangentBeyond) {
  const double cap = 3.0;
  auto x = torch::tensor({0.0, 1.0, 2.999, 3.0, 4.0, 1000.0}, kDouble).requires_grad_(true);
  auto p = psi_bounded(x, cap);
  auto g = torch::autograd::grad({p.sum()}, {x})[0];
  for (int i = 0; i < 4; ++i) {
    const double xi = x[i].item<double>();
    EXPECT_NEAR(p[i].item<double>(), std::expm1(xi) - xi, 1e-12) << xi;
  }
  const double at_cap = std::expm1(cap) - cap, slope = std::expm1(cap);
  EXPECT_NEAR(p[4].item<double>(), at_cap + slope, 1e-9);
  EXPECT_NEAR(p[5].item<double>(), at_cap + slope * 997.0, 1e-6);
  // The slope is continuous at the cap and constant beyond; nothing overflows far out.
  EXPECT_NEAR(g[2].item<double>(), slope, 0.03);  // 1e-3 below the cap: e^3 * 1e-3 less
  EXPECT_NEAR(g[4].item<double>(), slope, 1e-12);
  EXPECT_NEAR(g[5].item<double>(), slope, 1e-12);
  EXPECT_TRUE(torch::isfinite(p).all().item<bool>());
  EXPECT_THROW(psi_bounded(x, 0.0), c10::Error);
}

TEST(Boxes, SignedDistanceOfAxisAlignedBoxesIsTheGapOrMinusTheDepth) {
  auto one = torch::ones({1}, kDouble);
  auto u = torch::tensor({{1.0, 0.0}}, kDouble);
  auto a = detail::box_corners(torch::tensor({{0.0, 0.0}}, kDouble), u, 4 * one, 2 * one);
  // Gap of 1.5 m along x (b spans x in [3.5, 7.5]).
  auto b = detail::box_corners(torch::tensor({{5.5, 0.0}}, kDouble), u, 4 * one, 2 * one);
  EXPECT_NEAR(detail::box_signed_distance(a, b).item<double>(), 1.5, 1e-12);
  // Diagonal gap: corner (2, 1) to corner (3, 2): sqrt(2).
  auto c = detail::box_corners(torch::tensor({{5.0, 3.0}}, kDouble), u, 4 * one, 2 * one);
  EXPECT_NEAR(detail::box_signed_distance(a, c).item<double>(), std::sqrt(2.0), 1e-12);
  // Overlap of 0.25 m in y (b spans y in [0.75, 2.75]) and 3 m in x: depth 0.25.
  auto d = detail::box_corners(torch::tensor({{1.0, 1.75}}, kDouble), u, 4 * one, 2 * one);
  EXPECT_NEAR(detail::box_signed_distance(a, d).item<double>(), -0.25, 1e-12);
  // Rotated by 90 degrees: a 4 x 2 box across the x axis at x = 5 spans x in [4, 6].
  auto r = detail::box_corners(torch::tensor({{5.0, 0.0}}, kDouble),
                               torch::tensor({{0.0, 1.0}}, kDouble), 4 * one, 2 * one);
  EXPECT_NEAR(detail::box_signed_distance(a, r).item<double>(), 2.0, 1e-12);
}

TEST(CollisionEnergy, ClosedFormForOneNearbyAndOneOverlappingNeighbour) {
  CollisionConfig cfg;
  cfg.r_m = 2.0;
  cfg.ego = {4.0, 2.0, 0.0};  // centred on the rear axle, to make the geometry plain
  CollisionEnergy e(cfg);
  GuidanceScene scene = scene_with(1);
  EnergyInput in{straight_plan(0.0), standing({{{5.0, 0.0, 0.0}}}), &scene, 0.0};
  // Ego at the origin (speed 0), neighbour 1 m ahead: D = 1, x = 0.5, all 80 pairs near.
  EXPECT_NEAR(e(in).item<double>(), std::exp(0.5) - 1.5, 1e-9);
  // Overlapping by 0.5 m: D = -0.5, x = 1.25; only overlaps.
  in.neighbors = standing({{{3.5, 0.0, 0.0}}});
  EXPECT_NEAR(e(in).item<double>(), std::exp(1.25) - 2.25, 1e-9);
  // Both: the two means add.
  GuidanceScene two = scene_with(2);
  in.scene = &two;
  in.neighbors = standing({{{3.5, 0.0, 0.0}}, {{0.0, 3.0, 0.0}}});  // second: D = 1 (y gap)
  EXPECT_NEAR(e(in).item<double>(), (std::exp(1.25) - 2.25) + (std::exp(0.5) - 1.5), 1e-9);
  // An absent neighbour counts for nothing.
  two.neighbor_valid[0][0] = false;
  EXPECT_NEAR(e(in).item<double>(), std::exp(0.5) - 1.5, 1e-9);
}

TEST(CollisionEnergy, ZeroWithZeroGradientBeyondR) {
  CollisionEnergy e(CollisionConfig{});
  GuidanceScene scene = scene_with(2);
  auto ego = straight_plan(10.0).requires_grad_(true);
  EnergyInput in{ego, standing({{{30.0, 8.0, 0.3}}, {{-20.0, -6.0, 2.0}}}), &scene, 0.0};
  auto v = e(in);
  EXPECT_EQ(v.item<double>(), 0.0);
  auto g = torch::autograd::grad({v.sum()}, {ego})[0];
  EXPECT_EQ(g.abs().max().item<double>(), 0.0);
}

TEST(CollisionEnergy, GradientMatchesFiniteDifferences) {
  CollisionConfig cfg;
  cfg.r_m = 3.0;
  CollisionEnergy e(cfg);
  auto gen = torch::make_generator<at::CPUGeneratorImpl>(3);
  // A curving ego plan passing two moving neighbours, one overlapping for part of the plan.
  auto k = torch::arange(1, 81, kDouble) * 0.1;
  auto h = 0.02 * k;
  auto ego = torch::stack({8.0 * k, 0.3 * k * k, torch::cos(h), torch::sin(h)}, -1).unsqueeze(0);
  ego = ego + 0.01 * torch::randn(ego.sizes(), gen, kDouble);
  auto n1 =
      torch::stack({20.0 + 2.0 * k, 1.5 + 0.0 * k, torch::ones_like(k), torch::zeros_like(k)}, -1);
  auto n2 = torch::stack(
      {40.0 - 3.0 * k, 4.0 + 0.0 * k, torch::cos(0.4 + 0 * k), torch::sin(0.4 + 0 * k)}, -1);
  GuidanceScene scene = scene_with(2, 4.5, 1.9);
  EnergyInput in{ego, torch::stack({n1, n2}).unsqueeze(0), &scene, 0.0};
  ASSERT_GT(e(in).item<double>(), 0.0);
  auto d = e.signed_distances(in);
  ASSERT_LT(d.min().item<double>(), 0.0) << "the scene should have overlaps";
  EXPECT_LT(gradient_error(e, in), 1e-6);
}

SpeedConfig mean_speed_config() {
  SpeedConfig c{10.0, 14.0, 0.1};
  c.profile = false;
  return c;
}

TEST(SpeedEnergy, ClosedFormAndZeroInsideTheBand) {
  // Constant speeds: the mean and the profile (without the ego's motion) agree.
  for (const bool profile : {false, true}) {
    SpeedConfig cfg = mean_speed_config();
    cfg.profile = profile;
    SpeedEnergy e(cfg);
    EnergyInput in{straight_plan(12.0, 0.7), {}, nullptr, 0.0};
    EXPECT_NEAR(SpeedEnergy::mean_speed(in.ego, 0.1).item<double>(), 12.0, 1e-9);
    auto ego = in.ego.clone().requires_grad_(true);
    in.ego = ego;
    auto v = e(in);
    EXPECT_EQ(v.item<double>(), 0.0) << profile;
    EXPECT_EQ(torch::autograd::grad({v.sum()}, {ego})[0].abs().max().item<double>(), 0.0);
    in.ego = straight_plan(16.0);
    EXPECT_NEAR(e(in).item<double>(), 4.0, 1e-9) << profile;
    in.ego = straight_plan(7.0);
    EXPECT_NEAR(e(in).item<double>(), 9.0, 1e-9) << profile;
  }
  EXPECT_TRUE(SpeedConfig{}.profile);  // the default
}

// [1, 80, 4] a straight plan whose first step is `first` metres and the rest at v m/s: the
// mean speed can be met this way, every step's speed cannot.
torch::Tensor lunge_plan(double first, double v) {
  auto x = first + torch::arange(0, 80, kDouble) * 0.1 * v;
  return torch::stack({x, torch::zeros_like(x), torch::ones_like(x), torch::zeros_like(x)}, -1)
      .unsqueeze(0);
}

TEST(SpeedEnergy, TheProfileCannotBeMetByOneLongFirstStep) {
  auto ego = lunge_plan(64.0, 4.0);  // mean (64 + 79 * 0.4) / 8 = 11.95 m/s
  SpeedEnergy mean(mean_speed_config());
  SpeedEnergy profile(SpeedConfig{});
  EXPECT_NEAR(SpeedEnergy::mean_speed(ego, 0.1).item<double>(), 11.95, 1e-9);
  EXPECT_EQ(mean({ego, {}, nullptr, 0.0}).item<double>(), 0.0);
  // (640 - 14)^2 once and (10 - 4)^2 79 times, over 80 steps.
  EXPECT_NEAR(profile({ego, {}, nullptr, 0.0}).item<double>(), (626.0 * 626.0 + 79 * 36.0) / 80,
              1e-6);
}

TEST(SpeedEnergy, TheProfileBandSlidesFromTheEgosSpeedAlongAJerkLimitedRamp) {
  SpeedEnergy e(SpeedConfig{});  // accel 1.5, jerk 3: g(t) = 1.5 t^2 to t = 0.5, 1.5 t - 0.375
  const auto b = e.band(
      3, 80,
      torch::tensor({{7.0, 0.5, 0.0, 0.0}, {17.0, 0.0, 0.0, 0.0}, {12.0, 0.0, 0.0, 0.0}}, kDouble),
      kDouble);
  auto g = [](double t) { return t <= 0.5 ? 1.5 * t * t : 1.5 * t - 0.375; };
  for (int i : {1, 3, 5, 10, 20, 30, 80}) {
    const double t = 0.1 * i;
    // Below the band it rises with the ramp, 4 m/s wide; above it, it falls; inside it is the
    // band.
    EXPECT_NEAR(b.low[0][i - 1].item<double>(), std::min(10.0, 7.0 + g(t)), 1e-12) << i;
    EXPECT_NEAR(b.high[0][i - 1].item<double>(), std::min(10.0, 7.0 + g(t)) + 4.0, 1e-12) << i;
    EXPECT_NEAR(b.low[1][i - 1].item<double>(), std::max(14.0, 17.0 - g(t)) - 4.0, 1e-12) << i;
    EXPECT_NEAR(b.high[1][i - 1].item<double>(), std::max(14.0, 17.0 - g(t)), 1e-12) << i;
    EXPECT_NEAR(b.low[2][i - 1].item<double>(), 10.0, 1e-12) << i;
    EXPECT_NEAR(b.high[2][i - 1].item<double>(), 14.0, 1e-12) << i;
  }
  GuidanceScene scene;
  scene.ego_motion = torch::tensor({{7.0, 0.5, 0.0, 0.0}, {17.0, 0.0, 0.0, 0.0}}, kDouble);
  // Holding 7 m/s is penalised only as the ramp pulls away from it; reaching 10 m/s in the
  // first step is not, jumping to 14 m/s is.
  auto twice = [](const torch::Tensor& plan) { return torch::cat({plan, plan}); };
  auto held = e({twice(straight_plan(7.0)), {}, &scene, 0.0});
  double expected = 0.0;
  for (int i = 1; i <= 80; ++i) expected += std::pow(std::min(10.0, 7.0 + g(0.1 * i)) - 7.0, 2);
  EXPECT_NEAR(held[0].item<double>(), expected / 80, 1e-9);
  EXPECT_LT(e({twice(straight_plan(10.0)), {}, &scene, 0.0})[0].item<double>(), 1e-20);
  EXPECT_NEAR(e({twice(lunge_plan(1.4, 10.0)), {}, &scene, 0.0})[0].item<double>(),
              std::pow(14.0 - (7.0 + g(0.1) + 4.0), 2) / 80, 1e-9);
  SpeedConfig off;
  off.use_ego_motion = false;
  EXPECT_NEAR(SpeedEnergy(off)({twice(straight_plan(7.0)), {}, &scene, 0.0})[0].item<double>(), 9.0,
              1e-9);
}

TEST(SpeedEnergy, TheProfilesGaussNewtonStepPutsEveryStepOnItsBand) {
  SpeedEnergy e(SpeedConfig{});
  GuidanceScene scene;
  scene.ego_motion = torch::tensor({{5.0, 0.0, 0.0, 0.0}}, kDouble);
  // A curving plan at 5 m/s, then one that lunges.
  auto k = torch::arange(1, 81, kDouble) * 0.1;
  auto h = 0.05 * k;
  auto curve = torch::stack({5.0 * k, 0.4 * k * k, torch::cos(h), torch::sin(h)}, -1).unsqueeze(0);
  for (const auto& ego : {curve, lunge_plan(64.0, 4.0)}) {
    const auto b = e.band(1, 80, scene.ego_motion, kDouble);
    const auto want =
        torch::minimum(torch::maximum(SpeedEnergy::step_speeds(ego, 0.1), b.low), b.high);
    auto moved = ego.clone();
    moved.slice(-1, 0, 2) += e.gauss_newton_step(ego, scene.ego_motion);
    // (the ridge for the directions no speed sees leaves ~1e-4 m/s)
    EXPECT_LT((SpeedEnergy::step_speeds(moved, 0.1) - want).abs().max().item<double>(), 1e-3);
    EXPECT_LT(e({moved, {}, &scene, 0.0}).item<double>(), 1e-8);
  }
  // Inside its band a plan does not move.
  const auto cruising = torch::tensor({{12.0, 0.0, 0.0, 0.0}}, kDouble);
  EXPECT_EQ(e.gauss_newton_step(straight_plan(12.0), cruising).abs().max().item<double>(), 0.0);
  // With the metric the value stays and the gradient is the scaled step.
  auto ego = curve.clone().requires_grad_(true);
  EnergyInput in{ego, {}, &scene, 0.0};
  const double value = e(in).item<double>();
  in.newton_metric = torch::tensor({4.0, 0.25}, kDouble);
  auto v = e(in);
  EXPECT_NEAR(v.item<double>(), value, 1e-12 * value);
  auto grad = torch::autograd::grad({v.sum()}, {ego})[0];
  EXPECT_TRUE(test::all_close(grad.slice(-1, 0, 2),
                              -e.gauss_newton_step(curve, scene.ego_motion) / in.newton_metric,
                              1e-12, 1e-12));
}

// Straight through, guidance takes the speed energy's gradient in acceleration space: same
// value; an end-point gradient becomes a smooth ramp that starts flat (no jump in speed).
TEST(AccelerationSpaceGradient, KeepsTheValueAndSpreadsAnEndPointGradientSmoothly) {
  auto ego = straight_plan(5.0).requires_grad_(true);
  auto st = acceleration_space_gradient(ego);
  EXPECT_EQ((st - ego).abs().max().item<double>(), 0.0);
  auto g = torch::autograd::grad({st.select(1, 79).select(-1, 0).sum()}, {ego})[0];  // d x_80
  // (M M^T)_{i,80} / (M M^T)_{80,80} with M_ij = max(0, i - j + 1) (1-based).
  auto expected = [](int i) {
    double num = 0, den = 0;
    for (int k = 1; k <= 80; ++k) {
      num += std::max(0, i - k + 1) * std::max(0, 80 - k + 1);
      den += std::pow(std::max(0, 80 - k + 1), 2);
    }
    return num / den;
  };
  for (int i : {1, 10, 40, 80}) EXPECT_NEAR(g[0][i - 1][0].item<double>(), expected(i), 1e-12) << i;
  EXPECT_NEAR(g[0][79][0].item<double>(), 1.0, 1e-12);
  EXPECT_LT(g[0][0][0].item<double>(), 5e-4);  // flat start
  for (int i = 1; i < 80; ++i) EXPECT_GT(g[0][i][0].item<double>(), g[0][i - 1][0].item<double>());
  EXPECT_EQ(g.select(-1, 1).abs().max().item<double>(), 0.0);
  EXPECT_EQ(g.slice(-1, 2).abs().max().item<double>(), 0.0);
  EXPECT_TRUE(SpeedEnergy(mean_speed_config()).acceleration_space());
  EXPECT_FALSE(SpeedEnergy(SpeedConfig{}).acceleration_space());  // the profile: Gauss-Newton
  EXPECT_FALSE(ComfortEnergy(ComfortConfig{}).acceleration_space());
}

TEST(SpeedEnergy, GradientMatchesFiniteDifferences) {
  auto gen = torch::make_generator<at::CPUGeneratorImpl>(5);
  auto ego = straight_plan(17.0, 0.3) + 0.05 * torch::randn({1, 80, 4}, gen, kDouble);
  EnergyInput in{torch::cat({ego, straight_plan(6.0)}), {}, nullptr, 0.0};
  EXPECT_LT(gradient_error(SpeedEnergy(mean_speed_config()), in), 1e-6);
  GuidanceScene scene;
  scene.ego_motion = torch::tensor({{16.0, 0.0, 0.0, 0.0}, {5.0, 0.0, 0.0, 0.0}}, kDouble);
  in.scene = &scene;
  EXPECT_LT(gradient_error(SpeedEnergy(SpeedConfig{}), in), 1e-6);
}

TEST(ComfortEnergy, ZeroForConstantSpeedAndConstantAcceleration) {
  ComfortEnergy e(ComfortConfig{});
  EnergyInput in{straight_plan(15.0, -0.4), {}, nullptr, 0.0};
  EXPECT_LT(e(in).item<double>(), 1e-18);
  // Constant acceleration 2 m/s^2 from 5 m/s: zero jerk (a quadratic is exact for order 2).
  auto k = torch::arange(1, 81, kDouble) * 0.1;
  auto s = 5.0 * k + k * k;
  in.ego = torch::stack({s, torch::zeros_like(s), torch::ones_like(s), torch::zeros_like(s)}, -1)
               .unsqueeze(0);
  const auto sig = e.signals(in.ego);
  EXPECT_LT(sig.lon_jerk.abs().max().item<double>(), 1e-6);
  EXPECT_LT(e(in).item<double>(), 1e-18);
}

TEST(ComfortEnergy, PenalisesOnlyTheExcessOverTheBounds) {
  ComfortConfig cfg;
  ComfortEnergy e(cfg);
  // A circle at 10 m/s with radius 10 m: a_lat = 10 m/s^2 > 4.89.
  auto k = torch::arange(1, 81, kDouble) * 0.1;
  auto phi = k;  // v / R = 1 rad/s
  auto ego = torch::stack({10.0 * torch::sin(phi), 10.0 * (1 - torch::cos(phi)), torch::cos(phi),
                           torch::sin(phi)},
                          -1)
                 .unsqueeze(0);
  EnergyInput in{ego, {}, nullptr, 0.0};
  const auto sig = e.signals(ego);
  EXPECT_NEAR(sig.lat_accel.slice(1, 5, 75).mean().item<double>(), 10.0, 0.2);
  const double lat_only = e(in).item<double>();
  EXPECT_GT(lat_only, 20.0);  // ~ (10 - 4.89)^2 = 26.1
  cfg.lat_weight = 0.0;
  EXPECT_LT(ComfortEnergy(cfg)(in).item<double>(), 0.05 * lat_only);
  // A hard brake from 15 m/s (jerk spike) costs jerk, not lateral acceleration.
  auto v = torch::where(k < 3.0, torch::full_like(k, 15.0),
                        torch::clamp_min(15.0 - 8.0 * (k - 3.0), 0.0));
  auto x = torch::cumsum(v * 0.1, 0);
  auto brake =
      torch::stack({x, torch::zeros_like(x), torch::ones_like(x), torch::zeros_like(x)}, -1)
          .unsqueeze(0);
  in.ego = brake;
  EXPECT_GT(ComfortEnergy(cfg)(in).item<double>(), 0.1);
}

TEST(ComfortEnergy, GradientMatchesFiniteDifferences) {
  ComfortConfig cfg;
  cfg.j_max_mps3 = 1.0;
  cfg.a_lat_max_mps2 = 0.5;
  ComfortEnergy e(cfg);
  auto gen = torch::make_generator<at::CPUGeneratorImpl>(7);
  auto k = torch::arange(1, 81, kDouble) * 0.1;
  auto ego = torch::stack({10 * k + 0.5 * torch::sin(3 * k), 0.2 * k * k, torch::cos(0.4 * k),
                           torch::sin(0.4 * k)},
                          -1)
                 .unsqueeze(0) +
             0.02 * torch::randn({1, 80, 4}, gen, kDouble);
  EnergyInput in{ego, {}, nullptr, 0.0};
  ASSERT_GT(e(in).item<double>(), 0.0);
  EXPECT_LT(gradient_error(e, in), 1e-6);
}

// A plan along x at 10 m/s that brakes at 8 m/s^2 from 2 s (a_lon and jerk beyond nuPlan's bounds).
torch::Tensor braking_plan() {
  auto k = torch::arange(1, 81, kDouble) * 0.1;
  auto v = torch::where(k < 2.0, torch::full_like(k, 10.0),
                        torch::clamp_min(10.0 - 8.0 * (k - 2.0), 0.0));
  auto x = torch::cumsum(v * 0.1, 0);
  return torch::stack({x, torch::zeros_like(x), torch::ones_like(x), torch::zeros_like(x)}, -1)
      .unsqueeze(0);
}

TEST(ComfortEnergy, TheLongitudinalAccelerationHasNuPlansAsymmetricBounds) {
  ComfortConfig cfg;
  cfg.j_max_mps3 = 1e3;  // jerk out of the way
  auto k = torch::arange(1, 81, kDouble) * 0.1;
  auto plan = [&](double a) {
    auto x = 5.0 * k + 0.5 * a * k * k;
    return torch::stack({x, torch::zeros_like(x), torch::ones_like(x), torch::zeros_like(x)}, -1)
        .unsqueeze(0);
  };
  // Constant accelerations (x stays increasing over 8 s for both): -3 and 2 are inside
  // [-4.05, 2.40]; 3 is above it by 0.6 on every interior step.
  ComfortEnergy e(cfg);
  EXPECT_LT(e({plan(2.0), {}, nullptr, 0.0}).item<double>(), 1e-18);
  EXPECT_LT(e({plan(-0.6), {}, nullptr, 0.0}).item<double>(), 1e-18);
  const double above = e({plan(3.0), {}, nullptr, 0.0}).item<double>();
  EXPECT_NEAR(above, 0.36 * 79.0 / 81.0, 1e-6);  // 79 interior rows of 81
  cfg.lon_accel_weight = 0.0;
  EXPECT_LT(ComfortEnergy(cfg)({plan(3.0), {}, nullptr, 0.0}).item<double>(), 1e-18);
  const auto text = ComfortEnergy(ComfortConfig{}).to_string();  // for logs and run directories
  EXPECT_NE(text.find("a_lon in [-4.05, 2.4]"), std::string::npos) << text;
  EXPECT_NE(text.find("start from the ego's motion"), std::string::npos) << text;
}

// Guidance moves the plan along the Gauss-Newton step: here the signals are linear in the
// points, so one step puts every violating signal on its bound; a few bring the energy to 0.
TEST(ComfortEnergy, TheGaussNewtonStepRemovesTheViolationsAndIsZeroWhereComfortable) {
  ComfortEnergy e(ComfortConfig{});
  auto ego = braking_plan();
  EnergyInput in{ego, {}, nullptr, 0.0};
  const double before = e(in).item<double>();
  ASSERT_GT(before, 1.0);
  auto p = ego.clone();
  std::vector<double> after;
  for (int i = 0; i < 4; ++i) {
    auto step = e.gauss_newton_step(p);
    ASSERT_EQ(step.sizes(), (std::vector<std::int64_t>{1, 80, 2}));
    p.slice(-1, 0, 2) += step;
    after.push_back(e({p, {}, nullptr, 0.0}).item<double>());
  }
  EXPECT_LT(after[0], 0.05 * before);
  EXPECT_LT(after[3], 1e-6 * before);
  // Headings are held and the brake becomes a smooth, earlier one: the speed falls step by step
  // within the acceleration bound, and no point moves by more than a few metres.
  EXPECT_TRUE(torch::equal(p.slice(-1, 2), ego.slice(-1, 2)));
  auto x = torch::cat({torch::zeros({1}, kDouble), p[0].select(-1, 0)});
  auto v = (x.slice(0, 1) - x.slice(0, 0, -1)) / 0.1;
  auto dv = v.slice(0, 1) - v.slice(0, 0, -1);
  EXPECT_LT(dv.max().item<double>(), 1e-6);
  EXPECT_GT(dv.min().item<double>(), -0.1 * 4.05 - 1e-6);
  EXPECT_LT((p - ego).abs().max().item<double>(), 5.0);
  // Comfortable plans do not move.
  EXPECT_EQ(e.gauss_newton_step(straight_plan(12.0)).abs().max().item<double>(), 0.0);
}

TEST(ComfortEnergy, WithNewtonMetricTheValueStaysAndTheGradientIsTheScaledStep) {
  ComfortEnergy e(ComfortConfig{});
  auto ego = braking_plan().requires_grad_(true);
  EnergyInput in{ego, {}, nullptr, 0.0};
  const double value = e(in).item<double>();
  in.newton_metric = torch::tensor({4.0, 0.25}, kDouble);
  auto v = e(in);
  EXPECT_NEAR(v.item<double>(), value, 1e-12 * value);
  auto g = torch::autograd::grad({v.sum()}, {ego})[0];
  auto step = e.gauss_newton_step(ego.detach());
  EXPECT_TRUE(test::all_close(g.slice(-1, 0, 2), -step / in.newton_metric, 1e-12, 1e-12));
  EXPECT_EQ(g.slice(-1, 2).abs().max().item<double>(), 0.0);
}

TEST(ComfortEnergy, WithTheEgoMotionThePlanStartIsJudgedAgainstTheCurrentVelocity) {
  ComfortConfig cfg;
  cfg.use_ego_motion = true;
  ComfortEnergy e(cfg);
  GuidanceScene moving;
  moving.ego_motion = torch::tensor({{10.0, 0.0, 0.0, 0.0}}, kDouble);  // 10 m/s now
  GuidanceScene still;
  still.ego_motion = torch::zeros({1, 4}, kDouble);
  // Continuing at 10 m/s is comfortable for a moving ego, and a jolt for a standing one.
  EXPECT_LT(e({straight_plan(10.0), {}, &moving, 0.0}).item<double>(), 1e-18);
  EXPECT_GT(e({straight_plan(10.0), {}, &still, 0.0}).item<double>(), 1.0);
  // Without the motion (or with use_ego_motion off) only the current pose counts.
  EXPECT_LT(e({straight_plan(10.0), {}, nullptr, 0.0}).item<double>(), 1e-18);
  ComfortConfig off;
  off.use_ego_motion = false;
  EXPECT_LT(ComfortEnergy(off)({straight_plan(10.0), {}, &still, 0.0}).item<double>(), 1e-18);
  EXPECT_TRUE(ComfortConfig{}.use_ego_motion);  // the default
  EXPECT_EQ(e.signals(straight_plan(10.0), moving.ego_motion).lon_jerk.size(1), 83);
  // The step from standing still starts the plan gently: its first 0.1 s shrinks.
  auto step = e.gauss_newton_step(straight_plan(10.0), still.ego_motion);
  EXPECT_LT(step[0][0][0].item<double>(), -0.5);
}

// ---------------------------------------------------------------------------------------------

SdfGrid small_grid() {
  SdfGrid g;
  g.x_min_m = -10.0;
  g.y_min_m = -10.0;
  g.resolution_m = 0.5;
  g.width = 121;  // to 50 m
  g.height = 41;  // to 10 m
  return g;
}

TEST(DrivableSdf, ARectangleGivesDistancesToItsBoundary) {
  const SdfGrid g = small_grid();
  geometry::Polygon road;
  road.outer = {{-20.0, -2.25}, {60.0, -2.25}, {60.0, 2.25}, {-20.0, 2.25}};  // |y| < 2.25
  const auto mask = rasterize({road}, g);
  const auto sdf = sdf_from_mask(mask, g);  // nodes every 0.5 m: inside |y| <= 2.0
  // The zero level lies half way between the nodes y = 2.0 and 2.5, i.e. at 2.25 here.
  auto at = [&](double x, double y) {
    return sdf_lookup(sdf.unsqueeze(0), g, torch::tensor({{{x, y}}}, kDouble)).item<double>();
  };
  EXPECT_NEAR(at(5.0, 0.0), -2.25, 1e-12);
  EXPECT_NEAR(at(5.0, 2.25), 0.0, 1e-12);
  EXPECT_NEAR(at(5.0, 5.0), 2.75, 1e-12);
  EXPECT_NEAR(at(5.0, -7.25), 5.0, 1e-12);
  EXPECT_NEAR(at(7.3, 3.6), 1.35, 1e-12);  // bilinear between nodes of a linear field
  // Beyond the grid the border is read.
  EXPECT_NEAR(at(5.0, 30.0), at(5.0, 10.0), 1e-12);
}

TEST(DrivableSdf, HolesAndEmptyMasks) {
  const SdfGrid g = small_grid();
  geometry::Polygon square;
  square.outer = {{0.0, -5.0}, {10.0, -5.0}, {10.0, 5.0}, {0.0, 5.0}};
  square.holes = {{{4.1, -1.1}, {4.1, 1.1}, {6.1, 1.1}, {6.1, -1.1}}};
  const auto mask = rasterize({square}, g);
  auto node = [&](double x, double y) {
    const auto i = static_cast<std::size_t>(std::lround((x - g.x_min_m) / g.resolution_m));
    const auto j = static_cast<std::size_t>(std::lround((y - g.y_min_m) / g.resolution_m));
    return mask[j * static_cast<std::size_t>(g.width) + i];
  };
  EXPECT_EQ(node(2.0, 0.0), 1);
  EXPECT_EQ(node(5.0, 0.0), 0);  // in the hole
  EXPECT_EQ(node(12.0, 0.0), 0);
  const auto none = sdf_from_mask(std::vector<std::uint8_t>(mask.size(), 0), g);
  EXPECT_EQ(none.abs().max().item<double>(), 0.0);
}

TEST(DrivableSdf, FromAMapInTheEgoFrame) {
  // A straight lane along the world's y axis, 4 m wide; the ego at (100, 20) heading north.
  scenario::MapData data;
  scenario::Lane lane;
  lane.id = 1;
  lane.centerline = geometry::Polyline({{100.0, 0.0}, {100.0, 300.0}});
  lane.polygon.outer = {{98.0, 0.0}, {102.0, 0.0}, {102.0, 300.0}, {98.0, 300.0}};
  data.lanes.push_back(lane);
  const scenario::Map map(std::move(data));
  const geometry::Pose2 ego{100.0, 20.0, geometry::kPi / 2};
  SdfGrid g;
  const auto sdf = drivable_sdf(map, ego, g);
  auto at = [&](double x, double y) {
    return sdf_lookup(sdf.unsqueeze(0), g, torch::tensor({{{x, y}}}, kDouble)).item<double>();
  };
  // Ego frame: x forward (north), y left (west): the lane is |y| < 2.
  EXPECT_NEAR(at(20.0, 0.0), -2.0, 0.26);
  EXPECT_NEAR(at(20.0, 5.0), 3.0, 0.26);
  EXPECT_NEAR(at(20.0, -6.0), 4.0, 0.26);
  EXPECT_NEAR(at(-30.0, 0.0), 9.75, 0.26);  // 10 m behind the lane's start
}

TEST(DrivableEnergy, ZeroInsideAndClosedFormOutside) {
  DrivableConfig cfg;
  cfg.grid = small_grid();
  cfg.ego = {4.0, 2.0, 0.0};
  cfg.omega_d = 2.0;
  DrivableEnergy e(cfg);
  // A linear field d = y - 3 (outside above y = 3): bilinear lookups are exact.
  auto ys = torch::arange(cfg.grid.height, kDouble) * cfg.grid.resolution_m + cfg.grid.y_min_m;
  GuidanceScene scene;
  scene.grid = cfg.grid;
  scene.sdf = (ys - 3.0).view({1, -1, 1}).expand({1, cfg.grid.height, cfg.grid.width}).clone();
  auto ego = straight_plan(0.0).clone();
  EnergyInput in{ego, {}, &scene, 0.0};
  EXPECT_EQ(e(in).item<double>(), 0.0);  // corners at y = +-1
  // Shifted to y = 2.5: the left corners (y = 3.5) are 0.5 m out, the right ones inside.
  in.ego = ego.clone();
  in.ego.select(-1, 1).fill_(2.5);
  EXPECT_NEAR(e(in).item<double>(), std::exp(1.0) - 2.0, 1e-9);
}

TEST(DrivableEnergy, GradientMatchesFiniteDifferences) {
  DrivableConfig cfg;
  cfg.grid = small_grid();
  DrivableEnergy e(cfg);
  auto xs = torch::arange(cfg.grid.width, kDouble) * cfg.grid.resolution_m + cfg.grid.x_min_m;
  auto ys = torch::arange(cfg.grid.height, kDouble) * cfg.grid.resolution_m + cfg.grid.y_min_m;
  GuidanceScene scene;
  scene.grid = cfg.grid;
  // A linear field in both x and y (bilinear-exact, so no kinks at cell edges).
  scene.sdf = (0.8 * ys.view({-1, 1}) + 0.05 * xs.view({1, -1}) - 2.0).unsqueeze(0);
  auto gen = torch::make_generator<at::CPUGeneratorImpl>(9);
  auto ego = straight_plan(4.0, 0.1) + 0.1 * torch::randn({1, 80, 4}, gen, kDouble);
  EnergyInput in{ego, {}, &scene, 0.0};
  ASSERT_GT(e(in).item<double>(), 0.0);
  EXPECT_LT(gradient_error(e, in), 1e-6);
}

TEST(DrivableEnergy, FarOffTheRoadTheGradientIsBoundedAndMatchesFiniteDifferences) {
  DrivableConfig cfg;
  cfg.grid = small_grid();
  cfg.ego = {4.0, 2.0, 0.0};
  auto ys = torch::arange(cfg.grid.height, kDouble) * cfg.grid.resolution_m + cfg.grid.y_min_m;
  GuidanceScene scene;
  scene.grid = cfg.grid;
  // d = 40 (y - 3): a corner at y = 3.5 is 20 m out; e^20 would be the unbounded slope.
  scene.sdf =
      (40.0 * (ys - 3.0)).view({1, -1, 1}).expand({1, cfg.grid.height, cfg.grid.width}).clone();
  auto ego = straight_plan(0.0).clone();
  ego.select(-1, 1).fill_(2.5);
  auto gen = torch::make_generator<at::CPUGeneratorImpl>(4);
  ego.slice(-1, 0, 2) += 0.01 * torch::randn({1, 80, 2}, gen, kDouble);
  DrivableEnergy e(cfg);
  EnergyInput in{ego, {}, &scene, 0.0};
  const double expected = std::expm1(3.0) - 3.0 + std::expm1(3.0) * (20.0 - 3.0);
  EXPECT_NEAR(e(in).item<double>(), expected, 2.0);  // the noise moves corners by ~0.4 m of d
  EXPECT_LT(gradient_error(e, in), 1e-6);
  auto x = ego.clone().requires_grad_(true);
  in.ego = x;
  auto g = torch::autograd::grad({e(in).sum()}, {x})[0];
  // Per point: 2 outside corners of 160, each pulling with slope (e^3 - 1) * 40 / m.
  EXPECT_LT(g.abs().max().item<double>(), 2.0 * std::expm1(3.0) * 40.0 / 160.0 + 1e-9);
  cfg.cap = 0.0;
  EXPECT_THROW(DrivableEnergy{cfg}, dplan::ConfigError);
}

// ---------------------------------------------------------------------------------------------

TEST(OfficialCollisionEnergy, NoNeighbourNearbyGivesRewardMinusOneAndNoGradient) {
  OfficialCollisionEnergy e(OfficialCollisionConfig{});
  GuidanceScene scene = scene_with(1);
  // Far on both axes: the official distance is the smallest positive SAT gap (spec 4.2), so a
  // neighbour 20 m to the side still counts as near whenever the boxes' longitudinal extents
  // are about to overlap.
  EnergyInput in{straight_plan(10.0), standing({{{300.0, 200.0, 0.0}}}), &scene, 0.0};
  EXPECT_NEAR(e.reward(in).item<double>(), -1.0, 1e-12);
  in.neighbors = standing({{{30.0, 20.0, 0.0}}});
  EXPECT_LT(e.reward(in).item<double>(), -1.5);
  in.neighbors = standing({{{300.0, 200.0, 0.0}}});
  EXPECT_EQ(e.smoothed_gradient(in).abs().max().item<double>(), 0.0);
  EXPECT_EQ(e(in).item<double>(), 0.0);
}

TEST(OfficialCollisionEnergy, LateralOnlySmoothedGradientAndItsSurrogate) {
  OfficialCollisionEnergy e(OfficialCollisionConfig{});
  GuidanceScene scene = scene_with(1);
  // A neighbour standing just left of the ego's path around t = 3 s.
  auto ego = straight_plan(10.0, 0.2);
  auto p = ego[0][29];
  const double h = 0.2;
  EnergyInput in{ego,
                 standing({{{p[0].item<double>() - 3.0 * std::sin(h),
                             p[1].item<double>() + 3.0 * std::cos(h), h}}}),
                 &scene, 0.0};
  ASSERT_LT(e.reward(in).item<double>(), -1.0);
  auto g = e.smoothed_gradient(in);  // [1, 81, 2]
  // No longitudinal component at any step.
  auto head = torch::stack(
      {torch::full({81}, std::cos(h), kDouble), torch::full({81}, std::sin(h), kDouble)}, -1);
  EXPECT_LT((g[0] * head).sum(-1).abs().max().item<double>(), 1e-12);
  // The reward rises moving right (away from the neighbour): g points to the right.
  auto right = torch::tensor({std::sin(h), -std::cos(h)}, kDouble);
  EXPECT_GT((g[0][30] * right).sum().item<double>(), 0.0);
  // Smoothing spreads it over neighbouring steps (std ~ 7 steps) beyond the colliding ones.
  EXPECT_GT(g[0][16].abs().sum().item<double>(), 0.0);
  // dE/dxy = -3 g_hat.
  auto x = ego.clone().requires_grad_(true);
  in.ego = x;
  auto grad = torch::autograd::grad({e(in).sum()}, {x})[0];
  EXPECT_LT((grad.slice(-1, 0, 2) + 3.0 * g.slice(1, 1)).abs().max().item<double>(), 1e-12);
  EXPECT_EQ(grad.slice(-1, 2, 4).abs().max().item<double>(), 0.0);
}

TEST(OfficialCollisionEnergy, RewardGradientMatchesFiniteDifferences) {
  OfficialCollisionEnergy e(OfficialCollisionConfig{});
  GuidanceScene scene = scene_with(1);
  auto ego = straight_plan(10.0, 0.0);
  EnergyInput in{ego, standing({{{30.5, 2.9, 0.1}}}), &scene, 0.0};
  auto xy = ego.slice(-1, 0, 2).contiguous().requires_grad_(true);
  auto with = [&](const torch::Tensor& v) {
    EnergyInput a = in;
    a.ego = torch::cat({v, ego.slice(-1, 2, 4)}, -1);
    return e.reward(a).sum();
  };
  auto g = torch::autograd::grad({with(xy)}, {xy})[0];
  ASSERT_GT(g.abs().max().item<double>(), 0.0);
  auto flat = xy.detach().contiguous().view(-1);
  double err = 0.0;
  for (std::int64_t i = 0; i < flat.numel(); ++i) {
    auto a = flat.clone(), b = flat.clone();
    a[i] += 1e-6;
    b[i] -= 1e-6;
    const double fd = (with(a.view(xy.sizes())) - with(b.view(xy.sizes()))).item<double>() / 2e-6;
    err = std::max(err, std::abs(fd - g.reshape(-1)[i].item<double>()));
  }
  EXPECT_LT(err, 1e-6);
}

}  // namespace
}  // namespace dplan::guidance

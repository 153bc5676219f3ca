// The guidance mechanism and the --guide specs: the x0 update in both modes against its closed
// form, windows and scale, row independence (batch > 1, K samples), guided sampling lowering the
// final energy relative to unguided sampling from the same noise, and the spec parser's errors.
#include "dplan/guidance/guidance.hpp"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

#include "dplan/core/error.hpp"
#include "dplan/diffusion/dpm_solver.hpp"
#include "dplan/guidance/energies.hpp"
#include "dplan/model/inference.hpp"
#include "dplan/model/normalizer.hpp"
#include "unit/model/model_test_util.hpp"

namespace dplan::guidance {
namespace {

const auto kDouble = torch::TensorOptions().dtype(torch::kDouble);

// ---------------------------------------------------------------------------------------------
// Specs

TEST(GuideSpec, ParsesNamesWeightsParametersWindowsAndModes) {
  auto s = parse_guide_spec("speed:0.5,v_low=10,v_high=14");
  EXPECT_EQ(s.name, "speed");
  EXPECT_DOUBLE_EQ(s.weight, 0.5);
  EXPECT_DOUBLE_EQ(s.params.at("v_low"), 10.0);
  EXPECT_DOUBLE_EQ(s.params.at("v_high"), 14.0);
  EXPECT_FALSE(s.t_max.has_value());
  // Per-energy defaults: comfort and the speed profile 1e4 (the whole Gauss-Newton step), the
  // mean speed 1000, all straight through.
  auto c = parse_guide_spec("comfort");
  EXPECT_DOUBLE_EQ(c.weight, 1e4);
  EXPECT_TRUE(c.params.empty());
  EXPECT_EQ(*c.mode, GuidanceMode::kStraightThrough);
  auto v = parse_guide_spec("speed");
  EXPECT_DOUBLE_EQ(v.weight, 1e4);
  EXPECT_EQ(*v.mode, GuidanceMode::kStraightThrough);
  EXPECT_DOUBLE_EQ(parse_guide_spec("speed,profile=0").weight, 1000.0);
  EXPECT_DOUBLE_EQ(parse_guide_spec("speed:2,profile=0").weight, 2.0);
  EXPECT_NE(make_energy(parse_guide_spec("speed,accel=2"))->to_string().find("2 m/s^2"),
            std::string::npos);
  EXPECT_EQ(*parse_guide_spec("speed:3,mode=network").mode, GuidanceMode::kThroughNetwork);
  EXPECT_DOUBLE_EQ(parse_guide_spec("collision").weight, 1.0);
  auto d = parse_guide_spec("drivable, omega_d=2 ,t_min=0.01,t_max=0.4,mode=x0");
  EXPECT_DOUBLE_EQ(d.params.at("omega_d"), 2.0);
  EXPECT_DOUBLE_EQ(*d.t_min, 0.01);
  EXPECT_DOUBLE_EQ(*d.t_max, 0.4);
  EXPECT_EQ(*d.mode, GuidanceMode::kStraightThrough);
  // The official variant brings its own defaults.
  auto o = parse_guide_spec("collision-official");
  EXPECT_DOUBLE_EQ(o.weight, 0.5);
  EXPECT_DOUBLE_EQ(*o.t_min, 0.005);
  EXPECT_DOUBLE_EQ(*o.t_max, 0.1);
  EXPECT_EQ(*o.mode, GuidanceMode::kStraightThrough);
  EXPECT_EQ(make_energy(parse_guide_spec("collision:2,r=3"))->name(), "collision");
  auto drivable = make_energy(parse_guide_spec("drivable,cap=5"));
  EXPECT_NE(drivable->to_string().find("cap=5"), std::string::npos) << drivable->to_string();
}

void expect_config_error(const std::string& spec, const std::string& field,
                         const std::string& needle) {
  try {
    (void)parse_guide_spec(spec);
    ADD_FAILURE() << spec << " was accepted";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.field(), field) << spec << ": " << e.what();
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    EXPECT_NE(e.file().find(spec), std::string::npos) << e.what();
  }
}

TEST(GuideSpec, BadSpecsNameTheBadField) {
  expect_config_error("colision:1", "name", "unknown energy 'colision'");
  expect_config_error("", "name", "missing");
  expect_config_error("speed:fast", "weight", "not a finite number");
  expect_config_error("speed:-1", "weight", ">= 0");
  expect_config_error("speed:1:2", "weight", "name[:weight]");
  expect_config_error("speed,v_lo=10", "v_lo", "unknown key for 'speed'");
  expect_config_error("speed,v_low", "v_low", "key=value");
  expect_config_error("speed,v_low=10,v_low=11", "v_low", "twice");
  expect_config_error("speed,v_low=abc", "v_low", "not a finite number");
  expect_config_error("speed,v_low=nan", "v_low", "not a finite number");
  expect_config_error("speed,v_low=15,v_high=10", "v_high", ">= v_low");
  expect_config_error("speed,,v_low=1", "item 1", "empty");
  expect_config_error("speed,profile=2", "profile", "0 or 1");
  expect_config_error("speed,accel=0", "accel", "> 0");
  expect_config_error("speed,jerk=-1", "jerk", "> 0");
  expect_config_error("collision,r=0", "r", "> 0");
  expect_config_error("drivable,mode=fast", "mode", "network or x0");
  expect_config_error("comfort,t_min=0.5,t_max=0.2", "t_max", "greater than t_min");
  expect_config_error("comfort,t_max=2", "t_max", "(0, 1]");
  expect_config_error("comfort,motion=2", "motion", "0 or 1");
  expect_config_error("drivable,resolution=0.001", "resolution", "[0.05, 5]");
}

TEST(GuidanceConfig, FromSpecsAndBadModes) {
  auto c = GuidanceConfig::from_specs(
      {"collision:1.0", "speed:0.5,v_low=10,v_high=14", "comfort", "drivable"}, 2.0, "x0");
  EXPECT_EQ(c.energies.size(), 4u);
  EXPECT_DOUBLE_EQ(c.scale, 2.0);
  EXPECT_EQ(c.mode, GuidanceMode::kStraightThrough);
  EXPECT_NE(c.to_string().find("speed:0.5"), std::string::npos);
  EXPECT_TRUE(Guidance(c).needs_map());
  EXPECT_FALSE(Guidance(GuidanceConfig::from_specs({"speed"})).needs_map());
  EXPECT_THROW(GuidanceConfig::from_specs({"speed"}, 1.0, "sideways"), ConfigError);
  EXPECT_THROW(GuidanceConfig::from_specs({"speed"}, -1.0), ConfigError);
}

// ---------------------------------------------------------------------------------------------
// Mechanism on an analytic denoiser: straight plans whose speed is uncertain, x0 ~ N(mu, Sigma)
// with Sigma = tau^2 I + s_v^2 d d^T in normalized space (d: the change of the plan per m/s).
// Its ideal denoiser is x0_hat = mu + alpha Sigma (alpha^2 Sigma + sigma^2 I)^-1 (x_t - alpha mu).

struct Gaussian {
  torch::Tensor mu;    // [R, 1, 81, 4] normalized
  double tau = 0.002;  // 4 cm
  double s_v = 3.0;    // m/s
  diffusion::VpSde sde;
  torch::Tensor d() const {  // [81 * 4]
    auto k = torch::arange(0, 81, mu.options()) * 0.1 / 20.0;
    return torch::stack({k, torch::zeros_like(k), torch::zeros_like(k), torch::zeros_like(k)}, -1)
        .view(-1);
  }
  torch::Tensor denoise(const torch::Tensor& x, double t) const {
    const double a = sde.alpha(t), s = sde.sigma(t);
    const auto dd = d();
    const double big_a = a * a * tau * tau + s * s;
    const double beta = a * a * s_v * s_v / (big_a + a * a * s_v * s_v * dd.dot(dd).item<double>());
    auto r = (x - a * mu).reshape({x.size(0), -1});
    auto y = (r - beta * torch::outer(torch::mv(r, dd), dd)) / big_a;  // M^-1 r
    auto sy = tau * tau * y + s_v * s_v * torch::outer(torch::mv(y, dd), dd);
    return mu + a * sy.view(x.sizes());
  }
};

model::StateNormalizer state() { return model::Normalization::official().state; }

// mu: a straight plan at v m/s (rows may differ in v), current state first.
torch::Tensor plan_mean(const std::vector<double>& speeds) {
  std::vector<torch::Tensor> rows;
  auto k = torch::arange(0, 81, kDouble) * 0.1;
  for (double v : speeds) {
    rows.push_back(
        torch::stack({v * k, torch::zeros_like(k), torch::ones_like(k), torch::zeros_like(k)}, -1));
  }
  return state().apply(torch::stack(rows).unsqueeze(1));  // [R, 1, 81, 4]
}

model::GuidanceStep step_for(const Gaussian& g, const torch::Tensor& x, double t,
                             std::int64_t index, const model::StateNormalizer& st) {
  model::GuidanceStep s;
  s.x_t = x;
  s.t = t;
  s.index = index;
  s.alpha = g.sde.alpha(t);
  s.sigma = g.sde.sigma(t);
  s.batch = x.size(0);
  s.samples = 1;
  s.agent_rows = torch::zeros({1}, torch::kLong);
  s.state = &st;
  s.denoise = [&g, t](const torch::Tensor& xt) { return g.denoise(xt, t); };
  return s;
}

// Runs DPM-Solver++ on the Gaussian denoiser with an optional hook; returns x0 [R, 1, 81, 4].
torch::Tensor sample(const Gaussian& g, const torch::Tensor& noise, const model::GuidanceFn& hook) {
  diffusion::SamplerConfig cfg;
  const auto st = state();
  auto current = g.mu.select(2, 0);
  auto x_T = diffusion::initial_state(current, noise, cfg.temperature);
  auto denoiser = [&](const torch::Tensor& x, double t, std::int64_t i) {
    if (!hook) return g.denoise(x, t);
    return hook(step_for(g, x, t, i, st));
  };
  return diffusion::dpm_solver_sample(denoiser, x_T, cfg,
                                      diffusion::impose_current_states(current));
}

double speed_energy_of(const torch::Tensor& x0, std::int64_t row = -1) {
  auto metres = state().inverse(x0);
  auto v = SpeedEnergy::mean_speed(metres.select(1, 0).slice(1, 1), 0.1);
  auto e = torch::relu(10.0 - v).pow(2) + torch::relu(v - 14.0).pow(2);
  return row < 0 ? e.mean().item<double>() : e[row].item<double>();
}

TEST(GuidanceMechanism, TheX0UpdateInBothModesMatchesItsClosedForm) {
  Gaussian g;
  g.mu = plan_mean({6.0});
  const auto st = state();
  const double t = 0.3, scale = 0.7;
  auto x = g.sde.alpha(t) * g.mu +
           g.sde.sigma(t) * torch::randn(g.mu.sizes(), model::make_generator(1)).to(torch::kDouble);
  auto x0_hat = g.denoise(x, t);
  // dE/dx0 (normalized) directly.
  // Straight through, the speed energy's gradient is taken in acceleration space.
  auto dE = [&](const torch::Tensor& x0, bool acceleration_space) {
    auto leaf = x0.detach().clone().requires_grad_(true);
    auto metres = st.inverse(leaf);
    SpeedConfig mean{10.0, 14.0, 0.1};
    mean.profile = false;
    SpeedEnergy speed(mean);
    auto ego = metres.select(1, 0).slice(1, 1);
    auto e = speed({acceleration_space ? acceleration_space_gradient(ego) : ego, {}, nullptr, t});
    auto grad = torch::autograd::grad({e.sum()}, {leaf})[0];
    grad.select(2, 0).zero_();
    return grad;
  };
  const double a = g.sde.alpha(t), s = g.sde.sigma(t);
  auto g_x0 = dE(x0_hat, true);
  // Through the network: the denoiser's Jacobian J = alpha Sigma M^-1 is symmetric, so
  // dE/dx_t = J dE/dx0 = (x0_hat(x + g_x0) - x0_hat(x)).
  auto g_xt = g.denoise(x + dE(x0_hat, false), t) - g.denoise(x, t);
  g_xt.select(2, 0).zero_();
  for (auto mode : {GuidanceMode::kStraightThrough, GuidanceMode::kThroughNetwork}) {
    GuidanceConfig c = GuidanceConfig::from_specs({"speed:1,profile=0"}, scale, "network");
    c.energies[0].mode = mode;
    Guidance guidance(c);
    auto out = guidance.hook(GuidanceScene{})(step_for(g, x, t, 0, st));
    auto grad = mode == GuidanceMode::kStraightThrough ? g_x0 : g_xt;
    auto expected = x0_hat - scale * s * s / a * grad;
    EXPECT_TRUE(test::all_close(out, expected, 1e-10, 1e-8)) << to_string(mode);
    EXPECT_GT(test::max_abs_diff(out, x0_hat), 1e-6);
  }
}

TEST(GuidanceMechanism, OutsideTheWindowOrAtScaleZeroItIsPlainSampling) {
  Gaussian g;
  g.mu = plan_mean({6.0, 7.0});
  auto noise = torch::randn({2, 1, 80, 4}, model::make_generator(2)).to(torch::kDouble);
  const auto plain = sample(g, noise, {});
  // No evaluation falls in (0.95, 0.98] with 10 steps (t = 1, 0.899, ...).
  Guidance off(GuidanceConfig::from_specs({"speed,t_min=0.95,t_max=0.98"}));
  ASSERT_GT(speed_energy_of(plain), 1.0);
  auto trace = std::make_shared<GuidanceTrace>();
  EXPECT_TRUE(torch::equal(sample(g, noise, off.hook(GuidanceScene{}, trace)), plain));
  ASSERT_EQ(trace->evaluations.size(), 11u);
  for (const auto& ev : trace->evaluations) EXPECT_EQ(ev.active_terms, 0);
  Guidance zero(GuidanceConfig::from_specs({"speed"}, 0.0));
  EXPECT_TRUE(torch::equal(sample(g, noise, zero.hook(GuidanceScene{})), plain));
}

TEST(GuidanceMechanism, GuidedSamplingLowersTheFinalEnergyInBothModes) {
  Gaussian g;
  g.mu = plan_mean({6.0, 7.0, 18.0});
  auto noise = torch::randn({3, 1, 80, 4}, model::make_generator(3)).to(torch::kDouble);
  const auto plain = sample(g, noise, {});
  // Through the network the mean-speed gradient (which sits on the last point of a straight
  // plan) is spread over the whole plan by the denoiser's Jacobian. Straight through moves the
  // last point only, which the prior then mostly undoes; it also needs the late window (the
  // official one): early on the true Jacobian is far from the identity. The speed profile's
  // Gauss-Newton step puts every step on the band (no ego motion here: the band itself).
  for (const auto& [spec, ratio] :
       std::vector<std::pair<const char*, double>>{{"speed:1,mode=network,profile=0", 0.25},
                                                   {"speed:4,mode=x0,t_max=0.1,profile=0", 0.95},
                                                   {"speed", 1e-6}}) {
    Guidance guidance(GuidanceConfig::from_specs({spec}, 1.0, "network"));
    auto trace = std::make_shared<GuidanceTrace>();
    auto x0 = sample(g, noise, guidance.hook(GuidanceScene{}, trace));
    for (std::int64_t r = 0; r < 3; ++r) {
      const double before = speed_energy_of(plain, r), after = speed_energy_of(x0, r);
      ASSERT_GT(before, 4.0) << r;
      EXPECT_LT(after, ratio * before) << spec << " row " << r;
    }
    EXPECT_GT(trace->evaluations.back().active_terms, 0);
  }
}

TEST(GuidanceMechanism, RowsAreIndependent) {
  Gaussian g;
  g.mu = plan_mean({6.0, 7.0, 18.0, 3.0});
  auto noise = torch::randn({4, 1, 80, 4}, model::make_generator(4)).to(torch::kDouble);
  Guidance guidance(GuidanceConfig::from_specs({"speed:2,mode=network"}));
  auto all = sample(g, noise, guidance.hook(GuidanceScene{}));
  for (std::int64_t r = 0; r < 4; ++r) {
    Gaussian one = g;
    one.mu = g.mu.slice(0, r, r + 1);
    auto single = sample(one, noise.slice(0, r, r + 1), guidance.hook(GuidanceScene{}));
    EXPECT_TRUE(test::all_close(all.slice(0, r, r + 1), single, 1e-10, 1e-10)) << r;
  }
}

TEST(GuidanceMechanism, MaxShiftBoundsEachUpdate) {
  Gaussian g;
  g.mu = plan_mean({2.0});
  auto noise = torch::randn({1, 1, 80, 4}, model::make_generator(5)).to(torch::kDouble);
  GuidanceConfig c = GuidanceConfig::from_specs({"speed:100"});
  c.max_shift_m = 0.25;
  auto trace = std::make_shared<GuidanceTrace>();
  (void)sample(g, noise, Guidance(c).hook(GuidanceScene{}, trace));
  double largest = 0.0;
  for (const auto& ev : trace->evaluations) largest = std::max(largest, ev.max_shift_m);
  EXPECT_NEAR(largest, 0.25, 1e-9);
}

// ---------------------------------------------------------------------------------------------
// With the network (a random-weight tiny model): plumbing, B > 1 and K samples.

struct NetFixture : ::testing::Test {
  model::ModelConfig cfg = model::ModelConfig::named("tiny");
  model::DiffusionPlanner net{nullptr};
  model::Normalization norm = model::Normalization::official();
  void SetUp() override {
    net = model::DiffusionPlanner(cfg, 1);
    test::randomize_weights(*net, 2);
    net->eval();
  }
  model::ModelInputs raw(std::uint64_t seed) {
    auto gen = model::make_generator(seed);
    return model::synthetic_inputs(cfg, model::SyntheticScene::typical(), gen);
  }
};

TEST_F(NetFixture, GuidedPlansWithKSamplesAndTwoScenesMatchSeparatePlans) {
  auto raw1 = raw(3), raw2 = raw(4);
  auto both_raw = test::concat(raw1, raw2);
  auto in = norm.observation.apply(both_raw);
  Guidance guidance(
      GuidanceConfig::from_specs({"collision:1,r=3", "speed:1,v_low=3,v_high=4", "comfort"}, 1.0));
  model::PlanOptions opt;
  opt.samples = 2;
  opt.skip_missing_neighbors = false;
  auto trace = std::make_shared<GuidanceTrace>();
  opt.guidance = guidance.hook(scene_from_inputs(both_raw), trace);
  auto noise = torch::randn({4, 11, 80, 4}, model::make_generator(5));
  auto r = model::plan_with_noise(net, norm.state, in, opt, noise);
  EXPECT_TRUE(torch::isfinite(r.prediction).all().item<bool>());
  EXPECT_EQ(trace->evaluations.size(), 11u);
  // Scene 2, sample 1 alone.
  model::PlanOptions one;
  one.skip_missing_neighbors = false;
  one.guidance = guidance.hook(scene_from_inputs(raw2));
  auto s = model::plan_with_noise(net, norm.state, norm.observation.apply(raw2), one,
                                  noise.slice(0, 3, 4));
  EXPECT_TRUE(test::all_close(r.prediction[3], s.prediction[0], 5e-4, 1e-4));
  // And guidance changed the plan.
  model::PlanOptions plain = one;
  plain.guidance = nullptr;
  auto u = model::plan_with_noise(net, norm.state, norm.observation.apply(raw2), plain,
                                  noise.slice(0, 3, 4));
  EXPECT_GT(test::max_abs_diff(u.prediction, s.prediction), 1e-4);
}

TEST_F(NetFixture, TheSceneCarriesTheEgoMotionForComfortAndItChangesTheGuidedPlan) {
  auto r0 = raw(8);
  r0.ego_current_state.slice(1, 4, 8).copy_(torch::tensor({{6.0, 0.0, -1.0, 0.0}}));
  const auto scene = scene_from_inputs(r0);
  ASSERT_TRUE(scene.ego_motion.defined());
  EXPECT_TRUE(torch::equal(scene.ego_motion, r0.ego_current_state.slice(1, 4, 8)));
  // With motion (the default) the comfort step starts the plan from the ego's motion: another plan
  // than from the pose alone, from the same noise.
  auto in = norm.observation.apply(r0);
  auto noise = torch::randn({1, 11, 80, 4}, model::make_generator(9));
  auto plan_with = [&](const char* spec) {
    Guidance g(GuidanceConfig::from_specs({spec}));
    model::PlanOptions opt;
    opt.guidance = g.hook(scene);
    return model::plan_with_noise(net, norm.state, in, opt, noise).prediction;
  };
  EXPECT_GT(test::max_abs_diff(plan_with("comfort"), plan_with("comfort,motion=0")), 1e-3);
}

TEST_F(NetFixture, SkippedNeighboursAndTheOfficialVariantRun) {
  auto r0 = raw(6);
  auto in = norm.observation.apply(r0);
  for (const char* spec : {"collision-official", "collision:1,mode=x0", "collision:1"}) {
    Guidance guidance(GuidanceConfig::from_specs({spec}));
    model::PlanOptions opt;  // skip_missing_neighbors = true
    auto trace = std::make_shared<GuidanceTrace>();
    opt.guidance = guidance.hook(scene_from_inputs(r0), trace);
    auto gen = model::make_generator(7);
    auto r = model::plan(net, norm.state, in, opt, gen);
    EXPECT_TRUE(torch::isfinite(r.prediction).all().item<bool>()) << spec;
    int active = 0;
    for (const auto& ev : trace->evaluations) active += ev.active_terms;
    // collision-official fires at t = 0.0536 and 0.0181 only; the others for t <= 0.5.
    EXPECT_EQ(active, std::string(spec) == "collision-official" ? 2 : 7) << spec;
    auto energies = guidance.evaluate(r.prediction, scene_from_inputs(r0));
    ASSERT_EQ(energies.size(), 1u);
    EXPECT_TRUE(torch::isfinite(energies[0].energy).all().item<bool>());
  }
}

}  // namespace
}  // namespace dplan::guidance

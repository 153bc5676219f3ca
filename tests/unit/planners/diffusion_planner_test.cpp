// The Diffusion Planner as a closed-loop planner: nuPlan's pose-to-state conversion, the braking
// fallback, a random-weight tiny model driving a whole simulation, bad input and bad
// checkpoints, and determinism with a seed.
#include "dplan/planners/diffusion_planner.hpp"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <fstream>

#include "dplan/core/error.hpp"
#include "dplan/features/feature_builder.hpp"
#include "dplan/features/feature_input.hpp"
#include "dplan/model/checkpoint.hpp"
#include "dplan/planners/diffusion_refine_planner.hpp"
#include "dplan/planners/registry.hpp"
#include "dplan/sim/simulator.hpp"
#include "unit/features/test_scenes.hpp"

namespace dplan::planners {
namespace {

namespace fs = std::filesystem;

// A tiny random-weight checkpoint whose zero-initialised layers are filled too, so that plans
// depend on the noise and the inputs.
fs::path make_checkpoint(const fs::path& dir, bool ego_state_input = false) {
  model::ModelConfig mc = model::ModelConfig::named("tiny");
  mc.ego_state_input = ego_state_input;
  model::DiffusionPlanner net(mc, 3);
  {
    torch::NoGradGuard no_grad;
    auto gen = model::make_generator(4);
    for (auto& p : net->parameters()) {
      if (p.abs().sum().item<double>() == 0.0) p.normal_(0.0, 0.05, gen);
    }
  }
  const fs::path path = dir / (ego_state_input ? "tiny-ego.dpt" : "tiny.dpt");
  model::save_checkpoint(model::Checkpoint::from_model(net, model::Normalization::official()),
                         path);
  return path;
}

bool finite(const sim::Trajectory& t) {
  for (const auto& s : t.states()) {
    if (!std::isfinite(s.rear_axle.x) || !std::isfinite(s.rear_axle.y) ||
        !std::isfinite(s.rear_axle.heading) || !std::isfinite(s.v_lon) || !std::isfinite(s.a_lon)) {
      return false;
    }
  }
  return true;
}

TEST(TrajectoryFromPoses, ConstantSpeedAlongARotatedLineGivesBodyFrameSpeed) {
  const double h = 0.7, v = 12.0;
  std::vector<sim::EgoDynamicState> history;
  for (int k = -20; k <= 0; ++k) {
    sim::EgoDynamicState s;
    s.time_us = 1'000'000 + k * 100'000;
    s.rear_axle = {5.0 + std::cos(h) * v * 0.1 * k, -3.0 + std::sin(h) * v * 0.1 * k, h};
    s.v_lon = v;
    history.push_back(s);
  }
  std::vector<geometry::Pose2> poses;
  for (int i = 1; i <= 80; ++i) {
    poses.push_back({5.0 + std::cos(h) * v * 0.1 * i, -3.0 + std::sin(h) * v * 0.1 * i, h});
  }
  const sim::Trajectory t = trajectory_from_poses(poses, history, 0.1);
  ASSERT_EQ(t.size(), 81u);
  EXPECT_EQ(t.states().front().time_us, 1'000'000);
  EXPECT_EQ(t.states().back().time_us, 9'000'000);
  for (std::size_t i = 1; i < t.size(); ++i) {
    EXPECT_NEAR(t.states()[i].v_lon, v, 1e-6) << i;
    EXPECT_NEAR(t.states()[i].v_lat, 0.0, 1e-6) << i;
    EXPECT_NEAR(t.states()[i].a_lon, 0.0, 1e-6) << i;
  }
}

class DiffusionPlannerTest : public ::testing::Test {
 protected:
  void SetUp() override { checkpoint_ = make_checkpoint(dir_.path()); }
  DiffusionPlannerConfig config() const {
    DiffusionPlannerConfig c;
    c.checkpoint = checkpoint_.string();
    c.seed = 11;
    return c;
  }
  test::TempDir dir_;
  fs::path checkpoint_;
};

TEST_F(DiffusionPlannerTest, DrivesAWholeSimulationWithFinitePlans) {
  const scenario::Scenario sc = test::long_scenario("dp-sim", 120);
  DiffusionPlanner planner(config());
  sim::SimulationConfig cfg;
  cfg.record_plans = true;
  const sim::SimulationHistory h = sim::simulate(sc, planner, cfg);
  ASSERT_GT(h.num_iterations(), 50u);
  for (std::size_t i = 0; i < h.plan_status.size(); ++i) {
    EXPECT_EQ(h.plan_status[i], sim::PlanStatus::kOk) << i << ": " << h.plan_messages[i];
  }
  for (const auto& p : h.plans) {
    EXPECT_TRUE(finite(p.trajectory));
    EXPECT_GE(p.trajectory.end_time_us() - p.trajectory.start_time_us(), 8'000'000);
    EXPECT_FALSE(p.predictions.empty());  // the lead vehicle is predicted
  }
}

// A checkpoint trained with --ego-state-input is handed the ego's velocity by the planner (the
// official model's plan does not depend on it), and a feature config that would replace it with
// the official constant is refused.
TEST_F(DiffusionPlannerTest, AnEgoStateModelSeesTheEgoVelocity) {
  const scenario::Scenario sc = test::long_scenario("dp-ego", 120);
  const features::FeatureConfig fc;
  const auto sample = features::build_features(features::from_scenario(sc, 30, false, fc), fc);
  auto faster = sample;
  faster.ego_current_state[4] += 5.0F;
  auto plan_difference = [&](const fs::path& ckpt) {
    DiffusionPlannerConfig c = config();
    c.checkpoint = ckpt.string();
    DiffusionPlanner planner(c);
    const DiffusionPlan a = planner.plan_sample(sample, 0);
    planner.reseed(c.seed);
    const DiffusionPlan b = planner.plan_sample(faster, 0);
    EXPECT_EQ(a.status, sim::PlanStatus::kOk) << a.message;
    double d = 0.0;
    for (std::size_t i = 0; i < a.ego.size(); ++i)
      d = std::max(d, std::hypot(a.ego[i].x - b.ego[i].x, a.ego[i].y - b.ego[i].y));
    return d;
  };
  EXPECT_EQ(plan_difference(checkpoint_), 0.0);
  const fs::path ego = make_checkpoint(dir_.path(), /*ego_state_input=*/true);
  EXPECT_GT(plan_difference(ego), 1e-3);

  DiffusionPlannerConfig c = config();
  c.checkpoint = ego.string();
  c.features.inference_ego_state = true;
  EXPECT_THROW(DiffusionPlanner{c}, ConfigError);
}

TEST_F(DiffusionPlannerTest, TheRegistryMakesIt) {
  PlannerOptions o;
  o.checkpoint = checkpoint_.string();
  const auto p = make_planner("diffusion", o);
  EXPECT_EQ(p->name(), "diffusion");
}

TEST_F(DiffusionPlannerTest, SameSeedSamePlanAndKSamples) {
  const scenario::Scenario sc = test::long_scenario("dp-seed", 120);
  const features::FeatureConfig fc;
  const auto sample = features::build_features(features::from_scenario(sc, 30, false, fc), fc);
  DiffusionPlannerConfig c = config();
  c.samples = 3;
  DiffusionPlanner a(c), b(c);
  const DiffusionPlan pa = a.plan_sample(sample, 3'000'000);
  const DiffusionPlan pb = b.plan_sample(sample, 3'000'000);
  ASSERT_EQ(pa.status, sim::PlanStatus::kOk) << pa.message;
  ASSERT_EQ(pa.samples.size(), 3u);
  ASSERT_EQ(pa.ego.size(), 80u);
  for (std::size_t i = 0; i < pa.ego.size(); ++i) {
    EXPECT_EQ(pa.ego[i].x, pb.ego[i].x);
    EXPECT_EQ(pa.ego[i].y, pb.ego[i].y);
  }
  double spread = 0.0;
  for (std::size_t i = 0; i < 80; ++i) spread += std::abs(pa.samples[1][i].x - pa.samples[2][i].x);
  EXPECT_GT(spread, 1e-3) << "samples differ in their noise";
}

// Determinism (docs/simulation.md): the same seed, inputs and thread count give the same closed
// loop, bit for bit, at one thread and at two; another seed gives another one.
TEST_F(DiffusionPlannerTest, SameSeedAndThreadsGiveTheSameClosedLoop) {
  const scenario::Scenario sc = test::long_scenario("dp-determinism", 80);
  sim::SimulationConfig cfg;
  cfg.record_plans = true;
  cfg.max_duration_s = 3.0;
  auto run = [&](int threads, std::uint64_t seed) {
    DiffusionPlannerConfig c = config();
    c.threads = threads;
    c.seed = seed;
    c.samples = 2;
    DiffusionPlanner planner(c);
    return sim::simulate(sc, planner, cfg);
  };
  auto same = [](const sim::SimulationHistory& a, const sim::SimulationHistory& b) {
    if (a.ego.size() != b.ego.size() || a.plans.size() != b.plans.size()) return false;
    for (std::size_t i = 0; i < a.ego.size(); ++i) {
      if (a.ego[i].rear_axle.x != b.ego[i].rear_axle.x ||
          a.ego[i].rear_axle.y != b.ego[i].rear_axle.y ||
          a.ego[i].rear_axle.heading != b.ego[i].rear_axle.heading ||
          a.ego[i].v_lon != b.ego[i].v_lon)
        return false;
    }
    for (std::size_t i = 0; i < a.plans.size(); ++i) {
      const auto& pa = a.plans[i].trajectory.states();
      const auto& pb = b.plans[i].trajectory.states();
      if (pa.size() != pb.size()) return false;
      for (std::size_t k = 0; k < pa.size(); ++k) {
        if (pa[k].rear_axle.x != pb[k].rear_axle.x || pa[k].rear_axle.y != pb[k].rear_axle.y)
          return false;
      }
    }
    return true;
  };
  const int threads_before = at::get_num_threads();
  EXPECT_TRUE(same(run(1, 11), run(1, 11))) << "one thread";
  EXPECT_TRUE(same(run(2, 11), run(2, 11))) << "two threads";
  EXPECT_FALSE(same(run(1, 11), run(1, 12))) << "the seed must matter";
  EXPECT_EQ(at::get_num_threads(), threads_before)
      << "a planner's threads must leave the caller's thread count as it found it";
  at::set_num_threads(threads_before);
}

TEST_F(DiffusionPlannerTest, NonFiniteInputGivesAFallbackWithTheReason) {
  const scenario::Scenario sc = test::long_scenario("dp-nan", 120);
  const features::FeatureConfig fc;
  auto sample = features::build_features(features::from_scenario(sc, 30, false, fc), fc);
  sample.lanes[5] = std::nanf("");
  DiffusionPlanner planner(config());
  const DiffusionPlan p = planner.plan_sample(sample, 0);
  EXPECT_EQ(p.status, sim::PlanStatus::kFallback);
  EXPECT_NE(p.message.find("lanes"), std::string::npos) << p.message;

  // In the loop: a NaN in the logged ego state does not crash the simulation or leak a NaN.
  scenario::Scenario bad = sc;
  for (auto& t : bad.tracks) t.states[25].x = std::nan("");
  sim::SimulationConfig cfg;
  cfg.record_plans = true;
  const sim::SimulationHistory h = sim::simulate(bad, planner, cfg);
  for (const auto& plan : h.plans) EXPECT_TRUE(finite(plan.trajectory));
}

TEST_F(DiffusionPlannerTest, BadCheckpointsAreClearErrors) {
  DiffusionPlannerConfig c = config();
  c.checkpoint = (dir_ / "missing.dpt").string();
  EXPECT_THROW(DiffusionPlanner{c}, DataError);
  {
    std::ofstream out(dir_ / "junk.dpt");
    out << "not a zip";
  }
  c.checkpoint = (dir_ / "junk.dpt").string();
  EXPECT_THROW(DiffusionPlanner{c}, DataError);
  c = config();
  c.samples = 0;
  EXPECT_THROW(DiffusionPlanner{c}, ConfigError);
}

#ifdef DPLAN_HAVE_GUIDANCE
// Guidance wired into the planner: the speed energy of the driven plan falls against the
// unguided plan from the same noise; drivable-area guidance needs the map; bad specs are clear
// errors that leave the old guidance in place.
TEST_F(DiffusionPlannerTest, GuidanceLowersItsEnergyAndNeedsTheMapForTheDrivableArea) {
  const scenario::Scenario sc = test::long_scenario("dp-guide", 120);
  const features::FeatureConfig fc;
  const auto sample = features::build_features(features::from_scenario(sc, 30, false, fc), fc);
  DiffusionPlannerConfig c = config();
  // Far above what it plans; the speed profile's default weight takes its whole Gauss-Newton
  // step at every evaluation.
  c.guide = {"speed,v_low=30,v_high=32,t_max=1"};
  DiffusionPlanner guided(c);
  const DiffusionPlan g = guided.plan_sample(sample, 3'000'000, &sc.map);
  ASSERT_EQ(g.status, sim::PlanStatus::kOk) << g.message;
  ASSERT_EQ(g.energies.size(), 1u);
  // The same spec with weight 0 measures the unguided plan from the same seed.
  c.guide = {"speed:0,v_low=30,v_high=32,mode=x0,t_max=1"};
  DiffusionPlanner unguided(c);
  const DiffusionPlan u = unguided.plan_sample(sample, 3'000'000, &sc.map);
  ASSERT_EQ(u.energies.size(), 1u);
  EXPECT_GT(u.energies[0].second, 0.0);
  EXPECT_LT(g.energies[0].second, 0.9 * u.energies[0].second);

  guided.set_guidance({"drivable"});
  const DiffusionPlan no_map = guided.plan_sample(sample, 3'000'000);
  EXPECT_EQ(no_map.status, sim::PlanStatus::kFallback);
  EXPECT_NE(no_map.message.find("map"), std::string::npos) << no_map.message;
  const DiffusionPlan with_map = guided.plan_sample(sample, 3'000'000, &sc.map);
  EXPECT_EQ(with_map.status, sim::PlanStatus::kOk) << with_map.message;

  EXPECT_THROW(guided.set_guidance({"speed,v_lo=3"}), ConfigError);
  EXPECT_EQ(guided.config().guide, std::vector<std::string>{"drivable"});
  c.guide = {"nonsense"};
  EXPECT_THROW(DiffusionPlanner{c}, ConfigError);
}

// A model with per-step output normalisation plans (its first points at the agents' current
// states) but refuses guidance (measured: guided, it scores CLS 0 on val; docs/guidance.md).
TEST_F(DiffusionPlannerTest, APerStepModelPlansFromTheCurrentStatesAndRefusesGuidance) {
  model::Checkpoint ck = model::load_checkpoint(checkpoint_);
  ck.normalization.state.per_step = true;
  const fs::path per_step = dir_.path() / "per-step.dpt";
  model::save_checkpoint(ck, per_step);
  DiffusionPlannerConfig c = config();
  c.checkpoint = per_step.string();
  const scenario::Scenario sc = test::long_scenario("dp-per-step", 120);
  const features::FeatureConfig fc;
  const auto sample = features::build_features(features::from_scenario(sc, 30, false, fc), fc);
  DiffusionPlanner planner(c);
  const DiffusionPlan p = planner.plan_sample(sample, 3'000'000, &sc.map);
  ASSERT_EQ(p.status, sim::PlanStatus::kOk) << p.message;
  // The same weights and noise give the same normalized sample; only its reading differs. As
  // a displacement on the 0.1-s point's 1.25-m scale the first point lands nearer the ego than
  // as an official (x - 10) / 20 position.
  DiffusionPlanner official(config());
  const DiffusionPlan o = official.plan_sample(sample, 3'000'000, &sc.map);
  ASSERT_EQ(o.status, sim::PlanStatus::kOk) << o.message;
  auto from_ego = [&](const DiffusionPlan& d) {
    return std::hypot(d.ego.front().x - sample.ego_pose.x, d.ego.front().y - sample.ego_pose.y);
  };
  EXPECT_LT(from_ego(p), from_ego(o));
  c.guide = {"collision"};
  EXPECT_THROW(DiffusionPlanner{c}, ConfigError);
  EXPECT_THROW(planner.set_guidance({"comfort"}), ConfigError);
}

// Guidance's Gauss-Newton metric: one scale for the official normalisation, the per-step
// scale s_k = max(k / 80, 1 / 16) of each point otherwise.
TEST(StateNormalizer, EgoPositionScalePerPoint) {
  model::StateNormalizer n = model::Normalization::official().state;
  const auto o = torch::TensorOptions().dtype(torch::kFloat32);
  const auto official = n.ego_position_scale(80, o);
  ASSERT_EQ(official.sizes(), (torch::IntArrayRef{80, 2}));
  EXPECT_FLOAT_EQ(official[0][0].item<float>(), static_cast<float>(n.ego.std[0]));
  EXPECT_FLOAT_EQ(official[79][1].item<float>(), static_cast<float>(n.ego.std[1]));
  n.per_step = true;
  const auto per_step = n.ego_position_scale(80, o);
  EXPECT_FLOAT_EQ(per_step[0][0].item<float>(), static_cast<float>(n.ego.std[0]) / 16.0f);
  EXPECT_FLOAT_EQ(per_step[39][1].item<float>(), static_cast<float>(n.ego.std[1]) * 0.5f);
  EXPECT_FLOAT_EQ(per_step[79][0].item<float>(), static_cast<float>(n.ego.std[0]));
  // The whole sequence, neighbours too: index 0 (the current state) keeps the official scale.
  const auto all = n.position_scale(11, 81, o);
  ASSERT_EQ(all.sizes(), (torch::IntArrayRef{11, 81, 2}));
  EXPECT_FLOAT_EQ(all[3][0][0].item<float>(), static_cast<float>(n.neighbor.std[0]));
  EXPECT_FLOAT_EQ(all[3][80][0].item<float>(), static_cast<float>(n.neighbor.std[0]));
  EXPECT_FLOAT_EQ(all[3][1][1].item<float>(), static_cast<float>(n.neighbor.std[1]) / 16.0f);
}
#endif

TEST(ShiftLaterally, BlendsTheOffsetInAlongTheLeftNormal) {
  std::vector<geometry::Pose2> poses;
  for (int i = 0; i < 80; ++i) poses.push_back({0.0, 0.1 * (i + 1), M_PI / 2});  // along +y
  const auto shifted = shift_laterally(poses, 1.0, 2.0);
  // Heading +y: the left normal is -x. Half way through the blend the smoothstep is 1/2.
  EXPECT_NEAR(shifted[9].x, -0.5, 1e-12);
  EXPECT_NEAR(shifted[19].x, -1.0, 1e-12);
  EXPECT_NEAR(shifted[79].x, -1.0, 1e-12);
  EXPECT_NEAR(shifted[0].x, -(0.05 * 0.05 * (3 - 0.1)), 1e-12);
  for (std::size_t i = 0; i < poses.size(); ++i) EXPECT_EQ(shifted[i].y, poses[i].y);
  EXPECT_EQ(shift_laterally(poses, 0.0, 2.0)[40].x, 0.0);
}

// diffusion-refine: every candidate (K samples x 3 offsets) is scored by PDM's scorer and the
// best is driven; a whole simulation stays finite and ok.
TEST_F(DiffusionPlannerTest, RefineScoresEveryCandidateAndDrivesTheBest) {
  const scenario::Scenario sc = test::long_scenario("dp-refine", 100);
  DiffusionRefineConfig rc;
  rc.diffusion = config();
  rc.diffusion.samples = 4;
  DiffusionRefinePlanner planner(rc);
  EXPECT_EQ(planner.name(), "diffusion-refine");
  sim::SimulationConfig cfg;
  cfg.record_plans = true;
  const sim::SimulationHistory h = sim::simulate(sc, planner, cfg);
  ASSERT_GT(h.num_iterations(), 30u);
  for (std::size_t i = 0; i < h.plan_status.size(); ++i) {
    EXPECT_EQ(h.plan_status[i], sim::PlanStatus::kOk) << i << ": " << h.plan_messages[i];
  }
  for (const auto& p : h.plans) EXPECT_TRUE(finite(p.trajectory));
  ASSERT_EQ(planner.last_scores().size(), 12u);
  const auto& s = planner.last_scores();
  EXPECT_EQ(planner.last_choice(),
            static_cast<std::size_t>(std::max_element(s.begin(), s.end()) - s.begin()));
  for (double v : s) EXPECT_TRUE(v >= 0.0 && v <= 1.0) << v;

  PlannerOptions o;
  o.checkpoint = checkpoint_.string();
  EXPECT_EQ(make_planner("diffusion-refine", o)->name(), "diffusion-refine");
  rc.lateral_offsets_m = {};
  EXPECT_THROW(DiffusionRefinePlanner{rc}, ConfigError);
}

}  // namespace
}  // namespace dplan::planners

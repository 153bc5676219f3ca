// PDM-Closed as a teacher and the aggregation rounds on the tiny SUMO world: teacher labels
// along the lane, the log as the neighbours' non-reactive future, beta-mixing, one round with
// its samples, weights and mix that resumes after a kill at the same point, and a model choice
// that never reads bench14.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "dplan/aggregate/rounds.hpp"
#include "dplan/aggregate/teacher.hpp"
#include "dplan/core/error.hpp"
#include "dplan/model/checkpoint.hpp"
#include "dplan/planners/registry.hpp"
#include "dplan/scenario/store.hpp"
#include "dplan/world/world_builder.hpp"
#include "support/test_support.hpp"

namespace dplan::aggregate {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

class AggregateTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() /
                        ("dplan_aggregate_test_" + std::to_string(::getpid())));
    fs::remove_all(*dir_);
    fs::create_directories(*dir_);
    world::BuildOptions opt;
    opt.jobs = 2;
    opt.quiet = true;
    auto store =
        scenario::ScenarioStore::open(store_path(), scenario::ScenarioStore::Mode::kReadWrite);
    (void)world::build_world(world::world_preset("tiny"), opt, store);
    // A tiny random-weight model (zero-initialised layers filled, so that it plans something).
    model::DiffusionPlanner net(model::ModelConfig::named("tiny"), 3);
    {
      torch::NoGradGuard no_grad;
      auto gen = model::make_generator(4);
      for (auto& p : net->parameters())
        if (p.abs().sum().item<double>() == 0.0) p.normal_(0.0, 0.05, gen);
    }
    model::save_checkpoint(model::Checkpoint::from_model(net, model::Normalization::official()),
                           model_path());
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
  }
  static std::string store_path() { return (*dir_ / "tiny.db").string(); }
  static std::string model_path() { return (*dir_ / "tiny.dpt").string(); }
  static scenario::Scenario train_scenario(std::size_t k = 0) {
    const auto store = scenario::ScenarioStore::open(store_path());
    scenario::StoreFilter f;
    f.split = "train";
    return store.load(store.list(f).at(k).id);
  }
  static json read(const fs::path& p) {
    std::ifstream in(p);
    return json::parse(in);
  }
  static AggregateConfig small_round() {
    AggregateConfig c;
    c.store = store_path();
    c.init_model = model_path();
    c.train_config = "tiny";
    c.rounds = 1;
    c.betas = {0.5};
    c.scenarios_per_round = 2;
    c.perturbed_share = 0.5;
    c.max_duration_s = 4.0;
    c.steps_per_round = 3;
    c.val_per_type = 1;
    c.jobs = 2;
    return c;
  }
  static fs::path* dir_;
};
fs::path* AggregateTest::dir_ = nullptr;

TEST_F(AggregateTest, TeacherLabelsAre80FinitePosesAlongTheLane) {
  const scenario::Scenario sc = train_scenario();
  MixingPlanner teacher_only(nullptr, planners::make_planner("pdm-closed", {}), 1.0, 0);
  RolloutSpec spec;
  spec.sim.max_duration_s = 5.0;
  const RolloutResult r = rollout(sc, teacher_only, spec);
  ASSERT_GE(r.samples.size(), 5u);
  EXPECT_EQ(r.learner_steps, 0u);
  for (const LabelledSample& s : r.samples) {
    ASSERT_EQ(s.sample.ego_agent_future.size(), 80u * 3u);
    EXPECT_TRUE(s.teacher_drove);
    const geometry::Pose2& o = s.sample.ego_pose;
    for (std::size_t t = 0; t < 80; ++t) {
      const float* p = &s.sample.ego_agent_future[t * 3];
      ASSERT_TRUE(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]));
      const float px = t == 0 ? 0.0F : p[-3];
      const float py = t == 0 ? 0.0F : p[-2];
      EXPECT_GE((p[0] - px) * std::cos(p[2]) + (p[1] - py) * std::sin(p[2]), -1e-3)
          << "the teacher's plan goes backwards at " << t;
      // On the road: each pose of the label lies in the drivable area (lanes and connectors).
      const geometry::Vec2 w{o.x + std::cos(o.heading) * p[0] - std::sin(o.heading) * p[1],
                             o.y + std::sin(o.heading) * p[0] + std::cos(o.heading) * p[1]};
      EXPECT_TRUE(sc.map.layer_contains(scenario::Layer::kDrivableArea, w))
          << "label pose " << t << " of iteration " << s.iteration << " is off the road";
    }
  }
}

TEST_F(AggregateTest, NonReactiveNeighbourTargetsAreTheLog) {
  const scenario::Scenario sc = train_scenario();
  MixingPlanner teacher_only(nullptr, planners::make_planner("pdm-closed", {}), 1.0, 0);
  RolloutSpec spec;
  spec.sim.max_duration_s = 3.0;
  const RolloutResult r = rollout(sc, teacher_only, spec);
  ASSERT_FALSE(r.samples.empty());
  const LabelledSample& s = r.samples.front();
  const std::size_t step = static_cast<std::size_t>(sc.current_step) + s.iteration;
  std::size_t checked = 0;
  for (std::size_t row = 0; row < s.sample.neighbor_ids.size(); ++row) {
    if (s.sample.neighbor_ids[row] < 0) continue;
    const float* p = &s.sample.neighbor_agents_future[(row * 80 + 0) * 3];
    if (p[0] == 0.0F && p[1] == 0.0F) continue;
    for (const auto& track : sc.tracks) {
      if (track.id != s.sample.neighbor_ids[row] || !track.states[step + 1].valid) continue;
      const geometry::Pose2& o = s.sample.ego_pose;
      const double wx = o.x + std::cos(o.heading) * p[0] - std::sin(o.heading) * p[1];
      const double wy = o.y + std::sin(o.heading) * p[0] + std::cos(o.heading) * p[1];
      EXPECT_NEAR(wx, track.states[step + 1].x, 1e-3);
      EXPECT_NEAR(wy, track.states[step + 1].y, 1e-3);
      ++checked;
    }
  }
  EXPECT_GT(checked, 0u) << "no neighbour to compare with";
}

TEST_F(AggregateTest, BetaMixesWhoDrives) {
  const scenario::Scenario sc = train_scenario();
  auto learner = [] {
    planners::PlannerOptions po;
    po.checkpoint = model_path();
    return planners::make_planner("diffusion", po);
  };
  RolloutSpec spec;
  spec.sim.max_duration_s = 6.0;
  MixingPlanner learner_only(learner(), planners::make_planner("pdm-closed", {}), 0.0, 1);
  const RolloutResult a = rollout(sc, learner_only, spec);
  EXPECT_EQ(a.teacher_steps, 0u);
  EXPECT_GT(a.learner_steps, 50u);
  for (const auto& s : a.samples) EXPECT_FALSE(s.teacher_drove);
  MixingPlanner mixed(learner(), planners::make_planner("pdm-closed", {}), 0.5, 1, 10);
  const RolloutResult b = rollout(sc, mixed, spec);
  EXPECT_GT(b.teacher_steps, 0u);
  EXPECT_GT(b.learner_steps, 0u);
  // Every planner call is one or the other.
  EXPECT_EQ(static_cast<double>(b.teacher_steps + b.learner_steps),
            b.score.stats.at("num_samples"));
  EXPECT_THROW(MixingPlanner(nullptr, planners::make_planner("pdm-closed", {}), 0.5, 1),
               ConfigError);
  EXPECT_THROW(MixingPlanner(learner(), planners::make_planner("pdm-closed", {}), 1.5, 1),
               ConfigError);
}

TEST_F(AggregateTest, ARoundWritesLabelledWeightedSamplesAndResumesAfterAKillAtTheSamePoint) {
  const AggregateConfig cfg = small_round();
  const fs::path a = *dir_ / "round-a";
  RoundHooks quiet;
  quiet.quiet = true;
  (void)run_rounds(cfg, a, false, quiet);

  const json mix = read(a / "round_1" / "mix.json");
  const std::size_t n = mix["rounds"][0]["samples"].get<std::size_t>();
  EXPECT_GT(n, 0u);
  EXPECT_EQ(mix["total_samples"].get<std::size_t>(), n);  // no logged samples given
  EXPECT_GE(mix["total_weighted"].get<std::size_t>(), n);
  const json index = read(a / "round_1" / "index.json");
  EXPECT_EQ(index.size(), mix["total_weighted"].get<std::size_t>());
  const json round = read(a / "round_1" / "round.json");
  EXPECT_EQ(round["rollouts"].get<std::size_t>() + round["rollouts_skipped"].get<std::size_t>(),
            4u);
  const double share = round["teacher_share_driven"].get<double>();
  EXPECT_GT(share, 0.0);
  EXPECT_LT(share, 1.0);
  EXPECT_TRUE(round["val"].contains("non-reactive") && round["val"].contains("reactive"));
  EXPECT_TRUE(fs::exists(a / "round_1" / "model.dpt"));
  EXPECT_TRUE(fs::exists(a / "best.dpt"));
  for (const auto& f : index) {
    const fs::path p = a / "round_1" / f.get<std::string>();
    ASSERT_TRUE(fs::exists(p)) << p;
  }
  // Every rollout records its weights and who drove each state.
  for (const auto& e : fs::directory_iterator(a / "round_1" / "rollouts")) {
    const json r = read(e.path());
    for (const auto& s : r["samples"]) {
      EXPECT_GE(s["weight"].get<int>(), 1);
      EXPECT_TRUE(s.contains("teacher_drove"));
    }
  }
  // Without --resume the same directory is refused.
  EXPECT_THROW(run_rounds(cfg, a, false, quiet), ConfigError);

  // Killed after the first rollout, then resumed: the same samples and the same model.
  const fs::path b = *dir_ / "round-b";
  RoundHooks kill = quiet;
  kill.on_rollout = [](int, std::size_t done) { return done < 1; };
  EXPECT_THROW(run_rounds(cfg, b, false, kill), Error);
  EXPECT_FALSE(fs::exists(b / "round_1" / "model.dpt"));
  (void)run_rounds(cfg, b, true, quiet);
  EXPECT_EQ(read(b / "round_1" / "index.json"), index);
  for (const auto& f : index) {
    EXPECT_EQ(test::read_file(b / "round_1" / f.get<std::string>()),
              test::read_file(a / "round_1" / f.get<std::string>()))
        << f;
  }
  const model::Checkpoint ma = model::load_checkpoint(a / "round_1" / "model.dpt");
  const model::Checkpoint mb = model::load_checkpoint(b / "round_1" / "model.dpt");
  for (const auto& [k, v] : ma.inference_weights()) {
    EXPECT_TRUE(torch::equal(v, mb.inference_weights().at(k))) << k;
  }
  EXPECT_EQ(read(b / "round_1" / "round.json")["val"], round["val"]);
}

TEST_F(AggregateTest, TheChoiceOfModelNeverReadsBench14) {
  AggregateConfig cfg = small_round();
  cfg.val_split = "bench14";
  EXPECT_THROW(cfg.validate(), ConfigError);
  EXPECT_THROW(run_rounds(cfg, *dir_ / "never", false, {}), ConfigError);
  EXPECT_FALSE(fs::exists(*dir_ / "never" / "round_0"));
  EXPECT_THROW(val_selection(store_path(), "bench14", 2), ConfigError);
  EXPECT_THROW(val_selection(store_path(), "test", 2), ConfigError);
  // The mini-benchmark holds val scenarios only, at most per_type of each type.
  const auto val = val_selection(store_path(), "val", 1);
  ASSERT_FALSE(val.empty());
  std::map<std::string, int> per_type;
  for (const auto& e : val) {
    EXPECT_EQ(e.split, "val") << e.id;
    for (const auto& t : e.tags) ++per_type[t];
  }
  for (const auto& [t, k] : per_type) EXPECT_GE(k, 1) << t;
}

}  // namespace
}  // namespace dplan::aggregate

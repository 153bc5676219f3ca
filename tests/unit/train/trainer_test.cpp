// The training loop end to end on a small store: the loss falls, a stopped run resumed gives
// bit-identical weights, a changed config is refused, and two data-parallel ranks (two dplan
// processes on loopback) give the same weights as one process on the same global batch.
#include "dplan/train/trainer.hpp"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "dplan/core/error.hpp"
#include "dplan/model/checkpoint.hpp"
#include "dplan/model/diffusion_planner.hpp"
#include "dplan/scenario/store.hpp"
#include "support/test_support.hpp"
#include "unit/features/test_scenes.hpp"

namespace dplan::train {
namespace {

namespace fs = std::filesystem;

void make_store(const fs::path& path) {
  auto store = scenario::ScenarioStore::open(path, scenario::ScenarioStore::Mode::kReadWrite);
  auto tx = store.begin();
  for (const char* id : {"tr-a", "tr-b"}) {
    scenario::Scenario sc = test::long_scenario(id, 160);
    sc.split = "train";
    tx.put(sc);
  }
  scenario::Scenario v = test::long_scenario("va-a", 120);
  v.split = "val";
  tx.put(v);
  tx.commit();
}

TrainConfig small_config(const fs::path& store) {
  TrainConfig c = TrainConfig::named("tiny");
  c.data = store.string();
  c.batch_size = 4;
  c.epochs = 100;
  c.warmup_epochs = 1;
  c.checkpoint_every = 4;
  c.workers = 2;
  c.threads = 1;
  c.max_val_samples = 8;
  return c;
}

model::StateDict weights_of(const fs::path& model_file, bool ema) {
  const model::Checkpoint ck = model::load_checkpoint(model_file);
  return ema ? ck.ema : ck.weights;
}

void expect_identical(const model::StateDict& a, const model::StateDict& b) {
  ASSERT_EQ(a.size(), b.size());
  for (const auto& [k, v] : a) {
    ASSERT_TRUE(b.count(k)) << k;
    EXPECT_TRUE(torch::equal(v, b.at(k))) << k;
  }
}

class Trainer : public ::testing::Test {
 protected:
  void SetUp() override { make_store(dir_ / "s.db"); }
  test::TempDir dir_;
};

TEST_F(Trainer, TheLossFalls) {
  TrainConfig c = small_config(dir_ / "s.db");
  c.lr = 2e-3;
  c.max_steps = 80;
  c.augmentation.enabled = false;
  std::vector<double> losses;
  TrainHooks hooks;
  hooks.quiet = true;
  hooks.on_step = [&](std::int64_t, double loss) {
    losses.push_back(loss);
    return true;
  };
  const TrainResult r = train(c, dir_ / "run", false, hooks);
  ASSERT_EQ(r.steps, 80);
  ASSERT_EQ(losses.size(), 80u);
  auto mean = [&](std::size_t from, std::size_t n) {
    double s = 0.0;
    for (std::size_t i = from; i < from + n; ++i) s += losses[i];
    return s / static_cast<double>(n);
  };
  EXPECT_LT(mean(60, 20), 0.6 * mean(0, 10)) << "first " << mean(0, 10) << " last " << mean(60, 20);
  EXPECT_TRUE(std::isfinite(r.last_val_loss));
  // The run directory: resolved config, a metrics line per step, the state and the model.
  EXPECT_TRUE(fs::exists(dir_ / "run" / "config.json"));
  EXPECT_TRUE(fs::exists(dir_ / "run" / "checkpoints" / "state.pt"));
  const model::Checkpoint ck = model::load_checkpoint(dir_ / "run" / "model.dpt");
  EXPECT_FALSE(ck.ema.empty());
  std::ifstream log(dir_ / "run" / "metrics.jsonl");
  std::string line;
  int steps = 0;
  while (std::getline(log, line)) steps += nlohmann::json::parse(line).contains("loss") ? 1 : 0;
  EXPECT_GE(steps, 1);
}

// The ego-state ablation end to end: the flag reaches the model, the run's config and the
// checkpoint, and the new input's weights train (their gradient is not cut off).
TEST_F(Trainer, EgoStateInputTrainsItsProjection) {
  TrainConfig c = small_config(dir_ / "s.db");
  c.ego_state_input = true;
  c.max_steps = 6;
  TrainHooks hooks;
  hooks.quiet = true;
  const TrainResult r = train(c, dir_ / "run", false, hooks);
  ASSERT_EQ(r.steps, 6);
  EXPECT_TRUE(TrainConfig::load((dir_ / "run" / "config.json").string()).ego_state_input);
  const model::Checkpoint ck = model::load_checkpoint(dir_ / "run" / "model.dpt");
  EXPECT_TRUE(ck.config.ego_state_input);
  const std::string key = "decoder.decoder.dit.ego_state_proj.fc1.weight";
  ASSERT_TRUE(ck.weights.count(key));
  model::DiffusionPlanner fresh(ck.config, c.seed);
  torch::Tensor initial;
  for (const auto& p : fresh->named_parameters())
    if (p.key() == key) initial = p.value();
  ASSERT_TRUE(initial.defined());
  EXPECT_GT((ck.weights.at(key) - initial).abs().max().item<double>(), 1e-6);
}

// The route-token option end to end: a run with it starts from a model trained without it
// (every shared weight loaded, the gate at zero), records it, and opens the gate.
TEST_F(Trainer, RouteTokensContinueAModelWithoutThem) {
  TrainConfig c = small_config(dir_ / "s.db");
  c.max_steps = 2;
  TrainHooks hooks;
  hooks.quiet = true;
  train(c, dir_ / "base", false, hooks);
  const model::Checkpoint base = model::load_checkpoint(dir_ / "base" / "model.dpt");

  c.route_tokens = true;
  c.init_weights = (dir_ / "base" / "model.dpt").string();
  c.max_steps = 4;
  c.lr = 1e-7;  // barely moves: the shared weights come back as loaded
  TrainConfig moving = c;
  moving.lr = 1e-3;
  train(c, dir_ / "still", false, hooks);
  train(moving, dir_ / "run", false, hooks);
  EXPECT_TRUE(TrainConfig::load((dir_ / "run" / "config.json").string()).route_tokens);
  const model::Checkpoint still = model::load_checkpoint(dir_ / "still" / "model.dpt");
  const model::Checkpoint ck = model::load_checkpoint(dir_ / "run" / "model.dpt");
  EXPECT_TRUE(ck.config.route_tokens);
  const model::DiffusionPlanner fresh(ck.config, c.seed + 1);
  double fresh_diff = 0.0;
  for (const auto& p : fresh->named_parameters()) {
    const auto it = base.inference_weights().find(p.key());
    if (it != base.inference_weights().end())
      fresh_diff = std::max(fresh_diff, (p.value() - it->second).abs().max().item<double>());
  }
  EXPECT_GT(fresh_diff, 1e-2);  // so the check below can tell loaded from drawn
  for (const auto& [k, v] : base.inference_weights()) {
    ASSERT_TRUE(still.weights.count(k)) << k;
    EXPECT_LT((still.weights.at(k) - v).abs().max().item<double>(), 1e-5) << k << " not loaded";
  }
  const std::string gate = "decoder.decoder.dit.blocks.0.route_gate";
  ASSERT_TRUE(still.weights.count(gate));
  EXPECT_LT(still.weights.at(gate).abs().max().item<double>(), 1e-5);
  EXPECT_GT(ck.weights.at(gate).abs().max().item<double>(), 0.0) << "the gate must train";

  // --extension-lr-scale: the extensions' parameters learn that much faster (Adam's steps scale
  // with the learning rate), the run's config records it.
  TrainConfig fast = moving;
  fast.extension_lr_scale = 50.0;
  train(fast, dir_ / "fast", false, hooks);
  EXPECT_EQ(TrainConfig::load((dir_ / "fast" / "config.json").string()).extension_lr_scale, 50.0);
  const model::Checkpoint quick = model::load_checkpoint(dir_ / "fast" / "model.dpt");
  EXPECT_GT(quick.weights.at(gate).abs().max().item<double>(),
            10.0 * ck.weights.at(gate).abs().max().item<double>());
  fast.extension_lr_scale = 0.0;
  EXPECT_THROW(fast.validate(), ConfigError);

  // A model with route tokens does not start a run without them.
  TrainConfig back = small_config(dir_ / "s.db");
  back.init_weights = (dir_ / "run" / "model.dpt").string();
  back.max_steps = 1;
  EXPECT_THROW(train(back, dir_ / "back", false, hooks), ConfigError);
}

TEST_F(Trainer, AResumedRunEqualsAnUninterruptedOne) {
  // Dropout, DropPath and augmentation on: their random state must come back too.
  TrainConfig c = small_config(dir_ / "s.db");
  c.max_steps = 14;
  TrainHooks quiet;
  quiet.quiet = true;
  train(c, dir_ / "whole", false, quiet);

  TrainHooks stop_early;
  stop_early.quiet = true;
  stop_early.on_step = [](std::int64_t step, double) {
    return step < 7;
  };  // mid-epoch, off-checkpoint
  const TrainResult first = train(c, dir_ / "split", false, stop_early);
  EXPECT_EQ(first.steps, 7);
  const TrainResult second = train(c, dir_ / "split", true, quiet);
  EXPECT_EQ(second.steps, 14);

  expect_identical(weights_of(dir_ / "whole" / "model.dpt", false),
                   weights_of(dir_ / "split" / "model.dpt", false));
  expect_identical(weights_of(dir_ / "whole" / "model.dpt", true),
                   weights_of(dir_ / "split" / "model.dpt", true));
}

// A run killed while appending to metrics.jsonl leaves a torn last line: the resume drops it.
// A malformed line before the end is not a torn write: the resume refuses, naming the line.
TEST_F(Trainer, ResumeDropsATornLastMetricsLineAndRefusesACorruptOne) {
  TrainConfig c = small_config(dir_ / "s.db");
  c.max_steps = 6;
  TrainHooks stop_early;
  stop_early.quiet = true;
  stop_early.on_step = [](std::int64_t step, double) { return step < 3; };
  (void)train(c, dir_ / "torn", false, stop_early);
  const fs::path log = dir_ / "torn" / "metrics.jsonl";
  std::ifstream in(log);
  std::stringstream whole;
  whole << in.rdbuf();
  in.close();
  {
    std::ofstream out(log, std::ios::app);
    out << "{\"step\": 4, \"lo";  // torn
  }
  TrainHooks quiet;
  quiet.quiet = true;
  EXPECT_EQ(train(c, dir_ / "torn", true, quiet).steps, 6);

  (void)train(c, dir_ / "corrupt", false, stop_early);
  {
    std::ofstream out(dir_ / "corrupt" / "metrics.jsonl", std::ios::trunc);
    out << "not json\n" << whole.str();
  }
  try {
    (void)train(c, dir_ / "corrupt", true, quiet);
    ADD_FAILURE() << "a corrupt metrics.jsonl was accepted";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("line 1"), std::string::npos) << e.what();
  }
}

// The same through the command line with a real kill -9 (no chance to flush or checkpoint):
// `dplan train --resume` after it ends with the weights of a run that was never interrupted.
TEST_F(Trainer, KilledWithSigkillAndResumedEqualsAnUninterruptedRun) {
  TrainConfig c = small_config(dir_ / "s.db");
  c.max_steps = 60;
  const fs::path cfg = dir_ / "cfg.json";
  { std::ofstream(cfg) << c.to_json(); }
  const std::string dplan = test::dplan_executable().string();
  auto args = [&](const fs::path& out) {
    return std::vector<std::string>{"train",      "--data",     (dir_ / "s.db").string(),
                                    "--config",   cfg.string(), "--out",
                                    out.string(), "-q"};
  };
  auto command = [&](const fs::path& out, const std::string& extra) {
    std::string cmd = dplan;
    for (const auto& a : args(out)) cmd += " '" + a + "'";
    return cmd + extra;
  };
  const auto whole = test::run_command(command(dir_ / "whole", ""));
  ASSERT_EQ(whole.exit_code, 0) << whole.output;
  // Killed once its first checkpoint is on disk and it has trained on past it.
  const fs::path state = dir_ / "killed" / "checkpoints" / "state.pt";
  const bool killed = test::kill_dplan_when(
      args(dir_ / "killed"), [&] { return fs::exists(state); }, std::chrono::milliseconds(300));
  ASSERT_TRUE(killed) << "the run ended before it could be killed";
  const auto resumed = test::run_command(command(dir_ / "killed", " --resume"));
  ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
  expect_identical(weights_of(dir_ / "whole" / "model.dpt", false),
                   weights_of(dir_ / "killed" / "model.dpt", false));
  expect_identical(weights_of(dir_ / "whole" / "model.dpt", true),
                   weights_of(dir_ / "killed" / "model.dpt", true));
  // The metrics log of the resumed run has each step once.
  std::ifstream log(dir_ / "killed" / "metrics.jsonl");
  std::string line;
  std::vector<std::int64_t> steps;
  while (std::getline(log, line)) {
    const auto j = nlohmann::json::parse(line);
    if (j.contains("loss")) steps.push_back(j.at("step").get<std::int64_t>());
  }
  for (std::size_t i = 1; i < steps.size(); ++i) EXPECT_LT(steps[i - 1], steps[i]) << i;
}

TEST_F(Trainer, ResumeRefusesAnotherConfigAndANewRunRefusesAnOldDirectory) {
  TrainConfig c = small_config(dir_ / "s.db");
  c.max_steps = 2;
  TrainHooks quiet;
  quiet.quiet = true;
  train(c, dir_ / "run", false, quiet);
  EXPECT_THROW(train(c, dir_ / "run", false, quiet), ConfigError);
  TrainConfig other = c;
  other.lr = 1e-4;
  EXPECT_THROW(train(other, dir_ / "run", true, quiet), ConfigError);
  EXPECT_THROW(train(c, dir_ / "nothing-here", true, quiet), DataError);
  // Extending a run is a resume with more steps; config.json records the new length.
  TrainConfig longer = c;
  longer.max_steps = 4;
  EXPECT_EQ(train(longer, dir_ / "run", true, quiet).steps, 4);
  std::ifstream in(dir_ / "run" / "config.json");
  std::stringstream ss;
  ss << in.rdbuf();
  EXPECT_EQ(TrainConfig::from_json(ss.str(), "config.json").max_steps, 4);
}

TEST_F(Trainer, TwoRanksGiveTheWeightsOfOneProcess) {
  const fs::path dplan = test::dplan_executable();
  if (!fs::exists(dplan)) GTEST_SKIP() << "dplan executable not built";
  const std::string common =
      dplan.string() + " train --data " + (dir_ / "s.db").string() +
      " --config tiny --batch-size 4 --max-steps 6 --no-dropout --workers 1 -q --out ";
  auto r = test::run_command(common + (dir_ / "one").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string env = "MASTER_ADDR=127.0.0.1 MASTER_PORT=29633 WORLD_SIZE=2 ";
  r = test::run_command("(" + env + "RANK=1 LOCAL_RANK=1 " + common + (dir_ / "two").string() +
                        " & " + env + "RANK=0 LOCAL_RANK=0 " + common + (dir_ / "two").string() +
                        "; s=$?; wait $! || s=1; exit $s)");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // The networks compute the same function. Weights agree to float tolerance except where a
  // gradient is zero in exact arithmetic (biases in front of a LayerNorm): there the summation
  // order's rounding noise is all Adam sees, and it moves such a weight by up to lr per step in
  // either direction, which leaves the network's outputs unchanged.
  // `--nproc 2` starts the same two ranks itself: the same weights, bit for bit.
  r = test::run_command(common + (dir_ / "nproc").string() + " --nproc 2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const model::Checkpoint one = model::load_checkpoint(dir_ / "one" / "model.dpt");
  const model::Checkpoint two = model::load_checkpoint(dir_ / "two" / "model.dpt");
  const model::Checkpoint launched = model::load_checkpoint(dir_ / "nproc" / "model.dpt");
  for (const auto& [k, v] : two.weights) EXPECT_TRUE(torch::equal(v, launched.weights.at(k))) << k;
  const double drift = 2.0 * 5e-4 * 6;
  for (const auto& [k, v] : one.weights) {
    ASSERT_TRUE(two.weights.count(k)) << k;
    EXPECT_TRUE(torch::allclose(v, two.weights.at(k), 1e-4, drift))
        << k << " max diff " << (v - two.weights.at(k)).abs().max().item<double>();
  }
  auto net_a = one.make_model(false);
  auto net_b = two.make_model(false);
  net_a->eval();
  net_b->eval();
  auto gen = model::make_generator(5);
  const model::ModelInputs in = one.normalization.observation.apply(
      model::synthetic_inputs(net_a->config(), model::SyntheticScene::typical(), gen));
  const auto x_t = torch::randn({1, 11, 81, 4}, gen, torch::kFloat32);
  const auto t = torch::full({1}, 0.3);
  torch::NoGradGuard no_grad;
  const auto ya = net_a->forward(in, x_t, t);
  const auto yb = net_b->forward(in, x_t, t);
  EXPECT_TRUE(torch::allclose(ya, yb, 1e-3, 1e-4))
      << "max diff " << (ya - yb).abs().max().item<double>();
}

TEST_F(Trainer, BenchTrainSplitsTheBatchOverLaunchedRanks) {
  const fs::path dplan = test::dplan_executable();
  if (!fs::exists(dplan)) GTEST_SKIP() << "dplan executable not built";
  auto r = test::run_command(dplan.string() +
                             " bench train --config tiny --batch-size 4 --steps 1 --warmup 0 "
                             "--nproc 2 --json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("\"ranks\":2"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("\"batch_size\":4"), std::string::npos) << r.output;
  // An odd batch does not split over two ranks: a clear error, a non-zero exit.
  r = test::run_command(dplan.string() +
                        " bench train --config tiny --batch-size 3 --steps 1 --nproc 2 --json");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("batch_size"), std::string::npos) << r.output;
}

TEST_F(Trainer, BenchTrainProfileListsTheMatrixProductsByShape) {
  const fs::path dplan = test::dplan_executable();
  if (!fs::exists(dplan)) GTEST_SKIP() << "dplan executable not built";
  const auto r = test::run_command(dplan.string() +
                                   " bench train --config tiny --batch-size 2 --steps 1 --warmup 0 "
                                   "--profile --profile-steps 1 --json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output.substr(r.output.find('{')));
  const auto& gemms = j.at("profile").at("gemms");
  ASSERT_FALSE(gemms.empty()) << r.output;
  for (const auto& g : gemms) {
    const auto name = g.at("name").get<std::string>();
    EXPECT_TRUE(name.rfind("mm [", 0) == 0 || name.rfind("addmm [", 0) == 0) << name;
    EXPECT_GT(g.at("gflops").get<double>(), 0.0) << name;
    EXPECT_GT(g.at("calls").get<double>(), 0.0) << name;
  }
}

TEST_F(Trainer, ARankWithoutItsPeerFailsClearly) {
  const fs::path dplan = test::dplan_executable();
  if (!fs::exists(dplan)) GTEST_SKIP() << "dplan executable not built";
  const auto r = test::run_command(
      "MASTER_ADDR=127.0.0.1 MASTER_PORT=29634 WORLD_SIZE=2 RANK=0 DPLAN_DIST_TIMEOUT_S=3 " +
      dplan.string() + " train --data " + (dir_ / "s.db").string() +
      " --config tiny --max-steps 2 -q --out " + (dir_ / "r").string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("rank"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace dplan::train

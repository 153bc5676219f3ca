// The library runner: the same summary as `dplan simulate` for every rule-based planner,
// independent of the number of jobs, and shards that merge into the unsharded summary.
#include "dplan/runner/runner.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "dplan/core/error.hpp"
#include "dplan/scenario/store.hpp"
#include "support/test_support.hpp"

namespace dplan::runner {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

class RunnerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() /
                        ("dplan_runner_test_" + std::to_string(::getpid())));
    fs::remove_all(*dir_);
    fs::create_directories(*dir_);
    auto store =
        scenario::ScenarioStore::open(store_path(), scenario::ScenarioStore::Mode::kReadWrite);
    auto tx = store.begin();
    for (int i = 0; i < 5; ++i) {
      scenario::Scenario sc = test::make_test_scenario("runner-" + std::to_string(i));
      // Different starts and speeds, so the scenarios score differently.
      for (auto& e : sc.ego.states) {
        e.x += 3.0 * i;
        e.v_lon += i;
      }
      if (i % 2 == 1) sc.tags = {"stopping_with_lead"};
      tx.put(sc);
    }
    tx.commit();
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
  }
  static std::string store_path() { return (*dir_ / "s.db").string(); }
  static json read(const fs::path& p) {
    std::ifstream in(p);
    return json::parse(in);
  }
  static json without_timing(json j) {
    j.erase("timing");
    return j;
  }
  static fs::path* dir_;
};
fs::path* RunnerTest::dir_ = nullptr;

TEST_F(RunnerTest, TheLibraryGivesTheSummaryOfDplanSimulateForEveryPlanner) {
  for (const std::string planner : {"log-replay", "constant-velocity", "idm", "pdm-closed"}) {
    for (const std::string mode : {"non-reactive", "reactive"}) {
      const fs::path cli = *dir_ / ("cli-" + planner + "-" + mode);
      const auto r = test::run_command(test::dplan_executable().string() + " simulate -q --store " +
                                       store_path() + " --planner " + planner + " --mode " + mode +
                                       " -j 2 --out " + cli.string());
      ASSERT_EQ(r.exit_code, 0) << r.output;
      RunSpec spec;
      spec.store = store_path();
      spec.entries = select(spec.store, {});
      spec.planner = planner;
      spec.sim.mode = sim::parse_observation_mode(mode);
      spec.out = *dir_ / ("lib-" + planner + "-" + mode);
      const RunResult lib = run(spec);
      EXPECT_EQ(without_timing(lib.summary), without_timing(read(cli / "summary.json")))
          << planner << " " << mode;
      EXPECT_EQ(lib.scenarios.size(), 5u);
      for (const auto& s : lib.scenarios) {
        EXPECT_TRUE(s.ok) << s.error;
        EXPECT_EQ(read(cli / "scenarios" / (s.id + ".json"))["score"].get<double>(), s.score.score);
      }
    }
  }
}

TEST_F(RunnerTest, ShardsPartitionTheSelectionAndMergeIntoTheUnshardedSummary) {
  RunSpec whole;
  whole.store = store_path();
  whole.entries = select(whole.store, {});
  whole.planner = "idm";
  whole.out = *dir_ / "whole";
  const json expected = run(whole).summary;
  std::vector<fs::path> shards;
  std::size_t total = 0;
  for (std::size_t k = 1; k <= 3; ++k) {
    Selection sel;
    sel.shard = {k, 3};
    RunSpec s = whole;
    s.entries = select(s.store, sel);
    s.shard = sel.shard;
    s.out = *dir_ / ("shard" + std::to_string(k));
    total += s.entries.size();
    (void)run(s);
    shards.push_back(s.out);
  }
  EXPECT_EQ(total, whole.entries.size());
  // Shards given in any order.
  std::swap(shards[0], shards[2]);
  const json merged = merge(shards, *dir_ / "merged");
  EXPECT_EQ(without_timing(merged), without_timing(expected));
  EXPECT_EQ(without_timing(read(*dir_ / "merged" / "summary.json")), without_timing(expected));
  for (const auto& e : whole.entries)
    EXPECT_TRUE(fs::exists(*dir_ / "merged" / "scenarios" / (e.id + ".json"))) << e.id;
  // The CLI: --shard and --merge.
  const std::string exe = test::dplan_executable().string();
  for (int k = 1; k <= 2; ++k) {
    const auto r = test::run_command(exe + " simulate -q --store " + store_path() +
                                     " --planner idm --shard " + std::to_string(k) + "/2 --out " +
                                     (*dir_ / ("cli-shard" + std::to_string(k))).string());
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }
  const auto m = test::run_command(exe + " simulate -q --merge " + (*dir_ / "cli-shard1").string() +
                                   " " + (*dir_ / "cli-shard2").string() + " --out " +
                                   (*dir_ / "cli-merged").string());
  ASSERT_EQ(m.exit_code, 0) << m.output;
  EXPECT_EQ(without_timing(read(*dir_ / "cli-merged" / "summary.json")), without_timing(expected));
}

TEST_F(RunnerTest, BadShardsAndMergesAreClearErrors) {
  EXPECT_THROW(parse_shard("3/2", "--shard"), ConfigError);
  EXPECT_THROW(parse_shard("0/2", "--shard"), ConfigError);
  EXPECT_THROW(parse_shard("1-2", "--shard"), ConfigError);
  EXPECT_EQ(parse_shard("2/5", "--shard"), (std::pair<std::size_t, std::size_t>{2, 5}));
  EXPECT_THROW(merge({*dir_ / "does-not-exist"}, *dir_ / "m"), DataError);
  // The same run twice: a scenario in two shards.
  RunSpec s;
  s.store = store_path();
  s.entries = select(s.store, {});
  s.planner = "constant-velocity";
  s.out = *dir_ / "twice";
  (void)run(s);
  EXPECT_THROW(merge({*dir_ / "twice", *dir_ / "twice"}, *dir_ / "m2"), DataError);
  const auto r =
      test::run_command(test::dplan_executable().string() + " simulate -q --store " + store_path() +
                        " --planner idm --shard 4/3 --out " + (*dir_ / "x").string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--shard"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace dplan::runner

// The embedded SUMO world: presets, a `tiny` build checked for consistency, determinism (two
// builds, with different --jobs, give the same content hashes), --splits giving the same content,
// and clean failures.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include "dplan/core/error.hpp"
#include "dplan/scenario/store.hpp"
#include "dplan/world/consistency.hpp"
#include "dplan/world/scenario_tags.hpp"
#include "dplan/world/world_builder.hpp"
#include "support/test_support.hpp"

namespace dplan::world {
namespace {

using scenario::ScenarioStore;

std::map<std::string, std::string> hashes(const ScenarioStore& store,
                                          std::optional<std::string> split = std::nullopt) {
  std::map<std::string, std::string> out;
  scenario::StoreFilter f;
  f.split = std::move(split);
  for (const auto& e : store.list(f)) out[e.id] = e.content_hash;
  return out;
}

// One tiny build shared by the tests of this file (jobs 2).
class TinyWorld : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir();
    auto store = ScenarioStore::open(*dir_ / "tiny.db", ScenarioStore::Mode::kReadWrite);
    BuildOptions opt;
    opt.seed = 7;
    opt.jobs = 2;
    opt.quiet = true;
    report_ = new BuildReport(build_world(world_preset("tiny"), opt, store));
  }
  static void TearDownTestSuite() {
    delete report_;
    delete dir_;
  }
  static ScenarioStore store() {
    return ScenarioStore::open(*dir_ / "tiny.db", ScenarioStore::Mode::kReadOnly);
  }
  static test::TempDir* dir_;
  static BuildReport* report_;
};
test::TempDir* TinyWorld::dir_ = nullptr;
BuildReport* TinyWorld::report_ = nullptr;

TEST(WorldPresets, SplitsAreHeldOutByNetwork) {
  for (const auto& name : world_preset_names()) {
    const WorldPreset p = world_preset(name);
    EXPECT_NO_THROW(p.validate()) << name;
    std::set<std::string> splits;
    for (const auto& n : p.networks) splits.insert(n.split);
    EXPECT_TRUE(splits.count("train") && splits.count("val") && splits.count("test")) << name;
  }
  const WorldPreset d = world_preset("default");
  bool real_test_net = false;
  for (const auto& n : d.networks) {
    if (n.split == "test" && !n.generated()) real_test_net = true;
    if (n.generated()) {
      EXPECT_GE(n.lanes, 1);
      EXPECT_LE(n.lanes, 4);
      EXPECT_GE(n.speed_mps * 3.6, 29.9);
      EXPECT_LE(n.speed_mps * 3.6, 100.1);
    }
  }
  EXPECT_TRUE(real_test_net) << "at least one OSM network must be held out for test";
  EXPECT_THROW(world_preset("huge"), ConfigError);
}

TEST(WorldPresets, BadOptionsAreConfigErrors) {
  BuildOptions o;
  o.jobs = 0;
  EXPECT_THROW(o.validate(), ConfigError);
  o.jobs = 1;
  o.splits = {"training"};
  EXPECT_THROW(o.validate(), ConfigError);
}

TEST_F(TinyWorld, BuildsEverySplit) {
  const auto s = store().summary();
  for (const char* split : {"train", "val", "test", "bench14"}) {
    EXPECT_GT(s.by_split.count(split) ? s.by_split.at(split) : 0, 0u) << split;
  }
  EXPECT_GT(report_->training_samples_by_split.at("train"), 1000u);
  EXPECT_GT(report_->train_samples_per_cpu_minute(), 0.0);
  // Every tag is one of the 14 types; bench14 scenarios carry exactly one.
  const std::set<std::string> types(std::begin(kScenarioTypes), std::end(kScenarioTypes));
  std::set<std::string> seen;
  for (const auto& e : store().list()) {
    for (const auto& t : e.tags) {
      EXPECT_TRUE(types.count(t)) << t;
      seen.insert(t);
    }
    if (e.split == "bench14") {
      EXPECT_EQ(e.tags.size(), 1u) << e.id;
    }
  }
  EXPECT_GE(seen.size(), 8u) << "the tiny world shows most scenario types";
}

TEST_F(TinyWorld, ScenariosAreCutAsSpecified) {
  const auto st = store();
  for (const auto& e : st.list()) {
    const scenario::Scenario sc = st.load(e.id);
    EXPECT_EQ(sc.source, "sumo");
    EXPECT_EQ(sc.current_step, 20) << e.id;                                  // 2 s of history
    EXPECT_EQ(sc.num_steps() - 1 - sc.last_simulation_step(), 80u) << e.id;  // 8 s of future
    if (e.split == "test" || e.split == "bench14") {
      EXPECT_EQ(sc.last_simulation_step() - sc.current_step, 150u) << e.id;  // 15 s closed loop
    }
    EXPECT_NEAR(sc.timestamps_us[1] - sc.timestamps_us[0], 100000, 1);
    EXPECT_NO_THROW(sc.ego.vehicle.validate());
    ASSERT_FALSE(sc.route.roadblock_ids.empty()) << e.id;
    for (auto id : sc.route.roadblock_ids) EXPECT_NE(sc.map.roadblock(id), nullptr);
    EXPECT_EQ(sc.map.dangling_references(), 0u) << e.id;
    // The route reaches beyond the last position of the ego.
    const auto& last = sc.ego.states.back();
    const auto* rb = sc.map.roadblock(sc.route.roadblock_ids.back());
    ASSERT_NE(rb, nullptr);
    EXPECT_FALSE(rb->polygon.contains({last.x, last.y})) << e.id;
    for (const auto& t : sc.tracks) {
      for (const auto& a : t.states) {
        if (!a.valid) continue;
        EXPECT_GT(a.length, 0.0);
      }
    }
    // The expert is drivable: within a car's steering lock and on the road (nuPlan's 0.3 m).
    const CutConfig cut;
    for (std::size_t k = 0; k < sc.ego.states.size(); ++k) {
      const auto& s = sc.ego.states[k];
      if (s.v_lon > 1.0) {
        EXPECT_LE(std::abs(s.steering_angle), cut.max_steering_rad) << e.id;
      }
      for (const auto& c : sc.ego.box(k).corners()) {
        if (sc.map.layer_contains(scenario::Layer::kDrivableArea, c)) continue;
        EXPECT_LE(sc.map.distance_to_layer(scenario::Layer::kDrivableArea, c), cut.max_off_road_m)
            << e.id << " step " << k;
      }
    }
  }
}

TEST_F(TinyWorld, ConsistencyChecks) {
  const auto st = store();
  ConsistencyReport total;
  for (const auto& e : st.list()) total.merge(check_scenario(st.load(e.id)));
  SCOPED_TRACE(total.to_string());
  for (const auto& p : total.problems) ADD_FAILURE() << p;
  EXPECT_GT(total.connectors, 0u);
  EXPECT_EQ(total.connectors_joined, total.connectors - total.connectors_without_lanes);
  EXPECT_GE(total.ego_in_lane_fraction(), 0.99);
  EXPECT_EQ(total.ego_heading_mismatches, 0u);
  EXPECT_EQ(total.start_overlaps, 0u);
  EXPECT_GT(total.signal_entries, 10u);
  EXPECT_LE(total.red_entry_fraction(), 0.01);
  EXPECT_EQ(total.signal_gaps, 0u);
}

TEST_F(TinyWorld, DeterministicAndIndependentOfJobs) {
  test::TempDir dir;
  auto again = ScenarioStore::open(dir / "again.db", ScenarioStore::Mode::kReadWrite);
  BuildOptions opt;
  opt.seed = 7;
  opt.jobs = 1;
  opt.quiet = true;
  build_world(world_preset("tiny"), opt, again);
  EXPECT_EQ(hashes(again), hashes(store()));

  // Only the benchmark: the same bench14 scenarios as in the full build, and nothing else.
  auto bench = ScenarioStore::open(dir / "bench.db", ScenarioStore::Mode::kReadWrite);
  opt.jobs = 2;
  opt.splits = {"bench14"};
  build_world(world_preset("tiny"), opt, bench);
  EXPECT_EQ(hashes(bench), hashes(store(), "bench14"));

  // Another seed, other traffic.
  auto other = ScenarioStore::open(dir / "other.db", ScenarioStore::Mode::kReadWrite);
  opt.seed = 8;
  opt.splits = {"val"};
  build_world(world_preset("tiny"), opt, other);
  const auto a = hashes(other), b = hashes(store(), "val");
  EXPECT_FALSE(a.empty());
  EXPECT_NE(a, b);
}

TEST(WorldFailures, SumoFailureIsAClearErrorAndWritesNothing) {
  test::TempDir dir;
  auto store = ScenarioStore::open(dir / "w.db", ScenarioStore::Mode::kReadWrite);
  {
    auto tx = store.begin();
    tx.put(test::make_test_scenario());
    tx.commit();
  }
  WorldPreset p = world_preset("tiny");
  p.networks[0].junction_type = "no_such_junction_type";  // netgenerate refuses it
  BuildOptions opt;
  opt.quiet = true;
  try {
    build_world(p, opt, store);
    FAIL() << "expected a DataError";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("tiny-grid"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("netgenerate"), std::string::npos) << e.what();
  }
  EXPECT_EQ(store.size(), 1u);
}

TEST(WorldFailures, MissingRealNetworkIsSkippedWithAMessage) {
  test::TempDir dir;
  auto store = ScenarioStore::open(dir / "w.db", ScenarioStore::Mode::kReadWrite);
  WorldPreset p = world_preset("tiny");
  NetworkSpec real;
  real.name = "nowhere";
  real.split = "val";
  real.kind = NetworkSpec::Kind::kSumoExample;
  real.example_path = "game/does-not-exist/osm.net.xml";
  p.networks = {real};
  p.runs = {1};
  BuildOptions opt;
  opt.quiet = true;
  opt.splits = {"val"};
  const BuildReport r = build_world(p, opt, store);
  ASSERT_EQ(r.skipped_networks.size(), 1u);
  EXPECT_NE(r.skipped_networks[0].find("nowhere"), std::string::npos);
  EXPECT_EQ(store.size(), 0u);
}

}  // namespace
}  // namespace dplan::world

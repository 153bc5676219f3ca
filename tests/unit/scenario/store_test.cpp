#include "dplan/scenario/store.hpp"

#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include "dplan/core/error.hpp"
#include "support/test_support.hpp"

namespace dplan::scenario {
namespace {

using test::make_test_scenario;
using test::TempDir;

void sql(const std::filesystem::path& db, const std::string& statement) {
  sqlite3* h = nullptr;
  ASSERT_EQ(sqlite3_open(db.c_str(), &h), SQLITE_OK);
  char* err = nullptr;
  const int rc = sqlite3_exec(h, statement.c_str(), nullptr, nullptr, &err);
  EXPECT_EQ(rc, SQLITE_OK) << (err ? err : "");
  sqlite3_free(err);
  sqlite3_close(h);
}

TEST(Store, CreatePutLoadRoundTrip) {
  TempDir dir;
  const auto path = dir / "s.db";
  {
    auto store = ScenarioStore::open(path, ScenarioStore::Mode::kReadWrite);
    auto tx = store.begin();
    tx.put(make_test_scenario("a"));
    auto b = make_test_scenario("b");
    b.source = "other";
    b.split = "test";
    b.tags = {"changing_lane"};
    tx.put(b);
    tx.commit();
  }
  auto store = ScenarioStore::open(path);
  EXPECT_EQ(store.size(), 2U);
  EXPECT_TRUE(store.contains("a"));
  EXPECT_FALSE(store.contains("zzz"));
  const Scenario a = store.load("a");
  const Scenario orig = make_test_scenario("a");
  EXPECT_EQ(encode_scenario(a, Codec::kProtobuf), encode_scenario(orig, Codec::kProtobuf));

  const auto all = store.list();
  ASSERT_EQ(all.size(), 2U);
  EXPECT_EQ(all[0].id, "a");
  EXPECT_EQ(all[0].num_steps, 30);
  EXPECT_EQ(all[0].num_agents, 3);
  EXPECT_DOUBLE_EQ(all[0].dt_s, 0.1);
  EXPECT_EQ(all[0].tags, (std::vector<std::string>{"following_lane_with_lead", "synthetic"}));
  EXPECT_EQ(all[0].content_hash.size(), 64U);

  StoreFilter f;
  f.split = "test";
  EXPECT_EQ(store.list(f).size(), 1U);
  f = {};
  f.tag = "synthetic";
  EXPECT_EQ(store.list(f).size(), 1U);
  f = {};
  f.source = "other";
  EXPECT_EQ(store.list(f)[0].id, "b");
  f = {};
  f.ids = {"b", "a"};
  const auto ordered = store.list(f);
  EXPECT_EQ(ordered[0].id, "b");
  f.ids = {"nope"};
  EXPECT_THROW(store.list(f), StoreError);

  const auto s = store.summary();
  EXPECT_EQ(s.num_scenarios, 2U);
  EXPECT_EQ(s.by_source.at("test"), 1U);
  EXPECT_EQ(s.by_split.at("test"), 1U);
  EXPECT_EQ(s.by_tag.at("synthetic"), 1U);
  EXPECT_EQ(s.by_tag.at("changing_lane"), 1U);
  EXPECT_NEAR(s.total_duration_s, 5.8, 1e-9);
  EXPECT_EQ(s.max_agents, 3);
}

TEST(Store, UncommittedTransactionLeavesNothing) {
  TempDir dir;
  auto store = ScenarioStore::open(dir / "s.db", ScenarioStore::Mode::kReadWrite);
  {
    auto tx = store.begin();
    tx.put(make_test_scenario("a"));
  }  // destroyed without commit
  EXPECT_EQ(store.size(), 0U);
  {
    auto tx = store.begin();
    tx.put(make_test_scenario("a"));
    tx.commit();
  }
  EXPECT_THROW(
      {
        auto tx = store.begin();
        tx.put(make_test_scenario("b"));
        tx.put(make_test_scenario("a"));  // duplicate: throws, and "b" rolls back with it
        tx.commit();
      },
      StoreError);
  EXPECT_EQ(store.size(), 1U);
  EXPECT_FALSE(store.contains("b"));
}

TEST(Store, ReplaceOverwrites) {
  TempDir dir;
  auto store = ScenarioStore::open(dir / "s.db", ScenarioStore::Mode::kReadWrite);
  auto tx = store.begin();
  tx.put(make_test_scenario("a"));
  auto changed = make_test_scenario("a");
  changed.tags = {"new"};
  tx.put(changed, /*replace=*/true);
  tx.set_split("a", "val");
  EXPECT_THROW(tx.set_split("missing", "val"), StoreError);
  tx.commit();
  const auto e = store.list();
  ASSERT_EQ(e.size(), 1U);
  EXPECT_EQ(e[0].tags, (std::vector<std::string>{"new"}));
  EXPECT_EQ(e[0].split, "val");
}

TEST(Store, KilledWriterLeavesTheStoreAsItWas) {
  TempDir dir;
  const auto path = dir / "s.db";
  {
    auto store = ScenarioStore::open(path, ScenarioStore::Mode::kReadWrite);
    auto tx = store.begin();
    tx.put(make_test_scenario("kept"));
    tx.commit();
  }
  int ready[2];
  ASSERT_EQ(pipe(ready), 0);
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    // Writes many scenarios in one transaction, says so, then waits to be killed.
    auto store = ScenarioStore::open(path, ScenarioStore::Mode::kReadWrite);
    auto tx = store.begin();
    for (int i = 0; i < 20; ++i) tx.put(make_test_scenario("new-" + std::to_string(i)));
    const char c = 'x';
    (void)!write(ready[1], &c, 1);
    pause();
    _exit(0);
  }
  char c = 0;
  ASSERT_EQ(read(ready[0], &c, 1), 1);
  kill(child, SIGKILL);
  int status = 0;
  waitpid(child, &status, 0);
  close(ready[0]);
  close(ready[1]);
  auto store = ScenarioStore::open(path);
  EXPECT_EQ(store.size(), 1U);
  EXPECT_TRUE(store.contains("kept"));
  EXPECT_NO_THROW(store.load("kept"));
}

TEST(Store, SchemaVersionMismatchFailsClearly) {
  TempDir dir;
  const auto path = dir / "s.db";
  { auto store = ScenarioStore::open(path, ScenarioStore::Mode::kReadWrite); }
  sql(path, "UPDATE meta SET value = '999' WHERE key = 'schema_version'");
  try {
    ScenarioStore::open(path);
    FAIL();
  } catch (const StoreError& e) {
    EXPECT_EQ(e.file(), path.string());
    EXPECT_EQ(e.field(), "meta.schema_version");
    EXPECT_NE(std::string(e.what()).find("999"), std::string::npos);
  }
}

TEST(Store, RefusesFilesThatAreNotStores) {
  TempDir dir;
  EXPECT_THROW(ScenarioStore::open(dir / "missing.db"), StoreError);
  EXPECT_THROW(ScenarioStore::open(dir.path()), StoreError);
  test::write_file(dir / "garbage.db", std::string(4096, 'x'));
  EXPECT_THROW(ScenarioStore::open(dir / "garbage.db"), StoreError);
  EXPECT_THROW(ScenarioStore::open(dir / "garbage.db", ScenarioStore::Mode::kReadWrite),
               StoreError);
  sql(dir / "other.db", "CREATE TABLE t(x)");
  EXPECT_THROW(ScenarioStore::open(dir / "other.db", ScenarioStore::Mode::kReadWrite), StoreError);
  // The refused files are untouched.
  EXPECT_EQ(test::read_file(dir / "garbage.db"), std::string(4096, 'x'));
}

TEST(Store, ReadOnlyRefusesWrites) {
  TempDir dir;
  { auto store = ScenarioStore::open(dir / "s.db", ScenarioStore::Mode::kReadWrite); }
  auto store = ScenarioStore::open(dir / "s.db");
  EXPECT_THROW(store.begin(), StoreError);
}

TEST(Store, CorruptPayloadIsReportedWithTheId) {
  TempDir dir;
  const auto path = dir / "s.db";
  {
    auto store = ScenarioStore::open(path, ScenarioStore::Mode::kReadWrite);
    auto tx = store.begin();
    tx.put(make_test_scenario("a"));
    tx.commit();
  }
  sql(path, "UPDATE scenario_payloads SET data = x'0102030405060708090a' WHERE scenario_id = 'a'");
  auto store = ScenarioStore::open(path);
  try {
    store.load("a");
    FAIL();
  } catch (const StoreError& e) {
    EXPECT_NE(e.file().find(":a"), std::string::npos);
  }
  EXPECT_THROW(store.load("b"), StoreError);
}

TEST(Store, UncompressedCodecRoundTrips) {
  TempDir dir;
  auto store = ScenarioStore::open(dir / "s.db", ScenarioStore::Mode::kReadWrite);
  store.set_codec(Codec::kProtobuf);
  auto tx = store.begin();
  tx.put(make_test_scenario("a"));
  tx.commit();
  EXPECT_EQ(store.load("a").id, "a");
}

}  // namespace
}  // namespace dplan::scenario

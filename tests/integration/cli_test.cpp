// End-to-end: the dplan binary imports, summarises and refuses bad input without touching the
// store.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "dplan/scenario/store.hpp"
#include "support/nuplan_fixture.hpp"
#include "support/test_support.hpp"

namespace dplan {
namespace {

using test::run_command;
using test::TempDir;

std::string dplan() { return test::dplan_executable().string(); }

TEST(Cli, VersionNamesLibtorchAndBlas) {
  const auto r = run_command(dplan() + " --version");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("dplan "), std::string::npos);
  EXPECT_NE(r.output.find("git revision"), std::string::npos);
  EXPECT_NE(r.output.find("libtorch: 1"), std::string::npos);
  EXPECT_NE(r.output.find("BLAS: "), std::string::npos);
}

TEST(Cli, EverySubcommandHasHelp) {
  for (const char* sub : {"info", "import", "simulate"}) {
    const auto r = run_command(dplan() + " " + sub + " --help");
    EXPECT_EQ(r.exit_code, 0) << sub << ": " << r.output;
    EXPECT_NE(r.output.find("Usage"), std::string::npos) << sub;
  }
  EXPECT_NE(run_command(dplan() + " --no-such-flag").exit_code, 0);
  EXPECT_NE(run_command(dplan() + " import womd").exit_code, 0);  // --out missing
}

// The library reads no environment variables; the CLI maps the ones users know onto options.
TEST(Cli, NuplanMapsRootFromTheEnvironment) {
  const TempDir dir;
  const test::NuplanFixture fx = test::write_nuplan_fixture(dir.path() / "fixture", {});
  const std::string store = (dir.path() / "s.db").string();
  const std::string cmd = " import nuplan " + fx.db_path.string() + " --out " + store + " -q";
  EXPECT_EQ(run_command(dplan() + cmd).exit_code, 2);  // no map
  EXPECT_EQ(
      run_command("NUPLAN_MAPS_ROOT=" + fx.maps_root.string() + " " + dplan() + cmd).exit_code, 0);
  EXPECT_EQ(scenario::ScenarioStore::open(store).size(), 2u);
}

TEST(Cli, ImportWomdAndInfoJsonAgreeWithTheManifest) {
  DPLAN_REQUIRE_SHARED_DATA("womd");
  TempDir dir;
  const auto store = (dir / "w.db").string();
  const auto r =
      run_command(dplan() + " import womd " + shared_dir_.string() + " --out " + store +
                  " --split test --tag real -j 2 --report " + (dir / "report.json").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto info = run_command(dplan() + " info " + store + " --json");
  ASSERT_EQ(info.exit_code, 0) << info.output;
  const auto j = nlohmann::json::parse(info.output);
  const auto rows = test::read_csv(shared_dir_ / "manifest.csv");
  EXPECT_EQ(j["num_scenarios"], rows.size());
  EXPECT_EQ(j["by_source"]["womd"], rows.size());
  EXPECT_EQ(j["by_split"]["test"], rows.size());
  EXPECT_EQ(j["by_tag"]["real"], rows.size());
  std::map<std::string, nlohmann::json> by_id;
  for (const auto& s : j["scenarios"]) by_id[s["id"]] = s;
  for (const auto& row : rows) {
    const std::string file = row.at("file");
    const std::string id = file.substr(5, file.size() - 10);  // womd_<id>.json
    ASSERT_TRUE(by_id.count(id)) << id;
    EXPECT_EQ(by_id[id]["steps"].get<int>(), std::stoi(row.at("steps")));
    EXPECT_DOUBLE_EQ(by_id[id]["dt"].get<double>(), std::stod(row.at("dt")));
    EXPECT_EQ(by_id[id]["num_agents"].get<int>(), std::stoi(row.at("num_agents")));
  }
  const auto report = nlohmann::json::parse(test::read_file(dir / "report.json"));
  EXPECT_EQ(report["scenarios"], rows.size());
  EXPECT_FALSE(report["skipped"].empty());  // the one-point lanes of the real files
  // Text summary works too.
  const auto text = run_command(dplan() + " info " + store);
  EXPECT_EQ(text.exit_code, 0);
  EXPECT_NE(text.output.find("scenarios:  63"), std::string::npos) << text.output;
}

TEST(Cli, FailedImportLeavesTheStoreUnchanged) {
  DPLAN_REQUIRE_SHARED_DATA("womd");
  TempDir dir;
  const auto store = (dir / "w.db").string();
  const auto first = shared_dir_ / "womd_2a173b334be3d32c.json";
  ASSERT_EQ(
      run_command(dplan() + " import womd " + first.string() + " --out " + store + " -q").exit_code,
      0);
  const std::string before = test::read_file(store);
  test::write_file(dir / "bad.json", "{\"objects\": [");
  const auto r =
      run_command(dplan() + " import womd " + (shared_dir_ / "womd_2af8a17d6cee3f8.json").string() +
                  " " + (dir / "bad.json").string() + " --out " + store);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("bad.json"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("unchanged"), std::string::npos) << r.output;
  EXPECT_EQ(test::read_file(store), before);
  // Importing the same scene again is refused unless --replace is given.
  const auto dup = run_command(dplan() + " import womd " + first.string() + " --out " + store);
  EXPECT_EQ(dup.exit_code, 2);
  EXPECT_NE(dup.output.find("--replace"), std::string::npos);
  EXPECT_EQ(
      run_command(dplan() + " import womd " + first.string() + " --out " + store + " --replace -q")
          .exit_code,
      0);
  // A missing input or a non-store output fail with a message and exit 2.
  EXPECT_EQ(run_command(dplan() + " import womd /nonexistent.json --out " + store).exit_code, 2);
  test::write_file(dir / "notastore.db", "hello");
  EXPECT_EQ(run_command(dplan() + " info " + (dir / "notastore.db").string()).exit_code, 2);
  EXPECT_EQ(run_command(dplan() + " info " + (dir / "missing.db").string()).exit_code, 2);
}

bool exists(const std::filesystem::path& p) {
  std::error_code ec;
  return std::filesystem::exists(p, ec);
}

// Opening the store through dplan rolls back what a killed writer left; after that the file
// must be byte for byte the store before the interrupted command.
void expect_store_as_it_was(const std::string& store, const std::string& before) {
  const auto info = run_command(dplan() + " info " + store + " --json");
  ASSERT_EQ(info.exit_code, 0) << info.output;
  // (A journal the writer had created but not yet filled may stay behind: SQLite ignores it.)
  EXPECT_EQ(test::read_file(store), before) << "the store changed";
  const auto check = run_command("sqlite3 " + store + " 'PRAGMA integrity_check'");
  if (check.exit_code == 0) {  // the sqlite3 shell is optional
    EXPECT_NE(check.output.find("ok"), std::string::npos) << check.output;
  }
}

// kill -9 in the middle of an import (right after its transaction starts writing, and later)
// leaves the store exactly as it was.
TEST(Cli, ImportKilledWithSigkillLeavesTheStoreAsItWas) {
  DPLAN_REQUIRE_SHARED_DATA("womd");
  TempDir dir;
  const auto store = (dir / "w.db").string();
  ASSERT_EQ(
      run_command(dplan() + " import womd " +
                  (shared_dir_ / "womd_2a173b334be3d32c.json").string() + " --out " + store + " -q")
          .exit_code,
      0);
  const std::string before = test::read_file(store);
  int killed = 0;
  for (const int delay_ms : {0, 300, 1500}) {
    SCOPED_TRACE(delay_ms);
    const bool k = test::kill_dplan_when(
        {"import", "womd", shared_dir_.string(), "--out", store, "--replace", "-j", "1"},
        [&] { return exists(store + "-journal"); }, std::chrono::milliseconds(delay_ms));
    killed += k ? 1 : 0;
    expect_store_as_it_was(store, before);
  }
  EXPECT_GE(killed, 1) << "the import always finished before it could be killed";
}

// kill -9 of a world build, while its SUMO workers run and while it merges into the store,
// leaves the store as it was, and the workers die with it.
TEST(Cli, WorldBuildKilledWithSigkillLeavesTheStoreAsItWas) {
  if (run_command(dplan() + " world presets").exit_code != 0) GTEST_SKIP() << "no world module";
  TempDir dir;
  const auto store = (dir / "world.db").string();
  // An existing store with one scene in it, which the build would extend.
  {
    scenario::ScenarioStore s =
        scenario::ScenarioStore::open(store, scenario::ScenarioStore::Mode::kReadWrite);
    auto tx = s.begin();
    tx.put(test::make_test_scenario("existing"));
    tx.commit();
  }
  const std::string before = test::read_file(store);
  const auto work = dir / "work";
  std::filesystem::create_directories(work);
  const std::vector<std::string> args{"world",    "build",   "--preset",   "tiny",
                                      "--splits", "bench14", "--temp-dir", work.string(),
                                      "--out",    store,     "-j",         "2"};
  auto work_dirs = [&] {
    std::vector<std::string> names;
    for (const auto& e : std::filesystem::directory_iterator(work))
      names.push_back(e.path().filename().string());
    return names;
  };
  // While the workers simulate: once the first has started writing its log.
  auto worker_started = [&] {
    std::error_code ec;
    for (auto it = std::filesystem::recursive_directory_iterator(work, ec);
         !ec && it != std::filesystem::recursive_directory_iterator(); it.increment(ec)) {
      if (it->path().filename() == "worker.log") return true;
    }
    return false;
  };
  EXPECT_TRUE(test::kill_dplan_when(args, worker_started, std::chrono::milliseconds(200)));
  expect_store_as_it_was(store, before);
  // Forked workers carry the parent's command line: none may outlive it (they get SIGKILL when
  // it dies; a second is for the kernel to deliver it, far less than a worker's simulation).
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(1);
  auto workers_alive = [&] {
    for (const auto& e : std::filesystem::directory_iterator("/proc")) {
      std::string cmdline = test::read_file(e.path() / "cmdline");  // "" when not a process
      for (char& c : cmdline) c = c == '\0' ? ' ' : c;
      if (cmdline.find("--out " + store + " ") != std::string::npos) return true;
    }
    return false;
  };
  while (workers_alive() && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_FALSE(workers_alive()) << "world workers outlived the killed build";
  // While it merges (its transaction has started writing).
  const std::vector<std::string> left = work_dirs();
  EXPECT_EQ(left.size(), 1u) << "a killed build cannot remove its work directory";
  EXPECT_TRUE(test::kill_dplan_when(
      args, [&] { return exists(store + "-journal"); }, std::chrono::milliseconds(0)));
  expect_store_as_it_was(store, before);
  // The second build removed the first one's orphaned work directory (and left its own).
  const std::vector<std::string> now = work_dirs();
  ASSERT_EQ(now.size(), 1u);
  if (!left.empty()) {
    EXPECT_NE(now[0], left[0]);
  }
}

// Strips the fields that legitimately differ between runs (timing, paths).
nlohmann::json comparable(nlohmann::json j) {
  j.erase("timing");
  return j;
}

TEST(Cli, SimulateIsIndependentOfJobsAndReportsFailures) {
  DPLAN_REQUIRE_SHARED_DATA("womd");
  TempDir dir;
  const auto store = (dir / "w.db").string();
  std::string inputs;
  for (const char* f : {"womd_2a173b334be3d32c.json", "womd_66fc2466fed9bde6.json",
                        "womd_b5f53fa2db40a6b4.json", "womd_12cb7f4d3b2daf0c.json"}) {
    inputs += " " + (shared_dir_ / f).string();
  }
  ASSERT_EQ(run_command(dplan() + " import womd" + inputs + " --out " + store + " -q").exit_code,
            0);
  for (const char* planner : {"log-replay", "idm"}) {
    SCOPED_TRACE(planner);
    const auto one = run_command(dplan() + " simulate --store " + store + " --planner " + planner +
                                 " --mode reactive -j 1 -q --out " + (dir / "j1").string());
    ASSERT_EQ(one.exit_code, 0) << one.output;
    const auto two = run_command(dplan() + " simulate --store " + store + " --planner " + planner +
                                 " --mode reactive -j 2 -q --out " + (dir / "j2").string());
    ASSERT_EQ(two.exit_code, 0) << two.output;
    const auto s1 = nlohmann::json::parse(test::read_file(dir / "j1" / "summary.json"));
    const auto s2 = nlohmann::json::parse(test::read_file(dir / "j2" / "summary.json"));
    EXPECT_EQ(comparable(s1), comparable(s2));
    EXPECT_EQ(test::read_file(dir / "j1" / "scenarios" / "2a173b334be3d32c.json"),
              test::read_file(dir / "j2" / "scenarios" / "2a173b334be3d32c.json"));
    EXPECT_EQ(s1["planner"], planner);
    EXPECT_EQ(s1["mode"], "reactive");
    EXPECT_EQ(s1["num_scenarios"], 3);
    // The 11-step scene (history only) cannot be simulated: reported, and the run goes on.
    ASSERT_EQ(s1["failed"].size(), 1U);
    EXPECT_EQ(s1["failed"][0]["id"], "66fc2466fed9bde6");
    EXPECT_NE(s1["failed"][0]["reason"].get<std::string>().find("too short"), std::string::npos);
    for (const auto& row : s1["per_scenario"]) {
      EXPECT_EQ(row["metrics"].size(), 8U);
      EXPECT_GE(row["score"].get<double>(), 0.0);
      EXPECT_LE(row["score"].get<double>(), 1.0);
    }
    const auto sc =
        nlohmann::json::parse(test::read_file(dir / "j1" / "scenarios" / "b5f53fa2db40a6b4.json"));
    EXPECT_EQ(sc["ego"].size(), 80U);  // 81 iterations of the 8 s future: 80 history samples
  }
  // The expert replayed against the log scores high; against IDM agents it may rear-end them
  // (nuPlan's log replay: about 94 non-reactive, 80 reactive on Val14).
  ASSERT_EQ(run_command(dplan() + " simulate --store " + store + " --planner log-replay -q --out " +
                        (dir / "nr").string())
                .exit_code,
            0);
  EXPECT_GT(
      nlohmann::json::parse(test::read_file(dir / "nr" / "summary.json"))["score"].get<double>(),
      90.0);
  // --record-plans adds the plans and open-loop errors; a bad planner name is a usage error.
  const auto rec = run_command(
      dplan() + " simulate --store " + store +
      " --planner constant-velocity --record-plans --scenarios 2a173b334be3d32c -q --out " +
      (dir / "rec").string());
  ASSERT_EQ(rec.exit_code, 0) << rec.output;
  const auto sc =
      nlohmann::json::parse(test::read_file(dir / "rec" / "scenarios" / "2a173b334be3d32c.json"));
  EXPECT_EQ(sc["plans"].size(), sc["ego"].size());
  const auto summary = nlohmann::json::parse(test::read_file(dir / "rec" / "summary.json"));
  EXPECT_TRUE(summary["per_scenario"][0]["open_loop"].contains("ego_ade_1s"));
  EXPECT_NE(run_command(dplan() + " simulate --store " + store + " --planner nope --out " +
                        (dir / "x").string())
                .exit_code,
            0);
  EXPECT_EQ(run_command(dplan() + " simulate --store " + store +
                        " --planner idm --scenarios missing --out " + (dir / "x").string())
                .exit_code,
            2);
}

}  // namespace
}  // namespace dplan

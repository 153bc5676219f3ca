// End-to-end: the dplan binary imports, summarises and refuses bad input without touching the
// store.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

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
  for (const char* sub : {"info", "import"}) {
    const auto r = run_command(dplan() + " " + sub + " --help");
    EXPECT_EQ(r.exit_code, 0) << sub << ": " << r.output;
    EXPECT_NE(r.output.find("Usage"), std::string::npos) << sub;
  }
  EXPECT_NE(run_command(dplan() + " --no-such-flag").exit_code, 0);
  EXPECT_NE(run_command(dplan() + " import womd").exit_code, 0);  // --out missing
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

}  // namespace
}  // namespace dplan

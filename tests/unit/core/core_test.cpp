// dplan_core: the progress line (counts, rate, ETA, resumed runs) and crash-safe file writes.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "dplan/core/atomic_file.hpp"
#include "dplan/core/error.hpp"
#include "dplan/core/progress.hpp"

namespace dplan {
namespace {

namespace fs = std::filesystem;

std::string read_all(std::FILE* f) {
  std::fflush(f);
  std::rewind(f);
  std::string s;
  char buf[4096];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) s.append(buf, n);
  return s;
}

TEST(Progress, FinalLineCountsEveryItem) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  {
    ProgressLine p("import", 10, f);
    for (int i = 0; i < 10; ++i) p.advance();
    EXPECT_EQ(p.done(), 10u);
  }  // the destructor prints the final line
  const std::string out = read_all(f);
  std::fclose(f);
  EXPECT_NE(out.find("import: 10/10 (100%)"), std::string::npos) << out;
  EXPECT_NE(out.find("elapsed"), std::string::npos) << out;
}

// A resumed training run starts at step 2,000 of 40,000: those steps were done by an earlier
// process, so they must not inflate the rate (which made the ETA far too short).
TEST(Progress, SkippedItemsCountAsDoneButNotTowardsTheRate) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  ProgressLine p("train", 40000, f);
  p.skip(2000);
  EXPECT_EQ(p.done(), 2000u);
  p.finish();
  const std::string out = read_all(f);
  std::fclose(f);
  EXPECT_NE(out.find("train: 2000/40000 (5%), 0.0/s"), std::string::npos) << out;
}

TEST(Progress, QuietPrintsNothing) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  ProgressLine p("x", 3, f);
  p.set_quiet(true);
  p.advance(3);
  p.finish();
  EXPECT_TRUE(read_all(f).empty());
  std::fclose(f);
}

TEST(Progress, Durations) {
  EXPECT_EQ(format_duration(4.2), "4.2s");
  EXPECT_EQ(format_duration(185.0), "3m05s");
  EXPECT_EQ(format_duration(3720.0), "1h02m");
}

TEST(AtomicFile, ReplacesTheTargetAndLeavesNoTemporary) {
  const fs::path dir = fs::temp_directory_path() / "dplan-core-test";
  fs::remove_all(dir);
  fs::create_directories(dir);
  write_file_atomic(dir / "a.json", "old");
  write_file_atomic(dir / "a.json", "new");
  std::ifstream in(dir / "a.json");
  std::stringstream ss;
  ss << in.rdbuf();
  EXPECT_EQ(ss.str(), "new");
  std::size_t files = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) ++files;
  EXPECT_EQ(files, 1u);
  fs::remove_all(dir);
}

TEST(AtomicFile, AMissingDirectoryIsADataErrorNamingThePath) {
  const fs::path p = fs::temp_directory_path() / "dplan-core-test-missing" / "sub" / "a.json";
  fs::remove_all(p.parent_path().parent_path());
  try {
    write_file_atomic(p, "x");
    FAIL() << "no error";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("a.json"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(p));
}

TEST(AtomicFile, SafeFileNames) { EXPECT_EQ(safe_file_name("a/b c:d.json"), "a_b_c_d.json"); }

}  // namespace
}  // namespace dplan

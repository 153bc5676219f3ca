// Replays tests/fuzz/regressions/<target>/* (inputs the fuzzers once crashed on) through the fuzz
// entry points: each must import cleanly or throw dplan::Error, never anything else.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "dplan/core/error.hpp"
#include "fuzz/fuzz_targets.hpp"

namespace fs = std::filesystem;

namespace {

std::vector<std::uint8_t> read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// What run_input() would let escape: any exception but dplan::Error.
std::string unexpected_exception(const dplan::fuzz::FuzzTarget& t,
                                 const std::vector<std::uint8_t>& bytes) {
  try {
    dplan::fuzz::run_input(t, bytes.data(), bytes.size());
  } catch (const std::exception& e) {
    return std::string("std::exception: ") + e.what();
  } catch (...) {
    return "a non-std exception";
  }
  return "";
}

}  // namespace

TEST(FuzzRegressions, EveryTargetTakesAnEmptyAndATinyInput) {
  for (const auto& t : dplan::fuzz::fuzz_targets()) {
    EXPECT_EQ(unexpected_exception(t, {}), "") << t.name << ": empty input";
    EXPECT_EQ(unexpected_exception(t, {'{', '}'}), "") << t.name << ": \"{}\"";
  }
}

TEST(FuzzRegressions, EveryRegressionInputYieldsSuccessOrDataError) {
  const fs::path root = DPLAN_FUZZ_REGRESSIONS_DIR;
  std::size_t replayed = 0;
  for (const auto& t : dplan::fuzz::fuzz_targets()) {
    const fs::path dir = root / t.name;
    if (!fs::is_directory(dir)) continue;
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(dir))
      if (e.is_regular_file()) files.push_back(e.path());
    std::sort(files.begin(), files.end());
    for (const auto& f : files) {
      EXPECT_EQ(unexpected_exception(t, read_bytes(f)), "") << t.name << ": " << f;
      ++replayed;
    }
  }
  EXPECT_GT(replayed, 0u) << "no regression inputs under " << root;
  RecordProperty("replayed", static_cast<int>(replayed));
}

// Scratch directories of fuzz processes that died (libFuzzer's _Exit skips the atexit cleanup)
// are removed by the next process; a live process's, and anything not named like one, stay.
TEST(FuzzRegressions, ScratchDirectoriesOfDeadProcessesAreRemoved) {
  const fs::path root =
      fs::temp_directory_path() / ("dplan_scratch_test." + std::to_string(::getpid()));
  fs::remove_all(root);
  fs::create_directories(root);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) ::_exit(0);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);  // reaped: the pid no longer exists
  const fs::path dead = root / ("dplan_fuzz." + std::to_string(child) + ".abc123");
  const fs::path alive = root / ("dplan_fuzz." + std::to_string(::getpid()) + ".def456");
  const fs::path old_style = root / "dplan_fuzz.Xy12Ab";
  const fs::path other = root / "unrelated";
  for (const auto& d : {dead, alive, old_style, other}) fs::create_directories(d / "sub");
  dplan::fuzz::remove_dead_scratch_dirs(root);
  EXPECT_FALSE(fs::exists(dead));
  EXPECT_TRUE(fs::exists(alive / "sub"));
  EXPECT_TRUE(fs::exists(old_style));
  EXPECT_TRUE(fs::exists(other));
  fs::remove_all(root);
}

// Shared test helpers: where the shared data lives, temporary directories, the manifest CSV
// reader and small scenario builders.
#pragma once

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "dplan/scenario/scenario.hpp"

namespace dplan::test {

/// ../shared/data (or $DPLAN_SHARED_DATA); nullopt when absent, so tests can GTEST_SKIP().
std::optional<std::filesystem::path> shared_data_dir();

/// Skips the current test when the shared data folder (or a sub-folder) is missing.
#define DPLAN_REQUIRE_SHARED_DATA(sub)                                  \
  auto shared_root_ = ::dplan::test::shared_data_dir();                 \
  if (!shared_root_ || !std::filesystem::exists(*shared_root_ / (sub))) \
    GTEST_SKIP() << "shared data folder '" << (sub) << "' not found";   \
  const std::filesystem::path shared_dir_ = *shared_root_ / (sub)

/// A fresh empty directory under the system temp dir, removed on destruction.
class TempDir {
 public:
  TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  TempDir(TempDir&&) = delete;
  TempDir& operator=(TempDir&&) = delete;
  ~TempDir();
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

/// Rows of a CSV file with a header line (RFC 4180 quoting), keyed by column name.
std::vector<std::map<std::string, std::string>> read_csv(const std::filesystem::path& path);

/// Writes `text` to `path` (creating parent directories).
void write_file(const std::filesystem::path& path, const std::string& text);
std::string read_file(const std::filesystem::path& path);

/// Path of the built dplan executable ($DPLAN_BINARY_DIR/bin/dplan).
std::filesystem::path dplan_executable();

/// Runs a shell command; returns its exit code and combined stdout+stderr.
struct CommandResult {
  int exit_code = -1;
  std::string output;
};
CommandResult run_command(const std::string& command);

/// Starts `dplan args...` with its output discarded, waits until `ready()` holds, sleeps
/// `extra_delay`, then kills it with SIGKILL (a crash, a power cut). True when it was killed;
/// false when it ended by itself first or `ready()` did not hold within two minutes.
bool kill_dplan_when(const std::vector<std::string>& args, const std::function<bool()>& ready,
                     std::chrono::milliseconds extra_delay);

/// A small but complete scenario: a straight two-lane road, a connector, an ego driving along
/// it and one other vehicle; 30 steps at 0.1 s.
scenario::Scenario make_test_scenario(const std::string& id = "test-0001");

}  // namespace dplan::test

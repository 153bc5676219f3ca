// The local rank launcher (`--nproc`): every rank gets the torchrun variables and a shared
// free port, a failing rank stops the others and its exit code comes back, and `--nproc`
// is taken out of the ranks' command lines.
#include "dplan/train/launch.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "dplan/core/error.hpp"

namespace dplan::train {
namespace {

namespace fs = std::filesystem;

TEST(Launch, EveryRankGetsTheTorchrunVariables) {
  const fs::path dir = fs::temp_directory_path() / ("dplan_launch_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  LaunchSpec spec;
  spec.nproc = 3;
  spec.executable = "/bin/sh";
  spec.args = {"-c", "echo \"$RANK $LOCAL_RANK $WORLD_SIZE $LOCAL_WORLD_SIZE $MASTER_ADDR "
                     "$MASTER_PORT\" > " + dir.string() + "/rank$RANK"};
  EXPECT_EQ(launch_local_ranks(spec), 0);
  std::string port;
  for (int r = 0; r < 3; ++r) {
    std::ifstream in(dir / ("rank" + std::to_string(r)));
    ASSERT_TRUE(in.good()) << r;
    std::string rank, local, world, local_world, addr, p;
    in >> rank >> local >> world >> local_world >> addr >> p;
    EXPECT_EQ(rank, std::to_string(r));
    EXPECT_EQ(local, std::to_string(r));
    EXPECT_EQ(world, "3");
    EXPECT_EQ(local_world, "3");
    EXPECT_EQ(addr, "127.0.0.1");
    EXPECT_GT(std::stoi(p), 0);
    if (r == 0) port = p;
    EXPECT_EQ(p, port);  // one rendezvous
  }
  fs::remove_all(dir);
}

TEST(Launch, AFailingRankStopsTheOthersAndItsCodeComesBack) {
  LaunchSpec spec;
  spec.nproc = 2;
  spec.executable = "/bin/sh";
  spec.args = {"-c", "if [ \"$RANK\" = 1 ]; then exit 3; fi; sleep 60"};
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(launch_local_ranks(spec), 3);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(30));
}

TEST(Launch, RefusesInsideAGroupAndBadCounts) {
  LaunchSpec spec;
  spec.nproc = 0;
  EXPECT_THROW(launch_local_ranks(spec), ConfigError);
  ::setenv("WORLD_SIZE", "2", 1);
  spec.nproc = 2;
  EXPECT_TRUE(in_distributed_environment());
  EXPECT_THROW(launch_local_ranks(spec), Error);
  ::unsetenv("WORLD_SIZE");
  EXPECT_FALSE(in_distributed_environment());
}

TEST(Launch, WithoutOptionDropsBothSpellings) {
  EXPECT_EQ(without_option({"train", "--nproc", "2", "--out", "r"}, "--nproc"),
            (std::vector<std::string>{"train", "--out", "r"}));
  EXPECT_EQ(without_option({"train", "--nproc=2", "--nprocs", "x"}, "--nproc"),
            (std::vector<std::string>{"train", "--nprocs", "x"}));
}

}  // namespace
}  // namespace dplan::train

// Local data-parallel ranks, the way torchrun starts them: `dplan train --nproc N` and
// `dplan bench train --nproc N` run N copies of the same command, each with RANK, LOCAL_RANK,
// WORLD_SIZE, LOCAL_WORLD_SIZE, MASTER_ADDR=127.0.0.1 and a free MASTER_PORT, which
// DistributedContext::from_environment() joins over c10d Gloo on the loopback.
//
//   LaunchSpec spec;
//   spec.nproc = 2;
//   spec.args = {"train", "--data", "world.db", "--out", "run", "--threads", "1"};
//   int rc = launch_local_ranks(spec);    // 0 when every rank exited 0
//
// A rank that fails stops the others (SIGTERM) and its exit code is returned; SIGINT or
// SIGTERM to the launcher reaches every rank. Ranks other than 0 keep their stderr but
// their stdout goes to /dev/null unless `all_stdout`.
#pragma once

#include <string>
#include <vector>

namespace dplan::train {

struct LaunchSpec {
  int nproc = 1;
  std::vector<std::string> args;              ///< the command line without argv[0]
  std::string executable = "/proc/self/exe";  ///< what each rank runs
  int master_port = 0;                        ///< 0: a free port of the loopback
  bool all_stdout = false;
};

/// Starts spec.nproc ranks and waits for all of them; returns the first non-zero exit code
/// (128 + signal for a rank killed by one), else 0. Throws dplan::Error when a rank cannot
/// be started.
int launch_local_ranks(const LaunchSpec& spec);

/// Whether this process is already a rank of a data-parallel group (WORLD_SIZE > 1).
bool in_distributed_environment();

/// `args` without `--name VALUE` and `--name=VALUE`.
std::vector<std::string> without_option(const std::vector<std::string>& args,
                                        const std::string& name);

}  // namespace dplan::train

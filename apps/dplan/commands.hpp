// Subcommand registration for the dplan CLI. Each cmd_<verb>.cpp parses its options into the
// library's config structs, calls the library and returns an exit code; main.cpp maps
// exceptions to messages and exit codes (see docs/errors.md).
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

namespace dplan::cli {

/// Exit codes shared by every subcommand.
enum ExitCode : int {
  kOk = 0,
  kFailure = 1,    ///< the work ran and failed (e.g. a test or a scenario)
  kBadInput = 2,   ///< bad data or configuration (a DataError)
  kUsage = 64,     ///< command-line misuse
  kInternal = 70,  ///< a bug: an unexpected exception
};

/// The action a subcommand runs once its options are parsed.
using Action = std::function<int()>;

/// Adds a subcommand to `app`; its callback stores what to run in `action`.
using RegisterFn = void (*)(CLI::App& app, Action& action);

/// Each cmd_<verb>.cpp registers itself with a file-scope registrar, so adding a subcommand
/// touches no shared file:
///   const CommandRegistrar kRegisterInfo(10, register_info);
/// `order` sorts the subcommands in --help.
struct CommandRegistrar {
  CommandRegistrar(int order, RegisterFn fn);
};

/// Registers every subcommand in order.
void register_all_commands(CLI::App& app, Action& action);

/// The process's command line (main() records it before parsing): `--nproc` restarts it per rank.
void set_command_line(int argc, char** argv);
const std::vector<std::string>& command_line();

/// The non-empty items of a comma-separated list ("a,,b" -> a, b).
std::vector<std::string> split_commas(const std::string& s);

/// Printed by `dplan --version`.
std::string version_text();

/// The environment variables the CLI maps onto the library's settings (the library reads none;
/// docs/errors.md): $name if set and not empty, else `fallback`.
std::string env_or(const char* name, const std::string& fallback = "");

/// The process-wide settings from the environment, before any command runs: DPLAN_GEMM caps the
/// inference kernel's instruction set (model::set_linear_kernel_isa). Throws ConfigError.
void apply_process_environment();

}  // namespace dplan::cli

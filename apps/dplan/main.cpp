// dplan: Diffusion Planner in C++ (see README.md). One subcommand per cmd_<verb>.cpp.
#include <spdlog/spdlog.h>

#include <cstdio>
#include <exception>
#include <iostream>

#include "commands.hpp"
#include "dplan/core/error.hpp"

int main(int argc, char** argv) {
  using namespace dplan::cli;
  CLI::App app{
      "dplan: Diffusion Planner (Zheng et al., ICLR 2025) in C++: import driving logs, "
      "simulate closed loop, train and plan.",
      "dplan"};
  app.require_subcommand(0, 1);
  app.set_version_flag(
      "--version", [] { return version_text(); },
      "Print version, git revision, "
      "libtorch version and BLAS in use");
  bool verbose = false;
  app.add_flag("-v,--verbose", verbose, "Debug logging");
  Action action;
  set_command_line(argc, argv);
  register_all_commands(app, action);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : kUsage;
  }
  spdlog::set_level(verbose ? spdlog::level::debug : spdlog::level::info);
  spdlog::set_pattern("%^[%l]%$ %v");
  if (!action) {
    std::cout << app.help();
    return kOk;
  }
  try {
    apply_process_environment();
    return action();
  } catch (const dplan::DataError& e) {
    std::cerr << "dplan: error: " << e.what() << '\n';
    return kBadInput;
  } catch (const dplan::Error& e) {
    std::cerr << "dplan: error: " << e.what() << '\n';
    return kFailure;
  } catch (const std::exception& e) {
    std::cerr << "dplan: internal error: " << e.what() << '\n';
    return kInternal;
  }
}

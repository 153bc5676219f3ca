#include "commands.hpp"

#include <algorithm>
#include <utility>
#include <vector>

namespace dplan::cli {

namespace {

std::vector<std::pair<int, RegisterFn>>& registry() {
  static std::vector<std::pair<int, RegisterFn>> r;
  return r;
}

}  // namespace

CommandRegistrar::CommandRegistrar(int order, RegisterFn fn) { registry().emplace_back(order, fn); }

namespace {
std::vector<std::string>& command_line_store() {
  static std::vector<std::string> args;
  return args;
}
}  // namespace

void set_command_line(int argc, char** argv) { command_line_store().assign(argv, argv + argc); }

const std::vector<std::string>& command_line() { return command_line_store(); }

void register_all_commands(CLI::App& app, Action& action) {
  auto r = registry();
  std::stable_sort(r.begin(), r.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  for (const auto& [order, fn] : r) fn(app, action);
}

}  // namespace dplan::cli

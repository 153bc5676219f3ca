#include "commands.hpp"

#include <algorithm>
#include <cstdlib>
#include <sstream>
#include <utility>
#include <vector>

#include "dplan/core/error.hpp"
#include "dplan/model/layers.hpp"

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

std::vector<std::string> split_commas(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

void register_all_commands(CLI::App& app, Action& action) {
  auto r = registry();
  std::stable_sort(r.begin(), r.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  for (const auto& [order, fn] : r) fn(app, action);
}

std::string env_or(const char* name, const std::string& fallback) {
  const char* v = std::getenv(name);
  return v != nullptr && *v != '\0' ? std::string(v) : fallback;
}

void apply_process_environment() {
  if (const std::string gemm = env_or("DPLAN_GEMM"); !gemm.empty()) {
    try {
      model::set_linear_kernel_isa(gemm);
    } catch (const ConfigError& e) {
      throw ConfigError("environment", "DPLAN_GEMM", e.message());
    }
  }
}

}  // namespace dplan::cli

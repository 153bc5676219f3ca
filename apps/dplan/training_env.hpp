// What the training commands (train, bench train, aggregate) share: `--nproc`, and their
// environment variables mapped onto the library's settings (the library reads none of these):
//   DPLAN_FUSED=off         the fused training kernels off (plain ATen ops, the same masks)
//   DPLAN_DROPOUT_SALT=K    another stream of dropout masks (default 0)
//   DPLAN_CPU_CACHE_MB=N    the training buffer cache's cap in MiB (0: off; default: half the RAM)
//   DPLAN_DIST_TIMEOUT_S=S  distributed runs: seconds before a stuck collective fails (300)
#pragma once

#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include "commands.hpp"
#include "dplan/core/error.hpp"
#include "dplan/model/layers.hpp"
#include "dplan/train/launch.hpp"
#include "dplan/train/trainer.hpp"

namespace dplan::cli {

inline std::int64_t env_integer(const char* name, const char* value) {
  try {
    std::size_t used = 0;
    const long long v = std::stoll(value, &used);
    if (used != std::string(value).size() || v < 0) throw std::invalid_argument(name);
    return v;
  } catch (const std::exception&) {
    throw ConfigError("environment", name,
                      std::string("must be a non-negative integer, got '") + value + "'");
  }
}

inline void apply_training_environment() {
  if (const char* v = std::getenv("DPLAN_FUSED"); v != nullptr && *v != '\0') {
    const std::string s = v;
    if (s == "off" || s == "0") {
      model::set_fused_training_kernels(false);
    } else if (s == "on" || s == "1") {
      model::set_fused_training_kernels(true);
    } else {
      throw ConfigError("environment", "DPLAN_FUSED", "must be on or off, got '" + s + "'");
    }
  }
  if (const char* v = std::getenv("DPLAN_DROPOUT_SALT"); v != nullptr && *v != '\0')
    model::set_dropout_stream(static_cast<std::uint64_t>(env_integer("DPLAN_DROPOUT_SALT", v)));
  if (const char* v = std::getenv("DPLAN_CPU_CACHE_MB"); v != nullptr && *v != '\0')
    train::set_cpu_cache_limit_mb(env_integer("DPLAN_CPU_CACHE_MB", v));
}

/// TrainHooks::dist_timeout_s from DPLAN_DIST_TIMEOUT_S (unchanged when it is not set).
inline void apply_dist_timeout(train::TrainHooks& hooks) {
  const char* v = std::getenv("DPLAN_DIST_TIMEOUT_S");
  if (v == nullptr || *v == '\0') return;
  char* end = nullptr;
  const double s = std::strtod(v, &end);
  if (end == v || *end != '\0' || !(s > 0.0))
    throw ConfigError("environment", "DPLAN_DIST_TIMEOUT_S",
                      std::string("must be a positive number of seconds, got '") + v + "'");
  hooks.dist_timeout_s = s;
}

/// torchrun's job for `--nproc N`: N ranks of this same command line without `--nproc`, plus
/// `extra` arguments; returns the launcher's exit code.
inline int relaunch_as_ranks(int nproc, const std::vector<std::string>& extra = {}) {
  train::LaunchSpec spec;
  spec.nproc = nproc;
  const auto& all = command_line();
  spec.args = train::without_option({all.begin() + 1, all.end()}, "--nproc");
  spec.args.insert(spec.args.end(), extra.begin(), extra.end());
  return train::launch_local_ranks(spec);
}

}  // namespace dplan::cli

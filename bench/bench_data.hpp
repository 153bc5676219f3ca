// Where the benchmarks find real scenes: $DPLAN_SHARED_DATA or the path configured at build time.
#pragma once

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <vector>

namespace dplan::bench {

inline std::filesystem::path shared_data() {
  if (const char* env = std::getenv("DPLAN_SHARED_DATA")) return env;
  return DPLAN_SHARED_DATA;
}

inline std::vector<std::filesystem::path> files_in(const std::filesystem::path& dir,
                                                   const char* ext) {
  std::vector<std::filesystem::path> out;
  std::error_code ec;
  if (!std::filesystem::exists(dir, ec)) return out;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() == ext) out.push_back(e.path());
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace dplan::bench

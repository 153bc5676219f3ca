// SplitMix64's finaliser and a uniform draw from it: platform-independent coins for the
// aggregation rounds (which scenarios, who drives a segment, perturbations).
#pragma once

#include <cstdint>

namespace dplan::aggregate::detail {

inline std::uint64_t mix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

/// Uniform in [0, 1) from (seed, a).
inline double uniform(std::uint64_t seed, std::uint64_t a) {
  return static_cast<double>(mix64(mix64(seed) ^ a) >> 11) * 0x1.0p-53;
}
/// Uniform in [0, 1) from (seed, a, b).
inline double uniform(std::uint64_t seed, std::uint64_t a, std::uint64_t b) {
  return static_cast<double>(mix64(mix64(mix64(seed) ^ a) ^ b) >> 11) * 0x1.0p-53;
}

}  // namespace dplan::aggregate::detail

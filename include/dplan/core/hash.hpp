// Small, fully specified hashes for seeds (the same values on every platform): SplitMix64 and
// FNV-1a. The world's generator and the aggregation rounds draw from them.
//
//   std::uint64_t state = seed;  std::uint64_t a = splitmix64(state), b = splitmix64(state);
//   std::uint64_t h = mix64(seed ^ fnv1a("scenario-id"));
#pragma once

#include <cstdint>
#include <string_view>

namespace dplan {

/// One step of SplitMix64: advances `state` and returns its next output.
inline std::uint64_t splitmix64(std::uint64_t& state) {
  std::uint64_t z = (state += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

/// SplitMix64's output for the state `x` (a stateless mix of one value).
inline std::uint64_t mix64(std::uint64_t x) { return splitmix64(x); }

/// FNV-1a of a string.
inline std::uint64_t fnv1a(std::string_view s) {
  std::uint64_t h = 1469598103934665603ULL;
  for (unsigned char c : s) {
    h ^= c;
    h *= 1099511628211ULL;
  }
  return h;
}

}  // namespace dplan

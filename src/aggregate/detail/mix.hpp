// Uniform draws from SplitMix64 (dplan/core/hash.hpp): platform-independent coins for the
// aggregation rounds (which scenarios, who drives a segment, perturbations).
#pragma once

#include <cstdint>

#include "dplan/core/hash.hpp"

namespace dplan::aggregate::detail {

using dplan::mix64;

/// Uniform in [0, 1) from (seed, a).
inline double uniform(std::uint64_t seed, std::uint64_t a) {
  return static_cast<double>(mix64(mix64(seed) ^ a) >> 11) * 0x1.0p-53;
}
/// Uniform in [0, 1) from (seed, a, b).
inline double uniform(std::uint64_t seed, std::uint64_t a, std::uint64_t b) {
  return static_cast<double>(mix64(mix64(mix64(seed) ^ a) ^ b) >> 11) * 0x1.0p-53;
}

}  // namespace dplan::aggregate::detail

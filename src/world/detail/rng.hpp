// A small, fully specified random generator (xoshiro256** seeded by splitmix64) with its own
// distributions, so that a world build gives the same demand on every platform and standard
// library (std::*_distribution is implementation-defined). Private to dplan_world.
#pragma once

#include <cmath>
#include <cstdint>
#include <string_view>

#include "dplan/core/hash.hpp"

namespace dplan::world::detail {

using dplan::splitmix64;

/// FNV-1a of a string, for deriving seeds from names.
inline std::uint64_t hash_name(std::string_view s) { return fnv1a(s); }

/// Combines seeds (order matters).
inline std::uint64_t mix_seed(std::uint64_t a, std::uint64_t b) {
  std::uint64_t x = a ^ (b + 0x9E3779B97F4A7C15ULL + (a << 6) + (a >> 2));
  return splitmix64(x);
}

class Rng {
 public:
  explicit Rng(std::uint64_t seed) {
    std::uint64_t x = seed;
    for (auto& v : s_) v = splitmix64(x);
  }
  std::uint64_t next() {
    const std::uint64_t result = rotl(s_[1] * 5, 7) * 9;
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }
  /// Uniform in [0, 1).
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  /// Uniform integer in [0, n).
  std::uint64_t below(std::uint64_t n) { return n == 0 ? 0 : next() % n; }
  bool chance(double p) { return uniform() < p; }
  /// Standard normal (Box-Muller, no caching).
  double normal() {
    double u = uniform();
    while (u <= 1e-300) u = uniform();
    const double v = uniform();
    return std::sqrt(-2.0 * std::log(u)) * std::cos(6.283185307179586 * v);
  }
  /// Poisson by inversion (small means).
  int poisson(double mean) {
    if (mean <= 0.0) return 0;
    const double l = std::exp(-mean);
    int k = 0;
    double p = uniform();
    while (p > l && k < 1000) {
      p *= uniform();
      ++k;
    }
    return k;
  }

 private:
  static std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  std::uint64_t s_[4];
};

}  // namespace dplan::world::detail

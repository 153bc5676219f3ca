// The nuPlan importer's shared names, constants and small helpers (src/io/nuplan/: log_db
// reads the log, gpkg_map the map, map_locator finds it, assembly crops it for a scenario,
// importer.cpp puts the scenarios together; the file comment of importer.cpp says what is read).
#pragma once

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <tuple>
#include <unordered_map>
#include <unordered_set>

#include "dplan/core/error.hpp"
#include "dplan/io/importer.hpp"

namespace dplan::io::nuplan {

using geometry::Polygon;
using geometry::Polyline;
using geometry::Vec2;
using scenario::ElementId;
using scenario::kNoId;
using scenario::Scenario;

namespace fs = std::filesystem;

constexpr double kExtractionOffsetS = -3.0;  // nuPlan extracts every scenario type 3 s early
constexpr std::size_t kSubsample = 2;        // lidar_pc at 20 Hz -> scenario steps at 10 Hz
constexpr double kStepS = 0.1;
constexpr double kNearbyTagS = 0.5;   // tags this close to a scenario's first tag join it
constexpr double kMapMarginM = 50.0;  // read the map this much beyond the crop radius
constexpr double kPathSampleM = 5.0;  // ego path sampling for the crop distance

using Fid = std::int64_t;

inline std::string hex(const std::string& bytes) {
  static const char* digits = "0123456789abcdef";
  std::string out;
  out.reserve(2 * bytes.size());
  for (unsigned char c : bytes) {
    out += digits[c >> 4];
    out += digits[c & 15];
  }
  return out;
}

// Ids separated by commas and/or white space (nuPlan writes both); nullopt when a token is
// not an integer.
inline std::optional<std::vector<Fid>> parse_id_list(const std::string& s) {
  std::vector<Fid> out;
  std::size_t k = 0;
  while (k < s.size()) {
    while (k < s.size() && (s[k] == ',' || std::isspace(static_cast<unsigned char>(s[k])))) ++k;
    std::size_t e = k;
    while (e < s.size() && s[e] != ',' && !std::isspace(static_cast<unsigned char>(s[e]))) ++e;
    if (e > k) {
      Fid v = 0;
      const auto [p, ec] = std::from_chars(s.data() + k, s.data() + e, v);
      if (ec != std::errc() || p != s.data() + e) return std::nullopt;
      out.push_back(v);
    }
    k = e;
  }
  return out;
}

inline double quaternion_yaw(double qw, double qx, double qy, double qz) {
  // Scale-invariant, so unnormalised quaternions give the same yaw as pyquaternion's.
  return std::atan2(2.0 * (qw * qz + qx * qy), qw * qw + qx * qx - qy * qy - qz * qz);
}

}  // namespace dplan::io::nuplan

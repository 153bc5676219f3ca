#include "dplan/viz/color.hpp"

#include <fmt/format.h>

#include <cctype>

#include "dplan/core/error.hpp"

namespace dplan::viz {

namespace {

int hex_digit(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  const char l = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (l >= 'a' && l <= 'f') return l - 'a' + 10;
  return -1;
}

// Okabe-Ito's colour-blind-safe set, after the paper's plan and ground-truth colours.
constexpr Rgb kSeries[] = {
    colors::kPlan,        {0xE6, 0x9F, 0x00}, colors::kPrediction, colors::kHistory,
    colors::kGroundTruth, {0x00, 0x72, 0xB2}, {0xCC, 0x79, 0xA7},  {0x56, 0x3D, 0x1E},
    {0x00, 0x9E, 0x73},   {0x44, 0x44, 0x44},
};

}  // namespace

Rgb parse_hex(const std::string& hex) {
  const std::size_t start = !hex.empty() && hex[0] == '#' ? 1 : 0;
  if (hex.size() != start + 6) throw Error("colour '" + hex + "': expected #rrggbb");
  std::uint8_t v[3];
  for (int i = 0; i < 3; ++i) {
    const int hi = hex_digit(hex[start + 2 * static_cast<std::size_t>(i)]);
    const int lo = hex_digit(hex[start + 2 * static_cast<std::size_t>(i) + 1]);
    if (hi < 0 || lo < 0) throw Error("colour '" + hex + "': expected #rrggbb");
    v[i] = static_cast<std::uint8_t>(16 * hi + lo);
  }
  return {v[0], v[1], v[2]};
}

std::string to_hex(Rgb c) { return fmt::format("#{:02x}{:02x}{:02x}", c.r, c.g, c.b); }

Rgb category_color(scenario::AgentCategory c) {
  switch (c) {
    case scenario::AgentCategory::kVehicle:
      return colors::kVehicle;
    case scenario::AgentCategory::kPedestrian:
      return colors::kPedestrian;
    case scenario::AgentCategory::kBicycle:
      return colors::kBicycle;
    case scenario::AgentCategory::kTrafficCone:
    case scenario::AgentCategory::kBarrier:
    case scenario::AgentCategory::kConstructionSign:
    case scenario::AgentCategory::kGenericObject:
      return colors::kStaticObject;
  }
  return colors::kVehicle;
}

Rgb light_color(scenario::TrafficLightState s) {
  switch (s) {
    case scenario::TrafficLightState::kGreen:
      return colors::kLightGreen;
    case scenario::TrafficLightState::kYellow:
      return colors::kLightYellow;
    case scenario::TrafficLightState::kRed:
      return colors::kLightRed;
    case scenario::TrafficLightState::kUnknown:
      return colors::kLaneLine;
  }
  return colors::kLaneLine;
}

Rgb series_color(std::size_t i) { return kSeries[i % (sizeof(kSeries) / sizeof(kSeries[0]))]; }

const std::vector<Rgb>& named_colors() {
  static const std::vector<Rgb> all = [] {
    std::vector<Rgb> v = {
        colors::kPlan,       colors::kPrediction, colors::kGroundTruth,  colors::kHistory,
        colors::kCandidate,  colors::kBackground, colors::kDrivable,     colors::kIntersection,
        colors::kLaneLine,   colors::kRoadEdge,   colors::kPaintYellow,  colors::kCrosswalk,
        colors::kStopLine,   colors::kRoute,      colors::kLightGreen,   colors::kLightYellow,
        colors::kLightRed,   colors::kGoal,       colors::kEgo,          colors::kVehicle,
        colors::kPedestrian, colors::kBicycle,    colors::kStaticObject, colors::kOutline,
        colors::kText,       colors::kTextMuted,  colors::kGrid,         colors::kPanel,
    };
    for (const Rgb& c : kSeries) v.push_back(c);
    std::vector<Rgb> unique;
    for (const Rgb& c : v) {
      bool seen = false;
      for (const Rgb& u : unique) seen = seen || u == c;
      if (!seen) unique.push_back(c);
    }
    return unique;
  }();
  return all;
}

}  // namespace dplan::viz

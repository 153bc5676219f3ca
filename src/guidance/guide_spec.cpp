#include "dplan/guidance/guide_spec.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <set>

#include "dplan/core/error.hpp"
#include "dplan/guidance/energies.hpp"

namespace dplan::guidance {

namespace {

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t");
  return s.substr(b, e - b + 1);
}

std::string join(const std::vector<std::string>& v) {
  std::string out;
  for (const auto& s : v) out += (out.empty() ? "" : ", ") + s;
  return out;
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (true) {
    const auto pos = s.find(sep, start);
    out.push_back(s.substr(start, pos == std::string::npos ? std::string::npos : pos - start));
    if (pos == std::string::npos) break;
    start = pos + 1;
  }
  return out;
}

double number(const std::string& value, const std::string& origin, const std::string& field) {
  const std::string v = trim(value);
  if (v.empty()) throw ConfigError(origin, field, "needs a value");
  errno = 0;
  char* end = nullptr;
  const double x = std::strtod(v.c_str(), &end);
  if (end != v.c_str() + v.size() || errno == ERANGE || !std::isfinite(x)) {
    throw ConfigError(origin, field, "'" + v + "' is not a finite number");
  }
  return x;
}

const std::vector<std::string> common_keys{"weight", "t_min", "t_max", "mode"};

}  // namespace

const char* to_string(GuidanceMode mode) {
  return mode == GuidanceMode::kThroughNetwork ? "network" : "x0";
}

GuidanceMode parse_mode(const std::string& text, const std::string& origin,
                        const std::string& field) {
  const std::string t = trim(text);
  if (t == "network" || t == "dps" || t == "through-network") return GuidanceMode::kThroughNetwork;
  if (t == "x0" || t == "straight-through") return GuidanceMode::kStraightThrough;
  throw ConfigError(origin, field, "'" + t + "' is not a mode (network or x0)");
}

const std::vector<std::string>& energy_names() {
  static const std::vector<std::string> names{"collision", "collision-official", "speed", "comfort",
                                              "drivable"};
  return names;
}

std::vector<std::string> energy_keys(const std::string& name) {
  if (name == "collision")
    return {"r", "inflation", "ego_length", "ego_width", "ego_rear_axle_to_center"};
  if (name == "collision-official") return {"inflation", "clip_distance", "surrogate_scale"};
  if (name == "speed") return {"v_low", "v_high", "profile", "accel", "jerk", "motion"};
  if (name == "comfort")
    return {"j_max",     "a_lat_max",        "lat_weight", "a_lon_min",
            "a_lon_max", "lon_accel_weight", "motion"};
  if (name == "drivable")
    return {"omega_d", "cap", "resolution", "ego_length", "ego_width", "ego_rear_axle_to_center"};
  return {};
}

GuideSpec parse_guide_spec(const std::string& text) {
  const std::string origin = "--guide '" + text + "'";
  GuideSpec spec;
  spec.text = text;
  const auto items = split(text, ',');
  const auto head = split(items[0], ':');
  if (head.size() > 2)
    throw ConfigError(origin, "weight", "expected name[:weight], got '" + items[0] + "'");
  spec.name = trim(head[0]);
  const auto& names = energy_names();
  if (spec.name.empty()) throw ConfigError(origin, "name", "missing (known: " + join(names) + ")");
  if (std::find(names.begin(), names.end(), spec.name) == names.end()) {
    throw ConfigError(origin, "name",
                      "unknown energy '" + spec.name + "' (known: " + join(names) + ")");
  }
  // The official variant's own defaults (spec section 4): s = 0.5, x0, 0.005 < t < 0.1.
  if (spec.name == "collision-official") {
    spec.weight = 0.5;
    spec.t_min = 0.005;
    spec.t_max = 0.1;
    spec.mode = GuidanceMode::kStraightThrough;
  }
  // Default weights (and a mode) per energy, calibrated on the shipped model (docs/guidance.md):
  // the energies have different units and scales. The comfort energy and the speed profile move
  // the plan along their Gauss-Newton steps, min(1, weight * scale * sigma^2 / alpha) of it:
  // 1e4 takes the whole step at every evaluation of the default window down to t = 0.001
  // (through the network the denoiser undoes it). The mean-speed energy (speed, profile=0)
  // acts through the mean over 80 points and needs the straight-through estimator too; its
  // weight (1000) is set below, once the keys are read.
  if (spec.name == "speed" || spec.name == "comfort") {
    spec.weight = 1e4;
    spec.mode = GuidanceMode::kStraightThrough;
  }
  std::set<std::string> seen;
  if (head.size() == 2) {
    spec.weight = number(head[1], origin, "weight");
    seen.insert("weight");
  }
  const auto keys = energy_keys(spec.name);
  for (std::size_t i = 1; i < items.size(); ++i) {
    const std::string item = trim(items[i]);
    if (item.empty())
      throw ConfigError(origin, "item " + std::to_string(i), "is empty (stray comma?)");
    const auto eq = item.find('=');
    if (eq == std::string::npos) {
      throw ConfigError(origin, item,
                        "expected key=value (keys: " + join(keys) + ", " + join(common_keys) + ")");
    }
    const std::string key = trim(item.substr(0, eq)), value = item.substr(eq + 1);
    if (!seen.insert(key).second) throw ConfigError(origin, key, "is given twice");
    if (key == "weight") {
      spec.weight = number(value, origin, key);
    } else if (key == "t_min") {
      spec.t_min = number(value, origin, key);
    } else if (key == "t_max") {
      spec.t_max = number(value, origin, key);
    } else if (key == "mode") {
      spec.mode = parse_mode(value, origin, key);
    } else if (std::find(keys.begin(), keys.end(), key) != keys.end()) {
      spec.params[key] = number(value, origin, key);
    } else {
      throw ConfigError(origin, key,
                        "unknown key for '" + spec.name + "' (keys: " + join(keys) + ", " +
                            join(common_keys) + ")");
    }
  }
  if (spec.name == "speed" && !seen.count("weight") && spec.params.count("profile") &&
      spec.params.at("profile") == 0.0)
    spec.weight = 1000.0;
  if (!(spec.weight >= 0.0)) throw ConfigError(origin, "weight", "must be >= 0");
  if (spec.t_min && !(*spec.t_min >= 0.0 && *spec.t_min < 1.0))
    throw ConfigError(origin, "t_min", "must be in [0, 1)");
  if (spec.t_max && !(*spec.t_max > 0.0 && *spec.t_max <= 1.0))
    throw ConfigError(origin, "t_max", "must be in (0, 1]");
  if (spec.t_min && spec.t_max && !(*spec.t_min < *spec.t_max))
    throw ConfigError(origin, "t_max", "must be greater than t_min");
  // Build the energy once so that bad parameter values fail here, naming the spec.
  (void)make_energy(spec);
  return spec;
}

std::unique_ptr<Energy> make_energy(const GuideSpec& spec) {
  auto get = [&](const char* key, double fallback) {
    const auto it = spec.params.find(key);
    return it == spec.params.end() ? fallback : it->second;
  };
  auto ego_shape = [&](EgoShape e) {
    e.length_m = get("ego_length", e.length_m);
    e.width_m = get("ego_width", e.width_m);
    e.rear_axle_to_center_m = get("ego_rear_axle_to_center", e.rear_axle_to_center_m);
    return e;
  };
  auto flag = [&](const char* energy, const char* key, bool fallback) {
    const double v = get(key, fallback ? 1.0 : 0.0);
    if (v != 0.0 && v != 1.0) throw ConfigError(energy, key, "must be 0 or 1");
    return v == 1.0;
  };
  const std::string origin = "--guide '" + spec.text + "'";
  try {
    if (spec.name == "collision") {
      CollisionConfig c;
      c.r_m = get("r", c.r_m);
      c.inflation_m = get("inflation", c.inflation_m);
      c.ego = ego_shape(c.ego);
      return std::make_unique<CollisionEnergy>(c);
    }
    if (spec.name == "collision-official") {
      OfficialCollisionConfig c;
      c.inflation_m = get("inflation", c.inflation_m);
      c.clip_distance_m = get("clip_distance", c.clip_distance_m);
      c.surrogate_scale = get("surrogate_scale", c.surrogate_scale);
      return std::make_unique<OfficialCollisionEnergy>(c);
    }
    if (spec.name == "speed") {
      SpeedConfig c;
      c.v_low_mps = get("v_low", c.v_low_mps);
      c.v_high_mps = get("v_high", c.v_high_mps);
      c.profile = flag("speed", "profile", c.profile);
      c.accel_mps2 = get("accel", c.accel_mps2);
      c.jerk_mps3 = get("jerk", c.jerk_mps3);
      c.use_ego_motion = flag("speed", "motion", c.use_ego_motion);
      return std::make_unique<SpeedEnergy>(c);
    }
    if (spec.name == "comfort") {
      ComfortConfig c;
      c.j_max_mps3 = get("j_max", c.j_max_mps3);
      c.a_lat_max_mps2 = get("a_lat_max", c.a_lat_max_mps2);
      c.lat_weight = get("lat_weight", c.lat_weight);
      c.a_lon_min_mps2 = get("a_lon_min", c.a_lon_min_mps2);
      c.a_lon_max_mps2 = get("a_lon_max", c.a_lon_max_mps2);
      c.lon_accel_weight = get("lon_accel_weight", c.lon_accel_weight);
      c.use_ego_motion = flag("comfort", "motion", c.use_ego_motion);
      return std::make_unique<ComfortEnergy>(c);
    }
    if (spec.name == "drivable") {
      DrivableConfig c;
      c.omega_d = get("omega_d", c.omega_d);
      c.cap = get("cap", c.cap);
      c.ego = ego_shape(c.ego);
      const double res = get("resolution", c.grid.resolution_m);
      if (!(res >= 0.05 && res <= 5.0))
        throw ConfigError("drivable", "resolution", "must be in [0.05, 5] m");
      const double x_span = static_cast<double>(c.grid.width - 1) * c.grid.resolution_m;
      const double y_span = static_cast<double>(c.grid.height - 1) * c.grid.resolution_m;
      c.grid.resolution_m = res;
      c.grid.width = static_cast<std::int64_t>(std::ceil(x_span / res)) + 1;
      c.grid.height = static_cast<std::int64_t>(std::ceil(y_span / res)) + 1;
      return std::make_unique<DrivableEnergy>(c);
    }
  } catch (const ConfigError& e) {
    // Re-issue with the spec as the origin; the energy's field names the parameter.
    throw ConfigError(origin, e.field(), e.message());
  }
  throw ConfigError(origin, "name",
                    "unknown energy '" + spec.name + "' (known: " + join(energy_names()) + ")");
}

}  // namespace dplan::guidance

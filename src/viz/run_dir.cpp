#include "dplan/viz/run_dir.hpp"

#include <fmt/format.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "dplan/core/atomic_file.hpp"
#include "dplan/core/error.hpp"
#include "dplan/sim/observation.hpp"

namespace dplan::viz {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

json read_json(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw DataError(file.string(), "", "cannot be opened");
  std::stringstream ss;
  ss << in.rdbuf();
  try {
    return json::parse(ss.str());
  } catch (const json::exception& e) {
    throw DataError(file.string(), "", std::string("not valid JSON: ") + e.what());
  }
}

// Typed field access that names the file and the field on failure.
template <typename T>
T get(const json& j, const char* key, const fs::path& file, const std::string& where) {
  const std::string field = where.empty() ? key : where + "." + key;
  if (!j.is_object() || !j.contains(key)) throw DataError(file.string(), field, "missing");
  try {
    return j.at(key).get<T>();
  } catch (const json::exception& e) {
    throw DataError(file.string(), field, std::string("wrong type: ") + e.what());
  }
}

template <typename T>
T get_or(const json& j, const char* key, T fallback) {
  if (!j.is_object() || !j.contains(key) || j.at(key).is_null()) return fallback;
  try {
    return j.at(key).get<T>();
  } catch (const json::exception&) {
    return fallback;
  }
}

sim::PlanStatus parse_status(const std::string& s) {
  if (s == "fallback") return sim::PlanStatus::kFallback;
  if (s == "failed") return sim::PlanStatus::kFailed;
  return sim::PlanStatus::kOk;
}

// The run records the vehicle's name and size; rebuild the rest from the scenario's or a known
// vehicle, or with the Pacifica's proportions.
scenario::VehicleParameters vehicle_from(const json& v, const scenario::Scenario& sc) {
  const auto name = get_or<std::string>(v, "name", "");
  const auto length = get_or<double>(v, "length_m", 0.0);
  const auto width = get_or<double>(v, "width_m", 0.0);
  auto same = [&](const scenario::VehicleParameters& p) {
    return std::abs(p.length_m - length) < 1e-6 && std::abs(p.width_m - width) < 1e-6;
  };
  if (same(sc.ego.vehicle)) return sc.ego.vehicle;
  for (const auto& p :
       {scenario::VehicleParameters::pacifica(), scenario::VehicleParameters::delivery_vehicle()}) {
    if (p.name == name && same(p)) return p;
  }
  scenario::VehicleParameters p;
  if (length > 0.0 && width > 0.0) {
    p.name = name;
    p.length_m = length;
    p.width_m = width;
    p.wheelbase_m = get_or<double>(v, "wheelbase_m", 0.597 * length);
    p.rear_axle_to_rear_m = 0.218 * length;
    p.rear_axle_to_front_m = length - p.rear_axle_to_rear_m;
  }
  return p;
}

}  // namespace

std::string RunSummary::label() const {
  std::string extra = mode;
  if (!guidance.empty()) extra += (extra.empty() ? "guided: " : ", guided: ") + guidance;
  return extra.empty() ? planner : planner + " (" + extra + ")";
}

fs::path run_scenario_file(const fs::path& dir, const std::string& id) {
  return dir / "scenarios" / (safe_file_name(id) + ".json");
}

fs::path run_gif_file(const fs::path& dir, const std::string& id) {
  return dir / "render" / (safe_file_name(id) + ".gif");
}

RunSummary read_run_summary(const fs::path& dir) {
  const fs::path file = dir / "summary.json";
  if (!fs::exists(file))
    throw DataError(file.string(), "", "not found (is this a `dplan simulate --out` directory?)");
  const json j = read_json(file);
  RunSummary r;
  r.dir = dir;
  r.planner = get<std::string>(j, "planner", file, "");
  r.mode = get_or<std::string>(j, "mode", "");
  r.store = get_or<std::string>(j, "store", "");
  if (j.contains("guidance") && j["guidance"].is_object()) {
    const json& g = j["guidance"];
    std::string guide;
    if (g.contains("guide") && g["guide"].is_array()) {
      for (const auto& e : g["guide"])
        if (e.is_string()) guide += (guide.empty() ? "" : "+") + e.get<std::string>();
    } else {
      guide = get_or<std::string>(g, "guide", "");
    }
    const auto scale = get_or<double>(g, "scale", 1.0);
    r.guidance = scale == 1.0 ? guide : fmt::format("{} x{:g}", guide, scale);
  }
  r.cls = get<double>(j, "score", file, "");
  r.num_scenarios = get_or<std::size_t>(j, "num_scenarios", 0);
  r.num_failed = get_or<std::size_t>(j, "num_failed", 0);
  if (j.contains("metrics") && j["metrics"].is_object()) {
    for (const auto& [k, v] : j["metrics"].items())
      if (v.is_number()) r.metric_means[k] = v.get<double>();
  }
  if (j.contains("by_type") && j["by_type"].is_object()) {
    for (const auto& [k, v] : j["by_type"].items())
      r.by_type[k] = {get_or<double>(v, "score", 0.0), get_or<std::size_t>(v, "count", 0)};
  }
  const json per = j.contains("per_scenario") ? j["per_scenario"] : json::array();
  if (!per.is_array()) throw DataError(file.string(), "per_scenario", "not an array");
  for (std::size_t i = 0; i < per.size(); ++i) {
    const std::string where = fmt::format("per_scenario[{}]", i);
    RunScenarioRow row;
    row.id = get<std::string>(per[i], "id", file, where);
    row.score = get<double>(per[i], "score", file, where);
    row.tags = get_or<std::vector<std::string>>(per[i], "tags", {});
    if (per[i].contains("metrics") && per[i]["metrics"].is_object()) {
      for (const auto& [k, v] : per[i]["metrics"].items())
        row.metrics[k] = v.is_number() ? std::optional<double>(v.get<double>()) : std::nullopt;
    }
    r.per_scenario.push_back(std::move(row));
  }
  if (j.contains("failed") && j["failed"].is_array()) {
    for (const auto& f : j["failed"])
      r.failed.push_back({get_or<std::string>(f, "id", ""), get_or<std::string>(f, "reason", "")});
  }
  return r;
}

RunHistory read_run_history(const fs::path& dir, const std::string& id,
                            const scenario::Scenario& sc) {
  const fs::path file = run_scenario_file(dir, id);
  const json j = read_json(file);
  RunHistory out;
  sim::SimulationHistory& h = out.history;
  h.scenario_id = id;
  h.mode = sim::parse_observation_mode(get_or<std::string>(j, "mode", "non-reactive"));
  h.start_step = get<std::size_t>(j, "start_step", file, "");
  if (h.start_step >= sc.num_steps())
    throw DataError(
        file.string(), "start_step",
        fmt::format("{} is beyond the scenario's {} steps", h.start_step, sc.num_steps()));
  h.vehicle = vehicle_from(j.value("vehicle", json::object()), sc);
  const json ego = j.contains("ego") ? j["ego"] : json::array();
  if (!ego.is_array() || ego.empty()) throw DataError(file.string(), "ego", "missing or empty");
  const std::int64_t t0 = sc.timestamps_us[h.start_step];
  for (std::size_t i = 0; i < ego.size(); ++i) {
    const std::string where = fmt::format("ego[{}]", i);
    sim::EgoDynamicState s;
    const std::size_t step = h.start_step + i;
    s.time_us = step < sc.num_steps()
                    ? sc.timestamps_us[step]
                    : t0 + static_cast<std::int64_t>(get<double>(ego[i], "t", file, where) * 1e6);
    s.rear_axle = {get<double>(ego[i], "x", file, where), get<double>(ego[i], "y", file, where),
                   get<double>(ego[i], "heading", file, where)};
    s.v_lon = get_or<double>(ego[i], "v", 0.0);
    s.a_lon = get_or<double>(ego[i], "a", 0.0);
    s.steering_angle = get_or<double>(ego[i], "steering", 0.0);
    h.ego.push_back(s);
    h.plan_status.push_back(parse_status(get_or<std::string>(ego[i], "plan_status", "ok")));
    if (step < sc.num_steps()) {
      h.observations.push_back(sim::log_detections(sc, step));
      h.traffic_lights.push_back(sim::log_traffic_lights(sc, step));
    }
  }
  for (std::size_t k = h.start_step; k < sc.num_steps() && k <= h.start_step + ego.size(); ++k) {
    if (k < sc.ego.states.size() && sc.ego.states[k].valid)
      h.expert.push_back(sim::EgoDynamicState::from_log(sc.ego.states[k], sc.timestamps_us[k]));
  }
  if (j.contains("plans") && j["plans"].is_array()) {
    const json& plans = j["plans"];
    for (std::size_t i = 0; i < plans.size(); ++i) {
      sim::PlannerOutput p;
      p.status = parse_status(get_or<std::string>(plans[i], "status", "ok"));
      std::vector<sim::EgoDynamicState> states;
      const json poses = plans[i].value("poses", json::array());
      for (std::size_t k = 0; k < poses.size(); ++k) {
        const json& q = poses[k];
        if (!q.is_array() || q.size() < 4 || !q[0].is_number() || !q[1].is_number() ||
            !q[2].is_number() || !q[3].is_number())
          throw DataError(file.string(), fmt::format("plans[{}].poses[{}]", i, k),
                          "expected [t, x, y, heading]");
        sim::EgoDynamicState s;
        s.time_us = t0 + static_cast<std::int64_t>(std::llround(q[0].get<double>() * 1e6));
        s.rear_axle = {q[1].get<double>(), q[2].get<double>(), q[3].get<double>()};
        states.push_back(s);
      }
      try {
        if (!states.empty()) p.trajectory = sim::Trajectory(std::move(states));
      } catch (const Error& e) {
        throw DataError(file.string(), fmt::format("plans[{}]", i), e.what());
      }
      h.plans.push_back(std::move(p));
    }
  }
  if (h.mode == sim::ObservationMode::kReactive)
    out.note = "reactive run: its IDM agents are not recorded, the logged objects are drawn";
  return out;
}

}  // namespace dplan::viz

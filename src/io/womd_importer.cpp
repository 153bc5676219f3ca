#include "io/womd_importer.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "dplan/scenario/codec.hpp"
#include "dplan/scenario/route_inference.hpp"
#include "io/ego_kinematics.hpp"
#include "io/json_reader.hpp"
#include "io/lane_inference.hpp"
#include "io/scene_assembly.hpp"

namespace dplan::io {

using geometry::Vec2;
using nlohmann::json;
using scenario::AgentCategory;
using scenario::AgentState;
using scenario::Scenario;

namespace {

constexpr double kDt = 0.1;
constexpr int kWomdCurrentStep = 10;

enum class Variant { kNocturne, kGpudriveV1, kGpudriveV2 };
const char* to_string(Variant v) {
  switch (v) {
    case Variant::kNocturne:
      return "nocturne";
    case Variant::kGpudriveV1:
      return "gpudrive-v1";
    case Variant::kGpudriveV2:
      return "gpudrive-v2";
  }
  return "?";
}

// Reads a finite number from a raw JSON value, or throws naming the path built by `where`.
template <typename Where>
double number_at(const json& v, const std::string& file, Where&& where) {
  if (!v.is_number())
    throw DataError(file, where(), std::string("expected a number, got ") + v.type_name());
  const double d = v.get<double>();
  if (!std::isfinite(d)) throw DataError(file, where(), "value is not finite");
  return d;
}

// Any number (filler values at invalid steps are not checked); non-numbers read as NaN.
double loose_number(const json& v) {
  return v.is_number() ? v.get<double>() : std::numeric_limits<double>::quiet_NaN();
}

std::vector<Vec2> read_points(const JsonRef& geometry, const Vec2& origin) {
  if (!geometry.is_array()) geometry.fail("expected an array of points");
  std::vector<Vec2> out;
  out.reserve(geometry.size());
  const json& arr = geometry.raw();
  for (std::size_t k = 0; k < arr.size(); ++k) {
    const json& p = arr[k];
    auto where = [&]() { return geometry.path() + "[" + std::to_string(k) + "]"; };
    if (!p.is_object() || !p.contains("x") || !p.contains("y")) {
      throw DataError(geometry.file(), where(), "expected a point {x, y}");
    }
    const double x = number_at(p["x"], geometry.file(), [&] { return where() + ".x"; });
    const double y = number_at(p["y"], geometry.file(), [&] { return where() + ".y"; });
    out.push_back(Vec2{x, y} - origin);
  }
  return out;
}

scenario::RoadLineType road_line_type(int element_id, const std::string& type) {
  using T = scenario::RoadLineType;
  if (type == "road_edge") return element_id == 16 ? T::kMedian : T::kRoadEdge;
  switch (element_id) {
    case 6:
      return T::kBrokenWhite;
    case 7:
    case 8:
      return T::kSolidWhite;
    case 9:
    case 10:
      return T::kBrokenYellow;
    case 11:
      return T::kSolidYellow;
    case 12:
    case 13:
      return T::kDoubleYellow;
    default:
      return T::kUnknown;
  }
}

scenario::TrafficLightState signal_state(const std::string& s, const JsonRef& where) {
  using S = scenario::TrafficLightState;
  if (s == "go" || s == "arrow_go") return S::kGreen;
  if (s == "caution" || s == "arrow_caution" || s == "flashing_caution") return S::kYellow;
  if (s == "stop" || s == "arrow_stop" || s == "flashing_stop") return S::kRed;
  if (s == "unknown") return S::kUnknown;
  where.fail("unknown traffic-light state '" + s + "'");
}

// The scene's number of steps: objects[0]'s, which every object's arrays must share.
std::size_t scene_steps(const JsonRef& objects) {
  const std::size_t steps = objects[std::size_t{0}]["position"].size();
  if (steps == 0) objects[std::size_t{0}]["position"].fail("trajectory has no steps");
  for (std::size_t i = 0; i < objects.size(); ++i) {
    const JsonRef o = objects[i];
    for (const char* key : {"position", "velocity", "heading", "valid"}) {
      const JsonRef arr = o[key];
      if (!arr.is_array()) arr.fail("expected an array");
      if (arr.size() != steps) {
        arr.fail(fmt::format("has {} entries, objects[0] has {} steps", arr.size(), steps));
      }
    }
  }
  return steps;
}

// The ego's object index: metadata.sdc_track_index, else the last object (noted as inferred).
std::size_t ego_object_index(const JsonRef& root, const JsonRef& objects, Scenario& sc,
                             ImportReport& report) {
  std::size_t ego_index = objects.size() - 1;
  if (auto meta = root.find("metadata"); meta && meta->has("sdc_track_index")) {
    const JsonRef idx = (*meta)["sdc_track_index"];
    const std::int64_t v = idx.integer();
    if (v < 0 || static_cast<std::size_t>(v) >= objects.size()) {
      idx.fail(fmt::format("index {} out of range (the scene has {} objects)", v, objects.size()));
    }
    return static_cast<std::size_t>(v);
  }
  sc.ego.inferred = true;
  sc.notes.push_back(fmt::format(
      "ego: not marked in the file; inferred as the last object (index {}), the convention of "
      "every WOMD file that does mark it",
      ego_index));
  report.infer(root.file(), sc.id,
               fmt::format("ego inferred as the last object (index {})", ego_index));
  return ego_index;
}

// Radians per heading unit, told from the file itself: the unit whose headings match the
// velocity direction of moving vehicles, else |heading| beyond 2 pi, else the variant's rule.
double heading_scale(const JsonRef& objects, std::size_t steps, Variant variant, Scenario& sc,
                     ImportReport& report) {
  const std::string& file = objects.file();
  double err_deg = 0.0;
  double err_rad = 0.0;
  std::size_t samples = 0;
  double max_abs_heading = 0.0;
  for (std::size_t i = 0; i < objects.size(); ++i) {
    const json& o = objects[i].raw();
    const json& pos = o["valid"];
    const bool vehicle = o.contains("type") && o["type"].is_string() && o["type"] == "vehicle";
    for (std::size_t t = 0; t < steps; ++t) {
      if (!pos[t].is_boolean() || !pos[t].get<bool>()) continue;
      const double h = loose_number(o["heading"][t]);
      if (std::isfinite(h)) max_abs_heading = std::max(max_abs_heading, std::abs(h));
      if (!vehicle) continue;
      const double vx = loose_number(o["velocity"][t].value("x", json()));
      const double vy = loose_number(o["velocity"][t].value("y", json()));
      if (!std::isfinite(vx) || !std::isfinite(vy) || !std::isfinite(h) || std::hypot(vx, vy) < 3.0)
        continue;
      const double a = std::atan2(vy, vx);
      err_deg += std::abs(geometry::angle_diff(h * geometry::kPi / 180.0, a));
      err_rad += std::abs(geometry::angle_diff(h, a));
      ++samples;
    }
  }
  bool degrees = variant != Variant::kGpudriveV2;
  std::string unit_reason;
  if (samples >= 10 && std::min(err_deg, err_rad) < 0.5 * std::max(err_deg, err_rad)) {
    degrees = err_deg < err_rad;
    unit_reason =
        fmt::format("matches the velocity direction on {} samples (mean error {:.3f} rad)", samples,
                    (degrees ? err_deg : err_rad) / static_cast<double>(samples));
  } else if (max_abs_heading > 2.0 * geometry::kPi + 0.01) {
    degrees = true;
    unit_reason = fmt::format("|heading| reaches {:.1f}, beyond 2 pi", max_abs_heading);
  } else {
    unit_reason = fmt::format("too few moving vehicles to check ({}); the {} variant's convention",
                              samples, to_string(variant));
    report.infer(
        file, sc.id,
        std::string("heading unit assumed from the variant: ") + (degrees ? "degrees" : "radians"));
  }
  if (degrees != (variant != Variant::kGpudriveV2)) {
    report.infer(file, sc.id,
                 std::string("heading unit breaks the variant's rule: ") +
                     (degrees ? "degrees" : "radians") + " in a " + to_string(variant) + " file");
  }
  sc.notes.push_back(std::string("heading unit: ") + (degrees ? "degrees" : "radians") + " (" +
                     unit_reason + ")");
  return degrees ? geometry::kPi / 180.0 : 1.0;
}

// The local frame's origin: the ego's position at the nearest valid step to the current one,
// rounded to metres.
Vec2 local_origin(const JsonRef& ego_object, std::size_t steps, int current_step) {
  const json& ego = ego_object.raw();
  const auto ref = static_cast<std::size_t>(current_step);
  for (std::size_t k = 0; k < steps; ++k) {
    for (std::size_t t : {ref + k, ref >= k ? ref - k : steps}) {
      if (t < steps && ego["valid"][t].is_boolean() && ego["valid"][t].get<bool>()) {
        const Vec2 origin{std::round(loose_number(ego["position"][t]["x"])),
                          std::round(loose_number(ego["position"][t]["y"]))};
        if (std::isfinite(origin.x) && std::isfinite(origin.y)) return origin;
      }
    }
  }
  ego_object["valid"].fail("the ego has no valid step");
}

AgentCategory object_category(const JsonRef& o, const std::string& type) {
  if (type == "vehicle") return AgentCategory::kVehicle;
  if (type == "pedestrian") return AgentCategory::kPedestrian;
  if (type == "cyclist") return AgentCategory::kBicycle;
  o["type"].fail("unknown object type '" + type + "' (expected vehicle, pedestrian or cyclist)");
}

// What every object shares with the frame it is read into.
struct ObjectFrame {
  std::size_t steps = 0;
  Vec2 origin;
  double heading_scale = 1.0;
};

// Object i's track in the local frame. Steps marked valid that hold the filler value are marked
// invalid (and reported); `filler` takes the first invalid step's x, the file's filler value.
scenario::Track read_object(const JsonRef& o, std::size_t i, const ObjectFrame& frame,
                            const std::string& scenario_id, ImportReport& report, double& filler) {
  const std::string& file = o.file();
  scenario::Track tr;
  tr.category = object_category(o, o["type"].string());
  const double length = o["length"].number();
  const double width = o["width"].number();
  const double height = o.has("height") ? o["height"].number() : 0.0;
  if (length < 0.0 || width < 0.0 || height < 0.0) o.fail("negative box size");
  tr.id = static_cast<std::int64_t>(i);
  tr.source_id = o.has("id") ? o["id"].id_string() : std::to_string(i);
  tr.states.resize(frame.steps);
  const json& pos = o.raw()["position"];
  const json& vel = o.raw()["velocity"];
  const json& hed = o.raw()["heading"];
  const json& val = o.raw()["valid"];
  std::size_t repaired = 0;
  for (std::size_t t = 0; t < frame.steps; ++t) {
    auto where = [&](const char* f) {
      return [&, f]() { return fmt::format("objects[{}].{}[{}]", i, f, t); };
    };
    if (!val[t].is_boolean()) throw DataError(file, where("valid")(), "expected true/false");
    AgentState& s = tr.states[t];
    if (!val[t].get<bool>()) {
      if (std::isnan(filler) && pos[t].is_object())
        filler = loose_number(pos[t].value("x", json()));
      continue;
    }
    if (!pos[t].is_object() || !vel[t].is_object())
      throw DataError(file, where("position")(), "expected a point");
    const double x = number_at(pos[t].value("x", json()), file, where("position"));
    const double y = number_at(pos[t].value("y", json()), file, where("position"));
    if (x == -10000.0 && y == -10000.0) {  // filler at a step marked valid: not a real state
      ++repaired;
      continue;
    }
    s.x = x - frame.origin.x;
    s.y = y - frame.origin.y;
    s.vx = number_at(vel[t].value("x", json()), file, where("velocity"));
    s.vy = number_at(vel[t].value("y", json()), file, where("velocity"));
    s.heading =
        geometry::wrap_angle(number_at(hed[t], file, where("heading")) * frame.heading_scale);
    s.length = length;
    s.width = width;
    s.height = height;
    s.valid = true;
  }
  if (repaired > 0) {
    report.skip(
        file, scenario_id,
        fmt::format("objects[{}]: {} steps marked valid hold the filler value; marked invalid", i,
                    repaired));
  }
  return tr;
}

// Every object into sc.tracks but the ego, whose box becomes sc.ego's vehicle; returns the ego's
// states (in the local frame, at the box centre).
std::vector<AgentState> add_objects(Scenario& sc, const JsonRef& objects, std::size_t ego_index,
                                    const ObjectFrame& frame, ImportReport& report) {
  double filler = std::numeric_limits<double>::quiet_NaN();
  std::vector<AgentState> ego_track;
  for (std::size_t i = 0; i < objects.size(); ++i) {
    const JsonRef o = objects[i];
    scenario::Track tr = read_object(o, i, frame, sc.id, report, filler);
    if (i == ego_index) {
      ego_track = tr.states;
      sc.ego.source_id = tr.source_id;
      sc.ego.vehicle = vehicle_from_box(o["length"].number(), o["width"].number(),
                                        o.has("height") ? o["height"].number() : 0.0);
      if (tr.category != AgentCategory::kVehicle) {
        sc.notes.push_back("ego: the ego object is a " + o["type"].string() + ", not a vehicle");
      }
      continue;
    }
    sc.tracks.push_back(std::move(tr));
  }
  if (!std::isnan(filler)) sc.notes.push_back(fmt::format("invalid-step filler value: {}", filler));
  return ego_track;
}

// Every road into `raw`; unknown types throw, unusable ones are skipped. Returns the number of
// speed bumps (no such map layer).
std::size_t read_roads(RawMap& raw, const JsonRef& roads, const Vec2& origin,
                       const std::string& scenario_id, ImportReport& report) {
  const std::string& file = roads.file();
  std::size_t speed_bumps = 0;
  for (std::size_t j = 0; j < roads.size(); ++j) {
    const JsonRef r = roads[j];
    const std::string type = r["type"].string();
    const std::string rid = r.has("id") ? r["id"].id_string() : std::to_string(j);
    const int element =
        r.has("map_element_id") ? static_cast<int>(r["map_element_id"].integer()) : -1;
    const JsonRef g = r["geometry"];
    if (!g.is_array() || g.size() == 0) g.fail("zero-length geometry (no points)");
    auto pts = read_points(g, origin);
    if (type == "lane") {
      RawLane l;
      l.source_id = rid;
      l.centerline = std::move(pts);
      l.type = element == 1   ? scenario::LaneType::kFreeway
               : element == 2 ? scenario::LaneType::kSurfaceStreet
               : element == 3 ? scenario::LaneType::kBikeLane
                              : scenario::LaneType::kUndefined;
      raw.lanes.push_back(std::move(l));
    } else if (type == "road_line" || type == "road_edge") {
      if (pts.size() < 2) {
        report.skip(file, scenario_id,
                    fmt::format("roads[{}] ({} {}): a single point, not a line", j, type, rid));
        continue;
      }
      raw.road_lines.push_back({rid, road_line_type(element, type), std::move(pts)});
    } else if (type == "crosswalk" || type == "driveway") {
      if (pts.size() < 3) {
        report.skip(file, scenario_id,
                    fmt::format("roads[{}] ({} {}): fewer than 3 points", j, type, rid));
        continue;
      }
      (type == "crosswalk" ? raw.crosswalks : raw.driveways)
          .push_back({rid, geometry::Polygon{std::move(pts), {}}});
    } else if (type == "stop_sign") {
      raw.stop_signs.push_back({rid, pts.front(), {}});
    } else if (type == "speed_bump") {
      ++speed_bumps;  // on the road surface; not a map layer of nuPlan's
    } else {
      r["type"].fail("unknown road type '" + type + "'");
    }
  }
  return speed_bumps;
}

// tl_states (lane id -> states at the listed steps); their lanes are marked signalised in `raw`.
std::vector<RawSignal> read_signals(const JsonRef& root, std::size_t steps, RawMap& raw) {
  std::vector<RawSignal> signals;
  auto tl = root.find("tl_states");
  if (!tl) return signals;
  if (!tl->is_object()) tl->fail("expected an object keyed by lane id");
  tl->for_each_member([&](const std::string& lane, const JsonRef& v) {
    const JsonRef state = v["state"];
    const JsonRef time_index = v["time_index"];
    if (state.size() != time_index.size()) {
      state.fail(
          fmt::format("has {} entries but time_index has {}", state.size(), time_index.size()));
    }
    RawSignal s{lane, std::vector<scenario::TrafficLightState>(
                          steps, scenario::TrafficLightState::kUnknown)};
    for (std::size_t k = 0; k < state.size(); ++k) {
      const std::int64_t t = time_index[k].integer();
      if (t < 0 || static_cast<std::size_t>(t) >= steps) {
        time_index[k].fail(fmt::format("step {} outside [0, {})", t, steps));
      }
      s.states[static_cast<std::size_t>(t)] = signal_state(state[k].string(), state[k]);
    }
    raw.signalised_lanes.push_back(lane);
    signals.push_back(std::move(s));
  });
  return signals;
}

}  // namespace

std::vector<Scenario> WomdImporter::import_file_impl(const std::filesystem::path& path,
                                                     ImportReport& report) {
  const JsonDoc doc = JsonDoc::parse_file(path);
  const std::string& file = doc.file();
  const JsonRef root = doc.root();
  if (!root.is_object()) root.fail("expected a JSON object (a WOMD scene)");
  const JsonRef objects = root["objects"];
  const JsonRef roads = root["roads"];
  if (!objects.is_array()) objects.fail("expected an array");
  if (!roads.is_array()) roads.fail("expected an array");
  if (objects.size() == 0) objects.fail("scene has no objects (the ego is one of them)");

  Scenario sc;
  sc.source = "womd";
  sc.dataset = "waymo";
  sc.split = options_.split;
  sc.tags = options_.tags;
  sc.dt_s = kDt;

  const Variant variant = root.has("metadata")      ? Variant::kGpudriveV2
                          : root.has("scenario_id") ? Variant::kGpudriveV1
                                                    : Variant::kNocturne;
  if (auto sid = root.find("scenario_id")) {
    sc.id = sid->id_string();
    if (sc.id.empty()) sid->fail("empty scenario id");
  } else {
    sc.id = scenario::sha256_hex(doc.bytes()).substr(0, 16);
    sc.notes.emplace_back(
        "id: the file has no scenario_id; id = first 16 hex digits of its SHA-256");
  }
  sc.notes.push_back(std::string("format: ") + to_string(variant));

  ObjectFrame frame;
  frame.steps = scene_steps(objects);
  const std::size_t ego_index = ego_object_index(root, objects, sc, report);
  frame.heading_scale = heading_scale(objects, frame.steps, variant, sc, report);
  // The local frame: the ego's position at the WOMD "current" step.
  sc.current_step = static_cast<int>(std::min<std::size_t>(kWomdCurrentStep, frame.steps - 1));
  frame.origin = local_origin(objects[ego_index], frame.steps, sc.current_step);
  sc.frame = {"womd-global", frame.origin.x, frame.origin.y};
  const std::vector<AgentState> ego_track = add_objects(sc, objects, ego_index, frame, report);

  std::vector<double> times(frame.steps);
  sc.timestamps_us.resize(frame.steps);
  for (std::size_t t = 0; t < frame.steps; ++t) {
    times[t] = static_cast<double>(t) * kDt;
    sc.timestamps_us[t] = static_cast<std::int64_t>(t) * 100000;
  }
  sc.ego.states = ego_states_from_track(ego_track, sc.ego.vehicle, times);

  RawMap raw;
  const std::size_t speed_bumps = read_roads(raw, roads, frame.origin, sc.id, report);
  std::vector<RawSignal> signals = read_signals(root, frame.steps, raw);

  LaneInferenceOptions lopt;
  lopt.default_lane_width_m = options_.default_lane_width_m;
  if (speed_bumps > 0) {
    sc.notes.push_back(fmt::format("map: {} speed bumps not imported", speed_bumps));
    report.skip(file, sc.id, fmt::format("{} speed bumps (no such map layer)", speed_bumps));
  }
  attach_inferred_map(sc, raw, std::move(signals), lopt, report, file);
  return {std::move(sc)};
}

}  // namespace dplan::io

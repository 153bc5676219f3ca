// ScenarioNet ScenarioDescription scenes converted to JSON (tools/scenarionet_pkl_to_json.py;
// layout in shared/data/README.md, "Format B"). What the files do not state, and how it is
// inferred (each also lands in Scenario::notes or the ImportReport):
//   - nuScenes lanes vs lane connectors: ScenarioNet's nuScenes converter writes a `polygon` for
//     nuScenes' `lane` layer and none (but a placeholder speed_limit_kmh of 100) for its
//     `lane_connector` layer, so a lane with a polygon is a lane and one without is a connector.
//     nuScenes lanes carry no topology: it is inferred from endpoints (infer_map).
//   - nuScenes ego: its poses are the ego body frame, whose origin is the rear axle (the IMU),
//     and its box is stored as 1.73 m long, 4.08 m wide (size order mixed up); both are undone.
//   - nuScenes velocities are forward differences, 0 at the last valid step of each run; that
//     step takes the backward difference. "boundary_*" lines outline the drivable area.
//   - Waymo lanes give topology, neighbours and widths; connectors are the signalised lanes and
//     short branch lanes (infer_map's rule, as for WOMD JSON).
//   - Route: inferred from the ego's motion; mission goal: its last valid rear-axle pose.
#include "io/scenarionet_importer.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <string>
#include <vector>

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

constexpr double kMphToMps = 0.44704;

// Reads a finite number from a raw JSON value, or throws naming the path built by `where`.
template <typename Where>
double number_at(const json& v, const std::string& file, Where&& where) {
  if (!v.is_number()) {
    throw DataError(file, where(), std::string("expected a number, got ") + v.type_name());
  }
  const double d = v.get<double>();
  if (!std::isfinite(d)) throw DataError(file, where(), "value is not finite");
  return d;
}

// `valid` entries: true/false (Waymo) or 1.0/0.0 (nuScenes); non-zero = valid.
template <typename Where>
bool truthy_at(const json& v, const std::string& file, Where&& where) {
  if (v.is_boolean()) return v.get<bool>();
  if (v.is_number()) return number_at(v, file, where) != 0.0;
  throw DataError(file, where(),
                  std::string("expected a boolean or a number, got ") + v.type_name());
}

// Box sizes are [T] (Waymo) or [T][1] (nuScenes).
const json& unwrap1(const json& v) { return v.is_array() && v.size() == 1 ? v[0] : v; }

// An array of `steps` entries, or a DataError naming it and the scene length.
JsonRef steps_array(const JsonRef& parent, const char* key, std::size_t steps) {
  JsonRef arr = parent[key];
  if (!arr.is_array()) arr.fail(std::string("expected an array, got ") + arr.raw().type_name());
  if (arr.size() != steps) {
    arr.fail(fmt::format("has {} entries, but the scene's length is {}", arr.size(), steps));
  }
  return arr;
}

// x, y of each point of a [N][2+] array (extra columns: z, or the lane yaw in nuScenes),
// shifted into the local frame. An empty array throws: ScenarioNet never writes one.
std::vector<Vec2> read_points(const JsonRef& arr, const Vec2& origin, const char* what) {
  if (!arr.is_array()) {
    arr.fail(std::string("expected an array of points, got ") + arr.raw().type_name());
  }
  if (arr.size() == 0) arr.fail(std::string("zero-length ") + what + " (no points)");
  std::vector<Vec2> out;
  out.reserve(arr.size());
  const json& raw = arr.raw();
  for (std::size_t k = 0; k < raw.size(); ++k) {
    const json& p = raw[k];
    auto where = [&]() { return fmt::format("{}[{}]", arr.path(), k); };
    if (!p.is_array() || p.size() < 2) {
      throw DataError(arr.file(), where(), "expected a point [x, y, ...]");
    }
    const double x = number_at(p[0], arr.file(), [&] { return where() + "[0]"; });
    const double y = number_at(p[1], arr.file(), [&] { return where() + "[1]"; });
    out.push_back(Vec2{x, y} - origin);
  }
  return out;
}

std::vector<std::string> read_ids(const JsonRef& arr) {
  std::vector<std::string> out;
  arr.for_each([&](std::size_t, const JsonRef& v) { out.push_back(v.id_string()); });
  return out;
}

std::optional<AgentCategory> agent_category(const std::string& type) {
  if (type == "VEHICLE") return AgentCategory::kVehicle;
  if (type == "PEDESTRIAN") return AgentCategory::kPedestrian;
  if (type == "CYCLIST") return AgentCategory::kBicycle;
  if (type == "TRAFFIC_CONE") return AgentCategory::kTrafficCone;
  if (type == "TRAFFIC_BARRIER") return AgentCategory::kBarrier;
  return std::nullopt;
}

bool starts_with(const std::string& s, const char* prefix) { return s.rfind(prefix, 0) == 0; }

// MetaDrive's line and edge types (the Waymo enumeration spelt out), as womd's road_line_type.
scenario::RoadLineType road_line_type(const std::string& type) {
  using T = scenario::RoadLineType;
  if (type == "ROAD_EDGE_MEDIAN") return T::kMedian;
  if (starts_with(type, "ROAD_EDGE_")) return T::kRoadEdge;
  if (type == "ROAD_LINE_BROKEN_SINGLE_WHITE" || type == "ROAD_LINE_BROKEN_DOUBLE_WHITE") {
    return T::kBrokenWhite;
  }
  if (type == "ROAD_LINE_SOLID_SINGLE_WHITE" || type == "ROAD_LINE_SOLID_DOUBLE_WHITE") {
    return T::kSolidWhite;
  }
  if (type == "ROAD_LINE_BROKEN_SINGLE_YELLOW" || type == "ROAD_LINE_BROKEN_DOUBLE_YELLOW") {
    return T::kBrokenYellow;
  }
  if (type == "ROAD_LINE_SOLID_SINGLE_YELLOW") return T::kSolidYellow;
  if (type == "ROAD_LINE_SOLID_DOUBLE_YELLOW" || type == "ROAD_LINE_PASSING_DOUBLE_YELLOW") {
    return T::kDoubleYellow;
  }
  return T::kUnknown;
}

std::optional<scenario::LaneType> lane_type(const std::string& type) {
  using L = scenario::LaneType;
  if (type == "LANE_SURFACE_STREET") return L::kSurfaceStreet;
  if (type == "LANE_FREEWAY") return L::kFreeway;
  if (type == "LANE_BIKE_LANE") return L::kBikeLane;
  if (type == "LANE_UNKNOWN") return L::kUndefined;
  return std::nullopt;
}

template <typename Where>
scenario::TrafficLightState signal_state(const json& v, const std::string& file, Where&& where) {
  using S = scenario::TrafficLightState;
  if (v.is_null()) return S::kUnknown;  // no observation at this step
  if (!v.is_string()) {
    throw DataError(file, where(),
                    std::string("expected a LANE_STATE_* string or null, got ") + v.type_name());
  }
  const auto& s = v.get_ref<const std::string&>();
  if (s == "LANE_STATE_STOP" || s == "LANE_STATE_ARROW_STOP" || s == "LANE_STATE_FLASHING_STOP") {
    return S::kRed;
  }
  if (s == "LANE_STATE_CAUTION" || s == "LANE_STATE_ARROW_CAUTION" ||
      s == "LANE_STATE_FLASHING_CAUTION") {
    return S::kYellow;
  }
  if (s == "LANE_STATE_GO" || s == "LANE_STATE_ARROW_GO") return S::kGreen;
  if (s == "LANE_STATE_UNKNOWN") return S::kUnknown;
  throw DataError(file, where(), "unknown traffic-light state '" + s + "'");
}

double median(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  const auto mid = v.begin() + static_cast<long>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// A canonical decimal integer ("7", not "07"), so distinct ids stay distinct as numbers.
bool canonical_integer(const std::string& s) {
  return !s.empty() && s.size() <= 15 && (s.size() == 1 || s[0] != '0') &&
         std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; });
}

// One track read from the file: states in the local frame plus what the ego needs.
struct RawTrack {
  std::string source_id;
  AgentCategory category = AgentCategory::kVehicle;
  std::string type;
  std::vector<AgentState> states;
};

RawTrack read_track(const std::string& source_id, const JsonRef& t, std::size_t steps,
                    const Vec2& origin) {
  const std::string& file = t.file();
  RawTrack out;
  out.source_id = source_id;
  const JsonRef type = t["type"];
  out.type = type.string();
  const auto cat = agent_category(out.type);
  if (!cat) {
    type.fail("unknown object type '" + out.type +
              "' (expected VEHICLE, PEDESTRIAN, CYCLIST, TRAFFIC_CONE or TRAFFIC_BARRIER)");
  }
  out.category = *cat;
  const JsonRef state = t["state"];
  const JsonRef pos = steps_array(state, "position", steps);
  const JsonRef hed = steps_array(state, "heading", steps);
  const JsonRef vel = steps_array(state, "velocity", steps);
  const JsonRef val = steps_array(state, "valid", steps);
  const JsonRef len = steps_array(state, "length", steps);
  const JsonRef wid = steps_array(state, "width", steps);
  const JsonRef hei = steps_array(state, "height", steps);
  out.states.resize(steps);
  for (std::size_t i = 0; i < steps; ++i) {
    auto at = [&](const JsonRef& arr) {
      return [&arr, i]() { return fmt::format("{}[{}]", arr.path(), i); };
    };
    // Values at invalid steps are meaningless (zeros in nuScenes) and are not read.
    if (!truthy_at(val.raw()[i], file, at(val))) continue;
    const json& p = pos.raw()[i];
    const json& v = vel.raw()[i];
    if (!p.is_array() || p.size() < 2) {
      throw DataError(file, at(pos)(), "expected a point [x, y, z]");
    }
    if (!v.is_array() || v.size() < 2) {
      throw DataError(file, at(vel)(), "expected a velocity [vx, vy]");
    }
    AgentState& s = out.states[i];
    s.x = number_at(p[0], file, [&] { return at(pos)() + "[0]"; }) - origin.x;
    s.y = number_at(p[1], file, [&] { return at(pos)() + "[1]"; }) - origin.y;
    s.vx = number_at(v[0], file, [&] { return at(vel)() + "[0]"; });
    s.vy = number_at(v[1], file, [&] { return at(vel)() + "[1]"; });
    s.heading = geometry::wrap_angle(number_at(hed.raw()[i], file, at(hed)));
    s.length = number_at(unwrap1(len.raw()[i]), file, at(len));
    s.width = number_at(unwrap1(wid.raw()[i]), file, at(wid));
    s.height = number_at(unwrap1(hei.raw()[i]), file, at(hei));
    if (s.length < 0.0 || s.width < 0.0 || s.height < 0.0) {
      throw DataError(file, at(len)(), "negative box size");
    }
    s.valid = true;
  }
  return out;
}

// ScenarioNet's nuScenes converter sets velocity = forward difference of positions, which leaves
// the last valid step of every run at exactly 0; the backward difference there is the previous
// step's velocity. Returns whether a velocity changed.
bool repair_run_end_velocity(std::vector<AgentState>& states) {
  bool repaired = false;
  for (std::size_t t = 1; t < states.size(); ++t) {
    AgentState& s = states[t];
    const bool run_end = t + 1 == states.size() || !states[t + 1].valid;
    if (!s.valid || !run_end || !states[t - 1].valid || s.vx != 0.0 || s.vy != 0.0) continue;
    s.vx = states[t - 1].vx;
    s.vy = states[t - 1].vy;
    repaired = repaired || s.vx != 0.0 || s.vy != 0.0;
  }
  return repaired;
}

bool has_gaps(const std::vector<AgentState>& states) {
  std::size_t first = states.size();
  std::size_t last = 0;
  std::size_t count = 0;
  for (std::size_t i = 0; i < states.size(); ++i) {
    if (!states[i].valid) continue;
    first = std::min(first, i);
    last = i;
    ++count;
  }
  return count > 0 && count != last - first + 1;
}

// Yaw rate by central differences over valid neighbours, as ego_states_from_track computes it.
std::vector<double> yaw_rates(const std::vector<AgentState>& track,
                              const std::vector<double>& times) {
  const std::size_t n = track.size();
  std::vector<double> out(n, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    if (!track[i].valid) continue;
    const std::size_t lo = (i > 0 && track[i - 1].valid) ? i - 1 : i;
    const std::size_t hi = (i + 1 < n && track[i + 1].valid) ? i + 1 : i;
    const double span = times[hi] - times[lo];
    if (hi != lo && span > 0.0) {
      out[i] = geometry::angle_diff(track[hi].heading, track[lo].heading) / span;
    }
  }
  return out;
}

// A scene's time base: metadata.ts (strictly increasing), dt and the current step.
std::vector<double> read_time_base(const JsonRef& root, const JsonRef& meta, Scenario& sc) {
  const std::string& file = root.file();
  const JsonRef length = root["length"];
  const std::int64_t length_v = length.integer();
  if (length_v <= 0) length.fail("the scene has no steps");
  const auto steps = static_cast<std::size_t>(length_v);
  const JsonRef ts = steps_array(meta, "ts", steps);
  std::vector<double> times(steps);
  sc.timestamps_us.resize(steps);
  for (std::size_t t = 0; t < steps; ++t) {
    times[t] = number_at(ts.raw()[t], file, [&] { return fmt::format("{}[{}]", ts.path(), t); });
    sc.timestamps_us[t] = std::llround(times[t] * 1e6);
    if (t > 0 && sc.timestamps_us[t] <= sc.timestamps_us[t - 1]) {
      ts[t].fail("timestamps must increase strictly");
    }
  }
  if (auto rate = meta.find("sample_rate"); rate && !rate->is_null()) {
    sc.dt_s = rate->number();
    if (!(sc.dt_s > 0.0)) rate->fail("must be > 0");
    sc.notes.push_back(fmt::format(
        "time: dt {} s from metadata.sample_rate; timestamps from metadata.ts", sc.dt_s));
  } else if (steps > 1) {
    std::vector<double> diffs;
    for (std::size_t t = 1; t < steps; ++t) diffs.push_back(times[t] - times[t - 1]);
    const auto [lo, hi] = std::minmax_element(diffs.begin(), diffs.end());
    sc.dt_s = std::max(0.001, std::round(median(diffs) * 1000.0) / 1000.0);
    sc.notes.push_back(
        fmt::format("time: nominal dt {} s = median spacing of metadata.ts (which ranges "
                    "{:.3f}..{:.3f} s); the actual timestamps are kept",
                    sc.dt_s, *lo, *hi));
  } else {
    sc.dt_s = 0.1;
    sc.notes.emplace_back("time: a single step and no metadata.sample_rate; dt assumed 0.1 s");
  }
  if (auto cur = meta.find("current_time_index"); cur && !cur->is_null()) {
    const std::int64_t c = cur->integer();
    if (c < 0 || static_cast<std::size_t>(c) >= steps) {
      cur->fail(fmt::format("step {} outside [0, {})", c, steps));
    }
    sc.current_step = static_cast<int>(c);
  } else {
    sc.current_step = 0;
    sc.notes.emplace_back("current step: 0 (metadata has no current_time_index)");
  }
  return times;
}

// The local frame's origin: the ego's position at the current step (else the nearest valid
// step), rounded to metres.
Vec2 local_origin(const JsonRef& ego_json, const std::string& sdc_id, std::size_t steps,
                  int current_step) {
  const RawTrack probe = read_track(sdc_id, ego_json, steps, Vec2{});
  const auto ref = static_cast<std::size_t>(current_step);
  for (std::size_t k = 0; k < steps; ++k) {
    for (std::size_t t : {ref + k, ref >= k ? ref - k : steps}) {
      if (t < steps && probe.states[t].valid) {
        return {std::round(probe.states[t].x), std::round(probe.states[t].y)};
      }
    }
  }
  ego_json["state"]["valid"].fail("the ego (sdc_id '" + sdc_id + "') has no valid step");
}

// Every track but the ego into sc.tracks (integer source ids, as Waymo's, become track ids in
// numeric order; others are numbered); returns the ego's.
RawTrack add_tracks(Scenario& sc, const JsonRef& tracks, const std::string& sdc_id,
                    std::size_t steps, const Vec2& origin, bool nuscenes) {
  std::vector<RawTrack> others;
  RawTrack ego;
  std::size_t gaps = 0;
  std::size_t velocity_repairs = 0;
  tracks.for_each_member([&](const std::string& id, const JsonRef& t) {
    RawTrack tr = read_track(id, t, steps, origin);
    if (has_gaps(tr.states)) ++gaps;
    if (nuscenes && repair_run_end_velocity(tr.states)) ++velocity_repairs;
    if (id == sdc_id) {
      ego = std::move(tr);
    } else {
      others.push_back(std::move(tr));
    }
  });
  const bool numeric = std::all_of(others.begin(), others.end(), [](const RawTrack& t) {
    return canonical_integer(t.source_id);
  });
  if (numeric) {
    std::sort(others.begin(), others.end(), [](const RawTrack& a, const RawTrack& b) {
      return std::stoll(a.source_id) < std::stoll(b.source_id);
    });
  }
  for (std::size_t i = 0; i < others.size(); ++i) {
    scenario::Track tr;
    tr.id = numeric ? std::stoll(others[i].source_id) : static_cast<std::int64_t>(i);
    tr.source_id = others[i].source_id;
    tr.category = others[i].category;
    tr.states = std::move(others[i].states);
    sc.tracks.push_back(std::move(tr));
  }
  if (velocity_repairs > 0) {
    sc.notes.push_back(fmt::format(
        "tracks: nuScenes velocities are forward differences of positions, 0 at the end of each "
        "valid run; that step takes the previous step's velocity (the backward difference) on {} "
        "tracks",
        velocity_repairs));
  }
  if (gaps > 0) {
    sc.notes.push_back(fmt::format(
        "tracks: {} tracks have gaps (invalid steps between valid ones); kept invalid", gaps));
  }
  return ego;
}

// The ego's vehicle (its median box, nuScenes' swapped size undone) and its states (nuScenes'
// rear-axle poses moved to the box centre first).
void set_ego(Scenario& sc, RawTrack ego, const JsonRef& ego_json, const std::vector<double>& times,
             bool nuscenes, ImportReport& report) {
  std::vector<double> l, w, h;
  for (const AgentState& s : ego.states) {
    if (!s.valid) continue;
    l.push_back(s.length);
    w.push_back(s.width);
    h.push_back(s.height);
  }
  double length_m = median(l);
  double width_m = median(w);
  const double height_m = median(h);
  if (ego.category == AgentCategory::kVehicle && length_m < width_m) {
    // ScenarioNet's nuScenes converter stores the ego size as [l, w, h] where nuScenes (and
    // the converter) read [w, l, h], so its ego is 1.73 m long and 4.08 m wide.
    std::swap(length_m, width_m);
    for (AgentState& s : ego.states) std::swap(s.length, s.width);
    sc.notes.push_back(
        fmt::format("ego: the file gives a box shorter than it is wide; length and width swapped "
                    "back to {:.2f} x {:.2f} m",
                    length_m, width_m));
    report.infer(ego_json.file(), sc.id,
                 "ego length and width swapped (the source's box is wider than long)");
  }
  if (!(length_m > 0.0) || !(width_m > 0.0)) {
    ego_json["state"]["length"].fail("the ego's box has no positive length and width");
  }
  sc.ego.vehicle = vehicle_from_box(length_m, width_m, height_m);
  sc.ego.source_id = ego.source_id;
  if (ego.category != AgentCategory::kVehicle) {
    sc.notes.push_back("ego: the ego track is a " + ego.type + ", not a vehicle");
  }
  if (nuscenes) {
    // nuScenes ego poses are the ego body frame, whose origin is the rear axle (the IMU), not
    // the box centre: move them to the centre, which ego_states_from_track expects.
    const double back = sc.ego.vehicle.rear_axle_to_center_m();
    const auto omega = yaw_rates(ego.states, times);
    for (std::size_t t = 0; t < ego.states.size(); ++t) {
      AgentState& s = ego.states[t];
      if (!s.valid) continue;
      const Vec2 forward{std::cos(s.heading), std::sin(s.heading)};
      const Vec2 left{-forward.y, forward.x};
      s.x += back * forward.x;
      s.y += back * forward.y;
      s.vx += omega[t] * back * left.x;
      s.vy += omega[t] * back * left.y;
    }
    sc.notes.emplace_back(
        "ego: nuScenes ego poses are at the rear axle (the ego body frame's origin); used as the "
        "rear axle");
  }
  sc.ego.states = ego_states_from_track(ego.states, sc.ego.vehicle, times);
}

// What the map reader counted, for the scenario's notes.
struct MapCounts {
  std::size_t speed_bumps = 0;
  std::size_t polygon_lanes = 0;
  std::size_t plain_lanes = 0;
  std::size_t given_topology = 0;
  std::size_t edge_outlines = 0;
};

// One lane feature: centreline, outline, speed limit, widths and (Waymo) topology.
RawLane read_lane(const std::string& fid, const JsonRef& f, scenario::LaneType type,
                  const Vec2& origin, bool nuscenes, const std::string& scenario_id,
                  ImportReport& report, MapCounts& counts) {
  const std::string& file = f.file();
  RawLane l;
  l.source_id = fid;
  l.type = type;
  l.centerline = read_points(f["polyline"], origin, "polyline");
  if (auto poly = f.find("polygon")) {
    auto pts = read_points(*poly, origin, "polygon");
    if (pts.size() >= 3) {
      l.polygon = geometry::Polygon{std::move(pts), {}};
    } else {
      report.skip(file, scenario_id, "lane " + fid + ": polygon with fewer than 3 points ignored");
    }
  }
  if (nuscenes) {
    // ScenarioNet writes the outline of nuScenes' `lane` layer and none for `lane_connector`.
    l.is_connector = !f.has("polygon");
    ++(f.has("polygon") ? counts.polygon_lanes : counts.plain_lanes);
  } else {
    double limit = 0.0;
    if (auto kmh = f.find("speed_limit_kmh"); kmh && !kmh->is_null()) {
      limit = kmh->number() / 3.6;
    }
    auto mph = f.find("speed_limit_mph");
    if (!(limit > 0.0) && mph && !mph->is_null()) limit = mph->number() * kMphToMps;
    if (limit > 0.0) l.speed_limit_mps = limit;
  }
  if (auto w = f.find("width")) {
    if (!w->is_array() || w->size() != l.centerline.size()) {
      w->fail(fmt::format("expected {} rows (one per polyline point)", l.centerline.size()));
    }
    const json& raw_w = w->raw();
    for (std::size_t k = 0; k < raw_w.size(); ++k) {
      auto where = [&]() { return fmt::format("{}[{}]", w->path(), k); };
      if (!raw_w[k].is_array() || raw_w[k].size() != 2) {
        throw DataError(file, where(), "expected [left, right] distances");
      }
      const double left = number_at(raw_w[k][0], file, [&] { return where() + "[0]"; });
      const double right = number_at(raw_w[k][1], file, [&] { return where() + "[1]"; });
      if (left < 0.0 || right < 0.0) throw DataError(file, where(), "negative lane width");
      l.left_width_m.push_back(left);
      l.right_width_m.push_back(right);
    }
  }
  if (f.has("entry_lanes") || f.has("exit_lanes")) {
    l.has_topology = true;
    ++counts.given_topology;
    if (auto e = f.find("entry_lanes")) l.entry_lanes = read_ids(*e);
    if (auto e = f.find("exit_lanes")) l.exit_lanes = read_ids(*e);
    for (const char* key : {"left_neighbor", "right_neighbor"}) {
      auto n = f.find(key);
      if (!n) continue;
      auto& out = key[0] == 'l' ? l.left_neighbors : l.right_neighbors;
      n->for_each(
          [&](std::size_t, const JsonRef& v) { out.push_back(v["feature_id"].id_string()); });
    }
  }
  return l;
}

// Every map feature but the signals into `raw`; unknown types throw, unusable ones are skipped.
void read_map_features(RawMap& raw, const JsonRef& features, const Vec2& origin, bool nuscenes,
                       const std::string& scenario_id, ImportReport& report, MapCounts& counts) {
  const std::string& file = features.file();
  features.for_each_member([&](const std::string& fid, const JsonRef& f) {
    const JsonRef type_ref = f["type"];
    const std::string type = type_ref.string();
    if (const auto lt = lane_type(type)) {
      raw.lanes.push_back(read_lane(fid, f, *lt, origin, nuscenes, scenario_id, report, counts));
    } else if (starts_with(type, "ROAD_LINE_") || starts_with(type, "ROAD_EDGE_")) {
      auto line = f.find("polyline");
      auto pts = line ? read_points(*line, origin, "polyline")
                      : read_points(f["polygon"], origin, "polygon");
      if (!line && pts.size() >= 3) pts.push_back(pts.front());  // an outline: close it
      if (pts.size() < 2) {
        report.skip(file, scenario_id,
                    fmt::format("map feature {} ({}): a single point, not a line", fid, type));
        return;
      }
      scenario::RoadLineType lt = road_line_type(type);
      if (nuscenes && starts_with(fid, "boundary_")) {
        lt = scenario::RoadLineType::kRoadEdge;  // the drivable-area outline, typed as a white line
        ++counts.edge_outlines;
      }
      raw.road_lines.push_back({fid, lt, std::move(pts)});
    } else if (type == "CROSSWALK" || type == "DRIVEWAY") {
      auto pts = read_points(f["polygon"], origin, "polygon");
      if (pts.size() < 3) {
        report.skip(file, scenario_id,
                    fmt::format("map feature {} ({}): fewer than 3 points", fid, type));
        return;
      }
      (type == "CROSSWALK" ? raw.crosswalks : raw.driveways)
          .push_back({fid, geometry::Polygon{std::move(pts), {}}});
    } else if (type == "STOP_SIGN") {
      const JsonRef p = f["position"];
      if (!p.is_array() || p.size() < 2) p.fail("expected a point [x, y, z]");
      RawStopSign s;
      s.source_id = fid;
      s.position = Vec2{p[std::size_t{0}].number(), p[std::size_t{1}].number()} - origin;
      if (auto lanes = f.find("lane"); lanes && !lanes->is_null()) {
        if (lanes->is_array()) {
          s.lanes = read_ids(*lanes);
        } else {
          s.lanes.push_back(lanes->id_string());
        }
      }
      raw.stop_signs.push_back(std::move(s));
    } else if (type == "SPEED_BUMP") {
      ++counts.speed_bumps;  // on the road surface; not a map layer of nuPlan's
    } else {
      type_ref.fail("unknown map feature type '" + type + "'");
    }
  });
}

// The map's notes: how nuScenes lanes were told from connectors, or how much topology was given.
void note_map(Scenario& sc, const RawMap& raw, const MapCounts& counts, bool nuscenes,
              const std::string& file, ImportReport& report) {
  if (nuscenes) {
    sc.notes.push_back(fmt::format(
        "map: {} nuScenes lanes with a polygon imported as lanes and {} without one as lane "
        "connectors (ScenarioNet's nuScenes converter writes the outline for the 'lane' layer "
        "and none for 'lane_connector'); topology inferred from lane endpoints",
        counts.polygon_lanes, counts.plain_lanes));
    sc.notes.emplace_back(
        "map: speed_limit_kmh 100 on nuScenes connectors is a converter placeholder; no speed "
        "limits");
    if (counts.edge_outlines > 0) {
      sc.notes.push_back(
          fmt::format("map: {} 'boundary_*' lines (the drivable-area outline, typed "
                      "ROAD_LINE_SOLID_SINGLE_WHITE) imported as road edges",
                      counts.edge_outlines));
    }
    report.infer(file, sc.id,
                 "nuScenes lanes vs lane connectors told apart by the presence of a polygon");
  } else if (counts.given_topology < raw.lanes.size()) {
    sc.notes.push_back(
        fmt::format("map: {} of {} lanes without entry/exit lanes; their topology inferred",
                    raw.lanes.size() - counts.given_topology, raw.lanes.size()));
  }
}

// The traffic lights (lane id -> states per step); their lanes are marked signalised in `raw`.
std::vector<RawSignal> read_signals(const JsonRef& root, std::size_t steps, RawMap& raw,
                                    const std::string& scenario_id, ImportReport& report) {
  const std::string& file = root.file();
  std::vector<RawSignal> signals;
  auto dms = root.find("dynamic_map_states");
  if (!dms || dms->is_null()) return signals;
  dms->for_each_member([&](const std::string& key, const JsonRef& v) {
    if (auto type = v.find("type"); type && type->string() != "TRAFFIC_LIGHT") {
      report.skip(file, scenario_id,
                  "dynamic map state " + key + ": type '" + type->string() + "' not imported");
      return;
    }
    const JsonRef states = steps_array(v["state"], "object_state", steps);
    RawSignal s{key, std::vector<scenario::TrafficLightState>(
                         steps, scenario::TrafficLightState::kUnknown)};
    if (auto lane = v.find("lane"); lane && !lane->is_null()) s.lane = lane->id_string();
    for (std::size_t t = 0; t < steps; ++t) {
      s.states[t] = signal_state(states.raw()[t], file,
                                 [&] { return fmt::format("{}[{}]", states.path(), t); });
    }
    raw.signalised_lanes.push_back(s.lane);
    signals.push_back(std::move(s));
  });
  return signals;
}

}  // namespace

std::vector<Scenario> ScenarioNetImporter::import_file_impl(const std::filesystem::path& path,
                                                            ImportReport& report) {
  const JsonDoc doc = JsonDoc::parse_file(path);
  const std::string& file = doc.file();
  const JsonRef root = doc.root();
  if (!root.is_object()) root.fail("expected a JSON object (a ScenarioNet scenario)");

  Scenario sc;
  sc.source = "scenarionet";
  sc.split = options_.split;
  sc.tags = options_.tags;
  sc.id = root["id"].id_string();
  if (sc.id.empty()) root["id"].fail("empty scenario id");

  const JsonRef meta = root["metadata"];
  if (!meta.is_object()) meta.fail("expected an object");
  sc.dataset = meta["dataset"].string();
  const bool nuscenes = sc.dataset == "nuscenes";
  if (auto m = meta.find("map"); m && !m->is_null()) sc.city = m->string();
  if (auto v = root.find("version"); v && v->is_string()) {
    sc.notes.push_back("format: ScenarioNet ScenarioDescription " + v->string() + " (" +
                       sc.dataset + ")");
  }
  const std::vector<double> times = read_time_base(root, meta, sc);
  const std::size_t steps = times.size();

  const JsonRef tracks = root["tracks"];
  if (!tracks.is_object()) tracks.fail("expected an object keyed by track id");
  const JsonRef sdc = meta["sdc_id"];
  const std::string sdc_id = sdc.id_string();
  if (!tracks.has(sdc_id.c_str())) sdc.fail("names track '" + sdc_id + "', which is not in tracks");
  const JsonRef ego_json = tracks[sdc_id];
  const Vec2 origin = local_origin(ego_json, sdc_id, steps, sc.current_step);
  std::string crs = sc.dataset + "-global";
  if (nuscenes) crs = sc.city.empty() ? "nuscenes" : "nuscenes:" + sc.city;
  if (sc.dataset == "waymo") crs = "womd-global";
  sc.frame = {crs, origin.x, origin.y};

  RawTrack ego = add_tracks(sc, tracks, sdc_id, steps, origin, nuscenes);
  set_ego(sc, std::move(ego), ego_json, times, nuscenes, report);

  RawMap raw;
  raw.name = sc.city;
  MapCounts counts;
  read_map_features(raw, root["map_features"], origin, nuscenes, sc.id, report, counts);
  note_map(sc, raw, counts, nuscenes, file, report);
  std::vector<RawSignal> signals = read_signals(root, steps, raw, sc.id, report);

  LaneInferenceOptions lopt;
  lopt.default_lane_width_m = options_.default_lane_width_m;
  if (counts.speed_bumps > 0) {
    sc.notes.push_back(fmt::format("map: {} speed bumps not imported", counts.speed_bumps));
    report.skip(file, sc.id, fmt::format("{} speed bumps (no such map layer)", counts.speed_bumps));
  }
  attach_inferred_map(sc, raw, std::move(signals), lopt, report, file);
  return {std::move(sc)};
}

}  // namespace dplan::io

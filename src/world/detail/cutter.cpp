#include "world/detail/cutter.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <utility>

#include "dplan/core/error.hpp"
#include "dplan/geometry/box.hpp"

namespace dplan::world::detail {

using geometry::Pose2;
using scenario::ElementId;
using scenario::kNoId;
using scenario::TrafficLightState;

namespace {

enum Type : int {
  kLeftTurn = 0,
  kRightTurn,
  kStraightLight,
  kStoppingWithLead,
  kHighLateral,
  kHighSpeed,
  kLowSpeed,
  kPickupDropoff,
  kWaitingForPedestrian,
  kBehindLongVehicle,
  kStationaryInTraffic,
  kNearMultipleVehicles,
  kChangingLane,
  kFollowingLaneWithLead,
};

TrafficLightState light_of(char c) {
  switch (c) {
    case 'G':
    case 'g':
      return TrafficLightState::kGreen;
    case 'y':
    case 'Y':
      return TrafficLightState::kYellow;
    case 'r':
    case 'R':
    case 'u':  // red+yellow before green: still stop
    case 's':  // stop, then go if clear (right on red): a stop is required
      return TrafficLightState::kRed;
    default:  // 'o', 'O': off
      return TrafficLightState::kUnknown;
  }
}

// Rear overhang and wheelbase as fractions of the length (nuPlan's Pacifica).
constexpr double kRearOverhang = 1.127 / 5.176;
constexpr double kWheelbase = 3.089 / 5.176;

scenario::VehicleParameters vehicle_of(const VehicleTypeInfo& t) {
  if (t.kind == "delivery") return scenario::VehicleParameters::delivery_vehicle();
  scenario::VehicleParameters p;
  p.name = t.id;
  p.length_m = t.length_m;
  p.width_m = t.width_m;
  p.height_m = t.height_m;
  p.rear_axle_to_rear_m = kRearOverhang * t.length_m;
  p.rear_axle_to_front_m = t.length_m - p.rear_axle_to_rear_m;
  p.wheelbase_m = kWheelbase * t.length_m;
  p.cog_from_rear_axle_m = 0.54 * p.wheelbase_m;
  return p;
}

}  // namespace

Cutter::Cutter(const NetworkSpec& network, int run, const RoadNetwork& net, const WorldMap& map,
               const Recording& rec, const std::vector<VehicleTypeInfo>& types, CutConfig cut,
               const TagRules& rules)
    : network_(network),
      run_(run),
      net_(net),
      map_(map),
      rec_(rec),
      types_(types),
      cut_(std::move(cut)),
      rules_(rules),
      alive_(static_cast<std::size_t>(rec.steps)) {
  for (std::size_t i = 0; i < rec.objects.size(); ++i) {
    const ObjectTrack& o = rec.objects[i];
    for (int s = o.first; s <= o.last(); ++s) alive_[s].push_back(static_cast<int>(i));
  }
}

int Cutter::steps(double seconds) const {
  return static_cast<int>(std::lround(seconds / rec_.dt_s));
}

std::vector<int> Cutter::ego_candidates() const {
  std::vector<int> out;
  for (std::size_t i = 0; i < rec_.objects.size(); ++i) {
    const ObjectTrack& o = rec_.objects[i];
    if (o.person || o.pickup || o.teleported || o.collided || o.type < 0) continue;
    const std::string& kind = types_[o.type].kind;
    if (std::find(cut_.ego_kinds.begin(), cut_.ego_kinds.end(), kind) == cut_.ego_kinds.end())
      continue;
    out.push_back(static_cast<int>(i));
  }
  return out;
}

int Cutter::last_usable_step(int object) const {
  const ObjectTrack& o = rec_.objects[object];
  const int final_edge = static_cast<int>(o.route.size()) - 1;
  int k = o.steps() - 1;
  while (k >= 0 && o.route_index[k] >= final_edge) --k;
  return o.first + k;
}

std::vector<int> Cutter::vehicles_near(int object, int step, double radius) const {
  const ObjectTrack& o = rec_.objects[object];
  const int k = step - o.first;
  std::vector<int> out;
  const double r2 = radius * radius;
  for (int j : alive_[step]) {
    if (j == object) continue;
    const ObjectTrack& p = rec_.objects[j];
    if (p.person) continue;
    const int kp = step - p.first;
    const double dx = p.x[kp] - o.x[k], dy = p.y[kp] - o.y[k];
    if (dx * dx + dy * dy <= r2) out.push_back(j);
  }
  return out;
}

std::vector<Event> Cutter::events(int object) const {
  const ObjectTrack& o = rec_.objects[object];
  const int n = o.steps();
  const int sustain = std::max(1, steps(rules_.sustain_s));
  std::vector<std::vector<char>> cond(kNumScenarioTypes, std::vector<char>(n, 0));
  std::vector<std::vector<int>> instant(kNumScenarioTypes);  // single-step events
  const int yaw_half = std::max(1, steps(0.25));
  const int stop_window = steps(rules_.stopping_window_s);
  double vmax_window = 0.0;
  for (int k = 0; k < n; ++k) {
    const int s = o.first + k;
    const double v = o.speed[k];
    const int lane = o.lane[k];
    const int prev_lane = k > 0 ? o.lane[k - 1] : -1;
    // Junction entries by link direction.
    if (lane >= 0 && net_.lanes[lane].internal && net_.lanes[lane].connection >= 0 &&
        prev_lane >= 0 && !net_.lanes[prev_lane].internal) {
      const SumoConnection& c = net_.connections[net_.lanes[lane].connection];
      if (c.direction == 'l' || c.direction == 'L') instant[kLeftTurn].push_back(k);
      if (c.direction == 'r' || c.direction == 'R') instant[kRightTurn].push_back(k);
      if (c.direction == 's' && c.tls >= 0) instant[kStraightLight].push_back(k);
    }
    // Stopping with a lead.
    vmax_window = 0.0;
    for (int j = std::max(0, k - stop_window); j <= k; ++j)
      vmax_window = std::max(vmax_window, static_cast<double>(o.speed[j]));
    if (k > 0 && v < rules_.stop_speed_mps && o.speed[k - 1] >= rules_.stop_speed_mps &&
        vmax_window >= rules_.stopping_from_mps && o.leader[k] >= 0 &&
        o.leader_gap[k] <= rules_.lead_gap_m)
      instant[kStoppingWithLead].push_back(k);
    // Lateral acceleration: speed times the yaw rate over +-0.25 s.
    if (k >= yaw_half && k + yaw_half < n) {
      const double yaw = geometry::angle_diff(o.heading[k + yaw_half], o.heading[k - yaw_half]) /
                         (2.0 * yaw_half * rec_.dt_s);
      cond[kHighLateral][k] =
          v >= rules_.lateral_min_speed_mps && std::abs(v * yaw) >= rules_.high_lateral_accel_mps2;
    }
    cond[kHighSpeed][k] = v >= rules_.high_speed_mps;
    cond[kLowSpeed][k] = v >= rules_.low_speed_min_mps && v <= rules_.low_speed_max_mps;
    const Pose2 pose{o.x[k], o.y[k], o.heading[k]};
    // Pick-up / drop-off: a vehicle stopped at a curb-side stop ahead on the same edge.
    if (v > 1.0 && lane >= 0 && !net_.lanes[lane].internal) {
      for (int j : alive_[s]) {
        const ObjectTrack& p = rec_.objects[j];
        if (j == object || p.person) continue;
        const int kp = s - p.first;
        if ((p.flags[kp] & kFlagStopped) == 0 || p.lane[kp] < 0) continue;
        if (net_.lanes[p.lane[kp]].edge != net_.lanes[lane].edge) continue;
        const geometry::Vec2 d = pose.to_local(geometry::Vec2{p.x[kp], p.y[kp]});
        if (d.x > 0.0 && d.x <= rules_.pickup_range_m && std::abs(d.y) < 6.0) {
          cond[kPickupDropoff][k] = 1;
          break;
        }
      }
    }
    // Waiting for a pedestrian on a crossing ahead.
    if (v < rules_.waiting_speed_mps) {
      const Pose2 front = pose.advanced(0.5 * o.length_m);
      for (int j : alive_[s]) {
        const ObjectTrack& p = rec_.objects[j];
        if (!p.person) continue;
        const int kp = s - p.first;
        if (p.lane[kp] < 0 || !net_.lanes[p.lane[kp]].crossing) continue;
        const geometry::Vec2 d = front.to_local(geometry::Vec2{p.x[kp], p.y[kp]});
        if (d.x > 0.0 && d.x <= rules_.pedestrian_range_m && std::abs(d.y) < 8.0) {
          cond[kWaitingForPedestrian][k] = 1;
          break;
        }
      }
    }
    // Lead vehicle rules.
    const int lead = o.leader[k];
    const bool close_lead = lead >= 0 && o.leader_gap[k] <= rules_.lead_gap_m;
    if (close_lead && rec_.objects[lead].length_m >= rules_.long_vehicle_m && v > 0.5)
      cond[kBehindLongVehicle][k] = 1;
    if (v < 0.1)
      cond[kStationaryInTraffic][k] =
          static_cast<int>(vehicles_near(object, s, 20.0).size()) >= rules_.stationary_vehicles;
    if (v > 1.0)
      cond[kNearMultipleVehicles][k] =
          static_cast<int>(vehicles_near(object, s, rules_.near_radius_m).size()) >=
          rules_.near_vehicles;
    if (o.flags[k] & kFlagLaneChange) instant[kChangingLane].push_back(k);
    if (close_lead && v >= 3.0 && lane >= 0 && !net_.lanes[lane].internal) {
      const ObjectTrack& l = rec_.objects[lead];
      const int kl = s - l.first;
      cond[kFollowingLaneWithLead][k] = l.has(s) && l.speed[kl] >= 1.0;
    }
  }
  // No lane change while following a lane.
  for (int k : instant[kChangingLane]) {
    for (int j = std::max(0, k - steps(1.0));
         j < std::min(n, k + steps(rules_.lane_change_clear_s)); ++j)
      cond[kFollowingLaneWithLead][j] = 0;
  }

  const int spacing = steps(rules_.min_event_spacing_s);
  std::vector<Event> out;
  for (int t = 0; t < kNumScenarioTypes; ++t) {
    std::vector<int> anchors = instant[t];
    int need = sustain;
    if (t == kStationaryInTraffic) need = steps(rules_.stationary_s);
    if (t == kFollowingLaneWithLead) need = steps(rules_.following_s);
    if (t == kHighLateral || t == kPickupDropoff || t == kWaitingForPedestrian)
      need = std::max(1, steps(0.3));
    // Episodes of conditions held for `need` steps: anchored at their start, and again every
    // `spacing` steps while they last.
    for (int k = 0; k < n;) {
      if (!cond[t][k]) {
        ++k;
        continue;
      }
      int e = k;
      while (e < n && cond[t][e]) ++e;
      if (e - k >= need) {
        for (int a = k; a + need <= e; a += spacing) anchors.push_back(a);
      }
      k = e;
    }
    std::sort(anchors.begin(), anchors.end());
    int last_kept = -(1 << 30);
    for (int a : anchors) {
      if (a - last_kept < spacing) continue;
      out.push_back({t, o.first + a});
      last_kept = a;
    }
  }
  std::sort(out.begin(), out.end(), [](const Event& a, const Event& b) {
    return std::tie(a.step, a.type) < std::tie(b.step, b.type);
  });
  return out;
}

std::string Cutter::scenario_id(const Window& w) const {
  return fmt::format("{}-r{}-{}-t{:05d}", network_.name, run_, rec_.objects[w.ego].sumo_id,
                     w.first);
}

bool Cutter::drivable_window(const Window& w) const {
  const ObjectTrack& ego = rec_.objects[w.ego];
  const int k0 = w.first - ego.first;
  for (int k = 0; k < w.last - w.first + 1; ++k) {
    if (ego.flags[k0 + k] & kFlagSlide) return false;
    const int lane = ego.lane[k0 + k];
    if (lane < 0 || net_.lanes[lane].connection < 0) continue;
    if (net_.connections[net_.lanes[lane].connection].direction == 't') return false;
  }
  return true;
}

void Cutter::set_header(const Window& w, const std::string& split, scenario::Scenario& sc) const {
  const int n = w.last - w.first + 1;
  sc = scenario::Scenario{};
  sc.id = scenario_id(w);
  sc.source = "sumo";
  sc.dataset = "sumo-world";
  sc.split = split;
  sc.city = network_.name;
  sc.tags = w.tags;
  std::sort(sc.tags.begin(), sc.tags.end());
  sc.dt_s = rec_.dt_s;
  sc.current_step = w.current - w.first;
  sc.end_step = w.end - w.first;
  sc.timestamps_us.resize(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    sc.timestamps_us[k] = std::llround((rec_.start_time_s + (w.first + k) * rec_.dt_s) * 1e6);
  }
}

bool Cutter::set_ego(const Window& w, scenario::Scenario& sc) const {
  const ObjectTrack& ego = rec_.objects[w.ego];
  const int n = w.last - w.first + 1;
  const int k0 = w.first - ego.first;
  sc.ego.vehicle = vehicle_of(types_[ego.type]);
  sc.ego.source_id = ego.sumo_id;
  sc.ego.states.resize(static_cast<std::size_t>(n));
  const double to_axle = sc.ego.vehicle.rear_axle_to_center_m();
  std::vector<geometry::Vec2> axle(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    const int j = k0 + k;
    const double h = ego.heading[j];
    axle[k] = geometry::Vec2{ego.x[j], ego.y[j]} - geometry::unit_from_angle(h) * to_axle;
  }
  const geometry::Vec2 origin{std::round(axle[sc.current_step].x),
                              std::round(axle[sc.current_step].y)};
  sc.frame = {"sumo:" + network_.name, origin.x, origin.y};
  for (int k = 0; k < n; ++k) {
    const int j = k0 + k;
    scenario::EgoState& e = sc.ego.states[k];
    e.x = axle[k].x - origin.x;
    e.y = axle[k].y - origin.y;
    e.heading = ego.heading[j];
    e.v_lon = ego.speed[j];
    e.v_lat = 0.0;
    e.a_lon = ego.accel[j];
    const int ja = std::max(ego.first, w.first + k - 1) - ego.first;
    const int jb = std::min(ego.last(), w.first + k + 1) - ego.first;
    e.yaw_rate =
        jb > ja ? geometry::angle_diff(ego.heading[jb], ego.heading[ja]) / ((jb - ja) * rec_.dt_s)
                : 0.0;
    e.a_lat = e.v_lon * e.yaw_rate;
    e.steering_angle =
        e.v_lon > 0.5 ? std::atan(sc.ego.vehicle.wheelbase_m * e.yaw_rate / e.v_lon) : 0.0;
    e.valid = true;
    // Within a car's steering lock: SUMO turns some real networks' corners tighter than a car
    // can (rear-axle radii near 3 m), which no expert can have driven.
    if (e.v_lon > 1.0 && std::abs(e.steering_angle) > cut_.max_steering_rad) return false;
  }
  return true;
}

void Cutter::add_objects(const Window& w, const geometry::Vec2& origin,
                         scenario::Scenario& sc) const {
  const ObjectTrack& ego = rec_.objects[w.ego];
  const int n = w.last - w.first + 1;
  const int k0 = w.first - ego.first;
  std::map<int, scenario::Track> tracks;
  const double r2 = cut_.object_radius_m * cut_.object_radius_m;
  for (int k = 0; k < n; ++k) {
    const int s = w.first + k;
    const int j = k0 + k;
    for (int i : alive_[s]) {
      if (i == w.ego) continue;
      const ObjectTrack& o = rec_.objects[i];
      const int ki = s - o.first;
      const double dx = o.x[ki] - ego.x[j], dy = o.y[ki] - ego.y[j];
      if (dx * dx + dy * dy > r2) continue;
      auto [it, inserted] = tracks.try_emplace(i);
      scenario::Track& t = it->second;
      if (inserted) {
        t.id = i + 1;
        t.source_id = o.sumo_id;
        t.category = o.category;
        t.states.resize(static_cast<std::size_t>(n));
      }
      scenario::AgentState& a = t.states[k];
      a.x = o.x[ki] - origin.x;
      a.y = o.y[ki] - origin.y;
      a.heading = o.heading[ki];
      a.vx = o.speed[ki] * std::cos(a.heading);
      a.vy = o.speed[ki] * std::sin(a.heading);
      a.length = o.length_m;
      a.width = o.width_m;
      a.height = o.height_m;
      a.valid = true;
    }
  }
  sc.tracks.reserve(tracks.size());
  for (auto& [i, t] : tracks) sc.tracks.push_back(std::move(t));
}

namespace {

// Whether any two boxes (the ego's included) overlap at the planning start.
bool overlap_at_start(const scenario::Scenario& sc) {
  const auto step = static_cast<std::size_t>(sc.current_step);
  std::vector<geometry::OrientedBox> boxes{sc.ego.box(step)};
  for (const auto& t : sc.tracks) {
    if (const auto* s = t.at(step)) boxes.push_back(s->box());
  }
  for (std::size_t a = 0; a < boxes.size(); ++a) {
    for (std::size_t b = a + 1; b < boxes.size(); ++b) {
      const double d = geometry::distance(boxes[a].center.position(), boxes[b].center.position());
      if (d > boxes[a].circumradius() + boxes[b].circumradius()) continue;
      if (boxes[a].intersects(boxes[b])) return true;
    }
  }
  return false;
}

}  // namespace

std::vector<ElementId> Cutter::route_roadblocks(const Window& w) const {
  const ObjectTrack& ego = rec_.objects[w.ego];
  const int k0 = w.first - ego.first;
  const int n = w.last - w.first + 1;
  std::vector<ElementId> route;
  const int ri0 = ego.route_index[k0];
  const int ri_last = ego.route_index[k0 + n - 1];
  double beyond = 0.0;
  int prev = -1;
  for (int ri = std::max(0, ri0); ri < static_cast<int>(ego.route.size()); ++ri) {
    const int e = ego.route[ri];
    if (e < 0) break;
    if (prev >= 0) {
      const ElementId c = map_.roadblock_connector(prev, e);
      if (c != kNoId) route.push_back(c);
    }
    route.push_back(map_.edge_roadblock(e));
    prev = e;
    if (ri > ri_last) {
      beyond += net_.edges[e].length_m;
      if (beyond >= cut_.route_beyond_m) break;
    }
  }
  return route;
}

bool Cutter::add_map_and_route(const Window& w, const geometry::Vec2& origin,
                               scenario::Scenario& sc) const {
  const ObjectTrack& ego = rec_.objects[w.ego];
  const int k0 = w.first - ego.first;
  const int n = w.last - w.first + 1;
  const std::vector<ElementId> route = route_roadblocks(w);
  std::vector<geometry::Vec2> path;
  for (int k = 0; k < n; ++k) {
    const geometry::Vec2 p{ego.x[k0 + k], ego.y[k0 + k]};
    if (path.empty() || geometry::distance(path.back(), p) >= 5.0 || k == n - 1) path.push_back(p);
  }
  sc.map = scenario::Map(map_.crop(path, cut_.map_radius_m, route, origin));
  // The expert stays on the road: SUMO moves vehicles as points along lanes, and where a
  // junction is tighter than a car can turn (some real networks' corners) the box swings over
  // the kerb. Such a window is no expert demonstration; refused, with nuPlan's drivable-area
  // tolerance.
  for (int k = 0; k < n; ++k) {
    for (const geometry::Vec2& c : sc.ego.box(static_cast<std::size_t>(k)).corners()) {
      if (sc.map.layer_contains(scenario::Layer::kDrivableArea, c)) continue;
      if (sc.map.distance_to_layer(scenario::Layer::kDrivableArea, c) > cut_.max_off_road_m)
        return false;
    }
  }
  for (ElementId id : route) {
    if (sc.map.roadblock(id) != nullptr) sc.route.roadblock_ids.push_back(id);
  }
  // The lanes the expert drove.
  for (int k = 0; k < n; ++k) {
    const int lane = ego.lane[k0 + k];
    if (lane < 0) continue;
    const ElementId id = map_.lane_element(lane);
    if (id == kNoId || sc.map.lane(id) == nullptr) continue;
    if (sc.route.lane_ids.empty() || sc.route.lane_ids.back() != id)
      sc.route.lane_ids.push_back(id);
  }
  const scenario::EgoState& goal = sc.ego.states.back();
  sc.mission_goal = goal.rear_axle();
  return true;
}

void Cutter::add_signals(const Window& w, scenario::Scenario& sc) const {
  const int n = w.last - w.first + 1;
  for (const auto& c : sc.map.data().lane_connectors) {
    if (c.traffic_light_link.empty()) continue;
    const int ci = map_.connection_of(c.id);
    if (ci < 0) continue;
    scenario::TrafficLightTimeline tl;
    tl.lane_connector_id = c.id;
    tl.states.resize(static_cast<std::size_t>(n));
    for (int k = 0; k < n; ++k)
      tl.states[k] = light_of(rec_.link_state(net_.connections[ci], w.first + k));
    sc.traffic_lights.push_back(std::move(tl));
  }
}

void Cutter::add_notes(const Window& w, scenario::Scenario& sc) const {
  const ObjectTrack& ego = rec_.objects[w.ego];
  const VehicleTypeInfo& type = types_[ego.type];
  sc.notes.push_back(fmt::format(
      "sumo: network {} ({}), run {}, ego {} ({}, {:.2f} x {:.2f} m), recording steps {}..{}",
      network_.name, network_.generated() ? "generated" : network_.example_path, run_, ego.sumo_id,
      type.id, type.length_m, type.width_m, w.first, w.last));
  sc.notes.emplace_back(
      "poses: the box centre on the path of SUMO's front (half a length behind it); the rear "
      "axle trails the centre like a kinematic bicycle's (heading from the rear axle to the "
      "centre); body-frame speed and acceleration from SUMO, yaw rate by central differences");
  sc.notes.push_back(
      fmt::format("objects: every vehicle and pedestrian within {:.0f} m of the ego "
                  "(valid at the steps they are in range)",
                  cut_.object_radius_m));
  sc.notes.push_back(fmt::format(
      "map: SUMO lanes within {:.0f} m of the ego path and the route roadblocks; {} lanes, {} "
      "connectors, {} roadblocks, {} roadblock connectors, {} intersections, {} crosswalks",
      cut_.map_radius_m, sc.map.data().lanes.size(), sc.map.data().lane_connectors.size(),
      sc.map.data().roadblocks.size(), sc.map.data().roadblock_connectors.size(),
      sc.map.data().intersections.size(), sc.map.data().crosswalks.size()));
  sc.notes.push_back(
      "route: the ego's SUMO route, from its edge at step 0 to " +
      fmt::format("{:.0f} m past its last position (or the trip's end)", cut_.route_beyond_m));
  sc.notes.emplace_back("mission goal: the ego's last rear-axle pose");
}

bool Cutter::build(const Window& w, const std::string& split, scenario::Scenario& sc) const {
  const ObjectTrack& ego = rec_.objects[w.ego];
  if (w.first < ego.first || w.last > ego.last() ||
      !(w.first <= w.current && w.current <= w.end && w.end <= w.last))
    throw Error("world: window outside the ego's recording");
  // No U-turns for the ego: SUMO's turnarounds (left in the real networks) are tighter than a
  // car can turn; and no sideways slides (a lane change at a crawl): neither is drivable.
  if (!drivable_window(w)) return false;
  set_header(w, split, sc);
  if (!set_ego(w, sc)) return false;
  const geometry::Vec2 origin{sc.frame.origin_x, sc.frame.origin_y};
  add_objects(w, origin, sc);
  if (overlap_at_start(sc)) return false;  // nothing may overlap at the planning start
  if (!add_map_and_route(w, origin, sc)) return false;
  add_signals(w, sc);
  add_notes(w, sc);
  sc.validate();
  return true;
}

}  // namespace dplan::world::detail

// build_features: the official extraction, function by function (agent_process.py,
// map_process.py, ego_process.py, utils.py). Arithmetic follows the Python where it decides a
// value: float64 until the arrays are cast to float32, except the lane vectors and offsets,
// which the official code computes from the float32 points.
#include "dplan/features/feature_builder.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <unordered_set>

#include "dplan/core/error.hpp"
#include "dplan/features/route_correction.hpp"

namespace dplan::features {

namespace {

using geometry::Pose2;
using geometry::Vec2;
using scenario::AgentCategory;
using scenario::AgentState;
using scenario::ElementId;
using scenario::Lane;

constexpr double kPi = geometry::kPi;

// (a + pi) % (2 pi) - pi with Python's floor modulo (ego_process's wrap).
double py_wrap(double a) {
  double m = std::fmod(a + kPi, 2.0 * kPi);
  if (m < 0.0) m += 2.0 * kPi;
  return m - kPi;
}

// The ego frame: world -> rear-axle frame now.
struct EgoFrame {
  double x0, y0, h0, c, s;
  explicit EgoFrame(const Pose2& p)
      : x0(p.x), y0(p.y), h0(p.heading), c(std::cos(p.heading)), s(std::sin(p.heading)) {}
  void point(double x, double y, double& lx, double& ly) const {
    const double dx = x - x0;
    const double dy = y - y0;
    lx = c * dx + s * dy;
    ly = -s * dx + c * dy;
  }
  // _global_velocity_to_local
  void vector(double vx, double vy, double& lx, double& ly) const {
    lx = vx * c + vy * s;
    ly = vy * c - vx * s;
  }
  // The heading of the relative transform (atan2 of its first column): wrapped to (-pi, pi].
  double heading(double h) const { return geometry::wrap_angle(h - h0); }
};

bool is_agent_category(AgentCategory c) {
  return c == AgentCategory::kVehicle || c == AgentCategory::kPedestrian ||
         c == AgentCategory::kBicycle;
}

// shapely LineString.interpolate at np.linspace(0, length, n): GEOS walks the segments and
// stops at the first one whose end lies beyond the distance.
void interpolate_points(const std::vector<Vec2>& pts, std::size_t n, Vec2* out) {
  if (pts.size() == 1) {
    std::fill(out, out + n, pts[0]);
    return;
  }
  double total = 0.0;
  for (std::size_t i = 0; i + 1 < pts.size(); ++i) {
    const double dx = pts[i + 1].x - pts[i].x;
    const double dy = pts[i + 1].y - pts[i].y;
    total += std::sqrt(dx * dx + dy * dy);
  }
  const double step = total / static_cast<double>(n - 1);
  std::size_t seg = 0;
  double cum = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    double d = step == 0.0 ? 0.0 : static_cast<double>(k) * step;
    if (k == n - 1) d = total;  // numpy sets the endpoint exactly
    if (d <= 0.0) {
      out[k] = pts[0];
      continue;
    }
    bool placed = false;
    while (seg + 1 < pts.size()) {
      const Vec2& p0 = pts[seg];
      const Vec2& p1 = pts[seg + 1];
      const double dx = p1.x - p0.x;
      const double dy = p1.y - p0.y;
      const double len = std::sqrt(dx * dx + dy * dy);
      if (cum + len > d) {
        const double frac = (d - cum) / len;
        if (frac <= 0.0) {
          out[k] = p0;
        } else if (frac >= 1.0) {
          out[k] = p1;
        } else {
          out[k] = {dx * frac + p0.x, dy * frac + p0.y};
        }
        placed = true;
        break;
      }
      cum += len;
      ++seg;
    }
    if (!placed) out[k] = pts.back();
  }
}

float norm_f(float x, float y) { return std::sqrt(x * x + y * y); }

// ---- ego ---------------------------------------------------------------------------------------

// calculate_additional_ego_states (with the ego at the origin of its own frame).
void ego_current_state(const FeatureInput& in, const FeatureConfig& cfg, float* out) {
  if (cfg.inference_ego_state) {
    const float constant[kEgoStateDim] = {0, 0, 1, 0, 0, 0, 0, 0, 0, 0};
    std::copy(constant, constant + kEgoStateDim, out);
    return;
  }
  const EgoNow& e = in.ego;
  double yaw_rate = 0.0;
  if (e.prev_dt_s > 0.0) yaw_rate = py_wrap(e.rear_axle.heading - e.prev_heading) / e.prev_dt_s;
  double steering = 0.0;
  if (std::abs(e.vx) < cfg.stopped_speed_mps) {
    yaw_rate = 0.0;  // nearly stopped: the yaw rate is unreliable
  } else {
    steering = std::atan(yaw_rate * in.wheelbase_m / std::abs(e.vx));
    steering = std::clamp(steering, -cfg.steering_clip_rad, cfg.steering_clip_rad);
    yaw_rate = std::clamp(yaw_rate, -cfg.yaw_rate_clip_radps, cfg.yaw_rate_clip_radps);
  }
  const double v[kEgoStateDim] = {0.0, 0.0, 1.0, 0.0, e.vx, e.vy, e.ax, e.ay, steering, yaw_rate};
  for (std::size_t i = 0; i < kEgoStateDim; ++i) out[i] = static_cast<float>(v[i]);
}

// ---- agents ------------------------------------------------------------------------------------

// agent_past_process: the neighbour selection and rows. Returns the selected input indices.
std::vector<std::size_t> neighbors(const FeatureInput& in, const FeatureConfig& cfg,
                                   const EgoFrame& f, FeatureSample& out) {
  const std::size_t t_len = cfg.time_len;
  struct Present {
    std::size_t index;
    double distance;
    bool ped_bike;
  };
  std::vector<Present> present;
  present.reserve(in.agents.size());
  for (std::size_t i = 0; i < in.agents.size(); ++i) {
    const AgentHistory& a = in.agents[i];
    if (a.past.size() != t_len) {
      throw Error("build_features: agent " + std::to_string(a.id) + " has " +
                  std::to_string(a.past.size()) + " past frames, the config needs " +
                  std::to_string(t_len));
    }
    if (!is_agent_category(a.category) || !a.past.back().valid) continue;
    double lx = 0.0, ly = 0.0;
    f.point(a.past.back().x, a.past.back().y, lx, ly);
    present.push_back({i, std::sqrt(lx * lx + ly * ly), a.category != AgentCategory::kVehicle});
  }
  auto by_distance = [](const Present& a, const Present& b) { return a.distance < b.distance; };
  std::stable_sort(present.begin(), present.end(), by_distance);
  std::vector<Present> selected;
  if (present.size() <= cfg.agent_num) {
    selected = present;
  } else {
    // More agents than rows: at most max_ped_bike pedestrians/bicycles before all vehicles,
    // then further pedestrians/bicycles into the free rows, re-sorted and cut.
    std::vector<Present> ped_bike, vehicles;
    for (const Present& p : present) (p.ped_bike ? ped_bike : vehicles).push_back(p);
    const std::size_t cap = std::min(cfg.max_ped_bike, ped_bike.size());
    selected.assign(ped_bike.begin(), ped_bike.begin() + static_cast<std::ptrdiff_t>(cap));
    selected.insert(selected.end(), vehicles.begin(), vehicles.end());
    if (selected.size() < cfg.agent_num) {
      const std::size_t extra = std::min(cfg.agent_num - selected.size(), ped_bike.size() - cap);
      selected.insert(selected.end(), ped_bike.begin() + static_cast<std::ptrdiff_t>(cap),
                      ped_bike.begin() + static_cast<std::ptrdiff_t>(cap + extra));
    }
    std::stable_sort(selected.begin(), selected.end(), by_distance);
    selected.resize(std::min(selected.size(), cfg.agent_num));
  }
  std::vector<std::size_t> indices;
  indices.reserve(selected.size());
  for (std::size_t row = 0; row < selected.size(); ++row) {
    const AgentHistory& a = in.agents[selected[row].index];
    indices.push_back(selected[row].index);
    out.neighbor_ids[row] = a.id;
    const float one_hot[3] = {a.category == AgentCategory::kVehicle ? 1.0f : 0.0f,
                              a.category == AgentCategory::kPedestrian ? 1.0f : 0.0f,
                              a.category == AgentCategory::kBicycle ? 1.0f : 0.0f};
    // _pad_agent_states(reverse=True): a missing frame takes the nearest later observation.
    const AgentState* cur = nullptr;
    for (std::size_t t = t_len; t-- > 0;) {
      if (a.past[t].valid) cur = &a.past[t];
      const AgentState& s = *cur;
      double x = 0, y = 0, vx = 0, vy = 0;
      f.point(s.x, s.y, x, y);
      f.vector(s.vx, s.vy, vx, vy);
      const double h = f.heading(s.heading);
      float* r = &out.neighbor_agents_past[(row * t_len + t) * kAgentDim];
      r[0] = static_cast<float>(x);
      r[1] = static_cast<float>(y);
      r[2] = static_cast<float>(std::cos(h));
      r[3] = static_cast<float>(std::sin(h));
      r[4] = static_cast<float>(vx);
      r[5] = static_cast<float>(vy);
      r[6] = static_cast<float>(s.width);
      r[7] = static_cast<float>(s.length);
      r[8] = one_hot[0];
      r[9] = one_hot[1];
      r[10] = one_hot[2];
    }
  }
  return indices;
}

// The static-object part of agent_past_process: the nearest static_num objects now.
void static_objects(const FeatureInput& in, const FeatureConfig& cfg, const EgoFrame& f,
                    FeatureSample& out) {
  struct Local {
    double x, y, h, distance;
    const StaticObject* o;
  };
  std::vector<Local> objs;
  objs.reserve(in.static_objects.size());
  for (const StaticObject& o : in.static_objects) {
    if (!o.state.valid) continue;
    Local l{0, 0, f.heading(o.state.heading), 0, &o};
    f.point(o.state.x, o.state.y, l.x, l.y);
    l.distance = std::sqrt(l.x * l.x + l.y * l.y);
    objs.push_back(l);
  }
  std::stable_sort(objs.begin(), objs.end(),
                   [](const Local& a, const Local& b) { return a.distance < b.distance; });
  const std::size_t n = std::min(objs.size(), cfg.static_num);
  for (std::size_t i = 0; i < n; ++i) {
    const Local& l = objs[i];
    float* r = &out.static_objects[i * kStaticDim];
    r[0] = static_cast<float>(l.x);
    r[1] = static_cast<float>(l.y);
    r[2] = static_cast<float>(std::cos(l.h));
    r[3] = static_cast<float>(std::sin(l.h));
    r[4] = static_cast<float>(l.o->state.width);
    r[5] = static_cast<float>(l.o->state.length);
    switch (l.o->category) {
      case AgentCategory::kConstructionSign:
        r[6] = 1.0f;
        break;
      case AgentCategory::kBarrier:
        r[7] = 1.0f;
        break;
      case AgentCategory::kTrafficCone:
        r[8] = 1.0f;
        break;
      default:
        r[9] = 1.0f;
        break;  // generic object
    }
  }
}

// ---- map ---------------------------------------------------------------------------------------

// get_traffic_light_encoding: unknown by default, green connectors, then red ones (red wins);
// yellow is never set.
enum class LightCode : std::uint8_t { kUnknown, kGreen, kRed };

struct LightTable {
  std::vector<std::pair<ElementId, LightCode>> entries;  // sorted by id
  explicit LightTable(const FeatureInput& in) {
    for (const auto& [id, state] : in.traffic_lights) {
      if (state == scenario::TrafficLightState::kGreen) entries.emplace_back(id, LightCode::kGreen);
      if (state == scenario::TrafficLightState::kRed) entries.emplace_back(id, LightCode::kRed);
    }
    std::sort(entries.begin(), entries.end());
  }
  LightCode at(ElementId id) const {
    LightCode code = LightCode::kUnknown;
    auto it =
        std::lower_bound(entries.begin(), entries.end(), std::make_pair(id, LightCode::kUnknown));
    for (; it != entries.end() && it->first == id; ++it) code = std::max(code, it->second);
    return code;
  }
};

struct LaneCandidate {
  const Lane* lane;
  double min_distance;
};

// The candidates within the radius, ordered as the official code leaves them: by the minimum
// distance of a centre-line vertex (_convert_lane_to_fixed_size), ties in the order of the
// earlier stable sort by polygon distance (_get_lane_polylines), lanes before connectors, then
// by id. Only the first `keep` are sorted.
std::vector<LaneCandidate> select_lanes(const FeatureInput& in, const FeatureConfig& cfg,
                                        std::size_t keep) {
  const Vec2 q = in.ego.rear_axle.position();
  std::vector<LaneCandidate> cands;
  for (const scenario::Layer layer : {scenario::Layer::kLane, scenario::Layer::kLaneConnector}) {
    for (const ElementId id : in.map.elements_within(q, cfg.lane_radius_m, layer)) {
      const Lane* lane = in.map.lane(id);
      if (lane == nullptr || lane->centerline.empty()) continue;
      double best = std::numeric_limits<double>::infinity();
      for (const Vec2& p : lane->centerline.points()) {
        const double dx = p.x - q.x;
        const double dy = p.y - q.y;
        best = std::min(best, dx * dx + dy * dy);
      }
      cands.push_back({lane, std::sqrt(best)});
    }
  }
  std::vector<double> poly_distance(cands.size(), -1.0);
  auto polygon_distance = [&](std::size_t i) {
    if (poly_distance[i] < 0.0) {
      const Lane& l = *cands[i].lane;
      poly_distance[i] =
          l.polygon.empty() ? l.centerline.project(q).distance : l.polygon.distance(q);
    }
    return poly_distance[i];
  };
  std::vector<std::size_t> order(cands.size());
  std::iota(order.begin(), order.end(), 0);
  auto less = [&](std::size_t a, std::size_t b) {
    if (cands[a].min_distance != cands[b].min_distance) {
      return cands[a].min_distance < cands[b].min_distance;
    }
    const double pa = polygon_distance(a);
    const double pb = polygon_distance(b);
    if (pa != pb) return pa < pb;
    if (cands[a].lane->is_connector != cands[b].lane->is_connector) {
      return !cands[a].lane->is_connector;
    }
    return cands[a].lane->id < cands[b].lane->id;
  };
  const std::size_t n = std::min(keep, order.size());
  std::partial_sort(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(n), order.end(),
                    less);
  std::vector<LaneCandidate> out;
  out.reserve(n);
  for (std::size_t i = 0; i < n; ++i) out.push_back(cands[order[i]]);
  return out;
}

// Buffers reused from lane to lane.
struct LaneScratch {
  std::vector<Vec2> world;                  // centre, left, right: `points` each
  std::vector<std::array<float, 6>> local;  // ego frame, float32: centre, left, right (x, y)
};

// One lane row: _interpolate_points on the centre line and both boundaries (world frame),
// vector_set_coordinates_to_local_frame (float64, then float32), _lane_polyline_process
// (boundary reversal, vectors and offsets in float32) and the traffic-light one-hot.
void lane_row(const Lane& lane, LightCode light, const EgoFrame& f, std::size_t points,
              LaneScratch& scratch, float* row) {
  scratch.world.resize(3 * points);
  scratch.local.resize(points);
  Vec2* centre = scratch.world.data();
  Vec2* left = centre + points;
  Vec2* right = left + points;
  const auto& cpts = lane.centerline.points();
  interpolate_points(cpts, points, centre);
  // A boundary with fewer than two points (not in nuPlan maps) is taken as the centre line.
  interpolate_points(lane.left_boundary.size() >= 2 ? lane.left_boundary.points() : cpts, points,
                     left);
  interpolate_points(lane.right_boundary.size() >= 2 ? lane.right_boundary.points() : cpts, points,
                     right);
  auto& local = scratch.local;
  for (std::size_t j = 0; j < points; ++j) {
    double x = 0.0, y = 0.0;
    f.point(centre[j].x, centre[j].y, x, y);
    local[j][0] = static_cast<float>(x);
    local[j][1] = static_cast<float>(y);
    f.point(left[j].x, left[j].y, x, y);
    local[j][2] = static_cast<float>(x);
    local[j][3] = static_cast<float>(y);
    f.point(right[j].x, right[j].y, x, y);
    local[j][4] = static_cast<float>(x);
    local[j][5] = static_cast<float>(y);
  }
  const std::size_t last = points - 1;
  // A boundary is flipped when its last point is closer than its first to the centre line's
  // first point.
  for (const int b : {2, 4}) {
    const float cx = local[0][0];
    const float cy = local[0][1];
    const float d_last = norm_f(local[last][b] - cx, local[last][b + 1] - cy);
    const float d_first = norm_f(local[0][b] - cx, local[0][b + 1] - cy);
    if (d_last < d_first) {
      for (std::size_t j = 0; j < points / 2; ++j) {
        std::swap(local[j][b], local[last - j][b]);
        std::swap(local[j][b + 1], local[last - j][b + 1]);
      }
    }
  }
  const float tl[4] = {light == LightCode::kGreen ? 1.0f : 0.0f, 0.0f,
                       light == LightCode::kRed ? 1.0f : 0.0f,
                       light == LightCode::kUnknown ? 1.0f : 0.0f};
  for (std::size_t j = 0; j < points; ++j) {
    float* r = row + j * kLaneDim;
    r[0] = local[j][0];
    r[1] = local[j][1];
    r[2] = j < last ? local[j + 1][0] - local[j][0] : 0.0f;
    r[3] = j < last ? local[j + 1][1] - local[j][1] : 0.0f;
    r[4] = local[j][2] - local[j][0];
    r[5] = local[j][3] - local[j][1];
    r[6] = local[j][4] - local[j][0];
    r[7] = local[j][5] - local[j][1];
    r[8] = tl[0];
    r[9] = tl[1];
    r[10] = tl[2];
    r[11] = tl[3];
  }
}

// _prune_route_by_connectivity over the roadblocks of the selected lanes: the route's first
// contiguous run of roadblocks that appear among them.
std::unordered_set<ElementId> pruned_route(const std::vector<ElementId>& route,
                                           const std::unordered_set<ElementId>& lane_blocks) {
  std::unordered_set<ElementId> out;
  bool started = false;
  for (const ElementId id : route) {
    if (lane_blocks.count(id) != 0) {
      out.insert(id);
      started = true;
    } else if (started) {
      break;
    }
  }
  return out;
}

void map_features(const FeatureInput& in, const FeatureConfig& cfg, const EgoFrame& f,
                  FeatureSample& out) {
  if (in.map.empty()) return;
  const std::size_t p = cfg.lane_len;
  const std::vector<LaneCandidate> lanes = select_lanes(in, cfg, cfg.lane_num);
  const LightTable lights(in);
  LaneScratch scratch;
  std::unordered_set<ElementId> lane_blocks;
  for (std::size_t i = 0; i < lanes.size(); ++i) {
    const Lane& lane = *lanes[i].lane;
    lane_row(lane, lights.at(lane.id), f, p, scratch, &out.lanes[i * p * kLaneDim]);
    const bool has = lane.speed_limit_mps.has_value() && std::isfinite(*lane.speed_limit_mps);
    out.lanes_has_speed_limit[i] = has ? 1 : 0;
    out.lanes_speed_limit[i] = has ? static_cast<float>(*lane.speed_limit_mps) : 0.0f;
    out.lane_ids[i] = lane.id;
    lane_blocks.insert(lane.roadblock_id);
  }
  // Route lanes: the corrected route, pruned to the run among the selected lanes' roadblocks;
  // the first route_num selected lanes on it, in the lanes' order.
  std::vector<ElementId> route = in.route_roadblock_ids;
  if (cfg.route_correction && !route.empty()) {
    RouteCorrectionConfig rc;
    rc.search_depth_backward = cfg.route_search_depth_backward;
    rc.search_depth_forward = cfg.route_search_depth_forward;
    route = correct_route_roadblocks(in.map, in.ego.rear_axle, route, rc);
  }
  const std::unordered_set<ElementId> on_route = pruned_route(route, lane_blocks);
  std::size_t loc = 0;
  const std::size_t row_size = p * kLaneDim;
  for (std::size_t i = 0; i < lanes.size() && loc < cfg.route_num; ++i) {
    if (on_route.count(lanes[i].lane->roadblock_id) == 0) continue;
    std::copy(out.lanes.begin() + static_cast<std::ptrdiff_t>(i * row_size),
              out.lanes.begin() + static_cast<std::ptrdiff_t>((i + 1) * row_size),
              out.route_lanes.begin() + static_cast<std::ptrdiff_t>(loc * row_size));
    out.route_lanes_speed_limit[loc] = out.lanes_speed_limit[i];
    out.route_lanes_has_speed_limit[loc] = out.lanes_has_speed_limit[i];
    out.route_lane_ids[loc] = lanes[i].lane->id;
    ++loc;
  }
}

// ---- futures -----------------------------------------------------------------------------------

// get_ego_future_array_from_scenario and agent_future_process.
void futures(const FeatureInput& in, const FeatureConfig& cfg, const EgoFrame& f,
             const std::vector<std::size_t>& selected, FeatureSample& out) {
  const std::size_t f_len = cfg.future_len;
  if (in.ego_future.size() != f_len) {
    throw Error("build_features: the ego future has " + std::to_string(in.ego_future.size()) +
                " poses, the config needs " + std::to_string(f_len));
  }
  for (std::size_t t = 0; t < f_len; ++t) {
    const Pose2& p = in.ego_future[t];
    double x = 0.0, y = 0.0;
    f.point(p.x, p.y, x, y);
    out.ego_agent_future[t * kFutureDim + 0] = static_cast<float>(x);
    out.ego_agent_future[t * kFutureDim + 1] = static_cast<float>(y);
    out.ego_agent_future[t * kFutureDim + 2] = static_cast<float>(f.heading(p.heading));
  }
  for (std::size_t row = 0; row < selected.size(); ++row) {
    const AgentHistory& a = in.agents[selected[row]];
    if (a.future.empty()) continue;
    if (a.future.size() != f_len) {
      throw Error("build_features: agent " + std::to_string(a.id) + " has " +
                  std::to_string(a.future.size()) + " future frames, the config needs " +
                  std::to_string(f_len));
    }
    for (std::size_t t = 0; t < f_len; ++t) {
      const AgentState& s = a.future[t];
      if (!s.valid) continue;  // zeros where the agent is missing
      double x = 0.0, y = 0.0;
      f.point(s.x, s.y, x, y);
      float* r = &out.neighbor_agents_future[(row * f_len + t) * kFutureDim];
      r[0] = static_cast<float>(x);
      r[1] = static_cast<float>(y);
      r[2] = static_cast<float>(f.heading(s.heading));
    }
  }
}

}  // namespace

FeatureSample build_features(const FeatureInput& in, const FeatureConfig& cfg) {
  cfg.validate();
  const Pose2& ego = in.ego.rear_axle;
  if (!std::isfinite(ego.x) || !std::isfinite(ego.y) || !std::isfinite(ego.heading) ||
      !std::isfinite(in.ego.vx) || !std::isfinite(in.ego.vy) || !std::isfinite(in.ego.ax) ||
      !std::isfinite(in.ego.ay)) {
    throw Error("build_features: the ego state is not finite");
  }
  FeatureSample out = FeatureSample::zeros(cfg.dims(), in.has_future());
  out.map_name = in.map_name;
  out.token = in.token;
  out.ego_pose = ego;
  const EgoFrame f(ego);
  ego_current_state(in, cfg, out.ego_current_state.data());
  const std::vector<std::size_t> selected = neighbors(in, cfg, f, out);
  static_objects(in, cfg, f, out);
  map_features(in, cfg, f, out);
  if (in.has_future()) futures(in, cfg, f, selected, out);
  return out;
}

}  // namespace dplan::features

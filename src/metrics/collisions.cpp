// no_ego_at_fault_collisions and time_to_collision_within_bound (nuPlan's
// no_ego_at_fault_collisions.py and time_to_collision_within_bound.py), plus the per-sample
// ego extraction and the lane-change context they share.
#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_map>

#include "metrics/detail/metric_impl.hpp"

namespace dplan::metrics::detail {

using geometry::OrientedBox;
using geometry::Pose2;
using geometry::Vec2;

namespace {

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;
constexpr double kAheadAngleRad = 30.0 * kDegToRad;    // is_agent_ahead
constexpr double kBehindAngleRad = 150.0 * kDegToRad;  // is_agent_behind

bool is_vru(scenario::AgentCategory c) {
  return c == scenario::AgentCategory::kPedestrian || c == scenario::AgentCategory::kBicycle;
}

double collision_group_score(std::size_t n, int threshold) {
  return std::max(0.0, 1.0 - static_cast<double>(n) / (threshold + 1));
}

}  // namespace

EgoSeries::EgoSeries(std::vector<sim::EgoDynamicState> ego,
                     const scenario::VehicleParameters& vehicle)
    : states(std::move(ego)) {
  const std::size_t n = states.size();
  time_us.reserve(n);
  centers.reserve(n);
  center_poses.reserve(n);
  footprints.reserve(n);
  corners.reserve(n);
  for (const auto& s : states) {
    time_us.push_back(s.time_us);
    const Pose2 c = s.center(vehicle);
    center_poses.push_back(c);
    centers.push_back(c.position());
    footprints.push_back(s.footprint(vehicle));
    corners.push_back(footprints.back().corners());
  }
}

LaneContext compute_lane_context(const RouteQuery& query, const EgoSeries& ego) {
  LaneContext out;
  out.ego_driven_route = get_route(query, ego.centers);
  out.corners_route = extract_corners_route(query, ego.corners);
  const auto classes = common_or_connected_history(out.corners_route);
  for (std::size_t i = 0; i < classes.size(); ++i) {
    if (classes[i] && !classes[i]->empty())
      out.timestamps_in_common_or_connected.insert(ego.time_us[i]);
  }
  return out;
}

double relative_angle(const Pose2& pose, const Vec2& p) {
  const double dx = p.x - pose.x;
  const double dy = p.y - pose.y;
  const double norm = std::sqrt(dx * dx + dy * dy);
  const double dot = std::cos(pose.heading) * (dx / norm) + std::sin(pose.heading) * (dy / norm);
  return std::acos(dot);
}

bool in_collision(const OrientedBox& a, const OrientedBox& b) {
  const double threshold = (std::hypot(a.width, a.length) + std::hypot(b.width, b.length)) / 2.0;
  if (!(geometry::distance(a.center.position(), b.center.position()) < threshold)) return false;
  return a.intersects(b);
}

bool segment_intersects_box(const Vec2& a, const Vec2& b, const OrientedBox& box) {
  // Liang-Barsky clipping of the segment against the box, in the box frame, boundary included.
  const Vec2 p0 = box.center.to_local(a);
  const Vec2 d = box.center.to_local(b) - p0;
  const double hl = 0.5 * box.length;
  const double hw = 0.5 * box.width;
  double t0 = 0.0;
  double t1 = 1.0;
  const std::array<std::pair<double, double>, 4> planes{
      {{-d.x, p0.x + hl}, {d.x, hl - p0.x}, {-d.y, p0.y + hw}, {d.y, hw - p0.y}}};
  for (const auto& [p, q] : planes) {
    if (p == 0.0) {
      if (q < 0.0) return false;
      continue;
    }
    const double r = q / p;
    if (p < 0.0) {
      t0 = std::max(t0, r);
    } else {
      t1 = std::min(t1, r);
    }
    if (t0 > t1) return false;
  }
  return true;
}

namespace {

CollisionType collision_type(const sim::EgoDynamicState& ego, const OrientedBox& footprint,
                             const sim::TrackedObject& obj, double stopped_speed) {
  if (ego.speed() <= stopped_speed) return CollisionType::kStoppedEgo;
  if (!obj.is_agent() || obj.speed() <= stopped_speed) return CollisionType::kStoppedTrack;
  if (relative_angle(ego.rear_axle, obj.box.center.position()) > kBehindAngleRad)
    return CollisionType::kActiveRear;
  const auto c = footprint.corners();
  if (segment_intersects_box(c[OrientedBox::kFrontLeft], c[OrientedBox::kFrontRight], obj.box)) {
    return CollisionType::kActiveFront;
  }
  return CollisionType::kActiveLateral;
}

double ego_delta_v(const sim::EgoDynamicState& ego, const sim::TrackedObject& obj) {
  const double ego_mass = 2000.0;
  const double agent_mass = 2000.0;
  const double ratio = agent_mass / (agent_mass + ego_mass);
  const double v_obj = obj.is_agent() ? obj.speed() : 0.0;
  const double v_ego = ego.speed();
  const double cos_term =
      2.0 * v_ego * v_obj * std::cos(ego.rear_axle.heading - obj.box.center.heading);
  return ratio * std::sqrt(v_ego * v_ego + v_obj * v_obj - cos_term);
}

}  // namespace

MetricResult no_ego_at_fault_collisions(const sim::SimulationHistory& history, const EgoSeries& ego,
                                        const LaneContext& lanes, const MetricsConfig& cfg,
                                        CollisionContext& out) {
  MetricResult r;
  r.name = kNoEgoAtFaultCollisions;
  out = {};
  std::unordered_set<std::int64_t> collided;
  std::size_t all_collisions = 0;
  for (std::size_t i = 0; i < ego.size(); ++i) {
    Collisions now;
    now.timestamp = ego.time_us[i];
    for (const sim::TrackedObject& obj : history.observations[i].objects) {
      if (collided.count(obj.track_id) > 0 || !in_collision(ego.footprints[i], obj.box)) continue;
      collided.insert(obj.track_id);
      now.tracks.push_back(
          {obj.track_id, ego_delta_v(ego.states[i], obj),
           collision_type(ego.states[i], ego.footprints[i], obj, cfg.collision_stopped_speed_mps),
           obj.category});
    }
    all_collisions += now.tracks.size();
    if (!now.tracks.empty()) out.all.push_back(std::move(now));
  }

  std::size_t n_vru = 0;
  std::size_t n_vehicle = 0;
  std::size_t n_object = 0;
  double max_energy = 0.0;
  for (const Collisions& c : out.all) {
    const bool multiple_lanes_or_nondrivable =
        lanes.timestamps_in_common_or_connected.count(c.timestamp) == 0;
    for (const CollisionData& d : c.tracks) {
      const bool front_or_stopped_track =
          d.type == CollisionType::kActiveFront || d.type == CollisionType::kStoppedTrack;
      const bool lateral = d.type == CollisionType::kActiveLateral;
      if (!front_or_stopped_track && !(multiple_lanes_or_nondrivable && lateral)) continue;
      out.at_fault_timestamps.push_back(c.timestamp);
      if (is_vru(d.category)) {
        ++n_vru;
      } else if (d.category == scenario::AgentCategory::kVehicle) {
        ++n_vehicle;
      } else {
        ++n_object;
      }
      max_energy = std::max(max_energy, d.ego_delta_v);
    }
  }
  const std::size_t n_at_fault = n_vru + n_vehicle + n_object;
  r.score = n_at_fault == 0 ? 1.0
                            : collision_group_score(n_vru, cfg.max_collisions_vru) *
                                  collision_group_score(n_vehicle, cfg.max_collisions_vehicle) *
                                  collision_group_score(n_object, cfg.max_collisions_object);
  r.stats["number_of_all_collisions"] = static_cast<double>(all_collisions);
  r.stats["number_of_all_at_fault_collisions"] = static_cast<double>(n_at_fault);
  r.stats["number_of_at_fault_collisions_with_VRUs"] = static_cast<double>(n_vru);
  r.stats["number_of_at_fault_collisions_with_vehicles"] = static_cast<double>(n_vehicle);
  r.stats["number_of_at_fault_collisions_with_objects"] = static_cast<double>(n_object);
  if (n_at_fault > 0) r.stats["max_at_fault_collision_energy"] = max_energy;
  return r;
}

MetricResult time_to_collision_within_bound(const sim::SimulationHistory& history,
                                            const EgoSeries& ego, const LaneContext& lanes,
                                            const CollisionContext& collisions,
                                            const RouteQuery& query, const MetricsConfig& cfg) {
  MetricResult r;
  r.name = kTimeToCollisionWithinBound;
  const double step = cfg.ttc_time_step_s;
  const double horizon = cfg.ttc_time_horizon_s;
  const auto num_steps =
      static_cast<std::size_t>(std::max(0.0, std::ceil((horizon - step) / step)));  // np.arange
  const double half_steps = (horizon / step) / 2;

  std::unordered_map<std::int64_t, const Collisions*> collision_at;
  for (const Collisions& c : collisions.all) collision_at[c.timestamp] = &c;
  const std::unordered_set<std::int64_t> at_fault(collisions.at_fault_timestamps.begin(),
                                                  collisions.at_fault_timestamps.end());
  std::unordered_set<std::int64_t> collided;

  struct Track {
    OrientedBox box;
    Vec2 dxy;
  };
  std::vector<Track> tracks;
  std::vector<std::size_t> relevant;
  double min_ttc = std::numeric_limits<double>::infinity();
  bool within = true;
  for (std::size_t i = 0; i < ego.size(); ++i) {
    const std::int64_t ts = ego.time_us[i];
    if (auto it = collision_at.find(ts); it != collision_at.end()) {
      for (const CollisionData& d : it->second->tracks) collided.insert(d.track_id);
    }
    double ttc = std::numeric_limits<double>::infinity();
    if (at_fault.count(ts) > 0) {
      ttc = 0.0;
    } else {
      const sim::EgoDynamicState& state = ego.states[i];
      const double speed = state.speed();
      // Tracks ahead, plus those not behind while the ego straddles lanes, is off the lane
      // graph or is in an intersection.
      const bool not_in_common = lanes.timestamps_in_common_or_connected.count(ts) == 0;
      std::optional<bool> in_intersection;
      tracks.clear();
      for (const sim::TrackedObject& obj : history.observations[i].objects) {
        if (collided.count(obj.track_id) > 0) continue;
        const double angle = relative_angle(state.rear_axle, obj.box.center.position());
        bool keep = angle < kAheadAngleRad;
        if (!keep && !(angle > kBehindAngleRad)) {
          if (not_in_common) {
            keep = true;
          } else {
            if (!in_intersection)
              in_intersection = query.in_intersection(state.rear_axle.position());
            keep = *in_intersection;
          }
        }
        if (!keep) continue;
        const double v = obj.is_agent() ? obj.speed() : 0.0;
        const double h = obj.box.center.heading;
        tracks.push_back({obj.box, {std::cos(h) * v * step, std::sin(h) * v * step}});
      }
      if (!tracks.empty() && speed > cfg.ttc_stopped_speed_mps) {
        Pose2 ego_pose = ego.center_poses[i];
        const OrientedBox& ego_box = ego.footprints[i];
        const double ego_dx = std::cos(ego_pose.heading) * speed * step;
        const double ego_dy = std::sin(ego_pose.heading) * speed * step;
        auto elongated = [&](const OrientedBox& box, double dx, double dy) {
          OrientedBox e = box;
          e.center.x = half_steps * dx + box.center.x;
          e.center.y = half_steps * dy + box.center.y;
          e.length = box.length + std::hypot(dx * horizon / step, dy * horizon / step);
          return e;
        };
        const OrientedBox ego_long = elongated(ego_box, ego_dx, ego_dy);
        relevant.clear();
        for (std::size_t k = 0; k < tracks.size(); ++k) {
          if (in_collision(ego_long, elongated(tracks[k].box, tracks[k].dxy.x, tracks[k].dxy.y))) {
            relevant.push_back(k);
          }
        }
        for (std::size_t s = 0; s < num_steps && !relevant.empty(); ++s) {
          const double t = step + static_cast<double>(s) * step;
          ego_pose.x += ego_dx;
          ego_pose.y += ego_dy;
          const OrientedBox ego_now{ego_pose, ego_box.length, ego_box.width};
          bool hit = false;
          for (std::size_t k : relevant) {
            Track& tr = tracks[k];
            tr.box.center.x += tr.dxy.x;
            tr.box.center.y += tr.dxy.y;
            hit = hit || in_collision(ego_now, tr.box);
          }
          if (hit) {
            ttc = t;
            break;
          }
        }
      }
    }
    min_ttc = std::min(min_ttc, ttc);
    within = within && cfg.least_min_ttc_s < ttc;
  }
  r.score = within ? 1.0 : 0.0;
  r.stats["min_time_to_collision"] = min_ttc;
  return r;
}

}  // namespace dplan::metrics::detail

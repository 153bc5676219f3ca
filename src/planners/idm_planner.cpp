#include "dplan/planners/idm_planner.hpp"

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <map>
#include <unordered_set>

#include "dplan/core/error.hpp"
#include "dplan/geometry/prepared_polygon.hpp"
#include "dplan/scenario/graph_search.hpp"

namespace dplan::planners {

using geometry::Vec2;
using scenario::ElementId;
using scenario::Lane;

void IdmPlannerConfig::validate() const {
  if (!(target_velocity_mps > 0.0) || !(accel_max_mps2 > 0.0) || !(decel_max_mps2 > 0.0) ||
      planned_trajectory_samples < 1 || !(planned_trajectory_sample_interval_s > 0.0)) {
    throw ConfigError("idm planner", "", "parameters must be positive");
  }
}

double idm_acceleration(double v, double v_target, double gap, double v_lead, double s0,
                        double headway, double accel_max, double decel_max, double delta) {
  const double s_star =
      s0 + v * headway + v * (v - v_lead) / (2.0 * std::sqrt(accel_max * decel_max));
  const double s = std::max(gap, s0);
  const double a = accel_max * (1.0 - std::pow(v / v_target, delta) - (s_star / s) * (s_star / s));
  return std::clamp(a, -decel_max, accel_max);
}

std::vector<const Lane*> breadth_first_search(const scenario::Map& map, const Lane* start,
                                              const std::vector<ElementId>& candidates,
                                              ElementId target_roadblock, int target_depth,
                                              bool* found) {
  const std::unordered_set<ElementId> allowed(candidates.begin(), candidates.end());
  return scenario::layered_bfs<Lane>(
      start, target_depth,
      [&](const Lane* lane, const auto& push) {
        for (ElementId id : lane->outgoing)
          if (allowed.count(id) != 0) push(map.lane(id));
      },
      [&](const Lane* lane, int depth) {
        return lane->roadblock_id == target_roadblock && depth == target_depth;
      },
      found);
}

IdmPlanner::IdmPlanner(IdmPlannerConfig config) : config_(config) { config_.validate(); }

void IdmPlanner::initialize_impl(const sim::PlannerInitialization& init) {
  init_ = init;
  route_blocks_.clear();
  candidate_lanes_.clear();
  for (ElementId id : init.route.roadblock_ids) {
    if (const auto* rb = init.map->roadblock(id)) {
      route_blocks_.push_back(rb);
      candidate_lanes_.insert(candidate_lanes_.end(), rb->lane_ids.begin(), rb->lane_ids.end());
    }
  }
  path_ready_ = false;
  route_plan_.clear();
  target_velocity_ = config_.target_velocity_mps;
}

void IdmPlanner::initialize_path(const sim::EgoDynamicState& ego) {
  const scenario::Map& map = *init_.map;
  const geometry::OrientedBox footprint = ego.footprint(init_.vehicle);
  const Vec2 center = footprint.center.position();
  const Lane* start = nullptr;
  double closest = std::numeric_limits<double>::infinity();
  for (std::size_t b = 0; b < std::min<std::size_t>(2, route_blocks_.size()) && start == nullptr;
       ++b) {
    for (ElementId id : route_blocks_[b]->lane_ids) {
      const Lane* edge = map.lane(id);
      if (edge == nullptr) continue;
      if (edge->polygon.contains(center)) {
        start = edge;
        closest = 0.0;
        break;
      }
      const double d = edge->polygon.empty()
                           ? std::numeric_limits<double>::infinity()
                           : sim::polygon_distance(edge->polygon, footprint.polygon());
      if (d < closest) {
        closest = d;
        start = edge;
      }
    }
  }
  if (start == nullptr) {
    // No route at all: follow the nearest lane and its straightest successors.
    const auto near = map.nearest_lane(center, 1e9, true);
    if (!near) return;
    start = near->lane;
    route_plan_ = {start};
  } else {
    const int offset =
        route_blocks_.size() > 1 && start->roadblock_id == route_blocks_[1]->id ? 1 : 0;
    bool found = false;
    route_plan_ = breadth_first_search(map, start, candidate_lanes_, route_blocks_.back()->id,
                                       static_cast<int>(route_blocks_.size()) - offset, &found);
  }
  const double speed_limit =
      route_plan_.front()->speed_limit_mps && *route_plan_.front()->speed_limit_mps > 0.0
          ? *route_plan_.front()->speed_limit_mps
          : config_.target_velocity_mps;
  target_velocity_ = std::max(speed_limit, ego.speed());
  path_ = sim::InterpolatedPath::from_lanes(route_plan_);
  path_ready_ = !path_.empty();
}

sim::PlannerOutput IdmPlanner::compute_impl(const sim::PlannerInput& input) {
  const sim::EgoDynamicState& ego = input.ego();
  if (!path_ready_) initialize_path(ego);
  sim::PlannerOutput out;
  const auto& vehicle = init_.vehicle;
  if (!path_ready_) {
    out.status = sim::PlanStatus::kFailed;
    out.message = "idm: no lane to follow";
    return out;
  }
  // Obstacles: every object within 40 m of the ego centre, and red route connectors.
  struct Obstacle {
    geometry::PreparedPolygon polygon;
    bool agent;
    double speed;
    double heading;
  };
  std::vector<Obstacle> obstacles;
  const Vec2 center = ego.center(vehicle).position();
  for (const auto& o : input.detections().objects) {
    if (geometry::distance(o.box.center.position(), center) >= config_.occupancy_map_radius_m)
      continue;
    obstacles.push_back({geometry::PreparedPolygon(o.box.polygon()), o.is_agent(), o.speed(),
                         o.box.center.heading});
  }
  const std::unordered_set<ElementId> candidates(candidate_lanes_.begin(), candidate_lanes_.end());
  for (const auto& tl : input.traffic_lights) {
    if (tl.state != scenario::TrafficLightState::kRed ||
        candidates.count(tl.lane_connector_id) == 0)
      continue;
    const Lane* conn = init_.map->lane(tl.lane_connector_id);
    if (conn != nullptr && conn->is_connector && !conn->polygon.empty()) {
      obstacles.push_back({geometry::PreparedPolygon(conn->polygon), false, 0.0, 0.0});
    }
  }

  const double dt = config_.planned_trajectory_sample_interval_s;
  const double horizon_s = dt * config_.planned_trajectory_samples;
  double progress = path_.project(center);
  double v = ego.center_velocity(vehicle).x;
  auto state_at = [&](double s, double speed, std::int64_t t) {
    const geometry::Pose2 c = path_.pose_at(std::clamp(s, 0.0, path_.length()));
    sim::EgoDynamicState st;
    st.time_us = t;
    st.rear_axle = c.advanced(-vehicle.rear_axle_to_center_m());
    st.v_lon = speed;
    return st;
  };
  std::vector<sim::EgoDynamicState> states{state_at(progress, v, input.time_us)};
  for (int k = 0; k < config_.planned_trajectory_samples; ++k) {
    const sim::EgoDynamicState& current = states.back();
    const geometry::OrientedBox footprint = current.footprint(vehicle);
    const geometry::PreparedPolygon corridor(sim::corridor_polygon(
        path_.line(), std::clamp(progress, 0.0, path_.length()),
        std::clamp(progress + target_velocity_ * horizon_s, 0.0, path_.length()),
        0.5 * vehicle.width_m,
        /*square_caps=*/true));
    const geometry::PreparedPolygon box(footprint.polygon());
    double gap = std::numeric_limits<double>::infinity();
    double v_lead = 0.0;
    double rear = 0.0;
    for (const auto& o : obstacles) {
      const bool hit = corridor.intersects(o.polygon) || box.intersects(o.polygon);
      if (!hit) continue;
      const double d = box.distance(o.polygon);
      if (d < gap) {
        gap = d;
        v_lead = o.agent
                     ? o.speed * std::cos(geometry::angle_diff(o.heading, footprint.center.heading))
                     : 0.0;
      }
    }
    if (!std::isfinite(gap)) {
      gap = path_.length() - progress;
      v_lead = 0.0;
      rear = 0.5 * vehicle.length_m;
    }
    const double a = idm_acceleration(v, target_velocity_, gap - rear, v_lead,
                                      config_.min_gap_to_lead_agent_m, config_.headway_time_s,
                                      config_.accel_max_mps2, config_.decel_max_mps2, 4.0);
    progress += dt * v;
    v = std::max(v + dt * a, 0.0);
    states.push_back(
        state_at(progress, v, current.time_us + static_cast<std::int64_t>(std::llround(dt * 1e6))));
  }
  out.trajectory = sim::Trajectory(std::move(states));
  return out;
}

}  // namespace dplan::planners

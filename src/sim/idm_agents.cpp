// nuPlan's IDMAgents observation (idm_agents_observation.yaml), with its quirks: only vehicles
// present at the start become agents, sequential updates over a shared occupancy map, red-light
// stop lines as obstacles, 100 m culling, gaps measured from each agent's projected footprint.
#include "sim/idm_agents.hpp"

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <unordered_map>

#include "dplan/core/error.hpp"
#include "dplan/geometry/polygon.hpp"
#include "dplan/geometry/polyline.hpp"
#include "dplan/geometry/prepared_polygon.hpp"
#include "dplan/sim/ego_state.hpp"
#include "dplan/sim/path_geometry.hpp"

namespace dplan::sim {

namespace {

using geometry::Polygon;
using geometry::Polyline;
using geometry::PreparedPolygon;
using geometry::Vec2;
using scenario::AgentCategory;
using scenario::Lane;

bool is_open_loop(AgentCategory c) {
  return c == AgentCategory::kPedestrian || c == AgentCategory::kBarrier ||
         c == AgentCategory::kConstructionSign || c == AgentCategory::kTrafficCone ||
         c == AgentCategory::kGenericObject;
}

struct Agent {
  std::int64_t track_id;
  double length;
  double width;
  double height;
  std::deque<const Lane*> route;  // at most 5 segments; the path is their baselines
  Polyline path;
  double progress = 0.0;
  double speed = 0.0;
  double target_speed = 10.0;
  // Box at first, then the projected footprint (the corridor ahead and the box, kept as two
  // parts: their union's distances and intersections are the parts' minimum / any).
  std::vector<PreparedPolygon> occupancy;
};

bool intersects(const PreparedPolygon& corridor, const std::vector<PreparedPolygon>& parts) {
  return std::any_of(parts.begin(), parts.end(),
                     [&](const PreparedPolygon& p) { return corridor.intersects(p); });
}

double distance(const std::vector<PreparedPolygon>& a, const std::vector<PreparedPolygon>& b) {
  double best = std::numeric_limits<double>::infinity();
  for (const auto& x : a) {
    for (const auto& y : b) best = std::min(best, x.distance(y));
  }
  return best;
}

class IdmAgentsObservation final : public Observation {
 public:
  IdmAgentsObservation(const scenario::Scenario& sc, std::size_t start, const IdmAgentsConfig& cfg)
      : sc_(sc), cfg_(cfg) {
    spawn(start);
    emit(start);
  }

  const Detections& detections() const override { return now_; }

  void update(const EgoDynamicState& ego, std::size_t next_step) override {
    const double dt = static_cast<double>(sc_.timestamps_us[next_step] - now_.time_us) * 1e-6;
    const auto vehicle = sc_.ego.vehicle;
    const geometry::OrientedBox ego_box = ego.footprint(vehicle);
    const Vec2 ego_center = ego_box.center.position();
    const double ego_speed = ego.speed();
    // 1-2. The shared occupancy: the ego, open-loop objects at the next step, the agents.
    std::vector<Occupant> others;
    others.push_back({Occupant::kEgo,
                      -1,
                      {PreparedPolygon(ego_box.polygon())},
                      ego_box.center.heading,
                      ego_speed});
    for (const auto& t : sc_.tracks) {
      if (!is_open_loop(t.category)) continue;
      if (const auto* s = t.at(next_step)) {
        others.push_back(
            {Occupant::kObject, t.id, {PreparedPolygon(s->box().polygon())}, s->heading, 0.0});
      }
    }
    // 3. Cull agents far from the ego.
    agents_.erase(std::remove_if(agents_.begin(), agents_.end(),
                                 [&](const Agent& a) {
                                   const Vec2 c = a.path.point_at(clamped(a));
                                   return geometry::distance(c, ego_center) > cfg_.radius_m;
                                 }),
                  agents_.end());
    // 4. Traffic lights at the next step.
    std::unordered_map<scenario::ElementId, scenario::TrafficLightState> lights;
    for (const auto& tl : sc_.traffic_lights) lights[tl.lane_connector_id] = tl.states[next_step];
    // 5. Sequential updates.
    const std::size_t first_agent = others.size();
    for (const Agent& a : agents_) {
      others.push_back(
          {Occupant::kAgent, a.track_id, a.occupancy, a.path.heading_at(clamped(a)), a.speed});
    }
    for (std::size_t k = 0; k < agents_.size(); ++k) {
      Agent& a = agents_[k];
      extend_route(a, lights);
      // b. Red-light stop lines on the agent's route are obstacles for it.
      std::vector<Occupant> stops;
      for (const Lane* seg : a.route) {
        if (!seg->is_connector) continue;
        auto it = lights.find(seg->id);
        if (it == lights.end() || it->second != scenario::TrafficLightState::kRed) continue;
        for (auto sl : seg->stop_line_ids) {
          if (const auto* stop = sc_.map.stop_line(sl)) {
            stops.push_back({Occupant::kStopLine, sl, {PreparedPolygon(stop->polygon)}, 0.0, 0.0});
          }
        }
      }
      // c. Lead search in the corridor ahead.
      const double here = clamped(a);
      const PreparedPolygon corridor(
          corridor_polygon(a.path, here, a.path.length(), 0.5 * a.width));
      const double heading = a.path.heading_at(here);
      double gap = std::numeric_limits<double>::infinity();
      double v_lead = 0.0;
      double rear = 0.0;
      auto consider = [&](const Occupant& o) {
        if (o.kind == Occupant::kAgent && o.id == a.track_id) return;
        if (!intersects(corridor, o.parts)) return;
        const double d = distance(a.occupancy, o.parts);
        if (d < gap) {
          gap = d;
          v_lead = (o.kind == Occupant::kEgo || o.kind == Occupant::kAgent)
                       ? o.speed * std::cos(geometry::angle_diff(o.heading, heading))
                       : 0.0;
        }
      };
      for (const auto& o : others) consider(o);
      for (const auto& o : stops) consider(o);
      if (!std::isfinite(gap)) {
        gap = a.path.length() - a.progress;
        v_lead = 0.0;
        rear = 0.5 * a.length;
      }
      // d. IDM (exponent 4), forward Euler.
      if (!a.route.empty() && a.route.back()->speed_limit_mps &&
          *a.route.back()->speed_limit_mps > 0.0) {
        a.target_speed = *a.route.back()->speed_limit_mps;
      }
      const double v = a.speed;
      const double s_star =
          cfg_.min_gap_to_lead_agent_m + v * cfg_.headway_time_s +
          v * (v - v_lead) / (2.0 * std::sqrt(cfg_.accel_max_mps2 * cfg_.decel_max_mps2));
      const double s = std::max(gap - rear, cfg_.min_gap_to_lead_agent_m);
      const double accel =
          std::clamp(cfg_.accel_max_mps2 *
                         (1.0 - std::pow(v / a.target_speed, 4.0) - (s_star / s) * (s_star / s)),
                     -cfg_.decel_max_mps2, cfg_.accel_max_mps2);
      a.progress += dt * v;
      a.speed = std::max(v + dt * accel, 0.0);
      // e. The new projected footprint replaces the old occupancy.
      a.occupancy = projected_footprint(a);
      others[first_agent + k] = {Occupant::kAgent, a.track_id, a.occupancy,
                                 a.path.heading_at(clamped(a)), a.speed};
    }
    emit(next_step);
  }

 private:
  struct Occupant {
    enum Kind { kEgo, kAgent, kObject, kStopLine } kind;
    std::int64_t id;
    std::vector<PreparedPolygon> parts;
    double heading;
    double speed;
  };

  static double clamped(const Agent& a) { return std::clamp(a.progress, 0.0, a.path.length()); }

  geometry::OrientedBox box_of(const Agent& a) const {
    const geometry::Pose2 p = a.path.pose_at(clamped(a));
    return {p, a.length, a.width};
  }

  std::vector<PreparedPolygon> projected_footprint(const Agent& a) const {
    const double s = clamped(a);
    Polygon ahead =
        corridor_polygon(a.path, std::max(0.0, s - 0.5 * a.length),
                         s + 0.5 * a.length + a.speed * cfg_.headway_time_s, 0.5 * a.width);
    std::vector<PreparedPolygon> parts{PreparedPolygon(box_of(a).polygon())};
    if (!ahead.empty()) parts.emplace_back(ahead);
    return parts;
  }

  void spawn(std::size_t start) {
    const auto vehicle = sc_.ego.vehicle;
    const auto ego_box = EgoDynamicState::from_log(sc_.ego.states[start], 0).footprint(vehicle);
    std::vector<PreparedPolygon> blockers{PreparedPolygon(ego_box.polygon())};
    for (const auto& t : sc_.tracks) {
      if (!is_open_loop(t.category)) continue;
      if (const auto* s = t.at(start)) blockers.emplace_back(s->box().polygon());
    }
    const double ego_speed = sc_.ego.states[start].speed();
    for (const auto& t : sc_.tracks) {
      if (t.category != AgentCategory::kVehicle) continue;
      const auto* s = t.at(start);
      if (s == nullptr) continue;
      const Vec2 c{s->x, s->y};
      std::vector<const Lane*> cands = sc_.map.lanes_containing(c, scenario::Layer::kLane);
      if (cands.empty() && sc_.map.in_intersection(c)) {
        cands = sc_.map.lanes_containing(c, scenario::Layer::kLaneConnector);
      }
      if (cands.empty()) continue;
      // nuPlan compares headings without wrapping; so do we.
      const Lane* best = nullptr;
      double best_err = std::numeric_limits<double>::infinity();
      for (const Lane* l : cands) {
        const double h = l->centerline.heading_at(l->centerline.project(c).s);
        const double err = std::abs(h - s->heading);
        if (err < best_err) {
          best_err = err;
          best = l;
        }
      }
      Agent a;
      a.track_id = t.id;
      a.length = s->length;
      a.width = s->width;
      a.height = s->height;
      a.route.push_back(best);
      a.path = best->centerline;
      a.progress = best->centerline.project(c).s;
      a.speed = std::isfinite(s->speed()) ? s->speed() : ego_speed;
      a.target_speed = best->speed_limit_mps && *best->speed_limit_mps > 0.0
                           ? *best->speed_limit_mps
                           : cfg_.target_velocity_mps;
      const PreparedPolygon snapped(box_of(a).polygon());
      bool blocked = false;
      for (const auto& b : blockers) blocked = blocked || snapped.intersects(b);
      for (const auto& other : agents_) blocked = blocked || intersects(snapped, other.occupancy);
      if (blocked) continue;
      a.occupancy = {snapped};
      agents_.push_back(std::move(a));
    }
  }

  void extend_route(
      Agent& a,
      const std::unordered_map<scenario::ElementId, scenario::TrafficLightState>& lights) {
    while (a.path.length() - a.progress <
           cfg_.minimum_path_length_m + a.target_speed * cfg_.headway_time_s) {
      const Lane* tip = a.route.back();
      const Lane* pick = nullptr;
      double best = std::numeric_limits<double>::infinity();
      for (auto id : tip->outgoing) {
        const Lane* next = sc_.map.lane(id);
        if (next == nullptr) continue;
        auto it = lights.find(next->id);
        const bool has_light = it != lights.end();
        if (next->is_connector && has_light) {
          if (it->second != scenario::TrafficLightState::kGreen) continue;
        } else if (has_light && it->second == scenario::TrafficLightState::kRed) {
          continue;
        }
        const double k = std::abs(curvature_at_start(next->centerline));
        if (k < best) {
          best = k;
          pick = next;
        }
      }
      if (pick == nullptr) return;
      // The path restarts at the agent: what is left of it, then the new baseline.
      a.path =
          concatenate(a.path.slice(std::clamp(a.progress, 0.0, a.path.length()), a.path.length()),
                      pick->centerline);
      a.progress = 0.0;
      a.route.push_back(pick);
      while (a.route.size() > 5) a.route.pop_front();
    }
  }

  void emit(std::size_t step) {
    now_.time_us = sc_.timestamps_us[step];
    now_.objects.clear();
    for (const Agent& a : agents_) {
      TrackedObject o;
      o.track_id = a.track_id;
      o.category = AgentCategory::kVehicle;
      o.box = box_of(a);
      o.velocity = geometry::unit_from_angle(o.box.center.heading) * a.speed;
      o.height = a.height;
      now_.objects.push_back(o);
    }
    // Open-loop objects are replayed; bicycles are neither replayed nor simulated.
    for (const auto& t : sc_.tracks) {
      if (!is_open_loop(t.category)) continue;
      if (const auto* s = t.at(step)) {
        TrackedObject o;
        o.track_id = t.id;
        o.category = t.category;
        o.box = s->box();
        o.velocity = scenario::is_static(t.category) ? Vec2{} : Vec2{s->vx, s->vy};
        o.height = s->height;
        now_.objects.push_back(o);
      }
    }
  }

  const scenario::Scenario& sc_;
  IdmAgentsConfig cfg_;
  std::vector<Agent> agents_;
  Detections now_;
};

}  // namespace

std::unique_ptr<Observation> make_idm_agents_observation(const scenario::Scenario& sc,
                                                         std::size_t start,
                                                         const IdmAgentsConfig& cfg) {
  return std::make_unique<IdmAgentsObservation>(sc, start, cfg);
}

}  // namespace dplan::sim

#include "dplan/deploy/planner.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <deque>
#include <map>
#include <set>
#include <unordered_map>
#include <utility>

#include "dplan/core/error.hpp"
#include "dplan/planners/diffusion_planner.hpp"
#include "dplan/scenario/map.hpp"
#include "dplan/sim/planner.hpp"

namespace dplan::deploy {

namespace {

constexpr std::size_t kHistory = 22;       // 2.1 s at 0.1 s, the current state last
constexpr std::int64_t kStepUs = 100'000;  // the model's 0.1-s frames
constexpr std::int64_t kStepToleranceUs = 1'000;
constexpr double kDefaultHalfWidthM = 1.75;  // a missing boundary: the centre line offset

std::vector<geometry::Vec2> points(const std::vector<Point>& in) {
  std::vector<geometry::Vec2> out;
  out.reserve(in.size());
  for (const Point& p : in) out.push_back({p.x, p.y});
  return out;
}

scenario::AgentCategory category(ObjectType t) {
  switch (t) {
    case ObjectType::kVehicle:
      return scenario::AgentCategory::kVehicle;
    case ObjectType::kPedestrian:
      return scenario::AgentCategory::kPedestrian;
    case ObjectType::kBicycle:
      return scenario::AgentCategory::kBicycle;
    case ObjectType::kStatic:
      break;
  }
  return scenario::AgentCategory::kGenericObject;
}

bool finite(const EgoState& e) {
  const std::initializer_list<double> values{e.time_s,     e.x,         e.y,
                                             e.heading,    e.speed_mps, e.lateral_speed_mps,
                                             e.accel_mps2, e.yaw_rate,  e.steering_angle};
  return std::all_of(values.begin(), values.end(), [](double v) { return std::isfinite(v); });
}

}  // namespace

struct Planner::Impl {
  Config config;
  std::unique_ptr<planners::DiffusionPlanner> planner;
  std::optional<scenario::Map> map;
  std::unordered_map<std::int64_t, scenario::ElementId> roadblock_of_group;
  sim::PlannerInitialization init;
  std::deque<sim::EgoDynamicState> ego;
  std::deque<sim::Detections> frames;
  std::size_t iteration = 0;

  void initialize() {
    init.map = map ? &*map : nullptr;
    if (init.map != nullptr) planner->initialize(init);
    reset();
  }
  void reset() {
    ego.clear();
    frames.clear();
    iteration = 0;
  }
};

Planner::Planner(Config config) : impl_(std::make_unique<Impl>()) {
  impl_->config = std::move(config);
  const Config& c = impl_->config;
  if (!(c.wheelbase_m > 0.0)) throw ConfigError("deploy::Config", "wheelbase_m", "must be > 0");
  planners::DiffusionPlannerConfig pc;
  pc.checkpoint = c.model_path;
  pc.samples = c.samples;
  pc.temperature = c.temperature;
  pc.seed = c.seed;
  pc.guide = c.guidance;
  pc.threads = c.threads;
  impl_->planner = std::make_unique<planners::DiffusionPlanner>(pc);
  impl_->init.vehicle = scenario::VehicleParameters::pacifica();
  impl_->init.vehicle.wheelbase_m = c.wheelbase_m;
}

Planner::~Planner() = default;
Planner::Planner(Planner&&) noexcept = default;
Planner& Planner::operator=(Planner&&) noexcept = default;

void Planner::set_map(const RoadMap& road) {
  scenario::MapData data;
  data.name = road.name;
  std::set<std::int64_t> ids;
  std::int64_t max_id = 0;
  for (const Lane& l : road.lanes) {
    const std::string where = fmt::format("lanes[id {}]", l.id);
    if (l.centerline.size() < 2)
      throw ConfigError("deploy::RoadMap", where + ".centerline", "needs at least 2 points");
    if (!ids.insert(l.id).second) throw ConfigError("deploy::RoadMap", where, "duplicate lane id");
    max_id = std::max(max_id, l.id);
  }
  // Lane groups become roadblocks (connectors' groups roadblock connectors), numbered after
  // the lanes so that their ids never meet.
  impl_->roadblock_of_group.clear();
  std::map<std::int64_t, scenario::Roadblock> blocks;
  std::unordered_map<std::int64_t, std::int64_t> group_of_lane;
  for (const Lane& l : road.lanes) {
    if (l.group < 0) continue;
    group_of_lane[l.id] = l.group;
    auto [it, inserted] = blocks.try_emplace(l.group);
    if (inserted) {
      it->second.id = max_id + static_cast<std::int64_t>(blocks.size());
      impl_->roadblock_of_group[l.group] = it->second.id;
    }
    it->second.lane_ids.push_back(l.id);
    it->second.is_connector = it->second.is_connector || l.is_connector;
  }
  std::unordered_map<std::int64_t, std::vector<std::int64_t>> incoming;
  for (const Lane& l : road.lanes) {
    for (std::int64_t s : l.successors) incoming[s].push_back(l.id);
  }
  for (const Lane& l : road.lanes) {
    scenario::Lane out;
    out.id = l.id;
    out.source_id = std::to_string(l.id);
    out.is_connector = l.is_connector;
    const auto center = points(l.centerline);
    out.centerline = geometry::Polyline(center);
    out.left_boundary = geometry::Polyline(
        l.left_boundary.size() >= 2 ? points(l.left_boundary)
                                    : geometry::offset_polyline(center, kDefaultHalfWidthM));
    out.right_boundary = geometry::Polyline(
        l.right_boundary.size() >= 2 ? points(l.right_boundary)
                                     : geometry::offset_polyline(center, -kDefaultHalfWidthM));
    out.speed_limit_mps = l.speed_limit_mps;
    out.roadblock_id = l.group >= 0 ? impl_->roadblock_of_group.at(l.group) : scenario::kNoId;
    out.outgoing = l.successors;
    out.incoming = incoming[l.id];
    out.left_neighbor = l.left_neighbor;
    out.right_neighbor = l.right_neighbor;
    (l.is_connector ? data.lane_connectors : data.lanes).push_back(std::move(out));
    for (std::int64_t s : l.successors) {
      const auto from = group_of_lane.find(l.id), to = group_of_lane.find(s);
      if (from == group_of_lane.end() || to == group_of_lane.end() || from->second == to->second)
        continue;
      auto& a = blocks.at(from->second);
      auto& b = blocks.at(to->second);
      if (std::find(a.outgoing.begin(), a.outgoing.end(), b.id) == a.outgoing.end())
        a.outgoing.push_back(b.id);
      if (std::find(b.incoming.begin(), b.incoming.end(), a.id) == b.incoming.end())
        b.incoming.push_back(a.id);
    }
  }
  for (auto& [group, b] : blocks)
    (b.is_connector ? data.roadblock_connectors : data.roadblocks).push_back(std::move(b));
  impl_->map.emplace(std::move(data));
  impl_->init.route = {};
  impl_->initialize();
}

void Planner::set_route(const std::vector<std::int64_t>& groups) {
  impl_->init.route = {};
  for (std::int64_t g : groups) {
    const auto it = impl_->roadblock_of_group.find(g);
    if (it != impl_->roadblock_of_group.end())
      impl_->init.route.roadblock_ids.push_back(it->second);
  }
  impl_->initialize();
}

void Planner::reset() { impl_->reset(); }

Plan Planner::plan(const EgoState& e, const std::vector<Object>& objects) {
  Impl& s = *impl_;
  if (!s.map) throw Error("deploy::Planner::plan: no map (set_map first)");
  if (!finite(e)) throw Error("deploy::Planner::plan: the ego state is not finite");
  const auto t_us = static_cast<std::int64_t>(std::llround(e.time_s * 1e6));
  if (!s.ego.empty() && std::llabs(t_us - s.ego.back().time_us - kStepUs) > kStepToleranceUs)
    s.reset();  // not the next 0.1-s frame: a new history
  sim::EgoDynamicState now;
  now.time_us = t_us;
  now.rear_axle = {e.x, e.y, e.heading};
  now.v_lon = e.speed_mps;
  now.v_lat = e.lateral_speed_mps;
  now.a_lon = e.accel_mps2;
  now.yaw_rate = e.yaw_rate;
  now.steering_angle = e.steering_angle;
  sim::Detections frame;
  frame.time_us = t_us;
  for (const Object& o : objects) {
    sim::TrackedObject t;
    t.track_id = o.id;
    t.category = category(o.type);
    t.box = {{o.x, o.y, o.heading}, o.length, o.width};
    t.velocity = {o.vx, o.vy};
    frame.objects.push_back(t);
  }
  s.ego.push_back(now);
  s.frames.push_back(std::move(frame));
  while (s.ego.size() > kHistory) {
    s.ego.pop_front();
    s.frames.pop_front();
  }
  sim::PlannerInput in;
  in.iteration = s.iteration++;
  in.time_us = t_us;
  in.ego_history = &s.ego;
  in.observation_history = &s.frames;
  const sim::PlannerOutput out = s.planner->compute_trajectory(in);
  Plan p;
  p.status = out.status == sim::PlanStatus::kOk ? Status::kOk : Status::kFallback;
  p.message = out.message;
  for (const auto& st : out.trajectory.states()) {
    p.trajectory.push_back({static_cast<double>(st.time_us - t_us) * 1e-6, st.rear_axle.x,
                            st.rear_axle.y, st.rear_axle.heading, st.v_lon, st.a_lon});
  }
  return p;
}

}  // namespace dplan::deploy

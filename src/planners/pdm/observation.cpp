#include "dplan/planners/pdm/observation.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <sstream>

#include "dplan/core/error.hpp"
#include "geometry/detail/boost_types.hpp"
#include "planners/pdm/detail/fast_geometry.hpp"

namespace dplan::planners::pdm {

using geometry::OrientedBox;
using geometry::Vec2;
using scenario::AgentCategory;

std::string ObjectToken::to_string() const {
  return red_light() ? "red_light_" + std::to_string(id) : std::to_string(id);
}

void ForecastConfig::validate() const {
  if (!(map_radius_m > 0.0)) throw ConfigError("pdm forecast", "map_radius_m", "must be > 0");
  if (!(interval_s > 0.0)) throw ConfigError("pdm forecast", "interval_s", "must be > 0");
  if (proposal_num_poses < 2 || trajectory_num_poses < proposal_num_poses) {
    throw ConfigError("pdm forecast", "num_poses",
                      "need 2 <= proposal_num_poses <= trajectory_num_poses");
  }
  if (sample_resolution < 1) throw ConfigError("pdm forecast", "sample_resolution", "must be >= 1");
  if (max_vehicles < 0 || max_pedestrians < 0 || max_bicycles < 0 || max_static_objects < 0) {
    throw ConfigError("pdm forecast", "max_*", "caps must be >= 0");
  }
}

std::string ForecastConfig::to_string() const {
  std::ostringstream s;
  s << "ForecastConfig(map_radius_m=" << map_radius_m << ", interval_s=" << interval_s
    << ", proposal_num_poses=" << proposal_num_poses
    << ", trajectory_num_poses=" << trajectory_num_poses
    << ", sample_resolution=" << sample_resolution << ", max_vehicles=" << max_vehicles
    << ", max_pedestrians=" << max_pedestrians << ", max_bicycles=" << max_bicycles
    << ", max_static_objects=" << max_static_objects << ")";
  return s.str();
}

int ForecastConfig::observation_samples() const {
  const int one_second = static_cast<int>(1.0 / interval_s);
  const int with_ttc = proposal_num_poses + one_second;
  return with_ttc > trajectory_num_poses ? with_ttc : trajectory_num_poses;
}

PdmObservation::PdmObservation(ForecastConfig config) : config_(config) { config_.validate(); }

void PdmObservation::reset() {
  entries_.clear();
  first_red_light_ = 0;
  collided_.clear();
}

bool PdmObservation::collided(const ObjectToken& token) const {
  return std::find(collided_.begin(), collided_.end(), token) != collided_.end();
}

std::size_t PdmObservation::num_maps() const {
  // np.arange(0, samples + res, res)
  const int samples = config_.observation_samples();
  const int res = config_.sample_resolution;
  return static_cast<std::size_t>((samples + res + res - 1) / res);
}

std::size_t PdmObservation::map_index(int step) const {
  const int res = config_.sample_resolution;
  if (step < 0 || step >= config_.observation_samples() + res) {
    throw Error("PdmObservation: step " + std::to_string(step) + " out of range");
  }
  return static_cast<std::size_t>(step / res);
}

double PdmObservation::map_time_s(std::size_t map) const {
  return static_cast<double>(map * static_cast<std::size_t>(config_.sample_resolution)) *
         config_.interval_s;
}

OrientedBox PdmObservation::box(std::size_t i, int step) const {
  const Entry& e = entries_.at(i);
  if (e.token.red_light()) throw Error("PdmObservation::box: entry is a red light");
  const double t = map_time_s(map_index(step));
  OrientedBox b = e.box;
  b.center.x += t * e.dxy.x;
  b.center.y += t * e.dxy.y;
  return b;
}

Vec2 PdmObservation::centroid(std::size_t i, int step) const {
  const Entry& e = entries_.at(i);
  if (e.token.red_light()) return e.centroid;
  return box(i, step).center.position();
}

void PdmObservation::intersecting_objects(int step, const OrientedBox& ego,
                                          std::vector<std::size_t>* out) const {
  const double t = map_time_s(map_index(step));
  const Vec2 c = ego.center.position();
  const double r = ego.circumradius();
  const std::array<Vec2, 4> ego_corners = ego.corners();
  for (std::size_t i = 0; i < first_red_light_; ++i) {
    const Entry& e = entries_[i];
    const Vec2 center{e.box.center.x + t * e.dxy.x, e.box.center.y + t * e.dxy.y};
    const double reach = r + e.radius;
    const double dx = center.x - c.x;
    const double dy = center.y - c.y;
    if (dx * dx + dy * dy > reach * reach) continue;
    const std::array<Vec2, 4> corners{center + e.corner_offsets[0], center + e.corner_offsets[1],
                                      center + e.corner_offsets[2], center + e.corner_offsets[3]};
    if (detail::convex_quads_intersect(ego_corners, corners)) out->push_back(i);
  }
}

std::vector<std::size_t> PdmObservation::intersecting(int step, const OrientedBox& ego) const {
  std::vector<std::size_t> out;
  intersecting_objects(step, ego, &out);
  if (first_red_light_ < entries_.size()) {
    const geometry::Polygon ego_poly = ego.polygon();
    const Vec2 c = ego.center.position();
    for (std::size_t i = first_red_light_; i < entries_.size(); ++i) {
      const Entry& e = entries_[i];
      if (geometry::distance(c, e.centroid) > ego.circumradius() + e.radius) continue;
      if (e.polygon.intersects(ego_poly)) out.push_back(i);
    }
  }
  return out;
}

void PdmObservation::update(const sim::EgoDynamicState& ego,
                            const scenario::VehicleParameters& vehicle,
                            const sim::Detections& detections,
                            const std::vector<sim::TrafficLightStatus>& traffic_lights,
                            const PdmRoute& route) {
  entries_.clear();
  const OrientedBox ego_box = ego.footprint(vehicle);
  const Vec2 ego_center = ego_box.center.position();

  // PDMObjectManager: objects within the radius and not collided before, by class.
  struct Candidate {
    Entry entry;
    double distance;
  };
  std::vector<Candidate> statics;
  std::vector<Candidate> vehicles;
  std::vector<Candidate> pedestrians;
  std::vector<Candidate> bicycles;
  for (const sim::TrackedObject& o : detections.objects) {
    const double d = geometry::distance(ego_center, o.box.center.position());
    if (d > config_.map_radius_m) continue;
    const ObjectToken token{ObjectToken::Kind::kTrack, o.track_id};
    if (collided(token)) continue;
    Entry e;
    e.token = token;
    e.category = o.category;
    e.is_agent = o.is_agent();
    e.box = o.box;
    e.speed = o.speed();
    e.heading = o.box.center.heading;
    e.radius = o.box.circumradius();
    const auto corners = o.box.corners();
    for (std::size_t k = 0; k < 4; ++k) e.corner_offsets[k] = corners[k] - o.box.center.position();
    if (e.is_agent) {
      const double velocity_angle = std::atan2(o.velocity.y, o.velocity.x);
      const bool forward =
          std::abs(geometry::wrap_angle(e.heading - velocity_angle)) < geometry::kPi / 2;
      const double track_heading =
          forward ? e.heading : geometry::wrap_angle(e.heading + geometry::kPi);
      e.dxy = {std::cos(track_heading) * e.speed, std::sin(track_heading) * e.speed};
    }
    Candidate c{std::move(e), d};
    switch (o.category) {
      case AgentCategory::kVehicle:
        vehicles.push_back(std::move(c));
        break;
      case AgentCategory::kPedestrian:
        pedestrians.push_back(std::move(c));
        break;
      case AgentCategory::kBicycle:
        bicycles.push_back(std::move(c));
        break;
      default:
        statics.push_back(std::move(c));
        break;
    }
  }
  auto take_nearest = [this](std::vector<Candidate>& list, int cap) {
    std::stable_sort(list.begin(), list.end(), [](const Candidate& a, const Candidate& b) {
      return a.distance < b.distance;
    });
    const std::size_t n = std::min(list.size(), static_cast<std::size_t>(cap));
    for (std::size_t i = 0; i < n; ++i) entries_.push_back(std::move(list[i].entry));
  };
  take_nearest(statics, config_.max_static_objects);
  take_nearest(vehicles, config_.max_vehicles);
  take_nearest(pedestrians, config_.max_pedestrians);
  take_nearest(bicycles, config_.max_bicycles);
  first_red_light_ = entries_.size();

  // Red on-route lane connectors.
  for (const sim::TrafficLightStatus& tl : traffic_lights) {
    if (tl.state != scenario::TrafficLightState::kRed) continue;
    const scenario::Lane* connector = route.lane(tl.lane_connector_id);
    if (connector == nullptr || connector->polygon.empty()) continue;
    Entry e;
    e.token = {ObjectToken::Kind::kRedLight, tl.lane_connector_id};
    e.polygon = connector->polygon;
    e.centroid = connector->polygon.centroid();
    for (const Vec2& v : e.polygon.outer)
      e.radius = std::max(e.radius, geometry::distance(v, e.centroid));
    entries_.push_back(std::move(e));
  }

  // Ids touching the ego footprint now are ignored from here on.
  namespace bg = boost::geometry;
  const geometry::Polygon ego_poly = ego_box.polygon();
  for (std::size_t i : intersecting(0, ego_box)) {
    const Entry& e = entries_[i];
    if (e.token.red_light() &&
        !bg::within(geometry::detail::to_boost(ego_poly), geometry::detail::to_boost(e.polygon))) {
      continue;
    }
    collided_.push_back(e.token);
  }
}

}  // namespace dplan::planners::pdm

// PDM's forecast of the other road users (PDMObservation + PDMObjectManager): the objects within
// the map radius, capped per class nearest first, moved at constant velocity along their box
// heading (flipped when they drive backwards), plus the polygons of red on-route lane connectors,
// as occupancy maps every 0.2 s (../shared/spec/nuplan_closed_loop.md, section 4.3).
//
//   pdm::PdmObservation obs;                          // keeps collided ids across iterations
//   obs.update(ego, vehicle, detections, lights, route);
//   const std::size_t m = obs.map_index(7);           // step 7 (0.7 s) -> map 3 (0.6 s)
//   geometry::OrientedBox b = obs.box(i, 7);          // object i at that map's time
//   std::vector<std::size_t> hits = obs.intersecting(7, ego_box);
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "dplan/geometry/box.hpp"
#include "dplan/planners/pdm/route.hpp"
#include "dplan/sim/ego_state.hpp"
#include "dplan/sim/observation.hpp"

namespace dplan::planners::pdm {

/// An occupancy-map key: a track or a red light ("red_light_<lane connector id>" in tuplan).
struct ObjectToken {
  enum class Kind : std::uint8_t { kTrack, kRedLight };
  Kind kind = Kind::kTrack;
  std::int64_t id = 0;  ///< track id or lane connector id

  bool red_light() const { return kind == Kind::kRedLight; }
  bool operator==(const ObjectToken& o) const { return kind == o.kind && id == o.id; }
  bool operator!=(const ObjectToken& o) const { return !(*this == o); }
  std::string to_string() const;
};

struct ForecastConfig {
  double map_radius_m = 50.0;
  double interval_s = 0.1;  ///< simulation step
  int proposal_num_poses = 40;
  int trajectory_num_poses = 80;
  int sample_resolution = 2;  ///< one occupancy map every 2 steps (0.2 s)
  int max_vehicles = 50;
  int max_pedestrians = 25;
  int max_bicycles = 10;
  int max_static_objects = 50;
  void validate() const;
  std::string to_string() const;
  /// Steps covered: max(proposal + 1 s, trajectory) = 80.
  int observation_samples() const;
};

class PdmObservation {
 public:
  /// One entry of every occupancy map: static objects first, then vehicles, pedestrians and
  /// bicycles (each nearest first), then red lights.
  struct Entry {
    ObjectToken token;
    scenario::AgentCategory category = scenario::AgentCategory::kVehicle;
    bool is_agent = false;      ///< vehicle, pedestrian or bicycle (nuPlan's Agent)
    geometry::OrientedBox box;  ///< objects: the box now
    geometry::Vec2 dxy;         ///< objects: forecast velocity (flip rule applied), m/s
    double speed = 0.0;         ///< objects: |v| now
    double heading = 0.0;       ///< objects: box heading now
    geometry::Polygon polygon;  ///< red lights: the connector polygon
    geometry::Vec2 centroid;    ///< red lights: its centroid
    double radius = 0.0;        ///< circumradius (objects) or bounding radius (red lights)
    std::array<geometry::Vec2, 4> corner_offsets{};  ///< objects: corners - centre (FL, RL, RR, FR)
  };

  explicit PdmObservation(ForecastConfig config = {});

  /// Forgets the collided ids (a new scenario).
  void reset();
  /// Rebuilds the forecast from the current objects and traffic lights, then adds the ids
  /// whose geometry intersects the ego footprint at t = 0 to the collided ids (red lights only
  /// when the footprint lies within the polygon).
  void update(const sim::EgoDynamicState& ego, const scenario::VehicleParameters& vehicle,
              const sim::Detections& detections,
              const std::vector<sim::TrafficLightStatus>& traffic_lights, const PdmRoute& route);

  const ForecastConfig& config() const { return config_; }
  const std::vector<Entry>& entries() const { return entries_; }
  std::size_t size() const { return entries_.size(); }
  /// Number of occupancy maps (41: t = 0, 0.2, ..., 8.0 s).
  std::size_t num_maps() const;
  /// The map used for a 0.1 s step index: step / 2. Throws dplan::Error past the last one.
  std::size_t map_index(int step) const;
  /// Time of a map, s: float(sample) * interval with sample = map * resolution.
  double map_time_s(std::size_t map) const;

  /// Object entry i at step `step` (its box translated by dxy * map time). Not for red lights.
  geometry::OrientedBox box(std::size_t i, int step) const;
  /// Centroid of entry i's geometry at `step`.
  geometry::Vec2 centroid(std::size_t i, int step) const;
  /// Entries whose geometry at `step` intersects `ego` (touching counts), in entry order.
  std::vector<std::size_t> intersecting(int step, const geometry::OrientedBox& ego) const;
  /// Entries at `step` that are objects (not red lights) and intersect `ego`, appended to `out`.
  void intersecting_objects(int step, const geometry::OrientedBox& ego,
                            std::vector<std::size_t>* out) const;

  const std::vector<ObjectToken>& collided_tokens() const { return collided_; }
  bool collided(const ObjectToken& token) const;

 private:
  ForecastConfig config_;
  std::vector<Entry> entries_;
  std::size_t first_red_light_ = 0;  ///< entries_[first_red_light_...] are red lights
  std::vector<ObjectToken> collided_;
};

}  // namespace dplan::planners::pdm

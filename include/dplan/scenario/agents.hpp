// Tracked objects (agents and static objects) and the ego vehicle, per time step.
//
//   Track car{/*id=*/7, "veh_7", AgentCategory::kVehicle, {}};
//   car.states.resize(scenario.num_steps());      // invalid until filled
//   car.states[10] = AgentState{x, y, heading, vx, vy, 4.6, 1.9, 1.6, true};
//   geometry::OrientedBox box = car.states[10].box();
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "dplan/geometry/box.hpp"

namespace dplan::scenario {

enum class AgentCategory : std::uint8_t {
  kVehicle = 0,
  kPedestrian = 1,
  kBicycle = 2,
  kTrafficCone = 3,
  kBarrier = 4,
  kConstructionSign = 5,
  kGenericObject = 6,
};

const char* to_string(AgentCategory c);
/// Parses the names written by to_string ("vehicle", "pedestrian", ...); nullopt if unknown.
std::optional<AgentCategory> parse_agent_category(const std::string& name);
/// Static objects never move: cones, barriers, construction signs, generic objects.
bool is_static(AgentCategory c);

/// One object at one step. Position is the box centre; velocity is in the world frame.
struct AgentState {
  double x = 0.0;  ///< box centre, m
  double y = 0.0;
  double heading = 0.0;  ///< rad, counter-clockwise from +x
  double vx = 0.0;       ///< world frame, m/s
  double vy = 0.0;
  double length = 0.0;  ///< m
  double width = 0.0;
  double height = 0.0;
  bool valid = false;

  geometry::OrientedBox box() const { return {{x, y, heading}, length, width}; }
  double speed() const;
};

struct Track {
  std::int64_t id = 0;    ///< unique within the scenario
  std::string source_id;  ///< the id in the source data
  AgentCategory category = AgentCategory::kVehicle;
  std::vector<AgentState> states;  ///< one per scenario step

  /// The state at `step` if it is valid.
  const AgentState* at(std::size_t step) const {
    return step < states.size() && states[step].valid ? &states[step] : nullptr;
  }
  std::size_t valid_count() const;
};

/// Ego vehicle dimensions. Defaults are nuPlan's Chrysler Pacifica.
struct VehicleParameters {
  std::string name = "pacifica";
  double width_m = 2.297;
  double length_m = 5.176;
  double height_m = 1.777;
  double wheelbase_m = 3.089;
  double rear_axle_to_front_m = 4.049;  ///< rear axle to front bumper
  double rear_axle_to_rear_m = 1.127;   ///< rear axle to rear bumper
  double cog_from_rear_axle_m = 1.67;

  /// Rear axle to the box centre: length/2 - rear overhang (1.461 m for the Pacifica).
  double rear_axle_to_center_m() const { return 0.5 * length_m - rear_axle_to_rear_m; }
  /// Throws dplan::Error when a dimension is not positive or the overhangs do not add up.
  void validate() const;

  static VehicleParameters pacifica();
  /// The paper's delivery vehicle: 1.03 m wide, 2.34 m long, 1.20 m wheelbase.
  static VehicleParameters delivery_vehicle();
};

/// Ego state at one step. The pose is the rear axle; velocity and acceleration are in the
/// ego's body frame (x forward, y left), as in nuPlan's ego_pose table.
struct EgoState {
  double x = 0.0;  ///< rear axle, m
  double y = 0.0;
  double heading = 0.0;  ///< rad
  double v_lon = 0.0;    ///< body frame, m/s
  double v_lat = 0.0;
  double a_lon = 0.0;  ///< body frame, m/s^2
  double a_lat = 0.0;
  double steering_angle = 0.0;  ///< rad (0 when unknown)
  double yaw_rate = 0.0;        ///< rad/s
  bool valid = false;

  geometry::Pose2 rear_axle() const { return {x, y, heading}; }
  double speed() const;
};

struct EgoTrack {
  VehicleParameters vehicle;
  std::vector<EgoState> states;  ///< one per scenario step
  std::string source_id;         ///< the source's id of the ego track
  bool inferred = false;         ///< true when the source did not mark the ego (see notes)

  /// Centre pose (rear axle moved forward by rear_axle_to_center_m).
  geometry::Pose2 center(std::size_t step) const;
  geometry::OrientedBox box(std::size_t step) const;
};

}  // namespace dplan::scenario

// The Diffusion Planner for a driving stack, in the stack's own terms: lanes as point lists
// with their successors and groups, objects as boxes with velocities, the ego as a rear-axle
// state, called every 0.1 s; no scenario store, no dplan map or simulator types. The planner
// keeps the 2.1 s of history the model reads.
//
//   deploy::Planner planner({.model_path = "share/dplan/models/dplan-world.dpt"});
//   planner.set_map(road);                   // lanes: id, centre line, boundaries, successors
//   planner.set_route({10, 11, 12});          // the lane groups (roadblocks) to follow
//   deploy::Plan p = planner.plan(ego_now, objects_now);   // every 0.1 s
//   if (p.status != deploy::Status::kOk) ...  // a braking fallback, with the reason
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace dplan::deploy {

struct Point {
  double x = 0.0;  ///< world frame, metres
  double y = 0.0;
};

/// A lane or a connector (a lane through a junction). Lanes of one `group` run side by side
/// (nuPlan's roadblock, a lane group); a route is a sequence of groups.
struct Lane {
  std::int64_t id = 0;
  std::vector<Point> centerline;  ///< in the driving direction, >= 2 points
  std::vector<Point> left_boundary;
  std::vector<Point> right_boundary;
  std::optional<double> speed_limit_mps;
  std::int64_t group = -1;  ///< its lane group (required for a route through it)
  std::vector<std::int64_t> successors;
  std::int64_t left_neighbor = -1;  ///< the adjacent lane of the same direction, or -1
  std::int64_t right_neighbor = -1;
  bool is_connector = false;
};

struct RoadMap {
  std::string name;
  std::vector<Lane> lanes;
};

enum class ObjectType { kVehicle, kPedestrian, kBicycle, kStatic };

/// A tracked object now: its box centre, heading, size and velocity (world frame).
struct Object {
  std::int64_t id = 0;
  ObjectType type = ObjectType::kVehicle;
  double x = 0.0, y = 0.0, heading = 0.0;
  double vx = 0.0, vy = 0.0;
  double length = 4.5, width = 2.0;
};

/// The ego now: rear axle, world frame; speeds and accelerations along the body.
struct EgoState {
  double time_s = 0.0;
  double x = 0.0, y = 0.0, heading = 0.0;
  double speed_mps = 0.0;
  double lateral_speed_mps = 0.0;
  double accel_mps2 = 0.0;
  double yaw_rate = 0.0;
  double steering_angle = 0.0;
};

struct Config {
  std::string model_path;  ///< .dpt or official .npz; empty: the installed model
  std::int64_t samples = 1;
  double temperature = 0.5;
  std::uint64_t seed = 0;
  std::vector<std::string> guidance;  ///< --guide specs ("collision", "comfort,motion=0", ...)
  int threads = 1;                    ///< libtorch threads while planning (restored after)
  double wheelbase_m = 3.089;
};

enum class Status { kOk, kFallback };

struct TrajectoryPoint {
  double t_s = 0.0;                        ///< seconds from now
  double x = 0.0, y = 0.0, heading = 0.0;  ///< rear axle, world frame
  double speed_mps = 0.0;
  double accel_mps2 = 0.0;
};

struct Plan {
  Status status = Status::kOk;
  std::string message;                      ///< why, when not ok
  std::vector<TrajectoryPoint> trajectory;  ///< now, then 0.1 s ... 8 s
};

class Planner {
 public:
  /// Loads the model; throws dplan::CheckpointError / dplan::ConfigError naming the problem.
  explicit Planner(Config config);
  ~Planner();
  Planner(const Planner&) = delete;
  Planner& operator=(const Planner&) = delete;
  Planner(Planner&&) noexcept;
  Planner& operator=(Planner&&) noexcept;

  /// The road network (replaces the previous one and clears the history). Throws
  /// dplan::ConfigError naming the lane for a lane with fewer than 2 points or a duplicate id.
  void set_map(const RoadMap& road);
  /// The lane groups to follow, in order (unknown ones are dropped, as the stack may send a
  /// longer route than the map it gave).
  void set_route(const std::vector<std::int64_t>& groups);
  /// One plan for now. Call it every 0.1 s; the planner keeps the last 2.1 s of states and
  /// objects (a time step that is not 0.1 s after the previous one starts a new history).
  /// Throws dplan::Error without a map or for a non-finite ego state.
  Plan plan(const EgoState& ego, const std::vector<Object>& objects);
  /// Forgets the history (a new drive).
  void reset();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dplan::deploy

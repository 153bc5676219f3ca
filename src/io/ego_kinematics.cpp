#include "io/ego_kinematics.hpp"

#include <cmath>

#include "dplan/geometry/vec2.hpp"

namespace dplan::io {

using geometry::Vec2;

scenario::VehicleParameters vehicle_from_box(double length_m, double width_m, double height_m) {
  const scenario::VehicleParameters pacifica;
  scenario::VehicleParameters v;
  v.name = "logged";
  v.length_m = length_m;
  v.width_m = width_m;
  v.height_m = height_m > 0.0 ? height_m : pacifica.height_m;
  const double scale = length_m / pacifica.length_m;
  v.wheelbase_m = pacifica.wheelbase_m * scale;
  v.rear_axle_to_rear_m = pacifica.rear_axle_to_rear_m * scale;
  v.rear_axle_to_front_m = length_m - v.rear_axle_to_rear_m;
  v.cog_from_rear_axle_m = pacifica.cog_from_rear_axle_m * scale;
  return v;
}

std::vector<scenario::EgoState> ego_states_from_track(
    const std::vector<scenario::AgentState>& track, const scenario::VehicleParameters& vehicle,
    const std::vector<double>& times_s) {
  const std::size_t n = track.size();
  std::vector<scenario::EgoState> out(n);
  const double back = vehicle.rear_axle_to_center_m();
  // Unwrapped headings so that differences across +-pi are right.
  std::vector<double> heading(n, 0.0);
  for (std::size_t i = 0; i < n; ++i) heading[i] = track[i].heading;
  for (std::size_t i = 0; i < n; ++i) {
    const auto& s = track[i];
    auto& e = out[i];
    e.valid = s.valid;
    if (!s.valid) continue;
    const geometry::Pose2 center{s.x, s.y, s.heading};
    const geometry::Pose2 axle = center.advanced(-back);
    e.x = axle.x;
    e.y = axle.y;
    e.heading = geometry::wrap_angle(s.heading);
    // Central differences over valid neighbours (one-sided at the ends of a valid run).
    const std::size_t lo = (i > 0 && track[i - 1].valid) ? i - 1 : i;
    const std::size_t hi = (i + 1 < n && track[i + 1].valid) ? i + 1 : i;
    const double span = times_s[hi] - times_s[lo];
    Vec2 accel_world;
    double yaw_rate = 0.0;
    if (hi != lo && span > 0.0) {
      accel_world = Vec2{track[hi].vx - track[lo].vx, track[hi].vy - track[lo].vy} / span;
      yaw_rate = geometry::angle_diff(heading[hi], heading[lo]) / span;
    }
    // The rear axle moves with the centre's velocity minus the rotation about it.
    const Vec2 v_center{s.vx, s.vy};
    const Vec2 v_axle =
        v_center - Vec2{-std::sin(s.heading), std::cos(s.heading)} * (yaw_rate * back);
    const Vec2 v_body = v_axle.rotated(-s.heading);
    const Vec2 a_body = accel_world.rotated(-s.heading);
    e.v_lon = v_body.x;
    e.v_lat = v_body.y;
    e.a_lon = a_body.x;
    e.a_lat = a_body.y;
    e.yaw_rate = yaw_rate;
    e.steering_angle = 0.0;
  }
  return out;
}

}  // namespace dplan::io

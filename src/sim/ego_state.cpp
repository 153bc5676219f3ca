#include "dplan/sim/ego_state.hpp"

#include <algorithm>
#include <cmath>

#include "dplan/core/error.hpp"

namespace dplan::sim {

double EgoDynamicState::speed() const { return std::hypot(v_lon, v_lat); }

geometry::Vec2 EgoDynamicState::center_velocity(const scenario::VehicleParameters& v) const {
  return {v_lon, v_lat + yaw_rate * v.rear_axle_to_center_m()};
}

geometry::Vec2 EgoDynamicState::center_acceleration(const scenario::VehicleParameters& v) const {
  const double d = v.rear_axle_to_center_m();
  return {a_lon + d * yaw_rate * yaw_rate + d * yaw_accel, a_lat};
}

EgoDynamicState EgoDynamicState::from_log(const scenario::EgoState& s, std::int64_t time_us) {
  EgoDynamicState out;
  out.time_us = time_us;
  out.rear_axle = s.rear_axle();
  out.v_lon = s.v_lon;
  out.v_lat = s.v_lat;
  out.a_lon = s.a_lon;
  out.a_lat = s.a_lat;
  return out;
}

Trajectory::Trajectory(std::vector<EgoDynamicState> states) : states_(std::move(states)) {
  if (states_.empty()) throw Error("Trajectory: no states");
  unwrapped_heading_.resize(states_.size());
  for (std::size_t i = 0; i < states_.size(); ++i) {
    const auto& s = states_[i];
    if (!std::isfinite(s.rear_axle.x) || !std::isfinite(s.rear_axle.y) ||
        !std::isfinite(s.rear_axle.heading)) {
      throw Error("Trajectory: state " + std::to_string(i) + " has a non-finite pose");
    }
    if (i > 0 && s.time_us <= states_[i - 1].time_us) {
      throw Error("Trajectory: times must increase (state " + std::to_string(i) + ")");
    }
    unwrapped_heading_[i] =
        i == 0 ? s.rear_axle.heading
               : unwrapped_heading_[i - 1] +
                     geometry::angle_diff(s.rear_axle.heading, states_[i - 1].rear_axle.heading);
  }
}

EgoDynamicState Trajectory::at(std::int64_t time_us) const {
  if (time_us <= states_.front().time_us) return states_.front();
  if (time_us >= states_.back().time_us) return states_.back();
  auto it =
      std::upper_bound(states_.begin(), states_.end(), time_us,
                       [](std::int64_t t, const EgoDynamicState& s) { return t < s.time_us; });
  const std::size_t i = static_cast<std::size_t>(std::distance(states_.begin(), it)) - 1;
  const EgoDynamicState& a = states_[i];
  const EgoDynamicState& b = states_[i + 1];
  const double u =
      static_cast<double>(time_us - a.time_us) / static_cast<double>(b.time_us - a.time_us);
  auto lerp = [u](double x, double y) { return x + u * (y - x); };
  EgoDynamicState out;
  out.time_us = time_us;
  out.rear_axle = {lerp(a.rear_axle.x, b.rear_axle.x), lerp(a.rear_axle.y, b.rear_axle.y),
                   geometry::wrap_angle(lerp(unwrapped_heading_[i], unwrapped_heading_[i + 1]))};
  out.v_lon = lerp(a.v_lon, b.v_lon);
  out.v_lat = lerp(a.v_lat, b.v_lat);
  out.a_lon = lerp(a.a_lon, b.a_lon);
  out.a_lat = lerp(a.a_lat, b.a_lat);
  out.steering_angle = lerp(a.steering_angle, b.steering_angle);
  out.steering_rate = lerp(a.steering_rate, b.steering_rate);
  out.yaw_rate = lerp(a.yaw_rate, b.yaw_rate);
  out.yaw_accel = lerp(a.yaw_accel, b.yaw_accel);
  return out;
}

Trajectory braking_trajectory(const EgoDynamicState& now, double horizon_s, double decel_mps2,
                              double dt_s) {
  std::vector<EgoDynamicState> states;
  EgoDynamicState start = now;
  if (!std::isfinite(start.rear_axle.x) || !std::isfinite(start.rear_axle.y) ||
      !std::isfinite(start.rear_axle.heading)) {
    start.rear_axle = {0.0, 0.0, 0.0};
  }
  double v = std::isfinite(now.v_lon) ? std::clamp(now.v_lon, 0.0, 70.0) : 0.0;
  start.v_lon = v;
  start.v_lat = start.a_lat = start.steering_angle = start.steering_rate = 0.0;
  start.yaw_rate = start.yaw_accel = 0.0;
  start.a_lon = v > 0.0 ? -decel_mps2 : 0.0;
  states.push_back(start);
  const auto n = static_cast<int>(std::lround(horizon_s / dt_s));
  const auto step_us = static_cast<std::int64_t>(std::llround(dt_s * 1e6));
  double s = 0.0;
  for (int i = 1; i <= n; ++i) {
    const double v_next = std::max(0.0, v - decel_mps2 * dt_s);
    s += 0.5 * (v + v_next) * dt_s;
    v = v_next;
    EgoDynamicState st = start;
    st.time_us = start.time_us + i * step_us;
    st.rear_axle = start.rear_axle.advanced(s);
    st.v_lon = v;
    st.a_lon = v > 0.0 ? -decel_mps2 : 0.0;
    states.push_back(st);
  }
  return Trajectory(std::move(states));
}

}  // namespace dplan::sim

#include "dplan/scenario/scenario.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "dplan/core/error.hpp"

namespace dplan::scenario {

const char* to_string(TrafficLightState s) {
  switch (s) {
    case TrafficLightState::kGreen:
      return "green";
    case TrafficLightState::kYellow:
      return "yellow";
    case TrafficLightState::kRed:
      return "red";
    case TrafficLightState::kUnknown:
      return "unknown";
  }
  return "?";
}

double Scenario::duration_s() const {
  if (timestamps_us.size() < 2) return 0.0;
  return static_cast<double>(timestamps_us.back() - timestamps_us.front()) * 1e-6;
}

TrafficLightState Scenario::traffic_light_state(ElementId lane_connector_id,
                                                std::size_t step) const {
  for (const auto& tl : traffic_lights) {
    if (tl.lane_connector_id == lane_connector_id) {
      return step < tl.states.size() ? tl.states[step] : TrafficLightState::kUnknown;
    }
  }
  return TrafficLightState::kUnknown;
}

namespace {

bool finite_all(std::initializer_list<double> values) {
  return std::all_of(values.begin(), values.end(), [](double v) { return std::isfinite(v); });
}

}  // namespace

void Scenario::validate() const {
  const std::size_t n = num_steps();
  if (n == 0) throw DataError(id, "timestamps_us", "scenario has no steps");
  if (!(dt_s > 0.0) || !std::isfinite(dt_s)) throw DataError(id, "dt_s", "must be > 0");
  for (std::size_t i = 1; i < n; ++i) {
    if (timestamps_us[i] <= timestamps_us[i - 1]) {
      throw DataError(id, "timestamps_us[" + std::to_string(i) + "]", "timestamps must increase");
    }
  }
  if (current_step < 0 || static_cast<std::size_t>(current_step) >= n) {
    throw DataError(id, "current_step", "out of range [0, " + std::to_string(n) + ")");
  }
  if (end_step != -1 &&
      (end_step < current_step || end_step < 0 || static_cast<std::size_t>(end_step) >= n)) {
    throw DataError(id, "end_step", "must be -1 or in [current_step, " + std::to_string(n) + ")");
  }
  if (ego.states.size() != n) {
    throw DataError(
        id, "ego.states",
        "has " + std::to_string(ego.states.size()) + " states for " + std::to_string(n) + " steps");
  }
  for (std::size_t i = 0; i < n; ++i) {
    const EgoState& s = ego.states[i];
    if (s.valid && !finite_all({s.x, s.y, s.heading, s.v_lon, s.v_lat, s.a_lon, s.a_lat,
                                s.steering_angle, s.yaw_rate})) {
      throw DataError(id, "ego.states[" + std::to_string(i) + "]", "non-finite value");
    }
  }
  for (std::size_t t = 0; t < tracks.size(); ++t) {
    const Track& tr = tracks[t];
    if (tr.states.size() != n) {
      throw DataError(id, "tracks[" + std::to_string(t) + "].states",
                      "has " + std::to_string(tr.states.size()) + " states for " +
                          std::to_string(n) + " steps");
    }
    for (std::size_t i = 0; i < n; ++i) {
      const AgentState& s = tr.states[i];
      if (s.valid && !finite_all({s.x, s.y, s.heading, s.vx, s.vy, s.length, s.width, s.height})) {
        throw DataError(id, "tracks[" + std::to_string(t) + "].states[" + std::to_string(i) + "]",
                        "non-finite value");
      }
    }
  }
  for (std::size_t k = 0; k < traffic_lights.size(); ++k) {
    if (traffic_lights[k].states.size() != n) {
      throw DataError(id, "traffic_lights[" + std::to_string(k) + "].states",
                      "length differs from the number of steps");
    }
  }
}

}  // namespace dplan::scenario

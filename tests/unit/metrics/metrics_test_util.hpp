// Hand-built histories for the metric tests: ego states, tracked objects and small maps.
#pragma once

#include <cstdint>
#include <vector>

#include "dplan/scenario/scenario.hpp"
#include "dplan/sim/simulator.hpp"
#include "support/test_support.hpp"

namespace dplan::metrics::test {

inline constexpr std::int64_t kStepUs = 100000;

/// An ego state at step k (0.1 s apart), rear axle at (x, y), moving along its heading.
inline sim::EgoDynamicState ego_at(int k, double x, double y = 0.0, double heading = 0.0,
                                   double v = 10.0, double a = 0.0) {
  sim::EgoDynamicState s;
  s.time_us = k * kStepUs;
  s.rear_axle = {x, y, heading};
  s.v_lon = v;
  s.a_lon = a;
  return s;
}

inline sim::TrackedObject object_at(
    std::int64_t id, double x, double y, double heading = 0.0, double speed = 0.0,
    scenario::AgentCategory category = scenario::AgentCategory::kVehicle, double length = 4.5,
    double width = 1.9) {
  sim::TrackedObject o;
  o.track_id = id;
  o.category = category;
  o.box = {{x, y, heading}, length, width};
  o.velocity =
      scenario::is_static(category) ? geometry::Vec2{} : geometry::unit_from_angle(heading) * speed;
  o.height = 1.5;
  return o;
}

/// A history over the given ego states with the given objects per sample (none by default).
inline sim::SimulationHistory make_history(
    const scenario::Scenario& sc, std::vector<sim::EgoDynamicState> ego,
    std::vector<std::vector<sim::TrackedObject>> objects = {}) {
  sim::SimulationHistory h;
  h.scenario_id = sc.id;
  h.vehicle = sc.ego.vehicle;
  for (std::size_t i = 0; i < ego.size(); ++i) {
    sim::Detections d;
    d.time_us = ego[i].time_us;
    if (i < objects.size()) d.objects = objects[i];
    h.observations.push_back(std::move(d));
    h.traffic_lights.emplace_back();
  }
  h.ego = std::move(ego);
  return h;
}

/// Ego driving straight along y = y0 at constant speed v from x0, n samples.
inline std::vector<sim::EgoDynamicState> straight(int n, double x0, double v, double y0 = 0.0) {
  std::vector<sim::EgoDynamicState> out;
  for (int k = 0; k < n; ++k) out.push_back(ego_at(k, x0 + v * 0.1 * k, y0, 0.0, v));
  return out;
}

}  // namespace dplan::metrics::test

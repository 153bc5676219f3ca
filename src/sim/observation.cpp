#include "dplan/sim/observation.hpp"

#include "dplan/core/error.hpp"
#include "dplan/sim/ego_state.hpp"
#include "sim/idm_agents.hpp"

namespace dplan::sim {

Detections log_detections(const scenario::Scenario& sc, std::size_t step) {
  Detections d;
  d.time_us = sc.timestamps_us.at(step);
  d.objects.reserve(sc.tracks.size());
  for (const auto& t : sc.tracks) {
    const scenario::AgentState* s = t.at(step);
    if (s == nullptr) continue;
    TrackedObject o;
    o.track_id = t.id;
    o.category = t.category;
    o.box = s->box();
    o.velocity = scenario::is_static(t.category) ? geometry::Vec2{} : geometry::Vec2{s->vx, s->vy};
    o.height = s->height;
    d.objects.push_back(o);
  }
  return d;
}

std::vector<TrafficLightStatus> log_traffic_lights(const scenario::Scenario& sc, std::size_t step) {
  std::vector<TrafficLightStatus> out;
  out.reserve(sc.traffic_lights.size());
  for (const auto& tl : sc.traffic_lights) {
    if (step < tl.states.size()) out.push_back({tl.lane_connector_id, tl.states[step]});
  }
  return out;
}

const char* to_string(ObservationMode m) {
  return m == ObservationMode::kReactive ? "reactive" : "non-reactive";
}

ObservationMode parse_observation_mode(const std::string& name) {
  if (name == "non-reactive" || name == "nonreactive" || name == "nr")
    return ObservationMode::kNonReactive;
  if (name == "reactive" || name == "r") return ObservationMode::kReactive;
  throw ConfigError("command line", "--mode",
                    "expected non-reactive or reactive, got '" + name + "'");
}

void IdmAgentsConfig::validate() const {
  if (!(target_velocity_mps > 0.0) || !(accel_max_mps2 > 0.0) || !(decel_max_mps2 > 0.0) ||
      !(headway_time_s >= 0.0) || !(min_gap_to_lead_agent_m >= 0.0) || !(radius_m > 0.0)) {
    throw ConfigError("idm agents", "", "parameters must be positive");
  }
}

namespace {

class LogReplayObservation final : public Observation {
 public:
  LogReplayObservation(const scenario::Scenario& sc, std::size_t start)
      : sc_(sc), now_(log_detections(sc, start)) {}
  const Detections& detections() const override { return now_; }
  void update(const EgoDynamicState&, std::size_t next_step) override {
    now_ = log_detections(sc_, next_step);
  }

 private:
  const scenario::Scenario& sc_;
  Detections now_;
};

}  // namespace

std::unique_ptr<Observation> make_observation(ObservationMode mode, const scenario::Scenario& sc,
                                              std::size_t start_step, const IdmAgentsConfig& idm) {
  if (mode == ObservationMode::kNonReactive)
    return std::make_unique<LogReplayObservation>(sc, start_step);
  idm.validate();
  return make_idm_agents_observation(sc, start_step, idm);
}

}  // namespace dplan::sim

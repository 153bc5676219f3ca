// Steps a loaded SUMO simulation (libsumo) through warm-up and recording and keeps every
// vehicle's and pedestrian's state at every recorded step, plus the signal states. Private to
// dplan_world.
//
// Poses: SUMO reports a vehicle's front-bumper centre and, as its angle, the direction of the
// lane at the front (degrees clockwise from north), which jumps at every lane joint. SUMO moves
// the front along the lane's centre line; the recorder puts the middle of the vehicle on that
// line instead (the point of the front's trace half a length back), as drivers keep their car,
// not its bumper, in the lane: a box pinned at the front and swung through SUMO's tight junction
// turns cuts the corner over the kerb. For vehicles up to 7.5 m the rear axle trails the middle
// like a kinematic bicycle's (a tractrix: it moves towards the middle, keeping its distance),
// and the heading points from the rear axle to the middle; longer vehicles (articulated trucks,
// long buses) bend along the lane in SUMO, so their box spans the front and the point of the
// front's trace one length behind.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "dplan/scenario/agents.hpp"
#include "dplan/world/world_config.hpp"
#include "world/detail/demand.hpp"
#include "world/detail/road_network.hpp"

namespace dplan::world::detail {

enum ObjectFlags : std::uint8_t {
  kFlagStopped = 1,     ///< halted at a SUMO stop (pick-up / drop-off)
  kFlagColliding = 2,   ///< SUMO reports a collision
  kFlagLaneChange = 4,  ///< moved to another lane of the same edge at this step
  kFlagSlide = 8,       ///< moved sideways faster than a car steers (a SUMO lane change)
};

struct ObjectTrack {
  std::string sumo_id;
  int type = -1;  ///< index into the run's vehicle types
  scenario::AgentCategory category = scenario::AgentCategory::kVehicle;
  bool person = false;
  bool pickup = false;      ///< has a curb-side stop
  bool teleported = false;  ///< SUMO teleported it (the track ends there)
  bool collided = false;
  double length_m = 0.0, width_m = 0.0, height_m = 0.0;
  int first = 0;  ///< first recorded step
  // One entry per step from `first`: box centre (SUMO frame), heading (rad, ccw from +x),
  // speed (m/s, along the heading), acceleration (m/s^2).
  std::vector<float> x, y, heading, speed, accel;
  std::vector<std::int32_t> lane;    ///< SumoLane index (-1 unknown)
  std::vector<std::int32_t> leader;  ///< object index of SUMO's leader (-1 none)
  std::vector<float> leader_gap;     ///< m, bumper to bumper
  std::vector<std::uint8_t> flags;
  std::vector<int> route;  ///< edges (RoadNetwork::edges) of the vehicle's route
  std::vector<std::int16_t> route_index;

  int steps() const { return static_cast<int>(x.size()); }
  int last() const { return first + steps() - 1; }
  bool has(int step) const { return step >= first && step <= last(); }
};

struct Recording {
  double start_time_s = 0.0;  ///< simulation time of recorded step 0
  double dt_s = 0.1;
  int steps = 0;
  std::vector<ObjectTrack> objects;
  /// Per step: every signal program's state string, concatenated in RoadNetwork::tls order.
  std::vector<std::string> signal_states;
  std::vector<int> signal_offset;  ///< per program: its first link's position in the string
  int collisions = 0;
  int teleports = 0;
  double sim_cpu_s = 0.0;

  /// SUMO's state character of a connection's link at a step ('\0' when unsignalised).
  char link_state(const SumoConnection& c, int step) const {
    if (c.tls < 0 || step < 0 || step >= steps) return '\0';
    const std::size_t i = static_cast<std::size_t>(signal_offset[c.tls] + c.link_index);
    const std::string& s = signal_states[static_cast<std::size_t>(step)];
    return i < s.size() ? s[i] : '\0';
  }
};

/// Runs the loaded simulation: demand ticks every second, cfg.warmup_s unrecorded, then
/// cfg.record_s recorded at cfg.step_s.
Recording record_simulation(const RoadNetwork& net, Demand& demand, const SimulationConfig& cfg);

}  // namespace dplan::world::detail

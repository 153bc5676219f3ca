// Turning a recording into scenarios: which vehicles can be the ego, the tag rules over an
// ego's behaviour, and the assembly of one Scenario (ego, objects within range, cropped map,
// signals, route) for a window of the recording. Private to dplan_world.
#pragma once

#include <string>
#include <vector>

#include "dplan/scenario/scenario.hpp"
#include "dplan/world/scenario_tags.hpp"
#include "dplan/world/world_config.hpp"
#include "world/detail/demand.hpp"
#include "world/detail/recorder.hpp"
#include "world/detail/road_network.hpp"
#include "world/detail/world_map.hpp"

namespace dplan::world::detail {

struct Event {
  int type = 0;  ///< index into kScenarioTypes
  int step = 0;  ///< anchor (recording step)
};

/// A window of the recording around one ego (recording steps, inclusive).
struct Window {
  int ego = -1;
  int first = 0;    ///< scenario step 0
  int current = 0;  ///< planning start
  int end = 0;      ///< last closed-loop step
  int last = 0;     ///< last step (end + future)
  std::vector<std::string> tags;
};

class Cutter {
 public:
  Cutter(const NetworkSpec& network, int run, const RoadNetwork& net, const WorldMap& map,
         const Recording& rec, const std::vector<VehicleTypeInfo>& types, CutConfig cut,
         const TagRules& rules);

  /// Vehicles that may be the ego (kind in cut.ego_kinds, no pick-up stop, never teleported
  /// or in a collision), in recording order.
  std::vector<int> ego_candidates() const;
  /// Tag events along one vehicle's recording, sorted by step; events of a type closer than
  /// rules.min_event_spacing_s to an earlier one are dropped.
  std::vector<Event> events(int object) const;

  /// The last recording step a window of this ego may reach: before the ego is on the last edge
  /// of its route, so that the route extends beyond every window (first - 1 when never).
  int last_usable_step(int object) const;

  /// Builds the scenario of a window. Returns false (and leaves `sc` unspecified) when objects
  /// overlap at the planning start, the ego makes a U-turn (a SUMO turnaround) or slides
  /// sideways (kFlagSlide) in it, steers beyond cut.max_steering_rad, or its box leaves the
  /// drivable area by more than cut.max_off_road_m.
  bool build(const Window& w, const std::string& split, scenario::Scenario& sc) const;

  int steps(double seconds) const;
  std::string scenario_id(const Window& w) const;

 private:
  std::vector<int> vehicles_near(int object, int step, double radius) const;

  // build()'s steps; those returning bool refuse the window with false.
  bool drivable_window(const Window& w) const;  // no U-turn, no sideways slide
  void set_header(const Window& w, const std::string& split, scenario::Scenario& sc) const;
  bool set_ego(const Window& w, scenario::Scenario& sc) const;  // also sets sc.frame
  void add_objects(const Window& w, const geometry::Vec2& origin, scenario::Scenario& sc) const;
  std::vector<ElementId> route_roadblocks(const Window& w) const;
  bool add_map_and_route(const Window& w, const geometry::Vec2& origin,
                         scenario::Scenario& sc) const;
  void add_signals(const Window& w, scenario::Scenario& sc) const;
  void add_notes(const Window& w, scenario::Scenario& sc) const;

  const NetworkSpec& network_;
  int run_;
  const RoadNetwork& net_;
  const WorldMap& map_;
  const Recording& rec_;
  const std::vector<VehicleTypeInfo>& types_;
  CutConfig cut_;
  TagRules rules_;
  std::vector<std::vector<int>> alive_;  // per step: objects present
};

}  // namespace dplan::world::detail

// The SUMO network converted into the scenario map model, once per network (SUMO's frame), and
// cropped around each ego path into a scenario's local frame. Private to dplan_world.
//
// Conversion: every car lane of a normal edge is a Lane (boundaries offset by half the lane
// width, polygon between them), every connection through a junction (its chain of internal
// lanes) a lane connector, every edge a roadblock (lanes left to right), every (from edge,
// to edge) pair a roadblock connector, every junction shape an intersection (and a drivable
// area), every pedestrian crossing a crosswalk, and every signalised approach lane a stop line.
#pragma once

#include <map>
#include <memory>
#include <vector>

#include "dplan/scenario/map_elements.hpp"
#include "world/detail/road_network.hpp"

namespace dplan::world::detail {

using scenario::ElementId;

class WorldMap {
 public:
  WorldMap(const RoadNetwork& net, const std::string& name);
  ~WorldMap();
  WorldMap(const WorldMap&) = delete;
  WorldMap& operator=(const WorldMap&) = delete;

  /// Element of a SUMO lane: a normal car lane's Lane, an internal lane's connector, or kNoId.
  ElementId lane_element(int sumo_lane) const { return lane_element_[sumo_lane]; }
  ElementId connection_element(int connection) const { return connection_element_[connection]; }
  ElementId edge_roadblock(int edge) const { return edge_roadblock_[edge]; }
  /// The roadblock connector between two edges, kNoId when they are not connected.
  ElementId roadblock_connector(int from_edge, int to_edge) const;
  /// The connection a connector element stands for (-1 if `id` is not a connector).
  int connection_of(ElementId id) const;

  /// The elements near `path` (within radius_m of any point) plus the route's roadblocks and
  /// roadblock connectors with all their lanes, shifted by -origin. References to elements
  /// outside the crop are removed.
  scenario::MapData crop(const std::vector<Vec2>& path, double radius_m,
                         const std::vector<ElementId>& route, const Vec2& origin) const;

  const scenario::MapData& data() const { return data_; }

 private:
  struct Index;
  struct Build;
  scenario::MapData data_;
  std::vector<ElementId> lane_element_;
  std::vector<ElementId> connection_element_;
  std::vector<ElementId> edge_roadblock_;
  std::map<std::pair<int, int>, ElementId> edge_pair_rbc_;
  std::map<ElementId, int> connector_connection_;
  std::unique_ptr<Index> index_;
};

}  // namespace dplan::world::detail

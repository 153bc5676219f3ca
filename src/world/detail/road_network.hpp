// The road network of the loaded SUMO simulation, read through libsumo: every lane with its
// shape, width, speed and permissions; every connection through a junction as the chain of
// internal lanes it drives; signal links; junction shapes. SUMO's frame (net coordinates,
// metres). Private to dplan_world.
#pragma once

#include <string>
#include <unordered_map>
#include <vector>

#include "dplan/geometry/vec2.hpp"

namespace dplan::world::detail {

using geometry::Vec2;

struct SumoLane {
  std::string id;
  std::string edge;
  int index = 0;  ///< SUMO lane index (0 = rightmost)
  bool internal = false;
  bool car = false;       ///< motor-vehicle lane (passenger cars, or a bus lane)
  bool crossing = false;  ///< pedestrian crossing (internal edge ":J_cN")
  bool sidewalk = false;  ///< pedestrians only (not a crossing or walking area)
  bool bicycle = false;   ///< bicycles allowed
  std::vector<Vec2> shape;
  double width_m = 3.2;
  double speed_mps = 13.89;
  double length_m = 0.0;
  int connection = -1;  ///< internal car lanes: the connection whose chain it belongs to
};

struct SumoConnection {
  int from_lane = -1;      ///< normal car lane it leaves
  int to_lane = -1;        ///< normal car lane it enters
  std::vector<int> chain;  ///< internal lanes, in driving order (empty without internal links)
  char direction = 's';    ///< SUMO's link direction: s, l, r, t, L (partly left), R
  std::string junction;
  int tls = -1;  ///< index into RoadNetwork::tls, -1 unsignalised
  int link_index = -1;
  std::vector<Vec2> shape;  ///< the chain's shapes joined (or the lane ends when no chain)
  double width_m = 3.2;
  double speed_mps = 13.89;
};

struct SumoEdge {
  std::string id;
  std::vector<int> car_lanes;  ///< by SUMO index, rightmost first
  double length_m = 0.0;
};

struct SumoJunction {
  std::string id;
  std::vector<Vec2> shape;
};

struct RoadNetwork {
  std::vector<SumoLane> lanes;  ///< sorted by id
  std::unordered_map<std::string, int> lane_index;
  std::vector<SumoConnection> connections;  ///< sorted by (from lane, to lane)
  std::vector<SumoEdge> edges;              ///< normal edges with car lanes, sorted by id
  std::unordered_map<std::string, int> edge_index;
  std::vector<SumoJunction> junctions;  ///< sorted by id
  std::unordered_map<std::string, int> junction_index;
  std::vector<std::string> tls;  ///< signal programs, sorted by id

  int lane(const std::string& id) const {
    auto it = lane_index.find(id);
    return it == lane_index.end() ? -1 : it->second;
  }
  int edge(const std::string& id) const {
    auto it = edge_index.find(id);
    return it == edge_index.end() ? -1 : it->second;
  }
  double car_lane_km() const;
  double sidewalk_km() const;
  std::size_t crossings() const;
};

/// Reads the network of the simulation libsumo has loaded.
RoadNetwork read_road_network();

/// Caps SUMO's speed on the internal lanes of every turning connection at
/// sqrt(lateral_accel * radius) (its mean radius: length over the total turn, the joints with
/// the approach and exit lanes included), the speed drivers take a turn at. SUMO's own cap
/// (netconvert --junctions.limit-turn-speed, 5.5 m/s^2, baked into the real networks) is above
/// the lateral accelerations and yaw rates people accept. `net` keeps the legal limits.
void limit_turn_speeds(const RoadNetwork& net, double lateral_accel_mps2);

}  // namespace dplan::world::detail

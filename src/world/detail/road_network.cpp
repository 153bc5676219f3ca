#include "world/detail/road_network.hpp"

#include <libsumo/libsumo.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <map>
#include <set>

namespace dplan::world::detail {

namespace {

std::vector<Vec2> to_points(const libsumo::TraCIPositionVector& v) {
  std::vector<Vec2> out;
  out.reserve(v.value.size());
  for (const auto& p : v.value) {
    const Vec2 q{p.x, p.y};
    if (out.empty() || geometry::distance(out.back(), q) > 1e-3) out.push_back(q);
  }
  return out;
}

bool ends_with_index(const std::string& edge, char kind) {
  // ":<junction>_c3" (crossing) or ":<junction>_w1" (walking area).
  const std::size_t u = edge.rfind('_');
  if (u == std::string::npos || u + 2 > edge.size() || edge[u + 1] != kind) return false;
  for (std::size_t i = u + 2; i < edge.size(); ++i) {
    if (!std::isdigit(static_cast<unsigned char>(edge[i]))) return false;
  }
  return u + 2 < edge.size();
}

// ":J1_12_0" -> "J1" (junction ids may contain '_'; the last two parts are indices).
std::string junction_of_internal(const std::string& lane) {
  std::string s = lane.substr(1);
  for (int k = 0; k < 2; ++k) {
    const std::size_t u = s.rfind('_');
    if (u == std::string::npos) return s;
    s = s.substr(0, u);
  }
  return s;
}

}  // namespace

double RoadNetwork::car_lane_km() const {
  double m = 0.0;
  for (const auto& l : lanes) {
    if (l.car && !l.internal) m += l.length_m;
  }
  return m / 1000.0;
}

double RoadNetwork::sidewalk_km() const {
  double m = 0.0;
  for (const auto& l : lanes) {
    if (l.sidewalk && !l.internal) m += l.length_m;
  }
  return m / 1000.0;
}

std::size_t RoadNetwork::crossings() const {
  return static_cast<std::size_t>(
      std::count_if(lanes.begin(), lanes.end(), [](const SumoLane& l) { return l.crossing; }));
}

RoadNetwork read_road_network() {
  RoadNetwork net;
  std::vector<std::string> ids = libsumo::Lane::getIDList();
  std::sort(ids.begin(), ids.end());
  net.lanes.reserve(ids.size());
  for (const auto& id : ids) {
    SumoLane l;
    l.id = id;
    l.edge = libsumo::Lane::getEdgeID(id);
    l.internal = !l.edge.empty() && l.edge[0] == ':';
    const std::size_t u = id.rfind('_');
    l.index = u == std::string::npos ? 0 : std::atoi(id.c_str() + u + 1);
    const std::vector<std::string> allowed = libsumo::Lane::getAllowed(id);
    const std::set<std::string> a(allowed.begin(), allowed.end());
    l.car = a.empty() || a.count("passenger") != 0 ||
            (a.count("bus") != 0 && a.count("pedestrian") == 0);
    const bool ped_only = a.size() == 1 && a.count("pedestrian") != 0;
    l.crossing = l.internal && ped_only && ends_with_index(l.edge, 'c');
    l.sidewalk = !l.internal && ped_only;
    l.bicycle = a.empty() || a.count("bicycle") != 0;
    l.shape = to_points(libsumo::Lane::getShape(id));
    l.width_m = libsumo::Lane::getWidth(id);
    l.speed_mps = libsumo::Lane::getMaxSpeed(id);
    l.length_m = libsumo::Lane::getLength(id);
    if (a.count("rail") || a.count("tram") || a.count("rail_urban") || a.count("rail_electric")) {
      if (a.count("passenger") == 0) l.car = false;
    }
    net.lane_index.emplace(id, static_cast<int>(net.lanes.size()));
    net.lanes.push_back(std::move(l));
  }

  // Edges with car lanes.
  std::map<std::string, std::vector<int>> edge_lanes;
  for (std::size_t i = 0; i < net.lanes.size(); ++i) {
    const SumoLane& l = net.lanes[i];
    if (!l.internal && l.car && l.shape.size() >= 2)
      edge_lanes[l.edge].push_back(static_cast<int>(i));
  }
  for (auto& [id, lanes] : edge_lanes) {
    std::sort(lanes.begin(), lanes.end(),
              [&](int a, int b) { return net.lanes[a].index < net.lanes[b].index; });
    SumoEdge e;
    e.id = id;
    e.car_lanes = lanes;
    e.length_m = net.lanes[lanes.front()].length_m;
    net.edge_index.emplace(id, static_cast<int>(net.edges.size()));
    net.edges.push_back(std::move(e));
  }

  // Connections between car lanes, with their chains of internal lanes.
  std::map<std::string, int> by_via;  // first internal lane -> connection
  for (std::size_t i = 0; i < net.lanes.size(); ++i) {
    const SumoLane& from = net.lanes[i];
    if (from.internal || !from.car || from.shape.size() < 2) continue;
    for (const auto& link : libsumo::Lane::getLinks(from.id)) {
      const int to = net.lane(link.approachedLane);
      if (to < 0 || !net.lanes[to].car || net.lanes[to].internal || net.lanes[to].shape.size() < 2)
        continue;
      SumoConnection c;
      c.from_lane = static_cast<int>(i);
      c.to_lane = to;
      c.direction = link.direction.empty() ? 's' : link.direction[0];
      std::string cur = link.approachedInternal;
      for (int guard = 0; !cur.empty() && guard < 8; ++guard) {
        const int k = net.lane(cur);
        if (k < 0 || !net.lanes[k].internal) break;
        if (std::find(c.chain.begin(), c.chain.end(), k) != c.chain.end()) break;
        c.chain.push_back(k);
        std::string next;
        for (const auto& l2 : libsumo::Lane::getLinks(cur)) {
          if (l2.approachedLane == link.approachedLane || next.empty())
            next = l2.approachedInternal;
          if (l2.approachedLane == link.approachedLane) break;
        }
        cur = next;
      }
      c.width_m = std::min(from.width_m, net.lanes[to].width_m);
      c.speed_mps = net.lanes[to].speed_mps;
      if (c.chain.empty()) {
        c.shape = {from.shape.back(), net.lanes[to].shape.front()};
        c.junction = "";
      } else {
        c.junction = junction_of_internal(net.lanes[c.chain.front()].id);
        c.speed_mps = 1e9;
        for (int k : c.chain) {
          const SumoLane& il = net.lanes[k];
          c.width_m = std::min(c.width_m, il.width_m);
          c.speed_mps = std::min(c.speed_mps, il.speed_mps);
          for (const Vec2& p : il.shape) {
            if (c.shape.empty() || geometry::distance(c.shape.back(), p) > 1e-3)
              c.shape.push_back(p);
          }
        }
      }
      if (c.shape.size() < 2) continue;
      if (!c.chain.empty())
        by_via[net.lanes[c.chain.front()].id] = static_cast<int>(net.connections.size());
      net.connections.push_back(std::move(c));
    }
  }
  for (std::size_t ci = 0; ci < net.connections.size(); ++ci) {
    for (int k : net.connections[ci].chain) {
      if (net.lanes[k].connection < 0) net.lanes[k].connection = static_cast<int>(ci);
    }
  }

  // Signals: link index of every connection a program controls.
  std::vector<std::string> tls = libsumo::TrafficLight::getIDList();
  std::sort(tls.begin(), tls.end());
  std::map<std::pair<int, int>, int> by_ends;
  for (std::size_t ci = 0; ci < net.connections.size(); ++ci)
    by_ends[{net.connections[ci].from_lane, net.connections[ci].to_lane}] = static_cast<int>(ci);
  for (const auto& t : tls) {
    const auto links = libsumo::TrafficLight::getControlledLinks(t);
    const int ti = static_cast<int>(net.tls.size());
    bool used = false;
    for (std::size_t li = 0; li < links.size(); ++li) {
      for (const auto& l : links[li]) {
        int ci = -1;
        if (!l.viaLane.empty()) {
          auto it = by_via.find(l.viaLane);
          if (it != by_via.end()) ci = it->second;
        } else {
          auto it = by_ends.find({net.lane(l.fromLane), net.lane(l.toLane)});
          if (it != by_ends.end()) ci = it->second;
        }
        if (ci < 0) continue;
        net.connections[ci].tls = ti;
        net.connections[ci].link_index = static_cast<int>(li);
        used = true;
      }
    }
    (void)used;
    net.tls.push_back(t);
  }

  std::vector<std::string> junctions = libsumo::Junction::getIDList();
  std::sort(junctions.begin(), junctions.end());
  for (const auto& j : junctions) {
    if (!j.empty() && j[0] == ':') continue;  // internal junctions
    SumoJunction sj;
    sj.id = j;
    sj.shape = to_points(libsumo::Junction::getShape(j));
    net.junction_index.emplace(j, static_cast<int>(net.junctions.size()));
    net.junctions.push_back(std::move(sj));
  }
  return net;
}

void limit_turn_speeds(const RoadNetwork& net, double lateral_accel_mps2) {
  // Per connection, over its whole path: from the approach lane's last direction through the
  // internal lanes to the exit lane's first direction (the real networks turn much of a corner
  // at the joints between lanes).
  auto direction = [](const std::vector<Vec2>& pts, bool at_end) {
    const std::size_t n = pts.size();
    return at_end ? (pts[n - 1] - pts[n - 2]).angle() : (pts[1] - pts[0]).angle();
  };
  std::vector<double> cap(net.lanes.size(), std::numeric_limits<double>::infinity());
  for (const SumoConnection& c : net.connections) {
    if (c.chain.empty()) continue;
    double turn = 0.0, length = 0.0;
    double dir = direction(net.lanes[c.from_lane].shape, true);
    for (int k : c.chain) {
      const SumoLane& l = net.lanes[k];
      length += l.length_m;
      for (std::size_t i = 1; i < l.shape.size(); ++i) {
        const Vec2 d = l.shape[i] - l.shape[i - 1];
        if (d.norm() < 1e-3) continue;
        turn += std::abs(geometry::angle_diff(d.angle(), dir));
        dir = d.angle();
      }
    }
    turn += std::abs(geometry::angle_diff(direction(net.lanes[c.to_lane].shape, false), dir));
    if (turn < 0.2 || length <= 0.0) continue;  // (nearly) straight through
    const double v = std::sqrt(lateral_accel_mps2 * length / turn);
    for (int k : c.chain) cap[k] = std::min(cap[k], v);
  }
  for (std::size_t k = 0; k < net.lanes.size(); ++k) {
    if (cap[k] < net.lanes[k].speed_mps) libsumo::Lane::setMaxSpeed(net.lanes[k].id, cap[k]);
  }
}

}  // namespace dplan::world::detail

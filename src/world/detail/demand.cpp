#include "world/detail/demand.hpp"

#include <fmt/format.h>
#include <libsumo/libsumo.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>

#include "dplan/core/error.hpp"

namespace dplan::world::detail {

namespace {

std::string f2(double v) { return fmt::format("{:.3f}", v); }

// Cumulative weights for sampling.
std::vector<double> cumulative(const std::vector<double>& w) {
  std::vector<double> c(w.size());
  double s = 0.0;
  for (std::size_t i = 0; i < w.size(); ++i) c[i] = (s += w[i]);
  return c;
}

int sample(const std::vector<int>& items, const std::vector<double>& cum, Rng& rng) {
  if (items.empty() || cum.empty() || cum.back() <= 0.0) return -1;
  const double u = rng.uniform() * cum.back();
  const auto it = std::upper_bound(cum.begin(), cum.end(), u);
  return items[std::min<std::size_t>(static_cast<std::size_t>(it - cum.begin()), items.size() - 1)];
}

Vec2 midpoint(const SumoLane& l) {
  return l.shape.empty() ? Vec2{} : (l.shape.front() + l.shape.back()) * 0.5;
}

}  // namespace

std::vector<VehicleTypeInfo> write_vehicle_types(const DemandConfig& cfg, Rng& rng,
                                                 const std::filesystem::path& file) {
  std::vector<VehicleTypeInfo> types;
  std::string xml = "<additional>\n";
  // Driver models: SUMO's Extended IDM (car following with reaction time, estimation errors and
  // a jerk limit) and LC2013 lane changing, with varied parameters per profile.
  auto driver = [&](double imperfection, double aggressiveness) {
    return fmt::format(
        "carFollowModel=\"EIDM\" laneChangeModel=\"LC2013\" sigmaleader=\"{}\" sigmagap=\"{}\" "
        "sigmaerror=\"{}\" jerkmax=\"{}\" treaction=\"{}\" lcSpeedGain=\"{}\" lcAssertive=\"{}\" "
        "lcCooperative=\"{}\" lcKeepRight=\"{}\" lcImpatience=\"{}\" jmTimegapMinor=\"{}\" "
        "impatience=\"{}\"",
        f2(0.02 * imperfection), f2(0.10 * imperfection), f2(0.04 * imperfection),
        f2(2.5 + 1.5 * aggressiveness), f2(0.4 + 0.3 * rng.uniform()),
        f2(0.5 + 1.5 * aggressiveness), f2(1.0 + 1.0 * aggressiveness),
        f2(0.9 - 0.4 * aggressiveness), f2(0.5 + rng.uniform()), f2(0.3 * aggressiveness),
        f2(1.5 - 0.7 * aggressiveness), f2(0.5 * aggressiveness));
  };
  auto add = [&](VehicleTypeInfo t, const std::string& attrs) {
    xml += fmt::format(
        "  <vType id=\"{}\" vClass=\"{}\" length=\"{}\" width=\"{}\" height=\"{}\" {}/>\n", t.id,
        t.vclass, f2(t.length_m), f2(t.width_m), f2(t.height_m), attrs);
    types.push_back(std::move(t));
  };
  for (int i = 0; i < cfg.driver_profiles; ++i) {
    const double imperfection = rng.uniform(0.3, 2.0);
    const double aggressiveness = rng.uniform(0.0, 1.0);
    VehicleTypeInfo t{fmt::format("car{:02d}", i),
                      "car",
                      "passenger",
                      rng.uniform(4.1, 5.2),
                      rng.uniform(1.72, 1.98),
                      rng.uniform(1.42, 1.8)};
    // Accelerations as people drive: below nuPlan's comfort bounds (2.4 m/s^2 accelerating,
    // 4.05 braking) outside emergencies; SUMO's passenger defaults (2.6 / 4.5) exceed them.
    add(t, fmt::format("accel=\"{}\" decel=\"{}\" emergencyDecel=\"9\" tau=\"{}\" minGap=\"{}\" "
                       "speedFactor=\"{}\" speedDev=\"{}\" {}",
                       f2(rng.uniform(1.3, 2.2)), f2(rng.uniform(2.6, 3.8)),
                       f2(rng.uniform(0.9, 1.8) - 0.3 * aggressiveness), f2(rng.uniform(1.6, 3.0)),
                       f2(rng.uniform(0.93, 1.07)), f2(rng.uniform(0.03, 0.08)),
                       driver(imperfection, aggressiveness)));
  }
  for (int i = 0; i < 2; ++i) {
    VehicleTypeInfo t{fmt::format("van{}", i), "van", "delivery",
                      rng.uniform(5.2, 6.6),   2.0,   rng.uniform(2.2, 2.7)};
    add(t, fmt::format("accel=\"{}\" decel=\"4\" emergencyDecel=\"8\" tau=\"{}\" minGap=\"2.5\" "
                       "maxSpeed=\"36\" speedFactor=\"0.97\" speedDev=\"0.06\" {}",
                       f2(rng.uniform(1.4, 2.0)), f2(rng.uniform(1.1, 1.6)),
                       driver(rng.uniform(0.5, 1.5), rng.uniform(0.0, 0.7))));
  }
  for (int i = 0; i < 3; ++i) {
    VehicleTypeInfo t{fmt::format("truck{}", i),
                      "truck",
                      "truck",
                      i == 2 ? rng.uniform(15.0, 16.5) : rng.uniform(7.5, 11.5),
                      2.5,
                      rng.uniform(3.2, 3.9)};
    add(t, fmt::format("accel=\"{}\" decel=\"3.5\" emergencyDecel=\"7\" tau=\"{}\" "
                       "minGap=\"3\" maxSpeed=\"{}\" speedFactor=\"1.0\" speedDev=\"0.04\" {}",
                       f2(rng.uniform(0.7, 1.1)), f2(rng.uniform(1.4, 2.0)), i == 2 ? "22.2" : "25",
                       driver(rng.uniform(0.5, 1.2), 0.2)));
  }
  {
    VehicleTypeInfo t{"bus", "bus", "bus", 12.0, 2.55, 3.2};
    add(t,
        "accel=\"1.0\" decel=\"3.5\" emergencyDecel=\"7\" tau=\"1.6\" minGap=\"3\" "
        "maxSpeed=\"19.4\" speedFactor=\"0.95\" speedDev=\"0.03\" " +
            driver(0.6, 0.1));
  }
  {
    VehicleTypeInfo t{"bicycle", "bicycle", "bicycle", 1.7, 0.65, 1.7};
    add(t,
        "accel=\"1.0\" decel=\"3\" emergencyDecel=\"6\" tau=\"1.0\" minGap=\"1\" "
        "maxSpeed=\"6.5\" speedFactor=\"0.85\" speedDev=\"0.15\"");
  }
  {
    // The delivery preset's ego: the paper's small, slow delivery vehicle (1.03 x 2.34 m).
    VehicleTypeInfo t{"delivery", "delivery", "delivery", 2.34, 1.03, 1.5};
    add(t,
        "accel=\"1.2\" decel=\"3\" emergencyDecel=\"6\" tau=\"1.4\" minGap=\"2\" "
        "maxSpeed=\"8.33\" speedFactor=\"1.0\" speedDev=\"0.02\" " +
            driver(0.5, 0.1));
  }
  {
    VehicleTypeInfo t{"pedestrian", "pedestrian", "pedestrian", 0.5, 0.6, 1.75};
    add(t, R"(speedFactor="1.0" speedDev="0.15")");
  }
  xml += "</additional>\n";
  std::ofstream out(file);
  out << xml;
  if (!out) throw DataError(file.string(), "", "cannot write the vehicle types");
  return types;
}

Demand::Demand(const RoadNetwork& net, const DemandConfig& cfg, std::vector<VehicleTypeInfo> types,
               double density, std::uint64_t seed)
    : net_(net), cfg_(cfg), types_(std::move(types)), rng_(seed) {
  for (std::size_t i = 0; i < types_.size(); ++i) {
    const std::string& k = types_[i].kind;
    const int ti = static_cast<int>(i);
    if (k == "car") cars_.push_back(ti);
    if (k == "van") vans_.push_back(ti);
    if (k == "truck") trucks_.push_back(ti);
    if (k == "bus") buses_.push_back(ti);
    if (k == "bicycle") bikes_.push_back(ti);
    if (k == "delivery") deliveries_.push_back(ti);
    if (k == "pedestrian") pedestrian_type_ = ti;
  }
  // Region: the whole network, or a square around a random edge when the vehicle cap would
  // thin out the traffic.
  const double km = net.car_lane_km();
  bool whole = density * km <= cfg.max_vehicles;
  Vec2 lo{-1e18, -1e18}, hi{1e18, 1e18};
  if (!whole) {
    std::vector<int> all;
    std::vector<double> w;
    for (std::size_t e = 0; e < net.edges.size(); ++e) {
      all.push_back(static_cast<int>(e));
      w.push_back(net.edges[e].length_m * net.edges[e].car_lanes.size());
    }
    const int e = sample(all, cumulative(w), rng_);
    const Vec2 c = midpoint(net.lanes[net.edges[e].car_lanes.front()]);
    const double h = 0.5 * cfg.region_size_m;
    lo = {c.x - h, c.y - h};
    hi = {c.x + h, c.y + h};
  }
  auto inside = [&](const Vec2& p) {
    return p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y;
  };
  std::vector<char> has_in(net.edges.size(), 0), has_out(net.edges.size(), 0);
  for (const auto& c : net.connections) {
    const int fe = net.edge(net.lanes[c.from_lane].edge), te = net.edge(net.lanes[c.to_lane].edge);
    if (fe >= 0 && te >= 0 && fe != te) {
      has_out[fe] = 1;
      has_in[te] = 1;
    }
  }
  double region_km = 0.0;
  for (std::size_t e = 0; e < net.edges.size(); ++e) {
    const SumoEdge& se = net.edges[e];
    if (!inside(midpoint(net.lanes[se.car_lanes.front()]))) continue;
    region_km += se.length_m * se.car_lanes.size() / 1000.0;
    const double w = se.length_m * se.car_lanes.size();
    const int ei = static_cast<int>(e);
    if (!has_in[e]) fringe_in_.push_back(ei);
    if (!has_out[e]) fringe_out_.push_back(ei);
    if (has_out[e]) {
      origins_.push_back(ei);
      origin_w_.push_back(w);
    }
    if (has_in[e]) {
      destinations_.push_back(ei);
      destination_w_.push_back(w);
    }
    for (int l : se.car_lanes) bicycles_allowed_ = bicycles_allowed_ || net.lanes[l].bicycle;
  }
  origin_w_ = cumulative(origin_w_);
  destination_w_ = cumulative(destination_w_);
  target_ =
      std::max(1, std::min(cfg.max_vehicles, static_cast<int>(std::lround(density * region_km))));
  double walk_km = 0.0;
  std::set<std::string> walk;
  for (const auto& l : net.lanes) {
    if (!l.sidewalk || l.shape.size() < 2 || !inside(midpoint(l)) || l.length_m < 10.0) continue;
    if (walk.insert(l.edge).second) walk_km += l.length_m / 1000.0;
  }
  walk_edges_.assign(walk.begin(), walk.end());
  // Pedestrians only where they can cross roads (crossings) or walk beside them.
  if (net.crossings() > 0 && pedestrian_type_ >= 0)
    person_rate_per_s_ = cfg.pedestrians_per_km_h * walk_km / 3600.0;
  region_note_ = whole ? fmt::format("whole network ({:.1f} lane-km)", km)
                       : fmt::format("{:.0f} m square ({:.1f} of {:.1f} lane-km)",
                                     cfg.region_size_m, region_km, km);
}

int Demand::type_index(const std::string& id) const {
  for (std::size_t i = 0; i < types_.size(); ++i) {
    if (types_[i].id == id) return static_cast<int>(i);
  }
  return -1;
}

bool Demand::has_pickup(const std::string& vehicle) const {
  if (vehicle.size() < 2 || vehicle[0] != 'v') return false;
  const int k = std::atoi(vehicle.c_str() + 1);
  return k >= 0 && k < static_cast<int>(pickup_.size()) && pickup_[k] != 0;
}

std::string Demand::describe() const {
  return fmt::format(
      "demand: target {} vehicles in the {}, {:.0f} pedestrian trips/h, {} "
      "fringe sources",
      target_, region_note_, person_rate_per_s_ * 3600.0, fringe_in_.size());
}

int Demand::pick_type() {
  const double u = rng_.uniform();
  double acc = 0.0;
  auto pick = [&](const std::vector<int>& v) { return v[rng_.below(v.size())]; };
  if (!vans_.empty() && u < (acc += cfg_.van_share)) return pick(vans_);
  if (!trucks_.empty() && u < (acc += cfg_.truck_share)) return pick(trucks_);
  if (!buses_.empty() && u < (acc += cfg_.bus_share)) return pick(buses_);
  if (!bikes_.empty() && bicycles_allowed_ && u < (acc += cfg_.bicycle_share)) return pick(bikes_);
  if (!deliveries_.empty() && u < (acc += cfg_.delivery_share)) return pick(deliveries_);
  return pick(cars_);
}

bool Demand::add_vehicle(double time_s) {
  const int type = pick_type();
  const VehicleTypeInfo& vt = types_[type];
  for (int attempt = 0; attempt < 8; ++attempt) {
    const bool through =
        !fringe_in_.empty() && !fringe_out_.empty() && rng_.chance(cfg_.fringe_trip_share);
    const int from =
        through ? fringe_in_[rng_.below(fringe_in_.size())] : sample(origins_, origin_w_, rng_);
    const int to = through ? fringe_out_[rng_.below(fringe_out_.size())]
                           : sample(destinations_, destination_w_, rng_);
    if (from < 0 || to < 0 || from == to) continue;
    libsumo::TraCIStage route;
    try {
      route = libsumo::Simulation::findRoute(net_.edges[from].id, net_.edges[to].id, vt.id);
    } catch (const std::exception&) {
      continue;
    }
    if (route.edges.size() < 2 || route.length < cfg_.min_trip_length_m) continue;
    const std::string id = "v" + std::to_string(next_vehicle_);
    libsumo::Route::add("r" + std::to_string(next_vehicle_), route.edges);
    libsumo::Vehicle::add(id, "r" + std::to_string(next_vehicle_), vt.id, "now", "best",
                          through ? "base" : "random_free", "max");
    bool pickup = false;
    if (vt.kind == "car" && route.edges.size() >= 4 && rng_.chance(cfg_.pickup_share)) {
      const std::size_t k = 1 + rng_.below(route.edges.size() - 2);
      const int e = net_.edge(route.edges[k]);
      if (e >= 0 && net_.edges[e].length_m > 60.0) {
        const SumoLane& curb = net_.lanes[net_.edges[e].car_lanes.front()];
        try {
          libsumo::Vehicle::setStop(id, route.edges[k], rng_.uniform(0.3, 0.7) * curb.length_m,
                                    curb.index, rng_.uniform(15.0, 45.0));
          pickup = true;
        } catch (const std::exception&) {
        }
      }
    }
    pickup_.push_back(pickup ? 1 : 0);
    ++next_vehicle_;
    (void)time_s;
    return true;
  }
  ++failed_routes_;
  return false;
}

bool Demand::add_person() {
  if (walk_edges_.size() < 2) return false;
  for (int attempt = 0; attempt < 4; ++attempt) {
    const std::string& from = walk_edges_[rng_.below(walk_edges_.size())];
    const std::string& to = walk_edges_[rng_.below(walk_edges_.size())];
    if (from == to) continue;
    std::vector<libsumo::TraCIStage> stages;
    try {
      stages = libsumo::Simulation::findIntermodalRoute(from, to, "");
    } catch (const std::exception&) {
      continue;
    }
    std::vector<std::string> edges;
    double length = 0.0;
    for (const auto& s : stages) {
      if (s.type != libsumo::STAGE_WALKING) continue;
      for (const auto& e : s.edges) {
        if (edges.empty() || edges.back() != e) edges.push_back(e);
      }
      length += s.length;
    }
    if (edges.size() < 2 || length < 80.0 || length > 1500.0) continue;
    const std::string id = "p" + std::to_string(next_person_++);
    try {
      libsumo::Person::add(id, from, 0.0, libsumo::DEPARTFLAG_NOW, types_[pedestrian_type_].id);
      libsumo::Person::appendWalkingStage(id, edges, -1.0);
    } catch (const std::exception&) {
      continue;
    }
    return true;
  }
  return false;
}

void Demand::tick(double time_s) {
  const int now = libsumo::Vehicle::getIDCount() +
                  static_cast<int>(libsumo::Simulation::getPendingVehicles().size());
  const int deficit = target_ - now;
  if (deficit > 0) {
    // Relax towards the target over ~8 s, at least one candidate per second while below it.
    const int n = std::max(1, rng_.poisson(deficit / 8.0));
    for (int k = 0; k < n; ++k) add_vehicle(time_s);
  }
  if (person_rate_per_s_ > 0.0) {
    const int n = rng_.poisson(person_rate_per_s_);
    for (int k = 0; k < n; ++k) add_person();
  }
}

}  // namespace dplan::world::detail

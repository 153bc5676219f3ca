#include "dplan/world/world_config.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <set>

#include "dplan/core/error.hpp"
#include "dplan/world/scenario_tags.hpp"

namespace dplan::world {

namespace {

void require(bool ok, const std::string& field, const std::string& what) {
  if (!ok) throw ConfigError("world preset", field, what);
}

NetworkSpec grid(std::string name, std::string split, int nx, int ny, double length, int lanes,
                 double speed_mps, std::string junction, std::uint32_t seed) {
  NetworkSpec n;
  n.name = std::move(name);
  n.split = std::move(split);
  n.kind = NetworkSpec::Kind::kGrid;
  n.grid_x = nx;
  n.grid_y = ny;
  n.grid_length_m = length;
  n.lanes = lanes;
  n.speed_mps = speed_mps;
  n.junction_type = std::move(junction);
  n.net_seed = seed;
  return n;
}

NetworkSpec spider(std::string name, std::string split, int arms, int circles, double radius,
                   int lanes, double speed_mps, std::string junction, std::uint32_t seed) {
  NetworkSpec n;
  n.name = std::move(name);
  n.split = std::move(split);
  n.kind = NetworkSpec::Kind::kSpider;
  n.spider_arms = arms;
  n.spider_circles = circles;
  n.spider_radius_m = radius;
  n.lanes = lanes;
  n.speed_mps = speed_mps;
  n.junction_type = std::move(junction);
  n.net_seed = seed;
  return n;
}

NetworkSpec random_net(std::string name, std::string split, int iterations, double min_d,
                       double max_d, int lanes, double speed_mps, std::uint32_t seed) {
  NetworkSpec n;
  n.name = std::move(name);
  n.split = std::move(split);
  n.kind = NetworkSpec::Kind::kRandom;
  n.rand_iterations = iterations;
  n.rand_min_distance_m = min_d;
  n.rand_max_distance_m = max_d;
  n.lanes = lanes;
  n.random_lanes = true;
  n.speed_mps = speed_mps;
  n.junction_type = "priority";
  n.guess_traffic_lights = true;
  n.net_seed = seed;
  return n;
}

NetworkSpec example(std::string name, std::string split, std::string path, std::string what) {
  NetworkSpec n;
  n.name = std::move(name);
  n.split = std::move(split);
  n.kind = NetworkSpec::Kind::kSumoExample;
  n.example_path = std::move(path);
  n.description = std::move(what);
  return n;
}

std::vector<NetworkSpec> make_catalogue() {
  std::vector<NetworkSpec> c;
  // ---- train ----
  {
    auto n = grid("grid-2l-tls", "train", 5, 5, 180.0, 2, 13.89, "traffic_light", 101);
    n.turn_lanes = 1;
    n.sidewalks = true;
    n.description = "5x5 grid, 2 lanes, 50 km/h, signals, left-turn lanes, crossings";
    c.push_back(n);
  }
  {
    auto n = grid("grid-1l-rbl", "train", 5, 4, 140.0, 1, 8.33, "right_before_left", 102);
    n.sidewalks = true;
    n.bike_lanes = true;
    n.perturb_m = 12.0;
    n.description =
        "5x4 perturbed residential grid, 1 lane, 30 km/h, right-before-left, bike lanes";
    c.push_back(n);
  }
  {
    auto n = grid("grid-3l-arterial", "train", 4, 4, 260.0, 3, 16.67, "traffic_light", 103);
    n.turn_lanes = 1;
    n.turn_lane_length_m = 60.0;
    n.description = "4x4 arterial grid, 3 lanes, 60 km/h, signals, left-turn lanes";
    c.push_back(n);
  }
  {
    auto n = grid("grid-4l-boulevard", "train", 3, 4, 320.0, 4, 19.44, "traffic_light", 104);
    n.turn_lanes = 2;
    n.turn_lane_length_m = 70.0;
    n.sidewalks = true;
    n.description = "3x4 boulevards, 4 lanes, 70 km/h, signals, two left-turn lanes, crossings";
    c.push_back(n);
  }
  {
    auto n = spider("spider-2l", "train", 6, 4, 130.0, 2, 13.89, "priority", 105);
    n.guess_traffic_lights = true;
    n.sidewalks = true;
    n.description = "spider web, 6 arms x 4 rings, 2 lanes, 50 km/h, guessed signals";
    c.push_back(n);
  }
  {
    auto n = spider("spider-1l-slow", "train", 5, 3, 95.0, 1, 8.33, "right_before_left", 106);
    n.sidewalks = true;
    n.description = "spider web, 5 arms x 3 rings, 1 lane, 30 km/h, right-before-left";
    c.push_back(n);
  }
  {
    auto n = random_net("rand-mixed", "train", 60, 100.0, 240.0, 3, 13.89, 107);
    n.sidewalks = true;
    n.description = "random network, 1-3 lanes, 50 km/h, priority and guessed signals";
    c.push_back(n);
  }
  {
    auto n = random_net("rand-fast", "train", 40, 220.0, 420.0, 4, 27.78, 108);
    n.description = "random network, 1-4 lanes, 100 km/h, priority and guessed signals";
    c.push_back(n);
  }
  c.push_back(example("berlin-a10", "train", "game/A10KW/osm.net.xml",
                      "OSM: A10 motorway near Koenigs Wusterhausen (Berlin ring), ramps"));
  c.push_back(example("berlin-southeast", "train", "game/DRT/osm.net.xml",
                      "OSM: south-east Berlin, streets with sidewalks and crossings"));
  c.push_back(example("bologna-acosta", "train",
                      "sumolib/scenario/scenarios/RealWorld/acosta/acosta_buslanes.net.xml",
                      "SUMO's Acosta network (Bologna), bus lanes, signals"));
  // ---- val ----
  {
    auto n = grid("grid-val", "val", 4, 4, 200.0, 2, 13.89, "traffic_light", 201);
    n.turn_lanes = 1;
    n.sidewalks = true;
    n.perturb_m = 8.0;
    n.description = "4x4 perturbed grid, 2 lanes, 50 km/h, signals, crossings";
    c.push_back(n);
  }
  {
    auto n = random_net("rand-val", "val", 50, 120.0, 300.0, 3, 16.67, 202);
    n.description = "random network, 1-3 lanes, 60 km/h";
    c.push_back(n);
  }
  c.push_back(
      example("bremen-highway", "val", "game/highway/highway.net.xml", "OSM: highway near Bremen"));
  // ---- test (held out from training entirely) ----
  {
    auto n = grid("grid-test", "test", 5, 4, 170.0, 2, 13.89, "traffic_light", 301);
    n.turn_lanes = 1;
    n.turn_lane_length_m = 45.0;
    n.sidewalks = true;
    n.perturb_m = 10.0;
    n.description = "5x4 perturbed grid, 2 lanes, 50 km/h, signals, left-turn lanes, crossings";
    c.push_back(n);
  }
  {
    auto n = spider("spider-test", "test", 7, 3, 140.0, 2, 16.67, "priority", 302);
    n.guess_traffic_lights = true;
    n.sidewalks = true;
    n.description = "spider web, 7 arms x 3 rings, 2 lanes, 60 km/h, guessed signals, crossings";
    c.push_back(n);
  }
  {
    auto n = random_net("rand-test", "test", 50, 150.0, 350.0, 3, 22.22, 303);
    n.description = "random network, 1-3 lanes, 80 km/h";
    c.push_back(n);
  }
  c.push_back(
      example("braunschweig", "test", "game/bs3d/bs.net.xml", "OSM: Braunschweig city centre"));
  c.push_back(example("bologna-pasubio", "test",
                      "sumolib/scenario/scenarios/RealWorld/pasubio/pasubio_buslanes.net.xml",
                      "SUMO's Pasubio network (Bologna), bus lanes, signals"));
  // ---- tiny (tests and CI) ----
  {
    auto n = grid("tiny-grid", "train", 3, 3, 130.0, 2, 13.89, "traffic_light", 401);
    n.attach_length_m = 100.0;
    n.turn_lanes = 1;
    n.turn_lane_length_m = 35.0;
    n.sidewalks = true;
    n.description = "3x3 grid, 2 lanes, signals, left-turn lanes, crossings";
    c.push_back(n);
  }
  {
    auto n = random_net("tiny-rand", "val", 14, 120.0, 220.0, 2, 13.89, 402);
    n.description = "small random network";
    c.push_back(n);
  }
  {
    auto n = grid("tiny-test", "test", 3, 3, 140.0, 2, 13.89, "traffic_light", 403);
    n.attach_length_m = 100.0;
    n.turn_lanes = 1;
    n.turn_lane_length_m = 35.0;
    n.sidewalks = true;
    n.perturb_m = 6.0;
    n.description = "3x3 perturbed grid, 2 lanes, signals, crossings";
    c.push_back(n);
  }
  for (auto& n : c) {
    if (n.generated() && n.junction_type.empty()) n.junction_type = "priority";
    if (n.kind == NetworkSpec::Kind::kGrid) n.grid_length_m = std::max(n.grid_length_m, 60.0);
  }
  return c;
}

const NetworkSpec& network(const std::string& name) {
  for (const auto& n : network_catalogue()) {
    if (n.name == name) return n;
  }
  throw ConfigError("world preset", "networks", "unknown network '" + name + "'");
}

}  // namespace

const std::vector<NetworkSpec>& network_catalogue() {
  static const std::vector<NetworkSpec> catalogue = make_catalogue();
  return catalogue;
}

void DemandConfig::validate() const {
  require(!density_per_lane_km.empty(), "demand.density_per_lane_km", "needs at least one level");
  for (double d : density_per_lane_km)
    require(d > 0.0 && d < 150.0, "demand.density_per_lane_km", "must be in (0, 150)");
  require(max_vehicles > 0, "demand.max_vehicles", "must be > 0");
  require(region_size_m >= 200.0, "demand.region_size_m", "must be >= 200");
  for (double s : {fringe_trip_share, van_share, truck_share, bus_share, bicycle_share,
                   delivery_share, pickup_share})
    require(s >= 0.0 && s <= 1.0, "demand.*_share", "shares must be in [0, 1]");
  require(van_share + truck_share + bus_share + bicycle_share + delivery_share < 1.0,
          "demand.*_share", "vehicle shares must leave room for cars");
  require(pedestrians_per_km_h >= 0.0, "demand.pedestrians_per_km_h", "must be >= 0");
  require(driver_profiles >= 1, "demand.driver_profiles", "must be >= 1");
}

void SimulationConfig::validate() const {
  require(step_s > 0.0 && step_s <= 0.5, "sim.step_s", "must be in (0, 0.5]");
  require(warmup_s >= 0.0, "sim.warmup_s", "must be >= 0");
  require(record_s > 0.0, "sim.record_s", "must be > 0");
  require(lane_change_duration_s > 0.0, "sim.lane_change_duration_s", "must be > 0");
  require(turn_lateral_accel_mps2 > 0.0, "sim.turn_lateral_accel_mps2", "must be > 0");
}

void CutConfig::validate() const {
  require(history_s >= 0.0 && future_s >= 0.0, "cut.history_s/future_s", "must be >= 0");
  require(closed_loop_s > 0.0, "cut.closed_loop_s", "must be > 0");
  require(event_offset_s >= 0.0 && event_offset_s < closed_loop_s, "cut.event_offset_s",
          "must be in [0, closed_loop_s)");
  require(train_window_s > history_s + future_s, "cut.train_window_s",
          "must exceed history + future");
  require(min_train_window_s > history_s + future_s && min_train_window_s <= train_window_s,
          "cut.min_train_window_s", "must be in (history + future, train_window_s]");
  require(object_radius_m > 0.0 && map_radius_m > 0.0, "cut.*radius_m", "must be > 0");
  require(max_off_road_m >= 0.0, "cut.max_off_road_m", "must be >= 0");
  require(max_steering_rad > 0.0 && max_steering_rad < 1.5, "cut.max_steering_rad",
          "must be in (0, 1.5)");
  require(max_egos_per_run >= 0 && max_test_per_type_per_run >= 0 && bench_per_type >= 0,
          "cut.max_*", "must be >= 0");
  require(!ego_kinds.empty(), "cut.ego_kinds", "needs at least one vehicle kind");
  for (const auto& k : ego_kinds)
    require(k == "car" || k == "van" || k == "truck" || k == "bus" || k == "delivery",
            "cut.ego_kinds", "unknown vehicle kind '" + k + "'");
}

void WorldPreset::validate() const {
  require(!name.empty(), "name", "a preset needs a name");
  require(!networks.empty(), "networks", "a preset needs at least one network");
  require(runs.size() == networks.size(), "runs", "one run count per network");
  std::set<std::string> names;
  for (std::size_t i = 0; i < networks.size(); ++i) {
    const auto& n = networks[i];
    require(names.insert(n.name).second, "networks", "network '" + n.name + "' twice");
    require(n.split == "train" || n.split == "val" || n.split == "test", "networks." + n.name,
            "split must be train, val or test");
    require(runs[i] >= 1, "runs", "network '" + n.name + "' needs at least one run");
    if (n.generated()) {
      require(n.lanes >= 1 && n.lanes <= 4, "networks." + n.name + ".lanes", "must be 1..4");
      require(n.speed_mps >= 8.0 && n.speed_mps <= 28.0, "networks." + n.name + ".speed_mps",
              "must be within 30-100 km/h");
    } else {
      require(!n.example_path.empty(), "networks." + n.name, "needs example_path");
    }
  }
  demand.validate();
  sim.validate();
  cut.validate();
}

std::string WorldPreset::to_string() const {
  std::string s = fmt::format("preset {}: {}\n", name, description);
  for (std::size_t i = 0; i < networks.size(); ++i) {
    s += fmt::format("  {:<18} {:<5} x{}  {}\n", networks[i].name, networks[i].split, runs[i],
                     networks[i].description);
  }
  s += fmt::format("  sim: warm-up {:.0f} s, recorded {:.0f} s per run, step {:.1f} s\n",
                   sim.warmup_s, sim.record_s, sim.step_s);
  s += fmt::format(
      "  cut: train windows <= {:.0f} s, {} egos per run; test <= {} per type per "
      "run; bench14 <= {} per type\n",
      cut.train_window_s, cut.max_egos_per_run, cut.max_test_per_type_per_run, cut.bench_per_type);
  return s;
}

std::vector<std::string> world_preset_names() { return {"tiny", "default", "delivery"}; }

WorldPreset world_preset(const std::string& name) {
  WorldPreset p;
  p.name = name;
  auto add = [&](const std::string& net, int runs) {
    p.networks.push_back(network(net));
    p.runs.push_back(runs);
  };
  if (name == "tiny") {
    p.description = "three small generated networks, seconds to build (tests and CI)";
    add("tiny-grid", 1);
    add("tiny-rand", 1);
    add("tiny-test", 1);
    p.sim.warmup_s = 40.0;
    p.sim.record_s = 65.0;
    p.demand.density_per_lane_km = {18.0};
    p.demand.driver_profiles = 6;
    p.cut.max_egos_per_run = 6;
    p.cut.train_window_s = 30.0;
    p.cut.max_test_per_type_per_run = 4;
    p.cut.bench_per_type = 3;
  } else if (name == "default" || name == "delivery") {
    p.description = name == "default"
                        ? "every network; what the shipped model trains on"
                        : "the default maps with a small, slow delivery vehicle as the ego";
    for (const char* n : {"grid-2l-tls", "grid-1l-rbl", "grid-3l-arterial", "grid-4l-boulevard",
                          "spider-2l", "spider-1l-slow", "rand-mixed", "rand-fast"})
      add(n, 3);
    add("berlin-a10", 3);
    add("berlin-southeast", 3);
    add("bologna-acosta", 3);
    add("grid-val", 2);
    add("rand-val", 2);
    add("bremen-highway", 2);
    add("grid-test", 3);
    add("spider-test", 3);
    add("rand-test", 3);
    add("braunschweig", 3);
    add("bologna-pasubio", 3);
    if (name == "delivery") {
      p.demand.delivery_share = 0.06;
      p.cut.ego_kinds = {"delivery"};
    }
  } else {
    throw ConfigError("command line", "--preset",
                      "unknown world preset '" + name + "' (tiny, default, delivery)");
  }
  p.validate();
  return p;
}

std::string TagRules::to_string() const {
  return fmt::format(
      "stop < {} m/s after >= {} m/s within {} s; lead gap <= {} m; lateral accel >= {} m/s^2 "
      "above {} m/s; high speed >= {} m/s; low speed {}-{} m/s; sustain {} s; pickup range {} m; "
      "pedestrian range {} m; long vehicle >= {} m; stationary {} s with >= {} vehicles; near "
      ">= {} vehicles within {} m; following {} s; event spacing {} s",
      stop_speed_mps, stopping_from_mps, stopping_window_s, lead_gap_m, high_lateral_accel_mps2,
      lateral_min_speed_mps, high_speed_mps, low_speed_min_mps, low_speed_max_mps, sustain_s,
      pickup_range_m, pedestrian_range_m, long_vehicle_m, stationary_s, stationary_vehicles,
      near_vehicles, near_radius_m, following_s, min_event_spacing_s);
}

}  // namespace dplan::world

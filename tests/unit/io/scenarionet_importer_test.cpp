#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "dplan/core/error.hpp"
#include "dplan/io/importer.hpp"
#include "dplan/scenario/route_inference.hpp"
#include "support/test_support.hpp"

namespace dplan::io {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using scenario::TrafficLightState;
using test::TempDir;

constexpr int kSteps = 50;

// A straight eastbound road in ScenarioNet's layout, far from the global origin: lane 100
// (x 0..100 m), a signalised connector 101 (100..130 m), lane 102 (130..200 m), a parallel
// lane 200 to the left, road edges and lines, a crosswalk, a stop sign and a speed bump. The
// ego ("7") drives lane 100 -> 102 at 10 m/s; "3" leads it; "12" is a pedestrian with a gap.
// nuScenes style: valid as 1.0/0.0, sizes [T][1], lanes with polygons, no topology, no lights.
json synthetic_scene(bool nuscenes) {
  const double x0 = 5000.3;
  const double y0 = 7000.6;
  json scene;
  scene["id"] = nuscenes ? "scene-9999" : "synthetic0001";
  scene["version"] = nuscenes ? "nuscenesv1.0-mini" : "v1.2";
  scene["length"] = kSteps;
  json meta;
  meta["dataset"] = nuscenes ? "nuscenes" : "waymo";
  meta["sdc_id"] = "7";
  for (int t = 0; t < kSteps; ++t) {
    // Waymo-like jitter: the spacing is only approximately 0.1 s.
    meta["ts"].push_back(0.1 * t + (!nuscenes && t % 5 == 1 ? 0.001 : 0.0));
  }
  if (nuscenes) {
    meta["map"] = "boston-seaport";
    meta["sample_rate"] = 0.1;
  } else {
    meta["current_time_index"] = 10;
  }
  scene["metadata"] = meta;

  auto track = [&](const char* type, double s0, double lateral, double speed, double length,
                   double width) {
    json t;
    t["type"] = type;
    json& st = t["state"];
    for (int i = 0; i < kSteps; ++i) {
      const double s = s0 + speed * 0.1 * i;
      st["position"].push_back({x0 + s, y0 + lateral, 0.0});
      // Unwrapped headings, as WOMD writes them: 2 pi + 0.
      st["heading"].push_back(nuscenes ? 0.0 : 2.0 * M_PI);
      // nuScenes: forward differences of positions, left at 0 on the last step.
      st["velocity"].push_back({nuscenes && i == kSteps - 1 ? 0.0 : speed, 0.0});
      if (nuscenes) {
        st["valid"].push_back(1.0);
        st["length"].push_back({length});
        st["width"].push_back({width});
        st["height"].push_back({1.5});
      } else {
        st["valid"].push_back(true);
        st["length"].push_back(length);
        st["width"].push_back(width);
        st["height"].push_back(1.5);
      }
    }
    t["metadata"] = {{"track_length", kSteps}, {"type", type}};
    return t;
  };
  // The nuScenes ego box is stored wider than long, as ScenarioNet's converter writes it.
  scene["tracks"]["7"] = nuscenes ? track("VEHICLE", 10.0, 0.0, 10.0, 1.73, 4.08)
                                  : track("VEHICLE", 10.0, 0.0, 10.0, 4.8, 2.0);
  scene["tracks"]["3"] = track("VEHICLE", 40.0, 0.0, 10.0, 4.5, 1.9);
  json ped = track("PEDESTRIAN", 20.0, 6.0, 0.0, 0.6, 0.6);
  for (int i = 20; i < 25; ++i) ped["state"]["valid"][i] = nuscenes ? json(0.0) : json(false);
  scene["tracks"]["12"] = ped;
  scene["tracks"]["40"] = track("TRAFFIC_CONE", 60.0, -2.5, 0.0, 0.5, 0.5);

  auto line = [&](double from, double to, double lateral, bool yaw_column) {
    json pts = json::array();
    for (double s = from; s <= to + 1e-9; s += 1.0) {
      if (yaw_column) {
        pts.push_back({x0 + s, y0 + lateral, 0.0});
      } else {
        pts.push_back({x0 + s, y0 + lateral});
      }
    }
    return pts;
  };
  auto rect = [&](double from, double to, double lateral, double half) {
    return json{{x0 + from, y0 + lateral - half},
                {x0 + to, y0 + lateral - half},
                {x0 + to, y0 + lateral + half},
                {x0 + from, y0 + lateral + half},
                {x0 + from, y0 + lateral - half}};
  };
  json& mf = scene["map_features"];
  auto lane = [&](const char* id, double from, double to, double lateral, json entry, json exit) {
    json l;
    l["type"] = "LANE_SURFACE_STREET";
    l["polyline"] = line(from, to, lateral, true);
    const std::size_t n = l["polyline"].size();
    if (nuscenes) {
      l["speed_limit_kmh"] = 100;
    } else {
      l["speed_limit_mph"] = 40.0;
      l["speed_limit_kmh"] = 64.374;
      l["interpolating"] = false;
      l["entry_lanes"] = entry;
      l["exit_lanes"] = exit;
      l["left_boundaries"] = json::array();
      l["right_boundaries"] = json::array();
      l["left_neighbor"] = json::array();
      l["right_neighbor"] = json::array();
      l["width"] = json::array();
      for (std::size_t k = 0; k < n; ++k) l["width"].push_back({1.8, 1.8});
    }
    mf[id] = l;
  };
  lane("100", 0.0, 100.0, 0.0, json::array(), {101});
  lane("101", 100.0, 130.0, 0.0, {100}, {102});
  lane("102", 130.0, 200.0, 0.0, {101}, json::array());
  lane("200", 0.0, 200.0, 3.6, json::array(), json::array());
  if (nuscenes) {
    // Lanes carry their outline; the junction lane (connector) does not.
    mf["100"]["polygon"] = rect(0.0, 100.0, 0.0, 1.8);
    mf["102"]["polygon"] = rect(130.0, 200.0, 0.0, 1.8);
    mf["200"]["polygon"] = rect(0.0, 200.0, 3.6, 1.8);
    for (const char* id : {"100", "102", "200"}) mf[id].erase("speed_limit_kmh");
  } else {
    mf["100"]["left_neighbor"] = {{{"feature_id", "200"}, {"self_start_index", "0"}}};
    mf["200"]["right_neighbor"] = {{{"feature_id", "100"}, {"self_start_index", "0"}}};
  }
  mf["300"] = {{"type", nuscenes ? "ROAD_LINE_SOLID_SINGLE_WHITE" : "ROAD_EDGE_BOUNDARY"},
               {"polyline", line(0.0, 200.0, -1.8, !nuscenes)}};
  mf["301"] = {{"type", "ROAD_LINE_BROKEN_SINGLE_WHITE"},
               {"polyline", line(0.0, 200.0, 1.8, !nuscenes)}};
  mf["302"] = {{"type", nuscenes ? "ROAD_LINE_SOLID_SINGLE_YELLOW" : "ROAD_EDGE_MEDIAN"},
               {"polyline", line(0.0, 200.0, 5.4, !nuscenes)}};
  mf["400"] = {{"type", "CROSSWALK"}, {"polygon", rect(131.0, 135.0, 1.8, 4.0)}};
  if (!nuscenes) {
    mf["401"] = {{"type", "SPEED_BUMP"}, {"polygon", rect(50.0, 51.0, 0.0, 1.8)}};
    mf["402"] = {{"type", "STOP_SIGN"}, {"position", {x0 + 200.0, y0 + 5.0, 0.0}}, {"lane", {200}}};
    mf["403"] = {{"type", "DRIVEWAY"}, {"polygon", rect(60.0, 66.0, -5.0, 2.0)}};
    json light;
    light["type"] = "TRAFFIC_LIGHT";
    light["lane"] = 101;
    light["stop_point"] = {x0 + 100.0, y0, 0.0};
    for (int t = 0; t < kSteps; ++t) {
      light["state"]["object_state"].push_back(t < 10   ? json("LANE_STATE_STOP")
                                               : t < 20 ? json(nullptr)
                                               : t < 25 ? json("LANE_STATE_CAUTION")
                                                        : json("LANE_STATE_ARROW_GO"));
    }
    light["metadata"] = {{"type", "TRAFFIC_LIGHT"}, {"object_id", "101"}};
    scene["dynamic_map_states"]["101"] = light;
  } else {
    scene["dynamic_map_states"] = json::object();
  }
  return scene;
}

fs::path write_scene(const TempDir& dir, const std::string& name, const json& scene) {
  const auto p = dir / name;
  test::write_file(p, scene.dump());
  return p;
}

std::vector<scenario::Scenario> import(const fs::path& p, ImportReport* report = nullptr) {
  ImportReport local;
  auto importer = make_importer("scenarionet", {});
  return importer->import_file(p, report ? *report : local);
}

bool has_note(const scenario::Scenario& sc, const std::string& part) {
  return std::any_of(sc.notes.begin(), sc.notes.end(),
                     [&](const std::string& n) { return n.find(part) != std::string::npos; });
}

std::size_t valid_steps(const scenario::EgoTrack& ego) {
  return static_cast<std::size_t>(
      std::count_if(ego.states.begin(), ego.states.end(), [](const auto& s) { return s.valid; }));
}

// ---- real scenes ---------------------------------------------------------------------------

TEST(ScenarioNetImporter, AllRealScenesMatchTheManifest) {
  DPLAN_REQUIRE_SHARED_DATA("scenarionet");
  const auto rows = test::read_csv(shared_dir_ / "manifest.csv");
  ASSERT_EQ(rows.size(), 8U);
  auto importer = make_importer("scenarionet", {});
  for (const auto& row : rows) {
    SCOPED_TRACE(row.at("file"));
    ImportReport report;
    const auto scenes = importer->import_file(shared_dir_ / row.at("file"), report);
    ASSERT_EQ(scenes.size(), 1U);
    const auto& sc = scenes[0];
    const std::string& notes = row.at("notes");
    const auto field = [&](const std::string& key) {
      const auto at = notes.find(key + "=");
      if (at == std::string::npos) return std::string();
      const auto v = notes.substr(at + key.size() + 1);
      return v.substr(0, v.find(';'));
    };
    EXPECT_EQ(sc.id, field("scenario_id"));
    EXPECT_EQ(sc.source, "scenarionet");
    EXPECT_EQ(sc.dataset, field("dataset"));
    EXPECT_EQ(sc.num_steps(), std::stoul(row.at("steps")));
    EXPECT_DOUBLE_EQ(sc.dt_s, std::stod(row.at("dt")));
    EXPECT_EQ(sc.num_agents(), std::stoul(row.at("num_agents")));
    ASSERT_EQ(row.at("ego_id_or_index").rfind("id:", 0), 0U);
    EXPECT_EQ(sc.ego.source_id, row.at("ego_id_or_index").substr(3));
    EXPECT_FALSE(sc.ego.inferred);
    EXPECT_EQ(valid_steps(sc.ego), std::stoul(row.at("ego_valid_steps")));
    EXPECT_EQ(sc.timestamps_us.front(), 0);
    EXPECT_NEAR(static_cast<double>(sc.timestamps_us.back()) * 1e-6,
                sc.dt_s * static_cast<double>(sc.num_steps() - 1), 0.05);
    if (sc.dataset == "nuscenes") {
      EXPECT_EQ(sc.city, field("map"));
      EXPECT_EQ(sc.frame.crs, "nuscenes:" + field("map"));
      EXPECT_DOUBLE_EQ(sc.ego.vehicle.length_m, 4.08);  // stored swapped with the width
      EXPECT_DOUBLE_EQ(sc.ego.vehicle.width_m, 1.73);
    } else {
      EXPECT_EQ(sc.frame.crs, "womd-global");
      EXPECT_EQ(sc.current_step, 0);
    }
    // The ego's position at the current step is near the local origin.
    const auto& now = sc.ego.states[static_cast<std::size_t>(sc.current_step)];
    EXPECT_LT(std::hypot(now.x, now.y), 5.0);
    for (const auto& tr : sc.tracks) {
      for (const auto& s : tr.states) {
        if (s.valid) {
          EXPECT_GT(s.heading, -M_PI - 1e-9);
          EXPECT_LE(s.heading, M_PI + 1e-9);
        }
      }
    }
    const auto lights = std::stoul(field("traffic_lights"));
    EXPECT_EQ(sc.traffic_lights.empty(), lights == 0);
    EXPECT_FALSE(sc.map.data().lanes.empty());
    EXPECT_FALSE(sc.map.data().lane_connectors.empty());
    EXPECT_TRUE(sc.mission_goal.has_value());
  }
}

TEST(ScenarioNetImporter, NuScenesLanesWithPolygonsAreLanesTheOthersConnectors) {
  DPLAN_REQUIRE_SHARED_DATA("scenarionet");
  const fs::path p = shared_dir_ / "0.json";
  const json doc = json::parse(test::read_file(p));
  std::set<std::string> with_polygon;
  std::set<std::string> without;
  for (const auto& [id, f] : doc["map_features"].items()) {
    if (f["type"] != "LANE_SURFACE_STREET") continue;
    (f.contains("polygon") ? with_polygon : without).insert(id);
  }
  ImportReport report;
  const auto sc = import(p, &report).at(0);
  const auto& data = sc.map.data();
  EXPECT_EQ(data.lanes.size(), with_polygon.size());
  EXPECT_EQ(data.lane_connectors.size(), without.size());
  for (const auto& l : data.lanes) {
    EXPECT_EQ(with_polygon.count(l.source_id), 1U) << l.source_id;
    EXPECT_FALSE(l.speed_limit_mps.has_value());
    EXPECT_FALSE(l.polygon.empty());
  }
  for (const auto& c : data.lane_connectors) {
    EXPECT_EQ(without.count(c.source_id), 1U) << c.source_id;
    EXPECT_FALSE(c.speed_limit_mps.has_value()) << "the 100 km/h placeholder must be ignored";
  }
  // Topology inferred from endpoints: most connectors join two lanes.
  std::size_t joined = 0;
  for (const auto& c : data.lane_connectors)
    joined += !c.incoming.empty() && !c.outgoing.empty() ? 1 : 0;
  EXPECT_GT(joined, data.lane_connectors.size() / 2);
  EXPECT_TRUE(has_note(sc, "lane connectors"));
  EXPECT_TRUE(has_note(sc, "rear axle"));
  EXPECT_TRUE(has_note(sc, "road edges"));
  EXPECT_TRUE(sc.traffic_lights.empty());
}

TEST(ScenarioNetImporter, WaymoSceneTrafficLights) {
  DPLAN_REQUIRE_SHARED_DATA("scenarionet");
  const fs::path p = shared_dir_ / "sd_waymo_v1.2_eb4b91b10ca94ff2.json";
  const json doc = json::parse(test::read_file(p));
  ImportReport report;
  const auto sc = import(p, &report).at(0);
  const auto& dms = doc["dynamic_map_states"];
  ASSERT_EQ(dms.size(), 14U);
  // Lane 204 has a single point: it is dropped, and its light with it (both reported).
  EXPECT_EQ(sc.traffic_lights.size(), 13U);
  std::size_t reported = 0;
  for (const auto& it : report.skipped) {
    reported += it.what.find("traffic light on lane 204") != std::string::npos ? 1 : 0;
  }
  EXPECT_EQ(reported, 1U);
  std::map<std::string, std::size_t> counts;
  std::map<TrafficLightState, std::size_t> expected;
  for (const auto& [id, v] : dms.items()) {
    if (id == "204") continue;
    for (const auto& s : v["state"]["object_state"]) {
      const std::string str = s.is_null() ? "" : s.get<std::string>();
      expected[str == "LANE_STATE_GO" ? TrafficLightState::kGreen
               : str == "LANE_STATE_STOP" || str == "LANE_STATE_ARROW_STOP"
                   ? TrafficLightState::kRed
                   : TrafficLightState::kUnknown]++;
    }
  }
  std::map<TrafficLightState, std::size_t> got;
  for (const auto& tl : sc.traffic_lights) {
    const scenario::Lane* c = sc.map.lane(tl.lane_connector_id);
    ASSERT_NE(c, nullptr);
    EXPECT_TRUE(c->is_connector) << c->source_id;
    EXPECT_TRUE(dms.contains(c->source_id)) << c->source_id;
    EXPECT_FALSE(c->stop_line_ids.empty());
    EXPECT_FALSE(c->traffic_light_link.empty());
    ASSERT_EQ(tl.states.size(), sc.num_steps());
    for (auto s : tl.states) got[s]++;
  }
  EXPECT_EQ(got, expected);
  // Lane 184 starts red.
  const scenario::Lane* l184 = sc.map.lane(184);
  ASSERT_NE(l184, nullptr);
  EXPECT_EQ(sc.traffic_light_state(184, 0), TrafficLightState::kRed);
  // The Waymo lanes carry their speed limit (40 / 65 mph).
  EXPECT_TRUE(l184->speed_limit_mps.has_value());
  EXPECT_NEAR(*l184->speed_limit_mps, 64.374 / 3.6, 1e-6);
  // The actual, jittered timestamps are kept; the nominal step is 0.1 s.
  EXPECT_DOUBLE_EQ(sc.dt_s, 0.1);
  std::set<std::int64_t> spacing;
  for (std::size_t t = 1; t < sc.num_steps(); ++t)
    spacing.insert(sc.timestamps_us[t] - sc.timestamps_us[t - 1]);
  EXPECT_GT(spacing.size(), 1U);
  // Five one-point lanes are skipped and reported; the speed bump too.
  std::size_t single = 0;
  for (const auto& it : report.skipped)
    single += it.what.find("single point") != std::string::npos ? 1 : 0;
  EXPECT_EQ(single, 5U);
  EXPECT_TRUE(has_note(sc, "speed bumps not imported"));
  // Track ids are the WOMD ids.
  for (const auto& tr : sc.tracks) EXPECT_EQ(std::to_string(tr.id), tr.source_id);
}

TEST(ScenarioNetImporter, RealScenesRouteFollowsTheEgo) {
  DPLAN_REQUIRE_SHARED_DATA("scenarionet");
  auto importer = make_importer("scenarionet", {});
  for (const auto& row : test::read_csv(shared_dir_ / "manifest.csv")) {
    SCOPED_TRACE(row.at("file"));
    ImportReport report;
    const auto sc = importer->import_file(shared_dir_ / row.at("file"), report).at(0);
    EXPECT_FALSE(sc.route.empty());
    EXPECT_FALSE(sc.route.roadblock_ids.empty());
    const auto r = scenario::infer_route(sc.map, sc.ego, {});
    ASSERT_GT(r.valid_steps, 0U);
    EXPECT_GT(static_cast<double>(r.matched_steps) / static_cast<double>(r.valid_steps), 0.8)
        << r.matched_steps << " of " << r.valid_steps;
    // Every route lane exists in the map.
    for (auto id : sc.route.lane_ids) EXPECT_NE(sc.map.lane(id), nullptr) << id;
  }
}

// ---- synthetic scenes ----------------------------------------------------------------------

TEST(ScenarioNetImporter, SyntheticWaymoScene) {
  TempDir dir;
  ImportReport report;
  const auto scenes = import(write_scene(dir, "w.json", synthetic_scene(false)), &report);
  ASSERT_EQ(scenes.size(), 1U);
  const auto& sc = scenes[0];
  EXPECT_EQ(sc.id, "synthetic0001");
  EXPECT_EQ(sc.dataset, "waymo");
  EXPECT_EQ(sc.source, "scenarionet");
  EXPECT_TRUE(sc.city.empty());
  EXPECT_EQ(sc.frame.crs, "womd-global");
  // Origin: the ego's centre at current step 10 (x = 5000.3 + 10 + 10), rounded.
  EXPECT_EQ(sc.current_step, 10);
  EXPECT_DOUBLE_EQ(sc.frame.origin_x, 5020.0);
  EXPECT_DOUBLE_EQ(sc.frame.origin_y, 7001.0);
  // Time: jittered timestamps kept, dt the median spacing rounded to ms.
  ASSERT_EQ(sc.num_steps(), static_cast<std::size_t>(kSteps));
  EXPECT_EQ(sc.timestamps_us[1], 101000);
  EXPECT_EQ(sc.timestamps_us[2], 200000);
  EXPECT_EQ(sc.timestamps_us[6], 601000);
  EXPECT_DOUBLE_EQ(sc.dt_s, 0.1);
  // Tracks: numeric ids in order, types, wrapped headings, the pedestrian's gap kept invalid.
  ASSERT_EQ(sc.num_agents(), 4U);
  ASSERT_EQ(sc.tracks.size(), 3U);
  EXPECT_EQ(sc.tracks[0].id, 3);
  EXPECT_EQ(sc.tracks[1].id, 12);
  EXPECT_EQ(sc.tracks[2].id, 40);
  EXPECT_EQ(sc.tracks[1].category, scenario::AgentCategory::kPedestrian);
  EXPECT_EQ(sc.tracks[2].category, scenario::AgentCategory::kTrafficCone);
  EXPECT_NEAR(sc.tracks[0].states[0].heading, 0.0, 1e-9);
  EXPECT_DOUBLE_EQ(sc.tracks[0].states[0].x, 5040.3 - 5020.0);
  EXPECT_EQ(sc.tracks[1].valid_count(), static_cast<std::size_t>(kSteps - 5));
  EXPECT_FALSE(sc.tracks[1].states[22].valid);
  EXPECT_TRUE(has_note(sc, "gaps"));
  // Ego: rear axle behind the box centre; body-frame speed.
  EXPECT_EQ(sc.ego.source_id, "7");
  EXPECT_DOUBLE_EQ(sc.ego.vehicle.length_m, 4.8);
  EXPECT_EQ(valid_steps(sc.ego), static_cast<std::size_t>(kSteps));
  const auto& e = sc.ego.states[10];
  EXPECT_NEAR(e.x, 0.3 - sc.ego.vehicle.rear_axle_to_center_m(), 1e-9);
  EXPECT_NEAR(e.v_lon, 10.0, 1e-9);
  // Map: given topology and widths, the signalised lane is a connector with a stop line.
  const auto& data = sc.map.data();
  EXPECT_EQ(data.lanes.size(), 3U);
  ASSERT_EQ(data.lane_connectors.size(), 1U);
  const auto& conn = data.lane_connectors[0];
  EXPECT_EQ(conn.id, 101);
  EXPECT_EQ(conn.incoming, std::vector<scenario::ElementId>{100});
  EXPECT_EQ(conn.outgoing, std::vector<scenario::ElementId>{102});
  EXPECT_FALSE(conn.stop_line_ids.empty());
  const scenario::Lane* l100 = sc.map.lane(100);
  ASSERT_NE(l100, nullptr);
  EXPECT_NEAR(l100->width_m, 3.6, 1e-9);
  EXPECT_NEAR(*l100->speed_limit_mps, 64.374 / 3.6, 1e-9);
  EXPECT_EQ(l100->left_neighbor, 200);
  EXPECT_EQ(data.crosswalks.size(), 1U);
  std::size_t stop_signs = 0;
  for (const auto& s : data.stop_lines)
    stop_signs += s.type == scenario::StopLineType::kStopSign ? 1 : 0;
  EXPECT_EQ(stop_signs, 1U);
  std::map<scenario::RoadLineType, int> lines;
  for (const auto& l : data.road_lines) lines[l.type]++;
  EXPECT_EQ(lines[scenario::RoadLineType::kRoadEdge], 1);
  EXPECT_EQ(lines[scenario::RoadLineType::kMedian], 1);
  EXPECT_EQ(lines[scenario::RoadLineType::kBrokenWhite], 1);
  EXPECT_TRUE(std::any_of(data.drivable_areas.begin(), data.drivable_areas.end(),
                          [](const auto& a) { return a.kind == "driveway"; }));
  EXPECT_TRUE(has_note(sc, "1 speed bumps not imported"));
  // Traffic light on 101: red, unknown (null), yellow, green (arrow).
  ASSERT_EQ(sc.traffic_lights.size(), 1U);
  EXPECT_EQ(sc.traffic_light_state(101, 0), TrafficLightState::kRed);
  EXPECT_EQ(sc.traffic_light_state(101, 15), TrafficLightState::kUnknown);
  EXPECT_EQ(sc.traffic_light_state(101, 22), TrafficLightState::kYellow);
  EXPECT_EQ(sc.traffic_light_state(101, 30), TrafficLightState::kGreen);
  // Route along 100 -> 101 -> 102; goal at the last ego pose.
  EXPECT_EQ(sc.route.lane_ids, (std::vector<scenario::ElementId>{100, 101, 102}));
  ASSERT_TRUE(sc.mission_goal.has_value());
  EXPECT_NEAR(sc.mission_goal->x, sc.ego.states.back().x, 1e-12);
}

TEST(ScenarioNetImporter, SyntheticNuScenesScene) {
  TempDir dir;
  ImportReport report;
  const auto sc = import(write_scene(dir, "n.json", synthetic_scene(true)), &report).at(0);
  EXPECT_EQ(sc.dataset, "nuscenes");
  EXPECT_EQ(sc.city, "boston-seaport");
  EXPECT_EQ(sc.frame.crs, "nuscenes:boston-seaport");
  EXPECT_EQ(sc.current_step, 0);
  EXPECT_DOUBLE_EQ(sc.dt_s, 0.1);
  // Lanes with a polygon are lanes; the one without is a connector, joined by endpoints.
  const auto& data = sc.map.data();
  EXPECT_EQ(data.lanes.size(), 3U);
  ASSERT_EQ(data.lane_connectors.size(), 1U);
  const auto& conn = data.lane_connectors[0];
  EXPECT_EQ(conn.source_id, "101");
  EXPECT_FALSE(conn.speed_limit_mps.has_value());
  EXPECT_EQ(conn.incoming.size(), 1U);
  EXPECT_EQ(conn.outgoing.size(), 1U);
  // The "boundary_" naming is nuScenes' drivable-area outline; here no line has it.
  for (const auto& l : data.road_lines) EXPECT_NE(l.type, scenario::RoadLineType::kRoadEdge);
  // Ego: the box is swapped back to 4.08 x 1.73; the given position is the rear axle.
  EXPECT_DOUBLE_EQ(sc.ego.vehicle.length_m, 4.08);
  EXPECT_DOUBLE_EQ(sc.ego.vehicle.width_m, 1.73);
  EXPECT_EQ(report.inferred.size(), 2U);  // the swap and the lane / connector split
  for (std::size_t t = 0; t < sc.num_steps(); ++t) {
    const auto& e = sc.ego.states[t];
    ASSERT_TRUE(e.valid);
    EXPECT_NEAR(e.x + sc.frame.origin_x, 5000.3 + 10.0 + 1.0 * static_cast<double>(t), 1e-6);
    EXPECT_NEAR(e.y + sc.frame.origin_y, 7000.6, 1e-6);
    EXPECT_NEAR(e.v_lon, 10.0, 1e-9);  // the last step's 0 repaired
    EXPECT_NEAR(e.v_lat, 0.0, 1e-9);
  }
  EXPECT_TRUE(has_note(sc, "(the backward difference) on 2 tracks"));  // the ego and the lead car
  // Valid as numbers, sizes as [T][1].
  ASSERT_EQ(sc.tracks.size(), 3U);
  for (const auto& tr : sc.tracks) {
    if (tr.source_id == "12") {
      EXPECT_EQ(tr.valid_count(), static_cast<std::size_t>(kSteps - 5));
    }
    if (tr.source_id == "3") {
      EXPECT_DOUBLE_EQ(tr.states[0].length, 4.5);
    }
  }
  EXPECT_FALSE(sc.route.empty());
}

TEST(ScenarioNetImporter, OnePointLaneIsSkippedAndReported) {
  TempDir dir;
  json scene = synthetic_scene(false);
  scene["map_features"]["999"] = scene["map_features"]["200"];
  scene["map_features"]["999"]["polyline"] = {{5000.0, 7010.0, 0.0}};
  scene["map_features"]["999"]["width"] = {{1.5, 1.5}};
  ImportReport report;
  const auto sc = import(write_scene(dir, "one.json", scene), &report).at(0);
  EXPECT_EQ(sc.map.data().lanes.size() + sc.map.data().lane_connectors.size(), 4U);
  ASSERT_EQ(report.skipped.size(), 2U);  // the lane and the speed bump
  const auto it = std::find_if(report.skipped.begin(), report.skipped.end(), [](const auto& i) {
    return i.what.find("lane 999") != std::string::npos;
  });
  ASSERT_NE(it, report.skipped.end());
  EXPECT_NE(it->what.find("single point"), std::string::npos);
  EXPECT_EQ(it->scenario_id, "synthetic0001");
}

// ---- bad input -----------------------------------------------------------------------------

// Imports `p` expecting a DataError whose message names the file and contains `part` (the
// field, or for syntax errors the diagnosis).
void expect_data_error(const fs::path& p, const std::string& part) {
  SCOPED_TRACE(part);
  try {
    import(p);
    ADD_FAILURE() << "no DataError for " << p;
  } catch (const DataError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(p.string()), std::string::npos) << what;
    EXPECT_NE(what.find(part), std::string::npos) << what;
  }
}

fs::path write_text(const TempDir& dir, const std::string& name, const std::string& text) {
  const auto p = dir / name;
  test::write_file(p, text);
  return p;
}

TEST(ScenarioNetImporter, BadInputThrowsDataErrorNamingFileAndField) {
  TempDir dir;
  const json good = synthetic_scene(false);
  const std::string text = good.dump();

  expect_data_error(write_text(dir, "truncated.json", text.substr(0, text.size() / 2)),
                    "truncated");
  expect_data_error(write_text(dir, "malformed.json", "{\"id\": \"x\", \"length\": ]"),
                    "malformed JSON");
  expect_data_error(write_text(dir, "empty.json", ""), "empty");
  expect_data_error(write_text(dir, "array.json", "[1, 2]"), "expected a JSON object");
  expect_data_error(dir / "does_not_exist.json", "no such file");

  auto mutated = [&](const std::string& name, auto&& fn) {
    json s = good;
    fn(s);
    return write_scene(dir, name, s);
  };
  expect_data_error(
      mutated("no_heading.json", [](json& s) { s["tracks"]["3"]["state"].erase("heading"); }),
      "field 'tracks.3.state.heading': missing key");
  expect_data_error(mutated("no_tracks.json", [](json& s) { s.erase("tracks"); }),
                    "field 'tracks'");
  expect_data_error(mutated("no_ts.json", [](json& s) { s["metadata"].erase("ts"); }),
                    "field 'metadata.ts'");
  expect_data_error(mutated("no_map.json", [](json& s) { s.erase("map_features"); }),
                    "field 'map_features'");
  expect_data_error(mutated("no_dataset.json", [](json& s) { s["metadata"].erase("dataset"); }),
                    "metadata.dataset");
  expect_data_error(mutated("empty_polyline.json",
                            [](json& s) { s["map_features"]["102"]["polyline"] = json::array(); }),
                    "field 'map_features.102.polyline': zero-length polyline");
  expect_data_error(mutated("empty_crosswalk.json",
                            [](json& s) { s["map_features"]["400"]["polygon"] = json::array(); }),
                    "field 'map_features.400.polygon': zero-length polygon");
  expect_data_error(
      mutated("unknown_type.json", [](json& s) { s["tracks"]["12"]["type"] = "SPACESHIP"; }),
      "field 'tracks.12.type': unknown object type 'SPACESHIP'");
  expect_data_error(
      mutated("unknown_feature.json", [](json& s) { s["map_features"]["301"]["type"] = "LAVA"; }),
      "field 'map_features.301.type': unknown map feature type");
  expect_data_error(mutated("missing_sdc.json", [](json& s) { s["metadata"]["sdc_id"] = "999"; }),
                    "field 'metadata.sdc_id': names track '999'");
  expect_data_error(mutated("sdc_removed.json", [](json& s) { s["tracks"].erase("7"); }),
                    "metadata.sdc_id");
  expect_data_error(
      mutated("short_velocity.json",
              [](json& s) { s["tracks"]["3"]["state"]["velocity"].erase(0); }),
      "field 'tracks.3.state.velocity': has 49 entries, but the scene's length is 50");
  expect_data_error(mutated("short_ts.json", [](json& s) { s["metadata"]["ts"].erase(3); }),
                    "field 'metadata.ts'");
  expect_data_error(
      mutated("short_light.json",
              [](json& s) { s["dynamic_map_states"]["101"]["state"]["object_state"].erase(0); }),
      "dynamic_map_states.101.state.object_state");
  expect_data_error(mutated("long_length.json", [](json& s) { s["length"] = 51; }),
                    "has 50 entries");
  expect_data_error(
      mutated(
          "bad_light.json",
          [](json& s) { s["dynamic_map_states"]["101"]["state"]["object_state"][4] = "PURPLE"; }),
      "field 'dynamic_map_states.101.state.object_state[4]': unknown traffic-light state");
  expect_data_error(mutated("ts_backwards.json", [](json& s) { s["metadata"]["ts"][5] = 0.3; }),
                    "field 'metadata.ts[5]': timestamps must increase");
  expect_data_error(
      mutated("bad_valid.json", [](json& s) { s["tracks"]["3"]["state"]["valid"][2] = "yes"; }),
      "field 'tracks.3.state.valid[2]'");
  expect_data_error(
      mutated("bad_width.json", [](json& s) { s["map_features"]["100"]["width"].erase(0); }),
      "field 'map_features.100.width'");
  expect_data_error(
      mutated("bad_index.json", [](json& s) { s["metadata"]["current_time_index"] = 50; }),
      "field 'metadata.current_time_index'");
  expect_data_error(mutated("ego_invalid.json",
                            [](json& s) {
                              for (auto& v : s["tracks"]["7"]["state"]["valid"]) v = false;
                            }),
                    "tracks.7.state.valid");

  // Non-finite numbers: no double holds 1e999, so the parser rejects the file and names the
  // token (nlohmann reports no path for it). The importer checks finiteness again per field.
  auto with_token = [&](const std::string& name, const char* token, auto&& fn) {
    json m = good;
    fn(m) = 123456.789;
    std::string t = m.dump();
    t.replace(t.find("123456.789"), 10, token);
    return write_text(dir, name, t);
  };
  expect_data_error(
      with_token("inf_position.json", "1e999",
                 [](json& m) -> json& { return m["tracks"]["3"]["state"]["position"][5][0]; }),
      "1e999");
  expect_data_error(
      with_token("inf_polyline.json", "-1e999",
                 [](json& m) -> json& { return m["map_features"]["102"]["polyline"][3][1]; }),
      "-1e999");
  expect_data_error(
      with_token("inf_ts.json", "1e999", [](json& m) -> json& { return m["metadata"]["ts"][7]; }),
      "number overflow");
}

TEST(ScenarioNetImporter, ValuesAtInvalidStepsAreIgnored) {
  TempDir dir;
  json s = synthetic_scene(false);
  s["tracks"]["12"]["state"]["position"][21] = {nullptr, nullptr, nullptr};
  s["tracks"]["12"]["state"]["heading"][22] = "junk";
  ImportReport report;
  const auto sc = import(write_scene(dir, "junk.json", s), &report).at(0);
  EXPECT_EQ(sc.tracks.size(), 3U);
}

}  // namespace
}  // namespace dplan::io

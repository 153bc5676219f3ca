#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "dplan/core/error.hpp"
#include "dplan/io/importer.hpp"
#include "support/test_support.hpp"

namespace dplan::io {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using test::TempDir;

// A small Nocturne-style scene: two eastbound lanes between road lines, an ego and a lead car
// driving along +x, headings in the given unit.
json synthetic_scene(bool degrees, bool v2) {
  json scene;
  scene["name"] = "synthetic.json";
  if (v2) {
    scene["scenario_id"] = "synthetic0001";
    scene["metadata"] = {{"sdc_track_index", 1},
                         {"objects_of_interest", json::array()},
                         {"tracks_to_predict", json::array()}};
  }
  const double heading = 0.05;  // slightly north of east, moving that way
  auto object = [&](double x0, double speed) {
    json o;
    o["type"] = "vehicle";
    o["width"] = 2.0;
    o["length"] = 4.5;
    if (v2) o["height"] = 1.6;
    for (int t = 0; t < 91; ++t) {
      const double s = x0 + speed * 0.1 * t;
      o["position"].push_back(
          {{"x", 1000.0 + s * std::cos(heading)}, {"y", 500.0 + s * std::sin(heading)}});
      o["velocity"].push_back({{"x", speed * std::cos(heading)}, {"y", speed * std::sin(heading)}});
      o["heading"].push_back(degrees ? heading * 180.0 / M_PI : heading);
      o["valid"].push_back(true);
    }
    o["goalPosition"] = o["position"].back();
    return o;
  };
  scene["objects"] = {object(40, 8.0), object(10, 10.0)};  // the ego is the last object
  auto line = [&](double offset, const char* type) {
    json r;
    r["type"] = type;
    for (int k = 0; k <= 60; ++k) {
      const double s = 5.0 * k;
      r["geometry"].push_back({{"x", 1000.0 + s * std::cos(heading) - offset * std::sin(heading)},
                               {"y", 500.0 + s * std::sin(heading) + offset * std::cos(heading)}});
    }
    return r;
  };
  scene["roads"] = {line(0.0, "lane"), line(3.6, "lane"), line(-1.8, "road_edge"),
                    line(1.8, "road_line"), line(5.4, "road_edge")};
  scene["tl_states"] = json::object();
  return scene;
}

fs::path write_scene(const TempDir& dir, const std::string& name, const json& scene) {
  const auto p = dir / name;
  test::write_file(p, scene.dump());
  return p;
}

std::vector<scenario::Scenario> import(const fs::path& p, ImportReport* report = nullptr) {
  ImportReport local;
  auto importer = make_importer("womd", {});
  return importer->import_file(p, report ? *report : local);
}

TEST(WomdImporter, AllRealScenesMatchTheManifest) {
  DPLAN_REQUIRE_SHARED_DATA("womd");
  const auto rows = test::read_csv(shared_dir_ / "manifest.csv");
  ASSERT_EQ(rows.size(), 63U);
  auto importer = make_importer("womd", {});
  std::size_t inside = 0;
  std::size_t valid = 0;
  for (const auto& row : rows) {
    SCOPED_TRACE(row.at("file"));
    ImportReport report;
    const auto scenes = importer->import_file(shared_dir_ / row.at("file"), report);
    ASSERT_EQ(scenes.size(), 1U);
    const auto& sc = scenes[0];
    EXPECT_EQ("womd_" + sc.id + ".json", row.at("file"));
    EXPECT_EQ(sc.num_steps(), std::stoul(row.at("steps")));
    EXPECT_DOUBLE_EQ(sc.dt_s, std::stod(row.at("dt")));
    EXPECT_EQ(sc.num_agents(), std::stoul(row.at("num_agents")));
    const std::string& ego = row.at("ego_id_or_index");
    const std::string& notes = row.at("notes");
    if (ego == "unknown") {
      EXPECT_TRUE(sc.ego.inferred);
    } else {
      EXPECT_FALSE(sc.ego.inferred);
      std::size_t valid_ego = 0;
      for (const auto& s : sc.ego.states) valid_ego += s.valid ? 1 : 0;
      EXPECT_EQ(valid_ego, std::stoul(row.at("ego_valid_steps")));
      const auto id = notes.substr(notes.find("ego_object_id=") + 14);
      EXPECT_EQ(sc.ego.source_id, id.substr(0, id.find(';')));
    }
    const bool deg = notes.find("heading=deg") != std::string::npos;
    bool noted = false;
    for (const auto& n : sc.notes) {
      if (n.rfind("heading unit: ", 0) == 0) {
        noted = true;
        EXPECT_EQ(n.rfind(deg ? "heading unit: degrees" : "heading unit: radians", 0), 0U) << n;
      }
    }
    EXPECT_TRUE(noted);
    if (notes.find("traffic_lights=") != std::string::npos) {
      EXPECT_FALSE(sc.traffic_lights.empty());
    }
    EXPECT_FALSE(sc.map.data().lanes.empty());
    // The inferred lane polygons carry the ego: count centre positions inside a lane or connector.
    for (std::size_t t = 0; t < sc.num_steps(); ++t) {
      if (!sc.ego.states[t].valid) continue;
      ++valid;
      const auto c = sc.ego.center(t).position();
      if (!sc.map.lanes_containing(c).empty() ||
          !sc.map.lanes_containing(c, scenario::Layer::kLaneConnector).empty()) {
        ++inside;
      }
    }
    if (sc.num_steps() > 20 && notes.find("trimmed test fixture") == std::string::npos) {
      EXPECT_FALSE(sc.route.empty());
    }
  }
  EXPECT_GT(static_cast<double>(inside) / static_cast<double>(valid), 0.9);
}

TEST(WomdImporter, SyntheticSceneBuildsLanesGraphAndRoute) {
  TempDir dir;
  ImportReport report;
  const auto scenes = import(write_scene(dir, "s.json", synthetic_scene(true, false)), &report);
  ASSERT_EQ(scenes.size(), 1U);
  const auto& sc = scenes[0];
  EXPECT_TRUE(sc.ego.inferred);
  ASSERT_EQ(report.inferred.size(), 1U);  // the ego; the unit was checked against velocity
  EXPECT_EQ(sc.map.data().lanes.size(), 2U);
  const auto& lane0 = sc.map.data().lanes[0];
  // Bounded by the edge at -1.8 m and the line at +1.8 m: width 3.6 m.
  EXPECT_NEAR(lane0.width_m, 3.6, 0.05);
  EXPECT_EQ(lane0.left_neighbor, sc.map.data().lanes[1].id);
  EXPECT_EQ(sc.map.data().roadblocks.size(), 1U);  // the two parallel lanes form one roadblock
  // The ego's rear axle is 1.6 m behind the centre along the heading (4.5 m scaled Pacifica).
  const auto& e = sc.ego.states[sc.current_step];
  EXPECT_NEAR(e.heading, 0.05, 1e-9);
  EXPECT_NEAR(e.v_lon, 10.0, 1e-6);
  EXPECT_NEAR(e.v_lat, 0.0, 1e-6);
  EXPECT_NEAR(e.a_lon, 0.0, 1e-6);
  EXPECT_EQ(sc.route.lane_ids, (std::vector<scenario::ElementId>{lane0.id}));
  EXPECT_EQ(sc.frame.crs, "womd-global");
  // Local frame: the ego's centre at the current step is near the origin.
  EXPECT_LT(std::hypot(sc.ego.center(10).x, sc.ego.center(10).y), 1.0);
}

TEST(WomdImporter, HeadingUnitIsDetectedEvenWhenItBreaksTheVariantRule) {
  TempDir dir;
  // A gpudrive-v2 file (radians by rule) with headings in degrees, and a nocturne file
  // (degrees by rule) with radians.
  for (const auto& [degrees, v2] : {std::pair{true, true}, std::pair{false, false}}) {
    ImportReport report;
    const auto sc = import(write_scene(dir, "h.json", synthetic_scene(degrees, v2)), &report)[0];
    EXPECT_NEAR(sc.ego.states[10].heading, 0.05, 1e-9);
    bool flagged = false;
    for (const auto& it : report.inferred)
      flagged = flagged || it.what.find("breaks") != std::string::npos;
    EXPECT_TRUE(flagged);
  }
}

TEST(WomdImporter, SinglePointLanesAreSkippedAndReported) {
  TempDir dir;
  auto scene = synthetic_scene(true, false);
  scene["roads"].push_back({{"type", "lane"}, {"geometry", {{{"x", 1.0}, {"y", 2.0}}}}});
  ImportReport report;
  const auto sc = import(write_scene(dir, "s.json", scene), &report)[0];
  ASSERT_EQ(report.skipped.size(), 1U);
  EXPECT_NE(report.skipped[0].what.find("single point"), std::string::npos);
  EXPECT_EQ(sc.map.data().lanes.size(), 2U);
}

TEST(WomdImporter, GapsStayInvalid) {
  TempDir dir;
  auto scene = synthetic_scene(true, false);
  for (int t = 30; t < 40; ++t) {
    scene["objects"][0]["valid"][t] = false;
    scene["objects"][0]["position"][t] = {{"x", -10000}, {"y", -10000}};
  }
  const auto sc = import(write_scene(dir, "s.json", scene))[0];
  ASSERT_EQ(sc.tracks.size(), 1U);
  EXPECT_EQ(sc.tracks[0].valid_count(), 81U);
  EXPECT_FALSE(sc.tracks[0].states[35].valid);
}

struct BadCase {
  const char* name;
  std::function<void(json&)> mutate;
  const char* field;  // expected DataError::field() prefix
};

TEST(WomdImporter, BadInputNamesFileAndField) {
  TempDir dir;
  const std::vector<BadCase> cases = {
      {"missing roads", [](json& s) { s.erase("roads"); }, "roads"},
      {"objects not an array", [](json& s) { s["objects"] = 3; }, "objects"},
      {"no objects", [](json& s) { s["objects"] = json::array(); }, "objects"},
      {"unknown type", [](json& s) { s["objects"][0]["type"] = "spaceship"; }, "objects[0].type"},
      {"zero-length polyline", [](json& s) { s["roads"][0]["geometry"] = json::array(); },
       "roads[0].geometry"},
      {"point without y", [](json& s) { s["roads"][1]["geometry"][3].erase("y"); },
       "roads[1].geometry[3]"},
      {"string coordinate", [](json& s) { s["objects"][1]["position"][5]["x"] = "oops"; },
       "objects[1].position[5]"},
      {"short heading array", [](json& s) { s["objects"][1]["heading"].erase(0); },
       "objects[1].heading"},
      {"bad sdc index",
       [](json& s) {
         s["metadata"] = {{"sdc_track_index", 7}};
       },
       "metadata.sdc_track_index"},
      {"negative size", [](json& s) { s["objects"][0]["width"] = -2.0; }, "objects[0]"},
      {"unknown road type", [](json& s) { s["roads"][0]["type"] = "river"; }, "roads[0].type"},
      {"bad light state",
       [](json& s) {
         s["tl_states"]["1"] = {
             {"state", {"purple"}}, {"time_index", {0}}, {"x", {0}}, {"y", {0}}, {"z", {0}}};
       },
       "tl_states.1.state[0]"},
      {"light step out of range",
       [](json& s) {
         s["tl_states"]["1"] = {
             {"state", {"go"}}, {"time_index", {500}}, {"x", {0}}, {"y", {0}}, {"z", {0}}};
       },
       "tl_states.1.time_index[0]"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    auto scene = synthetic_scene(true, false);
    c.mutate(scene);
    const auto p = write_scene(dir, "bad.json", scene);
    try {
      import(p);
      ADD_FAILURE() << "no error";
    } catch (const DataError& e) {
      EXPECT_EQ(e.file(), p.string());
      EXPECT_EQ(e.field().rfind(c.field, 0), 0U) << "field was '" << e.field() << "'";
    }
  }
}

TEST(WomdImporter, BrokenFilesFailClearly) {
  TempDir dir;
  const std::string good = synthetic_scene(true, false).dump();
  test::write_file(dir / "truncated.json", good.substr(0, good.size() / 2));
  test::write_file(dir / "malformed.json", "{\"objects\": [}");
  test::write_file(dir / "empty.json", "");
  test::write_file(dir / "array.json", "[1, 2, 3]");
  std::string inf = good;
  inf.replace(inf.find("\"width\":2.0"), 11, "\"width\":1e999");
  test::write_file(dir / "inf.json", inf);
  for (const char* name :
       {"truncated.json", "malformed.json", "empty.json", "array.json", "inf.json"}) {
    SCOPED_TRACE(name);
    try {
      import(dir / name);
      ADD_FAILURE() << "no error";
    } catch (const DataError& e) {
      EXPECT_EQ(e.file(), (dir / name).string());
    }
  }
  try {
    import(dir / "truncated.json");
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos) << e.what();
  }
  EXPECT_THROW(import(dir / "does-not-exist.json"), DataError);
  EXPECT_THROW(import(dir.path()), DataError);
}

}  // namespace
}  // namespace dplan::io

// nuPlan importer: the fixture (a signalised intersection, support/nuplan_fixture.hpp) through
// the importer, checked against what the fixture wrote; then bad logs and bad maps.
#include <gdal_priv.h>
#include <gtest/gtest.h>
#include <ogrsf_frmts.h>
#include <sqlite3.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>

#include "dplan/core/error.hpp"
#include "dplan/io/importer.hpp"
#include "dplan/scenario/codec.hpp"
#include "dplan/scenario/store.hpp"
#include "support/nuplan_fixture.hpp"
#include "support/test_support.hpp"

namespace dplan::test {
namespace {

namespace fs = std::filesystem;
using geometry::Vec2;
using io::ImportOptions;
using io::ImportReport;
using scenario::AgentCategory;
using scenario::Scenario;
using scenario::TrafficLightState;

std::vector<Scenario> import(const NuplanFixture& fx, ImportOptions opt = {},
                             ImportReport* report = nullptr) {
  if (!opt.nuplan_map && !opt.nuplan_maps_root) opt.nuplan_maps_root = fx.maps_root;
  ImportReport local;
  return io::make_importer("nuplan", opt)
      ->import_file(fx.db_path, report != nullptr ? *report : local);
}

// Runs SQL on a log .db or a map .gpkg (both are SQLite files).
void exec_sql(const fs::path& file, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(file.c_str(), &db), SQLITE_OK);
  char* err = nullptr;
  const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err);
  const std::string msg = err != nullptr ? err : "";
  sqlite3_free(err);
  sqlite3_close(db);
  ASSERT_EQ(rc, SQLITE_OK) << msg << " in: " << sql;
}

template <typename Fn>
DataError data_error(Fn&& fn) {
  try {
    fn();
  } catch (const DataError& e) {
    return e;
  } catch (const std::exception& e) {
    ADD_FAILURE() << "expected a dplan::DataError, got: " << e.what();
    return DataError("", "", "wrong exception type");
  }
  ADD_FAILURE() << "expected a dplan::DataError, nothing was thrown";
  return DataError("", "", "nothing thrown");
}

double dist_to_line(const std::vector<std::pair<double, double>>& line, double x, double y) {
  double best = 1e18;
  for (std::size_t i = 0; i + 1 < line.size(); ++i) {
    const Vec2 a{line[i].first, line[i].second};
    const Vec2 b{line[i + 1].first, line[i + 1].second};
    const Vec2 ab = b - a;
    const double u = std::clamp((Vec2{x, y} - a).dot(ab) / ab.squared_norm(), 0.0, 1.0);
    best = std::min(best, geometry::distance(a + ab * u, {x, y}));
  }
  return best;
}

class NuplanImport : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    fx_ = new NuplanFixture(write_nuplan_fixture(dir_->path() / "fixture", {}));
    report_ = new ImportReport;
    scenarios_ = new std::vector<Scenario>(import(*fx_, {}, report_));
  }
  static void TearDownTestSuite() {
    delete scenarios_;
    delete report_;
    delete fx_;
    delete dir_;
  }

  static const NuplanFixture& fx() { return *fx_; }
  static const std::vector<Scenario>& scenarios() { return *scenarios_; }
  static const Scenario& first() { return scenarios_->at(0); }

  // lidar_pc row (fixture frame) of a scenario step.
  static std::size_t frame_of(const Scenario& sc, std::size_t step) {
    const std::int64_t d = sc.timestamps_us.at(step) - fx_->frames.front().timestamp_us;
    EXPECT_EQ(d % 50000, 0);
    return static_cast<std::size_t>(d / 50000);
  }
  static Vec2 origin(const Scenario& sc) { return {sc.frame.origin_x, sc.frame.origin_y}; }
  static Vec2 local(const Scenario& sc, double x, double y) { return Vec2{x, y} - origin(sc); }

  // A copy of the fixture files in a fresh directory, for tests that damage them.
  NuplanFixture copy() {
    const fs::path dst = scratch_.path() / ("copy" + std::to_string(copies_++));
    fs::copy(fx_->db_path.parent_path(), dst, fs::copy_options::recursive);
    NuplanFixture c = *fx_;
    c.db_path = dst / fx_->db_path.filename();
    c.maps_root = dst / "maps";
    c.gpkg_path = dst / fs::relative(fx_->gpkg_path, fx_->db_path.parent_path());
    return c;
  }

  static TempDir* dir_;
  static NuplanFixture* fx_;
  static ImportReport* report_;
  static std::vector<Scenario>* scenarios_;
  TempDir scratch_;
  int copies_ = 0;
};

TempDir* NuplanImport::dir_ = nullptr;
NuplanFixture* NuplanImport::fx_ = nullptr;
ImportReport* NuplanImport::report_ = nullptr;
std::vector<Scenario>* NuplanImport::scenarios_ = nullptr;

// ---------------------------------------------------------------------------------------------
// Good input
// ---------------------------------------------------------------------------------------------

TEST_F(NuplanImport, OneScenarioPerTaggedMomentWithNearbyTagsMerged) {
  ASSERT_EQ(scenarios().size(), 2u);
  const std::string log = fx().db_path.stem().string();
  const Scenario& a = scenarios()[0];
  const Scenario& b = scenarios()[1];
  EXPECT_EQ(a.id, log + "-" + fx().frames[110].token);
  EXPECT_EQ(b.id, log + "-" + fx().frames[240].token);
  // Two types at frame 110 and one at 114 (0.2 s later) form one scenario.
  EXPECT_EQ(a.tags, (std::vector<std::string>{"on_traffic_light_intersection", "starting_left_turn",
                                              "stationary_at_traffic_light_with_lead"}));
  EXPECT_EQ(b.tags, (std::vector<std::string>{"following_lane_with_lead"}));
  for (const Scenario& sc : scenarios()) {
    EXPECT_EQ(sc.source, "nuplan");
    EXPECT_EQ(sc.dataset, "nuplan");
    EXPECT_EQ(sc.city, "us-ma-boston");
    EXPECT_EQ(sc.frame.crs, "EPSG:32619");
    EXPECT_EQ(sc.map.name(), "us-ma-boston");
    EXPECT_NO_THROW(sc.validate());
  }
}

TEST_F(NuplanImport, TenHertzFifteenSecondWindowFromThreeSecondsBeforeTheTag) {
  const Scenario& a = scenarios()[0];
  EXPECT_DOUBLE_EQ(a.dt_s, 0.1);
  EXPECT_EQ(a.current_step, 21);  // 2.1 s of history
  ASSERT_EQ(a.num_steps(), 21u + 151u + 80u);
  for (std::size_t i = 1; i < a.num_steps(); ++i)
    EXPECT_EQ(a.timestamps_us[i] - a.timestamps_us[i - 1], 100000);
  const std::size_t cur = static_cast<std::size_t>(a.current_step);
  EXPECT_EQ(a.timestamps_us[cur], fx().frames[110].timestamp_us - 3000000);
  EXPECT_EQ(a.timestamps_us[cur + 150] - a.timestamps_us[cur], 15000000);
  EXPECT_EQ(a.timestamps_us[0], a.timestamps_us[cur] - 2100000);
  EXPECT_EQ(a.timestamps_us.back() - a.timestamps_us[cur + 150], 8000000);

  // The second scenario's future is cut by the end of the log (26 s).
  const Scenario& b = scenarios()[1];
  EXPECT_EQ(b.current_step, 21);
  EXPECT_EQ(b.timestamps_us[21], fx().frames[240].timestamp_us - 3000000);
  EXPECT_EQ(b.num_steps(), 21u + 151u + 20u);
  EXPECT_EQ(b.timestamps_us.back(), fx().frames.back().timestamp_us);
}

TEST_F(NuplanImport, EgoStatesAreTheLoggedRearAxlePoses) {
  for (const Scenario& sc : scenarios()) {
    const Vec2 o = origin(sc);
    EXPECT_EQ(o.x, std::round(o.x));
    EXPECT_EQ(o.y, std::round(o.y));
    const auto& start = fx().frames[frame_of(sc, static_cast<std::size_t>(sc.current_step))];
    EXPECT_EQ(o.x, std::round(start.x));
    EXPECT_EQ(o.y, std::round(start.y));
    EXPECT_EQ(sc.ego.vehicle.name, "pacifica");
    for (std::size_t s = 0; s < sc.num_steps(); ++s) {
      const auto& f = fx().frames[frame_of(sc, s)];
      const auto& e = sc.ego.states[s];
      ASSERT_TRUE(e.valid);
      EXPECT_NEAR(e.x + o.x, f.x, 1e-6);
      EXPECT_NEAR(e.y + o.y, f.y, 1e-6);
      EXPECT_NEAR(geometry::angle_diff(e.heading, f.heading), 0.0, 1e-9);
      EXPECT_DOUBLE_EQ(e.v_lon, f.vx);
      EXPECT_DOUBLE_EQ(e.v_lat, f.vy);
      EXPECT_DOUBLE_EQ(e.a_lon, f.ax);
      EXPECT_DOUBLE_EQ(e.a_lat, f.ay);
      EXPECT_DOUBLE_EQ(e.yaw_rate, f.yaw_rate);
      EXPECT_EQ(e.steering_angle, 0.0);
    }
  }
  // The ego is stopped at the red light, then turns left on green.
  const Scenario& a = first();
  EXPECT_NEAR(a.ego.states[static_cast<std::size_t>(a.current_step) + 10].speed(), 0.0, 0.05);
  EXPECT_NEAR(a.ego.states.back().heading, geometry::kPi / 2, 1e-6);
}

TEST_F(NuplanImport, MapReprojectionRoundTripsToTheCentimetre) {
  const Scenario& a = first();
  for (std::int64_t fid :
       {fx().ego_start_lane_fid, fx().ego_connector_fid, fx().ego_end_lane_fid}) {
    const auto* lane = a.map.lane(fid);
    ASSERT_NE(lane, nullptr) << fid;
    const auto& truth = fx().centerlines.at(fid);
    ASSERT_EQ(lane->centerline.size(), truth.size()) << fid;
    for (std::size_t i = 0; i < truth.size(); ++i) {
      const Vec2 p = lane->centerline.points()[i] + origin(a);
      EXPECT_NEAR(p.x, truth[i].first, 0.01) << fid << " point " << i;
      EXPECT_NEAR(p.y, truth[i].second, 0.01) << fid << " point " << i;
    }
  }
  // The ego drives on the lane centerlines it was built from.
  const auto& path = fx().centerlines.at(fx().ego_connector_fid);
  for (std::size_t s = 0; s < a.num_steps(); ++s) {
    const auto& f = fx().frames[frame_of(a, s)];
    if (f.x > fx().centerlines.at(fx().ego_connector_fid).front().first &&
        f.y < fx().centerlines.at(fx().ego_connector_fid).back().second) {
      EXPECT_LT(dist_to_line(path, f.x, f.y), 0.1);
    }
  }
}

TEST_F(NuplanImport, AgentsAreEveryTrackSeenWithItsCategory) {
  const Scenario& a = first();
  std::set<std::size_t> frames;
  for (std::size_t s = 0; s < a.num_steps(); ++s) frames.insert(frame_of(a, s));
  std::size_t expected = 0;
  std::set<AgentCategory> categories;
  for (const auto& agent : fx().agents) {
    const bool seen =
        std::any_of(agent.boxes.begin(), agent.boxes.end(),
                    [&](const NuplanFixture::Box& b) { return frames.count(b.frame) != 0; });
    const auto it = std::find_if(a.tracks.begin(), a.tracks.end(), [&](const scenario::Track& t) {
      return t.source_id == agent.track_token;
    });
    ASSERT_EQ(it != a.tracks.end(), seen) << agent.category << " " << agent.track_token;
    if (!seen) continue;
    ++expected;
    EXPECT_EQ(to_string(it->category), agent.category);
    categories.insert(it->category);
    // Every box at a scenario step, and nothing else (gaps stay invalid).
    for (std::size_t s = 0; s < a.num_steps(); ++s) {
      const auto box =
          std::find_if(agent.boxes.begin(), agent.boxes.end(),
                       [&](const NuplanFixture::Box& b) { return b.frame == frame_of(a, s); });
      const scenario::AgentState* st = it->at(s);
      ASSERT_EQ(st != nullptr, box != agent.boxes.end()) << agent.category << " step " << s;
      if (st == nullptr) continue;
      const Vec2 p = local(a, box->x, box->y);
      EXPECT_NEAR(st->x, p.x, 1e-6);
      EXPECT_NEAR(st->y, p.y, 1e-6);
      EXPECT_NEAR(geometry::angle_diff(st->heading, box->yaw), 0.0, 1e-9);
      EXPECT_DOUBLE_EQ(st->vx, box->vx);
      EXPECT_DOUBLE_EQ(st->vy, box->vy);
      EXPECT_DOUBLE_EQ(st->length, box->length);
      EXPECT_DOUBLE_EQ(st->width, box->width);
      EXPECT_DOUBLE_EQ(st->height, box->height);
    }
  }
  EXPECT_EQ(a.tracks.size(), expected);
  EXPECT_EQ(categories.size(), 7u);  // vehicle, pedestrian, bicycle, cone, barrier, sign, generic
  std::set<std::int64_t> ids;
  for (const auto& t : a.tracks) ids.insert(t.id);
  EXPECT_EQ(ids.size(), a.tracks.size());

  // The pedestrian is occluded for frames 150-155; its box sizes vary per frame.
  const auto ped = std::find_if(a.tracks.begin(), a.tracks.end(), [](const scenario::Track& t) {
    return t.category == AgentCategory::kPedestrian;
  });
  ASSERT_NE(ped, a.tracks.end());
  std::set<double> widths;
  for (std::size_t s = 0; s < a.num_steps(); ++s) {
    const std::size_t f = frame_of(a, s);
    if (f >= 150 && f <= 155) {
      EXPECT_EQ(ped->at(s), nullptr) << "frame " << f;
    }
    if (const auto* st = ped->at(s)) widths.insert(st->width);
  }
  EXPECT_GT(widths.size(), 10u);
}

TEST_F(NuplanImport, TrafficLightTimelinesPerLaneConnector) {
  const Scenario& a = first();
  EXPECT_EQ(a.traffic_lights.size(), 16u);  // every connector of the junction; not the unknown one
  for (const auto& tl : a.traffic_lights) {
    const auto* c = a.map.lane(tl.lane_connector_id);
    ASSERT_NE(c, nullptr);
    EXPECT_TRUE(c->is_connector);
    const auto& truth = fx().lights.at(std::stoll(c->source_id));
    for (std::size_t s = 0; s < a.num_steps(); ++s) {
      const std::string& st = truth[frame_of(a, s)];
      const TrafficLightState want = st == "green"    ? TrafficLightState::kGreen
                                     : st == "yellow" ? TrafficLightState::kYellow
                                                      : TrafficLightState::kRed;
      EXPECT_EQ(tl.states[s], want) << c->source_id << " step " << s;
    }
  }
  // The ego's left turn: red while it waits (t = 2.5 s), green from 6.5 s.
  const std::size_t cur = static_cast<std::size_t>(a.current_step);
  EXPECT_EQ(a.traffic_light_state(fx().ego_connector_fid, cur), TrafficLightState::kRed);
  EXPECT_EQ(a.traffic_light_state(fx().ego_connector_fid, cur + 45), TrafficLightState::kGreen);
  EXPECT_EQ(a.traffic_light_state(fx().unknown_connector_id, cur), TrafficLightState::kUnknown);
  const bool reported = std::any_of(
      report_->skipped.begin(), report_->skipped.end(),
      [](const auto& it) { return it.what.find("lane_connector_id 99999") != std::string::npos; });
  EXPECT_TRUE(reported);
}

TEST_F(NuplanImport, RouteRoadblocksResolveInTheMapAndLanesFollowTheExpert) {
  for (const Scenario& sc : scenarios()) {
    EXPECT_EQ(sc.route.roadblock_ids, fx().route_roadblock_fids);
    for (auto id : sc.route.roadblock_ids) EXPECT_NE(sc.map.roadblock(id), nullptr) << id;
    EXPECT_FALSE(sc.map.roadblock(sc.route.roadblock_ids[0])->is_connector);
    EXPECT_TRUE(sc.map.roadblock(sc.route.roadblock_ids[1])->is_connector);
  }
  EXPECT_EQ(first().route.lane_ids,
            (std::vector<scenario::ElementId>{fx().ego_start_lane_fid, fx().ego_connector_fid,
                                              fx().ego_end_lane_fid}));
  // The second scenario starts (9 s) before the turn too.
  EXPECT_EQ(scenarios()[1].route.lane_ids.front(), fx().ego_start_lane_fid);
}

TEST_F(NuplanImport, LaneGraphLaneToConnectorToLane) {
  const auto& map = first().map;
  const auto* in = map.lane(1000);
  const auto* left = map.lane(3002);
  const auto* out = map.lane(1014);
  ASSERT_TRUE(in && left && out);
  EXPECT_FALSE(in->is_connector);
  EXPECT_TRUE(left->is_connector);
  // exit_lane_fid is where a connector comes from, entry_lane_fid where it goes.
  auto sorted = [](std::vector<scenario::ElementId> v) {
    std::sort(v.begin(), v.end());
    return v;
  };
  EXPECT_EQ(sorted(in->outgoing), (std::vector<scenario::ElementId>{3000, 3002}));
  EXPECT_TRUE(in->incoming.empty());
  EXPECT_EQ(left->incoming, (std::vector<scenario::ElementId>{1000}));
  EXPECT_EQ(left->outgoing, (std::vector<scenario::ElementId>{1014}));
  EXPECT_EQ(sorted(out->incoming), (std::vector<scenario::ElementId>{3002, 3004}));
  EXPECT_EQ(left->traffic_light_link, "3002");
  EXPECT_EQ(left->stop_line_ids, (std::vector<scenario::ElementId>{1}));
  EXPECT_EQ(left->roadblock_id, 4001);
  ASSERT_TRUE(left->speed_limit_mps.has_value());
  EXPECT_DOUBLE_EQ(*left->speed_limit_mps, 6.7);
  EXPECT_TRUE(left->polygon.contains(left->centerline.point_at(0.5 * left->centerline.length())));
  EXPECT_NEAR(left->width_m, 3.5, 0.05);
  EXPECT_NEAR(in->width_m, 3.5, 1e-3);
  ASSERT_TRUE(in->speed_limit_mps.has_value());
  EXPECT_DOUBLE_EQ(*in->speed_limit_mps, 11.18);
  ASSERT_NE(map.lane(1011), nullptr);
  EXPECT_FALSE(map.lane(1011)->speed_limit_mps.has_value());  // NULL in the map
  // Lanes of a roadblock, left to right, with neighbours.
  EXPECT_EQ(in->right_neighbor, 1001);
  EXPECT_EQ(map.lane(1001)->left_neighbor, 1000);
  EXPECT_EQ(in->left_neighbor, scenario::kNoId);
  const auto* rb = map.roadblock(2000);
  ASSERT_NE(rb, nullptr);
  EXPECT_EQ(rb->lane_ids, (std::vector<scenario::ElementId>{1000, 1001}));
  EXPECT_EQ(sorted(rb->outgoing), (std::vector<scenario::ElementId>{4000, 4001, 4002}));
  const auto* rbc = map.roadblock(4001);
  ASSERT_NE(rbc, nullptr);
  EXPECT_TRUE(rbc->is_connector);
  EXPECT_EQ(rbc->lane_ids, (std::vector<scenario::ElementId>{3002}));
  EXPECT_EQ(rbc->incoming, (std::vector<scenario::ElementId>{2000}));
  EXPECT_EQ(rbc->outgoing, (std::vector<scenario::ElementId>{2007}));
  ASSERT_NE(map.intersection(rbc->intersection_id), nullptr);
  EXPECT_EQ(map.intersection(rbc->intersection_id)->type,
            scenario::IntersectionType::kTrafficLight);
  const auto* stop = map.stop_line(1);
  ASSERT_NE(stop, nullptr);
  EXPECT_EQ(stop->type, scenario::StopLineType::kTrafficLight);
  for (scenario::ElementId id : {1000, 1001, 3000, 3001, 3002, 3003}) {
    EXPECT_TRUE(std::count(stop->lane_ids.begin(), stop->lane_ids.end(), id)) << id;
  }
  EXPECT_EQ(map.dangling_references(), 0u);
  EXPECT_EQ(map.data().crosswalks.size(), 4u);
  EXPECT_FALSE(map.data().road_lines.empty());
}

TEST_F(NuplanImport, BoundariesAreOrientedInTheDrivingDirection) {
  const auto& data = first().map.data();
  std::size_t checked = 0;
  for (const auto* list : {&data.lanes, &data.lane_connectors}) {
    for (const auto& l : *list) {
      ASSERT_GE(l.left_boundary.size(), 2u) << l.id;
      ASSERT_GE(l.right_boundary.size(), 2u) << l.id;
      EXPECT_LT(geometry::distance(l.left_boundary.front(), l.centerline.front()), 3.0) << l.id;
      EXPECT_LT(geometry::distance(l.right_boundary.back(), l.centerline.back()), 3.0) << l.id;
      const Vec2 lm = l.left_boundary.point_at(0.5 * l.left_boundary.length());
      const Vec2 rm = l.right_boundary.point_at(0.5 * l.right_boundary.length());
      EXPECT_GT(l.centerline.project(lm).lateral, 1.0) << l.id;
      EXPECT_LT(l.centerline.project(rm).lateral, -1.0) << l.id;
      ++checked;
    }
  }
  EXPECT_EQ(checked, 32u);
}

TEST_F(NuplanImport, DrivableAreaIsRoadsIntersectionsGenericAreasAndCarparks) {
  const Scenario& a = first();
  std::set<std::string> kinds;
  for (const auto& d : a.map.data().drivable_areas) kinds.insert(d.kind);
  EXPECT_EQ(kinds, (std::set<std::string>{"carpark", "generic_drivable_area", "intersection",
                                          "road_segment"}));
  for (std::size_t s = 0; s < a.num_steps(); ++s) {
    EXPECT_TRUE(a.map.in_drivable_area({a.ego.states[s].x, a.ego.states[s].y})) << s;
  }
  const double cx = fx().centerlines.at(1000).back().first + 17.0;  // intersection centre
  const double cy = fx().centerlines.at(1000).back().second + 1.75;
  EXPECT_TRUE(a.map.in_drivable_area(local(a, cx + 55.0, cy - 35.0)));  // car park
  EXPECT_TRUE(a.map.in_drivable_area(local(a, cx + 46.0, cy - 12.0)));  // driveway
  EXPECT_FALSE(a.map.in_drivable_area(local(a, cx - 50.0, cy + 8.5)));  // sidewalk
  EXPECT_TRUE(a.map.in_intersection(local(a, cx, cy)));
}

TEST_F(NuplanImport, MapIsCroppedAroundTheEgoPath) {
  EXPECT_EQ(first().map.lane(fx().far_lane_fid), nullptr);  // 1.5 km away
  EXPECT_EQ(first().map.data().lanes.size(), 16u);
  ImportOptions opt;
  opt.nuplan_map_radius_m = 30.0;
  const auto small = import(fx(), opt);
  ASSERT_EQ(small.size(), 2u);
  const Scenario& a = small[0];
  for (const auto& d : a.map.data().drivable_areas) EXPECT_NE(d.kind, "carpark");
  EXPECT_LT(a.map.data().drivable_areas.size(), first().map.data().drivable_areas.size());
  for (const auto& l : a.map.data().lanes) {
    double best = 1e18;
    for (const auto& e : a.ego.states) best = std::min(best, l.polygon.distance({e.x, e.y}));
    EXPECT_LE(best, 30.0) << l.id;
  }
  // The route still resolves: its roadblocks are on the ego path.
  for (auto id : a.route.roadblock_ids) EXPECT_NE(a.map.roadblock(id), nullptr);
}

TEST_F(NuplanImport, MissionGoalIsTheScenesGoalPose) {
  for (const Scenario& sc : scenarios()) {
    ASSERT_TRUE(sc.mission_goal.has_value());
    const auto& g = fx().frames[fx().goal_frame];
    const Vec2 p = local(sc, g.x, g.y);
    EXPECT_NEAR(sc.mission_goal->x, p.x, 1e-6);
    EXPECT_NEAR(sc.mission_goal->y, p.y, 1e-6);
    EXPECT_NEAR(geometry::angle_diff(sc.mission_goal->heading, g.heading), 0.0, 1e-9);
  }
}

TEST_F(NuplanImport, IdsAreFidsUnlessTablesCollide) {
  const auto& map = first().map;
  // lanes 1000.., roadblocks 2000.., connectors 3000.., roadblock connectors 4000.., stop
  // polygons 1..4 keep their fids; the intersection's fid 1 collides with a stop polygon's.
  EXPECT_NE(map.lane(1000), nullptr);
  EXPECT_NE(map.roadblock(2000), nullptr);
  EXPECT_NE(map.stop_line(1), nullptr);
  ASSERT_EQ(map.data().intersections.size(), 1u);
  EXPECT_EQ(map.data().intersections[0].source_id, "1");
  EXPECT_NE(map.data().intersections[0].id, 1);
  for (const auto& c : map.data().crosswalks) EXPECT_NE(std::to_string(c.id), c.source_id);

  // Roadblock fids equal to lane fids: the roadblock table is remapped; lanes keep theirs.
  NuplanFixtureOptions o;
  o.colliding_fids = true;
  const auto cfx = write_nuplan_fixture(scratch_.path() / "colliding", o);
  const auto scs = import(cfx);
  ASSERT_EQ(scs.size(), 2u);
  const Scenario& a = scs[0];
  EXPECT_NE(a.map.lane(1000), nullptr);
  EXPECT_FALSE(a.map.lane(1000)->is_connector);
  ASSERT_EQ(a.route.roadblock_ids.size(), 3u);
  const auto* rb = a.map.roadblock(a.route.roadblock_ids[0]);
  ASSERT_NE(rb, nullptr);
  EXPECT_EQ(rb->source_id, "1000");
  EXPECT_NE(rb->id, 1000);
  EXPECT_EQ(a.map.lane(1000)->roadblock_id, rb->id);
  EXPECT_EQ(rb->lane_ids, (std::vector<scenario::ElementId>{1000, 1001}));
  const bool noted = std::any_of(a.notes.begin(), a.notes.end(), [](const std::string& n) {
    return n.find("lane_groups_polygons") != std::string::npos;
  });
  EXPECT_TRUE(noted);
}

TEST_F(NuplanImport, ScenariosSurviveTheStoreCodec) {
  for (const Scenario& sc : scenarios()) {
    const Scenario back =
        scenario::decode_scenario(scenario::encode_scenario(sc, scenario::Codec::kProtobufZlib),
                                  scenario::Codec::kProtobufZlib, "test");
    EXPECT_EQ(back.id, sc.id);
    EXPECT_EQ(back.num_steps(), sc.num_steps());
    EXPECT_EQ(back.tracks.size(), sc.tracks.size());
    EXPECT_EQ(back.map.data().lanes.size(), sc.map.data().lanes.size());
    EXPECT_EQ(back.route.roadblock_ids, sc.route.roadblock_ids);
  }
}

// ---- map resolution ----

TEST_F(NuplanImport, MapFromAnExplicitPath) {
  ImportOptions opt;
  opt.nuplan_map = fx().gpkg_path;
  EXPECT_EQ(import(fx(), opt).size(), 2u);
}

// The library reads no environment variables: $NUPLAN_MAPS_ROOT is the CLI's to map onto
// ImportOptions::nuplan_maps_root (cli_test covers that).
TEST_F(NuplanImport, TheLibraryIgnoresNuplanMapsRootInTheEnvironment) {
  ::setenv("NUPLAN_MAPS_ROOT", fx().maps_root.c_str(), 1);
  ImportReport report;
  const DataError e =
      data_error([&] { io::make_importer("nuplan", {})->import_file(fx().db_path, report); });
  ::unsetenv("NUPLAN_MAPS_ROOT");
  EXPECT_EQ(e.field(), "log.map_version");
}

TEST_F(NuplanImport, MapFromTheOnlyVersionDirectoryWithoutTheVersionFile) {
  NuplanFixture c = copy();
  fs::remove(c.maps_root / "nuplan-maps-v1.0.json");
  const auto scs = import(c);
  ASSERT_EQ(scs.size(), 2u);
  const bool noted =
      std::any_of(scs[0].notes.begin(), scs[0].notes.end(),
                  [](const std::string& n) { return n.find("only version") != std::string::npos; });
  EXPECT_TRUE(noted);
}

// ---------------------------------------------------------------------------------------------
// Bad input: a DataError naming the file and the field, never a crash
// ---------------------------------------------------------------------------------------------

TEST_F(NuplanImport, NonexistentLog) {
  NuplanFixture c = *fx_;
  c.db_path = scratch_.path() / "nope.db";
  const DataError e = data_error([&] { import(c); });
  EXPECT_EQ(e.file(), c.db_path.string());
}

TEST_F(NuplanImport, TruncatedLog) {
  NuplanFixture c = copy();
  fs::resize_file(c.db_path, fs::file_size(c.db_path) / 2);
  const DataError e = data_error([&] { import(c); });
  EXPECT_EQ(e.file(), c.db_path.string());
  EXPECT_NE(e.message().find("truncated"), std::string::npos) << e.what();
}

TEST_F(NuplanImport, LogThatIsNotSqlite) {
  NuplanFixture c = copy();
  write_file(c.db_path, "this is not a database\n");
  EXPECT_NE(data_error([&] { import(c); }).message().find("not an SQLite"), std::string::npos);
  write_file(c.db_path, "");
  EXPECT_NE(data_error([&] { import(c); }).message().find("empty"), std::string::npos);
}

TEST_F(NuplanImport, CorruptPageInTheLog) {
  NuplanFixture c = copy();
  // Overwrite the root page of lidar_box's B-tree with garbage, keeping the file size.
  std::int64_t root = 0;
  std::int64_t page_size = 0;
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(c.db_path.c_str(), &db), SQLITE_OK);
    sqlite3_stmt* st = nullptr;
    sqlite3_prepare_v2(db, "SELECT rootpage FROM sqlite_master WHERE name = 'lidar_box'", -1, &st,
                       nullptr);
    if (sqlite3_step(st) == SQLITE_ROW) root = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
    sqlite3_prepare_v2(db, "PRAGMA page_size", -1, &st, nullptr);
    if (sqlite3_step(st) == SQLITE_ROW) page_size = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
    sqlite3_close(db);
  }
  ASSERT_GT(root, 1);
  ASSERT_GT(page_size, 0);
  {
    std::fstream f(c.db_path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>((root - 1) * page_size));
    const std::string junk(static_cast<std::size_t>(page_size), '\x5a');
    f.write(junk.data(), static_cast<std::streamsize>(junk.size()));
  }
  const DataError e = data_error([&] { import(c); });
  EXPECT_EQ(e.file(), c.db_path.string());
  EXPECT_EQ(e.field(), "lidar_box");
  EXPECT_NE(e.message().find("corrupt"), std::string::npos) << e.what();
}

TEST_F(NuplanImport, MissingTable) {
  NuplanFixture c = copy();
  exec_sql(c.db_path, "DROP TABLE lidar_box");
  const DataError e = data_error([&] { import(c); });
  EXPECT_EQ(e.file(), c.db_path.string());
  EXPECT_EQ(e.field(), "lidar_box");
}

TEST_F(NuplanImport, MissingColumn) {
  NuplanFixture c = copy();
  exec_sql(c.db_path, "ALTER TABLE ego_pose DROP COLUMN qw");
  EXPECT_EQ(data_error([&] { import(c); }).field(), "ego_pose.qw");
}

TEST_F(NuplanImport, NullEgoPose) {
  NuplanFixture c = copy();
  exec_sql(c.db_path,
           "UPDATE ego_pose SET x = NULL WHERE token = (SELECT ego_pose_token FROM lidar_pc "
           "ORDER BY timestamp LIMIT 1 OFFSET 100)");
  const DataError e = data_error([&] { import(c); });
  EXPECT_EQ(e.file(), c.db_path.string());
  EXPECT_EQ(e.field(), "ego_pose.x");
  EXPECT_NE(e.message().find("NULL"), std::string::npos);
}

TEST_F(NuplanImport, NonFiniteAndMistypedValues) {
  {
    NuplanFixture c = copy();
    exec_sql(c.db_path,
             "UPDATE lidar_box SET x = 9e999 WHERE lidar_pc_token = (SELECT token FROM lidar_pc "
             "ORDER BY timestamp LIMIT 1 OFFSET 100)");
    const DataError e = data_error([&] { import(c); });
    EXPECT_EQ(e.field(), "lidar_box.x");
    EXPECT_NE(e.message().find("not finite"), std::string::npos);
  }
  {
    NuplanFixture c = copy();
    exec_sql(c.db_path, "UPDATE ego_pose SET vx = 'fast'");
    const DataError e = data_error([&] { import(c); });
    EXPECT_EQ(e.field(), "ego_pose.vx");
    EXPECT_NE(e.message().find("got TEXT"), std::string::npos);
  }
  {
    NuplanFixture c = copy();
    exec_sql(c.db_path, "UPDATE lidar_pc SET token = hex(token)");  // tokens must be BLOBs
    const DataError e = data_error([&] { import(c); });
    EXPECT_EQ(e.field(), "lidar_pc.token");
  }
}

TEST_F(NuplanImport, EgoPoseRowMissing) {
  NuplanFixture c = copy();
  exec_sql(c.db_path,
           "DELETE FROM ego_pose WHERE token = (SELECT ego_pose_token FROM lidar_pc "
           "ORDER BY timestamp LIMIT 1 OFFSET 7)");
  EXPECT_EQ(data_error([&] { import(c); }).field(), "lidar_pc.ego_pose_token");
}

TEST_F(NuplanImport, LogWithoutLidarPc) {
  NuplanFixture c = copy();
  exec_sql(c.db_path, "DELETE FROM lidar_pc");
  const DataError e = data_error([&] { import(c); });
  EXPECT_EQ(e.field(), "lidar_pc");
}

TEST_F(NuplanImport, MissingMap) {
  NuplanFixture c = copy();
  fs::remove_all(c.maps_root / "us-ma-boston");
  const DataError e = data_error([&] { import(c); });
  EXPECT_EQ(e.file(), c.db_path.string());
  EXPECT_EQ(e.field(), "log.map_version");
  EXPECT_NE(e.message().find("us-ma-boston"), std::string::npos);

  ::unsetenv("NUPLAN_MAPS_ROOT");
  ImportReport report;
  const DataError none =
      data_error([&] { io::make_importer("nuplan", {})->import_file(fx().db_path, report); });
  EXPECT_EQ(none.field(), "log.map_version");
  EXPECT_NE(none.message().find("NUPLAN_MAPS_ROOT"), std::string::npos);

  ImportOptions opt;
  opt.nuplan_map = scratch_.path() / "nope.gpkg";
  EXPECT_EQ(data_error([&] { import(fx(), opt); }).file(), opt.nuplan_map->string());
}

TEST_F(NuplanImport, MapThatIsNotAGeoPackage) {
  NuplanFixture c = copy();
  write_file(c.gpkg_path, "not a geopackage\n");
  const DataError e = data_error([&] { import(c); });
  EXPECT_EQ(e.file(), c.gpkg_path.string());
  EXPECT_NE(e.message().find("GeoPackage"), std::string::npos);
  fs::copy_file(c.db_path, c.gpkg_path, fs::copy_options::overwrite_existing);  // SQLite, not GPKG
  EXPECT_EQ(data_error([&] { import(c); }).file(), c.gpkg_path.string());
}

TEST_F(NuplanImport, MapWithAWrongCrs) {
  NuplanFixture c = copy();
  const std::string set = "UPDATE meta SET value = '%' WHERE key = 'projectedCoordSystem'";
  auto with = [&](const std::string& value) {
    std::string sql = set;
    sql.replace(sql.find('%'), 1, value);
    exec_sql(c.gpkg_path, sql);
    return data_error([&] { import(c); });
  };
  {
    const DataError e = with("epsg:4326");  // geographic, not metric
    EXPECT_EQ(e.file(), c.gpkg_path.string());
    EXPECT_EQ(e.field(), "meta.projectedCoordSystem");
  }
  {
    const DataError e = with("epsg:32618");  // the neighbouring UTM zone: 400 km off
    EXPECT_EQ(e.field(), "meta.projectedCoordSystem");
    EXPECT_NE(e.message().find("no lane"), std::string::npos) << e.what();
  }
  EXPECT_EQ(with("no-such-crs").field(), "meta.projectedCoordSystem");
  exec_sql(c.gpkg_path, "DELETE FROM meta WHERE key = 'projectedCoordSystem'");
  EXPECT_EQ(data_error([&] { import(c); }).field(), "meta.projectedCoordSystem");
  exec_sql(c.gpkg_path, "DROP TABLE meta; DELETE FROM gpkg_contents WHERE table_name = 'meta'");
  EXPECT_EQ(data_error([&] { import(c); }).field(), "meta");
}

TEST_F(NuplanImport, MapWithoutALaneLayer) {
  NuplanFixture c = copy();
  {
    GDALAllRegister();
    GDALDatasetUniquePtr ds(
        GDALDataset::Open(c.gpkg_path.c_str(), GDAL_OF_VECTOR | GDAL_OF_UPDATE));
    ASSERT_TRUE(ds);
    for (int i = 0; i < ds->GetLayerCount(); ++i) {
      if (std::string(ds->GetLayer(i)->GetName()) == "lanes_polygons") {
        ASSERT_EQ(ds->DeleteLayer(i), OGRERR_NONE);
      }
    }
  }
  const DataError e = data_error([&] { import(c); });
  EXPECT_EQ(e.file(), c.gpkg_path.string());
  EXPECT_EQ(e.field(), "lanes_polygons");
}

TEST_F(NuplanImport, MalformedVersionFile) {
  NuplanFixture c = copy();
  write_file(c.maps_root / "nuplan-maps-v1.0.json", "{ \"us-ma-boston\": ");
  EXPECT_EQ(data_error([&] { import(c); }).file(),
            (c.maps_root / "nuplan-maps-v1.0.json").string());
  write_file(c.maps_root / "nuplan-maps-v1.0.json", "{ \"us-ma-boston\": {\"version\": 9} }");
  EXPECT_EQ(data_error([&] { import(c); }).field(), "us-ma-boston.version");
}

// The CLI imports in one transaction: a bad log leaves the store as it was.
TEST_F(NuplanImport, CliLeavesTheStoreUnchangedOnError) {
  const fs::path exe = dplan_executable();
  if (!fs::exists(exe)) GTEST_SKIP() << "dplan executable not built: " << exe;
  const fs::path store = scratch_.path() / "np.db";
  const std::string base = exe.string() + " import nuplan --nuplan-maps-root " +
                           fx().maps_root.string() + " --out " + store.string() + " -q ";
  const auto ok = run_command(base + fx().db_path.string());
  ASSERT_EQ(ok.exit_code, 0) << ok.output;
  NuplanFixture c = copy();
  fs::resize_file(c.db_path, fs::file_size(c.db_path) / 2);
  const auto bad = run_command(base + "--replace " + c.db_path.string());
  EXPECT_NE(bad.exit_code, 0) << bad.output;
  EXPECT_NE(bad.output.find("truncated"), std::string::npos) << bad.output;
  const auto s = scenario::ScenarioStore::open(store, scenario::ScenarioStore::Mode::kReadOnly);
  EXPECT_EQ(s.summary().num_scenarios, 2u);
}

}  // namespace
}  // namespace dplan::test

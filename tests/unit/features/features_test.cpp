// The feature builder against the official extraction rules, one rule per test, on small
// hand-built inputs whose answers are known; then real scenes and the closed-loop adapter.
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "dplan/core/error.hpp"
#include "dplan/features/dataset.hpp"
#include "dplan/features/feature_builder.hpp"
#include "dplan/features/route_correction.hpp"
#include "dplan/features/sim_adapter.hpp"
#include "dplan/geometry/polygon.hpp"
#include "dplan/io/importer.hpp"
#include "support/test_support.hpp"
#include "unit/features/test_scenes.hpp"

namespace {

using namespace dplan;
using features::AgentHistory;
using features::FeatureConfig;
using features::FeatureInput;
using features::FeatureSample;
using features::kAgentDim;
using features::kLaneDim;
using features::kStaticDim;
using geometry::Polyline;
using geometry::Pose2;
using geometry::Vec2;
using scenario::AgentCategory;
using scenario::AgentState;
using scenario::ElementId;
using scenario::Lane;

constexpr double kPi = geometry::kPi;

// ---- builders ----------------------------------------------------------------------------------

Lane lane_from(ElementId id, std::vector<Vec2> centre, double half_width, ElementId roadblock,
               bool connector = false, std::optional<double> speed = 10.0) {
  Lane l;
  l.id = id;
  l.source_id = std::to_string(id);
  l.is_connector = connector;
  std::vector<Vec2> left, right;
  for (std::size_t i = 0; i < centre.size(); ++i) {
    const Vec2 d = (i + 1 < centre.size() ? centre[i + 1] - centre[i] : centre[i] - centre[i - 1])
                       .normalized();
    left.push_back(centre[i] + d.left_normal() * half_width);
    right.push_back(centre[i] - d.left_normal() * half_width);
  }
  l.centerline = Polyline(centre);
  l.left_boundary = Polyline(left);
  l.right_boundary = Polyline(right);
  l.polygon = geometry::polygon_from_boundaries(left, right);
  l.width_m = 2 * half_width;
  l.speed_limit_mps = speed;
  l.roadblock_id = roadblock;
  return l;
}

// A map from lanes and connectors; a roadblock (connector) per roadblock id, with `edges`
// (from, to) linking roadblocks.
scenario::Map make_map(std::vector<Lane> lanes,
                       const std::vector<std::pair<ElementId, ElementId>>& edges = {}) {
  scenario::MapData m;
  m.name = "unit-town";
  std::map<ElementId, scenario::Roadblock> blocks;
  for (const Lane& l : lanes) {
    auto& b = blocks[l.roadblock_id];
    b.id = l.roadblock_id;
    b.is_connector = l.is_connector;
    b.lane_ids.push_back(l.id);
    auto pts = b.polygon.outer;
    pts.insert(pts.end(), l.polygon.outer.begin(), l.polygon.outer.end());
    b.polygon = geometry::convex_hull(pts);
  }
  for (const auto& [from, to] : edges) {
    blocks[from].outgoing.push_back(to);
    blocks[to].incoming.push_back(from);
  }
  for (Lane& l : lanes) (l.is_connector ? m.lane_connectors : m.lanes).push_back(std::move(l));
  for (auto& [id, b] : blocks)
    (b.is_connector ? m.roadblock_connectors : m.roadblocks).push_back(b);
  return scenario::Map(std::move(m));
}

AgentState state(double x, double y, double h = 0, double vx = 0, double vy = 0,
                 double length = 4.5, double width = 2.0) {
  return {x, y, h, vx, vy, length, width, 1.5, true};
}

AgentHistory agent(std::int64_t id, AgentCategory c, const AgentState& s, std::size_t t = 21) {
  AgentHistory a;
  a.id = id;
  a.category = c;
  a.past.assign(t, s);
  return a;
}

FeatureInput input_at(const Pose2& ego) {
  FeatureInput in;
  in.ego.rear_axle = ego;
  in.ego.prev_heading = ego.heading;
  in.map_name = "unit-town";
  in.token = "t";
  return in;
}

FeatureConfig no_route_fix() {
  FeatureConfig c;
  c.route_correction = false;
  return c;
}

const float* past_at(const FeatureSample& s, std::size_t row, std::size_t t) {
  return &s.neighbor_agents_past[(row * s.dims.time_len + t) * kAgentDim];
}
const float* lane_at(const FeatureSample& s, std::size_t lane, std::size_t j) {
  return &s.lanes[(lane * s.dims.lane_len + j) * kLaneDim];
}
const float* route_at(const FeatureSample& s, std::size_t lane, std::size_t j) {
  return &s.route_lanes[(lane * s.dims.lane_len + j) * kLaneDim];
}
bool all_zero(const float* p, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i) {
    if (p[i] != 0.0f) return false;
  }
  return true;
}

using test::long_scenario;

// ---- config ------------------------------------------------------------------------------------

TEST(FeatureConfig, DefaultsValidateAndPrint) {
  FeatureConfig c;
  EXPECT_EQ(c.agent_num, 32u);
  EXPECT_EQ(c.time_len, 21u);
  EXPECT_EQ(c.static_num, 5u);
  EXPECT_EQ(c.lane_num, 70u);
  EXPECT_EQ(c.lane_len, 20u);
  EXPECT_EQ(c.route_num, 25u);
  EXPECT_EQ(c.future_len, 80u);
  EXPECT_EQ(c.predicted_neighbor_num, 10u);
  EXPECT_EQ(c.max_ped_bike, 10u);
  EXPECT_DOUBLE_EQ(c.lane_radius_m, 100.0);
  EXPECT_DOUBLE_EQ(c.yaw_rate_clip_radps, 0.95);
  EXPECT_DOUBLE_EQ(c.steering_clip_rad, 2 * kPi / 3);
  EXPECT_NO_THROW(c.validate());
  EXPECT_NE(c.to_string().find("lane_num: 70"), std::string::npos);
  c.lane_len = 1;
  EXPECT_THROW(c.validate(), ConfigError);
  c = FeatureConfig{};
  c.predicted_neighbor_num = 40;
  EXPECT_THROW(c.validate(), ConfigError);
  c = FeatureConfig{};
  c.lane_radius_m = -1;
  EXPECT_THROW(c.validate(), ConfigError);
}

// ---- keys, shapes, dtypes ----------------------------------------------------------------------

TEST(Features, KeysShapesAndDtypes) {
  const scenario::Scenario sc = long_scenario("keys", 120);
  const FeatureConfig cfg;
  const FeatureSample s = features::build_features(features::from_scenario(sc, 30, true, cfg), cfg);
  const io::NpzArchive a = features::to_npz(s);
  const std::map<std::string, std::pair<io::NpyDtype, std::vector<std::int64_t>>> want = {
      {"ego_current_state", {io::NpyDtype::kFloat32, {10}}},
      {"neighbor_agents_past", {io::NpyDtype::kFloat32, {32, 21, 11}}},
      {"static_objects", {io::NpyDtype::kFloat32, {5, 10}}},
      {"lanes", {io::NpyDtype::kFloat32, {70, 20, 12}}},
      {"lanes_speed_limit", {io::NpyDtype::kFloat32, {70, 1}}},
      {"lanes_has_speed_limit", {io::NpyDtype::kBool, {70, 1}}},
      {"route_lanes", {io::NpyDtype::kFloat32, {25, 20, 12}}},
      {"route_lanes_speed_limit", {io::NpyDtype::kFloat32, {25, 1}}},
      {"route_lanes_has_speed_limit", {io::NpyDtype::kBool, {25, 1}}},
      {"ego_agent_future", {io::NpyDtype::kFloat32, {80, 3}}},
      {"neighbor_agents_future", {io::NpyDtype::kFloat32, {32, 80, 3}}},
      {"map_name", {io::NpyDtype::kUnicode, {}}},
      {"token", {io::NpyDtype::kUnicode, {}}},
      {"dplan_ego_pose", {io::NpyDtype::kFloat64, {3}}},
      {"dplan_neighbor_ids", {io::NpyDtype::kInt64, {32}}},
      {"dplan_lane_ids", {io::NpyDtype::kInt64, {70}}},
      {"dplan_route_lane_ids", {io::NpyDtype::kInt64, {25}}},
  };
  EXPECT_EQ(a.size(), want.size());
  for (const auto& [key, dt] : want) {
    ASSERT_TRUE(a.count(key)) << key;
    EXPECT_EQ(a.at(key).dtype, dt.first) << key;
    EXPECT_EQ(a.at(key).shape, dt.second) << key;
  }
  EXPECT_EQ(a.at("map_name").as_string(), "test-town");
  EXPECT_EQ(a.at("token").as_string(), "keys_30");
  // Without futures the two future keys are absent.
  const FeatureSample nf =
      features::build_features(features::from_scenario(sc, 30, false, cfg), cfg);
  EXPECT_FALSE(nf.has_future());
  EXPECT_EQ(features::to_npz(nf).count("ego_agent_future"), 0u);
}

// ---- ego ---------------------------------------------------------------------------------------

TEST(Features, EgoCurrentState) {
  FeatureInput in = input_at({5, 5, 1.0});
  in.ego.vx = 10;
  in.ego.vy = 0.5;
  in.ego.ax = 1;
  in.ego.ay = -0.2;
  in.ego.prev_heading = 1.0 - 0.05;
  in.ego.prev_dt_s = 0.1;
  in.wheelbase_m = 3.089;
  const FeatureConfig cfg;
  FeatureSample s = features::build_features(in, cfg);
  const auto& e = s.ego_current_state;
  EXPECT_EQ(std::vector<float>(e.begin(), e.begin() + 4), (std::vector<float>{0, 0, 1, 0}));
  EXPECT_FLOAT_EQ(e[4], 10);
  EXPECT_FLOAT_EQ(e[5], 0.5);
  EXPECT_FLOAT_EQ(e[6], 1);
  EXPECT_FLOAT_EQ(e[7], -0.2f);
  EXPECT_NEAR(e[9], 0.5, 1e-5);  // yaw rate 0.05 / 0.1
  EXPECT_NEAR(e[8], std::atan(0.5 * 3.089 / 10), 1e-6);
  // Clipped yaw rate (the steering angle uses the unclipped one), and the wrap across pi.
  in.ego.rear_axle.heading = -kPi + 0.1;
  in.ego.prev_heading = kPi - 0.1;
  s = features::build_features(in, cfg);
  EXPECT_FLOAT_EQ(s.ego_current_state[9], 0.95f);
  EXPECT_NEAR(s.ego_current_state[8], std::atan(2.0 * 3.089 / 10), 1e-6);
  // Nearly stopped: steering = yaw rate = 0.
  in.ego.vx = 0.1;
  s = features::build_features(in, cfg);
  EXPECT_EQ(s.ego_current_state[8], 0.0f);
  EXPECT_EQ(s.ego_current_state[9], 0.0f);
  // The official inference constant.
  FeatureConfig inf;
  inf.inference_ego_state = true;
  s = features::build_features(in, inf);
  EXPECT_EQ(s.ego_current_state, (std::vector<float>{0, 0, 1, 0, 0, 0, 0, 0, 0, 0}));
}

// ---- neighbours --------------------------------------------------------------------------------

TEST(Features, AgentFrameTransform) {
  // Ego at (100, 50) facing north; an agent 10 m ahead facing north-west, moving north at 5 m/s.
  FeatureInput in = input_at({100, 50, kPi / 2});
  in.agents.push_back(
      agent(7, AgentCategory::kBicycle, state(100, 60, kPi / 2 + 0.3, 0, 5, 1.8, 0.6)));
  const FeatureSample s = features::build_features(in, FeatureConfig{});
  const float* r = past_at(s, 0, 20);
  EXPECT_NEAR(r[0], 10, 1e-5);
  EXPECT_NEAR(r[1], 0, 1e-5);
  EXPECT_NEAR(r[2], std::cos(0.3), 1e-6);
  EXPECT_NEAR(r[3], std::sin(0.3), 1e-6);
  EXPECT_NEAR(r[4], 5, 1e-6);  // velocity in the ego frame
  EXPECT_NEAR(r[5], 0, 1e-6);
  EXPECT_FLOAT_EQ(r[6], 0.6f);  // width, then length
  EXPECT_FLOAT_EQ(r[7], 1.8f);
  EXPECT_EQ(std::vector<float>(r + 8, r + 11), (std::vector<float>{0, 0, 1}));
  EXPECT_EQ(s.neighbor_ids[0], 7);
  EXPECT_EQ(s.neighbor_ids[1], -1);
  EXPECT_DOUBLE_EQ(s.ego_pose.x, 100);
  // A point to the ego's left is +y.
  in.agents[0] = agent(8, AgentCategory::kPedestrian, state(90, 50, kPi));
  const FeatureSample t = features::build_features(in, FeatureConfig{});
  EXPECT_NEAR(past_at(t, 0, 20)[0], 0, 1e-5);
  EXPECT_NEAR(past_at(t, 0, 20)[1], 10, 1e-5);
  EXPECT_NEAR(past_at(t, 0, 20)[2], 0, 1e-6);  // heading pi/2 relative
  EXPECT_NEAR(past_at(t, 0, 20)[3], 1, 1e-6);
  EXPECT_EQ(std::vector<float>(past_at(t, 0, 20) + 8, past_at(t, 0, 20) + 11),
            (std::vector<float>{0, 1, 0}));
}

TEST(Features, NeighbourOrderingAndMissingRows) {
  FeatureInput in = input_at({0, 0, 0});
  // Five vehicles at distances 50, 10, 30, 20, 40; one not present now; one static (ignored).
  const double d[] = {50, 10, 30, 20, 40};
  for (int i = 0; i < 5; ++i)
    in.agents.push_back(agent(i, AgentCategory::kVehicle, state(d[i], 0)));
  AgentHistory gone = agent(99, AgentCategory::kVehicle, state(1, 0));
  gone.past.back().valid = false;
  in.agents.push_back(gone);
  in.agents.push_back(agent(98, AgentCategory::kTrafficCone, state(2, 0)));
  const FeatureSample s = features::build_features(in, FeatureConfig{});
  EXPECT_EQ(std::vector<std::int64_t>(s.neighbor_ids.begin(), s.neighbor_ids.begin() + 6),
            (std::vector<std::int64_t>{1, 3, 2, 4, 0, -1}));
  for (std::size_t row = 5; row < 32; ++row) {
    EXPECT_TRUE(all_zero(past_at(s, row, 0), 21 * kAgentDim)) << row;
  }
}

TEST(Features, PedestrianCapWithMoreThan32Agents) {
  FeatureInput in = input_at({0, 0, 0});
  // 20 pedestrians/bicycles nearest (1..20 m), 20 vehicles further (21..40 m).
  for (int i = 0; i < 20; ++i) {
    in.agents.push_back(agent(100 + i, i % 2 ? AgentCategory::kBicycle : AgentCategory::kPedestrian,
                              state(0, 1.0 + i)));
    in.agents.push_back(agent(200 + i, AgentCategory::kVehicle, state(21.0 + i, 0)));
  }
  const FeatureSample s = features::build_features(in, FeatureConfig{});
  // 10 capped + 20 vehicles = 30 < 32: two more pedestrians/bicycles fill the rows; re-sorted.
  std::vector<std::int64_t> want;
  for (int i = 0; i < 12; ++i) want.push_back(100 + i);
  for (int i = 0; i < 20; ++i) want.push_back(200 + i);
  EXPECT_EQ(s.neighbor_ids, want);
  // 40 vehicles and 20 pedestrians: 10 pedestrians and the 22 nearest vehicles.
  for (int i = 20; i < 40; ++i)
    in.agents.push_back(agent(200 + i, AgentCategory::kVehicle, state(21.0 + i, 0)));
  const FeatureSample t = features::build_features(in, FeatureConfig{});
  want.clear();
  for (int i = 0; i < 10; ++i) want.push_back(100 + i);
  for (int i = 0; i < 22; ++i) want.push_back(200 + i);
  EXPECT_EQ(t.neighbor_ids, want);
  // At most 32 agents: plain distance order, no cap (15 pedestrians kept).
  FeatureInput few = input_at({0, 0, 0});
  for (int i = 0; i < 15; ++i)
    few.agents.push_back(agent(i, AgentCategory::kPedestrian, state(i + 1.0, 0)));
  for (int i = 0; i < 5; ++i)
    few.agents.push_back(agent(50 + i, AgentCategory::kVehicle, state(20.0 + i, 0)));
  const FeatureSample u = features::build_features(few, FeatureConfig{});
  EXPECT_EQ(u.neighbor_ids[14], 14);
  EXPECT_EQ(u.neighbor_ids[15], 50);
}

TEST(Features, PastPaddedFromNearestLaterFrame) {
  FeatureInput in = input_at({0, 0, 0});
  AgentHistory a;
  a.id = 3;
  a.category = AgentCategory::kVehicle;
  a.past.resize(21);        // all invalid ...
  a.past[5] = state(5, 0);  // ... but frames 5, 10 and 20
  a.past[10] = state(10, 0);
  a.past[20] = state(20, 0);
  in.agents.push_back(a);
  const FeatureSample s = features::build_features(in, FeatureConfig{});
  for (std::size_t t = 0; t < 21; ++t) {
    const float want = t <= 5 ? 5.0f : (t <= 10 ? 10.0f : 20.0f);
    EXPECT_FLOAT_EQ(past_at(s, 0, t)[0], want) << t;
    EXPECT_FLOAT_EQ(past_at(s, 0, t)[2], 1.0f) << t;  // never a zero row
  }
  // Inputs that do not match the config are contract errors.
  in.agents[0].past.resize(5);
  EXPECT_THROW(features::build_features(in, FeatureConfig{}), Error);
}

TEST(Features, FromScenarioPadsTheMissingHistory) {
  // At step 5 only 6 frames exist; the lead appears at step 2.
  const scenario::Scenario sc = long_scenario("pad", 120);
  const FeatureConfig cfg;
  const FeatureInput in = features::from_scenario(sc, 5, false, cfg);
  const FeatureSample s = features::build_features(in, cfg);
  ASSERT_EQ(s.neighbor_ids[0], 7);
  const float x_at2 = static_cast<float>((40.0 + 0.8 * 2) - (10.0 + 5));
  for (std::size_t t = 0; t <= 17; ++t) EXPECT_FLOAT_EQ(past_at(s, 0, t)[0], x_at2) << t;
  EXPECT_FLOAT_EQ(past_at(s, 0, 20)[0], static_cast<float>(40.0 + 4.0 - 15.0));
  // The cone is a static object, not a neighbour.
  EXPECT_EQ(s.neighbor_ids[1], -1);
  EXPECT_FLOAT_EQ(s.static_objects[0], 150.0f - 15.0f);
  EXPECT_FLOAT_EQ(s.static_objects[8], 1.0f);  // traffic cone
}

// ---- static objects ----------------------------------------------------------------------------

TEST(Features, StaticObjectsNearestFiveWithOneHot) {
  FeatureInput in = input_at({10, 0, kPi});
  const std::pair<AgentCategory, double> objs[] = {
      {AgentCategory::kGenericObject, 7}, {AgentCategory::kTrafficCone, 1},
      {AgentCategory::kBarrier, 3},       {AgentCategory::kConstructionSign, 2},
      {AgentCategory::kTrafficCone, 60},  {AgentCategory::kGenericObject, 4},
      {AgentCategory::kBarrier, 50}};
  std::int64_t id = 0;
  for (const auto& [c, dist] : objs) {
    features::StaticObject o;
    o.id = id++;
    o.category = c;
    o.state = state(10 - dist, 0, kPi / 2, 0, 0, 0.8, 0.4);  // ahead of the ego (it faces -x)
    in.static_objects.push_back(o);
  }
  const FeatureSample s = features::build_features(in, FeatureConfig{});
  const float want_x[] = {1, 2, 3, 4, 7};
  const std::vector<std::vector<float>> want_hot = {
      {0, 0, 1, 0}, {1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 0, 1}, {0, 0, 0, 1}};
  for (std::size_t i = 0; i < 5; ++i) {
    const float* r = &s.static_objects[i * kStaticDim];
    EXPECT_NEAR(r[0], want_x[i], 1e-5) << i;
    EXPECT_NEAR(r[1], 0, 1e-5);
    EXPECT_NEAR(r[2], 0, 1e-6);  // heading -pi/2 relative
    EXPECT_NEAR(r[3], -1, 1e-6);
    EXPECT_FLOAT_EQ(r[4], 0.4f);  // width, then length
    EXPECT_FLOAT_EQ(r[5], 0.8f);
    EXPECT_EQ(std::vector<float>(r + 6, r + 10), want_hot[i]) << i;
  }
}

// ---- lanes -------------------------------------------------------------------------------------

TEST(Features, LaneSelectionByMinimumPointDistance) {
  // Lane 1 passes under the ego but its vertices are 60 m away; lane 2's nearest vertex is at
  // 20 m, lane 3's at 30 m; lane 4 lies beyond the 100 m radius.
  std::vector<Lane> lanes = {
      lane_from(1, {{-60, 0}, {60, 0}}, 1.75, 10),
      lane_from(2, {{20, 10}, {40, 10}}, 1.75, 11),
      lane_from(3, {{0, 30}, {-40, 30}}, 1.75, 12),
      lane_from(4, {{150, 0}, {200, 0}}, 1.75, 13),
  };
  FeatureInput in = input_at({0, 0, 0});
  in.map = make_map(lanes);
  FeatureConfig cfg = no_route_fix();
  FeatureSample s = features::build_features(in, cfg);
  EXPECT_EQ(std::vector<std::int64_t>(s.lane_ids.begin(), s.lane_ids.begin() + 4),
            (std::vector<std::int64_t>{2, 3, 1, -1}));
  EXPECT_TRUE(all_zero(lane_at(s, 3, 0), 20 * kLaneDim));
  cfg.lane_num = 2;
  s = features::build_features(in, cfg);
  EXPECT_EQ(s.lane_ids, (std::vector<std::int64_t>{2, 3}));
}

TEST(Features, LaneResamplingVectorsAndOffsets) {
  // A bent centre line with uneven vertices: 20 points at equal arc length, endpoints included.
  Lane l = lane_from(1, {{0, 0}, {1, 0}, {30, 0}, {30, 8}}, 2.0, 10);
  FeatureInput in = input_at({0, 0, 0});
  in.map = make_map({l});
  const FeatureSample s = features::build_features(in, no_route_fix());
  const Polyline centre({{0, 0}, {1, 0}, {30, 0}, {30, 8}});
  const double step = centre.length() / 19.0;
  for (std::size_t j = 0; j < 20; ++j) {
    const Vec2 p = centre.point_at(step * static_cast<double>(j));
    EXPECT_NEAR(lane_at(s, 0, j)[0], p.x, 1e-5) << j;
    EXPECT_NEAR(lane_at(s, 0, j)[1], p.y, 1e-5) << j;
  }
  EXPECT_FLOAT_EQ(lane_at(s, 0, 0)[0], 0.0f);
  EXPECT_FLOAT_EQ(lane_at(s, 0, 19)[0], 30.0f);
  EXPECT_FLOAT_EQ(lane_at(s, 0, 19)[1], 8.0f);
  for (std::size_t j = 0; j + 1 < 20; ++j) {  // (dx, dy) to the next point
    EXPECT_FLOAT_EQ(lane_at(s, 0, j)[2], lane_at(s, 0, j + 1)[0] - lane_at(s, 0, j)[0]);
    EXPECT_FLOAT_EQ(lane_at(s, 0, j)[3], lane_at(s, 0, j + 1)[1] - lane_at(s, 0, j)[1]);
  }
  EXPECT_EQ(lane_at(s, 0, 19)[2], 0.0f);
  EXPECT_EQ(lane_at(s, 0, 19)[3], 0.0f);
  // The first offsets: the boundaries start 2 m left and right of the start.
  EXPECT_NEAR(lane_at(s, 0, 0)[4], 0, 1e-5);
  EXPECT_NEAR(lane_at(s, 0, 0)[5], 2, 1e-5);
  EXPECT_NEAR(lane_at(s, 0, 0)[6], 0, 1e-5);
  EXPECT_NEAR(lane_at(s, 0, 0)[7], -2, 1e-5);
  // The boundaries are resampled on their own arc length (they are longer or shorter than the
  // centre line at the bend), so the offsets at the end are again 2 m across.
  EXPECT_NEAR(lane_at(s, 0, 19)[4], -2, 1e-5);
  EXPECT_NEAR(lane_at(s, 0, 19)[5], 0, 1e-5);
  EXPECT_NEAR(lane_at(s, 0, 19)[6], 2, 1e-5);
}

TEST(Features, BoundaryReversal) {
  Lane l = lane_from(1, {{0, 0}, {10, 0}}, 2.0, 10);
  l.left_boundary = l.left_boundary.reversed();  // stored against the driving direction
  FeatureInput in = input_at({0, 0, 0});
  in.map = make_map({l});
  const FeatureSample s = features::build_features(in, no_route_fix());
  for (std::size_t j = 0; j < 20; ++j) {
    EXPECT_NEAR(lane_at(s, 0, j)[4], 0, 1e-5) << j;
    EXPECT_NEAR(lane_at(s, 0, j)[5], 2, 1e-5) << j;
    EXPECT_NEAR(lane_at(s, 0, j)[6], 0, 1e-5) << j;
    EXPECT_NEAR(lane_at(s, 0, j)[7], -2, 1e-5) << j;
    EXPECT_NEAR(lane_at(s, 0, j)[2], j < 19 ? 10.0 / 19.0 : 0.0, 1e-5);
  }
}

TEST(Features, TrafficLightsAndSpeedLimits) {
  std::vector<Lane> lanes = {
      lane_from(1, {{0, 0}, {10, 0}}, 1.75, 10, false, 13.4),
      lane_from(2, {{10, 0}, {20, 0}}, 1.75, 20, true, std::nullopt),
      lane_from(3, {{10, 3.5}, {20, 3.5}}, 1.75, 20, true),
      lane_from(4, {{10, 7}, {20, 7}}, 1.75, 20, true),
      lane_from(5, {{10, 10.5}, {20, 10.5}}, 1.75, 20, true),
  };
  FeatureInput in = input_at({0, 0, 0});
  in.map = make_map(lanes);
  in.traffic_lights = {{2, scenario::TrafficLightState::kGreen},
                       {3, scenario::TrafficLightState::kRed},
                       {4, scenario::TrafficLightState::kYellow},
                       {5, scenario::TrafficLightState::kGreen},
                       {5, scenario::TrafficLightState::kRed}};
  const FeatureSample s = features::build_features(in, no_route_fix());
  std::map<std::int64_t, std::size_t> row;
  for (std::size_t i = 0; i < 5; ++i) row[s.lane_ids[i]] = i;
  ASSERT_EQ(row.size(), 5u);
  auto tl = [&](ElementId id, std::size_t j) {
    const float* r = lane_at(s, row.at(id), j);
    return std::vector<float>(r + 8, r + 12);
  };
  for (const std::size_t j : {0u, 19u}) {
    EXPECT_EQ(tl(1, j), (std::vector<float>{0, 0, 0, 1}));  // no signal: unknown
    EXPECT_EQ(tl(2, j), (std::vector<float>{1, 0, 0, 0}));  // green
    EXPECT_EQ(tl(3, j), (std::vector<float>{0, 0, 1, 0}));  // red
    EXPECT_EQ(tl(4, j), (std::vector<float>{0, 0, 0, 1}));  // yellow stays unknown
    EXPECT_EQ(tl(5, j), (std::vector<float>{0, 0, 1, 0}));  // red is applied after green
  }
  EXPECT_FLOAT_EQ(s.lanes_speed_limit[row.at(1)], 13.4f);
  EXPECT_EQ(s.lanes_has_speed_limit[row.at(1)], 1);
  EXPECT_EQ(s.lanes_speed_limit[row.at(2)], 0.0f);
  EXPECT_EQ(s.lanes_has_speed_limit[row.at(2)], 0);
}

// ---- route lanes -------------------------------------------------------------------------------

TEST(Features, RouteLanesPrunedToTheContiguousRun) {
  // Roadblocks along x: 10 (far, outside the radius), 11 (here), 12 (not among the lanes: no
  // lanes), 13 (here); 14 is off the route.
  std::vector<Lane> lanes = {
      lane_from(1, {{-400, 0}, {-300, 0}}, 1.75, 10),
      lane_from(2, {{0, 0}, {20, 0}}, 1.75, 11),
      lane_from(3, {{0, 3.5}, {20, 3.5}}, 1.75, 11, false, std::nullopt),
      lane_from(4, {{40, 0}, {60, 0}}, 1.75, 13),
      lane_from(5, {{0, -20}, {20, -20}}, 1.75, 14),
  };
  FeatureInput in = input_at({5, 0, 0});
  in.map = make_map(lanes);
  in.route_roadblock_ids = {10, 11, 12, 13};
  const FeatureSample s = features::build_features(in, no_route_fix());
  std::set<std::int64_t> route(s.route_lane_ids.begin(), s.route_lane_ids.end());
  EXPECT_EQ(route, (std::set<std::int64_t>{-1, 2, 3}));
  // Copied rows, in the lanes' distance order, with their speed limits.
  EXPECT_EQ(s.route_lane_ids[0], s.lane_ids[0]);
  EXPECT_TRUE(std::equal(route_at(s, 0, 0), route_at(s, 0, 0) + 20 * kLaneDim, lane_at(s, 0, 0)));
  const std::size_t r3 = s.route_lane_ids[0] == 3 ? 0 : 1;
  EXPECT_EQ(s.route_lanes_has_speed_limit[r3], 0);
  EXPECT_FLOAT_EQ(s.route_lanes_speed_limit[1 - r3], 10.0f);
  EXPECT_TRUE(all_zero(route_at(s, 2, 0), 23 * 20 * kLaneDim));
  // Route lanes are capped at route_num.
  FeatureConfig one = no_route_fix();
  one.route_num = 1;
  EXPECT_EQ(features::build_features(in, one).route_lane_ids, (std::vector<std::int64_t>{2}));
}

TEST(RouteCorrection, BreadthFirstSearch) {
  // 1 -> 2 -> 3 -> 4, and 1 -> 5 -> 4 (two ways to 4 at the same depth).
  std::vector<Lane> lanes;
  for (ElementId b = 1; b <= 5; ++b) {
    lanes.push_back(lane_from(100 + b, {{b * 100.0, 0}, {b * 100.0 + 50, 0}}, 1.75, b));
  }
  const auto map = make_map(lanes, {{1, 2}, {2, 3}, {3, 4}, {1, 5}, {5, 4}});
  auto r = features::search_roadblocks(map, 1, {4}, 30, true);
  ASSERT_TRUE(r.found);
  EXPECT_EQ(r.path, (std::vector<ElementId>{1, 5, 4}));
  r = features::search_roadblocks(map, 4, {1}, 30, false);  // backward: target first
  ASSERT_TRUE(r.found);
  EXPECT_EQ(r.path, (std::vector<ElementId>{1, 5, 4}));
  EXPECT_FALSE(features::search_roadblocks(map, 1, {4}, 2, true).found);  // depth limit
  EXPECT_TRUE(features::search_roadblocks(map, 1, {4}, 3, true).found);
  EXPECT_FALSE(features::search_roadblocks(map, 4, {1}, 30, true).found);
}

TEST(RouteCorrection, OffRouteStartAndGaps) {
  // A chain of roadblocks 1 -> 2 -> 3 -> 4 -> 5 along x, 100 m each.
  std::vector<Lane> lanes;
  for (ElementId b = 1; b <= 5; ++b) {
    lanes.push_back(lane_from(100 + b, {{(b - 1) * 100.0, 0}, {b * 100.0, 0}}, 1.75, b));
  }
  const auto map = make_map(lanes, {{1, 2}, {2, 3}, {3, 4}, {4, 5}});
  // The ego on roadblock 1 while the route starts at 3 and skips 4; unknown ids are dropped,
  // repeats kept once.
  const auto fixed = features::correct_route_roadblocks(map, {50, 0, 0}, {3, 999, 3, 5});
  EXPECT_EQ(fixed, (std::vector<ElementId>{1, 2, 3, 4, 5}));
  // A heading against the lanes does not count the ego as on them, but the nearest roadblock
  // is still the start.
  EXPECT_EQ(features::correct_route_roadblocks(map, {250, 0, kPi}, {3, 4, 5}),
            (std::vector<ElementId>{3, 4, 5}));
  EXPECT_TRUE(features::correct_route_roadblocks(map, {50, 0, 0}, {}).empty());
}

TEST(RouteCorrection, LoopsAreCut) {
  // Two roadblock connectors that overlap: the route is cut at the second one.
  std::vector<Lane> lanes = {
      lane_from(101, {{0, 0}, {50, 0}}, 1.75, 1),
      lane_from(102, {{50, 0}, {70, 0}}, 1.75, 2, true),
      lane_from(103, {{70, 0}, {120, 0}}, 1.75, 3),
      lane_from(104, {{60, -10}, {60, 10}}, 1.75, 4, true),
      lane_from(105, {{60, 10}, {60, 60}}, 1.75, 5),
  };
  const auto map = make_map(lanes, {{1, 2}, {2, 3}, {3, 4}, {4, 5}});
  EXPECT_EQ(features::correct_route_roadblocks(map, {10, 0, 0}, {1, 2, 3, 4, 5}),
            (std::vector<ElementId>{1, 2, 3}));
}

// ---- futures -----------------------------------------------------------------------------------

TEST(Features, FuturesInTheEgoFrame) {
  FeatureConfig cfg;
  cfg.future_len = 5;
  FeatureInput in = input_at({10, 20, kPi / 2});
  for (int t = 1; t <= 5; ++t) in.ego_future.push_back({10.0, 20.0 + t, kPi / 2 + 0.1 * t});
  AgentHistory a = agent(4, AgentCategory::kVehicle, state(10, 30, kPi / 2));
  for (int t = 1; t <= 5; ++t) a.future.push_back(state(10, 30 + t, kPi));
  a.future[3].valid = false;  // disappears at frame 3 ...
  a.future[4].valid = false;
  in.agents.push_back(a);
  const FeatureSample s = features::build_features(in, cfg);
  ASSERT_TRUE(s.has_future());
  for (int t = 0; t < 5; ++t) {
    EXPECT_NEAR(s.ego_agent_future[t * 3 + 0], t + 1, 1e-5);
    EXPECT_NEAR(s.ego_agent_future[t * 3 + 1], 0, 1e-5);
    EXPECT_NEAR(s.ego_agent_future[t * 3 + 2], 0.1 * (t + 1), 1e-6);
  }
  for (int t = 0; t < 3; ++t) {
    EXPECT_NEAR(s.neighbor_agents_future[t * 3 + 0], 10 + t + 1, 1e-5);
    EXPECT_NEAR(s.neighbor_agents_future[t * 3 + 2], kPi / 2, 1e-6);
  }
  EXPECT_TRUE(all_zero(&s.neighbor_agents_future[9], 6));  // ... zeros from there on
  EXPECT_TRUE(all_zero(&s.neighbor_agents_future[15], (32 - 1) * 5 * 3));
  in.ego_future.pop_back();
  EXPECT_THROW(features::build_features(in, cfg), Error);
}

// ---- npz ---------------------------------------------------------------------------------------

TEST(Features, NpzRoundTrip) {
  const scenario::Scenario sc = long_scenario("npz", 120);
  const FeatureConfig cfg;
  const FeatureSample s = features::build_features(features::from_scenario(sc, 25, true, cfg), cfg);
  test::TempDir dir;
  io::write_npz(features::to_npz(s), dir / "s.npz");
  const FeatureSample b = features::from_npz(io::read_npz(dir / "s.npz"), "s.npz");
  EXPECT_EQ(b.dims, s.dims);
  EXPECT_EQ(b.ego_current_state, s.ego_current_state);
  EXPECT_EQ(b.neighbor_agents_past, s.neighbor_agents_past);
  EXPECT_EQ(b.static_objects, s.static_objects);
  EXPECT_EQ(b.lanes, s.lanes);
  EXPECT_EQ(b.lanes_speed_limit, s.lanes_speed_limit);
  EXPECT_EQ(b.lanes_has_speed_limit, s.lanes_has_speed_limit);
  EXPECT_EQ(b.route_lanes, s.route_lanes);
  EXPECT_EQ(b.route_lanes_has_speed_limit, s.route_lanes_has_speed_limit);
  EXPECT_EQ(b.ego_agent_future, s.ego_agent_future);
  EXPECT_EQ(b.neighbor_agents_future, s.neighbor_agents_future);
  EXPECT_EQ(b.map_name, s.map_name);
  EXPECT_EQ(b.token, s.token);
  EXPECT_EQ(b.neighbor_ids, s.neighbor_ids);
  EXPECT_EQ(b.lane_ids, s.lane_ids);
  EXPECT_DOUBLE_EQ(b.ego_pose.x, s.ego_pose.x);
  // Bad samples name the key.
  io::NpzArchive bad = features::to_npz(s);
  bad.erase("lanes");
  try {
    features::from_npz(bad, "bad.npz");
    ADD_FAILURE();
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "lanes");
  }
  bad = features::to_npz(s);
  bad["lanes_speed_limit"] = io::NpyArray::from_float32({69, 1}, std::vector<float>(69));
  EXPECT_THROW(features::from_npz(bad, "bad.npz"), DataError);
  bad = features::to_npz(s);
  bad.erase("neighbor_agents_future");
  EXPECT_THROW(features::from_npz(bad, "bad.npz"), DataError);
  // An official-style sample (no dplan keys, float64 speed limits) loads.
  io::NpzArchive official = features::to_npz(s);
  for (const char* k :
       {"dplan_ego_pose", "dplan_neighbor_ids", "dplan_lane_ids", "dplan_route_lane_ids"}) {
    official.erase(k);
  }
  official["lanes_speed_limit"] = io::NpyArray::from_float64({70, 1}, std::vector<double>(70, 2.5));
  const FeatureSample o = features::from_npz(official, "official.npz");
  EXPECT_TRUE(std::isnan(o.ego_pose.x));
  EXPECT_EQ(o.neighbor_ids, std::vector<std::int64_t>(32, -1));
  EXPECT_FLOAT_EQ(o.lanes_speed_limit[0], 2.5f);
}

// ---- the closed-loop adapter -------------------------------------------------------------------

// The planner adapter on the log's own detections builds what the log adapter builds.
void expect_adapters_agree(const scenario::Scenario& sc, std::size_t step) {
  {
    std::deque<sim::EgoDynamicState> egos;
    std::deque<sim::Detections> frames;
    for (std::size_t k = step >= 21 ? step - 21 : 0; k <= step; ++k) {
      // Built by hand: the adapter is header-only and this test does not link dplan_sim.
      sim::EgoDynamicState e;
      e.time_us = sc.timestamps_us[k];
      e.rear_axle = sc.ego.states[k].rear_axle();
      e.v_lon = sc.ego.states[k].v_lon;
      e.v_lat = sc.ego.states[k].v_lat;
      e.a_lon = sc.ego.states[k].a_lon;
      e.a_lat = sc.ego.states[k].a_lat;
      egos.push_back(e);
      sim::Detections d;
      d.time_us = sc.timestamps_us[k];
      for (const auto& t : sc.tracks) {
        if (const AgentState* s = t.at(k)) {
          d.objects.push_back({t.id,
                               t.category,
                               {{s->x, s->y, s->heading}, s->length, s->width},
                               {s->vx, s->vy},
                               s->height});
        }
      }
      frames.push_back(d);
    }
    sim::PlannerInput pin;
    pin.iteration = step;
    pin.ego_history = &egos;
    pin.observation_history = &frames;
    pin.traffic_lights = {{3, sc.traffic_lights[0].states[step]}};
    sim::PlannerInitialization init;
    init.map = &sc.map;
    init.route = sc.route;
    init.vehicle = sc.ego.vehicle;
    const FeatureConfig cfg;
    const FeatureSample a =
        features::build_features(features::from_planner_input(pin, init, cfg), cfg);
    const FeatureSample b =
        features::build_features(features::from_scenario(sc, step, false, cfg), cfg);
    EXPECT_EQ(a.ego_current_state, b.ego_current_state) << step;
    EXPECT_EQ(a.neighbor_agents_past, b.neighbor_agents_past) << step;
    EXPECT_EQ(a.static_objects, b.static_objects) << step;
    EXPECT_EQ(a.lanes, b.lanes) << step;
    EXPECT_EQ(a.route_lanes, b.route_lanes) << step;
    EXPECT_EQ(a.neighbor_ids, b.neighbor_ids) << step;
  }
}

TEST(Features, PlannerAdapterMatchesTheLogAdapter) {
  const scenario::Scenario sc = long_scenario("sim", 120);
  for (const std::size_t step : {std::size_t{20}, std::size_t{40}}) expect_adapters_agree(sc, step);
}

// With far more agents than rows, the planner adapter gives histories only to the nearest of
// each kind (the ones the builder can select): the features must not change. 300 vehicles and
// 90 pedestrians, some at equal distances, a few of them only in the past frames.
TEST(Features, PlannerAdapterKeepsTheSelectionInACrowd) {
  scenario::Scenario sc = long_scenario("crowd", 60);
  for (int i = 0; i < 390; ++i) {
    scenario::Track t;
    t.id = 1000 + i;
    t.source_id = "crowd" + std::to_string(i);
    t.category = i < 300 ? AgentCategory::kVehicle : AgentCategory::kPedestrian;
    t.states.resize(sc.timestamps_us.size());
    const double r = 6.0 + 2.0 * (i % 97), a = 0.37 * i;
    for (std::size_t k = 0; k < t.states.size(); ++k) {
      const double x = 30.0 + r * std::cos(a) + 0.5 * static_cast<double>(k);
      t.states[k] = {x, r * std::sin(a), a, 5.0, 0.0, 4.5, 1.9, 1.5, i % 50 != 7 || k < 20};
    }
    sc.tracks.push_back(std::move(t));
  }
  for (const std::size_t step : {std::size_t{21}, std::size_t{40}}) expect_adapters_agree(sc, step);
}

// ---- real scenes -------------------------------------------------------------------------------

void expect_finite(const std::vector<float>& v, const std::string& what) {
  for (std::size_t i = 0; i < v.size(); ++i) {
    ASSERT_TRUE(std::isfinite(v[i])) << what << "[" << i << "]";
  }
}

void expect_sane(const FeatureSample& s, const std::string& id) {
  expect_finite(s.ego_current_state, id + " ego");
  expect_finite(s.neighbor_agents_past, id + " neighbours");
  expect_finite(s.static_objects, id + " static");
  expect_finite(s.lanes, id + " lanes");
  expect_finite(s.route_lanes, id + " route");
  expect_finite(s.ego_agent_future, id + " ego future");
  expect_finite(s.neighbor_agents_future, id + " neighbour futures");
  EXPECT_EQ(s.ego_current_state[2], 1.0f);
  // Real rows have unit (cos, sin) and a type; the lanes lie within the radius.
  for (std::size_t r = 0; r < s.dims.agent_num; ++r) {
    if (s.neighbor_ids[r] < 0) continue;
    const float* p = past_at(s, r, 20);
    EXPECT_NEAR(p[2] * p[2] + p[3] * p[3], 1.0f, 1e-4) << id;
    EXPECT_FLOAT_EQ(p[8] + p[9] + p[10], 1.0f) << id;
  }
  for (std::size_t l = 0; l < s.dims.lane_num; ++l) {
    if (s.lane_ids[l] < 0) continue;
    float best = 1e9f;
    for (std::size_t j = 0; j < s.dims.lane_len; ++j) {
      best = std::min(best, std::hypot(lane_at(s, l, j)[0], lane_at(s, l, j)[1]));
    }
    EXPECT_LT(best, 150.0f) << id << " lane " << s.lane_ids[l];
  }
}

TEST(FeaturesRealScenes, WomdScenesGiveFiniteFeatures) {
  DPLAN_REQUIRE_SHARED_DATA("womd");
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(shared_dir_)) {
    if (e.path().extension() == ".json") files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  files.resize(std::min<std::size_t>(files.size(), 8));
  auto importer = io::make_importer("womd", {});
  const FeatureConfig cfg;
  std::size_t with_route = 0, scenes = 0;
  for (const auto& f : files) {
    io::ImportReport report;
    for (const scenario::Scenario& sc : importer->import_file(f, report)) {
      const auto step = static_cast<std::size_t>(sc.current_step);
      const bool future = step + cfg.future_len < sc.num_steps();
      const FeatureSample s =
          features::build_features(features::from_scenario(sc, step, future, cfg), cfg);
      expect_sane(s, sc.id);
      EXPECT_GE(s.lane_ids[0], 0) << sc.id;
      with_route += s.route_lane_ids[0] >= 0 ? 1 : 0;
      ++scenes;
    }
  }
  ASSERT_GT(scenes, 0u);
  EXPECT_GE(with_route * 2, scenes);  // most scenes find their route among the lanes
}

TEST(FeaturesRealScenes, ScenarioNetScenesGiveFiniteFeatures) {
  DPLAN_REQUIRE_SHARED_DATA("scenarionet");
  auto importer = io::make_importer("scenarionet", {});
  const FeatureConfig cfg;
  std::size_t samples = 0;
  for (const auto& e : std::filesystem::directory_iterator(shared_dir_)) {
    if (e.path().extension() != ".json") continue;
    io::ImportReport report;
    for (const scenario::Scenario& sc : importer->import_file(e.path(), report)) {
      for (const std::size_t step : features::planning_steps(sc, cfg, 40, 2.0)) {
        expect_sane(features::build_features(features::from_scenario(sc, step, true, cfg), cfg),
                    sc.id);
        ++samples;
      }
    }
  }
  EXPECT_GT(samples, 0u);
}

// ---- planning steps ----------------------------------------------------------------------------

TEST(Dataset, PlanningSteps) {
  const scenario::Scenario sc = long_scenario("steps", 121);
  const FeatureConfig cfg;
  // 2 s history (step 20) and 8 s future (80 steps) in 121 steps: steps 20..40.
  EXPECT_EQ(features::planning_steps(sc, cfg, 10, 2.0), (std::vector<std::size_t>{20, 30, 40}));
  EXPECT_EQ(features::planning_steps(sc, cfg, 10, 1.0), (std::vector<std::size_t>{10, 20, 30, 40}));
  EXPECT_TRUE(features::planning_steps(long_scenario("short", 100), cfg, 10, 2.0).empty());
  scenario::Scenario odd = sc;
  odd.dt_s = 0.3;
  EXPECT_THROW(features::planning_steps(odd, cfg, 10, 2.0), DataError);
  EXPECT_EQ(features::sample_file_name("a/b c", 20), "a_b_c_20.npz");
}

}  // namespace

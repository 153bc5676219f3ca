#include "io/lane_inference.hpp"

#include <gtest/gtest.h>

#include <algorithm>

#include "dplan/scenario/map.hpp"

namespace dplan::io {
namespace {

using geometry::Vec2;

std::vector<Vec2> line(Vec2 a, Vec2 b, int n = 10) {
  std::vector<Vec2> pts;
  for (int k = 0; k <= n; ++k) pts.push_back(a + (b - a) * (static_cast<double>(k) / n));
  return pts;
}

RawLane lane(const std::string& id, std::vector<Vec2> pts) {
  RawLane l;
  l.source_id = id;
  l.centerline = std::move(pts);
  return l;
}

// An approach lane (west of x = 0), a junction where it splits into a straight connector and a
// right turn, and two exit lanes.
RawMap junction() {
  RawMap m;
  m.lanes.push_back(lane("1", line({-50, 0}, {0, 0})));
  m.lanes.push_back(lane("2", line({0, 0}, {20, 0})));                  // straight
  m.lanes.push_back(lane("3", {{0, 0}, {5, -1}, {9, -5}, {10, -10}}));  // right turn
  m.lanes.push_back(lane("4", line({20, 0}, {70, 0})));
  m.lanes.push_back(lane("5", line({10, -10}, {10, -60})));
  m.road_lines.push_back({"e1", scenario::RoadLineType::kRoadEdge, line({-50, -1.6}, {0, -1.6})});
  m.road_lines.push_back({"e2", scenario::RoadLineType::kRoadEdge, line({-50, 2.0}, {0, 2.0})});
  m.signalised_lanes = {"2"};
  return m;
}

const scenario::Lane* by_source(const scenario::MapData& d, const std::string& s) {
  for (const auto* list : {&d.lanes, &d.lane_connectors}) {
    for (const auto& l : *list) {
      if (l.source_id == s) return &l;
    }
  }
  return nullptr;
}

TEST(LaneInference, GraphFromEndpointsAndConnectorsFromBranches) {
  const InferredMap m = infer_map(junction(), {});
  const auto& d = m.data;
  ASSERT_EQ(d.lanes.size() + d.lane_connectors.size(), 5U);
  const auto* approach = by_source(d, "1");
  const auto* straight = by_source(d, "2");
  const auto* right = by_source(d, "3");
  ASSERT_TRUE(approach && straight && right);
  EXPECT_FALSE(approach->is_connector);
  EXPECT_TRUE(straight->is_connector);  // signalised and after a split
  EXPECT_TRUE(right->is_connector);     // after a split
  EXPECT_FALSE(by_source(d, "4")->is_connector);
  auto out = approach->outgoing;
  std::sort(out.begin(), out.end());
  EXPECT_EQ(out, (std::vector<scenario::ElementId>{2, 3}));  // numeric source ids are kept
  EXPECT_EQ(right->outgoing, (std::vector<scenario::ElementId>{5}));
  EXPECT_EQ(straight->traffic_light_link, "signal:2");
  ASSERT_EQ(straight->stop_line_ids.size(), 1U);
}

TEST(LaneInference, WidthsFromRoadLinesElseDefault) {
  LaneInferenceOptions opt;
  opt.default_lane_width_m = 3.0;
  const InferredMap m = infer_map(junction(), opt);
  EXPECT_NEAR(by_source(m.data, "1")->width_m, 3.6, 1e-9);  // edges at -1.6 and +2.0
  EXPECT_NEAR(by_source(m.data, "4")->width_m, 3.0, 1e-9);  // no lines: the default
  const auto* l1 = by_source(m.data, "1");
  EXPECT_TRUE(l1->polygon.contains({-25, 1.9}));
  EXPECT_FALSE(l1->polygon.contains({-25, -1.7}));
}

TEST(LaneInference, IntersectionsRoadblocksAndDrivableArea) {
  const InferredMap m = infer_map(junction(), {});
  const scenario::Map map(m.data);
  ASSERT_EQ(m.data.intersections.size(), 1U);  // the two overlapping connectors
  EXPECT_EQ(m.data.intersections[0].type, scenario::IntersectionType::kTrafficLight);
  EXPECT_TRUE(map.in_intersection({3, -0.5}));
  EXPECT_TRUE(map.in_drivable_area({-10, 0}));
  EXPECT_TRUE(map.in_drivable_area({10, -30}));
  EXPECT_FALSE(map.in_drivable_area({-10, 30}));
  // Each connector is in a roadblock connector of the junction.
  for (const auto& c : m.data.lane_connectors) {
    const auto* rb = map.roadblock(c.roadblock_id);
    ASSERT_NE(rb, nullptr);
    EXPECT_TRUE(rb->is_connector);
    EXPECT_EQ(rb->intersection_id, m.data.intersections[0].id);
  }
  EXPECT_EQ(map.dangling_references(), 0U);
}

TEST(LaneInference, ParallelLanesAreNeighboursInOneRoadblock) {
  RawMap m;
  m.lanes.push_back(lane("a", line({0, 0}, {100, 0})));
  m.lanes.push_back(lane("b", line({0, 3.5}, {100, 3.5})));
  m.lanes.push_back(lane("c", line({0, -3.5}, {100, -3.5})));
  m.lanes.push_back(lane("d", line({100, 3.5}, {0, 3.5 + 4})));  // oncoming: not a neighbour
  const InferredMap r = infer_map(m, {});
  const auto* a = by_source(r.data, "a");
  const auto* b = by_source(r.data, "b");
  const auto* c = by_source(r.data, "c");
  EXPECT_EQ(a->left_neighbor, b->id);
  EXPECT_EQ(a->right_neighbor, c->id);
  EXPECT_EQ(a->roadblock_id, b->roadblock_id);
  EXPECT_EQ(a->roadblock_id, c->roadblock_id);
  EXPECT_NE(by_source(r.data, "d")->roadblock_id, a->roadblock_id);
  const scenario::Map map(r.data);
  const auto* rb = map.roadblock(a->roadblock_id);
  ASSERT_NE(rb, nullptr);
  // Left to right.
  EXPECT_EQ(rb->lane_ids, (std::vector<scenario::ElementId>{b->id, a->id, c->id}));
  EXPECT_TRUE(rb->polygon.contains({50, 3}));
  EXPECT_TRUE(rb->polygon.contains({50, -3}));
}

TEST(LaneInference, DegenerateLanesAreDroppedWithAReason) {
  RawMap m;
  m.lanes.push_back(lane("ok", line({0, 0}, {10, 0})));
  m.lanes.push_back(lane("dot", {{5, 5}}));
  m.lanes.push_back(lane("same", {{1, 1}, {1, 1}}));
  m.lanes.push_back(lane("none", {}));
  m.lanes.push_back(lane("ok", line({0, 5}, {10, 5})));
  const InferredMap r = infer_map(m, {});
  EXPECT_EQ(r.data.lanes.size() + r.data.lane_connectors.size(), 1U);
  ASSERT_EQ(r.dropped_lanes.size(), 4U);
  EXPECT_EQ(r.dropped_lanes[3].second, "duplicate lane id");
}

TEST(LaneInference, GivenTopologyAndWidthsWin) {
  RawMap m;
  RawLane a = lane("a", line({0, 0}, {10, 0}, 2));
  a.has_topology = true;
  a.exit_lanes = {"b"};
  a.left_width_m = {1.0, 1.0, 1.0};
  a.right_width_m = {2.0, 2.0, 2.0};
  RawLane b = lane("b", line({30, 0}, {40, 0}, 2));  // far away: only the stated link joins them
  b.has_topology = true;
  b.entry_lanes = {"a"};
  m.lanes = {a, b};
  const InferredMap r = infer_map(m, {});
  const auto* la = by_source(r.data, "a");
  EXPECT_EQ(la->outgoing.size(), 1U);
  EXPECT_NEAR(la->width_m, 3.0, 1e-9);
  EXPECT_NEAR(la->left_boundary.points()[1].y, 1.0, 1e-9);
  EXPECT_NEAR(la->right_boundary.points()[1].y, -2.0, 1e-9);
}

}  // namespace
}  // namespace dplan::io

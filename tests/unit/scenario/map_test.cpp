#include "dplan/scenario/map.hpp"

#include <gtest/gtest.h>

#include "dplan/core/error.hpp"
#include "support/test_support.hpp"

namespace dplan::scenario {
namespace {

class MapTest : public ::testing::Test {
 protected:
  Scenario sc = test::make_test_scenario();
  const Map& map = sc.map;
};

TEST_F(MapTest, LookupById) {
  ASSERT_NE(map.lane(1), nullptr);
  EXPECT_FALSE(map.lane(1)->is_connector);
  ASSERT_NE(map.lane(3), nullptr);
  EXPECT_TRUE(map.lane(3)->is_connector);
  EXPECT_EQ(map.lane(999), nullptr);
  ASSERT_NE(map.roadblock(11), nullptr);
  EXPECT_TRUE(map.roadblock(11)->is_connector);
  EXPECT_EQ(map.roadblock(1), nullptr);  // a lane id is not a roadblock
  EXPECT_NE(map.stop_line(40), nullptr);
  EXPECT_NE(map.intersection(20), nullptr);
  EXPECT_EQ(map.name(), "test-town");
}

TEST_F(MapTest, LanesContainingIsStrictAndLayered) {
  auto in1 = map.lanes_containing({50, 0});
  ASSERT_EQ(in1.size(), 1U);
  EXPECT_EQ(in1[0]->id, 1);
  EXPECT_EQ(map.lanes_containing({50, 3.5})[0]->id, 2);
  EXPECT_TRUE(map.lanes_containing({50, 1.75}).empty());  // the shared boundary is in neither
  EXPECT_TRUE(map.lanes_containing({110, 0}).empty());    // a connector, not a lane
  auto conn = map.lanes_containing({110, 0}, Layer::kLaneConnector);
  ASSERT_EQ(conn.size(), 1U);
  EXPECT_EQ(conn[0]->id, 3);
  EXPECT_THROW(map.lanes_containing({0, 0}, Layer::kCrosswalk), Error);
}

TEST_F(MapTest, RoadblocksContaining) {
  auto rb = map.roadblocks_containing({50, 3});
  ASSERT_EQ(rb.size(), 1U);
  EXPECT_EQ(rb[0]->id, 10);
  EXPECT_EQ(map.roadblocks_containing({110, 0}, Layer::kRoadblockConnector)[0]->id, 11);
  EXPECT_TRUE(map.roadblocks_containing({110, 0}).empty());
}

TEST_F(MapTest, NearestLane) {
  auto m = map.nearest_lane({50, 1}, 10.0);
  ASSERT_TRUE(m.has_value());
  EXPECT_EQ(m->lane->id, 1);
  EXPECT_NEAR(m->distance_m, 1.0, 1e-12);
  EXPECT_NEAR(m->s_m, 50.0, 1e-12);
  EXPECT_NEAR(m->lateral_m, 1.0, 1e-12);
  auto c = map.nearest_lane({110, 0.5}, 10.0);
  ASSERT_TRUE(c.has_value());
  EXPECT_EQ(c->lane->id, 3);
  auto l = map.nearest_lane({105, 0.5}, 10.0, /*include_connectors=*/false);
  ASSERT_TRUE(l.has_value());
  EXPECT_EQ(l->lane->id, 1);
  EXPECT_FALSE(map.nearest_lane({50, 50}, 10.0).has_value());
}

TEST_F(MapTest, LanesNearAreSortedByDistance) {
  auto near = map.lanes_near({50, 2.5}, 5.0);
  ASSERT_EQ(near.size(), 2U);
  EXPECT_EQ(near[0].lane->id, 2);  // 1.0 m away
  EXPECT_EQ(near[1].lane->id, 1);  // 2.5 m away
  EXPECT_NEAR(near[1].lateral_m, 2.5, 1e-12);
}

TEST_F(MapTest, ElementsWithinRadius) {
  EXPECT_EQ(map.elements_within({150, 0}, 5.0, Layer::kLane), (std::vector<ElementId>{4}));
  EXPECT_EQ(map.elements_within({50, 0}, 5.0, Layer::kLane), (std::vector<ElementId>{1, 2}));
  EXPECT_EQ(map.elements_within({100.5, 0}, 0.6, Layer::kCrosswalk), (std::vector<ElementId>{30}));
  EXPECT_TRUE(map.elements_within({100.0, 0}, 0.5, Layer::kCrosswalk).empty());
}

TEST_F(MapTest, DrivableAreaIncludesLanesAndConnectors) {
  EXPECT_TRUE(map.in_drivable_area({110, 0}));
  EXPECT_TRUE(map.in_drivable_area({50, 3}));
  EXPECT_FALSE(map.in_drivable_area({50, 10}));
  EXPECT_NEAR(map.distance_to_layer(Layer::kDrivableArea, {50, 7.25}), 2.0, 1e-9);
  EXPECT_DOUBLE_EQ(map.distance_to_layer(Layer::kDrivableArea, {50, 0}), 0.0);
  EXPECT_TRUE(map.in_intersection({110, 4}));
  EXPECT_FALSE(map.in_intersection({90, 0}));
}

TEST(Map, EmptyMapAnswersEverything) {
  Map empty;
  EXPECT_TRUE(empty.empty());
  EXPECT_FALSE(empty.nearest_lane({0, 0}, 100).has_value());
  EXPECT_TRUE(empty.lanes_containing({0, 0}).empty());
  EXPECT_FALSE(empty.in_drivable_area({0, 0}));
  EXPECT_TRUE(std::isinf(empty.distance_to_layer(Layer::kDrivableArea, {0, 0})));
}

TEST(Map, DuplicateIdsAcrossLayersThrow) {
  MapData d;
  Lane a;
  a.id = 5;
  a.centerline = geometry::Polyline({{0, 0}, {1, 0}});
  d.lanes.push_back(a);
  Crosswalk c;
  c.id = 5;
  d.crosswalks.push_back(c);
  // Crosswalk ids are not indexed by id, so only lane/roadblock/stop line/intersection clash.
  EXPECT_NO_THROW(Map{d});
  Roadblock rb;
  rb.id = 5;
  d.roadblocks.push_back(rb);
  EXPECT_THROW(Map{std::move(d)}, Error);
}

TEST(Map, DanglingReferencesArePrunedAndCounted) {
  MapData d;
  Lane a;
  a.id = 1;
  a.centerline = geometry::Polyline({{0, 0}, {1, 0}});
  a.outgoing = {2, 99};
  a.left_neighbor = 77;
  a.roadblock_id = 1234;
  Lane b = a;
  b.id = 2;
  b.outgoing = {};
  b.left_neighbor = kNoId;
  b.roadblock_id = kNoId;
  d.lanes = {a, b};
  Map m(std::move(d));
  EXPECT_EQ(m.dangling_references(), 3U);
  EXPECT_EQ(m.lane(1)->outgoing, (std::vector<ElementId>{2}));
  EXPECT_EQ(m.lane(1)->left_neighbor, kNoId);
  EXPECT_EQ(m.lane(1)->roadblock_id, kNoId);
}

TEST(Map, LanesWithoutPolygonAreFoundByCenterline) {
  MapData d;
  Lane a;
  a.id = 1;
  a.centerline = geometry::Polyline({{0, 0}, {10, 0}});
  d.lanes.push_back(a);
  Map m(std::move(d));
  EXPECT_EQ(m.elements_within({5, 1}, 2.0, Layer::kLane), (std::vector<ElementId>{1}));
  EXPECT_TRUE(m.lanes_containing({5, 0}).empty());
}

TEST(Map, CopiesShareTheIndex) {
  Scenario sc = test::make_test_scenario();
  Map copy = sc.map;
  EXPECT_EQ(&copy.data(), &sc.map.data());
}

}  // namespace
}  // namespace dplan::scenario

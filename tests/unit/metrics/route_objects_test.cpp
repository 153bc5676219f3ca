// nuPlan's route extractor: lane lookup with candidate tracking, get_route's smoothing and
// backward pass, the per-corner routes and the "common or connected" classification.
#include "metrics/detail/route_objects.hpp"

#include <gtest/gtest.h>

#include "support/test_support.hpp"

namespace dplan::metrics::detail {
namespace {

using geometry::Polygon;
using geometry::Polyline;
using geometry::Vec2;
using scenario::Lane;

Lane box_lane(scenario::ElementId id, double x0, double x1, double y0, double y1, bool connector) {
  Lane l;
  l.id = id;
  l.is_connector = connector;
  const double yc = 0.5 * (y0 + y1);
  l.centerline = Polyline({{x0, yc}, {x1, yc}});
  l.polygon = Polygon{{{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}}, {}};
  l.speed_limit_mps = 15.0;
  return l;
}

// Lane 1 (x 0..100) ends at an intersection (x 100..120) crossed by two overlapping connectors:
// 3 straight on to lane 4, and 5 (shifted left, overlapping 3 for 1.0 < y < 1.75) to lane 6.
scenario::Map fork_map() {
  scenario::MapData m;
  Lane l1 = box_lane(1, 0, 100, -1.75, 1.75, false);
  Lane c3 = box_lane(3, 100, 120, -1.75, 1.75, true);
  Lane c5 = box_lane(5, 100, 120, 1.0, 4.5, true);
  Lane l4 = box_lane(4, 120, 200, -1.75, 1.75, false);
  Lane l6 = box_lane(6, 120, 200, 1.75, 5.25, false);
  l1.outgoing = {3, 5};
  c3.incoming = {1};
  c3.outgoing = {4};
  c5.incoming = {1};
  c5.outgoing = {6};
  l4.incoming = {3};
  l6.incoming = {5};
  m.lanes = {l1, l4, l6};
  m.lane_connectors = {c3, c5};
  m.intersections.push_back({20, "x", scenario::IntersectionType::kDefault,
                             Polygon{{{100, -5}, {120, -5}, {120, 8}, {100, 8}}, {}}});
  return scenario::Map(std::move(m));
}

std::vector<scenario::ElementId> ids(const RouteObjects& objs) {
  std::vector<scenario::ElementId> out;
  for (const Lane* l : objs) out.push_back(l->id);
  return out;
}

using Ids = std::vector<scenario::ElementId>;

TEST(RouteQuery, LaneThenConnectorLookupAndCandidates) {
  const auto sc = dplan::test::make_test_scenario();
  const RouteQuery q(sc.map, false);
  EXPECT_EQ(ids(q.current_route_objects({50, 0})), Ids{1});
  EXPECT_EQ(ids(q.current_route_objects({50, 3})), Ids{2});
  EXPECT_EQ(ids(q.current_route_objects({110, 0})), Ids{3});
  EXPECT_TRUE(q.current_route_objects({50, -3}).empty());
  EXPECT_TRUE(
      q.current_route_objects({50, 1.75}).empty());  // strict interior: on the shared boundary
  // One candidate: its outgoing edges are tried next.
  const RouteObjects lane1{sc.map.lane(1)};
  EXPECT_EQ(ids(q.with_candidates({105, 0}, lane1)), Ids{3});
  // Two candidates: no outgoing edges.
  const RouteObjects both{sc.map.lane(1), sc.map.lane(2)};
  EXPECT_TRUE(q.with_candidates({105, 0}, both).empty());
}

TEST(RouteQuery, AmbiguousLaneCanFailLikeGetOneMapObject) {
  scenario::MapData m;
  m.lanes = {box_lane(1, 0, 50, -2, 2, false), box_lane(2, 0, 50, -1, 3, false)};
  const scenario::Map map(std::move(m));
  const RouteQuery lenient(map, false);
  EXPECT_EQ(ids(lenient.current_route_objects({10, 0})), Ids{1});
  EXPECT_EQ(lenient.ambiguous_lookups(), 1u);
  const RouteQuery strict(map, true);
  EXPECT_THROW(strict.current_route_objects({10, 0}), AmbiguousLaneError);
}

TEST(GetRoute, FollowsTheLaneGraph) {
  const auto sc = dplan::test::make_test_scenario();
  const RouteQuery q(sc.map, false);
  const auto route =
      get_route(q, {{90, 0}, {99, 0}, {101, 0}, {119, 0}, {121, 0}, {150, 0}, {150, -5}});
  ASSERT_EQ(route.size(), 7u);
  EXPECT_EQ(ids(route[0]), Ids{1});
  EXPECT_EQ(ids(route[1]), Ids{1});
  EXPECT_EQ(ids(route[2]), Ids{3});
  EXPECT_EQ(ids(route[3]), Ids{3});
  EXPECT_EQ(ids(route[4]), Ids{4});
  EXPECT_EQ(ids(route[5]), Ids{4});
  EXPECT_TRUE(route[6].empty());
}

TEST(GetRoute, StaysOnThePreviousConnectorWithinFiveMetres) {
  const scenario::Map map = fork_map();
  const RouteQuery q(map, false);
  // (110, 2.0) is only in connector 5, 0.25 m from connector 3 where the ego was: it stays on 3.
  const auto route = get_route(q, {{90, 0}, {99, 0}, {105, 0}, {110, 2.0}, {115, 0.5}});
  EXPECT_EQ(ids(route[2]), Ids{3});
  EXPECT_EQ(ids(route[3]), Ids{3});
  EXPECT_EQ(ids(route[4]), Ids{3});
  // Not on the second pose (nuPlan tests ind > 1): there the map query result stands.
  const auto early = get_route(q, {{105, 0}, {110, 2.0}});
  EXPECT_EQ(ids(early[1]), Ids{5});
}

TEST(GetRoute, BackwardPassKeepsTheConnectorTheEgoEndsUpIn) {
  const scenario::Map map = fork_map();
  const RouteQuery q(map, false);
  // In the overlap of 3 and 5 for two frames, then in lane 4 (reached only through 3).
  const auto route = get_route(q, {{105, 1.4}, {110, 1.4}, {121, 0}});
  EXPECT_EQ(ids(route[0]), Ids{3});
  EXPECT_EQ(ids(route[1]), Ids{3});
  EXPECT_EQ(ids(route[2]), Ids{4});
}

TEST(GetRoute, BackwardPassCollapsesCandidatesBeforeAnEmptyFrame) {
  // nuPlan's all([]) is True: several connectors followed by no object become no object.
  const scenario::Map map = fork_map();
  const RouteObjects both{map.lane(3), map.lane(5)};
  const auto out = remove_extra_lane_connectors({both, both, {}});
  EXPECT_TRUE(out[0].empty());
  EXPECT_TRUE(out[1].empty());
  EXPECT_TRUE(out[2].empty());
}

TEST(GetRouteSimplified, DropsEmptyAndRepeatedFrames) {
  const scenario::Map map = fork_map();
  const RouteObjects l1{map.lane(1)}, c3{map.lane(3)}, both{map.lane(3), map.lane(5)},
      l4{map.lane(4)};
  const auto s = get_route_simplified({{}, l1, l1, {}, both, c3, l4, l4});
  ASSERT_EQ(s.size(), 3u);
  EXPECT_EQ(ids(s[0]), Ids{1});
  EXPECT_EQ(ids(s[1]), (Ids{3, 5}));
  EXPECT_EQ(ids(s[2]), Ids{4});
}

CornerRouteObjects corners_of(const RouteQuery& q, const std::array<Vec2, 4>& c) {
  return extract_corners_route(q, {c}).front();
}

TEST(CommonOrConnected, ClassifiesTheFootprint) {
  const auto sc = dplan::test::make_test_scenario();
  const RouteQuery q(sc.map, false);
  // All four corners in lane 1: common.
  auto in_lane = common_or_connected(corners_of(q, {{{55, 1}, {50, 1}, {50, -1}, {55, -1}}}));
  ASSERT_TRUE(in_lane);
  EXPECT_EQ(*in_lane, Ids{1});
  // Left corners in lane 2, right ones in lane 1: lanes that do not connect -> None.
  EXPECT_FALSE(common_or_connected(corners_of(q, {{{55, 2.5}, {50, 2.5}, {50, 1}, {55, 1}}})));
  // Front corners in connector 3, rear ones in lane 1: connected.
  auto crossing = common_or_connected(corners_of(q, {{{102, 1}, {97, 1}, {97, -1}, {102, -1}}}));
  ASSERT_TRUE(crossing);
  EXPECT_EQ(*crossing, (Ids{1, 3}));
  // All corners off the lanes: an empty set (non-drivable), not None.
  auto off = common_or_connected(corners_of(q, {{{55, -3}, {50, -3}, {50, -5}, {55, -5}}}));
  ASSERT_TRUE(off);
  EXPECT_TRUE(off->empty());
  // One corner off the lanes: None.
  EXPECT_FALSE(common_or_connected(corners_of(q, {{{55, 1}, {50, 1}, {50, -2}, {55, -1}}})));
}

TEST(ExtractCornersRoute, TracksCandidatesAcrossFrames) {
  const auto sc = dplan::test::make_test_scenario();
  const RouteQuery q(sc.map, false);
  const std::vector<std::array<Vec2, 4>> frames{
      {{{95, 1}, {90, 1}, {90, -1}, {95, -1}}},
      {{{101, 1}, {96, 1}, {96, -1}, {101, -1}}},  // front corners enter connector 3
      {{{106, 1}, {101, 1}, {101, -1}, {106, -1}}},
  };
  const auto route = extract_corners_route(q, frames);
  EXPECT_EQ(ids(route[1][0]), Ids{3});
  EXPECT_EQ(ids(route[1][1]), Ids{1});
  EXPECT_EQ(ids(route[2][1]), Ids{3});
  const auto classes = common_or_connected_history(route);
  EXPECT_TRUE(classes[0] && !classes[0]->empty());
  EXPECT_TRUE(classes[1] && !classes[1]->empty());
  EXPECT_TRUE(classes[2] && *classes[2] == Ids{3});
}

TEST(ProgressAlongRoute, WalksRoadblocksAndCountsSkippedOnes) {
  const auto sc = dplan::test::make_test_scenario();
  const RouteQuery q(sc.map, false);
  const RouteObjects l1{sc.map.lane(1)}, c3{sc.map.lane(3)}, l4{sc.map.lane(4)};
  const auto blocks = route_blocks({l1, c3, l4}, sc.map);
  ASSERT_EQ(blocks.size(), 3u);
  EXPECT_EQ(blocks[0].key, 10);
  EXPECT_EQ(blocks[1].key, 11);
  EXPECT_EQ(blocks[2].key, 12);
  // Within a block, across one boundary, a jump over the connector, and a pose on no route block.
  const auto p =
      progress_along_route(q, blocks, {{90, 0}, {95, 0}, {105, 0}, {130, 0}, {130, -9}, {131, 0}});
  ASSERT_EQ(p.size(), 6u);
  EXPECT_DOUBLE_EQ(p[0], 0.0);
  EXPECT_DOUBLE_EQ(p[1], 5.0);
  EXPECT_DOUBLE_EQ(p[2], 10.0);  // (100 - 95) + (5 - 0)
  EXPECT_DOUBLE_EQ(p[3], 25.0);  // (20 - 5) + (10 - 0): straight into lane 4
  EXPECT_DOUBLE_EQ(p[4], 0.0);   // off the route: nothing, state kept
  EXPECT_DOUBLE_EQ(p[5], 1.0);
  // Skipping a whole block: from lane 1 straight into lane 4.
  const auto skip = progress_along_route(q, blocks, {{90, 0}, {125, 0}});
  EXPECT_DOUBLE_EQ(skip[1], 35.0);  // (100 - 90) + (5 - 0) + skipped (20 - 0)
}

}  // namespace
}  // namespace dplan::metrics::detail

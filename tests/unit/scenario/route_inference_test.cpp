#include "dplan/scenario/route_inference.hpp"

#include <gtest/gtest.h>

#include "support/test_support.hpp"

namespace dplan::scenario {
namespace {

TEST(RouteInference, FollowsTheDrivenLaneAndExtendsAlongSuccessors) {
  Scenario sc = test::make_test_scenario();
  RouteInferenceOptions opt;
  const auto r = infer_route(sc.map, sc.ego, opt);
  // Ego ends at x = 39 on lane 1 at 10 m/s: 80 m are needed, lane 1 (61 m) + connector (20 m).
  EXPECT_EQ(r.route.lane_ids, (std::vector<ElementId>{1, 3}));
  EXPECT_EQ(r.route.roadblock_ids, (std::vector<ElementId>{10, 11}));
  EXPECT_EQ(r.matched_steps, r.valid_steps);
  EXPECT_GE(r.extension_m, 80.0);
  opt.horizon_s = 12.0;  // 120 m: on into lane 4
  EXPECT_EQ(infer_route(sc.map, sc.ego, opt).route.lane_ids, (std::vector<ElementId>{1, 3, 4}));
}

TEST(RouteInference, LaneChangeKeepsBothLanes) {
  Scenario sc = test::make_test_scenario();
  for (std::size_t t = 0; t < sc.ego.states.size(); ++t) {
    sc.ego.states[t].y = t < 15 ? 3.5 : 0.0;  // starts in lane 2, ends in lane 1
  }
  const auto r = infer_route(sc.map, sc.ego, {});
  ASSERT_GE(r.route.lane_ids.size(), 2U);
  EXPECT_EQ(r.route.lane_ids[0], 2);
  EXPECT_EQ(r.route.lane_ids[1], 1);
  EXPECT_EQ(r.route.roadblock_ids.front(), 10);  // one roadblock holds both lanes
}

TEST(RouteInference, EgoFarFromTheMapGivesNoRouteAndSaysWhy) {
  Scenario sc = test::make_test_scenario();
  for (auto& s : sc.ego.states) s.y = 500.0;
  const auto r = infer_route(sc.map, sc.ego, {});
  EXPECT_TRUE(r.route.empty());
  ASSERT_FALSE(r.notes.empty());
  EXPECT_NE(r.notes[0].find("never"), std::string::npos);
}

TEST(RouteInference, WrongWayIsNotMatched) {
  Scenario sc = test::make_test_scenario();
  for (auto& s : sc.ego.states) s.heading = geometry::kPi;  // driving west in eastbound lanes
  EXPECT_TRUE(infer_route(sc.map, sc.ego, {}).route.empty());
}

TEST(RouteInference, MapEndIsReported) {
  Scenario sc = test::make_test_scenario();
  RouteInferenceOptions opt;
  opt.horizon_s = 60.0;  // 600 m, the map has 200
  const auto r = infer_route(sc.map, sc.ego, opt);
  EXPECT_EQ(r.route.lane_ids, (std::vector<ElementId>{1, 3, 4}));
  ASSERT_FALSE(r.notes.empty());
  EXPECT_NE(r.notes.back().find("map ends"), std::string::npos);
}

}  // namespace
}  // namespace dplan::scenario

#include "dplan/scenario/scenario.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "dplan/core/error.hpp"
#include "support/test_support.hpp"

namespace dplan::scenario {
namespace {

TEST(Scenario, TestScenarioIsValid) {
  Scenario sc = test::make_test_scenario();
  EXPECT_NO_THROW(sc.validate());
  EXPECT_EQ(sc.num_steps(), 30U);
  EXPECT_EQ(sc.num_agents(), 3U);
  EXPECT_NEAR(sc.duration_s(), 2.9, 1e-12);
  EXPECT_EQ(sc.traffic_light_state(3, 20), TrafficLightState::kRed);
  EXPECT_EQ(sc.traffic_light_state(3, 19), TrafficLightState::kGreen);
  EXPECT_EQ(sc.traffic_light_state(3, 99), TrafficLightState::kUnknown);
  EXPECT_EQ(sc.traffic_light_state(4, 0), TrafficLightState::kUnknown);
}

TEST(Scenario, ValidateNamesTheField) {
  Scenario sc = test::make_test_scenario();
  sc.tracks[0].states[5].x = std::nan("");
  sc.tracks[0].states[5].valid = true;
  try {
    sc.validate();
    FAIL() << "expected DataError";
  } catch (const DataError& e) {
    EXPECT_EQ(e.field(), "tracks[0].states[5]");
    EXPECT_EQ(e.file(), "test-0001");
  }
  // The same value at an invalid step is only filler.
  sc.tracks[0].states[5].valid = false;
  EXPECT_NO_THROW(sc.validate());
}

TEST(Scenario, ValidateChecksShapes) {
  Scenario sc = test::make_test_scenario();
  sc.ego.states.pop_back();
  EXPECT_THROW(sc.validate(), DataError);
  sc = test::make_test_scenario();
  sc.timestamps_us[3] = sc.timestamps_us[2];
  EXPECT_THROW(sc.validate(), DataError);
  sc = test::make_test_scenario();
  sc.current_step = 30;
  EXPECT_THROW(sc.validate(), DataError);
  sc = test::make_test_scenario();
  sc.traffic_lights[0].states.resize(3);
  EXPECT_THROW(sc.validate(), DataError);
}

TEST(Agents, CategoriesRoundTrip) {
  for (int i = 0; i <= static_cast<int>(AgentCategory::kGenericObject); ++i) {
    const auto c = static_cast<AgentCategory>(i);
    EXPECT_EQ(parse_agent_category(to_string(c)), c);
  }
  EXPECT_FALSE(parse_agent_category("unicorn").has_value());
  EXPECT_TRUE(is_static(AgentCategory::kTrafficCone));
  EXPECT_FALSE(is_static(AgentCategory::kBicycle));
}

TEST(Vehicle, PacificaAndDeliveryDimensions) {
  const auto p = VehicleParameters::pacifica();
  EXPECT_NO_THROW(p.validate());
  EXPECT_NEAR(p.rear_axle_to_center_m(), 1.461, 1e-9);
  const auto d = VehicleParameters::delivery_vehicle();
  EXPECT_NO_THROW(d.validate());
  EXPECT_DOUBLE_EQ(d.width_m, 1.03);
  EXPECT_DOUBLE_EQ(d.length_m, 2.34);
  EXPECT_DOUBLE_EQ(d.wheelbase_m, 1.20);
  auto bad = p;
  bad.wheelbase_m = -1;
  EXPECT_THROW(bad.validate(), Error);
}

TEST(EgoTrack, CenterIsAheadOfTheRearAxle) {
  Scenario sc = test::make_test_scenario();
  const auto c = sc.ego.center(0);
  EXPECT_NEAR(c.x, sc.ego.states[0].x + 1.461, 1e-9);
  const auto box = sc.ego.box(0);
  EXPECT_DOUBLE_EQ(box.length, 5.176);
}

}  // namespace
}  // namespace dplan::scenario

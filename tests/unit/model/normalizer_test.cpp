// The observation and state normalizers: the official values, zero rows, the round trip, the
// JSON layouts (normalization.json and args.json) and bad files.
#include "dplan/model/normalizer.hpp"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>

#include "dplan/core/error.hpp"
#include "support/test_support.hpp"
#include "unit/model/model_test_util.hpp"

namespace dplan::model {
namespace {

using test::all_close;

TEST(Normalizer, EgoCurrentStateEntersAsMinusHalfZeroOneZero) {
  auto n = Normalization::official();
  auto ego = torch::zeros({1, 10});
  ego[0][2] = 1.0;
  auto out = n.observation.apply("ego_current_state", ego);
  EXPECT_TRUE(all_close(out.slice(1, 0, 4), torch::tensor({{-0.5f, 0.0f, 1.0f, 0.0f}}), 0.0));
}

TEST(Normalizer, ZeroRowsStayZeroAndTheRoundTripRecoversRawValues) {
  auto cfg = ModelConfig::named("paper");
  auto gen = make_generator(1);
  auto raw = synthetic_inputs(cfg, SyntheticScene{9, 2, 30, 4, 3}, gen);
  auto n = Normalization::official();
  auto in = n.observation.apply(raw);
  // Padding rows are exactly zero, not -0.5.
  EXPECT_TRUE(torch::all(in.neighbor_agents_past[0][3] == 0).item<bool>());
  EXPECT_TRUE(torch::all(in.lanes[0][40] == 0).item<bool>());
  EXPECT_TRUE(torch::all(in.static_objects[0][4] == 0).item<bool>());
  EXPECT_NEAR(in.neighbor_agents_past[0][0][0][0].item<double>(),
              (raw.neighbor_agents_past[0][0][0][0].item<double>() - 10.0) / 20.0, 1e-6);
  EXPECT_NEAR(in.lanes_speed_limit[0][0][0].item<double>(),
              raw.lanes_speed_limit[0][0][0].item<double>() / 20.0, 1e-6);
  // The has-speed-limit flags are not normalized.
  EXPECT_TRUE(torch::equal(in.lanes_has_speed_limit, raw.lanes_has_speed_limit));
  auto back = n.observation.inverse(in);
  for (const auto& [k, v] : raw.to_map()) {
    EXPECT_TRUE(all_close(back.to_map().at(k).to(torch::kFloat), v.to(torch::kFloat), 1e-4, 1e-6))
        << k;
  }
}

TEST(Normalizer, StateNormalizerRoundTrip) {
  auto n = Normalization::official();
  auto x = torch::randn({2, 11, 81, 4}) * 30;
  auto y = n.state.apply(x);
  EXPECT_NEAR(y[0][0][0][0].item<double>(), (x[0][0][0][0].item<double>() - 10) / 20, 1e-5);
  EXPECT_NEAR(y[1][5][3][3].item<double>(), x[1][5][3][3].item<double>(), 1e-5);
  EXPECT_TRUE(all_close(n.state.inverse(y), x, 1e-4));
}

TEST(Normalizer, PerStepNormalisesDisplacementsOnAScaleGrowingWithTime) {
  auto n = Normalization::official();
  n.state.per_step = true;
  auto future = torch::randn({2, 11, 80, 4}) * 30;
  auto current_m = torch::randn({2, 11, 4}) * 30;
  // The current states as the loss holds them: the official normalisation.
  auto current_n = Normalization::official().state.apply(current_m.unsqueeze(2)).squeeze(2);
  auto y = n.state.apply(future, current_n);
  // The 0.1-s point: (x - x_now) / (20 / 16); the 8-s point: (x - x_now) / 20; cos/sin as official.
  EXPECT_NEAR(y[0][3][0][0].item<double>(),
              (future[0][3][0][0].item<double>() - current_m[0][3][0].item<double>()) / 1.25, 1e-3);
  EXPECT_NEAR(y[1][0][79][1].item<double>(),
              (future[1][0][79][1].item<double>() - current_m[1][0][1].item<double>()) / 20.0,
              1e-4);
  EXPECT_NEAR(y[1][2][10][2].item<double>(), future[1][2][10][2].item<double>(), 1e-5);
  // inverse() reads the current state from index 0 of an 81-point sequence.
  auto x0 = torch::cat({current_n.unsqueeze(2), y}, 2);
  auto back = n.state.inverse(x0);
  EXPECT_TRUE(all_close(back.slice(2, 1), future, 1e-3));
  EXPECT_TRUE(all_close(back.slice(2, 0, 1).squeeze(2), current_m, 1e-3));
  // The one-argument apply cannot displace, so it refuses.
  EXPECT_THROW((void)n.state.apply(future), c10::Error);
  // Off (the official model): both forms agree with the official formula.
  auto off = Normalization::official();
  EXPECT_TRUE(torch::equal(off.state.apply(future, current_n), off.state.apply(future)));
  // Stored in the JSON layout, absent when off.
  const auto back_n = Normalization::from_json(n.to_json(), "test");
  EXPECT_TRUE(back_n.state.per_step);
  EXPECT_EQ(off.to_json().find("state_per_step"), std::string::npos);
  EXPECT_THROW(Normalization::from_json(R"({"ego": {"mean": [10, 0, 0, 0], "std": [20, 20, 1, 1]},
      "neighbor": {"mean": [10, 0, 0, 0], "std": [20, 20, 1, 1]}, "state_per_step": 3})",
                                        "f"),
               DataError);
}

TEST(Normalizer, JsonRoundTripAndTheShippedFile) {
  test::TempDir dir;
  auto n = Normalization::official();
  n.save(dir / "n.json");
  EXPECT_TRUE(Normalization::load(dir / "n.json") == n);
  const char* src = std::getenv("DPLAN_SOURCE_DIR");
  std::filesystem::path shipped =
      std::filesystem::path(src ? src : DPLAN_SOURCE_DIR) / "models" / "normalization.json";
  ASSERT_TRUE(std::filesystem::exists(shipped)) << shipped;
  EXPECT_TRUE(Normalization::load(shipped) == n);
}

TEST(Normalizer, ReadsTheArgsJsonLayout) {
  // [11, 1, 4]: ego row, then the 10 neighbour rows (the outer brackets are added below).
  std::string state_mean = "[[10, 0, 0, 0]]", state_std = "[[20, 20, 1, 1]]";
  for (int i = 0; i < 10; ++i) {
    state_mean += ", [[10, 0, 0, 0]]";
    state_std += ", [[20, 20, 1, 1]]";
  }
  const std::string args = R"({"hidden_dim": 192, "state_normalizer": {"mean": [)" + state_mean +
                           R"(], "std": [)" + state_std +
                           R"(]}, "observation_normalizer": {"lanes_speed_limit": {"mean": [0],
                           "std": [20]}}})";
  auto n = Normalization::from_json(args, "args.json");
  EXPECT_EQ(n.state.ego.std, (std::vector<double>{20, 20, 1, 1}));
  EXPECT_EQ(n.observation.features.size(), 1u);
}

TEST(Normalizer, BadFilesNameTheFileAndField) {
  test::TempDir dir;
  test::write_file(dir / "bad.json",
                   "{\"ego\": {\"mean\": [10, 0, 0, 0], \"std\": [20, 0, 1, 1]},"
                   " \"neighbor\": {\"mean\": [10, 0, 0, 0], \"std\": [20, 20, 1, 1]}}");
  try {
    Normalization::load(dir / "bad.json");
    FAIL();
  } catch (const DataError& e) {
    EXPECT_EQ(e.file(), (dir / "bad.json").string());
    EXPECT_EQ(e.field(), "ego.std[1]");
  }
  test::write_file(dir / "trunc.json", "{\"ego\": {\"mean\": [10, ");
  EXPECT_THROW(Normalization::load(dir / "trunc.json"), DataError);
  test::write_file(dir / "short.json",
                   "{\"ego\": {\"mean\": [10, 0], \"std\": [20, 20]},"
                   " \"neighbor\": {\"mean\": [10, 0, 0, 0], \"std\": [20, 20, 1, 1]}}");
  EXPECT_THROW(Normalization::load(dir / "short.json"), DataError);
  EXPECT_THROW(Normalization::load(dir / "missing.json"), DataError);
}

}  // namespace
}  // namespace dplan::model

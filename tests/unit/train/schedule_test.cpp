#include "dplan/train/schedule.hpp"

#include <gtest/gtest.h>
#include <torch/torch.h>

namespace dplan::train {
namespace {

TEST(Schedule, LinearWarmupOverFiveEpochsThenConstant) {
  WarmupSchedule s;
  EXPECT_DOUBLE_EQ(s.at_epoch(0), 5e-5);
  EXPECT_NEAR(s.at_epoch(1), 5e-4 * 0.325, 1e-15);
  EXPECT_NEAR(s.at_epoch(2), 5e-4 * 0.55, 1e-15);
  EXPECT_NEAR(s.at_epoch(3), 5e-4 * 0.775, 1e-15);
  EXPECT_DOUBLE_EQ(s.at_epoch(4), 5e-4);
  EXPECT_DOUBLE_EQ(s.at_epoch(100), 5e-4);
  WarmupSchedule none{1e-3, 0};
  EXPECT_DOUBLE_EQ(none.at_epoch(0), 1e-3);
}

TEST(ModelEma, AveragesAndIsADeepCopy) {
  torch::nn::Linear lin(2, 1);
  {
    torch::NoGradGuard g;
    lin->weight.fill_(1.0);
    lin->bias.fill_(0.0);
  }
  ModelEma ema(*lin, 0.9);
  {
    torch::NoGradGuard g;
    lin->weight.fill_(2.0);
  }
  ema.update(*lin);
  EXPECT_NEAR(ema.tensors()[0].second[0][0].item<float>(), 0.9 * 1.0 + 0.1 * 2.0, 1e-6);
  torch::nn::Linear other(2, 1);
  ema.copy_to(*other);
  EXPECT_NEAR(other->weight[0][1].item<float>(), 1.1, 1e-6);
  EXPECT_NEAR(lin->weight[0][0].item<float>(), 2.0, 1e-6);  // the model is untouched
}

}  // namespace
}  // namespace dplan::train

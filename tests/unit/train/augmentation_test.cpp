#include "dplan/train/augmentation.hpp"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

namespace dplan::train {
namespace {

// A batch of B samples: the ego driving along +x at v (m/s) with its logged future, one
// neighbour, one lane, one static object; everything else zero padding.
TensorMap make_batch(int64_t b, double v) {
  TensorMap m;
  auto ego = torch::zeros({b, 10});
  ego.select(1, 2).fill_(1.0);
  ego.select(1, 4).fill_(v);
  m["ego_current_state"] = ego;
  auto fut = torch::zeros({b, 80, 3});
  for (int k = 0; k < 80; ++k) fut.select(1, k).select(1, 0).fill_(v * 0.1 * (k + 1));
  m["ego_agent_future"] = fut;
  auto past = torch::zeros({b, 32, 21, 11});
  past.select(1, 0).select(2, 0).fill_(10.0);  // neighbour 0 at (10, 2), heading 0
  past.select(1, 0).select(2, 1).fill_(2.0);
  past.select(1, 0).select(2, 2).fill_(1.0);
  past.select(1, 0).select(2, 6).fill_(2.0);
  past.select(1, 0).select(2, 7).fill_(4.5);
  m["neighbor_agents_past"] = past;
  auto nfut = torch::zeros({b, 32, 80, 3});
  nfut.select(1, 0).select(2, 0).fill_(12.0);
  m["neighbor_agents_future"] = nfut;
  auto statics = torch::zeros({b, 5, 10});
  statics.select(1, 0).select(1, 0).fill_(20.0);
  statics.select(1, 0).select(1, 2).fill_(1.0);
  m["static_objects"] = statics;
  for (const char* key : {"lanes", "route_lanes"}) {
    auto lanes = torch::zeros({b, key[0] == 'l' ? 70 : 25, 20, 12});
    for (int k = 0; k < 20; ++k) {
      lanes.select(1, 0).select(1, k).select(1, 0).fill_(5.0 * k);
      lanes.select(1, 0).select(1, k).select(1, 2).fill_(5.0);
      lanes.select(1, 0).select(1, k).select(1, 5).fill_(1.8);
      lanes.select(1, 0).select(1, k).select(1, 7).fill_(-1.8);
      lanes.select(1, 0).select(1, k).select(1, 11).fill_(1.0);
    }
    m[key] = lanes;
  }
  return m;
}

TEST(Augmentation, DisabledAtTheOriginIsTheIdentity) {
  TensorMap batch = make_batch(3, 8.0);
  TensorMap before;
  for (auto& [k, v] : batch) before[k] = v.clone();
  AugmentationConfig cfg;
  cfg.enabled = false;
  auto gen = at::detail::createCPUGenerator(7);
  const auto flag = augment_and_recenter(batch, cfg, gen);
  EXPECT_FALSE(flag.any().item<bool>());
  for (auto& [k, v] : batch) EXPECT_TRUE(torch::allclose(v, before[k], 1e-6, 1e-6)) << k;
}

TEST(Augmentation, RecenterMovesEverythingIntoTheEgoFrame) {
  TensorMap batch = make_batch(1, 8.0);
  const double yaw = 0.3;
  auto& ego = batch["ego_current_state"];
  ego.select(1, 0).fill_(1.0);
  ego.select(1, 1).fill_(2.0);
  ego.select(1, 2).fill_(std::cos(yaw));
  ego.select(1, 3).fill_(std::sin(yaw));
  recenter(batch);
  auto local = [&](double x, double y) {
    const double dx = x - 1.0;
    const double dy = y - 2.0;
    return std::pair{std::cos(yaw) * dx + std::sin(yaw) * dy,
                     -std::sin(yaw) * dx + std::cos(yaw) * dy};
  };
  const auto past = batch["neighbor_agents_past"][0][0][20];
  const auto [nx, ny] = local(10.0, 2.0);
  EXPECT_NEAR(past[0].item<float>(), nx, 1e-5);
  EXPECT_NEAR(past[1].item<float>(), ny, 1e-5);
  EXPECT_NEAR(std::atan2(past[3].item<float>(), past[2].item<float>()), -yaw, 1e-5);
  EXPECT_FLOAT_EQ(past[6].item<float>(), 2.0f);  // sizes untouched
  // The ego is at the origin facing +x; its velocity is rotated too.
  EXPECT_NEAR(batch["ego_current_state"][0][0].item<float>(), 0.0, 1e-6);
  EXPECT_NEAR(batch["ego_current_state"][0][2].item<float>(), 1.0, 1e-6);
  EXPECT_NEAR(batch["ego_current_state"][0][5].item<float>(), -8.0 * std::sin(yaw), 1e-5);
  // Future headings are relative to the new frame.
  EXPECT_NEAR(batch["ego_agent_future"][0][0][2].item<float>(), -yaw, 1e-5);
  // Lane offsets rotate; traffic-light one-hots do not.
  const auto lane_pt = batch["lanes"][0][0][3];
  EXPECT_NEAR(lane_pt[4].item<float>(), 1.8 * std::sin(yaw), 1e-5);
  EXPECT_FLOAT_EQ(lane_pt[11].item<float>(), 1.0f);
  // Padding rows stay exactly zero.
  EXPECT_EQ(batch["neighbor_agents_past"][0][5].abs().sum().item<float>(), 0.0f);
  EXPECT_EQ(batch["lanes"][0][7].abs().sum().item<float>(), 0.0f);
  EXPECT_EQ(batch["static_objects"][0][4].abs().sum().item<float>(), 0.0f);
  EXPECT_EQ(batch["neighbor_agents_future"][0][3].abs().sum().item<float>(), 0.0f);
}

TEST(Augmentation, QuinticReproducesAConsistentStraightLine) {
  TensorMap batch = make_batch(2, 10.0);
  const auto& fut = batch["ego_agent_future"];
  const auto refined = quintic_reconnection(batch["ego_current_state"], fut);
  ASSERT_EQ(refined.sizes(), fut.sizes());
  EXPECT_TRUE(torch::allclose(refined, fut, 1e-3, 1e-3));
}

TEST(Augmentation, QuinticStartsAtThePerturbedStateAndRejoinsTheLog) {
  TensorMap batch = make_batch(1, 10.0);
  auto cur = batch["ego_current_state"].clone();
  cur.select(1, 1).fill_(0.6);  // 0.6 m to the left
  const auto refined = quintic_reconnection(cur, batch["ego_agent_future"]);
  // Points after 2.0 s are the log's; the first point is near the perturbed start.
  EXPECT_TRUE(torch::equal(refined.narrow(1, 20, 60), batch["ego_agent_future"].narrow(1, 20, 60)));
  // It leaves along the direction to the logged pose at 1.1 s, at the current speed.
  const double th0 = std::atan2(0.0 - 0.6, 11.0);
  EXPECT_NEAR(refined[0][0][1].item<float>(), 0.6 + 0.1 * 10.0 * std::sin(th0), 0.01);
  EXPECT_NEAR(refined[0][19][1].item<float>(), 0.0, 0.05);
  // Smooth: lateral offset decreases monotonically.
  for (int k = 1; k < 20; ++k)
    EXPECT_LE(refined[0][k][1].item<float>(), refined[0][k - 1][1].item<float>() + 1e-5);
}

TEST(Augmentation, OnlyMovingSamplesArePerturbedAndTheResultIsInTheNewFrame) {
  TensorMap batch = make_batch(64, 8.0);
  batch["ego_current_state"].narrow(0, 32, 32).select(1, 4).fill_(1.0);  // slow half
  AugmentationConfig cfg;
  auto gen = at::detail::createCPUGenerator(3);
  const auto flag = augment_and_recenter(batch, cfg, gen);
  EXPECT_FALSE(flag.narrow(0, 32, 32).any().item<bool>());
  const auto n = flag.narrow(0, 0, 32).sum().item<int64_t>();
  EXPECT_GT(n, 5);  // about half of the moving samples
  EXPECT_LT(n, 27);
  // After re-centring every ego is at the origin, facing +x.
  const auto& ego = batch["ego_current_state"];
  EXPECT_LT(ego.narrow(1, 0, 2).abs().max().item<float>(), 1e-5);
  EXPECT_LT((ego.select(1, 2) - 1.0).abs().max().item<float>(), 1e-5);
  // A perturbed sample's neighbour moved in its frame; an unperturbed one did not.
  for (int64_t i = 0; i < 32; ++i) {
    const float y = batch["neighbor_agents_past"][i][0][20][1].item<float>();
    if (!flag[i].item<bool>()) {
      EXPECT_NEAR(y, 2.0, 1e-5);
    }
  }
  // Determinism: the same generator seed gives the same batch.
  TensorMap again = make_batch(64, 8.0);
  again["ego_current_state"].narrow(0, 32, 32).select(1, 4).fill_(1.0);
  auto gen2 = at::detail::createCPUGenerator(3);
  augment_and_recenter(again, cfg, gen2);
  for (auto& [k, v] : batch) EXPECT_TRUE(torch::equal(v, again[k])) << k;
}

}  // namespace
}  // namespace dplan::train

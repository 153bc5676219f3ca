// Two ranks on loopback give the same weights as one process on the same global batch; a rank
// that dies makes the other stop with an error instead of hanging.
#include "dplan/train/distributed.hpp"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <torch/torch.h>
#include <unistd.h>

#include <mutex>
#include <random>
#include <thread>

#include "dplan/core/error.hpp"

namespace dplan::train {
namespace {

int free_port() {
  std::random_device rd;
  return 20000 + static_cast<int>(rd() % 20000);
}

struct Net : torch::nn::Module {
  Net() {
    torch::manual_seed(11);
    a = register_module("a", torch::nn::Linear(6, 16));
    b = register_module("b", torch::nn::Linear(16, 2));
  }
  torch::Tensor forward(const torch::Tensor& x) { return b(torch::gelu(a(x))); }
  torch::nn::Linear a{nullptr}, b{nullptr};
};

// Three AdamW steps on a fixed data set, each rank using its shard of every global batch.
std::vector<torch::Tensor> train(DistributedContext& dist) {
  // The ranks are threads of one process sharing the global generator: seeding and drawing
  // must not interleave (a race that made the ranks' initial weights differ now and then).
  static std::mutex rng_mutex;
  std::shared_ptr<Net> net;
  torch::Tensor x, y;
  {
    std::lock_guard<std::mutex> lock(rng_mutex);
    net = std::make_shared<Net>();
    torch::manual_seed(5);
    x = torch::randn({8, 6});
    y = torch::randn({8, 2});
  }
  torch::optim::AdamW opt(net->parameters(), torch::optim::AdamWOptions(1e-2).weight_decay(0.01));
  const int64_t shard = 8 / dist.world_size();
  for (int step = 0; step < 3; ++step) {
    opt.zero_grad();
    const auto xs = x.narrow(0, dist.rank() * shard, shard);
    const auto ys = y.narrow(0, dist.rank() * shard, shard);
    torch::mse_loss(net->forward(xs), ys).backward();
    dist.average_gradients(net->parameters());
    torch::nn::utils::clip_grad_norm_(net->parameters(), 5.0);
    opt.step();
  }
  std::vector<torch::Tensor> out;
  for (const auto& p : net->parameters()) out.push_back(p.detach().clone());
  return out;
}

TEST(Distributed, TwoRanksMatchOneProcess) {
  DistributedContext single;
  const auto reference = train(single);
  const int port = free_port();
  std::vector<torch::Tensor> r0;
  std::vector<torch::Tensor> r1;
  double mean1 = 0.0;
  std::thread t1([&] {
    auto d = DistributedContext::connect("127.0.0.1", port, 1, 2, std::chrono::seconds(30));
    r1 = train(d);
    mean1 = d.average(5.0);
  });
  auto d0 = DistributedContext::connect("127.0.0.1", port, 0, 2, std::chrono::seconds(30));
  r0 = train(d0);
  const double mean0 = d0.average(3.0);
  t1.join();
  EXPECT_DOUBLE_EQ(mean0, 4.0);
  EXPECT_DOUBLE_EQ(mean1, 4.0);
  ASSERT_EQ(r0.size(), reference.size());
  for (std::size_t i = 0; i < r0.size(); ++i) {
    EXPECT_TRUE(torch::allclose(r0[i], reference[i], 1e-5, 1e-6)) << i;
    EXPECT_TRUE(torch::equal(r0[i], r1[i])) << i;  // ranks stay bit-identical
  }
}

TEST(Distributed, ADeadRankMakesTheOtherFailClearly) {
  const int port = free_port();
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    // Rank 1 joins, then dies before the first all-reduce.
    try {
      auto d = DistributedContext::connect("127.0.0.1", port, 1, 2, std::chrono::seconds(20));
    } catch (...) {
    }
    _exit(3);
  }
  const auto start = std::chrono::steady_clock::now();
  try {
    auto d0 = DistributedContext::connect("127.0.0.1", port, 0, 2, std::chrono::seconds(5));
    auto net = std::make_shared<Net>();
    torch::mse_loss(net->forward(torch::randn({2, 6})), torch::zeros({2, 2})).backward();
    EXPECT_THROW(d0.average_gradients(net->parameters()), Error);
  } catch (const Error& e) {
    // The rendezvous itself may already notice the missing peer.
    SUCCEED() << e.what();
  }
  int status = 0;
  waitpid(child, &status, 0);
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(60));
}

TEST(Distributed, SingleProcessFromAnEmptyEnvironment) {
  unsetenv("WORLD_SIZE");
  auto d = DistributedContext::from_environment(std::chrono::seconds(5));
  EXPECT_EQ(d.world_size(), 1);
  EXPECT_TRUE(d.is_main());
  setenv("WORLD_SIZE", "2", 1);
  setenv("RANK", "7", 1);
  EXPECT_THROW(DistributedContext::from_environment(std::chrono::seconds(1)), Error);
  unsetenv("WORLD_SIZE");
  unsetenv("RANK");
}

}  // namespace
}  // namespace dplan::train

#include "dplan/train/distributed.hpp"

#include <torch/torch.h>

#include <csignal>
#include <cstdlib>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include "dplan/core/error.hpp"

namespace dplan::train {

struct DistributedContext::Impl {
  c10::intrusive_ptr<c10d::Store> store;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> group;
  std::chrono::milliseconds timeout;

  void wait(const c10::intrusive_ptr<c10d::Work>& work, const char* what) const {
    try {
      work->wait(timeout);
    } catch (const std::exception& e) {
      throw Error(std::string("distributed ") + what +
                  " failed (a rank stopped or the network broke): " + e.what());
    }
  }
};

namespace {

int env_int(const char* name, int fallback) {
  const char* v = std::getenv(name);
  if (v == nullptr || *v == '\0') return fallback;
  try {
    return std::stoi(v);
  } catch (const std::exception&) {
    throw Error(std::string("environment variable ") + name + " is not an integer: '" + v + "'");
  }
}

}  // namespace

DistributedContext DistributedContext::from_environment(std::chrono::milliseconds timeout) {
  const int world = env_int("WORLD_SIZE", 1);
  if (world <= 1) return {};
  const int rank = env_int("RANK", -1);
  if (rank < 0 || rank >= world)
    throw Error("RANK must be set to 0 .. WORLD_SIZE-1 for distributed training");
  const char* addr = std::getenv("MASTER_ADDR");
  const int port = env_int("MASTER_PORT", 29500);
  DistributedContext ctx =
      connect(addr != nullptr ? addr : "127.0.0.1", port, rank, world, timeout);
  ctx.local_rank_ = env_int("LOCAL_RANK", rank);
  return ctx;
}

DistributedContext DistributedContext::connect(const std::string& master_addr, int master_port,
                                               int rank, int world_size,
                                               std::chrono::milliseconds timeout) {
  if (world_size < 1 || rank < 0 || rank >= world_size)
    throw Error("DistributedContext: bad rank / world size");
  // A peer that dies closes its sockets; writing to them raises SIGPIPE, whose default action
  // kills this process silently. Ignore it so the collective fails with an error instead.
  std::signal(SIGPIPE, SIG_IGN);
  DistributedContext ctx;
  ctx.rank_ = rank;
  ctx.world_size_ = world_size;
  ctx.local_rank_ = rank;
  if (world_size == 1) return ctx;
  auto impl = std::make_shared<Impl>();
  impl->timeout = timeout;
  try {
    c10d::TCPStoreOptions opts;
    opts.port = static_cast<std::uint16_t>(master_port);
    opts.isServer = rank == 0;
    opts.numWorkers = world_size;
    opts.waitWorkers = false;
    opts.timeout = timeout;
    impl->store = c10::make_intrusive<c10d::TCPStore>(master_addr, opts);
    auto gloo = c10d::ProcessGroupGloo::Options::create();
    gloo->timeout = timeout;
    gloo->devices.push_back(c10d::ProcessGroupGloo::createDeviceForHostname(master_addr));
    impl->group = c10::make_intrusive<c10d::ProcessGroupGloo>(impl->store, rank, world_size, gloo);
  } catch (const std::exception& e) {
    throw Error("distributed rendezvous at " + master_addr + ":" + std::to_string(master_port) +
                " failed (rank " + std::to_string(rank) + " of " + std::to_string(world_size) +
                "): " + e.what());
  }
  ctx.impl_ = std::move(impl);
  return ctx;
}

void DistributedContext::average_gradients(const std::vector<torch::Tensor>& parameters) {
  if (!distributed()) return;
  std::vector<torch::Tensor> grads;
  for (const auto& p : parameters) {
    if (p.grad().defined()) {
      grads.push_back(p.grad());
    } else {
      grads.push_back(torch::zeros_like(p));  // keeps the bucket layout equal on every rank
    }
  }
  std::vector<torch::Tensor> flat{torch::cat([&] {
    std::vector<torch::Tensor> v;
    v.reserve(grads.size());
    for (const auto& g : grads) v.push_back(g.reshape({-1}));
    return v;
  }())};
  impl_->wait(impl_->group->allreduce(flat), "gradient all-reduce");
  flat[0].div_(world_size_);
  int64_t offset = 0;
  for (std::size_t i = 0; i < grads.size(); ++i) {
    const int64_t n = grads[i].numel();
    if (parameters[i].grad().defined()) {
      parameters[i].mutable_grad().copy_(flat[0].narrow(0, offset, n).view_as(grads[i]));
    } else {
      parameters[i].mutable_grad() = flat[0].narrow(0, offset, n).view_as(grads[i]).clone();
    }
    offset += n;
  }
}

double DistributedContext::average(double value) {
  if (!distributed()) return value;
  std::vector<torch::Tensor> t{torch::tensor({value}, torch::kFloat64)};
  impl_->wait(impl_->group->allreduce(t), "all-reduce");
  return t[0].item<double>() / world_size_;
}

void DistributedContext::broadcast(const std::vector<torch::Tensor>& tensors) {
  if (!distributed()) return;
  for (const auto& t : tensors) {
    std::vector<torch::Tensor> v{t};
    impl_->wait(impl_->group->broadcast(v), "broadcast");
  }
}

void DistributedContext::barrier() {
  if (!distributed()) return;
  impl_->wait(impl_->group->barrier(), "barrier");
}

}  // namespace dplan::train

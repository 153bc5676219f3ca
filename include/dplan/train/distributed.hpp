// Data-parallel training on PyTorch's c10d: ProcessGroupGloo on CPU (NCCL when built against a
// CUDA libtorch), rendezvous through a TCPStore from the usual MASTER_ADDR, MASTER_PORT, RANK,
// WORLD_SIZE (and LOCAL_RANK) variables, so torchrun-style and Slurm launchers work.
//
//   DistributedContext dist = DistributedContext::from_environment(std::chrono::seconds(60));
//   ...backward...
//   dist.average_gradients(model->parameters());   // all-reduce, divide by world size
#pragma once

#include <torch/types.h>

#include <chrono>
#include <memory>
#include <string>
#include <vector>

namespace dplan::train {

class DistributedContext {
 public:
  /// A single process (world size 1).
  DistributedContext() = default;
  /// From the environment. WORLD_SIZE unset or 1: a single process. Otherwise joins the group;
  /// throws dplan::Error with a clear message when the rendezvous fails or times out.
  static DistributedContext from_environment(std::chrono::milliseconds timeout);
  /// Explicit rendezvous (tests).
  static DistributedContext connect(const std::string& master_addr, int master_port, int rank,
                                    int world_size, std::chrono::milliseconds timeout);

  int rank() const { return rank_; }
  int world_size() const { return world_size_; }
  int local_rank() const { return local_rank_; }
  bool is_main() const { return rank_ == 0; }
  bool distributed() const { return world_size_ > 1; }

  /// Sums every gradient over the ranks and divides by the world size (one flat bucket). A rank
  /// that died makes the others throw dplan::Error after the timeout instead of hanging.
  void average_gradients(const std::vector<torch::Tensor>& parameters);
  /// Averages a scalar (e.g. the loss, for logging).
  double average(double value);
  /// Copies rank 0's tensors to every rank (initial weights).
  void broadcast(const std::vector<torch::Tensor>& tensors);
  void barrier();

  struct Impl;

 private:
  std::shared_ptr<Impl> impl_;
  int rank_ = 0;
  int world_size_ = 1;
  int local_rank_ = 0;
};

}  // namespace dplan::train

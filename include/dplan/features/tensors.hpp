// Feature samples as libtorch tensors: what the planner feeds the network (B = 1) and what
// training collates (B = the batch), one implementation for both. Its own library,
// dplan::feature_tensors, so that dplan::features stays free of libtorch.
//
//   auto one = features::stack_samples({&sample}, /*with_futures=*/false);   // one["lanes"]: [1,
//   70, 20, 12] auto batch = features::stack_samples(pointers, /*with_futures=*/true);   // + the
//   futures
#pragma once

#include <torch/types.h>

#include <map>
#include <string>
#include <vector>

#include "dplan/features/feature_sample.hpp"

namespace dplan::features {

/// The samples' arrays stacked along a new first axis B, under the official keys: float32
/// [B, ...] in the shapes of the .npz files, the *_has_speed_limit masks bool [B, rows, 1];
/// with_futures adds ego_agent_future [B, F, 3] and neighbor_agents_future [B, A, F, 3]. One
/// copy. Throws dplan::Error for no samples, samples of different sizes or a missing future.
std::map<std::string, torch::Tensor> stack_samples(const std::vector<const FeatureSample*>& samples,
                                                   bool with_futures);

}  // namespace dplan::features

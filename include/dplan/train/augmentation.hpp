// The official training augmentation (spec/official_model.md section 5, StatePerturbation):
// about half of the samples that move at least 2 m/s get their current ego state perturbed
// (lateral offset, heading, speed, acceleration, yaw rate), their first 2 s of future replaced by
// a quintic that reconnects to the log at 2.1 s, and every sample is re-centred into its
// (possibly perturbed) ego frame.
//
//   TensorMap batch = collate(samples);                // raw features, metres, ego frame
//   augment_and_recenter(batch, AugmentationConfig{}, generator);
#pragma once

#include <torch/types.h>

#include <map>
#include <string>

#include "dplan/train/augmentation_config.hpp"

namespace dplan::train {

/// A batch of raw (un-normalised) features under the official keys, leading dimension B:
/// ego_current_state [B,10], ego_agent_future [B,80,3], neighbor_agents_past [B,32,21,11],
/// neighbor_agents_future [B,32,80,3], static_objects [B,5,10], lanes [B,70,20,12],
/// route_lanes [B,25,20,12], and the speed-limit tensors (untouched here).
using TensorMap = std::map<std::string, torch::Tensor>;

/// In place. `generator` supplies every random number (CPU generator; the batch may live on any
/// device). Returns the per-sample mask of perturbed samples [B] (bool).
torch::Tensor augment_and_recenter(TensorMap& batch, const AugmentationConfig& cfg,
                                   torch::Generator& generator);

/// The same with the random numbers given: `coin` [B] and `uniform` [B,9], both U(0,1) (any
/// device). The trainer draws them per sample from (seed, epoch, index), so that a sample's
/// perturbation does not depend on the batch it lands in, the rank that reads it, or a resume.
torch::Tensor augment_and_recenter(TensorMap& batch, const AugmentationConfig& cfg,
                                   const torch::Tensor& coin, const torch::Tensor& uniform);

/// The quintic reconnection alone: future [B,80,3] rebuilt for t = 0.1..2.0 s from the current
/// state [B,10] (x, y, cos, sin, vx, vy, ax, ay, steering, yaw_rate) to the logged pose at 2.1 s.
torch::Tensor quintic_reconnection(const torch::Tensor& current_state, const torch::Tensor& future);

/// Re-centring alone: every tensor into the frame of ego_current_state (x, y, cos, sin), rows that
/// were all zero staying zero.
void recenter(TensorMap& batch);

}  // namespace dplan::train

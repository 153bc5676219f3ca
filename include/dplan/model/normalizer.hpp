// The official normalizers (utils/normalizer.py): per-column (v - mean) / std on the model
// inputs, with rows that were all exactly zero (padding) kept at zero, and the state normalizer
// of the diffused trajectories. Loaded from a JSON file in the official normalization.json
// layout (or an official args.json); the official values are built in (models/normalization.json).
//
//   Normalization n = Normalization::official();     // or
//   Normalization::load("normalization.json") ModelInputs in = n.observation.apply(raw);         //
//   padding rows stay 0 torch::Tensor metres = n.state.inverse(x0);        // [B, 11, T, 4]
//   normalized -> metres
#pragma once

#include <torch/types.h>

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "dplan/model/inputs.hpp"

namespace dplan::model {

/// Mean and std of each column of a feature's last dimension.
struct FeatureNorm {
  std::vector<double> mean, std;
};

/// ObservationNormalizer: the keys it lists are normalized, others pass through.
class ObservationNormalizer {
 public:
  std::map<std::string, FeatureNorm> features;

  /// (v - mean) / std per column, then every row whose raw values were all 0 is set to 0.
  TensorMap apply(const TensorMap& raw) const;
  /// v * std + mean, then rows that are all 0 (in normalized space) are set to 0.
  TensorMap inverse(const TensorMap& normalized) const;
  ModelInputs apply(const ModelInputs& raw) const;
  ModelInputs inverse(const ModelInputs& normalized) const;
  /// One tensor under `key` (returned unchanged if the key is not listed).
  torch::Tensor apply(const std::string& key, const torch::Tensor& raw) const;
  torch::Tensor inverse(const std::string& key, const torch::Tensor& normalized) const;
};

/// StateNormalizer: ego row 0, neighbour rows 1..; broadcast over time. [B, P, T, 4].
///
/// `per_step` (a dplan option, off in the official model): the future point k (0.1 k s, k = 1
/// .. 80) is normalised as a displacement from the agent's current position, scaled per step:
/// x^ = (x_k - x_now) / (std * s_k), s_k = max(k / 80, 1 / 16), so that the 0.1-s point is
/// measured on a 1.25-m scale instead of the 8-s point's 20 m; cos and sin as official. The
/// current state (index 0 of an 81-point sequence) keeps the official normalisation.
class StateNormalizer {
 public:
  FeatureNorm ego, neighbor;  // 4 columns each: x, y, cos, sin
  bool per_step = false;

  /// metres -> normalized (no zero rows). Official only: per_step needs the current states.
  torch::Tensor apply(const torch::Tensor& x) const;
  /// Futures [B, P, T, 4] (metres, points 0.1 .. 0.1 T s) with the current states [B, P, 4]
  /// in normalized (official) units, as the loss and the solver hold them.
  torch::Tensor apply(const torch::Tensor& future, const torch::Tensor& current_normalized) const;
  /// normalized -> metres. With per_step, x must hold the current state at index 0.
  torch::Tensor inverse(const torch::Tensor& x) const;
  /// [P, 1, 4] mean and std for P agent rows (row 0 ego).
  torch::Tensor mean(std::int64_t agents, const torch::TensorOptions& options) const;
  torch::Tensor std(std::int64_t agents, const torch::TensorOptions& options) const;
  /// [P, T, 2] metres per normalized unit of x and y for P agent rows at sequence index 0 (the
  /// current state) .. T - 1: the std, times s_k at future point k with per_step (what a shift
  /// of the normalized sequence moves each point by).
  torch::Tensor position_scale(std::int64_t agents, std::int64_t t,
                               const torch::TensorOptions& options) const;
  /// [T, 2] the ego row's position_scale at future points 1 .. T.
  torch::Tensor ego_position_scale(std::int64_t t, const torch::TensorOptions& options) const;
};

struct Normalization {
  ObservationNormalizer observation;
  StateNormalizer state;

  /// The values of the official normalization.json (18 Mar 2025) / released args.json.
  static Normalization official();
  /// Reads the normalization.json layout ({"ego": {mean, std}, "neighbor": ..., <input key>:
  /// ...}) or an args.json with "state_normalizer" / "observation_normalizer". Throws
  /// dplan::DataError naming the file and the field.
  static Normalization load(const std::filesystem::path& path);
  static Normalization from_json(const std::string& json, const std::string& origin);
  /// The normalization.json layout.
  std::string to_json() const;
  /// Atomic write.
  void save(const std::filesystem::path& path) const;
  /// Throws dplan::ConfigError: std must be > 0 and finite, mean finite, sizes equal, 4
  /// columns for the state normalizer.
  void validate(const std::string& origin = "") const;
};

bool operator==(const Normalization& a, const Normalization& b);

}  // namespace dplan::model

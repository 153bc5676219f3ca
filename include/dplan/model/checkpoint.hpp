// Weights on disk. Two formats (docs/checkpoint_format.md):
//  * official .npz: one float32 array per official state_dict key (the "module." prefix is
//    stripped on reading), written by tools/export_official_checkpoint.py, optionally with
//    __args_json__ / __normalization_json__ strings;
//  * the dplan checkpoint (.dpt): a zip (.npz layout) with a JSON header __dplan_checkpoint__
//    (format version, model config, normalizer, metadata) and weights/<key>, ema/<key> arrays.
//
//   Checkpoint ck = load_checkpoint("model.dpt");      // CheckpointError on bad files
//   DiffusionPlanner model = ck.make_model();          // the EMA weights when present
//   save_checkpoint(Checkpoint::from_model(model, normalization), "out.dpt");   // atomic
#pragma once

#include <filesystem>
#include <map>
#include <optional>
#include <string>

#include "dplan/core/error.hpp"
#include "dplan/model/config.hpp"
#include "dplan/model/diffusion_planner.hpp"
#include "dplan/model/normalizer.hpp"

namespace dplan::model {

/// A checkpoint or weights file that is corrupt, truncated, or does not match the model.
class CheckpointError : public DataError {
 public:
  using DataError::DataError;
};

/// Official state_dict key -> tensor (CPU, float32), sorted by key.
using StateDict = std::map<std::string, torch::Tensor>;

/// The model's parameters under their official names (detached CPU copies).
StateDict state_dict(const torch::nn::Module& model);
/// Copies `weights` into `model`. Every model key must be present with its shape and finite
/// values, and no other key may be present; otherwise CheckpointError(origin, key, ...) listing
/// the missing / unexpected / mismatched keys. The model is unchanged on error.
void load_state_dict(torch::nn::Module& model, const StateDict& weights, const std::string& origin);

struct OfficialWeights {
  StateDict weights;
  std::optional<std::string> args_json;           ///< the official args.json, if embedded
  std::optional<std::string> normalization_json;  ///< normalization.json layout, if embedded
};

/// Reads an official-key .npz; strips "module." (all keys or none must carry it).
OfficialWeights read_official_npz(const std::filesystem::path& path);
/// Writes official keys (no prefix), float32, plus the optional JSON strings. Atomic.
void write_official_npz(const OfficialWeights& weights, const std::filesystem::path& path);

struct Checkpoint {
  static constexpr int kFormatVersion = 1;

  ModelConfig config;
  Normalization normalization = Normalization::official();
  StateDict weights;
  StateDict ema;                                ///< empty when the file holds no EMA copy
  std::map<std::string, std::string> metadata;  ///< free-form (source, step, ...)

  /// EMA weights when present and `prefer_ema`, else the raw weights.
  const StateDict& inference_weights(bool prefer_ema = true) const;
  /// A model built from `config` with inference_weights() loaded, in eval() mode.
  DiffusionPlanner make_model(bool prefer_ema = true) const;
  /// The model's weights (and an EMA model's, when given).
  static Checkpoint from_model(DiffusionPlanner& model, const Normalization& normalization,
                               DiffusionPlanner* ema = nullptr);
};

/// Atomic write (temporary file + rename); throws dplan::DataError on I/O failure.
void save_checkpoint(const Checkpoint& ck, const std::filesystem::path& path);
/// Throws CheckpointError naming the file and the key: not a zip, truncated, no header, a
/// newer format version, invalid config or normalizer, a missing / unexpected / mis-shaped /
/// non-finite weight.
Checkpoint load_checkpoint(const std::filesystem::path& path);
/// True when `path` is a dplan checkpoint (has the header member); false for other .npz files.
bool is_checkpoint(const std::filesystem::path& path);

/// A dplan checkpoint, or an official .npz (config from its embedded args.json, else
/// `fallback_config`; normalizer from its embedded JSON, else the official values).
Checkpoint load_any_weights(const std::filesystem::path& path,
                            const ModelConfig& fallback_config = ModelConfig{});

}  // namespace dplan::model

// Training samples from a scenario store: the `dplan features build` pipeline. Every selected
// scenario gives one sample per planning step, written as DIR/<scenario>_<step>.npz, plus
// DIR/index.json, the JSON list of file names the official training script reads.
//
//   DatasetOptions opt;  opt.stride_steps = 10;  opt.jobs = 4;
//   DatasetSummary s = build_dataset("train.db", "features/", opt);
#pragma once

#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "dplan/features/feature_config.hpp"
#include "dplan/scenario/scenario.hpp"

namespace dplan::features {

struct DatasetOptions {
  std::optional<std::string> split;  ///< only scenarios of this split
  std::optional<std::size_t> limit;  ///< at most this many scenarios (store order)
  /// Planning steps every `stride_steps` scenario steps (default 10: one sample per second).
  std::size_t stride_steps = 10;
  /// History a planning step needs, seconds (default 2.0 s = the 20 past frames; shorter
  /// histories are padded like the official code pads missing frames).
  double min_history_s = 2.0;
  std::size_t jobs = 1;   ///< worker threads (each opens the store read-only)
  bool compress = false;  ///< deflate members (np.savez_compressed); the official uses np.savez
  bool quiet = false;     ///< no progress line
  FeatureConfig features;

  /// Throws dplan::ConfigError naming the option.
  void validate() const;
};

struct DatasetSummary {
  std::size_t scenarios = 0;          ///< scenarios that gave samples
  std::size_t skipped_scenarios = 0;  ///< too short, or a frame rate the features cannot use
  std::size_t samples = 0;
  std::vector<std::string> files;  ///< index.json's content: file names, in scenario order
  std::vector<std::string> notes;  ///< one line per skipped scenario
  double seconds = 0.0;
};

/// Steps of `scenario` at which a sample can be built: every `stride_steps` from the first step
/// with `min_history_s` of history, as long as future_len frames of future follow, and the ego
/// is valid at the step and over its future. Empty when the scenario is too short; throws
/// dplan::DataError when its dt does not divide the frame step.
std::vector<std::size_t> planning_steps(const scenario::Scenario& sc, const FeatureConfig& cfg,
                                        std::size_t stride_steps, double min_history_s);

/// The file name of one sample: "<safe scenario id>_<step>.npz".
std::string sample_file_name(const std::string& scenario_id, std::size_t step);

/// Builds and writes the samples. Every file is written atomically; on any error the files this
/// call wrote are removed again and no index.json is written, then the error propagates
/// (dplan::DataError for a bad store, scenario or output directory).
DatasetSummary build_dataset(const std::filesystem::path& store,
                             const std::filesystem::path& out_dir, const DatasetOptions& options);

}  // namespace dplan::features

// Training data: samples from a scenario store (features built on the fly by worker threads,
// no preprocessing step) or from a directory of official-layout .npz files, collated into
// batches of raw tensors in a seeded, resumable order.
//
//   auto source = open_sample_source("world.db", "train", options);   // or an NPZ_DIR
//   DataLoader loader(source_factory, order_for_epoch(n, seed, epoch), batch, workers);
//   while (auto batch = loader.next()) augment_and_recenter(*batch, ...);
#pragma once

#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "dplan/features/feature_config.hpp"
#include "dplan/features/feature_sample.hpp"
#include "dplan/train/augmentation.hpp"

namespace dplan::train {

/// Random access to samples. Not thread-safe: every worker opens its own.
class SampleSource {
 public:
  SampleSource() = default;
  SampleSource(const SampleSource&) = delete;
  SampleSource& operator=(const SampleSource&) = delete;
  SampleSource(SampleSource&&) = delete;
  SampleSource& operator=(SampleSource&&) = delete;
  virtual ~SampleSource() = default;
  virtual std::size_t size() const = 0;
  /// Sample `index` with its futures. Throws dplan::DataError for a bad sample.
  virtual features::FeatureSample get(std::size_t index) = 0;
  /// "scenario@step" or the file name, for error messages.
  virtual std::string describe(std::size_t index) const = 0;
};

struct SourceOptions {
  std::string split = "train";    ///< store sources: the split; "" = all scenarios
  std::size_t stride_steps = 5;   ///< store sources: a sample every this many steps
  double min_history_s = 2.0;     ///< store sources: history before a sample's step
  std::size_t max_scenarios = 0;  ///< 0 = all
  features::FeatureConfig features;
};

/// The samples of an .npz directory, in the order the trainer reads them: the files listed in
/// DIR/index.json (relative to DIR; a file listed twice counts twice) or every *.npz, sorted.
/// Throws dplan::DataError naming index.json for a malformed one, or DIR when it has no sample.
std::vector<std::filesystem::path> npz_sample_files(const std::string& dir);

/// Opens `data` as a scenario store (a file) or an .npz directory (index.json or every *.npz,
/// sorted). Returns a factory that makes one independent source per worker (the store's
/// sample list is computed once and shared). Throws dplan::DataError when the data is empty
/// or unreadable.
std::function<std::unique_ptr<SampleSource>()> open_sample_source(const std::string& data,
                                                                  const SourceOptions& options);

/// Stacks samples into a batch of raw tensors under the official keys (CPU, float32; bool for
/// the *_has_speed_limit masks). Futures must be present.
TensorMap collate(const std::vector<features::FeatureSample>& ss);

/// The order of an epoch: a permutation of [0, n) from (seed, epoch), the same on every rank and
/// on resume. `drop_last` batches only.
std::vector<std::size_t> epoch_order(std::size_t n, std::uint64_t seed, std::int64_t epoch);

/// A collated batch and the dataset indices of its samples.
struct Batch {
  TensorMap tensors;
  std::vector<std::size_t> indices;
};

/// Produces batches of `order` (indices of `sources`) in order, `batch` samples each (the last
/// partial batch is dropped, as the official DataLoader's drop_last), `rank`'s share of every
/// global batch when `world_size` > 1. Worker threads build samples ahead; the content does not
/// depend on the number of workers. A bad sample stops the loader with its error.
class DataLoader {
 public:
  DataLoader(std::function<std::unique_ptr<SampleSource>()> factory, std::vector<std::size_t> order,
             std::size_t global_batch, int workers, int rank = 0, int world_size = 1,
             std::size_t first_batch = 0);
  DataLoader(const DataLoader&) = delete;
  DataLoader& operator=(const DataLoader&) = delete;
  DataLoader(DataLoader&&) = delete;
  DataLoader& operator=(DataLoader&&) = delete;
  ~DataLoader();

  std::size_t num_batches() const { return num_batches_; }
  /// The next batch, nullopt at the end of the epoch. Rethrows a worker's error.
  std::optional<Batch> next();

 private:
  void work();

  std::vector<std::size_t> indices_;  // this rank's samples, batch-major
  std::size_t local_batch_;
  std::size_t num_batches_;
  std::size_t next_batch_;
  std::function<std::unique_ptr<SampleSource>()> factory_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<std::optional<features::FeatureSample>> slots_;
  std::size_t claimed_ = 0;   // next sample index a worker takes
  std::size_t consumed_ = 0;  // samples handed out
  std::exception_ptr error_;
  bool stop_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace dplan::train

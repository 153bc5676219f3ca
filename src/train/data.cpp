#include "dplan/train/data.hpp"

#include <torch/torch.h>

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numeric>
#include <random>

#include "dplan/core/error.hpp"
#include "dplan/features/dataset.hpp"
#include "dplan/features/feature_builder.hpp"
#include "dplan/features/feature_input.hpp"
#include "dplan/features/tensors.hpp"
#include "dplan/io/npz.hpp"
#include "dplan/scenario/store.hpp"

namespace dplan::train {

namespace fs = std::filesystem;

namespace {

struct StoreIndex {
  std::string path;
  std::vector<std::pair<std::string, std::size_t>> samples;  // (scenario id, step)
};

class StoreSource final : public SampleSource {
 public:
  StoreSource(std::shared_ptr<const StoreIndex> index, features::FeatureConfig cfg)
      : index_(std::move(index)), cfg_(cfg), store_(scenario::ScenarioStore::open(index_->path)) {}
  std::size_t size() const override { return index_->samples.size(); }
  std::string describe(std::size_t i) const override {
    return index_->path + ":" + index_->samples[i].first + "@" +
           std::to_string(index_->samples[i].second);
  }
  features::FeatureSample get(std::size_t i) override {
    const auto& [id, step] = index_->samples.at(i);
    if (!cached_ || cached_->id != id) cached_ = store_.load(id);
    return features::build_features(
        features::from_scenario(*cached_, step, /*with_future=*/true, cfg_), cfg_);
  }

 private:
  std::shared_ptr<const StoreIndex> index_;
  features::FeatureConfig cfg_;
  scenario::ScenarioStore store_;
  std::optional<scenario::Scenario> cached_;  // consecutive samples often share a scenario
};

class NpzSource final : public SampleSource {
 public:
  explicit NpzSource(std::shared_ptr<const std::vector<fs::path>> files)
      : files_(std::move(files)) {}
  std::size_t size() const override { return files_->size(); }
  std::string describe(std::size_t i) const override { return (*files_)[i].string(); }
  features::FeatureSample get(std::size_t i) override {
    const auto& path = (*files_).at(i);
    auto s = features::from_npz(io::read_npz(path), path.string());
    if (!s.has_future())
      throw DataError(path.string(), "ego_agent_future", "training samples need futures");
    return s;
  }

 private:
  std::shared_ptr<const std::vector<fs::path>> files_;
};

}  // namespace

std::vector<fs::path> npz_sample_files(const std::string& dir) {
  const fs::path p(dir);
  std::vector<fs::path> files;
  if (fs::exists(p / "index.json")) {
    std::ifstream in(p / "index.json");
    nlohmann::json j;
    try {
      in >> j;
    } catch (const std::exception& e) {
      throw DataError((p / "index.json").string(), "", std::string("malformed JSON: ") + e.what());
    }
    if (!j.is_array())
      throw DataError((p / "index.json").string(), "", "expected a JSON list of file names");
    for (const auto& f : j) {
      if (!f.is_string()) throw DataError((p / "index.json").string(), "", "expected file names");
      files.push_back(p / f.get<std::string>());
    }
  } else {
    for (const auto& e : fs::directory_iterator(p)) {
      if (e.path().extension() == ".npz") files.push_back(e.path());
    }
    std::sort(files.begin(), files.end());
  }
  if (files.empty()) throw DataError(dir, "", "the directory holds no .npz samples");
  return files;
}

std::function<std::unique_ptr<SampleSource>()> open_sample_source(const std::string& data,
                                                                  const SourceOptions& opt) {
  opt.features.validate();
  const fs::path p(data);
  std::error_code ec;
  if (!fs::exists(p, ec)) throw DataError(data, "", "no such store or directory");
  if (fs::is_directory(p, ec)) {
    auto files = std::make_shared<std::vector<fs::path>>(npz_sample_files(data));
    return [files] { return std::make_unique<NpzSource>(files); };
  }
  auto index = std::make_shared<StoreIndex>();
  index->path = data;
  {
    const auto store = scenario::ScenarioStore::open(p);
    scenario::StoreFilter f;
    if (!opt.split.empty()) f.split = opt.split;
    if (opt.max_scenarios > 0) f.limit = opt.max_scenarios;
    for (const auto& e : store.list(f)) {
      const scenario::Scenario sc = store.load(e.id);
      for (std::size_t step :
           features::planning_steps(sc, opt.features, opt.stride_steps, opt.min_history_s)) {
        index->samples.emplace_back(e.id, step);
      }
    }
  }
  if (index->samples.empty()) {
    throw DataError(data, "split",
                    "no training samples in split '" + opt.split + "' (scenarios too short?)");
  }
  const auto cfg = opt.features;
  return [index, cfg] { return std::make_unique<StoreSource>(index, cfg); };
}

TensorMap collate(const std::vector<features::FeatureSample>& ss) {
  std::vector<const features::FeatureSample*> ptrs;
  ptrs.reserve(ss.size());
  for (const auto& s : ss) ptrs.push_back(&s);
  return features::stack_samples(ptrs, /*with_futures=*/true);
}

std::vector<std::size_t> epoch_order(std::size_t n, std::uint64_t seed, std::int64_t epoch) {
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  // mt19937_64 with a fixed seed sequence and our own Fisher-Yates: the same order on every
  // platform and standard library (std::shuffle's algorithm is unspecified).
  std::mt19937_64 rng(seed * 1000003ULL + static_cast<std::uint64_t>(epoch));
  for (std::size_t i = n; i > 1; --i) {
    const auto j = static_cast<std::size_t>(rng() % i);
    std::swap(order[i - 1], order[j]);
  }
  return order;
}

DataLoader::DataLoader(std::function<std::unique_ptr<SampleSource>()> factory,
                       std::vector<std::size_t> order, std::size_t global_batch, int workers,
                       int rank, int world_size, std::size_t first_batch)
    : factory_(std::move(factory)) {
  if (global_batch == 0 || world_size < 1 ||
      global_batch % static_cast<std::size_t>(world_size) != 0) {
    throw ConfigError("training", "batch_size",
                      "the global batch must be a positive multiple of the world size");
  }
  local_batch_ = global_batch / static_cast<std::size_t>(world_size);
  num_batches_ = order.size() / global_batch;
  next_batch_ = std::min(first_batch, num_batches_);
  for (std::size_t b = next_batch_; b < num_batches_; ++b) {
    for (std::size_t k = 0; k < local_batch_; ++k) {
      indices_.push_back(
          order[b * global_batch + static_cast<std::size_t>(rank) * local_batch_ + k]);
    }
  }
  slots_.resize(indices_.size());
  const int n = std::max(1, workers);
  for (int i = 0; i < n; ++i) threads_.emplace_back([this] { work(); });
}

DataLoader::~DataLoader() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  for (auto& t : threads_) t.join();
}

void DataLoader::work() {
  std::unique_ptr<SampleSource> source;
  try {
    source = factory_();
  } catch (...) {
    std::lock_guard<std::mutex> lock(mu_);
    if (!error_) error_ = std::current_exception();
    cv_.notify_all();
    return;
  }
  const std::size_t window = 4 * local_batch_ + 8;  // how far ahead workers may run
  for (;;) {
    std::size_t i = 0;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [&] {
        return stop_ || claimed_ >= indices_.size() || claimed_ < consumed_ + window;
      });
      if (stop_ || claimed_ >= indices_.size() || error_) return;
      i = claimed_++;
    }
    std::optional<features::FeatureSample> s;
    std::exception_ptr err;
    try {
      s = source->get(indices_[i]);
    } catch (const DataError&) {
      err = std::current_exception();
    } catch (const std::exception& e) {
      err = std::make_exception_ptr(DataError(source->describe(indices_[i]), "", e.what()));
    }
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (err && !error_) error_ = err;
      slots_[i] = std::move(s);
    }
    cv_.notify_all();
  }
}

std::optional<Batch> DataLoader::next() {
  if (next_batch_ >= num_batches_) return std::nullopt;
  std::vector<features::FeatureSample> batch;
  batch.reserve(local_batch_);
  Batch out;
  {
    std::unique_lock<std::mutex> lock(mu_);
    for (std::size_t k = 0; k < local_batch_; ++k) {
      const std::size_t i = consumed_;
      cv_.wait(lock, [&] { return error_ || slots_[i].has_value(); });
      if (error_) std::rethrow_exception(error_);
      batch.push_back(std::move(*slots_[i]));
      slots_[i].reset();
      out.indices.push_back(indices_[i]);
      ++consumed_;
    }
  }
  cv_.notify_all();
  ++next_batch_;
  out.tensors = collate(batch);
  return out;
}

}  // namespace dplan::train

#include "dplan/model/checkpoint.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <torch/torch.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <nlohmann/json.hpp>
#include <set>
#include <utility>
#include <vector>

#include "dplan/io/npz.hpp"
#include "dplan/model/inputs.hpp"

namespace dplan::model {

namespace {

constexpr const char* kHeaderKey = "__dplan_checkpoint__";
constexpr const char* kFormatName = "dplan-checkpoint";
constexpr const char* kArgsKey = "__args_json__";
constexpr const char* kNormalizationKey = "__normalization_json__";
constexpr const char* kWeightsPrefix = "weights/";
constexpr const char* kEmaPrefix = "ema/";

bool starts_with(const std::string& s, const std::string& prefix) {
  return s.size() >= prefix.size() && s.compare(0, prefix.size(), prefix) == 0;
}

io::NpzArchive read_archive(const std::filesystem::path& path) {
  try {
    return io::read_npz(path);
  } catch (const CheckpointError&) {
    throw;
  } catch (const DataError& e) {
    throw CheckpointError(e.file(), e.field(), e.message());
  }
}

torch::Tensor weight_tensor(const io::NpyArray& a, const std::string& origin,
                            const std::string& key) {
  if (a.dtype != io::NpyDtype::kFloat32 && a.dtype != io::NpyDtype::kFloat64 &&
      a.dtype != io::NpyDtype::kFloat16) {
    throw CheckpointError(origin, key, "expected a floating-point array");
  }
  try {
    return to_tensor(a, origin, key).to(torch::kFloat);
  } catch (const CheckpointError&) {
    throw;
  } catch (const DataError& e) {
    throw CheckpointError(e.file(), e.field(), e.message());
  }
}

std::string list_keys(const std::vector<std::string>& keys) {
  std::string out;
  const std::size_t shown = std::min<std::size_t>(keys.size(), 8);
  for (std::size_t i = 0; i < shown; ++i) out += (i ? ", " : "") + keys[i];
  if (keys.size() > shown) out += fmt::format(", ... ({} in all)", keys.size());
  return out;
}

StateDict collect(const io::NpzArchive& archive, const std::string& prefix,
                  const std::string& origin) {
  StateDict out;
  for (const auto& [name, array] : archive) {
    if (!starts_with(name, prefix)) continue;
    out[name.substr(prefix.size())] = weight_tensor(array, origin, name);
  }
  return out;
}

// 1 + the largest N of the keys `prefix`N.* (0 when there is none).
std::int64_t block_count(const StateDict& weights, const std::string& prefix) {
  std::int64_t n = 0;
  for (const auto& [key, value] : weights) {
    if (!starts_with(key, prefix)) continue;
    std::int64_t i = -1;
    const char* first = key.data() + prefix.size();
    const auto [end, ec] = std::from_chars(first, key.data() + key.size(), i);
    if (ec == std::errc() && end != first && i >= 0 && i < (std::int64_t{1} << 40)) {
      n = std::max(n, i + 1);
    }
  }
  return n;
}

// A config is refused before a scratch model of it is built when it asks for more than the
// weights can hold: a damaged header could otherwise make the reader allocate a model of any
// size (hidden_dim 10^6 is terabytes). The depths may not exceed the blocks the weights have,
// and no size that shapes a weight may exceed the largest weight dimension in the file. A
// config that passes describes a model at most a small multiple of the file's size; the exact
// key and shape check follows.
void check_config_fits(const ModelConfig& c, const StateDict& weights, const std::string& origin,
                       const std::string& prefix) {
  if (weights.empty()) {
    throw CheckpointError(origin, prefix,
                          prefix.empty() ? "no weights" : "no weights (no " + prefix + "* arrays)");
  }
  auto refuse = [&](const char* field, double value, const std::string& reason) {
    throw CheckpointError(origin, std::string("model_config.") + field,
                          fmt::format("{} is more than the weights hold ({})", value, reason));
  };
  const std::int64_t encoder_blocks = block_count(weights, "encoder.encoder.fusion.blocks.");
  const std::int64_t decoder_blocks = block_count(weights, "decoder.decoder.dit.blocks.");
  if (c.encoder_depth > encoder_blocks)
    refuse("encoder_depth", static_cast<double>(c.encoder_depth),
           fmt::format("{} fusion blocks", encoder_blocks));
  if (c.decoder_depth > decoder_blocks)
    refuse("decoder_depth", static_cast<double>(c.decoder_depth),
           fmt::format("{} DiT blocks", decoder_blocks));
  std::int64_t widest = 0;
  for (const auto& [key, value] : weights) {
    for (const auto d : value.sizes()) widest = std::max(widest, d);
  }
  const std::string why = fmt::format("no weight dimension exceeds {}", widest);
  const std::pair<const char*, double> sizes[] = {
      {"hidden_dim", static_cast<double>(c.hidden_dim)},
      {"mlp_ratio",
       std::floor(static_cast<double>(c.hidden_dim) * c.mlp_ratio)},  // mlp_hidden_dim()
      {"mixer_tokens_dim", static_cast<double>(c.mixer_tokens_dim)},
      {"mixer_channels_dim", static_cast<double>(c.mixer_channels_dim)},
      {"route_tokens_dim", static_cast<double>(c.route_tokens_dim)},
      {"route_channels_dim", static_cast<double>(c.route_channels_dim)},
      {"preproj_hidden_dim", static_cast<double>(c.preproj_hidden_dim)},
      {"frequency_embedding_size", static_cast<double>(c.frequency_embedding_size)},
      {"time_len", static_cast<double>(c.time_len)},
      {"lane_len", static_cast<double>(c.lane_len)},
      {"static_objects_state_dim", static_cast<double>(c.static_objects_state_dim)},
      // Products that are one weight dimension: the route tokens, the flattened future.
      {"route_len", static_cast<double>(c.route_num) * static_cast<double>(c.route_len)},
      {"future_len", 4.0 * (static_cast<double>(c.future_len) + 1.0)},
  };
  for (const auto& [field, size] : sizes) {
    if (!(size <= static_cast<double>(widest))) refuse(field, size, why);  // NaN too
  }
}

// Validates `weights` against a model of `config` (by loading them into a scratch model).
void check_weights(const ModelConfig& config, const StateDict& weights, const std::string& origin,
                   const std::string& prefix) {
  check_config_fits(config, weights, origin, prefix);
  DiffusionPlanner scratch(config);
  StateDict renamed;
  for (const auto& [k, v] : weights) renamed[k] = v;
  try {
    load_state_dict(*scratch, renamed, origin);
  } catch (const CheckpointError& e) {
    throw CheckpointError(origin, prefix + e.field(), e.message());
  }
}

Checkpoint parse_checkpoint(const io::NpzArchive& archive, const std::string& origin) {
  const auto& header_array = archive.at(kHeaderKey);
  nlohmann::json header;
  try {
    header = nlohmann::json::parse(header_array.as_string());
  } catch (const std::exception& e) {
    throw CheckpointError(origin, kHeaderKey, fmt::format("unreadable header: {}", e.what()));
  }
  if (!header.is_object() || header.value("format", "") != kFormatName)
    throw CheckpointError(origin, kHeaderKey, "not a dplan checkpoint header");
  const int version = header.value("format_version", -1);
  if (version < 1 || version > Checkpoint::kFormatVersion) {
    throw CheckpointError(origin, "format_version",
                          fmt::format("format version {} (this dplan reads up to {})", version,
                                      Checkpoint::kFormatVersion));
  }
  if (!header.contains("model_config") || !header.contains("normalization"))
    throw CheckpointError(origin, kHeaderKey, "header lacks model_config or normalization");
  Checkpoint ck;
  try {
    ck.config = ModelConfig::from_json(header["model_config"].dump(), origin);
  } catch (const DataError& e) {
    throw CheckpointError(origin, "model_config." + e.field(), e.message());
  }
  try {
    ck.normalization = Normalization::from_json(header["normalization"].dump(), origin);
  } catch (const DataError& e) {
    throw CheckpointError(origin, "normalization." + e.field(), e.message());
  }
  if (header.contains("metadata") && header["metadata"].is_object()) {
    for (const auto& [k, v] : header["metadata"].items())
      ck.metadata[k] = v.is_string() ? v.get<std::string>() : v.dump();
  }
  for (const auto& [name, array] : archive) {
    if (name != kHeaderKey && !starts_with(name, kWeightsPrefix) && !starts_with(name, kEmaPrefix))
      throw CheckpointError(origin, name, "unexpected member in a dplan checkpoint");
  }
  ck.weights = collect(archive, kWeightsPrefix, origin);
  check_weights(ck.config, ck.weights, origin, kWeightsPrefix);
  const bool has_ema = header.value("has_ema", false);
  ck.ema = collect(archive, kEmaPrefix, origin);
  if (has_ema) {
    check_weights(ck.config, ck.ema, origin, kEmaPrefix);
  } else if (!ck.ema.empty()) {
    throw CheckpointError(origin, kEmaPrefix + ck.ema.begin()->first,
                          "EMA weights present but the header says has_ema = false");
  }
  return ck;
}

OfficialWeights parse_official(const io::NpzArchive& archive, const std::string& origin) {
  OfficialWeights out;
  std::size_t prefixed = 0, plain = 0;
  for (const auto& [name, array] : archive) {
    if (starts_with(name, "__")) continue;
    (starts_with(name, "module.") ? prefixed : plain) += 1;
  }
  if (prefixed > 0 && plain > 0) {
    throw CheckpointError(
        origin, "module.",
        fmt::format("{} keys carry the DDP 'module.' prefix and {} do not", prefixed, plain));
  }
  for (const auto& [name, array] : archive) {
    if (name == kArgsKey) {
      out.args_json = array.as_string();
    } else if (name == kNormalizationKey) {
      out.normalization_json = array.as_string();
    } else if (starts_with(name, "__")) {
      continue;  // other metadata (e.g. __source__) is informational
    } else {
      const std::string key = prefixed > 0 ? name.substr(7) : name;
      out.weights[key] = weight_tensor(array, origin, name);
    }
  }
  if (out.weights.empty()) throw CheckpointError(origin, "", "no weight arrays in the file");
  return out;
}

}  // namespace

StateDict state_dict(const torch::nn::Module& model) {
  StateDict out;
  for (const auto& p : model.named_parameters(/*recurse=*/true))
    out[p.key()] = p.value().detach().to(torch::kCPU, torch::kFloat).clone();
  for (const auto& b : model.named_buffers(/*recurse=*/true))
    out[b.key()] = b.value().detach().to(torch::kCPU, torch::kFloat).clone();
  return out;
}

void load_state_dict(torch::nn::Module& model, const StateDict& weights,
                     const std::string& origin) {
  auto params = model.named_parameters(/*recurse=*/true);
  std::vector<std::string> missing, unexpected, mismatched;
  std::set<std::string> known;
  for (const auto& p : params) {
    known.insert(p.key());
    auto it = weights.find(p.key());
    if (it == weights.end()) {
      missing.push_back(p.key());
    } else if (it->second.sizes() != p.value().sizes()) {
      mismatched.push_back(fmt::format("{} [{}] vs model [{}]", p.key(),
                                       fmt::join(it->second.sizes(), ", "),
                                       fmt::join(p.value().sizes(), ", ")));
    }
  }
  for (const auto& [k, v] : weights)
    if (!known.count(k)) unexpected.push_back(k);
  if (!missing.empty() || !unexpected.empty() || !mismatched.empty()) {
    std::string msg;
    std::string first;
    if (!missing.empty()) {
      msg += fmt::format("{} missing key(s): {}", missing.size(), list_keys(missing));
      first = missing.front();
    }
    if (!unexpected.empty()) {
      msg += fmt::format("{}{} unexpected key(s): {}", msg.empty() ? "" : "; ", unexpected.size(),
                         list_keys(unexpected));
      if (first.empty()) first = unexpected.front();
    }
    if (!mismatched.empty()) {
      msg += fmt::format("{}{} shape mismatch(es): {}", msg.empty() ? "" : "; ", mismatched.size(),
                         list_keys(mismatched));
      if (first.empty()) first = mismatched.front().substr(0, mismatched.front().find(' '));
    }
    throw CheckpointError(origin, first, msg);
  }
  for (const auto& [k, v] : weights) {
    if (!torch::isfinite(v).all().item<bool>())
      throw CheckpointError(origin, k, "contains NaN or infinite values");
  }
  torch::NoGradGuard no_grad;
  for (auto& p : params) p.value().copy_(weights.at(p.key()).to(p.value().device()));
}

OfficialWeights read_official_npz(const std::filesystem::path& path) {
  return parse_official(read_archive(path), path.string());
}

void write_official_npz(const OfficialWeights& weights, const std::filesystem::path& path) {
  io::NpzArchive archive;
  for (const auto& [k, v] : weights.weights) archive.emplace(k, to_npy(v.to(torch::kFloat)));
  if (weights.args_json) archive.emplace(kArgsKey, io::NpyArray::from_string(*weights.args_json));
  if (weights.normalization_json) {
    archive.emplace(kNormalizationKey, io::NpyArray::from_string(*weights.normalization_json));
  }
  io::write_npz(archive, path, /*compress=*/false);
}

const StateDict& Checkpoint::inference_weights(bool prefer_ema) const {
  return (prefer_ema && !ema.empty()) ? ema : weights;
}

DiffusionPlanner Checkpoint::make_model(bool prefer_ema) const {
  DiffusionPlanner m(config);
  load_state_dict(*m, inference_weights(prefer_ema), "checkpoint");
  m->eval();
  return m;
}

Checkpoint Checkpoint::from_model(DiffusionPlanner& model, const Normalization& normalization,
                                  DiffusionPlanner* ema) {
  Checkpoint ck;
  ck.config = model->config();
  ck.normalization = normalization;
  ck.weights = state_dict(*model);
  if (ema != nullptr) ck.ema = state_dict(**ema);
  return ck;
}

void save_checkpoint(const Checkpoint& ck, const std::filesystem::path& path) {
  nlohmann::ordered_json header;
  header["format"] = kFormatName;
  header["format_version"] = Checkpoint::kFormatVersion;
  header["model_config"] = nlohmann::ordered_json::parse(ck.config.to_json());
  header["normalization"] = nlohmann::ordered_json::parse(ck.normalization.to_json());
  header["has_ema"] = !ck.ema.empty();
  header["num_weights"] = ck.weights.size();
  nlohmann::ordered_json meta = nlohmann::ordered_json::object();
  for (const auto& [k, v] : ck.metadata) meta[k] = v;
  header["metadata"] = meta;
  io::NpzArchive archive;
  archive.emplace(kHeaderKey, io::NpyArray::from_string(header.dump(2)));
  for (const auto& [k, v] : ck.weights) archive.emplace(kWeightsPrefix + k, to_npy(v));
  for (const auto& [k, v] : ck.ema) archive.emplace(kEmaPrefix + k, to_npy(v));
  io::write_npz(archive, path, /*compress=*/false);
}

Checkpoint load_checkpoint(const std::filesystem::path& path) {
  const auto archive = read_archive(path);
  if (!archive.count(kHeaderKey)) {
    throw CheckpointError(path.string(), kHeaderKey,
                          "not a dplan checkpoint (no header); an official-key .npz is "
                          "converted with `dplan weights import`");
  }
  return parse_checkpoint(archive, path.string());
}

bool is_checkpoint(const std::filesystem::path& path) {
  return read_archive(path).count(kHeaderKey) > 0;
}

Checkpoint load_any_weights(const std::filesystem::path& path, const ModelConfig& fallback) {
  const auto archive = read_archive(path);
  const std::string origin = path.string();
  if (archive.count(kHeaderKey)) return parse_checkpoint(archive, origin);
  auto official = parse_official(archive, origin);
  Checkpoint ck;
  ck.config = fallback;
  if (official.args_json) {
    try {
      ck.config = ModelConfig::from_json(*official.args_json, origin);
    } catch (const DataError& e) {
      throw CheckpointError(origin, std::string(kArgsKey) + "." + e.field(), e.message());
    }
  }
  try {
    if (official.normalization_json) {
      ck.normalization = Normalization::from_json(*official.normalization_json, origin);
    } else if (official.args_json &&
               nlohmann::json::parse(*official.args_json).contains("state_normalizer")) {
      ck.normalization = Normalization::from_json(*official.args_json, origin);
    }
  } catch (const DataError& e) {
    throw CheckpointError(origin, "normalization." + e.field(), e.message());
  }
  check_weights(ck.config, official.weights, origin, "");
  ck.weights = std::move(official.weights);
  ck.metadata["source"] = "official npz: " + origin;
  return ck;
}

}  // namespace dplan::model

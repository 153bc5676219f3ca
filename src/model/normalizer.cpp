#include "dplan/model/normalizer.hpp"

#include <fmt/format.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "dplan/core/atomic_file.hpp"
#include "dplan/core/error.hpp"

namespace dplan::model {

namespace {

torch::Tensor column(const std::vector<double>& v, const torch::Tensor& like) {
  return torch::tensor(std::vector<float>(v.begin(), v.end()),
                       torch::TensorOptions().dtype(torch::kFloat).device(like.device()))
      .to(like.scalar_type());
}

void check_width(const std::string& key, const FeatureNorm& f, const torch::Tensor& t) {
  TORCH_CHECK(t.dim() >= 1 && t.size(-1) == static_cast<std::int64_t>(f.mean.size()),
              "normalizer '", key, "': last dimension ", t.dim() ? t.size(-1) : 0, ", expected ",
              f.mean.size());
}

// Rows (last dimension) whose values are all exactly 0: [..., 1] bool.
torch::Tensor zero_rows(const torch::Tensor& t) { return t.ne(0).any(-1, true).logical_not(); }

FeatureNorm parse_feature(const nlohmann::json& j, const std::string& origin,
                          const std::string& field) {
  if (!j.is_object() || !j.contains("mean") || !j.contains("std"))
    throw DataError(origin, field, "expected an object with 'mean' and 'std'");
  // args.json stores the state normalizer as nested lists ([[[10, 0, 0, 0]], ...]); a flat list
  // per feature is what normalization.json has.
  auto flat = [&](const nlohmann::json& v, const char* name) {
    std::vector<double> out;
    std::function<void(const nlohmann::json&)> walk = [&](const nlohmann::json& x) {
      if (x.is_array()) {
        for (const auto& e : x) walk(e);
      } else if (x.is_number()) {
        out.push_back(x.get<double>());
      } else {
        throw DataError(origin, field + "." + name, "expected numbers");
      }
    };
    walk(v);
    return out;
  };
  FeatureNorm f{flat(j["mean"], "mean"), flat(j["std"], "std")};
  if (f.mean.size() != f.std.size())
    throw DataError(origin, field,
                    fmt::format("{} means but {} stds", f.mean.size(), f.std.size()));
  return f;
}

nlohmann::ordered_json feature_json(const FeatureNorm& f) {
  nlohmann::ordered_json j;
  j["mean"] = f.mean;
  j["std"] = f.std;
  return j;
}

}  // namespace

// ---- observation ---------------------------------------------------------------------------

torch::Tensor ObservationNormalizer::apply(const std::string& key, const torch::Tensor& raw) const {
  auto it = features.find(key);
  if (it == features.end() || !raw.defined()) return raw;
  check_width(key, it->second, raw);
  auto out = (raw - column(it->second.mean, raw)) / column(it->second.std, raw);
  return out.masked_fill(zero_rows(raw), 0.0);
}

torch::Tensor ObservationNormalizer::inverse(const std::string& key,
                                             const torch::Tensor& normalized) const {
  auto it = features.find(key);
  if (it == features.end() || !normalized.defined()) return normalized;
  check_width(key, it->second, normalized);
  auto out = normalized * column(it->second.std, normalized) + column(it->second.mean, normalized);
  return out.masked_fill(zero_rows(normalized), 0.0);
}

TensorMap ObservationNormalizer::apply(const TensorMap& raw) const {
  TensorMap out = raw;
  for (auto& [key, t] : out) t = apply(key, t);
  return out;
}

TensorMap ObservationNormalizer::inverse(const TensorMap& normalized) const {
  TensorMap out = normalized;
  for (auto& [key, t] : out) t = inverse(key, t);
  return out;
}

ModelInputs ObservationNormalizer::apply(const ModelInputs& raw) const {
  return ModelInputs::from_map(apply(raw.to_map()));
}

ModelInputs ObservationNormalizer::inverse(const ModelInputs& normalized) const {
  return ModelInputs::from_map(inverse(normalized.to_map()));
}

// ---- state -------------------------------------------------------------------------------------

torch::Tensor StateNormalizer::mean(std::int64_t agents, const torch::TensorOptions& o) const {
  auto e =
      torch::tensor(std::vector<float>(ego.mean.begin(), ego.mean.end()), o.dtype(torch::kFloat));
  auto n = torch::tensor(std::vector<float>(neighbor.mean.begin(), neighbor.mean.end()),
                         o.dtype(torch::kFloat));
  return torch::cat({e.view({1, 1, 4}), n.view({1, 1, 4}).expand({agents - 1, 1, 4})}, 0)
      .to(o.dtype());
}

torch::Tensor StateNormalizer::std(std::int64_t agents, const torch::TensorOptions& o) const {
  auto e =
      torch::tensor(std::vector<float>(ego.std.begin(), ego.std.end()), o.dtype(torch::kFloat));
  auto n = torch::tensor(std::vector<float>(neighbor.std.begin(), neighbor.std.end()),
                         o.dtype(torch::kFloat));
  return torch::cat({e.view({1, 1, 4}), n.view({1, 1, 4}).expand({agents - 1, 1, 4})}, 0)
      .to(o.dtype());
}

namespace {

// Per-step scale of the positions (x, y columns; cos and sin keep 1) for future points
// k = first .. first + T - 1: [1, 1, T, 4].
torch::Tensor step_scale(std::int64_t first, std::int64_t t, const torch::TensorOptions& o) {
  auto k = torch::arange(first, first + t, o.dtype(torch::kFloat));
  auto s = (k / 80.0).clamp_min(1.0 / 16.0).view({1, 1, t, 1});
  auto ones = torch::ones({1, 1, t, 2}, o.dtype(torch::kFloat));
  return torch::cat({s.expand({1, 1, t, 2}), ones}, -1).to(o.dtype());
}

}  // namespace

torch::Tensor StateNormalizer::position_scale(std::int64_t agents, std::int64_t t,
                                              const torch::TensorOptions& o) const {
  const auto sd = std(agents, o).slice(-1, 0, 2);  // [P, 1, 2]
  if (!per_step || t < 2) return sd.expand({agents, t, 2});
  const auto future = sd * step_scale(1, t - 1, o)[0].slice(-1, 0, 2);  // [P, T - 1, 2]
  return torch::cat({sd, future}, 1);
}

torch::Tensor StateNormalizer::ego_position_scale(std::int64_t t,
                                                  const torch::TensorOptions& o) const {
  return position_scale(1, t + 1, o)[0].slice(0, 1);
}

torch::Tensor StateNormalizer::apply(const torch::Tensor& x) const {
  TORCH_CHECK(x.dim() == 4 && x.size(3) == 4, "StateNormalizer: expected [B, P, T, 4], got ",
              x.sizes());
  TORCH_CHECK(!per_step, "StateNormalizer: per-step normalisation needs the current states");
  const auto p = x.size(1);
  return (x - mean(p, x.options())) / std(p, x.options());
}

torch::Tensor StateNormalizer::apply(const torch::Tensor& future,
                                     const torch::Tensor& current_normalized) const {
  TORCH_CHECK(future.dim() == 4 && future.size(3) == 4,
              "StateNormalizer: expected [B, P, T, 4], got ", future.sizes());
  const auto p = future.size(1);
  if (!per_step) return (future - mean(p, future.options())) / std(p, future.options());
  TORCH_CHECK(current_normalized.dim() == 3 && current_normalized.size(1) == p,
              "StateNormalizer: current states must be [B, P, 4], got ",
              current_normalized.sizes());
  const auto m = mean(p, future.options());
  const auto sd = std(p, future.options());
  // The current position in metres (x, y; cos and sin are not displaced).
  auto now = (current_normalized.unsqueeze(2) * sd + m);
  now = torch::cat({now.slice(-1, 0, 2), torch::zeros_like(now.slice(-1, 2))}, -1);
  const auto centre = torch::cat({torch::zeros_like(m.slice(-1, 0, 2)), m.slice(-1, 2)}, -1);
  return (future - now - centre) / (sd * step_scale(1, future.size(2), future.options()));
}

torch::Tensor StateNormalizer::inverse(const torch::Tensor& x) const {
  TORCH_CHECK(x.dim() == 4 && x.size(3) == 4, "StateNormalizer: expected [B, P, T, 4], got ",
              x.sizes());
  const auto p = x.size(1);
  if (!per_step) return x * std(p, x.options()) + mean(p, x.options());
  TORCH_CHECK(x.size(2) >= 2, "StateNormalizer: per-step inverse needs the current state first");
  const auto m = mean(p, x.options());
  const auto sd = std(p, x.options());
  auto now_full = x.slice(2, 0, 1) * sd + m;  // [B, P, 1, 4] metres
  auto now = torch::cat({now_full.slice(-1, 0, 2), torch::zeros_like(now_full.slice(-1, 2))}, -1);
  const auto centre = torch::cat({torch::zeros_like(m.slice(-1, 0, 2)), m.slice(-1, 2)}, -1);
  auto fut = x.slice(2, 1) * (sd * step_scale(1, x.size(2) - 1, x.options())) + now + centre;
  return torch::cat({now_full, fut}, 2);
}

// ---- JSON --------------------------------------------------------------------------------------

Normalization Normalization::official() {
  Normalization n;
  n.state.ego = {{10, 0, 0, 0}, {20, 20, 1, 1}};
  n.state.neighbor = {{10, 0, 0, 0}, {20, 20, 1, 1}};
  auto& f = n.observation.features;
  f["ego_current_state"] = {{10, 0, 0, 0, 0, 0, 0, 0, 0, 0}, {20, 20, 1, 1, 20, 20, 20, 20, 1, 1}};
  f["neighbor_agents_past"] = {{10, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0},
                               {20, 20, 1, 1, 20, 20, 20, 20, 1, 1, 1}};
  f["static_objects"] = {{10, 0, 0, 0, 0, 0, 0, 0, 0, 0}, {20, 20, 1, 1, 20, 20, 1, 1, 1, 1}};
  f["lanes"] = {{10, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0},
                {20, 20, 20, 20, 20, 20, 20, 20, 1, 1, 1, 1}};
  f["lanes_speed_limit"] = {{0}, {20}};
  f["route_lanes"] = {{10, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0},
                      {20, 20, 20, 20, 20, 20, 20, 20, 1, 1, 1, 1}};
  f["route_lanes_speed_limit"] = {{0}, {20}};
  return n;
}

Normalization Normalization::from_json(const std::string& json, const std::string& origin) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(json);
  } catch (const nlohmann::json::exception& e) {
    throw DataError(origin, "", fmt::format("invalid JSON: {}", e.what()));
  }
  if (!j.is_object()) throw DataError(origin, "", "expected a JSON object");
  Normalization n;
  if (j.contains("state_normalizer") || j.contains("observation_normalizer")) {
    // args.json: state_normalizer {mean [[[...]] x 11], std}, observation_normalizer {key: ...}.
    if (!j.contains("state_normalizer") || !j.contains("observation_normalizer"))
      throw DataError(origin, "state_normalizer", "args.json needs both normalizers");
    auto state = parse_feature(j["state_normalizer"], origin, "state_normalizer");
    if (state.mean.size() % 4 != 0 || state.mean.size() < 8)
      throw DataError(origin, "state_normalizer",
                      fmt::format("{} values, expected 4 per agent", state.mean.size()));
    n.state.ego = {{state.mean.begin(), state.mean.begin() + 4},
                   {state.std.begin(), state.std.begin() + 4}};
    n.state.neighbor = {{state.mean.begin() + 4, state.mean.begin() + 8},
                        {state.std.begin() + 4, state.std.begin() + 8}};
    for (std::size_t i = 4; i < state.mean.size(); ++i) {
      if (state.mean[i] != state.mean[4 + i % 4] || state.std[i] != state.std[4 + i % 4])
        throw DataError(origin, "state_normalizer", "neighbour rows differ from each other");
    }
    const auto& obs = j["observation_normalizer"];
    if (!obs.is_object()) throw DataError(origin, "observation_normalizer", "expected an object");
    for (const auto& [key, v] : obs.items())
      n.observation.features[key] = parse_feature(v, origin, "observation_normalizer." + key);
  } else {
    if (!j.contains("ego") || !j.contains("neighbor"))
      throw DataError(origin, "ego", "normalization.json needs 'ego' and 'neighbor'");
    if (j.contains("state_per_step")) {
      if (!j["state_per_step"].is_boolean())
        throw DataError(origin, "state_per_step", "expected true or false");
      n.state.per_step = j["state_per_step"].get<bool>();
    }
    for (const auto& [key, v] : j.items()) {
      if (key == "state_per_step") continue;
      auto f = parse_feature(v, origin, key);
      if (key == "state_per_step") continue;
      if (key == "ego") {
        n.state.ego = f;
      } else if (key == "neighbor") {
        n.state.neighbor = f;
      } else {
        n.observation.features[key] = f;
      }
    }
  }
  n.validate(origin);
  return n;
}

Normalization Normalization::load(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DataError(path.string(), "", "cannot open the normalization file");
  std::stringstream ss;
  ss << in.rdbuf();
  return from_json(ss.str(), path.string());
}

std::string Normalization::to_json() const {
  nlohmann::ordered_json j;
  j["ego"] = feature_json(state.ego);
  j["neighbor"] = feature_json(state.neighbor);
  for (const auto& [key, f] : observation.features) j[key] = feature_json(f);
  if (state.per_step) j["state_per_step"] = true;
  return j.dump(4) + "\n";
}

void Normalization::save(const std::filesystem::path& path) const {
  write_file_atomic(path, to_json());
}

void Normalization::validate(const std::string& origin) const {
  auto check = [&](const std::string& field, const FeatureNorm& f, std::size_t width) {
    if (f.mean.size() != f.std.size())
      throw ConfigError(origin, field, "mean and std differ in length");
    if (width > 0 && f.mean.size() != width)
      throw ConfigError(origin, field,
                        fmt::format("{} columns, expected {}", f.mean.size(), width));
    if (f.mean.empty()) throw ConfigError(origin, field, "no columns");
    for (std::size_t i = 0; i < f.mean.size(); ++i) {
      if (!std::isfinite(f.mean[i]))
        throw ConfigError(origin, fmt::format("{}.mean[{}]", field, i), "not finite");
      if (!std::isfinite(f.std[i]) || f.std[i] <= 0)
        throw ConfigError(origin, fmt::format("{}.std[{}]", field, i), "must be positive");
    }
  };
  check("ego", state.ego, 4);
  check("neighbor", state.neighbor, 4);
  static const std::map<std::string, std::size_t> widths = {
      {"ego_current_state", 10},     {"neighbor_agents_past", 11},
      {"static_objects", 10},        {"lanes", 12},
      {"lanes_speed_limit", 1},      {"route_lanes", 12},
      {"route_lanes_speed_limit", 1}};
  for (const auto& [key, f] : observation.features) {
    auto w = widths.find(key);
    check(key, f, w == widths.end() ? 0 : w->second);
  }
}

bool operator==(const Normalization& a, const Normalization& b) {
  auto eq = [](const FeatureNorm& x, const FeatureNorm& y) {
    return x.mean == y.mean && x.std == y.std;
  };
  if (!eq(a.state.ego, b.state.ego) || !eq(a.state.neighbor, b.state.neighbor)) return false;
  if (a.observation.features.size() != b.observation.features.size()) return false;
  return std::all_of(a.observation.features.begin(), a.observation.features.end(),
                     [&](const auto& kv) {
                       auto it = b.observation.features.find(kv.first);
                       return it != b.observation.features.end() && eq(kv.second, it->second);
                     });
}

}  // namespace dplan::model

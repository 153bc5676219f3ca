#include "dplan/model/config.hpp"

#include <fmt/format.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "dplan/core/error.hpp"

namespace dplan::model {

namespace {

// One table of (name, member) so that JSON, equality and to_string never drift apart.
template <typename F>
void for_each_int(ModelConfig& c, F&& f) {
  f("hidden_dim", c.hidden_dim);
  f("num_heads", c.num_heads);
  f("encoder_depth", c.encoder_depth);
  f("decoder_depth", c.decoder_depth);
  f("agent_num", c.agent_num);
  f("time_len", c.time_len);
  f("agent_state_dim", c.agent_state_dim);
  f("static_objects_num", c.static_objects_num);
  f("static_objects_state_dim", c.static_objects_state_dim);
  f("lane_num", c.lane_num);
  f("lane_len", c.lane_len);
  f("lane_state_dim", c.lane_state_dim);
  f("route_num", c.route_num);
  f("route_len", c.route_len);
  f("route_state_dim", c.route_state_dim);
  f("future_len", c.future_len);
  f("predicted_neighbor_num", c.predicted_neighbor_num);
  f("mixer_tokens_dim", c.mixer_tokens_dim);
  f("mixer_channels_dim", c.mixer_channels_dim);
  f("route_tokens_dim", c.route_tokens_dim);
  f("route_channels_dim", c.route_channels_dim);
  f("preproj_hidden_dim", c.preproj_hidden_dim);
  f("frequency_embedding_size", c.frequency_embedding_size);
}

template <typename F>
void for_each_double(ModelConfig& c, F&& f) {
  f("encoder_drop_path_rate", c.encoder_drop_path_rate);
  f("decoder_drop_path_rate", c.decoder_drop_path_rate);
  f("mlp_ratio", c.mlp_ratio);
}

// dplan's extensions of the official model: off by default, written only when on (so that an
// official config's JSON stays exactly the official args.json).
template <typename F>
void for_each_bool(ModelConfig& c, F&& f) {
  f("ego_state_input", c.ego_state_input);
  f("route_tokens", c.route_tokens);
}

}  // namespace

ModelConfig ModelConfig::named(const std::string& name) {
  ModelConfig c;
  if (name == "paper") return c;
  if (name == "small") {
    // About a third of the paper model's width: trains on a CPU in hours, not days.
    c.name = "small";
    c.hidden_dim = 128;
    c.num_heads = 4;
    c.encoder_depth = 2;
    c.decoder_depth = 2;
    c.mixer_tokens_dim = 32;
    c.mixer_channels_dim = 64;
    c.route_tokens_dim = 16;
    c.route_channels_dim = 32;
    c.preproj_hidden_dim = 256;
    return c;
  }
  if (name == "tiny") {
    // Smoke tests and the golden files (tests/golden/make_golden.py uses exactly this).
    c.name = "tiny";
    c.hidden_dim = 32;
    c.num_heads = 2;
    c.encoder_depth = 2;
    c.decoder_depth = 2;
    c.mixer_tokens_dim = 16;
    c.mixer_channels_dim = 32;
    c.route_tokens_dim = 8;
    c.route_channels_dim = 16;
    c.preproj_hidden_dim = 64;
    return c;
  }
  throw ConfigError("", "model.config",
                    fmt::format("unknown model config '{}' (known: paper, small, tiny)", name));
}

std::vector<std::string> ModelConfig::names() { return {"paper", "small", "tiny"}; }

void ModelConfig::validate() const {
  auto fail = [](const char* field, const std::string& msg) {
    throw ConfigError("", std::string("model.") + field, msg);
  };
  ModelConfig copy = *this;
  for_each_int(copy, [&](const char* key, std::int64_t v) {
    if (v <= 0) fail(key, fmt::format("must be positive, got {}", v));
  });
  if (hidden_dim % num_heads != 0)
    fail("num_heads",
         fmt::format("hidden_dim {} is not divisible by num_heads {}", hidden_dim, num_heads));
  // Written so that NaN fails too.
  if (!(encoder_drop_path_rate >= 0 && encoder_drop_path_rate < 1))
    fail("encoder_drop_path_rate", "must be in [0, 1)");
  if (!(decoder_drop_path_rate >= 0 && decoder_drop_path_rate < 1))
    fail("decoder_drop_path_rate", "must be in [0, 1)");
  if (!(std::isfinite(mlp_ratio) && mlp_ratio > 0))
    fail("mlp_ratio", "must be finite and positive");
  if (frequency_embedding_size % 2 != 0) fail("frequency_embedding_size", "must be even");
  if (agent_state_dim != 11)
    fail("agent_state_dim", "the neighbour encoder reads 8 features + a 3-way type: must be 11");
  if (lane_state_dim != 12 || route_state_dim != 12)
    fail("lane_state_dim", "lanes carry 8 geometry features + a 4-way traffic light: must be 12");
  if (static_objects_state_dim < 7)
    fail("static_objects_state_dim", "needs at least x, y, cos, sin, w, l + a type");
  if (predicted_neighbor_num > agent_num) fail("predicted_neighbor_num", "cannot exceed agent_num");
  if (lane_len < 1) fail("lane_len", "must be positive");
}

std::string ModelConfig::to_string() const {
  std::string out = fmt::format("ModelConfig '{}':", name);
  ModelConfig copy = *this;
  for_each_int(copy,
               [&](const char* key, std::int64_t v) { out += fmt::format(" {}={}", key, v); });
  for_each_double(copy, [&](const char* key, double v) { out += fmt::format(" {}={}", key, v); });
  for_each_bool(copy, [&](const char* key, bool v) {
    if (v) out += fmt::format(" {}=true", key);
  });
  return out;
}

std::string ModelConfig::to_json() const {
  nlohmann::ordered_json j;
  j["name"] = name;
  ModelConfig copy = *this;
  for_each_int(copy, [&](const char* key, std::int64_t v) { j[key] = v; });
  for_each_double(copy, [&](const char* key, double v) { j[key] = v; });
  for_each_bool(copy, [&](const char* key, bool v) {
    if (v) j[key] = true;
  });
  j["diffusion_model_type"] = "x_start";
  return j.dump(2);
}

ModelConfig ModelConfig::from_json(const std::string& json, const std::string& origin) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(json);
  } catch (const nlohmann::json::exception& e) {
    throw ConfigError(origin, "model config", fmt::format("invalid JSON: {}", e.what()));
  }
  if (!j.is_object()) throw ConfigError(origin, "model config", "expected a JSON object");
  ModelConfig c;
  c.name = "custom";
  if (j.contains("name") && j["name"].is_string()) c.name = j["name"].get<std::string>();
  for_each_int(c, [&](const char* key, std::int64_t& v) {
    if (!j.contains(key)) return;
    if (!j[key].is_number_integer()) throw ConfigError(origin, key, "expected an integer");
    v = j[key].get<std::int64_t>();
  });
  for_each_double(c, [&](const char* key, double& v) {
    if (!j.contains(key)) return;
    if (!j[key].is_number()) throw ConfigError(origin, key, "expected a number");
    v = j[key].get<double>();
  });
  for_each_bool(c, [&](const char* key, bool& v) {
    if (!j.contains(key)) return;
    if (!j[key].is_boolean()) throw ConfigError(origin, key, "expected true or false");
    v = j[key].get<bool>();
  });
  // An official args.json has no name: call it by the named config it equals, if any.
  if (!j.contains("name")) {
    for (const auto& known : names()) {
      if (c == named(known)) c.name = known;
    }
  }
  if (j.contains("diffusion_model_type") && j["diffusion_model_type"] != "x_start")
    throw ConfigError(origin, "diffusion_model_type",
                      "only 'x_start' is supported (the official 'score' mode does not train)");
  try {
    c.validate();
  } catch (const ConfigError& e) {
    // Name the key as it is spelled in this file ("hidden_dim", not "model.hidden_dim").
    std::string field = e.field();
    if (field.rfind("model.", 0) == 0) field = field.substr(6);
    throw ConfigError(origin, field, e.message());
  }
  return c;
}

bool operator==(const ModelConfig& a, const ModelConfig& b) {
  ModelConfig x = a, y = b;
  std::vector<std::int64_t> xi, yi;
  std::vector<double> xd, yd;
  std::vector<bool> xb, yb;
  for_each_int(x, [&](const char*, std::int64_t v) { xi.push_back(v); });
  for_each_int(y, [&](const char*, std::int64_t v) { yi.push_back(v); });
  for_each_double(x, [&](const char*, double v) { xd.push_back(v); });
  for_each_double(y, [&](const char*, double v) { yd.push_back(v); });
  for_each_bool(x, [&](const char*, bool v) { xb.push_back(v); });
  for_each_bool(y, [&](const char*, bool v) { yb.push_back(v); });
  return xi == yi && xd == yd && xb == yb;
}

}  // namespace dplan::model

#include "dplan/train/config.hpp"

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "dplan/core/error.hpp"

namespace dplan::train {

void AugmentationConfig::validate() const {
  if (!(probability >= 0.0 && probability <= 1.0))
    throw Error("AugmentationConfig: probability must be in [0, 1]");
  for (std::size_t i = 0; i < low.size(); ++i) {
    if (!(low[i] <= high[i])) throw Error("AugmentationConfig: low must not exceed high");
  }
  if (!(wheelbase_m > 0.0)) throw Error("AugmentationConfig: wheelbase_m must be > 0");
}

using nlohmann::json;

TrainConfig TrainConfig::named(const std::string& name) {
  TrainConfig c;
  c.name = name;
  if (name == "paper") {
    // The official run: the paper model, batch 2048 (256 x 8 GPUs), 500 epochs.
    c.model = "paper";
    c.batch_size = 2048;
    c.epochs = 500;
    c.checkpoint_every = 2000;
  } else if (name == "cpu") {
    // What fits hours of a few CPU cores: the small model, batch 64.
    c.model = "small";
    c.batch_size = 64;
    c.epochs = 30;
  } else if (name == "tiny") {
    // Seconds: tests and smoke runs.
    c.model = "tiny";
    c.batch_size = 8;
    c.epochs = 2;
    c.warmup_epochs = 1;
    c.max_val_samples = 16;
    c.checkpoint_every = 20;
    c.log_every = 1;
    c.workers = 1;
  } else {
    std::string known;
    for (const auto& n : names()) known += (known.empty() ? "" : ", ") + n;
    throw ConfigError("training config", "name",
                      "unknown config '" + name + "' (known: " + known + ", or a .json file)");
  }
  return c;
}

std::vector<std::string> TrainConfig::names() { return {"paper", "cpu", "tiny"}; }

std::string TrainConfig::to_json() const {
  json j;
  j["name"] = name;
  j["data"] = data;
  j["split"] = split;
  j["val_data"] = val_data;
  j["val_split"] = val_split;
  j["stride_steps"] = stride_steps;
  j["max_scenarios"] = max_scenarios;
  j["max_val_samples"] = max_val_samples;
  if (!init_weights.empty()) j["init_weights"] = init_weights;
  if (output_normalization != "official") j["output_normalization"] = output_normalization;
  j["workers"] = workers;
  j["model"] = model;
  j["dropout"] = dropout;
  j["predicted_neighbors"] = predicted_neighbors;
  j["ego_state_input"] = ego_state_input;
  if (route_tokens) j["route_tokens"] = true;
  j["epochs"] = epochs;
  j["max_steps"] = max_steps;
  j["batch_size"] = batch_size;
  j["lr"] = lr;
  j["weight_decay"] = weight_decay;
  if (extension_lr_scale != 1.0) j["extension_lr_scale"] = extension_lr_scale;
  j["warmup_epochs"] = warmup_epochs;
  j["grad_clip"] = grad_clip;
  j["ema"] = ema;
  j["ema_decay"] = ema_decay;
  j["alpha_planning"] = alpha_planning;
  j["augmentation"] = {{"enabled", augmentation.enabled},
                       {"interpolate", augmentation.interpolate},
                       {"probability", augmentation.probability},
                       {"min_speed_mps", augmentation.min_speed_mps},
                       {"low", augmentation.low},
                       {"high", augmentation.high},
                       {"yaw_rate_clip", augmentation.yaw_rate_clip},
                       {"wheelbase_m", augmentation.wheelbase_m}};
  j["seed"] = seed;
  j["device"] = device;
  j["threads"] = threads;
  j["checkpoint_every"] = checkpoint_every;
  j["log_every"] = log_every;
  return j.dump(2);
}

TrainConfig TrainConfig::from_json(const std::string& text, const std::string& origin) {
  json j;
  try {
    j = json::parse(text);
  } catch (const std::exception& e) {
    throw ConfigError(origin, "", std::string("malformed JSON: ") + e.what());
  }
  if (!j.is_object()) throw ConfigError(origin, "", "expected a JSON object");
  TrainConfig c;
  auto get = [&](const json& obj, const char* key, auto& field, const std::string& prefix = "") {
    if (!obj.contains(key)) return;
    try {
      obj.at(key).get_to(field);
    } catch (const std::exception& e) {
      throw ConfigError(origin, prefix + key, std::string("wrong type: ") + e.what());
    }
  };
  static const std::vector<std::string> known{"name",
                                              "data",
                                              "split",
                                              "val_data",
                                              "val_split",
                                              "stride_steps",
                                              "max_scenarios",
                                              "max_val_samples",
                                              "init_weights",
                                              "output_normalization",
                                              "workers",
                                              "model",
                                              "dropout",
                                              "predicted_neighbors",
                                              "ego_state_input",
                                              "route_tokens",
                                              "epochs",
                                              "max_steps",
                                              "batch_size",
                                              "lr",
                                              "weight_decay",
                                              "extension_lr_scale",
                                              "warmup_epochs",
                                              "grad_clip",
                                              "ema",
                                              "ema_decay",
                                              "alpha_planning",
                                              "augmentation",
                                              "seed",
                                              "device",
                                              "threads",
                                              "checkpoint_every",
                                              "log_every"};
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (std::find(known.begin(), known.end(), it.key()) == known.end()) {
      throw ConfigError(origin, it.key(), "unknown key");
    }
  }
  get(j, "name", c.name);
  get(j, "data", c.data);
  get(j, "split", c.split);
  get(j, "val_data", c.val_data);
  get(j, "val_split", c.val_split);
  get(j, "stride_steps", c.stride_steps);
  get(j, "max_scenarios", c.max_scenarios);
  get(j, "max_val_samples", c.max_val_samples);
  get(j, "init_weights", c.init_weights);
  get(j, "output_normalization", c.output_normalization);
  get(j, "workers", c.workers);
  get(j, "model", c.model);
  get(j, "dropout", c.dropout);
  get(j, "predicted_neighbors", c.predicted_neighbors);
  get(j, "ego_state_input", c.ego_state_input);
  get(j, "route_tokens", c.route_tokens);
  get(j, "epochs", c.epochs);
  get(j, "max_steps", c.max_steps);
  get(j, "batch_size", c.batch_size);
  get(j, "lr", c.lr);
  get(j, "weight_decay", c.weight_decay);
  get(j, "extension_lr_scale", c.extension_lr_scale);
  get(j, "warmup_epochs", c.warmup_epochs);
  get(j, "grad_clip", c.grad_clip);
  get(j, "ema", c.ema);
  get(j, "ema_decay", c.ema_decay);
  get(j, "alpha_planning", c.alpha_planning);
  if (j.contains("augmentation")) {
    const json& a = j.at("augmentation");
    if (!a.is_object()) throw ConfigError(origin, "augmentation", "expected an object");
    get(a, "enabled", c.augmentation.enabled, "augmentation.");
    get(a, "interpolate", c.augmentation.interpolate, "augmentation.");
    get(a, "probability", c.augmentation.probability, "augmentation.");
    get(a, "min_speed_mps", c.augmentation.min_speed_mps, "augmentation.");
    get(a, "low", c.augmentation.low, "augmentation.");
    get(a, "high", c.augmentation.high, "augmentation.");
    get(a, "yaw_rate_clip", c.augmentation.yaw_rate_clip, "augmentation.");
    get(a, "wheelbase_m", c.augmentation.wheelbase_m, "augmentation.");
  }
  get(j, "seed", c.seed);
  get(j, "device", c.device);
  get(j, "threads", c.threads);
  get(j, "checkpoint_every", c.checkpoint_every);
  get(j, "log_every", c.log_every);
  return c;
}

TrainConfig TrainConfig::load(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError(path, "", "cannot open the training config");
  std::ostringstream ss;
  ss << in.rdbuf();
  return from_json(ss.str(), path);
}

void TrainConfig::validate() const {
  const std::string o = "training config '" + name + "'";
  if (batch_size < 1) throw ConfigError(o, "batch_size", "must be >= 1");
  if (output_normalization != "official" && output_normalization != "per-step")
    throw ConfigError(o, "output_normalization",
                      "'" + output_normalization + "' is not official or per-step");
  if (epochs < 1) throw ConfigError(o, "epochs", "must be >= 1");
  if (max_steps < 0) throw ConfigError(o, "max_steps", "must be >= 0");
  if (!(lr > 0.0)) throw ConfigError(o, "lr", "must be > 0");
  if (!(weight_decay >= 0.0)) throw ConfigError(o, "weight_decay", "must be >= 0");
  if (!(extension_lr_scale > 0.0)) throw ConfigError(o, "extension_lr_scale", "must be > 0");
  if (warmup_epochs < 0) throw ConfigError(o, "warmup_epochs", "must be >= 0");
  if (!(grad_clip >= 0.0)) throw ConfigError(o, "grad_clip", "must be >= 0");
  if (!(ema_decay >= 0.0 && ema_decay < 1.0))
    throw ConfigError(o, "ema_decay", "must be in [0, 1)");
  if (predicted_neighbors < 0) throw ConfigError(o, "predicted_neighbors", "must be >= 0");
  if (workers < 1) throw ConfigError(o, "workers", "must be >= 1");
  if (threads < 1) throw ConfigError(o, "threads", "must be >= 1");
  if (stride_steps < 1) throw ConfigError(o, "stride_steps", "must be >= 1");
  if (checkpoint_every < 1 || log_every < 1)
    throw ConfigError(o, "checkpoint_every", "must be >= 1");
  if (device != "cpu" && device.rfind("cuda", 0) != 0)
    throw ConfigError(o, "device", "expected cpu or cuda[:N]");
  if (data.empty()) throw ConfigError(o, "data", "no training data given (--data STORE|NPZ_DIR)");
  try {
    augmentation.validate();
  } catch (const Error& e) {
    throw ConfigError(o, "augmentation", e.what());
  }
}

}  // namespace dplan::train

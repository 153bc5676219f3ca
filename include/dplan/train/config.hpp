// The training configuration: the official recipe (spec/official_model.md sections 5-6) with
// every ablation switch, named presets, JSON in and out (RUN/config.json holds the resolved one).
//
//   TrainConfig cfg = TrainConfig::named("cpu");      // or TrainConfig::load("my.json")
//   cfg.epochs = 3;                                    // CLI overrides
//   cfg.validate();                                    // throws dplan::ConfigError
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "dplan/train/augmentation_config.hpp"

namespace dplan::train {

struct TrainConfig {
  std::string name = "cpu";
  // ---- data ----
  std::string data;             ///< scenario store or .npz directory
  std::string split = "train";  ///< store: training split
  std::string val_data;         ///< "" = the training store (its val_split); an .npz dir
  std::string val_split = "val";
  std::size_t stride_steps = 5;   ///< store: a sample every 0.5 s of each recording
  std::size_t max_scenarios = 0;  ///< 0 = all
  std::size_t max_val_samples = 256;
  int workers = 2;  ///< feature-building threads
  /// A dplan checkpoint whose weights (its EMA copy when it has one) start a new run, weights
  /// and EMA alike (fine-tuning; data aggregation rounds). Its model config must match. "" =
  /// random initial weights, as the official code.
  std::string init_weights;
  // ---- model ----
  std::string model = "small";   ///< ModelConfig name ("paper", "small", "tiny")
  bool dropout = true;           ///< false: every dropout / DropPath rate 0 (ablation)
  int predicted_neighbors = 10;  ///< jointly denoised neighbours (ablation: fewer)
  bool ego_state_input = false;  ///< ablation: the ego's velocity etc. as an input (ModelConfig)
  /// Option: the DiT attends to the route lanes as tokens (ModelConfig::route_tokens). With
  /// init_weights from a model without them, the shared weights load and the new ones start
  /// from their initialisation (the gate at zero: the loaded model's outputs, exactly).
  bool route_tokens = false;
  /// "official" ((x - 10) / 20 for every future point) or "per-step" (displacements from the
  /// current state, scaled per step: model::StateNormalizer::per_step). Stored in the checkpoint.
  std::string output_normalization = "official";
  // ---- optimisation (the official recipe) ----
  int epochs = 20;
  std::int64_t max_steps = 0;  ///< stop after this many optimiser steps (0 = no limit)
  int batch_size = 32;         ///< global batch (split over ranks)
  double lr = 5e-4;
  double weight_decay = 0.01;
  /// The learning rate of the model extensions' parameters (route tokens) relative to lr: a
  /// zero-initialised gate added to trained weights otherwise opens slowly. Written to the
  /// run's config only when not 1.
  double extension_lr_scale = 1.0;
  int warmup_epochs = 5;
  double grad_clip = 5.0;  ///< 0 = off
  bool ema = true;
  double ema_decay = 0.999;
  double alpha_planning = 1.0;      ///< loss = neighbour + alpha * ego
  AugmentationConfig augmentation;  ///< enabled / interpolate switches are the paper's ablations
  std::uint64_t seed = 3407;
  // ---- run ----
  std::string device = "cpu";
  int threads = 1;                      ///< intra-op threads per rank
  std::int64_t checkpoint_every = 500;  ///< steps (also at every epoch end and at the end)
  std::int64_t log_every = 10;          ///< steps per metrics.jsonl line

  static TrainConfig named(const std::string& name);
  static std::vector<std::string> names();
  /// A JSON file written by to_json() (unknown keys are an error, missing keys keep defaults).
  static TrainConfig load(const std::string& path);
  static TrainConfig from_json(const std::string& text, const std::string& origin);
  std::string to_json() const;
  /// Throws dplan::ConfigError naming the field.
  void validate() const;
};

}  // namespace dplan::train

// The Diffusion Planner model configuration: the official args.json hyper-parameters plus the
// widths the official code hard-codes (Mixer widths, preproj hidden size), so that smaller named
// configs for CPU training run the very same code.
//
//   ModelConfig cfg = ModelConfig::named("paper");    // 6,042,628 parameters
//   cfg.validate();                                    // throws dplan::ConfigError
//   std::string json = cfg.to_json();                  // stored in every dplan checkpoint
//   ModelConfig back = ModelConfig::from_json(json, "model.dpt");
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace dplan::model {

struct ModelConfig {
  std::string name = "paper";

  // --- official args.json keys (train_predictor.py defaults) -------------------------------
  std::int64_t hidden_dim = 192;        ///< D, token width of the encoder and the DiT
  std::int64_t num_heads = 6;           ///< attention heads (D must divide)
  std::int64_t encoder_depth = 3;       ///< Mixer depth of the agent/lane encoders AND fusion depth
  std::int64_t decoder_depth = 3;       ///< DiT blocks
  double encoder_drop_path_rate = 0.1;  ///< dropout/attention dropout/DropPath in the encoder
  double decoder_drop_path_rate = 0.1;  ///< attention dropout in the DiT blocks
  std::int64_t agent_num = 32;          ///< neighbour slots (tokens 0..31)
  std::int64_t time_len = 21;           ///< past frames incl. the current one
  std::int64_t agent_state_dim = 11;
  std::int64_t static_objects_num = 5;
  std::int64_t static_objects_state_dim = 10;
  std::int64_t lane_num = 70;
  std::int64_t lane_len = 20;
  std::int64_t lane_state_dim = 12;
  std::int64_t route_num = 25;
  std::int64_t route_len = 20;
  std::int64_t route_state_dim = 12;
  std::int64_t future_len = 80;
  std::int64_t predicted_neighbor_num = 10;

  // --- widths hard-coded in the official modules (kept as fields for the smaller configs) ----
  std::int64_t mixer_tokens_dim = 64;           ///< agent/lane MixerBlock token width
  std::int64_t mixer_channels_dim = 128;        ///< agent/lane MixerBlock channel width
  std::int64_t route_tokens_dim = 32;           ///< RouteEncoder MixerBlock token width
  std::int64_t route_channels_dim = 64;         ///< RouteEncoder MixerBlock channel width
  std::int64_t preproj_hidden_dim = 512;        ///< DiT preproj Mlp hidden width
  double mlp_ratio = 4.0;                       ///< fusion / DiT MLP hidden = D * mlp_ratio
  std::int64_t frequency_embedding_size = 256;  ///< timestep sinusoid width (cos half first)

  // --- dplan extension (not in the official model) ---------------------------------------------
  /// The paper's "with ego state" ablation: the ego's current velocity, acceleration, steering
  /// and yaw rate (ego_current_state[4:10], normalized) go through an Mlp (`decoder.decoder.dit.
  /// ego_state_proj`) and are added to the DiT's adaLN conditioning. Off in the official model,
  /// whose network reads only ego_current_state[:4]. JSON key "ego_state_input", written only
  /// when true, so official configs stay byte-identical.
  bool ego_state_input = false;

  /// The route as tokens (issue 19's route-signal option): every route lane's 20 points
  /// (x, y, dx, dy) become one token (`decoder.decoder.dit.route_token_proj`), and each DiT
  /// block attends to them (`route_norm`, `route_attn`, masked to the lanes present) through a
  /// zero-initialised gate (`route_gate`), after its self-attention and MLP1 and before the
  /// official cross-attention. The official path (the mean-pooled route encoding in adaLN) is
  /// unchanged, and with the gate at zero the block computes exactly the official one, so a
  /// model trained without the option can be continued with it (train --init-weights). JSON key
  /// "route_tokens", written only when true.
  bool route_tokens = false;

  /// The official default ("paper"), and smaller configs for CPU training ("small", "tiny").
  static ModelConfig named(const std::string& name);
  static std::vector<std::string> names();

  std::int64_t token_num() const { return agent_num + static_objects_num + lane_num; }  // 107
  std::int64_t predicted_agents() const { return 1 + predicted_neighbor_num; }          // 11
  std::int64_t state_len() const { return future_len + 1; }                             // 81
  std::int64_t output_dim() const { return state_len() * 4; }                           // 324
  std::int64_t mlp_hidden_dim() const { return static_cast<std::int64_t>(hidden_dim * mlp_ratio); }

  /// Throws dplan::ConfigError naming the offending field.
  void validate() const;
  std::string to_string() const;
  /// JSON with the official args.json key names for the official fields.
  std::string to_json() const;
  /// Parses JSON written by to_json() or an official args.json (unknown keys are ignored;
  /// missing keys keep the "paper" defaults). `origin` names the source in errors.
  static ModelConfig from_json(const std::string& json, const std::string& origin);
};

bool operator==(const ModelConfig& a, const ModelConfig& b);
inline bool operator!=(const ModelConfig& a, const ModelConfig& b) { return !(a == b); }

}  // namespace dplan::model

#include "dplan/model/encoder.hpp"

#include <ATen/record_function.h>
#include <torch/torch.h>

namespace dplan::model {

namespace {

// [B, P] bool: true where every feature of the last dimension is exactly 0.
torch::Tensor all_zero(const torch::Tensor& x) { return x.ne(0).any(-1).logical_not(); }

// Flat indices of the valid items of a [B, P] invalid-mask.
torch::Tensor valid_index(const torch::Tensor& invalid) {
  return invalid.logical_not().reshape({-1}).nonzero().squeeze(1);
}

// The 3 token-type entries of the position feature, repeated over [B, P].
torch::Tensor type_code(const torch::Tensor& like, std::int64_t b, std::int64_t p, int hot) {
  auto code = torch::zeros({3}, like.options());
  code[hot] = 1.0;
  return code.view({1, 1, 3}).expand({b, p, 3});
}

// Runs the Mixer stack on items [V, N, Cin] (token-major) and returns the pooled [N, C].
torch::Tensor mixer_stack(const torch::Tensor& items, Mlp& channel_pre, Mlp& token_pre,
                          torch::nn::ModuleList& blocks) {
  const auto v = items.size(0), n = items.size(1);
  auto h = channel_pre->forward(items.view({v * n, items.size(2)}));  // [V*N, C]
  const auto c = h.size(1);
  h = token_pre->forward_tokens(h.view({v, n * c}));  // [T, N*C]
  h = h.view({h.size(0), n, c});
  const auto depth = static_cast<std::int64_t>(blocks->size());
  for (std::int64_t i = 0; i + 1 < depth; ++i) h = blocks[i]->as<MixerBlockImpl>()->forward(h);
  return blocks[depth - 1]->as<MixerBlockImpl>()->forward_mean(h);  // [N, C]
}

}  // namespace

// ---- neighbours ------------------------------------------------------------------------------

AgentFusionEncoderImpl::AgentFusionEncoderImpl(const ModelConfig& c) {
  const auto ch = c.mixer_channels_dim, tok = c.mixer_tokens_dim;
  const double p = c.encoder_drop_path_rate;
  type_emb = register_module("type_emb", Dense(3, ch));
  channel_pre_project =
      register_module("channel_pre_project", Mlp(8 + 1, ch, ch, Gelu::kExact, 0.0));
  token_pre_project =
      register_module("token_pre_project", Mlp(c.time_len, tok, tok, Gelu::kExact, 0.0));
  blocks = register_module("blocks", torch::nn::ModuleList());
  for (std::int64_t i = 0; i < c.encoder_depth; ++i) blocks->push_back(MixerBlock(tok, ch, p));
  norm = register_module("norm", make_layer_norm(ch));
  emb_project =
      register_module("emb_project", Mlp(ch, c.hidden_dim, c.hidden_dim, Gelu::kExact, p));
}

TokenGroup AgentFusionEncoderImpl::forward(const torch::Tensor& x) {
  RECORD_USER_SCOPE("dplan/encoder/neighbors");
  TORCH_CHECK(x.dim() == 4 && x.size(3) == 11, "neighbor_agents_past must be [B, P, V, 11], got ",
              x.sizes());
  const auto b = x.size(0), p = x.size(1), v = x.size(2);
  const auto d = emb_project->fc2->weight.size(0);
  auto current = x.select(2, v - 1);  // [B, P, 11]
  auto pos = torch::cat({current.slice(-1, 0, 4), type_code(x, b, p, 0)}, -1);
  auto feat = x.slice(-1, 0, 8);         // [B, P, V, 8]
  auto frame_invalid = all_zero(feat);   // [B, P, V]
  auto invalid = frame_invalid.all(-1);  // [B, P]
  auto valid = valid_index(invalid);
  auto out = torch::zeros({b * p, d}, x.options());
  if (valid.size(0) > 0) {
    auto items =
        torch::cat({feat, frame_invalid.logical_not().to(x.scalar_type()).unsqueeze(-1)}, -1)
            .reshape({b * p, v, 9})
            .index_select(0, valid)
            .permute({1, 0, 2})
            .contiguous();  // [V, N, 9]
    auto pooled = mixer_stack(items, channel_pre_project, token_pre_project, blocks);
    auto type = current.slice(-1, 8, 11).reshape({b * p, 3}).index_select(0, valid);
    pooled = pooled + type_emb->forward(type);
    out = out.index_copy(0, valid, emb_project->forward(norm->forward(pooled)));
  }
  return {out.view({b, p, d}), invalid, pos};
}

// ---- static objects --------------------------------------------------------------------------

StaticFusionEncoderImpl::StaticFusionEncoderImpl(const ModelConfig& c) : hidden_dim(c.hidden_dim) {
  projection =
      register_module("projection", Mlp(c.static_objects_state_dim, c.hidden_dim, c.hidden_dim,
                                        Gelu::kExact, c.encoder_drop_path_rate));
}

TokenGroup StaticFusionEncoderImpl::forward(const torch::Tensor& x) {
  RECORD_USER_SCOPE("dplan/encoder/statics");
  TORCH_CHECK(x.dim() == 3, "static_objects must be [B, P, S], got ", x.sizes());
  const auto b = x.size(0), p = x.size(1), s = x.size(2);
  auto pos = torch::cat({x.slice(-1, 0, 4), type_code(x, b, p, 1)}, -1);
  auto invalid = all_zero(x);  // [B, P]
  auto valid = valid_index(invalid);
  auto out = torch::zeros({b * p, hidden_dim}, x.options());
  if (valid.size(0) > 0) {
    out =
        out.index_copy(0, valid, projection->forward(x.reshape({b * p, s}).index_select(0, valid)));
  }
  return {out.view({b, p, hidden_dim}), invalid, pos};
}

// ---- lanes -----------------------------------------------------------------------------------

LaneFusionEncoderImpl::LaneFusionEncoderImpl(const ModelConfig& c) : lane_len(c.lane_len) {
  const auto ch = c.mixer_channels_dim, tok = c.mixer_tokens_dim;
  const double p = c.encoder_drop_path_rate;
  speed_limit_emb = register_module("speed_limit_emb", Dense(1, ch));
  unknown_speed_emb = register_module("unknown_speed_emb", torch::nn::Embedding(1, ch));
  traffic_emb = register_module("traffic_emb", Dense(4, ch));
  channel_pre_project = register_module("channel_pre_project", Mlp(8, ch, ch, Gelu::kExact, 0.0));
  token_pre_project =
      register_module("token_pre_project", Mlp(c.lane_len, tok, tok, Gelu::kExact, 0.0));
  blocks = register_module("blocks", torch::nn::ModuleList());
  for (std::int64_t i = 0; i < c.encoder_depth; ++i) blocks->push_back(MixerBlock(tok, ch, p));
  norm = register_module("norm", make_layer_norm(ch));
  emb_project =
      register_module("emb_project", Mlp(ch, c.hidden_dim, c.hidden_dim, Gelu::kExact, p));
}

TokenGroup LaneFusionEncoderImpl::forward(const torch::Tensor& lanes,
                                          const torch::Tensor& speed_limit,
                                          const torch::Tensor& has_speed_limit) {
  RECORD_USER_SCOPE("dplan/encoder/lanes");
  TORCH_CHECK(lanes.dim() == 4 && lanes.size(3) == 12, "lanes must be [B, P, V, 12], got ",
              lanes.sizes());
  const auto b = lanes.size(0), p = lanes.size(1), v = lanes.size(2);
  const auto d = emb_project->fc2->weight.size(0);
  auto feat = lanes.slice(-1, 0, 8);  // [B, P, V, 8]
  // Position: point lane_len/2, heading of its direction vector (dx, dy).
  auto mid = feat.select(2, lane_len / 2);  // [B, P, 8]
  auto heading = torch::atan2(mid.select(-1, 3), mid.select(-1, 2));
  auto pos = torch::cat({mid.slice(-1, 0, 2), torch::stack({heading.cos(), heading.sin()}, -1),
                         type_code(lanes, b, p, 2)},
                        -1);
  auto invalid = all_zero(feat).all(-1);  // [B, P]
  auto valid = valid_index(invalid);
  auto out = torch::zeros({b * p, d}, lanes.options());
  if (valid.size(0) > 0) {
    auto items = feat.reshape({b * p, v, 8}).index_select(0, valid).permute({1, 0, 2}).contiguous();
    auto pooled = mixer_stack(items, channel_pre_project, token_pre_project, blocks);
    auto speed = speed_limit.reshape({b * p, 1}).index_select(0, valid);
    auto has = has_speed_limit.reshape({b * p, 1}).index_select(0, valid);
    if (has.scalar_type() != torch::kBool) has = has.ne(0);
    auto speed_e = torch::where(has, speed_limit_emb->forward(speed), unknown_speed_emb->weight);
    // The traffic light of point 0 only.
    auto traffic = lanes.select(2, 0).slice(-1, 8, 12).reshape({b * p, 4}).index_select(0, valid);
    pooled = pooled + speed_e + traffic_emb->forward(traffic);
    out = out.index_copy(0, valid, emb_project->forward(norm->forward(pooled)));
  }
  return {out.view({b, p, d}), invalid, pos};
}

// ---- fusion transformer -----------------------------------------------------------------------

SelfAttentionBlockImpl::SelfAttentionBlockImpl(std::int64_t dim, std::int64_t heads, double dropout,
                                               double mlp_ratio)
    : drop_path_rate(dropout) {
  norm1 = register_module("norm1", make_layer_norm(dim));
  attn = register_module("attn", MultiheadAttention(dim, heads, dropout));
  norm2 = register_module("norm2", make_layer_norm(dim));
  const auto hidden = static_cast<std::int64_t>(dim * mlp_ratio);
  mlp = register_module("mlp", Mlp(dim, hidden, dim, Gelu::kExact, dropout));
}

torch::Tensor SelfAttentionBlockImpl::forward(const torch::Tensor& x,
                                              const torch::Tensor& key_padding_mask) {
  RECORD_USER_SCOPE("dplan/encoder/fusion_block");
  // Keys and values are the un-normalized x (official quirk).
  auto h = x + drop_path(attn->forward(layer_norm(norm1, x, is_training()), x, key_padding_mask),
                         drop_path_rate, is_training());
  return h + drop_path(mlp->forward(layer_norm(norm2, h, is_training())), drop_path_rate,
                       is_training());
}

FusionEncoderImpl::FusionEncoderImpl(const ModelConfig& c) {
  blocks = register_module("blocks", torch::nn::ModuleList());
  for (std::int64_t i = 0; i < c.encoder_depth; ++i) {
    blocks->push_back(
        SelfAttentionBlock(c.hidden_dim, c.num_heads, c.encoder_drop_path_rate, c.mlp_ratio));
  }
  norm = register_module("norm", make_layer_norm(c.hidden_dim));
}

torch::Tensor FusionEncoderImpl::run(torch::Tensor x, const torch::Tensor& key_mask) {
  for (const auto& block : *blocks) x = block->as<SelfAttentionBlockImpl>()->forward(x, key_mask);
  return norm->forward(x);
}

torch::Tensor FusionEncoderImpl::forward(const torch::Tensor& tokens,
                                         const torch::Tensor& token_mask) {
  auto key_mask = token_mask.clone();
  key_mask.select(1, 0).fill_(false);  // the official `mask[:, 0] = False`
  const auto b = tokens.size(0), n = tokens.size(1), d = tokens.size(2);
  if (is_training() || b != 1 || !token_mask.any().item<bool>()) return run(tokens, key_mask);

  // Every padded token enters as the zero vector and meets the same keys, so all padded rows
  // stay identical: compute the valid tokens plus one representative. Its key counts once
  // when token 0 is padded (that key is the one left unmasked), else it is masked.
  auto valid = token_mask[0].logical_not().nonzero().squeeze(1);
  const auto nv = valid.size(0);
  auto compact =
      torch::cat({tokens[0].index_select(0, valid), torch::zeros({1, d}, tokens.options())})
          .unsqueeze(0);  // [1, nv + 1, D]
  auto compact_mask = torch::zeros({1, nv + 1}, token_mask.options());
  compact_mask[0][nv] = token_mask[0][0].logical_not();
  auto y = run(compact, compact_mask)[0];  // [nv + 1, D]
  auto out = y[nv].unsqueeze(0).expand({n, d}).contiguous();
  out.index_copy_(0, valid, y.slice(0, 0, nv));
  return out.unsqueeze(0);
}

// ---- encoder ----------------------------------------------------------------------------------

EncoderImpl::EncoderImpl(const ModelConfig& c) : config(c) {
  neighbor_encoder = register_module("neighbor_encoder", AgentFusionEncoder(c));
  static_encoder = register_module("static_encoder", StaticFusionEncoder(c));
  lane_encoder = register_module("lane_encoder", LaneFusionEncoder(c));
  fusion = register_module("fusion", FusionEncoder(c));
  pos_emb = register_module("pos_emb", Dense(7, c.hidden_dim));
}

EncoderOutput EncoderImpl::forward(const ModelInputs& in) {
  auto n = neighbor_encoder->forward(in.neighbor_agents_past);
  auto s = static_encoder->forward(in.static_objects);
  auto l = lane_encoder->forward(in.lanes, in.lanes_speed_limit, in.lanes_has_speed_limit);
  auto tokens = torch::cat({n.encoding, s.encoding, l.encoding}, 1);  // [B, 107, D]
  auto pos = torch::cat({n.pos, s.pos, l.pos}, 1);                    // [B, 107, 7]
  auto mask = torch::cat({n.mask, s.mask, l.mask}, 1);                // [B, 107]
  // The position embedding of padded tokens is 0, not pos_emb's bias.
  tokens = tokens + pos_emb->forward(pos).masked_fill(mask.unsqueeze(-1), 0.0);
  return {fusion->forward(tokens, mask), mask};
}

}  // namespace dplan::model

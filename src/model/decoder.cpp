#include "dplan/model/decoder.hpp"

#include <ATen/record_function.h>
#include <torch/torch.h>

#include <cmath>

namespace dplan::model {

namespace {

// ego_current_state columns the ego-state ablation reads: vx, vy, ax, ay, steering, yaw rate.
constexpr std::int64_t kEgoStateFirst = 4;
constexpr std::int64_t kEgoStateDims = 6;

torch::Tensor modulate(const torch::Tensor& x, const torch::Tensor& shift,
                       const torch::Tensor& scale) {
  return x * (1 + scale.unsqueeze(1)) + shift.unsqueeze(1);
}

}  // namespace

// ---- route encoder ---------------------------------------------------------------------------

RouteEncoderImpl::RouteEncoderImpl(const ModelConfig& c) {
  const auto ch = c.route_channels_dim, tok = c.route_tokens_dim;
  // The official RouteEncoder takes the *encoder* drop-path rate.
  const double p = c.encoder_drop_path_rate;
  channel_pre_project = register_module("channel_pre_project", Mlp(4, ch, ch, Gelu::kExact, 0.0));
  token_pre_project = register_module("token_pre_project",
                                      Mlp(c.route_num * c.route_len, tok, tok, Gelu::kExact, 0.0));
  Mixer = register_module("Mixer", MixerBlock(tok, ch, p));
  norm = register_module("norm", make_layer_norm(ch));
  emb_project =
      register_module("emb_project", Mlp(ch, c.hidden_dim, c.hidden_dim, Gelu::kExact, p));
}

torch::Tensor RouteEncoderImpl::forward(const torch::Tensor& route_lanes) {
  RECORD_USER_SCOPE("dplan/decoder/route_encoder");
  TORCH_CHECK(route_lanes.dim() == 4, "route_lanes must be [B, R, V, 12], got ",
              route_lanes.sizes());
  const auto b = route_lanes.size(0), points = route_lanes.size(1) * route_lanes.size(2);
  const auto d = emb_project->fc2->weight.size(0);
  auto x = route_lanes.slice(-1, 0, 4);  // (x, y, dx, dy)
  // Only a batch-level mask matters: a sample with no route point at all gets 0.
  auto empty = x.ne(0).any(-1).logical_not().reshape({b, points}).all(-1);  // [B]
  auto valid = empty.logical_not().nonzero().squeeze(1);
  auto out = torch::zeros({b, d}, route_lanes.options());
  if (valid.size(0) == 0) return out;
  const auto nv = valid.size(0);
  // All 500 points, padded zeros included, mix in one token MLP.
  auto items = x.reshape({b, points, 4}).index_select(0, valid).permute({1, 0, 2}).contiguous();
  auto h = channel_pre_project->forward(items.view({points * nv, 4}));  // [500*Nv, C]
  const auto c = h.size(1);
  h = token_pre_project->forward_tokens(h.view({points, nv * c}));  // [T, Nv*C]
  auto pooled = Mixer->forward_mean(h.view({h.size(0), nv, c}));    // [Nv, C]
  return out.index_copy(0, valid, emb_project->forward(norm->forward(pooled)));
}

// ---- timestep embedder -----------------------------------------------------------------------

TimestepEmbedderImpl::TimestepEmbedderImpl(std::int64_t hidden, std::int64_t frequency)
    : frequency_size(frequency) {
  mlp = register_module("mlp", Container());
  fc0 = mlp->register_module("0", Dense(frequency, hidden));
  fc2 = mlp->register_module("2", Dense(hidden, hidden));
}

torch::Tensor TimestepEmbedderImpl::sinusoid(const torch::Tensor& t, std::int64_t dim) {
  const auto half = dim / 2;
  // float32 throughout, in the official order: (-ln(10000) * k) / half, then exp.
  auto k = torch::arange(half, torch::TensorOptions().dtype(torch::kFloat).device(t.device()));
  auto freqs = torch::exp(k * (-std::log(10000.0)) / static_cast<double>(half));
  auto args = t.to(torch::kFloat).unsqueeze(1) * freqs.unsqueeze(0);  // [B, half]
  return torch::cat({torch::cos(args), torch::sin(args)}, -1);        // cos first
}

torch::Tensor TimestepEmbedderImpl::forward(const torch::Tensor& t) {
  return fc2->forward(torch::silu(fc0->forward(sinusoid(t, frequency_size))));
}

// ---- DiT block ---------------------------------------------------------------------------------

DiTBlockImpl::DiTBlockImpl(std::int64_t dim, std::int64_t heads, double dropout, double mlp_ratio,
                           bool route_tokens) {
  const auto hidden = static_cast<std::int64_t>(dim * mlp_ratio);
  norm1 = register_module("norm1", make_layer_norm(dim));
  attn = register_module("attn", MultiheadAttention(dim, heads, dropout));
  norm2 = register_module("norm2", make_layer_norm(dim));
  mlp1 = register_module("mlp1", Mlp(dim, hidden, dim, Gelu::kTanh, 0.0));
  adaLN_modulation = register_module("adaLN_modulation", Container());
  ada_linear = adaLN_modulation->register_module("1", Dense(dim, 6 * dim));
  norm3 = register_module("norm3", make_layer_norm(dim));
  cross_attn = register_module("cross_attn", MultiheadAttention(dim, heads, dropout));
  norm4 = register_module("norm4", make_layer_norm(dim));
  mlp2 = register_module("mlp2", Mlp(dim, hidden, dim, Gelu::kTanh, 0.0));
  if (route_tokens) {
    route_norm = register_module("route_norm", make_layer_norm(dim));
    route_attn = register_module("route_attn", MultiheadAttention(dim, heads, dropout));
    route_gate = register_parameter("route_gate", torch::zeros({dim}));
  }
}

torch::Tensor DiTBlockImpl::forward(const torch::Tensor& x, const KeyValue& cross_kv,
                                    const torch::Tensor& mod, const torch::Tensor& self_mask,
                                    const RouteTokens* route) {
  RECORD_USER_SCOPE("dplan/decoder/dit_block");
  auto m = mod.chunk(6, 1);  // shift_msa, scale_msa, gate_msa, shift_mlp, scale_mlp, gate_mlp
  auto h = modulate(norm1->forward(x), m[0], m[1]);
  auto out = x + m[2].unsqueeze(1) * attn->forward_self(h, self_mask);
  h = modulate(norm2->forward(out), m[3], m[4]);
  out = out + m[5].unsqueeze(1) * mlp1->forward(h);
  if (route_attn) {
    TORCH_CHECK(route != nullptr, "DiTBlock: this block attends to route tokens; none given");
    out = out + route_gate * route->present *
                    route_attn->attend(route_norm->forward(out), route->kv, route->mask);
  }
  // No residual and no key mask around the cross-attention, no residual around MLP2.
  out = cross_attn->attend(norm3->forward(out), cross_kv);
  return mlp2->forward(norm4->forward(out));
}

// ---- final layer -------------------------------------------------------------------------------

FinalLayerImpl::FinalLayerImpl(std::int64_t hidden, std::int64_t output) {
  norm_final = register_module("norm_final", make_layer_norm(hidden));
  proj = register_module("proj", Container());
  proj0 = proj->register_module("0", make_layer_norm(hidden));
  proj1 = proj->register_module("1", Dense(hidden, 4 * hidden));
  proj3 = proj->register_module("3", make_layer_norm(4 * hidden));
  proj4 = proj->register_module("4", Dense(4 * hidden, output));
  adaLN_modulation = register_module("adaLN_modulation", Container());
  ada_linear = adaLN_modulation->register_module("1", Dense(hidden, 2 * hidden));
}

torch::Tensor FinalLayerImpl::forward(const torch::Tensor& x, const torch::Tensor& mod) {
  RECORD_USER_SCOPE("dplan/decoder/final_layer");
  auto m = mod.chunk(2, 1);  // shift, scale
  auto h = modulate(norm_final->forward(x), m[0], m[1]);
  h = gelu(proj1->forward(proj0->forward(h)), Gelu::kTanh);
  return proj4->forward(proj3->forward(h));
}

// ---- DiT ---------------------------------------------------------------------------------------

Conditioning Conditioning::row(std::int64_t s) const {
  Conditioning c;
  for (const auto& b : blocks) c.blocks.push_back(b.slice(0, s, s + 1));
  c.final = final.slice(0, s, s + 1);
  return c;
}

DiTImpl::DiTImpl(const ModelConfig& c) : config(c) {
  route_encoder = register_module("route_encoder", RouteEncoder(c));
  if (c.ego_state_input) {
    ego_state_proj = register_module(
        "ego_state_proj", Mlp(kEgoStateDims, c.hidden_dim, c.hidden_dim, Gelu::kExact, 0.0));
  }
  if (c.route_tokens) {
    route_token_proj = register_module(
        "route_token_proj", Mlp(c.route_len * 4, c.hidden_dim, c.hidden_dim, Gelu::kExact, 0.0));
  }
  agent_embedding = register_module("agent_embedding", torch::nn::Embedding(2, c.hidden_dim));
  preproj = register_module(
      "preproj", Mlp(c.output_dim(), c.preproj_hidden_dim, c.hidden_dim, Gelu::kExact, 0.0));
  t_embedder =
      register_module("t_embedder", TimestepEmbedder(c.hidden_dim, c.frequency_embedding_size));
  blocks = register_module("blocks", torch::nn::ModuleList());
  for (std::int64_t i = 0; i < c.decoder_depth; ++i) {
    blocks->push_back(
        DiTBlock(c.hidden_dim, c.num_heads, c.decoder_drop_path_rate, c.mlp_ratio, c.route_tokens));
  }
  final_layer = register_module("final_layer", FinalLayer(c.hidden_dim, c.output_dim()));
}

DecoderContext DiTImpl::prepare(const torch::Tensor& encoding, const torch::Tensor& route_lanes,
                                const torch::Tensor& neighbor_current_mask,
                                const torch::Tensor& ego_current_state) {
  TORCH_CHECK(encoding.dim() == 3 && encoding.size(2) == config.hidden_dim,
              "DiT::prepare: encoding must be [B, N, ", config.hidden_dim, "], got ",
              encoding.sizes());
  TORCH_CHECK(neighbor_current_mask.dim() == 2 && neighbor_current_mask.size(0) == encoding.size(0),
              "DiT::prepare: neighbor_current_mask must be [B, P-1], got ",
              neighbor_current_mask.sizes());
  DecoderContext ctx;
  ctx.batch = encoding.size(0);
  ctx.route_encoding = route_encoder->forward(route_lanes);
  if (ego_state_proj) {
    TORCH_CHECK(ego_current_state.defined() && ego_current_state.dim() == 2 &&
                    ego_current_state.size(0) == ctx.batch &&
                    ego_current_state.size(1) >= kEgoStateFirst + kEgoStateDims,
                "DiT::prepare: this model reads the ego state: ego_current_state must be [",
                ctx.batch, ", 10]");
    ctx.route_encoding =
        ctx.route_encoding + ego_state_proj->forward(ego_current_state.slice(
                                 1, kEgoStateFirst, kEgoStateFirst + kEgoStateDims));
  }
  RECORD_USER_SCOPE("dplan/decoder/cross_kv");
  for (const auto& block : *blocks) {
    ctx.cross_kv.push_back(block->as<DiTBlockImpl>()->cross_attn->project_kv(encoding));
  }
  if (route_token_proj) add_route_tokens(ctx, route_lanes);
  auto ego = torch::zeros({ctx.batch, 1}, neighbor_current_mask.options().dtype(torch::kBool));
  ctx.self_mask = torch::cat({ego, neighbor_current_mask.to(torch::kBool)}, 1);
  return ctx;
}

void DiTImpl::add_route_tokens(DecoderContext& ctx, const torch::Tensor& route_lanes) {
  TORCH_CHECK(route_lanes.dim() == 4 && route_lanes.size(0) == ctx.batch &&
                  route_lanes.size(2) == config.route_len,
              "DiT::prepare: route_lanes must be [", ctx.batch, ", R, ", config.route_len,
              ", 12], got ", route_lanes.sizes());
  const auto b = route_lanes.size(0), r = route_lanes.size(1);
  auto x = route_lanes.slice(-1, 0, 4);                       // (x, y, dx, dy)
  auto lane_missing = x.ne(0).any(-1).any(-1).logical_not();  // [B, R]
  auto no_route = lane_missing.all(-1, /*keepdim=*/true);     // [B, 1]
  // A sample without any route lane attends to its first (zero) slot, and its result is
  // multiplied by 0: no row of the mask is all true (softmax of nothing is NaN).
  auto first = torch::zeros_like(lane_missing);
  first.select(1, 0).fill_(true);
  auto mask = lane_missing.logical_and(no_route.logical_and(first).logical_not());
  auto tokens = route_token_proj->forward(x.reshape({b, r, config.route_len * 4}));  // [B, R, D]
  auto present = no_route.logical_not().to(tokens.scalar_type()).view({b, 1, 1});
  for (const auto& block : *blocks) {
    auto* blk = block->as<DiTBlockImpl>();
    ctx.route.push_back({blk->route_attn->project_kv(tokens), mask, present});
  }
}

Conditioning DiTImpl::condition(const DecoderContext& ctx, const torch::Tensor& t) {
  TORCH_CHECK(t.dim() == 1, "DiT::condition: t must be [S], got ", t.sizes());
  TORCH_CHECK(ctx.batch == 1 || t.size(0) == 1 || t.size(0) == ctx.batch,
              "DiT::condition: ", t.size(0), " timesteps for a context of batch ", ctx.batch);
  RECORD_USER_SCOPE("dplan/decoder/conditioning");
  auto y = torch::silu(ctx.route_encoding + t_embedder->forward(t));  // [S or Bc, D]
  Conditioning c;
  for (const auto& block : *blocks) {
    c.blocks.push_back(block->as<DiTBlockImpl>()->ada_linear->forward(y));
  }
  c.final = final_layer->ada_linear->forward(y);
  return c;
}

torch::Tensor DiTImpl::denoise(const DecoderContext& ctx, const Conditioning& cond,
                               const torch::Tensor& x) {
  TORCH_CHECK(x.dim() == 3 && x.size(2) == config.output_dim(), "DiT::denoise: x must be [B, P, ",
              config.output_dim(), "], got ", x.sizes());
  const auto b = x.size(0), p = x.size(1);
  TORCH_CHECK(ctx.batch == b || ctx.batch == 1, "DiT::denoise: batch ", b,
              " for a context of batch ", ctx.batch);
  TORCH_CHECK(ctx.self_mask.size(1) == p, "DiT::denoise: ", p, " agents, the context has ",
              ctx.self_mask.size(1));
  auto h = preproj->forward(x);  // [B, P, D]
  // agent_embedding row 0 for the ego, row 1 for every neighbour.
  const auto& w = agent_embedding->weight;
  auto emb = torch::cat({w.slice(0, 0, 1), w.slice(0, 1, 2).expand({p - 1, w.size(1)})}, 0);
  h = h + emb.unsqueeze(0);
  auto mask = ctx.batch == b ? ctx.self_mask : ctx.self_mask.expand({b, p});
  std::size_t i = 0;
  for (const auto& block : *blocks) {
    h = block->as<DiTBlockImpl>()->forward(h, ctx.cross_kv[i], cond.blocks[i], mask,
                                           ctx.route.empty() ? nullptr : &ctx.route[i]);
    ++i;
  }
  return final_layer->forward(h, cond.final);
}

torch::Tensor DiTImpl::forward(const torch::Tensor& x, const torch::Tensor& t,
                               const torch::Tensor& cross_c, const torch::Tensor& route_lanes,
                               const torch::Tensor& neighbor_current_mask,
                               const torch::Tensor& ego_current_state) {
  auto ctx = prepare(cross_c, route_lanes, neighbor_current_mask, ego_current_state);
  return denoise(ctx, condition(ctx, t), x);
}

}  // namespace dplan::model

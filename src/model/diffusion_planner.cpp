#include "dplan/model/diffusion_planner.hpp"

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

#include <cmath>
#include <utility>

namespace dplan::model {

at::Generator make_generator(std::uint64_t seed) { return at::detail::createCPUGenerator(seed); }

DiffusionPlannerImpl::DiffusionPlannerImpl(ModelConfig config, std::uint64_t init_seed)
    : config_(std::move(config)) {
  config_.validate();
  encoder_wrapper_ = register_module("encoder", Container());
  encoder_ = encoder_wrapper_->register_module("encoder", Encoder(config_));
  decoder_wrapper_ = register_module("decoder", Container());
  decoder_inner_ = decoder_wrapper_->register_module("decoder", Container());
  dit_ = decoder_inner_->register_module("dit", DiT(config_));
  reset_parameters(make_generator(init_seed));
}

namespace {

void xavier_uniform(torch::Tensor& w, at::Generator& gen) {
  const auto fan_out = static_cast<double>(w.size(0)), fan_in = static_cast<double>(w.size(1));
  const double bound = std::sqrt(6.0 / (fan_in + fan_out));
  w.uniform_(-bound, bound, gen);
}

}  // namespace

void DiffusionPlannerImpl::reset_parameters(at::Generator gen) {
  torch::NoGradGuard no_grad;
  // _basic_init, applied by both wrappers to every submodule.
  for (const auto& m : modules(/*include_self=*/false)) {
    if (auto* d = dynamic_cast<DenseImpl*>(m.get())) {
      xavier_uniform(d->weight, gen);
      if (d->bias.defined()) d->bias.zero_();
    } else if (auto* ln = dynamic_cast<torch::nn::LayerNormImpl*>(m.get())) {
      ln->weight.fill_(1.0);
      ln->bias.zero_();
    } else if (auto* e = dynamic_cast<torch::nn::EmbeddingImpl*>(m.get())) {
      e->weight.normal_(0.0, 0.02, gen);
    } else if (auto* a = dynamic_cast<MultiheadAttentionImpl*>(m.get())) {
      // nn.MultiheadAttention._reset_parameters (its out_proj is a Linear, handled above).
      xavier_uniform(a->in_proj_weight, gen);
      a->in_proj_bias.zero_();
    }
  }
  auto& enc = *encoder_;
  enc.pos_emb->weight.normal_(0.0, 0.02, gen);
  enc.neighbor_encoder->type_emb->weight.normal_(0.0, 0.02, gen);
  enc.lane_encoder->speed_limit_emb->weight.normal_(0.0, 0.02, gen);
  enc.lane_encoder->traffic_emb->weight.normal_(0.0, 0.02, gen);
  auto& dit = *dit_;
  dit.t_embedder->fc0->weight.normal_(0.0, 0.02, gen);
  dit.t_embedder->fc2->weight.normal_(0.0, 0.02, gen);
  for (const auto& block : *dit.blocks) {
    auto* b = block->as<DiTBlockImpl>();
    b->ada_linear->weight.zero_();
    b->ada_linear->bias.zero_();
  }
  dit.final_layer->ada_linear->weight.zero_();
  dit.final_layer->ada_linear->bias.zero_();
  dit.final_layer->proj4->weight.zero_();
  dit.final_layer->proj4->bias.zero_();
}

EncoderOutput DiffusionPlannerImpl::encode(const ModelInputs& normalized) {
  return encoder_->forward(normalized);
}

torch::Tensor DiffusionPlannerImpl::current_states(const ModelInputs& in) const {
  const auto n = config_.predicted_neighbor_num;
  auto ego = in.ego_current_state.slice(-1, 0, 4).unsqueeze(1);                    // [B, 1, 4]
  auto nb = in.neighbor_agents_past.slice(1, 0, n).select(2, -1).slice(-1, 0, 4);  // [B, 10, 4]
  return torch::cat({ego, nb}, 1);
}

torch::Tensor DiffusionPlannerImpl::neighbor_current_mask(const ModelInputs& in) const {
  const auto n = config_.predicted_neighbor_num;
  auto nb = in.neighbor_agents_past.slice(1, 0, n).select(2, -1).slice(-1, 0, 4);
  return nb.ne(0).any(-1).logical_not();
}

torch::Tensor DiffusionPlannerImpl::denoise(const EncoderOutput& encoded,
                                            const ModelInputs& normalized, const torch::Tensor& x_t,
                                            const torch::Tensor& t) {
  const auto p = config_.predicted_agents();
  TORCH_CHECK(
      x_t.dim() == 4 && x_t.size(1) == p && x_t.size(2) == config_.state_len() && x_t.size(3) == 4,
      "DiffusionPlanner: x_t must be [B, ", p, ", ", config_.state_len(), ", 4], got ",
      x_t.sizes());
  const auto b = x_t.size(0);
  auto t_b = t.dim() == 0 ? t.reshape({1}).expand({b}) : t;
  auto out = dit_->forward(x_t.reshape({b, p, config_.output_dim()}), t_b, encoded.encoding,
                           normalized.route_lanes, neighbor_current_mask(normalized),
                           normalized.ego_current_state);
  return out.view({b, p, config_.state_len(), 4});
}

torch::Tensor DiffusionPlannerImpl::forward(const ModelInputs& normalized, const torch::Tensor& x_t,
                                            const torch::Tensor& t) {
  return denoise(encode(normalized), normalized, x_t, t);
}

void DiffusionPlannerImpl::set_dropout_generator(const c10::optional<at::Generator>& generator) {
  model::set_dropout_generator(*this, generator);
}

std::int64_t DiffusionPlannerImpl::parameter_count() const {
  std::int64_t n = 0;
  for (const auto& p : parameters()) n += p.numel();
  return n;
}

}  // namespace dplan::model

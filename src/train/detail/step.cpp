#include "step.hpp"

namespace dplan::train::detail {

model::ModelConfig model_config(const TrainConfig& cfg) {
  model::ModelConfig m = model::ModelConfig::named(cfg.model);
  m.predicted_neighbor_num = cfg.predicted_neighbors;
  m.ego_state_input = cfg.ego_state_input;
  m.route_tokens = cfg.route_tokens;
  if (!cfg.dropout) {
    m.encoder_drop_path_rate = 0.0;
    m.decoder_drop_path_rate = 0.0;
  }
  m.validate();
  return m;
}

SampleDraws draw(const std::vector<std::size_t>& indices, std::uint64_t seed, std::int64_t epoch,
                 int64_t agents, int64_t future_len) {
  SampleDraws d;
  std::vector<torch::Tensor> coin;
  std::vector<torch::Tensor> uni;
  std::vector<torch::Tensor> t;
  std::vector<torch::Tensor> noise;
  const auto f = torch::TensorOptions().dtype(torch::kFloat32);
  for (std::size_t idx : indices) {
    // SplitMix64 of (seed, epoch, index): well-mixed, platform independent.
    std::uint64_t z = seed ^ (static_cast<std::uint64_t>(epoch) * 0x9E3779B97F4A7C15ULL) ^
                      (idx * 0xBF58476D1CE4E5B9ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    z ^= z >> 31;
    at::Generator g = model::make_generator(z);
    coin.push_back(torch::rand({1}, g, f));
    uni.push_back(torch::rand({1, 9}, g, f));
    t.push_back(torch::rand({1}, g, f) * (1.0 - 1e-3) + 1e-3);
    noise.push_back(torch::randn({1, agents, future_len, 4}, g, f));
  }
  d.coin = torch::cat(coin);
  d.uniform = torch::cat(uni);
  d.t = torch::cat(t);
  d.noise = torch::cat(noise);
  return d;
}

// Losses of one batch (raw features, already augmented and re-centred).
diffusion::LossTerms batch_loss(model::DiffusionPlanner& net, const model::Normalization& norm,
                                TensorMap raw, const torch::Device& device,
                                const SampleDraws& draws, double alpha_planning) {
  for (auto& [k, v] : raw) v = v.to(device);
  const model::ModelInputs normalized = norm.observation.apply(model::ModelInputs::from_map(raw));
  const auto& cfg = net->config();
  const int64_t pn = cfg.predicted_neighbor_num;
  const auto ego_f = raw.at("ego_agent_future");                        // [B, 80, 3]
  const auto nb_f = raw.at("neighbor_agents_future").narrow(1, 0, pn);  // [B, Pn, 80, 3]
  const auto nb_missing = nb_f.ne(0).sum(-1).eq(0);                     // [B, Pn, 80]
  auto to_state = [](const torch::Tensor& f) {
    return torch::stack({f.select(-1, 0), f.select(-1, 1), torch::cos(f.select(-1, 2)),
                         torch::sin(f.select(-1, 2))},
                        -1);
  };
  auto gt = torch::cat({to_state(ego_f).unsqueeze(1), to_state(nb_f)}, 1);  // [B, 11, 80, 4]
  gt = gt.masked_fill(
      torch::cat({torch::zeros_like(nb_missing.narrow(1, 0, 1)), nb_missing}, 1).unsqueeze(-1),
      0.0);
  diffusion::LossBatch b;
  b.current_states = net->current_states(normalized);
  b.neighbor_current_mask = net->neighbor_current_mask(normalized);
  b.future = norm.state.apply(gt, b.current_states);
  b.neighbor_future_mask = nb_missing;
  b.t = draws.t.to(device);
  b.noise = draws.noise.to(device);
  return diffusion::diffusion_loss(
      [&](const torch::Tensor& x_t, const torch::Tensor& t) {
        return net->forward(normalized, x_t, t);
      },
      b, diffusion::VpSde{}, alpha_planning);
}

}  // namespace dplan::train::detail

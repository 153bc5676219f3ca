// The network: parameter names, shapes and counts of the official state_dict, the named
// configs, the official initialization, the GELU flavours, train/eval behaviour, the masking
// and the fast paths (prepacked kernel, compact fusion, fc2-after-mean) against plain ATen.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <map>

#include "dplan/core/error.hpp"
#include "dplan/model/checkpoint.hpp"
#include "dplan/model/config.hpp"
#include "dplan/model/diffusion_planner.hpp"
#include "dplan/model/flops.hpp"
#include "model/detail/linear_kernel.hpp"
#include "unit/model/model_test_util.hpp"

namespace dplan::model {
namespace {

using test::all_close;
using test::normalized_scene;
using test::randomize_weights;

std::map<std::string, std::vector<std::int64_t>> shapes(DiffusionPlanner& m) {
  std::map<std::string, std::vector<std::int64_t>> out;
  for (const auto& p : m->named_parameters()) out[p.key()] = p.value().sizes().vec();
  return out;
}

TEST(ModelConfig, PaperHasTheOfficialParameterCount) {
  DiffusionPlanner m(ModelConfig::named("paper"));
  EXPECT_EQ(m->parameter_count(), 6042628);
  std::int64_t enc = 0, dec = 0;
  for (const auto& p : m->named_parameters()) {
    (p.key().rfind("encoder.", 0) == 0 ? enc : dec) += p.value().numel();
  }
  EXPECT_EQ(enc, 1799040);
  EXPECT_EQ(dec, 4243588);
}

TEST(ModelConfig, StateDictKeysAndShapesAreTheOfficialOnes) {
  DiffusionPlanner m(ModelConfig::named("paper"));
  const auto s = shapes(m);
  EXPECT_EQ(s.size(), 276u);  // the official state_dict has 276 tensors
  const std::map<std::string, std::vector<std::int64_t>> expected = {
      {"encoder.encoder.neighbor_encoder.type_emb.weight", {128, 3}},
      {"encoder.encoder.neighbor_encoder.channel_pre_project.fc1.weight", {128, 9}},
      {"encoder.encoder.neighbor_encoder.channel_pre_project.fc2.weight", {128, 128}},
      {"encoder.encoder.neighbor_encoder.token_pre_project.fc1.weight", {64, 21}},
      {"encoder.encoder.neighbor_encoder.token_pre_project.fc2.weight", {64, 64}},
      {"encoder.encoder.neighbor_encoder.blocks.2.norm1.weight", {128}},
      {"encoder.encoder.neighbor_encoder.blocks.0.channels_mlp.fc1.weight", {128, 128}},
      {"encoder.encoder.neighbor_encoder.blocks.1.tokens_mlp.fc2.weight", {64, 64}},
      {"encoder.encoder.neighbor_encoder.norm.bias", {128}},
      {"encoder.encoder.neighbor_encoder.emb_project.fc1.weight", {192, 128}},
      {"encoder.encoder.neighbor_encoder.emb_project.fc2.weight", {192, 192}},
      {"encoder.encoder.static_encoder.projection.fc1.weight", {192, 10}},
      {"encoder.encoder.static_encoder.projection.fc2.weight", {192, 192}},
      {"encoder.encoder.lane_encoder.speed_limit_emb.weight", {128, 1}},
      {"encoder.encoder.lane_encoder.unknown_speed_emb.weight", {1, 128}},
      {"encoder.encoder.lane_encoder.traffic_emb.weight", {128, 4}},
      {"encoder.encoder.lane_encoder.channel_pre_project.fc1.weight", {128, 8}},
      {"encoder.encoder.lane_encoder.token_pre_project.fc1.weight", {64, 20}},
      {"encoder.encoder.lane_encoder.blocks.2.tokens_mlp.fc1.bias", {64}},
      {"encoder.encoder.fusion.blocks.0.norm1.weight", {192}},
      {"encoder.encoder.fusion.blocks.1.attn.in_proj_weight", {576, 192}},
      {"encoder.encoder.fusion.blocks.1.attn.in_proj_bias", {576}},
      {"encoder.encoder.fusion.blocks.2.attn.out_proj.weight", {192, 192}},
      {"encoder.encoder.fusion.blocks.2.mlp.fc1.weight", {768, 192}},
      {"encoder.encoder.fusion.blocks.2.mlp.fc2.weight", {192, 768}},
      {"encoder.encoder.fusion.norm.weight", {192}},
      {"encoder.encoder.pos_emb.weight", {192, 7}},
      {"decoder.decoder.dit.route_encoder.channel_pre_project.fc1.weight", {64, 4}},
      {"decoder.decoder.dit.route_encoder.token_pre_project.fc1.weight", {32, 500}},
      {"decoder.decoder.dit.route_encoder.token_pre_project.fc2.weight", {32, 32}},
      {"decoder.decoder.dit.route_encoder.Mixer.norm1.weight", {64}},
      {"decoder.decoder.dit.route_encoder.Mixer.channels_mlp.fc1.weight", {64, 64}},
      {"decoder.decoder.dit.route_encoder.Mixer.tokens_mlp.fc2.weight", {32, 32}},
      {"decoder.decoder.dit.route_encoder.norm.weight", {64}},
      {"decoder.decoder.dit.route_encoder.emb_project.fc1.weight", {192, 64}},
      {"decoder.decoder.dit.agent_embedding.weight", {2, 192}},
      {"decoder.decoder.dit.preproj.fc1.weight", {512, 324}},
      {"decoder.decoder.dit.preproj.fc2.weight", {192, 512}},
      {"decoder.decoder.dit.t_embedder.mlp.0.weight", {192, 256}},
      {"decoder.decoder.dit.t_embedder.mlp.2.weight", {192, 192}},
      {"decoder.decoder.dit.blocks.0.norm1.weight", {192}},
      {"decoder.decoder.dit.blocks.0.attn.in_proj_weight", {576, 192}},
      {"decoder.decoder.dit.blocks.1.mlp1.fc1.weight", {768, 192}},
      {"decoder.decoder.dit.blocks.1.mlp1.fc2.weight", {192, 768}},
      {"decoder.decoder.dit.blocks.2.adaLN_modulation.1.weight", {1152, 192}},
      {"decoder.decoder.dit.blocks.2.norm3.bias", {192}},
      {"decoder.decoder.dit.blocks.2.cross_attn.in_proj_weight", {576, 192}},
      {"decoder.decoder.dit.blocks.2.cross_attn.out_proj.bias", {192}},
      {"decoder.decoder.dit.blocks.2.norm4.weight", {192}},
      {"decoder.decoder.dit.blocks.2.mlp2.fc2.weight", {192, 768}},
      {"decoder.decoder.dit.final_layer.norm_final.weight", {192}},
      {"decoder.decoder.dit.final_layer.proj.0.weight", {192}},
      {"decoder.decoder.dit.final_layer.proj.1.weight", {768, 192}},
      {"decoder.decoder.dit.final_layer.proj.3.weight", {768}},
      {"decoder.decoder.dit.final_layer.proj.4.weight", {324, 768}},
      {"decoder.decoder.dit.final_layer.proj.4.bias", {324}},
      {"decoder.decoder.dit.final_layer.adaLN_modulation.1.weight", {384, 192}},
  };
  for (const auto& [key, shape] : expected) {
    auto it = s.find(key);
    ASSERT_NE(it, s.end()) << key;
    EXPECT_EQ(it->second, shape) << key;
  }
  for (const auto& [key, shape] : s) EXPECT_EQ(key.find("module."), std::string::npos);
}

TEST(ModelConfig, NamedConfigsBuildAndRoundTripJson) {
  for (const auto& name : ModelConfig::names()) {
    auto cfg = ModelConfig::named(name);
    DiffusionPlanner m(cfg);
    EXPECT_GT(m->parameter_count(), 0);
    auto back = ModelConfig::from_json(cfg.to_json(), "test");
    EXPECT_EQ(back, cfg) << name;
    EXPECT_EQ(back.name, name);
  }
  EXPECT_LT(DiffusionPlanner(ModelConfig::named("small"))->parameter_count(), 2000000);
  EXPECT_LT(DiffusionPlanner(ModelConfig::named("tiny"))->parameter_count(), 200000);
  EXPECT_THROW(ModelConfig::named("huge"), ConfigError);
}

TEST(ModelConfig, ValidatesAndReadsOfficialArgsJson) {
  auto cfg = ModelConfig::named("paper");
  cfg.num_heads = 5;
  EXPECT_THROW(cfg.validate(), ConfigError);
  // An official args.json: extra keys (device, normalizers, map_*) are ignored.
  const std::string args = R"({"hidden_dim": 192, "num_heads": 6, "encoder_depth": 3,
      "decoder_depth": 3, "agent_num": 32, "time_len": 21, "device": "cuda", "map_len": 10,
      "diffusion_model_type": "x_start", "state_normalizer": {"mean": [], "std": []}})";
  EXPECT_EQ(ModelConfig::from_json(args, "args.json"), ModelConfig::named("paper"));
  try {
    ModelConfig::from_json(R"({"hidden_dim": "wide"})", "args.json");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.file(), "args.json");
    EXPECT_EQ(e.field(), "hidden_dim");
  }
  EXPECT_THROW(ModelConfig::from_json(R"({"diffusion_model_type": "score"})", "a"), ConfigError);
  EXPECT_THROW(ModelConfig::from_json("{not json", "a"), ConfigError);
}

TEST(Initialization, FollowsTheOfficialCode) {
  DiffusionPlanner m(ModelConfig::named("tiny"), 3);
  std::map<std::string, torch::Tensor> p;
  for (const auto& kv : m->named_parameters()) p[kv.key()] = kv.value();
  auto zero = [&](const std::string& k) { return p.at(k).abs().max().item<double>() == 0.0; };
  EXPECT_TRUE(zero("decoder.decoder.dit.blocks.0.adaLN_modulation.1.weight"));
  EXPECT_TRUE(zero("decoder.decoder.dit.blocks.1.adaLN_modulation.1.bias"));
  EXPECT_TRUE(zero("decoder.decoder.dit.final_layer.adaLN_modulation.1.weight"));
  EXPECT_TRUE(zero("decoder.decoder.dit.final_layer.proj.4.weight"));
  EXPECT_TRUE(zero("decoder.decoder.dit.final_layer.proj.4.bias"));
  EXPECT_TRUE(zero("encoder.encoder.fusion.blocks.0.attn.in_proj_bias"));
  EXPECT_TRUE(zero("encoder.encoder.static_encoder.projection.fc1.bias"));
  EXPECT_TRUE(torch::all(p.at("encoder.encoder.fusion.norm.weight") == 1).item<bool>());
  // Xavier-uniform: |w| <= sqrt(6 / (fan_in + fan_out)).
  const auto& w = p.at("encoder.encoder.static_encoder.projection.fc2.weight");
  const double bound = std::sqrt(6.0 / (w.size(0) + w.size(1)));
  EXPECT_LE(w.abs().max().item<double>(), bound);
  EXPECT_GT(w.abs().max().item<double>(), 0.9 * bound);
  const auto& qkv = p.at("encoder.encoder.fusion.blocks.0.attn.in_proj_weight");
  EXPECT_LE(qkv.abs().max().item<double>(), std::sqrt(6.0 / (qkv.size(0) + qkv.size(1))));
  // N(0, 0.02) overrides.
  for (const char* k :
       {"encoder.encoder.pos_emb.weight", "decoder.decoder.dit.t_embedder.mlp.0.weight",
        "decoder.decoder.dit.agent_embedding.weight"}) {
    const double sd = p.at(k).std().item<double>();
    EXPECT_NEAR(sd, 0.02, 0.008) << k;
  }
  // Seeded: same seed, same weights; another seed, other weights.
  DiffusionPlanner same(ModelConfig::named("tiny"), 3), other(ModelConfig::named("tiny"), 4);
  auto a = same->named_parameters()["encoder.encoder.pos_emb.weight"];
  auto b = other->named_parameters()["encoder.encoder.pos_emb.weight"];
  EXPECT_TRUE(torch::equal(a, p.at("encoder.encoder.pos_emb.weight")));
  EXPECT_FALSE(torch::equal(a, b));
}

TEST(Gelu, FlavoursDiffer) {
  auto x = torch::linspace(-3, 3, 13);
  auto exact = gelu(x, Gelu::kExact), tanh = gelu(x, Gelu::kTanh);
  EXPECT_TRUE(all_close(exact, 0.5 * x * (1 + torch::erf(x / std::sqrt(2.0))), 1e-6));
  EXPECT_GT(test::max_abs_diff(exact, tanh), 1e-5);
}

TEST(Encoder, InvalidItemsGetZeroEncodingsAndTheOfficialPositions) {
  auto cfg = ModelConfig::named("tiny");
  DiffusionPlanner m(cfg, 1);
  randomize_weights(*m, 2);
  m->eval();
  SyntheticScene scene{7, 2, 11, 3, 3};
  auto in = normalized_scene(cfg, scene, 5);
  torch::NoGradGuard g;
  auto n = m->encoder()->neighbor_encoder->forward(in.neighbor_agents_past);
  auto valid = n.mask.logical_not()[0];
  EXPECT_EQ(valid.sum().item<int>(), 7);
  EXPECT_FALSE(valid[3].item<bool>());  // the gap
  EXPECT_TRUE(torch::all(n.encoding[0][3] == 0).item<bool>());
  EXPECT_TRUE(torch::all(n.encoding[0].slice(0, 8) == 0).item<bool>());
  EXPECT_GT(n.encoding[0][0].abs().sum().item<double>(), 0);
  // Neighbour position: (x, y, cos, sin) of the current frame, then [1, 0, 0].
  EXPECT_TRUE(
      torch::equal(n.pos[0][0].slice(0, 0, 4), in.neighbor_agents_past[0][0][-1].slice(0, 0, 4)));
  EXPECT_TRUE(torch::equal(n.pos[0][0].slice(0, 4), torch::tensor({1.0f, 0.0f, 0.0f})));
  auto l =
      m->encoder()->lane_encoder->forward(in.lanes, in.lanes_speed_limit, in.lanes_has_speed_limit);
  EXPECT_EQ(l.mask.logical_not().sum().item<int>(), 11);
  EXPECT_TRUE(torch::equal(l.pos[0][0].slice(0, 4), torch::tensor({0.0f, 0.0f, 1.0f})));
  auto mid = in.lanes[0][0][cfg.lane_len / 2];
  const double h = std::atan2(mid[3].item<double>(), mid[2].item<double>());
  EXPECT_NEAR(l.pos[0][0][2].item<double>(), std::cos(h), 1e-6);
  auto s = m->encoder()->static_encoder->forward(in.static_objects);
  EXPECT_TRUE(torch::equal(s.pos[0][0].slice(0, 4), torch::tensor({0.0f, 1.0f, 0.0f})));
  EXPECT_TRUE(torch::all(s.encoding[0][4] == 0).item<bool>());
}

TEST(Encoder, LaneSpeedLimitSwitchesToTheLearnedUnknownVector) {
  auto cfg = ModelConfig::named("tiny");
  DiffusionPlanner m(cfg, 1);
  randomize_weights(*m, 3);
  m->eval();
  auto in = normalized_scene(cfg, SyntheticScene{1, 0, 2, 1, -1}, 6);
  torch::NoGradGuard g;
  auto lanes = m->encoder()->lane_encoder;
  auto a = lanes->forward(in.lanes, in.lanes_speed_limit, in.lanes_has_speed_limit).encoding;
  // Without a limit the speed value is ignored.
  auto no_limit = torch::zeros_like(in.lanes_has_speed_limit);
  auto b = lanes->forward(in.lanes, in.lanes_speed_limit, no_limit).encoding;
  auto c = lanes->forward(in.lanes, in.lanes_speed_limit * 3, no_limit).encoding;
  EXPECT_GT(test::max_abs_diff(a, b), 1e-4);
  EXPECT_TRUE(torch::equal(b, c));
  // Only point 0's traffic light matters.
  auto later = in.lanes.clone();
  later.select(2, 5).slice(-1, 8, 12).fill_(0.0);
  later.select(2, 5)[0][0][8] = 1.0;  // a different light on a later point
  EXPECT_TRUE(torch::equal(
      lanes->forward(later, in.lanes_speed_limit, in.lanes_has_speed_limit).encoding, a));
}

TEST(Encoder, CompactFusionEqualsTheFullComputation) {
  auto cfg = ModelConfig::named("tiny");
  DiffusionPlanner m(cfg, 1);
  randomize_weights(*m, 4);
  m->eval();
  torch::NoGradGuard g;
  // Scene with token 0 valid, and one where token 0 is padded (its key stays unmasked).
  for (auto scene : {SyntheticScene{9, 2, 30, 4, 5}, SyntheticScene{0, 1, 12, 2, -1}}) {
    auto in = normalized_scene(cfg, scene, 11);
    auto single = m->encode(in).encoding;                  // B == 1: compact path
    auto pair = m->encode(test::concat(in, in)).encoding;  // B == 2: full path
    EXPECT_TRUE(all_close(single[0], pair[0], 2e-5, 1e-5));
    // Two copies of one scene in one batch agree up to rounding: their rows sit at different
    // offsets of the batched GEMMs, whose edge kernels may accumulate in another order.
    EXPECT_TRUE(all_close(pair[0], pair[1], 2e-5, 1e-5));
  }
}

TEST(Decoder, MissingResidualsAndCrossAttentionWithoutMask) {
  // A token's DiT output depends on the cross-attention context even through padded tokens,
  // and cross-attention/MLP2 replace x: zeroing cross_attn's out_proj makes the block output
  // independent of its input x.
  auto cfg = ModelConfig::named("tiny");
  DiffusionPlanner m(cfg, 1);
  randomize_weights(*m, 5);
  m->eval();
  torch::NoGradGuard g;
  auto block = m->dit()->blocks[0]->as<DiTBlockImpl>();
  block->cross_attn->out_proj->weight.zero_();
  auto x1 = torch::randn({1, 11, cfg.hidden_dim}), x2 = torch::randn({1, 11, cfg.hidden_dim});
  auto ctx = torch::randn({1, cfg.token_num(), cfg.hidden_dim});
  auto kv = block->cross_attn->project_kv(ctx);
  auto mod = torch::randn({1, 6 * cfg.hidden_dim});
  auto mask = torch::zeros({1, 11}, torch::kBool);
  EXPECT_TRUE(
      all_close(block->forward(x1, kv, mod, mask), block->forward(x2, kv, mod, mask), 1e-6));
}

TEST(Decoder, MaskedNeighboursDoNotInfluenceTheOthers) {
  auto cfg = ModelConfig::named("tiny");
  DiffusionPlanner m(cfg, 1);
  randomize_weights(*m, 6);
  m->eval();
  torch::NoGradGuard g;
  auto in =
      normalized_scene(cfg, SyntheticScene{6, 2, 20, 3, 2}, 7);  // neighbours 2 and 7..9 missing
  auto enc = m->encode(in);
  auto x = torch::randn({1, 11, 81, 4});
  auto t = torch::full({1}, 0.4);
  auto a = m->denoise(enc, in, x, t);
  auto x2 = x.clone();
  x2[0][3] += 5.0;  // neighbour index 2 (row 3) is missing: its key is masked
  auto b = m->denoise(enc, in, x2, t);
  auto others = torch::tensor({0, 1, 2, 4, 5, 6});
  EXPECT_TRUE(all_close(a.index_select(1, others), b.index_select(1, others), 1e-5));
  x2[0][2] += 5.0;  // a present neighbour does influence the ego
  auto c = m->denoise(enc, in, x2, t);
  EXPECT_GT(test::max_abs_diff(a[0][0], c[0][0]), 1e-4);
}

// The ego-state ablation (a dplan extension): off, the network ignores ego_current_state[4:10]
// as the official one does; on, it has one more Mlp and the ego's velocity changes the output.
TEST(Decoder, EgoStateInputIsReadOnlyWhenEnabled) {
  auto read_velocity = [](bool enabled) {
    auto cfg = ModelConfig::named("tiny");
    cfg.ego_state_input = enabled;
    DiffusionPlanner m(cfg, 1);
    randomize_weights(*m, 8);
    m->eval();
    torch::NoGradGuard g;
    auto in = normalized_scene(cfg, SyntheticScene::typical(), 9);
    auto x = torch::randn({1, 11, 81, 4}, make_generator(10));
    auto t = torch::full({1}, 0.3);
    auto a = m->denoise(m->encode(in), in, x, t);
    in.ego_current_state.select(1, 4).add_(0.5);  // +10 m/s forward (normalized by 20)
    auto b = m->denoise(m->encode(in), in, x, t);
    return test::max_abs_diff(a, b);
  };
  EXPECT_EQ(read_velocity(false), 0.0);
  EXPECT_GT(read_velocity(true), 1e-3);

  auto cfg = ModelConfig::named("small");
  const auto official = DiffusionPlanner(cfg)->parameter_count();
  EXPECT_EQ(cfg.to_json().find("ego_state_input"), std::string::npos);  // args.json unchanged
  cfg.ego_state_input = true;
  const auto d = cfg.hidden_dim;
  EXPECT_EQ(DiffusionPlanner(cfg)->parameter_count(), official + (6 * d + d) + (d * d + d));
  const auto back = ModelConfig::from_json(cfg.to_json(), "test");
  EXPECT_TRUE(back.ego_state_input);
  EXPECT_EQ(back, cfg);
  EXPECT_NE(back, ModelConfig::named("small"));
  try {
    ModelConfig::from_json(R"({"ego_state_input": 1})", "args.json");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.field(), "ego_state_input");
  }
  // The DiT refuses to run without the state it was built to read.
  DiffusionPlanner m(cfg, 1);
  m->eval();
  torch::NoGradGuard g;
  auto in = normalized_scene(cfg, SyntheticScene::typical(), 9);
  auto enc = m->encode(in);
  auto mask = m->neighbor_current_mask(in);
  EXPECT_THROW(m->dit()->prepare(enc.encoding, in.route_lanes, mask), c10::Error);
}

// The route-token option (issue 19): with its gate at zero the DiT computes exactly the
// model without it (so training can continue from such a model); with the gate open the route
// lanes reach each block as tokens; a scene without route lanes stays finite.
TEST(Decoder, RouteTokensStartAsTheModelWithoutThem) {
  auto cfg = ModelConfig::named("tiny");
  DiffusionPlanner base(cfg, 1);
  randomize_weights(*base, 11);
  base->eval();
  auto with = cfg;
  with.route_tokens = true;
  DiffusionPlanner ext(with, 2);
  ext->eval();
  StateDict w = state_dict(*ext);
  for (const auto& [k, v] : state_dict(*base)) w[k] = v;
  load_state_dict(*ext, w, "test");
  const auto d = cfg.hidden_dim;
  const auto extra = (with.route_len * 4 * d + d) + (d * d + d) +
                     cfg.decoder_depth * ((2 * d) + (3 * d * d + 3 * d) + (d * d + d) + d);
  EXPECT_EQ(ext->parameter_count(), base->parameter_count() + extra);

  torch::NoGradGuard g;
  auto in = normalized_scene(cfg, SyntheticScene::typical(), 12);
  auto x = torch::randn({1, 11, 81, 4}, make_generator(13));
  auto t = torch::full({1}, 0.4);
  auto a = base->denoise(base->encode(in), in, x, t);
  auto b = ext->denoise(ext->encode(in), in, x, t);
  EXPECT_EQ(test::max_abs_diff(a, b), 0.0) << "a closed gate must leave the official output";

  for (const auto& p : ext->named_parameters()) {
    if (p.key().find("route_gate") != std::string::npos) p.value().fill_(1.0);
  }
  auto c = ext->denoise(ext->encode(in), in, x, t);
  EXPECT_GT(test::max_abs_diff(a, c), 1e-4) << "an open gate must let the route tokens in";

  auto no_route = in;
  no_route.route_lanes = torch::zeros_like(in.route_lanes);
  auto e = ext->denoise(ext->encode(no_route), no_route, x, t);
  EXPECT_TRUE(torch::isfinite(e).all().item<bool>());
  auto f = base->denoise(base->encode(no_route), no_route, x, t);
  EXPECT_EQ(test::max_abs_diff(e, f), 0.0) << "no route lane: nothing to attend to";

  EXPECT_EQ(cfg.to_json().find("\"route_tokens\""), std::string::npos);  // args.json unchanged
  const auto back = ModelConfig::from_json(with.to_json(), "test");
  EXPECT_TRUE(back.route_tokens);
  EXPECT_EQ(back, with);
  EXPECT_NE(back, cfg);
}

TEST(Decoder, TimestepEmbeddingIsCosFirstOnRawT) {
  auto t = torch::tensor({0.5f});
  auto e = TimestepEmbedderImpl::sinusoid(t, 256);
  EXPECT_NEAR(e[0][0].item<double>(), std::cos(0.5), 1e-6);    // k = 0: cos(t)
  EXPECT_NEAR(e[0][128].item<double>(), std::sin(0.5), 1e-6);  // k = 0: sin(t)
  EXPECT_NEAR(e[0][1].item<double>(), std::cos(0.5 * std::exp(-std::log(10000.0) / 128)), 1e-6);
}

TEST(Modes, DropoutOnlyInTrainingAndSeeded) {
  auto cfg = ModelConfig::named("tiny");
  DiffusionPlanner m(cfg, 1);
  randomize_weights(*m, 7);
  auto in = normalized_scene(cfg, SyntheticScene::typical(), 8);
  auto x = torch::randn({1, 11, 81, 4});
  auto t = torch::full({1}, 0.3);
  torch::NoGradGuard g;
  m->eval();
  auto e1 = m->forward(in, x, t), e2 = m->forward(in, x, t);
  EXPECT_TRUE(torch::equal(e1, e2));
  m->train();
  m->set_dropout_generator(make_generator(1));
  auto r1 = m->forward(in, x, t);
  auto r2 = m->forward(in, x, t);
  EXPECT_GT(test::max_abs_diff(r1, r2), 1e-5);
  m->set_dropout_generator(make_generator(1));
  EXPECT_TRUE(torch::equal(m->forward(in, x, t), r1));
  EXPECT_GT(test::max_abs_diff(r1, e1), 1e-5);
}

TEST(Modes, TrainingForwardHasGradients) {
  auto cfg = ModelConfig::named("tiny");
  DiffusionPlanner m(cfg, 1);
  randomize_weights(*m, 8);
  m->train();
  // DropPath drops a whole sample's residual branch (p = 0.1): with one sample a block's
  // attention or MLP gets no gradient one time in ten. Four scenes and a seeded generator.
  m->set_dropout_generator(make_generator(8));
  auto in = test::concat(test::concat(normalized_scene(cfg, SyntheticScene::typical(), 9),
                                      normalized_scene(cfg, SyntheticScene{9, 2, 30, 4, 3}, 10)),
                         test::concat(normalized_scene(cfg, SyntheticScene::full(), 11),
                                      normalized_scene(cfg, SyntheticScene{3, 0, 8, 2, -1}, 12)));
  auto x = torch::randn({4, 11, 81, 4}, make_generator(13));
  m->forward(in, x, torch::tensor({0.6f, 0.2f, 0.9f, 0.05f})).pow(2).mean().backward();
  std::int64_t with_grad = 0, total = 0;
  for (const auto& p : m->named_parameters()) {
    ++total;
    if (p.value().grad().defined() && p.value().grad().abs().sum().item<double>() > 0) ++with_grad;
  }
  EXPECT_EQ(with_grad, total);
}

TEST(LinearKernel, MatchesAtenForEveryRowCountAndTail) {
  if (!detail::LinearKernel::supported()) GTEST_SKIP() << "no AVX2/AVX-512 on this CPU";
  auto gen = make_generator(3);
  for (std::int64_t n : {1, 7, 16, 33, 192, 324}) {
    auto w = torch::randn({n, 37}, gen), b = torch::randn({n}, gen);
    detail::LinearKernel k;
    for (std::int64_t rows = 1;
         rows <= std::min<std::int64_t>(detail::LinearKernel::max_rows(), 200); rows += 5) {
      auto x = torch::randn({rows, 37}, gen);
      EXPECT_TRUE(all_close(k.run(x, w, b), at::linear(x, w, b), 2e-5, 1e-5)) << n << " " << rows;
      EXPECT_TRUE(all_close(k.run(x, w, {}), at::linear(x, w), 2e-5, 1e-5));
    }
    // Repacks when the weight changes in place.
    w.mul_(2.0);
    auto x = torch::randn({3, 37}, gen);
    EXPECT_TRUE(all_close(k.run(x, w, b), at::linear(x, w, b), 2e-5, 1e-5));
  }
}

TEST(LinearKernel, TokenMixingMatchesAten) {
  if (!detail::LinearKernel::token_mixing_supported()) GTEST_SKIP() << "no AVX-512 on this CPU";
  auto gen = make_generator(4);
  detail::LinearKernel k;
  // W [M, K] @ X [K, R] + b[:, None], R with and without a partial 32-column panel, a strided X.
  for (std::int64_t m : {1, 12, 13, 64}) {
    for (std::int64_t r : {1, 31, 32, 100, 4096}) {
      auto w = torch::randn({m, 21}, gen), b = torch::randn({m}, gen);
      auto x = torch::randn({21, r}, gen);
      EXPECT_TRUE(all_close(k.run_rows(w, x, b), torch::addmm(b.unsqueeze(1), w, x), 2e-5, 1e-5))
          << m << " " << r;
      EXPECT_TRUE(all_close(k.run_rows(w, x, {}), torch::mm(w, x), 2e-5, 1e-5));
      auto wide = torch::randn({21, r + 7}, gen).slice(1, 3, 3 + r);
      EXPECT_TRUE(
          all_close(k.run_rows(w, wide, b), torch::addmm(b.unsqueeze(1), w, wide), 2e-5, 1e-5));
    }
  }
}

TEST(FastPaths, NoGradEqualsAutogradForward) {
  auto cfg = ModelConfig::named("tiny");
  DiffusionPlanner m(cfg, 1);
  randomize_weights(*m, 9);
  m->eval();
  auto in = normalized_scene(cfg, SyntheticScene::typical(), 10);
  auto x = torch::randn({1, 11, 81, 4});
  auto t = torch::full({1}, 0.2);
  auto slow = m->forward(in, x, t).detach();  // autograd on: ATen linears, no compaction skip
  torch::NoGradGuard g;
  auto fast = m->forward(in, x, t);
  EXPECT_TRUE(all_close(fast, slow, 5e-5, 1e-4));
}

TEST(Flops, PaperFullSceneIsAboutThreeGflop) {
  auto cfg = ModelConfig::named("paper");
  SceneCounts full{32, 5, 70, 10, true};
  auto f = plan_flops(cfg, full, 1, 11, true);
  EXPECT_GT(f.total(), 2.8e9);
  EXPECT_LT(f.total(), 3.6e9);
  auto typical = plan_flops(cfg, SceneCounts{20, 3, 45, 8, true}, 1, 11, true);
  EXPECT_LT(typical.total(), f.total());
  auto in = normalized_scene(cfg, SyntheticScene{12, 2, 30, 4, 3}, 1);
  auto n = count_scene(in, cfg);
  EXPECT_EQ(n.agents, 12);
  EXPECT_EQ(n.statics, 2);
  EXPECT_EQ(n.lanes, 30);
  EXPECT_EQ(n.neighbors, 9);
  EXPECT_TRUE(n.route);
}

}  // namespace
}  // namespace dplan::model

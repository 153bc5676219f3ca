// Weights and checkpoints: the dplan checkpoint round trip (weights, EMA, config, normalizer),
// the official-key .npz (module. prefix, metadata), export -> import giving identical outputs,
// and every bad file a clear CheckpointError naming the file and the key.
#include "dplan/model/checkpoint.hpp"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>

#include "dplan/io/npz.hpp"
#include "dplan/model/inference.hpp"
#include "support/test_support.hpp"
#include "unit/model/model_test_util.hpp"

namespace dplan::model {
namespace {

namespace fs = std::filesystem;
using test::all_close;

DiffusionPlanner random_model(const ModelConfig& cfg, std::uint64_t seed) {
  DiffusionPlanner m(cfg, seed);
  auto gen = make_generator(seed + 100);
  torch::NoGradGuard g;
  for (auto& p : m->parameters()) p.add_(torch::randn(p.sizes(), gen) * 0.05);
  m->eval();
  return m;
}

torch::Tensor plan_once(DiffusionPlanner& m, const Normalization& n, const ModelInputs& in) {
  auto gen = make_generator(77);
  PlanOptions opt;
  return plan(m, n.state, in, opt, gen).prediction;
}

std::string expect_checkpoint_error(const fs::path& path, const std::string& field_part) {
  try {
    load_checkpoint(path);
  } catch (const CheckpointError& e) {
    EXPECT_EQ(e.file(), path.string());
    EXPECT_NE(e.field().find(field_part), std::string::npos) << e.what();
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a CheckpointError: " << e.what();
    return {};
  }
  ADD_FAILURE() << "no error for " << path;
  return {};
}

TEST(Checkpoint, RoundTripKeepsWeightsEmaConfigAndNormalizer) {
  test::TempDir dir;
  auto cfg = ModelConfig::named("tiny");
  auto m = random_model(cfg, 1);
  auto ema = random_model(cfg, 2);
  auto norm = Normalization::official();
  norm.state.ego.std[0] = 25.0;
  auto ck = Checkpoint::from_model(m, norm, &ema);
  ck.metadata["step"] = "1200";
  save_checkpoint(ck, dir / "m.dpt");
  EXPECT_TRUE(is_checkpoint(dir / "m.dpt"));
  auto back = load_checkpoint(dir / "m.dpt");
  EXPECT_EQ(back.config, cfg);
  EXPECT_TRUE(back.normalization == norm);
  EXPECT_EQ(back.metadata.at("step"), "1200");
  ASSERT_EQ(back.weights.size(), ck.weights.size());
  for (const auto& [k, v] : ck.weights) EXPECT_TRUE(torch::equal(back.weights.at(k), v)) << k;
  for (const auto& [k, v] : ck.ema) EXPECT_TRUE(torch::equal(back.ema.at(k), v)) << k;
  // make_model uses the EMA copy.
  auto in = test::normalized_scene(cfg, SyntheticScene::typical(), 3);
  auto loaded = back.make_model();
  EXPECT_TRUE(torch::equal(plan_once(loaded, norm, in), plan_once(ema, norm, in)));
  auto raw = back.make_model(/*prefer_ema=*/false);
  EXPECT_TRUE(torch::equal(plan_once(raw, norm, in), plan_once(m, norm, in)));
}

// A model with the ego-state input round-trips, and its weights do not load into the official
// architecture (nor the official weights into it): the config decides, and the error says which
// keys differ.
TEST(Checkpoint, EgoStateModelRoundTripsAndIsNotConfusedWithTheOfficialOne) {
  test::TempDir dir;
  auto cfg = ModelConfig::named("tiny");
  cfg.ego_state_input = true;
  auto m = random_model(cfg, 11);
  auto norm = Normalization::official();
  save_checkpoint(Checkpoint::from_model(m, norm), dir / "ego.dpt");
  auto back = load_checkpoint(dir / "ego.dpt");
  EXPECT_TRUE(back.config.ego_state_input);
  auto in = test::normalized_scene(cfg, SyntheticScene::typical(), 12);
  auto loaded = back.make_model();
  EXPECT_TRUE(torch::equal(plan_once(loaded, norm, in), plan_once(m, norm, in)));

  OfficialWeights w;
  w.weights = state_dict(*m);
  w.args_json = ModelConfig::named("tiny").to_json();  // says: no ego-state input
  w.normalization_json = norm.to_json();
  write_official_npz(w, dir / "mismatch.npz");
  try {
    load_any_weights(dir / "mismatch.npz");
    FAIL() << "loaded weights with an ego_state_proj into the official architecture";
  } catch (const CheckpointError& e) {
    EXPECT_NE(std::string(e.what()).find("ego_state_proj"), std::string::npos) << e.what();
  }
}

TEST(Checkpoint, ExportImportRoundTripGivesIdenticalOutputs) {
  test::TempDir dir;
  auto cfg = ModelConfig::named("tiny");
  auto m = random_model(cfg, 4);
  auto norm = Normalization::official();
  OfficialWeights w;
  w.weights = state_dict(*m);
  w.args_json = cfg.to_json();
  w.normalization_json = norm.to_json();
  write_official_npz(w, dir / "official.npz");
  auto ck = load_any_weights(dir / "official.npz");
  EXPECT_EQ(ck.config, cfg);
  save_checkpoint(ck, dir / "m.dpt");
  auto m2 = load_checkpoint(dir / "m.dpt").make_model();
  auto in = test::normalized_scene(cfg, SyntheticScene::typical(), 5);
  EXPECT_TRUE(torch::equal(plan_once(m2, norm, in), plan_once(m, norm, in)));
  torch::NoGradGuard g;
  EXPECT_TRUE(torch::equal(m2->encode(in).encoding, m->encode(in).encoding));
}

TEST(Checkpoint, OfficialNpzWithTheDdpPrefix) {
  test::TempDir dir;
  auto cfg = ModelConfig::named("tiny");
  auto m = random_model(cfg, 6);
  io::NpzArchive a;
  for (const auto& [k, v] : state_dict(*m)) a.emplace("module." + k, to_npy(v));
  a.emplace("__args_json__", io::NpyArray::from_string(cfg.to_json()));
  io::write_npz(a, dir / "ddp.npz");
  auto ck = load_any_weights(dir / "ddp.npz");
  for (const auto& [k, v] : state_dict(*m)) EXPECT_TRUE(torch::equal(ck.weights.at(k), v)) << k;
  // Mixed prefixes are refused.
  a.emplace("encoder.encoder.pos_emb.weight", to_npy(torch::zeros({cfg.hidden_dim, 7})));
  io::write_npz(a, dir / "mixed.npz");
  try {
    load_any_weights(dir / "mixed.npz");
    FAIL();
  } catch (const CheckpointError& e) {
    EXPECT_EQ(e.field(), "module.");
  }
}

TEST(Checkpoint, KeyMismatchesAreListed) {
  test::TempDir dir;
  auto cfg = ModelConfig::named("tiny");
  auto sd = state_dict(*random_model(cfg, 7));
  auto write = [&](const StateDict& weights, const std::string& name) {
    OfficialWeights w;
    w.weights = weights;
    w.args_json = cfg.to_json();
    write_official_npz(w, dir / name);
    return dir / name;
  };
  auto missing = sd;
  missing.erase("decoder.decoder.dit.final_layer.proj.4.bias");
  try {
    load_any_weights(write(missing, "missing.npz"));
    FAIL();
  } catch (const CheckpointError& e) {
    EXPECT_EQ(e.field(), "decoder.decoder.dit.final_layer.proj.4.bias");
    EXPECT_NE(std::string(e.what()).find("1 missing key"), std::string::npos) << e.what();
  }
  auto extra = sd;
  extra["decoder.decoder.dit.blocks.0.cross_attn.bias_k"] = torch::zeros({1, 1, cfg.hidden_dim});
  try {
    load_any_weights(write(extra, "extra.npz"));
    FAIL();
  } catch (const CheckpointError& e) {
    EXPECT_EQ(e.field(), "decoder.decoder.dit.blocks.0.cross_attn.bias_k");
    EXPECT_NE(std::string(e.what()).find("unexpected"), std::string::npos);
  }
  auto wrong = sd;
  wrong["encoder.encoder.pos_emb.weight"] = torch::zeros({cfg.hidden_dim, 8});
  try {
    load_any_weights(write(wrong, "shape.npz"));
    FAIL();
  } catch (const CheckpointError& e) {
    EXPECT_EQ(e.field(), "encoder.encoder.pos_emb.weight");
    EXPECT_NE(std::string(e.what()).find("shape"), std::string::npos);
  }
  auto nan = sd;
  nan["encoder.encoder.pos_emb.weight"] = nan["encoder.encoder.pos_emb.weight"].clone();
  nan["encoder.encoder.pos_emb.weight"][0][0] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(load_any_weights(write(nan, "nan.npz")), CheckpointError);
  // A paper-sized file read with the tiny config: shape mismatches, not a crash.
  OfficialWeights paper;
  paper.weights = state_dict(*DiffusionPlanner(ModelConfig::named("paper")));
  write_official_npz(paper, dir / "paper.npz");
  EXPECT_THROW(load_any_weights(dir / "paper.npz", cfg), CheckpointError);
  EXPECT_NO_THROW(load_any_weights(dir / "paper.npz"));
}

TEST(Checkpoint, CorruptAndTruncatedFilesAreCheckpointErrors) {
  test::TempDir dir;
  auto cfg = ModelConfig::named("tiny");
  auto model = random_model(cfg, 8);
  save_checkpoint(Checkpoint::from_model(model, Normalization::official()), dir / "good.dpt");
  const auto bytes = test::read_file(dir / "good.dpt");
  test::write_file(dir / "garbage.dpt", "this is not a zip file at all, just some text");
  expect_checkpoint_error(dir / "garbage.dpt", "");
  for (double frac : {0.1, 0.5, 0.9, 0.999}) {
    const auto name = "trunc" + std::to_string(static_cast<int>(frac * 1000)) + ".dpt";
    test::write_file(dir / name, bytes.substr(0, static_cast<std::size_t>(bytes.size() * frac)));
    expect_checkpoint_error(dir / name, "");
  }
  // Flip bytes in the middle of the weights.
  auto flipped = bytes;
  for (std::size_t i = bytes.size() / 2; i < bytes.size() / 2 + 64; ++i) flipped[i] ^= 0x5A;
  test::write_file(dir / "flipped.dpt", flipped);
  try {
    auto ck = load_checkpoint(dir / "flipped.dpt");
    // A stored zip member has no checksum check in every reader; NaN/shape checks still hold.
    SUCCEED();
  } catch (const CheckpointError& e) {
    EXPECT_EQ(e.file(), (dir / "flipped.dpt").string());
  }
  expect_checkpoint_error(dir / "absent.dpt", "");
}

// The checkpoint reader under random damage, in-process with the real libtorch (the sanitizer
// fuzz build has no libtorch): 300 mutations of the file's bytes and 300 of its header JSON.
// Each must load (and then build a model) or throw a dplan::Error; nothing else may escape.
TEST(Checkpoint, RandomDamageLoadsOrIsADplanError) {
  test::TempDir dir;
  auto cfg = ModelConfig::named("tiny");
  auto model = random_model(cfg, 9);
  save_checkpoint(Checkpoint::from_model(model, Normalization::official()), dir / "good.dpt");
  const std::string bytes = test::read_file(dir / "good.dpt");
  io::NpzArchive good = io::read_npz(dir / "good.dpt");
  const std::string header = good.at("__dplan_checkpoint__").as_string();
  std::mt19937_64 rng(2026);
  auto pick = [&](std::size_t n) {
    return static_cast<std::size_t>(rng() % std::max<std::size_t>(n, 1));
  };
  std::size_t loaded = 0, refused = 0;
  auto attempt = [&](const fs::path& path, const std::string& what) {
    try {
      const Checkpoint ck = load_checkpoint(path);
      (void)ck.make_model();
      ++loaded;
    } catch (const Error&) {
      ++refused;
    } catch (const std::exception& e) {
      ADD_FAILURE() << what << ": not a dplan::Error: " << e.what();
    }
  };
  for (int i = 0; i < 300; ++i) {
    std::string b = bytes;
    switch (i % 3) {
      case 0:  // flip a few bytes anywhere
        for (int k = 0; k < 1 + static_cast<int>(pick(8)); ++k)
          b[pick(b.size())] ^= static_cast<char>(1 + pick(255));
        break;
      case 1:  // cut it short
        b.resize(pick(b.size()));
        break;
      default:  // insert junk
        b.insert(pick(b.size()), std::string(1 + pick(64), static_cast<char>(pick(256))));
    }
    test::write_file(dir / "damaged.dpt", b);
    attempt(dir / "damaged.dpt", "byte mutation " + std::to_string(i));
  }
  const std::vector<std::string> values{"-1",
                                        "0",
                                        "1e308",
                                        "-1e308",
                                        "1e-320",
                                        "NaN",
                                        "\"x\"",
                                        "[]",
                                        "{}",
                                        "null",
                                        "true",
                                        "4294967297",
                                        "18446744073709551616"};
  for (int i = 0; i < 300; ++i) {
    std::string h = header;
    // Replace a number, a value, or a span with something else; or drop a character.
    const std::size_t at = pick(h.size());
    if (i % 4 == 3) {
      h.erase(at, 1);
    } else {
      std::size_t end = at;
      while (end < h.size() && (std::isdigit(static_cast<unsigned char>(h[end])) != 0 ||
                                h[end] == '.' || h[end] == '-' || h[end] == 'e'))
        ++end;
      h.replace(at, std::max<std::size_t>(end - at, 1), values[pick(values.size())]);
    }
    io::NpzArchive a = good;
    a.erase("__dplan_checkpoint__");
    a.emplace("__dplan_checkpoint__", io::NpyArray::from_string(h));
    io::write_npz(a, dir / "header.dpt");
    attempt(dir / "header.dpt", "header mutation " + std::to_string(i) + ": " + h.substr(0, 200));
  }
  EXPECT_GT(refused, 100u);
  std::printf("[ damage   ] %zu loaded, %zu refused with a dplan::Error\n", loaded, refused);
}

TEST(Checkpoint, HeaderProblemsNameTheField) {
  test::TempDir dir;
  auto cfg = ModelConfig::named("tiny");
  auto sd = state_dict(*DiffusionPlanner(cfg));
  auto write = [&](const std::string& header, const std::string& name, bool weights = true) {
    io::NpzArchive a;
    a.emplace("__dplan_checkpoint__", io::NpyArray::from_string(header));
    if (weights)
      for (const auto& [k, v] : sd) a.emplace("weights/" + k, to_npy(v));
    io::write_npz(a, dir / name);
    return dir / name;
  };
  const std::string cfg_json = cfg.to_json();
  const std::string norm_json = Normalization::official().to_json();
  auto header = [&](int version, const std::string& c, const std::string& n) {
    return "{\"format\": \"dplan-checkpoint\", \"format_version\": " + std::to_string(version) +
           ", \"model_config\": " + c + ", \"normalization\": " + n + ", \"has_ema\": false}";
  };
  EXPECT_NO_THROW(load_checkpoint(write(header(1, cfg_json, norm_json), "ok.dpt")));
  expect_checkpoint_error(write(header(99, cfg_json, norm_json), "v99.dpt"), "format_version");
  expect_checkpoint_error(write(header(1, "{\"hidden_dim\": -3}", norm_json), "cfg.dpt"),
                          "model_config.hidden_dim");
  expect_checkpoint_error(write(header(1, cfg_json, "{\"ego\": 1}"), "norm.dpt"), "normalization");
  // A config that asks for a bigger model than the weights hold is refused before a model of it
  // is built (hidden_dim 2^20 would be terabytes).
  auto bigger = [&](const std::function<void(ModelConfig&)>& change, const std::string& field) {
    ModelConfig c = cfg;
    change(c);
    const std::string what = expect_checkpoint_error(
        write(header(1, c.to_json(), norm_json), "big.dpt"), "model_config." + field);
    EXPECT_NE(what.find("more than the weights hold"), std::string::npos) << what;
  };
  bigger([](ModelConfig& c) { c.hidden_dim = 1 << 20; }, "hidden_dim");
  bigger([](ModelConfig& c) { c.encoder_depth = 1000; }, "encoder_depth");
  bigger([](ModelConfig& c) { c.decoder_depth = 1000; }, "decoder_depth");
  bigger([](ModelConfig& c) { c.mlp_ratio = 1e300; }, "mlp_ratio");
  bigger([](ModelConfig& c) { c.route_len = 1 << 20; }, "route_len");
  bigger([](ModelConfig& c) { c.future_len = 1 << 20; }, "future_len");
  // ... but every legal config fits its own weights, a fractional MLP width included.
  ModelConfig odd = cfg;
  odd.mlp_ratio = 2.7;
  DiffusionPlanner odd_model(odd);
  save_checkpoint(Checkpoint::from_model(odd_model, Normalization::official()), dir / "odd.dpt");
  EXPECT_EQ(load_checkpoint(dir / "odd.dpt").config.mlp_hidden_dim(), odd.mlp_hidden_dim());
  expect_checkpoint_error(write("{not json", "json.dpt"), "__dplan_checkpoint__");
  expect_checkpoint_error(write(header(1, cfg_json, norm_json), "empty.dpt", false), "weights/");
  // An official .npz is not a checkpoint.
  OfficialWeights w;
  w.weights = sd;
  write_official_npz(w, dir / "official.npz");
  EXPECT_FALSE(is_checkpoint(dir / "official.npz"));
  expect_checkpoint_error(dir / "official.npz", "__dplan_checkpoint__");
}

TEST(Checkpoint, SaveIsAtomic) {
  test::TempDir dir;
  auto cfg = ModelConfig::named("tiny");
  DiffusionPlanner model(cfg);
  auto ck = Checkpoint::from_model(model, Normalization::official());
  save_checkpoint(ck, dir / "m.dpt");
  const auto before = test::read_file(dir / "m.dpt");
  // A write into a missing folder fails cleanly and leaves nothing behind.
  EXPECT_THROW(save_checkpoint(ck, dir / "no" / "such" / "m.dpt"), DataError);
  EXPECT_EQ(test::read_file(dir / "m.dpt"), before);
  std::size_t files = 0;
  for (const auto& e : fs::directory_iterator(dir.path())) {
    (void)e;
    ++files;
  }
  EXPECT_EQ(files, 1u);
}

}  // namespace
}  // namespace dplan::model

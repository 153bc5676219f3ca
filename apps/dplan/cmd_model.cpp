// dplan model probe|info: check an imported checkpoint against a Python run.
#include <ATen/Parallel.h>
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <torch/torch.h>

#include <iostream>

#include "commands.hpp"
#include "dplan/io/npz.hpp"
#include "dplan/model/checkpoint.hpp"
#include "dplan/model/inference.hpp"

namespace dplan::cli {

namespace {

struct ModelOptions {
  std::string weights, inputs, out, config = "paper", normalization;
  double temperature = 0.5;
  int threads = 1;
  bool keys = false;
};

torch::Tensor required_shape(const io::NpzArchive& npz, const std::string& origin,
                             const std::string& key, std::vector<std::int64_t> shape) {
  auto t = model::to_tensor(npz.at(key), origin, key).to(torch::kFloat);
  if (t.sizes().vec() != shape) {
    throw DataError(origin, key,
                    fmt::format("shape [{}], expected [{}]", fmt::join(t.sizes().vec(), ", "),
                                fmt::join(shape, ", ")));
  }
  if (!torch::isfinite(t).all().item<bool>())
    throw DataError(origin, key, "contains NaN or infinite values");
  return t;
}

int run_probe(const ModelOptions& o) {
  at::set_num_threads(o.threads);
  model::tune_allocator_for_inference();
  auto ck = model::load_any_weights(o.weights, model::ModelConfig::named(o.config));
  if (!o.normalization.empty()) ck.normalization = model::Normalization::load(o.normalization);
  auto net = ck.make_model();
  const auto& cfg = ck.config;
  const auto npz = io::read_npz(o.inputs);
  const auto raw = model::ModelInputs::from_npz(npz, o.inputs, cfg, /*batched=*/true);
  const auto b = raw.batch();
  const auto p = cfg.predicted_agents();
  const auto in = ck.normalization.observation.apply(raw);
  io::NpzArchive out;
  {
    torch::NoGradGuard no_grad;
    out.emplace("encoding", model::to_npy(net->encode(in).encoding));
    const bool has_x = npz.count("x_t") > 0, has_t = npz.count("t") > 0;
    if (has_x != has_t) throw DataError(o.inputs, has_x ? "t" : "x_t", "x_t and t go together");
    if (has_x) {
      auto x_t = required_shape(npz, o.inputs, "x_t", {b, p, cfg.state_len(), 4});
      auto t = required_shape(npz, o.inputs, "t", {b});
      out.emplace("x0_at_t", model::to_npy(net->forward(in, x_t, t)));
    }
  }
  if (npz.count("noise")) {
    auto noise = required_shape(npz, o.inputs, "noise", {b, p, cfg.future_len, 4});
    model::PlanOptions opt;
    opt.sampler.temperature = o.temperature;
    opt.skip_missing_neighbors = false;  // every row, as the official code computes them
    auto r = model::plan_with_noise(net, ck.normalization.state, in, opt, noise);
    out.emplace("prediction", model::to_npy(r.prediction));
    out.emplace("prediction_x0", model::to_npy(r.x0));
  }
  io::write_npz(out, o.out);
  std::cout << fmt::format("probe: {} scene(s), config '{}': wrote", b, cfg.name);
  for (const auto& [k, v] : out) std::cout << ' ' << k;
  std::cout << " to " << o.out << '\n';
  return kOk;
}

// 6042628 -> "6,042,628".
std::string grouped(std::int64_t n) {
  std::string digits = std::to_string(n), out;
  for (std::size_t i = 0; i < digits.size(); ++i) {
    if (i > 0 && (digits.size() - i) % 3 == 0) out += ',';
    out += digits[i];
  }
  return out;
}

int run_info(const ModelOptions& o) {
  auto cfg = model::ModelConfig::named(o.config);
  model::DiffusionPlanner net(cfg);
  std::int64_t encoder = 0;
  for (const auto& kv : net->named_parameters())
    if (kv.key().rfind("encoder.", 0) == 0) encoder += kv.value().numel();
  const auto total = net->parameter_count();
  std::cout << cfg.to_string() << '\n';
  std::cout << fmt::format("{} parameters (encoder {}, decoder {}) in {} tensors\n", grouped(total),
                           grouped(encoder), grouped(total - encoder),
                           net->named_parameters().size());
  if (o.keys) {
    for (const auto& kv : net->named_parameters())
      std::cout << fmt::format("  {} [{}]\n", kv.key(), fmt::join(kv.value().sizes(), ", "));
  }
  return kOk;
}

void register_model(CLI::App& app, Action& action) {
  auto opt = std::make_shared<ModelOptions>();
  auto* cmd = app.add_subcommand("model", "Inspect the network and check weights");
  cmd->require_subcommand(1);

  auto* probe = cmd->add_subcommand(
      "probe",
      "Run the network on official inputs and write its outputs (compare with a Python run): "
      "encoding [B,107,D]; with x_t [B,11,81,4] and t [B], x0_at_t; with noise [B,11,80,4], "
      "prediction (metres) from x_T = temperature * noise");
  probe->add_option("--weights", opt->weights, "Official-key .npz or dplan checkpoint")->required();
  probe
      ->add_option("--inputs", opt->inputs,
                   ".npz with the official input keys in raw metric units, leading batch B; "
                   "optional noise, x_t and t (normalized space)")
      ->required();
  probe->add_option("--out", opt->out, ".npz to write")->required();
  probe->add_option("--temperature", opt->temperature, "x_T = temperature * noise (0.5)");
  probe->add_option("--config", opt->config, "Config for an .npz without args.json");
  probe->add_option("--normalization", opt->normalization, "normalization.json to use");
  probe->add_option("--threads", opt->threads, "Intra-op threads")->check(CLI::PositiveNumber);
  probe->callback([opt, &action] { action = [opt] { return run_probe(*opt); }; });

  auto* info = cmd->add_subcommand("info", "Print a named config and its parameter count");
  info->add_option("--config", opt->config, "paper, small or tiny");
  info->add_flag("--keys", opt->keys, "List every state_dict key with its shape");
  info->callback([opt, &action] { action = [opt] { return run_info(*opt); }; });
}

const CommandRegistrar kRegisterModel(65, register_model);

}  // namespace

}  // namespace dplan::cli

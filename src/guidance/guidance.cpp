#include "dplan/guidance/guidance.hpp"

#include <fmt/format.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <optional>

#include "dplan/core/error.hpp"
#include "dplan/guidance/energies.hpp"

namespace dplan::guidance {

struct Guidance::Term {
  std::unique_ptr<Energy> energy;
  double weight = 1.0;
  double t_min = 0.0, t_max = 1.0;
  GuidanceMode mode = GuidanceMode::kThroughNetwork;
  SdfGrid grid;  // drivable terms

  bool active(double t) const { return weight > 0.0 && t > t_min && t <= t_max; }
};

GuidanceConfig GuidanceConfig::from_specs(const std::vector<std::string>& specs, double scale,
                                          const std::string& mode) {
  GuidanceConfig c;
  for (const auto& s : specs) c.energies.push_back(parse_guide_spec(s));
  c.scale = scale;
  c.mode = parse_mode(mode, "command line", "--guide-mode");
  c.validate();
  return c;
}

void GuidanceConfig::validate() const {
  auto require = [](bool ok, const char* field, const std::string& what) {
    if (!ok) throw ConfigError("guidance", field, what);
  };
  require(std::isfinite(scale) && scale >= 0.0, "scale", "must be finite and >= 0");
  require(t_min >= 0.0 && t_min < t_max && t_max <= 1.0, "t_max", "need 0 <= t_min < t_max <= 1");
  require(std::isfinite(max_shift_m) && max_shift_m >= 0.0, "max_shift_m", "must be >= 0");
  for (const auto& e : energies) (void)make_energy(e);
}

std::string GuidanceConfig::to_string() const {
  std::string terms;
  for (const auto& e : energies) terms += (terms.empty() ? "" : " ") + e.text;
  return fmt::format("guidance scale={} mode={} t=({}, {}] max_shift_m={} energies=[{}]", scale,
                     guidance::to_string(mode), t_min, t_max, max_shift_m, terms);
}

Guidance::Guidance(GuidanceConfig config) : config_(std::move(config)) {
  config_.validate();
  for (const auto& spec : config_.energies) {
    auto term = std::make_shared<Term>();
    term->energy = make_energy(spec);
    term->weight = spec.weight;
    term->t_min = spec.t_min.value_or(config_.t_min);
    term->t_max = spec.t_max.value_or(config_.t_max);
    term->mode = spec.mode.value_or(config_.mode);
    if (const auto* d = dynamic_cast<const DrivableEnergy*>(term->energy.get()))
      term->grid = d->config().grid;
    terms_.push_back(std::move(term));
  }
}

Guidance::Guidance(Guidance&&) noexcept = default;
Guidance& Guidance::operator=(Guidance&&) noexcept = default;
Guidance::~Guidance() = default;

bool Guidance::empty() const { return terms_.empty(); }

bool Guidance::needs_map() const {
  return std::any_of(terms_.begin(), terms_.end(),
                     [](const auto& t) { return t->energy->needs_map(); });
}

SdfGrid Guidance::sdf_grid() const {
  for (const auto& t : terms_) {
    if (t->energy->needs_map()) return t->grid;
  }
  return SdfGrid{};
}

namespace {

// Scene rows for R plan rows (scene rows B or R).
GuidanceScene scene_rows(const GuidanceScene& scene, std::int64_t rows) {
  const auto b = scene.rows();
  if (b == rows || b == 0) return scene;
  TORCH_CHECK(b > 0 && rows % b == 0, "guidance: the scene has ", b, " rows for ", rows,
              " plan rows");
  return scene.repeat_interleave(rows / b);
}

// Energy input from an x0 estimate in metres [R, P', 81, 4] whose rows are `agent_rows` of the
// 11: the ego plan (row 0, future steps) and the neighbours in their feature slots.
EnergyInput input_from_metres(const torch::Tensor& metres, const torch::Tensor& agent_rows,
                              std::int64_t neighbors, const GuidanceScene* scene, double t) {
  EnergyInput in;
  in.ego = metres.select(1, 0).slice(1, 1);
  in.scene = scene;
  in.t = t;
  auto future = metres.slice(2, 1).detach();  // [R, P', 80, 4]
  const auto pk = metres.size(1);
  if (!agent_rows.defined()) {
    in.neighbors = future.slice(1, 1);
  } else {
    in.neighbors = torch::zeros({metres.size(0), neighbors, future.size(2), 4}, future.options());
    if (pk > 1) {
      auto slots = (agent_rows.slice(0, 1).to(torch::kLong) - 1).to(future.device());
      in.neighbors.index_copy_(1, slots, future.slice(1, 1));
    }
  }
  return in;
}

// The neighbours that are not in `agent_rows` are not valid for the energies.
GuidanceScene with_rows(GuidanceScene scene, const torch::Tensor& agent_rows,
                        std::int64_t neighbors) {
  if (!scene.neighbor_valid.defined() || !agent_rows.defined()) return scene;
  auto present = torch::zeros(
      {neighbors},
      torch::TensorOptions().dtype(torch::kBool).device(scene.neighbor_valid.device()));
  if (agent_rows.size(0) > 1) {
    present.index_fill_(0, (agent_rows.slice(0, 1).to(torch::kLong) - 1).to(present.device()),
                        true);
  }
  scene.neighbor_valid = scene.neighbor_valid.to(torch::kBool) & present.unsqueeze(0);
  return scene;
}

}  // namespace

model::GuidanceFn Guidance::hook(GuidanceScene scene,
                                 const std::shared_ptr<GuidanceTrace>& trace) const {
  auto terms = terms_;
  const double scale = config_.scale;
  const double max_shift = config_.max_shift_m;
  // Scene rows per (rows, agent rows) are the same at every evaluation of one plan: cache.
  auto cache = std::make_shared<std::optional<GuidanceScene>>();
  auto cached_rows = std::make_shared<std::int64_t>(-1);
  return [terms, scale, max_shift, scene = std::move(scene), trace, cache,
          cached_rows](const model::GuidanceStep& s) -> torch::Tensor {
    TORCH_CHECK(s.state != nullptr && s.denoise,
                "guidance: the step has no normalizer or denoiser");
    std::vector<const Term*> net, st;
    for (const auto& t : terms) {
      if (t->active(s.t)) (t->mode == GuidanceMode::kThroughNetwork ? net : st).push_back(t.get());
    }
    GuidanceTrace::Evaluation ev;
    ev.index = s.index;
    ev.t = s.t;
    ev.active_terms = static_cast<int>(net.size() + st.size());
    if ((net.empty() && st.empty()) || scale == 0.0) {
      torch::NoGradGuard no_grad;
      auto x0 = s.denoise(s.x_t);
      if (trace) trace->evaluations.push_back(ev);
      return x0;
    }
    const auto rows = s.x_t.size(0);
    constexpr std::int64_t kNeighbors = 10;
    const auto key = rows * 100 + s.x_t.size(1);
    if (!cache->has_value() || *cached_rows != key) {
      *cache = with_rows(scene_rows(scene, rows), s.agent_rows, kNeighbors).to(s.x_t.device());
      *cached_rows = key;
    }
    const GuidanceScene& sc = **cache;
    torch::AutoGradMode grad_on(true);
    torch::Tensor x_leaf, x0;
    if (!net.empty()) {
      x_leaf = s.x_t.detach().requires_grad_(true);
      x0 = s.denoise(x_leaf);
    } else {
      torch::NoGradGuard no_grad;
      x0 = s.denoise(s.x_t);
    }
    const double factor = scale * s.sigma * s.sigma / s.alpha;
    // Straight through, pace energies take their gradient in acceleration space (their position
    // gradient sits at the last point, which the identity Jacobian would move alone); through
    // the network the denoiser's Jacobian spreads it.
    auto weighted = [&](const std::vector<const Term*>& ts, const torch::Tensor& x0n,
                        bool straight) {
      auto in = input_from_metres(s.state->inverse(x0n), s.agent_rows, kNeighbors, &sc, s.t);
      // Energies with a Gauss-Newton step take min(1, f) of it, f = weight * scale * sigma^2 /
      // alpha the factor the shift applies to their gradient (a full step at most: beyond it
      // the step overshoots the bound). See EnergyInput::newton_metric.
      // [T, 2]: per point, as a per-step model scales its points (the official: one scale).
      const auto std_sq = s.state->ego_position_scale(in.ego.size(1), x0n.options()).pow(2);
      torch::Tensor e = torch::zeros({rows}, x0n.options());
      std::optional<EnergyInput> paced;  // acceleration-space gradient for pace energies
      for (const auto* t : ts) {
        const double f = t->weight * factor;
        in.newton_metric = std_sq * (f / std::min(1.0, f));
        if (straight && t->energy->acceleration_space()) {
          if (!paced) {
            paced = in;
            paced->ego = acceleration_space_gradient(in.ego);
          }
          e = e + t->weight * (*t->energy)(*paced);
        } else {
          e = e + t->weight * (*t->energy)(in);
        }
      }
      return e;
    };
    torch::Tensor net_shift = torch::zeros_like(x0), st_shift = torch::zeros_like(x0);
    double energy = 0.0;
    if (!net.empty()) {
      auto e = weighted(net, x0, false);
      energy += e.detach().mean().item<double>();
      auto g = torch::autograd::grad({e.sum()}, {x_leaf}, {}, false, false, true)[0];
      if (g.defined()) net_shift = factor * g.detach();
    }
    // Straight through, the terms act one after the other in the order given, each on the
    // estimate the straight-through ones before it moved (not the network's: its shift is of
    // x_t): two Gauss-Newton steps taken from the same estimate and added both fix a violation
    // they share (measured: speed with comfort alongside, a first 0.1-s step of 26 m/s median;
    // one after the other 3.0, unguided 5.7).
    for (const auto* t : st) {
      auto x0_leaf = (x0.detach() - st_shift).requires_grad_(true);
      auto e = weighted({t}, x0_leaf, true);
      energy += e.detach().mean().item<double>();
      auto g = torch::autograd::grad({e.sum()}, {x0_leaf}, {}, false, false, true)[0];
      if (!g.defined()) continue;
      auto step = factor * g.detach();
      step.select(2, 0).zero_();
      st_shift = st_shift + step;
    }
    torch::NoGradGuard no_grad;
    auto shift = net_shift + st_shift;
    shift.select(2, 0).zero_();  // the current states are re-imposed anyway
    // [1, P', 81, 2] metres per normalized unit, per point for a per-step model.
    const auto scale_m =
        s.state->position_scale(shift.size(1), shift.size(2), shift.options()).unsqueeze(0);
    auto shift_m = (shift.slice(-1, 0, 2) * scale_m).pow(2).sum(-1).sqrt();  // [R, P', 81]
    if (max_shift > 0.0) {
      auto clip = (max_shift / shift_m.clamp_min(1e-12)).clamp_max(1.0).unsqueeze(-1);
      shift = shift * clip;
      shift_m = shift_m * clip.squeeze(-1);
    }
    ev.energy = energy;
    ev.max_shift_m = shift_m.numel() ? shift_m.max().item<double>() : 0.0;
    if (trace) trace->evaluations.push_back(ev);
    return x0.detach() - shift;
  };
}

std::vector<TermEnergy> Guidance::evaluate(const torch::Tensor& prediction,
                                           const GuidanceScene& scene) const {
  TORCH_CHECK(prediction.dim() == 4 && prediction.size(1) >= 1 && prediction.size(3) == 4,
              "Guidance::evaluate: prediction must be [R, 11, T, 4], got ", prediction.sizes());
  const auto rows = prediction.size(0);
  const GuidanceScene sc = scene_rows(scene, rows).to(prediction.device());
  EnergyInput in;
  in.ego = prediction.select(1, 0);
  in.neighbors = prediction.slice(1, 1);
  in.scene = &sc;
  in.t = 0.0;
  std::vector<TermEnergy> out;
  for (const auto& t : terms_) {
    // The energies may take inner gradients (collision-official); no outer graph is kept.
    auto e = (*t->energy)(in).detach();
    out.push_back({t->energy->name(), t->weight, e});
  }
  return out;
}

GuidanceScene scene_from_inputs(const model::ModelInputs& raw, std::int64_t neighbors) {
  TORCH_CHECK(raw.neighbor_agents_past.defined() && raw.neighbor_agents_past.dim() == 4 &&
                  raw.neighbor_agents_past.size(1) >= neighbors &&
                  raw.neighbor_agents_past.size(3) >= 8,
              "scene_from_inputs: neighbor_agents_past must be [B, >= ", neighbors, ", T, 11]");
  auto now = raw.neighbor_agents_past.slice(1, 0, neighbors).select(2, -1);  // [B, N, 11]
  GuidanceScene s;
  s.neighbor_size =
      torch::stack({now.select(-1, 7), now.select(-1, 6)}, -1).detach();  // length, width
  s.neighbor_valid = now.slice(-1, 0, 4).ne(0).any(-1);
  if (raw.ego_current_state.defined() && raw.ego_current_state.dim() == 2 &&
      raw.ego_current_state.size(1) >= 8) {
    s.ego_motion = raw.ego_current_state.slice(1, 4, 8).detach();  // vx, vy, ax, ay
  }
  return s;
}

}  // namespace dplan::guidance

#include "dplan/aggregate/diagnostics.hpp"

#include <fmt/format.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <set>
#include <vector>

#include "dplan/core/error.hpp"
#include "dplan/core/progress.hpp"
#include "dplan/model/checkpoint.hpp"
#include "dplan/model/inference.hpp"
#include "dplan/planners/diffusion_planner.hpp"
#include "dplan/scenario/store.hpp"
#include "dplan/train/data.hpp"

namespace dplan::aggregate {

namespace {

using nlohmann::json;

// Running sums of one group.
struct Acc {
  std::size_t samples = 0;
  std::size_t neighbors = 0;
  // [predictor][horizon]: sums and counts (ego ADE/FDE per sample, neighbours per neighbour)
  std::array<std::array<double, 3>, 3> ego_ade{}, ego_fde{}, nb_ade{}, nb_fde{};
  std::array<std::size_t, 3> nb_fde_n{};
  std::array<std::size_t, 3> nb_ade_n{};
  std::vector<double> ego_first, nb_first;
  std::size_t backwards = 0, on_route = 0, target_on_route = 0;
  std::size_t turning = 0, turning_covered = 0;
};

double median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 == 1 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double seg_distance(double px, double py, double ax, double ay, double bx, double by) {
  const double dx = bx - ax, dy = by - ay;
  const double l2 = dx * dx + dy * dy;
  double t = l2 > 0 ? ((px - ax) * dx + (py - ay) * dy) / l2 : 0.0;
  t = std::clamp(t, 0.0, 1.0);
  return std::hypot(px - (ax + t * dx), py - (ay + t * dy));
}

// The point lies within a route lane: within half the lane's width of its centre line (the
// boundaries' offsets; 1.75 m where the lane has none).
bool on_route(const features::FeatureSample& s, double x, double y, double within_m = -1.0) {
  const std::size_t P = s.dims.lane_len;
  for (std::size_t r = 0; r < s.dims.route_num; ++r) {
    const float* lane = &s.route_lanes[r * P * 12];
    for (std::size_t k = 0; k + 1 < P; ++k) {
      const float* a = lane + k * 12;
      const float* b = lane + (k + 1) * 12;
      const bool va = a[0] != 0.0F || a[1] != 0.0F;
      const bool vb = b[0] != 0.0F || b[1] != 0.0F;
      if (!va || !vb) continue;
      double half = std::hypot(a[4], a[5]);
      if (!(half > 0.5)) half = 1.75;
      if (within_m >= 0.0) half = within_m;
      if (seg_distance(x, y, a[0], a[1], b[0], b[1]) <= half) return true;
    }
  }
  return false;
}

void add_sample(Acc& acc, const features::FeatureSample& s, const torch::Tensor& pred) {
  // pred: [11, 80, 4] (x, y, cos, sin), ego row 0.
  const auto p = pred.accessor<float, 3>();
  const std::size_t F = s.dims.future_len;
  const std::size_t T = s.dims.time_len;
  ++acc.samples;
  const double dt = 0.1;
  auto horizon_index = [&](double h) { return static_cast<std::size_t>(std::lround(h / dt)) - 1; };
  // Ego.
  {
    const float* tgt = s.ego_agent_future.data();
    const double vx = s.ego_current_state[4], vy = s.ego_current_state[5];
    for (std::size_t hi = 0; hi < 3; ++hi) {
      const std::size_t H = horizon_index(kHorizonsS[hi]);
      std::array<double, 3> ade{};
      for (std::size_t t = 0; t <= H && t < F; ++t) {
        const double tx = tgt[t * 3], ty = tgt[t * 3 + 1];
        const double tt = dt * static_cast<double>(t + 1);
        const std::array<double, 3> e = {std::hypot(p[0][t][0] - tx, p[0][t][1] - ty),
                                         std::hypot(vx * tt - tx, vy * tt - ty),
                                         std::hypot(tx, ty)};
        for (int k = 0; k < 3; ++k) {
          ade[k] += e[k];
          if (t == H) acc.ego_fde[k][hi] += e[k];
        }
      }
      for (int k = 0; k < 3; ++k) acc.ego_ade[k][hi] += ade[k] / static_cast<double>(H + 1);
    }
    acc.ego_first.push_back(std::hypot(p[0][0][0] - tgt[0], p[0][0][1] - tgt[1]));
    if (p[0][0][0] < -0.05F) ++acc.backwards;  // more than 5 cm behind (not standing noise)
    if (on_route(s, p[0][F - 1][0], p[0][F - 1][1])) ++acc.on_route;
    if (on_route(s, tgt[(F - 1) * 3], tgt[(F - 1) * 3 + 1])) ++acc.target_on_route;
    // A turning sample (the expert's heading changes by more than 30 degrees in 8 s): does the
    // route input show the turn, i.e. lie within 2.5 m of the expert's whole future?
    if (std::abs(tgt[(F - 1) * 3 + 2]) > 0.5236) {
      ++acc.turning;
      bool covered = true;
      for (std::size_t t = 0; t < F && covered; ++t)
        covered = on_route(s, tgt[t * 3], tgt[t * 3 + 1], 2.5);
      if (covered) ++acc.turning_covered;
    }
  }
  // Neighbours with a current state and a future.
  const std::size_t n_pred = static_cast<std::size_t>(pred.size(0)) - 1;
  for (std::size_t r = 0; r < n_pred && r < s.dims.agent_num; ++r) {
    const float* cur = &s.neighbor_agents_past[(r * T + (T - 1)) * 11];
    if (cur[0] == 0.0F && cur[1] == 0.0F && cur[2] == 0.0F && cur[3] == 0.0F) continue;
    const float* fut = &s.neighbor_agents_future[r * F * 3];
    auto valid = [&](std::size_t t) {
      return fut[t * 3] != 0.0F || fut[t * 3 + 1] != 0.0F || fut[t * 3 + 2] != 0.0F;
    };
    bool any = false;
    for (std::size_t t = 0; t < F; ++t) any = any || valid(t);
    if (!any) continue;
    ++acc.neighbors;
    acc.nb_first.push_back(std::hypot(p[1 + r][0][0] - cur[0], p[1 + r][0][1] - cur[1]));
    for (std::size_t hi = 0; hi < 3; ++hi) {
      const std::size_t H = horizon_index(kHorizonsS[hi]);
      std::array<double, 3> ade{};
      std::size_t n = 0;
      for (std::size_t t = 0; t <= H && t < F; ++t) {
        if (!valid(t)) continue;
        const double tx = fut[t * 3], ty = fut[t * 3 + 1];
        const double tt = dt * static_cast<double>(t + 1);
        const std::array<double, 3> e = {
            std::hypot(p[1 + r][t][0] - tx, p[1 + r][t][1] - ty),
            std::hypot(cur[0] + cur[4] * tt - tx, cur[1] + cur[5] * tt - ty),
            std::hypot(cur[0] - tx, cur[1] - ty)};
        for (int k = 0; k < 3; ++k) {
          ade[k] += e[k];
          if (t == H) acc.nb_fde[k][hi] += e[k];
        }
        if (t == H) ++acc.nb_fde_n[hi];
        ++n;
      }
      if (n == 0) continue;
      for (int k = 0; k < 3; ++k) acc.nb_ade[k][hi] += ade[k] / static_cast<double>(n);
      ++acc.nb_ade_n[hi];
    }
  }
}

GroupReport finish(const Acc& a) {
  GroupReport g;
  g.samples = a.samples;
  g.neighbors = a.neighbors;
  PredictorErrors* out[3] = {&g.model, &g.constant_velocity, &g.standing_still};
  const auto ns = static_cast<double>(std::max<std::size_t>(1, a.samples));
  for (int k = 0; k < 3; ++k) {
    for (std::size_t h = 0; h < 3; ++h) {
      out[k]->ego_ade[h] = a.ego_ade[k][h] / ns;
      out[k]->ego_fde[h] = a.ego_fde[k][h] / ns;
      out[k]->neighbor_ade[h] =
          a.nb_ade_n[h] > 0 ? a.nb_ade[k][h] / static_cast<double>(a.nb_ade_n[h]) : std::nan("");
      out[k]->neighbor_fde[h] =
          a.nb_fde_n[h] > 0 ? a.nb_fde[k][h] / static_cast<double>(a.nb_fde_n[h]) : std::nan("");
    }
  }
  g.ego_first_point_error_m = median(a.ego_first);
  g.neighbor_first_point_from_current_m = median(a.nb_first);
  g.ego_first_step_backwards = static_cast<double>(a.backwards) / ns;
  g.ego_end_on_route = static_cast<double>(a.on_route) / ns;
  g.target_end_on_route = static_cast<double>(a.target_on_route) / ns;
  g.turning_samples = a.turning;
  g.turning_route_covered =
      a.turning > 0 ? static_cast<double>(a.turning_covered) / static_cast<double>(a.turning)
                    : std::nan("");
  return g;
}

std::string scenario_of(const std::string& token) {
  const auto k = token.rfind('_');
  return k == std::string::npos ? token : token.substr(0, k);
}

}  // namespace

OpenLoopReport open_loop_diagnostics(const OpenLoopOptions& o) {
  if (o.data.empty()) throw ConfigError("diagnose", "data", "is required");
  if (o.batch < 1) throw ConfigError("diagnose", "batch", "must be >= 1");
  const std::string path = o.checkpoint.empty() ? planners::default_checkpoint() : o.checkpoint;
  const model::Checkpoint ck = model::load_checkpoint(path);
  model::DiffusionPlanner net = ck.make_model();
  const auto source = train::open_sample_source(o.data, {})();
  const std::size_t n_all = source->size();
  std::vector<std::size_t> picks;
  const std::size_t n = o.limit > 0 ? std::min(o.limit, n_all) : n_all;
  for (std::size_t i = 0; i < n; ++i) picks.push_back(i * n_all / n);

  std::vector<features::FeatureSample> samples;
  samples.reserve(picks.size());
  for (std::size_t i : picks) samples.push_back(source->get(i));
  std::map<std::string, std::vector<std::string>> tags;
  if (!o.store.empty()) {
    std::set<std::string> ids;
    for (const auto& s : samples) ids.insert(scenario_of(s.token));
    const auto store = scenario::ScenarioStore::open(o.store);
    scenario::StoreFilter f;
    f.ids.assign(ids.begin(), ids.end());
    for (const auto& e : store.list(f)) tags[e.id] = e.tags;
  }

  std::map<std::string, Acc> acc;
  auto gen = model::make_generator(o.seed);
  model::PlanOptions opt;
  opt.skip_missing_neighbors = false;  // batches of scenes
  ProgressLine progress("diagnose open-loop", samples.size());
  for (std::size_t b0 = 0; b0 < samples.size(); b0 += static_cast<std::size_t>(o.batch)) {
    const std::size_t b1 = std::min(samples.size(), b0 + static_cast<std::size_t>(o.batch));
    const std::vector<features::FeatureSample> batch(
        samples.begin() + static_cast<std::ptrdiff_t>(b0),
        samples.begin() + static_cast<std::ptrdiff_t>(b1));
    const model::ModelInputs raw = model::ModelInputs::from_map(train::collate(batch));
    const model::ModelInputs in = ck.normalization.observation.apply(raw);
    const model::PlanResult r = model::plan(net, ck.normalization.state, in, opt, gen);
    const torch::Tensor pred = r.prediction.to(torch::kCPU).contiguous();
    for (std::size_t k = 0; k < batch.size(); ++k) {
      const torch::Tensor pk = pred[static_cast<std::int64_t>(k)].contiguous();
      add_sample(acc["all"], batch[k], pk);
      const auto it = tags.find(scenario_of(batch[k].token));
      if (it != tags.end())
        for (const auto& t : it->second) add_sample(acc[t], batch[k], pk);
    }
    progress.advance(batch.size());
  }
  progress.finish();
  OpenLoopReport rep;
  for (const auto& [k, a] : acc) rep.groups[k] = finish(a);
  return rep;
}

std::string to_markdown(const OpenLoopReport& r) {
  std::string s;
  s += "| group | samples | neighbours ADE 1 / 3 / 8 s: model | const. velocity | standing | "
       "ego ADE 1 / 3 / 8 s: model | const. velocity | standing | nb. 0.1-s point from now | "
       "ego 0.1-s point error | ego 0.1-s point > 5 cm behind | 8-s point on route (expert) | "
       "turning "
       "samples: route covers the turn |\n";
  s += "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  auto three = [](const std::array<double, 3>& v) {
    return fmt::format("{:.2f} / {:.2f} / {:.2f}", v[0], v[1], v[2]);
  };
  std::vector<std::string> order;
  for (const auto& [k, g] : r.groups)
    if (k != "all") order.push_back(k);
  order.emplace_back("all");
  for (const auto& k : order) {
    const GroupReport& g = r.groups.at(k);
    s += fmt::format(
        "| {} | {} | {} | {} | {} | {} | {} | {} | {:.2f} m | {:.2f} m | {:.0f} % | {:.0f} % "
        "({:.0f} %) | {} |\n",
        k == "all" ? "**all**" : k, g.samples, three(g.model.neighbor_ade),
        three(g.constant_velocity.neighbor_ade), three(g.standing_still.neighbor_ade),
        three(g.model.ego_ade), three(g.constant_velocity.ego_ade), three(g.standing_still.ego_ade),
        g.neighbor_first_point_from_current_m, g.ego_first_point_error_m,
        100.0 * g.ego_first_step_backwards, 100.0 * g.ego_end_on_route,
        100.0 * g.target_end_on_route,
        g.turning_samples > 0
            ? fmt::format("{:.0f} % of {}", 100.0 * g.turning_route_covered, g.turning_samples)
            : std::string("none"));
  }
  return s;
}

std::string to_json(const OpenLoopReport& r) {
  json j = json::object();
  auto pe = [](const PredictorErrors& e) {
    return json{{"ego_ade", e.ego_ade},
                {"ego_fde", e.ego_fde},
                {"neighbor_ade", e.neighbor_ade},
                {"neighbor_fde", e.neighbor_fde}};
  };
  for (const auto& [k, g] : r.groups) {
    j[k] = {{"samples", g.samples},
            {"neighbors", g.neighbors},
            {"horizons_s", kHorizonsS},
            {"model", pe(g.model)},
            {"constant_velocity", pe(g.constant_velocity)},
            {"standing_still", pe(g.standing_still)},
            {"ego_first_point_error_m", g.ego_first_point_error_m},
            {"neighbor_first_point_from_current_m", g.neighbor_first_point_from_current_m},
            {"ego_first_step_backwards", g.ego_first_step_backwards},
            {"ego_end_on_route", g.ego_end_on_route},
            {"target_end_on_route", g.target_end_on_route},
            {"turning_samples", g.turning_samples},
            {"turning_route_covered", g.turning_route_covered}};
  }
  return j.dump(2);
}

}  // namespace dplan::aggregate

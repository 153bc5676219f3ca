#include "dplan/metrics/open_loop.hpp"

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "dplan/core/error.hpp"

namespace dplan::metrics {

using geometry::Vec2;

void OpenLoopConfig::validate() const {
  for (double h : horizons_s) {
    if (!(h > 0.0))
      throw ConfigError("open-loop config", "horizons_s", "horizons must be positive");
  }
  if (!(miss_threshold_m > 0.0))
    throw ConfigError("open-loop config", "miss_threshold_m", "must be positive");
}

namespace {

// Linear interpolation of a prediction at time t (clamped to its ends).
Vec2 prediction_at(const sim::Prediction& p, std::int64_t t) {
  if (t <= p.times_us.front()) return p.poses.front().position();
  if (t >= p.times_us.back()) return p.poses.back().position();
  const auto it = std::upper_bound(p.times_us.begin(), p.times_us.end(), t);
  const auto i = static_cast<std::size_t>(std::distance(p.times_us.begin(), it)) - 1;
  const double u = static_cast<double>(t - p.times_us[i]) /
                   static_cast<double>(p.times_us[i + 1] - p.times_us[i]);
  const Vec2 a = p.poses[i].position();
  const Vec2 b = p.poses[i + 1].position();
  return a + (b - a) * u;
}

struct Accumulator {
  std::size_t count = 0;
  double ade = 0.0;
  double fde = 0.0;
  std::size_t misses = 0;
};

}  // namespace

OpenLoopResult open_loop_metrics(const sim::SimulationHistory& h, const scenario::Scenario& sc,
                                 const OpenLoopConfig& cfg) {
  cfg.validate();
  OpenLoopResult r;
  r.num_plans = h.plans.size();
  const std::size_t nh = cfg.horizons_s.size();
  std::vector<Accumulator> ego_acc(nh);
  std::vector<Accumulator> pred_acc(nh);
  std::vector<std::size_t> steps(nh);
  for (std::size_t k = 0; k < nh; ++k) {
    steps[k] = static_cast<std::size_t>(std::llround(cfg.horizons_s[k] / sc.dt_s));
  }
  // A plan or prediction "reaches" a step when it ends no earlier than half a step before it.
  const auto tolerance_us = static_cast<std::int64_t>(0.5 * sc.dt_s * 1e6);

  std::unordered_map<std::int64_t, const scenario::Track*> tracks;
  for (const scenario::Track& t : sc.tracks) tracks.emplace(t.id, &t);
  const std::size_t num_steps = sc.num_steps();

  for (std::size_t i = 0; i < h.plans.size(); ++i) {
    const std::size_t s0 = h.start_step + i;
    if (s0 >= num_steps) break;
    const sim::PlannerOutput& plan = h.plans[i];
    for (std::size_t k = 0; k < nh; ++k) {
      const std::size_t last = s0 + steps[k];
      if (steps[k] == 0 || last >= num_steps) continue;
      const std::int64_t t_last = sc.timestamps_us[last];
      // Ego plan against the logged ego.
      if (!plan.trajectory.empty() && sc.ego.states[last].valid &&
          plan.trajectory.end_time_us() >= t_last - tolerance_us) {
        double sum = 0.0;
        std::size_t n = 0;
        double fde = 0.0;
        for (std::size_t s = s0 + 1; s <= last; ++s) {
          const scenario::EgoState& e = sc.ego.states[s];
          if (!e.valid) continue;
          const double d = geometry::distance(
              plan.trajectory.at(sc.timestamps_us[s]).rear_axle.position(), {e.x, e.y});
          sum += d;
          ++n;
          if (s == last) fde = d;
        }
        ego_acc[k].count += 1;
        ego_acc[k].ade += sum / static_cast<double>(n);
        ego_acc[k].fde += fde;
      }
      // Neighbour predictions against the logged tracks.
      for (const sim::Prediction& p : plan.predictions) {
        if (p.times_us.empty() || p.times_us.size() != p.poses.size()) continue;
        const auto it = tracks.find(p.track_id);
        if (it == tracks.end()) continue;
        const scenario::AgentState* final_state = it->second->at(last);
        if (final_state == nullptr || p.times_us.back() < t_last - tolerance_us) continue;
        double sum = 0.0;
        std::size_t n = 0;
        double fde = 0.0;
        for (std::size_t s = s0 + 1; s <= last; ++s) {
          const scenario::AgentState* st = it->second->at(s);
          const std::int64_t t = sc.timestamps_us[s];
          if (st == nullptr || t < p.times_us.front() - tolerance_us) continue;
          const double d = geometry::distance(prediction_at(p, t), {st->x, st->y});
          sum += d;
          ++n;
          if (s == last) fde = d;
        }
        if (n == 0) continue;
        pred_acc[k].count += 1;
        pred_acc[k].ade += sum / static_cast<double>(n);
        pred_acc[k].fde += fde;
        pred_acc[k].misses += fde > cfg.miss_threshold_m ? 1 : 0;
      }
    }
  }

  for (std::size_t k = 0; k < nh; ++k) {
    EgoHorizonError e;
    e.horizon_s = cfg.horizons_s[k];
    e.count = ego_acc[k].count;
    if (e.count > 0) {
      e.ade_m = ego_acc[k].ade / static_cast<double>(e.count);
      e.fde_m = ego_acc[k].fde / static_cast<double>(e.count);
    }
    r.ego.push_back(e);
    PredictionHorizonError p;
    p.horizon_s = cfg.horizons_s[k];
    p.count = pred_acc[k].count;
    if (p.count > 0) {
      p.ade_m = pred_acc[k].ade / static_cast<double>(p.count);
      p.fde_m = pred_acc[k].fde / static_cast<double>(p.count);
      p.miss_rate = static_cast<double>(pred_acc[k].misses) / static_cast<double>(p.count);
    }
    r.predictions.push_back(p);
  }
  return r;
}

}  // namespace dplan::metrics

#include "dplan/metrics/score.hpp"

#include <algorithm>
#include <functional>
#include <set>

#include "dplan/core/error.hpp"
#include "metrics/detail/metric_impl.hpp"

namespace dplan::metrics {

namespace {

using detail::EgoSeries;

// The logged ego at iterations 0 .. N-1, held over invalid steps (as the simulator records it).
std::vector<sim::EgoDynamicState> expert_from_scenario(const sim::SimulationHistory& h,
                                                       const scenario::Scenario& sc) {
  std::vector<sim::EgoDynamicState> out;
  const std::size_t last = sc.last_simulation_step();
  for (std::size_t k = h.start_step; k <= last && k < sc.ego.states.size(); ++k) {
    const auto& s = sc.ego.states[k];
    if (s.valid || out.empty()) {
      out.push_back(sim::EgoDynamicState::from_log(s, sc.timestamps_us[k]));
    } else {
      out.push_back(out.back());
      out.back().time_us = sc.timestamps_us[k];
    }
  }
  return out;
}

MetricResult missing(const char* name, const std::string& why) {
  MetricResult r;
  r.name = name;
  r.error = why;
  return r;
}

// Runs one metric; an exception leaves its score None, as nuPlan's metric engine does.
MetricResult run(const char* name, const std::function<MetricResult()>& fn) {
  try {
    return fn();
  } catch (const Error& e) {
    return missing(name, e.what());
  }
}

bool contains(const std::vector<std::string>& names, const std::string& n) {
  return std::find(names.begin(), names.end(), n) != names.end();
}

}  // namespace

const std::vector<std::string>& multiplier_metrics() {
  static const std::vector<std::string> names{kNoEgoAtFaultCollisions, kDrivableAreaCompliance,
                                              kEgoIsMakingProgress, kDrivingDirectionCompliance};
  return names;
}

const std::vector<std::string>& averaged_metrics() {
  static const std::vector<std::string> names{kEgoProgressAlongExpertRoute,
                                              kTimeToCollisionWithinBound, kSpeedLimitCompliance,
                                              kEgoIsComfortable};
  return names;
}

const MetricResult* ScenarioScore::find(const std::string& name) const {
  for (const MetricResult& m : metrics) {
    if (m.name == name) return &m;
  }
  return nullptr;
}

std::optional<double> ScenarioScore::metric_score(const std::string& name) const {
  const MetricResult* m = find(name);
  return m != nullptr ? m->score : std::nullopt;
}

double combine_scores(const std::vector<MetricResult>& metrics, const MetricsConfig& cfg) {
  auto weight = [&cfg](const std::string& name) {
    if (name == kEgoProgressAlongExpertRoute) return cfg.weight_progress;
    if (name == kTimeToCollisionWithinBound) return cfg.weight_ttc;
    if (name == kSpeedLimitCompliance) return cfg.weight_speed_limit;
    if (name == kEgoIsComfortable) return cfg.weight_comfort;
    return 1.0;  // nuPlan's default weight
  };
  double product = 1.0;
  double weighted = 0.0;
  double weights = 0.0;
  for (const MetricResult& m : metrics) {
    if (!m.score) continue;
    if (contains(multiplier_metrics(), m.name)) {
      product *= *m.score;
    } else {
      const double w = weight(m.name);
      weighted += w * *m.score;
      weights += w;
    }
  }
  return product * (weights != 0.0 ? weighted / weights : 0.0);
}

namespace {

// The first frame whose centre is on no lane of a route roadblock, once the ego was on one.
std::optional<std::size_t> first_off_route(const detail::LaneContext& lanes,
                                           const scenario::Scenario& sc) {
  if (sc.route.roadblock_ids.empty()) return std::nullopt;
  const std::unordered_set<scenario::ElementId> route(sc.route.roadblock_ids.begin(),
                                                      sc.route.roadblock_ids.end());
  bool was_on = false;
  for (std::size_t i = 0; i < lanes.ego_driven_route.size(); ++i) {
    bool on = false;
    for (const scenario::Lane* l : lanes.ego_driven_route[i])
      on = on || route.count(l->roadblock_id) > 0;
    if (on) was_on = true;
    if (!on && was_on) return i;
  }
  return std::nullopt;
}

}  // namespace

ScenarioScore score_scenario(const sim::SimulationHistory& h, const scenario::Scenario& sc,
                             const MetricsConfig& cfg) {
  cfg.validate();
  if (h.observations.size() != h.ego.size()) {
    throw Error("score_scenario: history has " + std::to_string(h.ego.size()) + " ego states but " +
                std::to_string(h.observations.size()) + " observations");
  }
  ScenarioScore out;
  out.scenario_id = h.scenario_id.empty() ? sc.id : h.scenario_id;
  out.tags = sc.tags;
  out.stats["num_samples"] = static_cast<double>(h.ego.size());
  const char* const order[] = {kNoEgoAtFaultCollisions,      kDrivableAreaCompliance,
                               kDrivingDirectionCompliance,  kEgoIsMakingProgress,
                               kEgoProgressAlongExpertRoute, kTimeToCollisionWithinBound,
                               kSpeedLimitCompliance,        kEgoIsComfortable};
  if (h.ego.empty()) {
    for (const char* name : order) out.metrics.push_back(missing(name, "empty history"));
    out.score = 0.0;
    return out;
  }

  const EgoSeries ego(h.ego, h.vehicle);
  // nuPlan's expert states carry the scenario's own vehicle (the log's), not the simulated one.
  const EgoSeries expert(h.expert.empty() ? expert_from_scenario(h, sc) : h.expert, sc.ego.vehicle);
  const detail::RouteQuery query(sc.map, cfg.fail_on_ambiguous_lane);

  std::optional<detail::LaneContext> lanes;
  std::string lane_error;
  try {
    lanes = detail::compute_lane_context(query, ego);
  } catch (const Error& e) {
    lane_error = std::string("ego_lane_change: ") + e.what();
  }
  auto with_lanes = [&](const char* name,
                        const std::function<MetricResult(const detail::LaneContext&)>& fn) {
    if (!lanes) return missing(name, lane_error);
    return run(name, [&] { return fn(*lanes); });
  };

  detail::CollisionContext collisions;
  MetricResult collision_result =
      with_lanes(kNoEgoAtFaultCollisions, [&](const detail::LaneContext& l) {
        return detail::no_ego_at_fault_collisions(h, ego, l, cfg, collisions);
      });
  const bool have_collisions = collision_result.score.has_value();
  out.metrics.push_back(std::move(collision_result));
  out.metrics.push_back(with_lanes(kDrivableAreaCompliance, [&](const detail::LaneContext& l) {
    return detail::drivable_area_compliance(ego, l, query, cfg, &out.onsets.off_drivable_area);
  }));
  out.metrics.push_back(with_lanes(kDrivingDirectionCompliance, [&](const detail::LaneContext& l) {
    return detail::driving_direction_compliance(ego, l, cfg);
  }));
  MetricResult progress = run(kEgoProgressAlongExpertRoute, [&] {
    if (expert.size() == 0) throw Error("no expert trajectory");
    return detail::ego_progress_along_expert_route(ego, expert, query, cfg);
  });
  out.metrics.push_back(detail::ego_is_making_progress(progress, cfg));
  out.metrics.push_back(std::move(progress));
  if (have_collisions) {
    out.metrics.push_back(
        with_lanes(kTimeToCollisionWithinBound, [&](const detail::LaneContext& l) {
          return detail::time_to_collision_within_bound(h, ego, l, collisions, query, cfg);
        }));
  } else {
    out.metrics.push_back(
        missing(kTimeToCollisionWithinBound, "no_ego_at_fault_collisions has no result"));
  }
  out.metrics.push_back(with_lanes(kSpeedLimitCompliance, [&](const detail::LaneContext& l) {
    return detail::speed_limit_compliance(ego, l, query, cfg);
  }));
  out.metrics.push_back(
      run(kEgoIsComfortable, [&] { return detail::ego_is_comfortable(ego, h.vehicle, cfg); }));

  if (!collisions.at_fault_timestamps.empty()) {
    const std::int64_t t = *std::min_element(collisions.at_fault_timestamps.begin(),
                                             collisions.at_fault_timestamps.end());
    const auto it = std::lower_bound(ego.time_us.begin(), ego.time_us.end(), t);
    out.onsets.at_fault_collision = static_cast<std::size_t>(it - ego.time_us.begin());
  }
  if (lanes) out.onsets.off_route = first_off_route(*lanes, sc);

  out.stats["ambiguous_lane_lookups"] = static_cast<double>(query.ambiguous_lookups());
  out.score = combine_scores(out.metrics, cfg);
  return out;
}

std::optional<std::size_t> FailureOnsets::first() const {
  std::optional<std::size_t> f;
  for (const auto& o : {at_fault_collision, off_drivable_area, off_route}) {
    if (o && (!f || *o < *f)) f = o;
  }
  return f;
}

Aggregate aggregate(const std::vector<ScenarioScore>& scores) {
  Aggregate a;
  a.num_scenarios = scores.size();
  if (scores.empty()) return a;
  std::map<std::string, double> type_sums;
  double total = 0.0;
  for (const ScenarioScore& s : scores) {
    total += s.score;
    for (const MetricResult& m : s.metrics) {
      auto& sum = a.metric_means[m.name];  // present even when every value is None
      if (m.score) sum += *m.score;
    }
    if (s.tags.empty()) {
      type_sums["untagged"] += s.score;
      ++a.type_counts["untagged"];
    }
    for (const std::string& tag : std::set<std::string>(s.tags.begin(), s.tags.end())) {
      type_sums[tag] += s.score;
      ++a.type_counts[tag];
    }
  }
  const auto n = static_cast<double>(scores.size());
  a.score = total / n;
  for (auto& [name, sum] : a.metric_means) sum /= n;
  for (const auto& [tag, sum] : type_sums)
    a.by_type[tag] = sum / static_cast<double>(a.type_counts[tag]);
  return a;
}

}  // namespace dplan::metrics

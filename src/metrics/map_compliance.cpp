// drivable_area_compliance, driving_direction_compliance and speed_limit_compliance (nuPlan's
// drivable_area_compliance.py, driving_direction_compliance.py, speed_limit_compliance.py).
#include <algorithm>
#include <cmath>
#include <limits>

#include "metrics/detail/metric_impl.hpp"

namespace dplan::metrics::detail {

using geometry::Vec2;

double mean_dt_us(const std::vector<std::int64_t>& time_us) {
  if (time_us.size() < 2) return std::numeric_limits<double>::quiet_NaN();
  double sum = 0.0;
  for (std::size_t i = 1; i < time_us.size(); ++i)
    sum += static_cast<double>(time_us[i] - time_us[i - 1]);
  return sum / static_cast<double>(time_us.size() - 1);
}

MetricResult drivable_area_compliance(const EgoSeries& ego, const LaneContext& lanes,
                                      const RouteQuery& query, const MetricsConfig& cfg,
                                      std::optional<std::size_t>* first_far) {
  MetricResult r;
  r.name = kDrivableAreaCompliance;
  const scenario::Map& map = query.map();
  const double threshold = cfg.drivable_area_max_violation_m;
  bool far = false;
  std::size_t frames_outside = 0;
  double max_distance = 0.0;
  for (std::size_t i = 0; i < ego.size(); ++i) {
    const RouteObjects& center = lanes.ego_driven_route[i];
    bool outside = false;
    for (std::size_t k = 0; k < 4; ++k) {
      const Vec2& corner = ego.corners[i][k];
      if (!lanes.corners_route[i][k].empty() ||
          map.layer_contains(scenario::Layer::kDrivableArea, corner)) {
        continue;
      }
      outside = true;
      // Far: not within the tolerance of the centre's lanes/connectors nor of the drivable area.
      double to_center = std::numeric_limits<double>::infinity();
      for (const scenario::Lane* obj : center)
        to_center = std::min(to_center, query.distance(*obj, corner));
      if (!center.empty() && to_center < threshold) continue;
      const double to_area = map.distance_to_layer(scenario::Layer::kDrivableArea, corner);
      if (std::isfinite(to_area)) max_distance = std::max(max_distance, to_area);
      if (!std::isfinite(to_area) || to_area >= threshold) {
        if (!far && first_far != nullptr) *first_far = i;
        far = true;
      }
    }
    frames_outside += outside ? 1 : 0;
  }
  r.score = far ? 0.0 : 1.0;
  r.stats["corners_in_drivable_area"] = frames_outside == 0 ? 1.0 : 0.0;
  r.stats["frames_with_corners_outside"] = static_cast<double>(frames_outside);
  r.stats["max_corner_distance_to_drivable_area"] = max_distance;
  return r;
}

MetricResult driving_direction_compliance(const EgoSeries& ego, const LaneContext& lanes,
                                          const MetricsConfig& cfg) {
  MetricResult r;
  r.name = kDrivingDirectionCompliance;
  const double mean_dt = mean_dt_us(ego.time_us);
  const double horizon = cfg.driving_direction_horizon_s * 1e6 / mean_dt;
  if (!std::isfinite(horizon)) {
    r.error = "needs at least two samples with distinct timestamps";  // nuPlan: int(nan) raises
    return r;
  }
  // int(): truncation, so a mean step slightly above 0.1 s gives 9 rather than 10.
  const auto n_horizon = static_cast<long long>(horizon);

  std::vector<double> progress;
  progress.reserve(ego.size());
  std::optional<scenario::ElementId> prev_id;
  std::optional<double> prev_distance;
  if (!lanes.ego_driven_route.empty() && !lanes.ego_driven_route[0].empty()) {
    prev_id = lanes.ego_driven_route[0].front()->id;
  }
  for (std::size_t i = 0; i < ego.size(); ++i) {
    const RouteObjects& objs = lanes.ego_driven_route[i];
    if (objs.empty()) {  // no lane: no direction, and the state is kept
      progress.push_back(0.0);
      continue;
    }
    const scenario::Lane* obj = objs.front();
    if (prev_id && obj->id == *prev_id) {
      const double d = project_distance(obj->centerline, ego.centers[i]);
      // nuPlan's `if prev is not None and distance_to_start`: 0 when exactly at the start.
      progress.push_back(prev_distance && d != 0.0 ? d - *prev_distance : 0.0);
      prev_distance = d;
    } else {
      // Entering a new lane resets: this frame and the next contribute 0.
      prev_distance.reset();
      progress.push_back(0.0);
      prev_id = obj->id;
    }
  }
  double min_window = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < progress.size(); ++i) {
    const std::size_t first =
        static_cast<long long>(i) - n_horizon > 0 ? i - static_cast<std::size_t>(n_horizon) : 0;
    double sum = 0.0;
    for (std::size_t k = first; k <= i; ++k) sum += progress[k];
    min_window = std::min(min_window, sum);
  }
  const double backwards = progress.empty() ? 0.0 : std::abs(min_window);
  if (backwards < cfg.driving_direction_compliance_m) {
    r.score = 1.0;
  } else if (backwards < cfg.driving_direction_violation_m) {
    r.score = 0.5;
  } else {
    r.score = 0.0;
  }
  r.stats["min_progress_along_driving_direction"] = -backwards;
  r.stats["n_horizon"] = static_cast<double>(n_horizon);
  return r;
}

MetricResult speed_limit_compliance(const EgoSeries& ego, const LaneContext& lanes,
                                    const RouteQuery& query, const MetricsConfig& cfg) {
  MetricResult r;
  r.name = kSpeedLimitCompliance;
  const scenario::Map& map = query.map();
  double overspeed_sum = 0.0;
  double max_overspeed = 0.0;
  std::size_t violating_frames = 0;
  for (std::size_t i = 0; i < ego.size(); ++i) {
    const RouteObjects& objs = lanes.ego_driven_route[i];
    if (objs.empty()) continue;
    std::vector<std::optional<double>> limits;
    if (!objs.front()->is_connector) {
      limits.push_back(objs.front()->speed_limit_mps);
    } else {
      // Connectors: the largest limit of every candidate's incoming and outgoing lanes.
      for (const scenario::Lane* c : objs) {
        for (const auto* edges : {&c->outgoing, &c->incoming}) {
          for (scenario::ElementId id : *edges) {
            const scenario::Lane* lane = map.lane(id);
            if (lane != nullptr) limits.push_back(lane->speed_limit_mps);
          }
        }
      }
    }
    // nuPlan's all(speed_limits): a missing or zero limit means no check. (A connector without
    // edges makes nuPlan's max([]) raise; here it is simply not checked.)
    if (limits.empty()) continue;
    const bool all_known =
        std::all_of(limits.begin(), limits.end(), [](const auto& l) { return l && *l != 0.0; });
    if (!all_known) continue;
    double limit = -std::numeric_limits<double>::infinity();
    for (const auto& l : limits) limit = std::max(limit, *l);
    const double over = ego.states[i].speed() - limit;
    if (over > 0.0) {
      overspeed_sum += over;
      max_overspeed = std::max(max_overspeed, over);
      ++violating_frames;
    }
  }
  r.stats["violating_frames"] = static_cast<double>(violating_frames);
  r.stats["max_overspeed_mps"] = max_overspeed;
  if (violating_frames == 0) {
    r.score = 1.0;
    return r;
  }
  const double dt_s = mean_dt_us(ego.time_us) * 1e-6;
  const double duration_s = static_cast<double>(ego.time_us.back() - ego.time_us.front()) * 1e-6;
  if (!(duration_s > 0.0)) {
    r.score = 1.0;  // nuPlan warns "Scenario duration is 0 or less!" and returns 1
    return r;
  }
  const double threshold = std::max(cfg.max_overspeed_mps, 1e-3);
  r.score = std::max(0.0, 1.0 - overspeed_sum * dt_s / (threshold * duration_s));
  return r;
}

}  // namespace dplan::metrics::detail

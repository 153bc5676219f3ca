// ego_progress_along_expert_route and ego_is_making_progress (nuPlan's
// ego_progress_along_expert_route.py and ego_is_making_progress.py).
#include <algorithm>

#include "metrics/detail/metric_impl.hpp"

namespace dplan::metrics::detail {

MetricResult ego_progress_along_expert_route(const EgoSeries& ego, const EgoSeries& expert,
                                             const RouteQuery& query, const MetricsConfig& cfg) {
  MetricResult r;
  r.name = kEgoProgressAlongExpertRoute;
  const auto simplified = get_route_simplified(get_route(query, expert.centers));
  if (simplified.empty()) {
    // The expert is never on a lane or connector (a car park): no route, full score.
    r.stats["expert_total_progress_along_route"] = 0.0;
    r.score = 1.0;
    return r;
  }
  const std::vector<RouteBlock> blocks = route_blocks(simplified, query.map());
  double ego_total = 0.0;
  for (double p : progress_along_route(query, blocks, ego.centers)) ego_total += p;
  double expert_total = 0.0;
  for (double p : progress_along_route(query, blocks, expert.centers)) expert_total += p;

  const double threshold = cfg.score_progress_threshold_m;
  double ratio = 0.0;
  if (ego_total < -threshold) {
    ratio = 0.0;  // driving backwards along the route
  } else {
    ratio = std::min(1.0, std::max(ego_total, threshold) / std::max(expert_total, threshold));
  }
  r.score = ratio;
  r.stats["expert_total_progress_along_route"] = expert_total;
  r.stats["ego_total_progress_along_route"] = ego_total;
  r.stats["ego_expert_progress_along_route_ratio"] = ratio;
  r.stats["route_blocks"] = static_cast<double>(blocks.size());
  return r;
}

MetricResult ego_is_making_progress(const MetricResult& progress, const MetricsConfig& cfg) {
  MetricResult r;
  r.name = kEgoIsMakingProgress;
  if (!progress.score) {
    r.error = "ego_progress_along_expert_route has no score";
    return r;
  }
  r.score = *progress.score >= cfg.min_progress_ratio ? 1.0 : 0.0;
  return r;
}

}  // namespace dplan::metrics::detail

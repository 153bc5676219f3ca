// The metric computations behind score_scenario, one function per nuPlan metric, sharing what
// nuPlan's lower-level metrics store for the higher-level ones (ego_lane_change's routes,
// no_ego_at_fault_collisions' collisions). Private to dplan_metrics.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <unordered_set>
#include <vector>

#include "dplan/metrics/config.hpp"
#include "dplan/metrics/score.hpp"
#include "metrics/detail/route_objects.hpp"

namespace dplan::metrics::detail {

/// The ego as nuPlan's metrics extract it from the history, one entry per sample.
struct EgoSeries {
  std::vector<sim::EgoDynamicState> states;
  std::vector<std::int64_t> time_us;
  std::vector<geometry::Vec2> centers;
  std::vector<geometry::Pose2> center_poses;
  std::vector<geometry::OrientedBox> footprints;
  std::vector<std::array<geometry::Vec2, 4>> corners;

  EgoSeries(std::vector<sim::EgoDynamicState> ego, const scenario::VehicleParameters& vehicle);
  std::size_t size() const { return states.size(); }
};

/// What nuPlan's ego_lane_change metric computes and stores for the others.
struct LaneContext {
  std::vector<RouteObjects> ego_driven_route;  ///< get_route on the ego centres
  std::vector<CornerRouteObjects> corners_route;
  std::unordered_set<std::int64_t> timestamps_in_common_or_connected;
};
LaneContext compute_lane_context(const RouteQuery& query, const EgoSeries& ego);

enum class CollisionType {
  kStoppedEgo = 0,
  kStoppedTrack = 1,
  kActiveFront = 2,
  kActiveRear = 3,
  kActiveLateral = 4
};

struct CollisionData {
  std::int64_t track_id = 0;
  double ego_delta_v = 0.0;
  CollisionType type = CollisionType::kStoppedEgo;
  scenario::AgentCategory category = scenario::AgentCategory::kVehicle;
};

/// New collisions at one timestamp.
struct Collisions {
  std::int64_t timestamp = 0;
  std::vector<CollisionData> tracks;
};

/// What no_ego_at_fault_collisions stores for time_to_collision_within_bound.
struct CollisionContext {
  std::vector<Collisions> all;
  std::vector<std::int64_t> at_fault_timestamps;
};

/// nuPlan's arccos of the normalised dot product between the pose heading and the vector to p
/// (NaN when p is at the pose or rounding pushes the dot product past 1, as numpy).
double relative_angle(const geometry::Pose2& pose, const geometry::Vec2& p);
/// oriented_box.in_collision: circumscribed-circle reject, then exact intersection.
bool in_collision(const geometry::OrientedBox& a, const geometry::OrientedBox& b);
/// LineString(a, b).intersects(box polygon): touching counts.
bool segment_intersects_box(const geometry::Vec2& a, const geometry::Vec2& b,
                            const geometry::OrientedBox& box);

MetricResult no_ego_at_fault_collisions(const sim::SimulationHistory& history, const EgoSeries& ego,
                                        const LaneContext& lanes, const MetricsConfig& cfg,
                                        CollisionContext& out);
MetricResult time_to_collision_within_bound(const sim::SimulationHistory& history,
                                            const EgoSeries& ego, const LaneContext& lanes,
                                            const CollisionContext& collisions,
                                            const RouteQuery& query, const MetricsConfig& cfg);
/// `first_far` (when given) receives the first frame with a corner far outside the area.
MetricResult drivable_area_compliance(const EgoSeries& ego, const LaneContext& lanes,
                                      const RouteQuery& query, const MetricsConfig& cfg,
                                      std::optional<std::size_t>* first_far = nullptr);
MetricResult driving_direction_compliance(const EgoSeries& ego, const LaneContext& lanes,
                                          const MetricsConfig& cfg);
MetricResult speed_limit_compliance(const EgoSeries& ego, const LaneContext& lanes,
                                    const RouteQuery& query, const MetricsConfig& cfg);
MetricResult ego_progress_along_expert_route(const EgoSeries& ego, const EgoSeries& expert,
                                             const RouteQuery& query, const MetricsConfig& cfg);
MetricResult ego_is_making_progress(const MetricResult& progress, const MetricsConfig& cfg);
MetricResult ego_is_comfortable(const EgoSeries& ego, const scenario::VehicleParameters& vehicle,
                                const MetricsConfig& cfg);

/// The six comfort signals as nuPlan's extractors produce them (filtered, rounded to 8
/// decimals). Each throws dplan::Error where nuPlan's extractor raises (too few samples for the
/// polynomial order, timestamps not increasing).
enum class ComfortSignal { kLonAccel, kLatAccel, kMagJerk, kLonJerk, kYawRate, kYawAccel };
std::vector<double> comfort_signal(ComfortSignal signal, const EgoSeries& ego,
                                   const scenario::VehicleParameters& vehicle);

/// Mean of consecutive differences of integer timestamps, in microseconds (NaN with < 2).
double mean_dt_us(const std::vector<std::int64_t>& time_us);

}  // namespace dplan::metrics::detail

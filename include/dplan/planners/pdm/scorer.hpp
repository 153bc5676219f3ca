// PDM's scorer (PDMScorer): nuPlan's closed-loop metrics re-implemented on the simulated proposals
// against the forecast: multipliers no at-fault collision, drivable area and driving direction,
// weighted progress (5), time to collision (5) and comfort (2)
// (../shared/spec/nuplan_closed_loop.md, section 4.6).
//
//   pdm::PdmScorer scorer(config, vehicle);
//   std::vector<double> scores = scorer.score(states, observation, centerline, drivable, map);
//   std::size_t best = pdm::argmax(scores);                 // first index on ties
//   double t = scorer.time_to_at_fault_collision_s(best);   // inf when none
#pragma once

#include <array>
#include <limits>
#include <string>
#include <vector>

#include "dplan/planners/pdm/comfort.hpp"
#include "dplan/planners/pdm/drivable_area.hpp"
#include "dplan/planners/pdm/observation.hpp"
#include "dplan/planners/pdm/path.hpp"

namespace dplan::planners::pdm {

struct ScorerConfig {
  double progress_weight = 5.0;
  double ttc_weight = 5.0;
  double comfort_weight = 2.0;
  double driving_direction_compliance_threshold_m = 2.0;
  double driving_direction_violation_threshold_m = 6.0;
  double ttc_stopped_speed_threshold_mps = 5e-3;
  double collision_stopped_speed_threshold_mps = 5e-2;
  double progress_distance_threshold_m = 0.1;
  std::vector<int> ttc_future_steps = {0, 3, 6, 9};  ///< np.arange(0, 10, 3)
  double ahead_angle_deg = 30.0;
  double behind_angle_deg = 150.0;
  double interval_s = 0.1;
  ComfortConfig comfort;
  void validate() const;
  std::string to_string() const;
};

/// nuPlan's collision classes.
enum class CollisionType { kStoppedEgo, kStoppedTrack, kActiveFront, kActiveRear, kActiveLateral };
const char* to_string(CollisionType t);

/// get_collision_type: ego state (rear axle), ego box, the track and its forecast box.
CollisionType collision_type(const sim::EgoDynamicState& ego, const geometry::OrientedBox& ego_box,
                             const PdmObservation::Entry& track,
                             const geometry::OrientedBox& track_box,
                             double stopped_speed_threshold = 5e-2,
                             double behind_angle_deg = 150.0);

/// Angle between the heading of `pose` and the direction to `target`, rad (nuPlan's
/// get_agent_relative_angle; the cosine is clamped to [-1, 1]).
double relative_angle(const geometry::Pose2& pose, const geometry::Vec2& target);

/// Index of the largest value, the first on ties (numpy.argmax).
std::size_t argmax(const std::vector<double>& values);

class PdmScorer {
 public:
  enum Area { kMultipleLanes = 0, kNonDrivableArea = 1, kOncomingTraffic = 2 };

  PdmScorer(ScorerConfig config, scenario::VehicleParameters vehicle);

  /// Scores [proposal][step] simulated states (41 per proposal, 0.1 s apart).
  std::vector<double> score(const std::vector<std::vector<sim::EgoDynamicState>>& states,
                            const PdmObservation& observation, const PdmPath& centerline,
                            const DrivableAreaMap& drivable, const scenario::Map& map);

  const ScorerConfig& config() const { return config_; }
  // Per proposal, after score():
  double no_at_fault_collision(std::size_t p) const { return multi_.at(p)[0]; }
  double drivable_area_compliance(std::size_t p) const { return multi_.at(p)[1]; }
  double driving_direction_compliance(std::size_t p) const { return multi_.at(p)[2]; }
  double progress_raw(std::size_t p) const { return progress_raw_.at(p); }
  double progress(std::size_t p) const { return weighted_.at(p)[0]; }  ///< normalised
  double ttc(std::size_t p) const { return weighted_.at(p)[1]; }
  double comfort(std::size_t p) const { return weighted_.at(p)[2]; }
  bool area(std::size_t p, int step, Area a) const;
  /// Step of the earliest at-fault collision times 0.1 s; infinity when none.
  double time_to_at_fault_collision_s(std::size_t p) const;
  double time_to_ttc_infraction_s(std::size_t p) const;

 private:
  void compute_areas(const DrivableAreaMap& drivable);
  void compute_collisions(const PdmObservation& obs);
  void compute_ttc(const PdmObservation& obs, const scenario::Map& map);
  void compute_progress(const PdmPath& centerline);
  void compute_driving_direction();
  void compute_comfort();

  ScorerConfig config_;
  scenario::VehicleParameters vehicle_;
  ComfortEvaluator comfort_;
  const std::vector<std::vector<sim::EgoDynamicState>>* states_ = nullptr;
  std::vector<std::vector<geometry::OrientedBox>> boxes_;  // [p][t] ego footprints
  std::vector<std::vector<std::array<bool, 3>>> areas_;    // [p][t]
  std::vector<std::array<double, 3>> multi_;               // collision, drivable, direction
  std::vector<std::array<double, 3>> weighted_;            // progress, ttc, comfort
  std::vector<double> progress_raw_;
  std::vector<double> collision_step_;
  std::vector<double> ttc_step_;
};

}  // namespace dplan::planners::pdm

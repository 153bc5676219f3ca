#include "dplan/planners/pdm/scorer.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "dplan/core/error.hpp"
#include "planners/pdm/detail/fast_geometry.hpp"

namespace dplan::planners::pdm {

using geometry::OrientedBox;
using geometry::Vec2;

void ScorerConfig::validate() const {
  if (!(progress_weight >= 0.0) || !(ttc_weight >= 0.0) || !(comfort_weight >= 0.0) ||
      !(progress_weight + ttc_weight + comfort_weight > 0.0)) {
    throw ConfigError("pdm scorer", "weights", "must be >= 0 with a positive sum");
  }
  if (!(driving_direction_compliance_threshold_m < driving_direction_violation_threshold_m)) {
    throw ConfigError("pdm scorer", "driving_direction thresholds",
                      "compliance must be < violation");
  }
  if (!(interval_s > 0.0)) throw ConfigError("pdm scorer", "interval_s", "must be > 0");
  for (int s : ttc_future_steps) {
    if (s < 0) throw ConfigError("pdm scorer", "ttc_future_steps", "must be >= 0");
  }
  comfort.validate();
}

std::string ScorerConfig::to_string() const {
  std::ostringstream s;
  s << "ScorerConfig(weights=(progress " << progress_weight << ", ttc " << ttc_weight
    << ", comfort " << comfort_weight << "), driving_direction=("
    << driving_direction_compliance_threshold_m << ", " << driving_direction_violation_threshold_m
    << "), ttc_stopped_speed=" << ttc_stopped_speed_threshold_mps
    << ", collision_stopped_speed=" << collision_stopped_speed_threshold_mps
    << ", progress_distance_threshold=" << progress_distance_threshold_m << ", ttc_future_steps=[";
  for (std::size_t i = 0; i < ttc_future_steps.size(); ++i)
    s << (i ? ", " : "") << ttc_future_steps[i];
  s << "], ahead_angle_deg=" << ahead_angle_deg << ", behind_angle_deg=" << behind_angle_deg
    << ", interval_s=" << interval_s << ", " << comfort.to_string() << ")";
  return s.str();
}

const char* to_string(CollisionType t) {
  switch (t) {
    case CollisionType::kStoppedEgo:
      return "stopped_ego";
    case CollisionType::kStoppedTrack:
      return "stopped_track";
    case CollisionType::kActiveFront:
      return "active_front";
    case CollisionType::kActiveRear:
      return "active_rear";
    case CollisionType::kActiveLateral:
      return "active_lateral";
  }
  return "?";
}

double relative_angle(const geometry::Pose2& pose, const Vec2& target) {
  const Vec2 d = target - pose.position();
  const double n = d.norm();
  if (!(n > 0.0)) return std::numeric_limits<double>::quiet_NaN();  // numpy: 0 / 0
  const double dot = std::cos(pose.heading) * (d.x / n) + std::sin(pose.heading) * (d.y / n);
  return std::acos(std::clamp(dot, -1.0, 1.0));
}

std::size_t argmax(const std::vector<double>& values) {
  if (values.empty()) throw Error("argmax of an empty vector");
  return static_cast<std::size_t>(
      std::distance(values.begin(), std::max_element(values.begin(), values.end())));
}

namespace {

constexpr double kDegToRad = geometry::kPi / 180.0;

bool is_ahead(const geometry::Pose2& ego, const Vec2& track, double deg) {
  return relative_angle(ego, track) < deg * kDegToRad;
}
bool is_behind(const geometry::Pose2& ego, const Vec2& track, double deg) {
  return relative_angle(ego, track) > deg * kDegToRad;
}

}  // namespace

CollisionType collision_type(const sim::EgoDynamicState& ego, const OrientedBox& ego_box,
                             const PdmObservation::Entry& track, const OrientedBox& track_box,
                             double stopped_speed_threshold, double behind_angle_deg) {
  if (ego.speed() <= stopped_speed_threshold) return CollisionType::kStoppedEgo;
  if (!track.is_agent || track.speed <= stopped_speed_threshold)
    return CollisionType::kStoppedTrack;
  if (is_behind(ego.rear_axle, track_box.center.position(), behind_angle_deg))
    return CollisionType::kActiveRear;
  const auto c = ego_box.corners();
  if (detail::segment_intersects_box(c[OrientedBox::kFrontLeft], c[OrientedBox::kFrontRight],
                                     track_box)) {
    return CollisionType::kActiveFront;
  }
  return CollisionType::kActiveLateral;
}

PdmScorer::PdmScorer(ScorerConfig config, scenario::VehicleParameters vehicle)
    : config_(std::move(config)), vehicle_(std::move(vehicle)), comfort_(config_.comfort) {
  config_.validate();
  vehicle_.validate();
}

bool PdmScorer::area(std::size_t p, int step, Area a) const {
  return areas_.at(p).at(static_cast<std::size_t>(step))[static_cast<std::size_t>(a)];
}

double PdmScorer::time_to_at_fault_collision_s(std::size_t p) const {
  return collision_step_.at(p) * config_.interval_s;
}

double PdmScorer::time_to_ttc_infraction_s(std::size_t p) const {
  return ttc_step_.at(p) * config_.interval_s;
}

std::vector<double> PdmScorer::score(const std::vector<std::vector<sim::EgoDynamicState>>& states,
                                     const PdmObservation& observation, const PdmPath& centerline,
                                     const DrivableAreaMap& drivable, const scenario::Map& map) {
  if (states.empty()) throw Error("PdmScorer::score: no proposals");
  const std::size_t horizon = states.front().size();
  for (const auto& s : states) {
    if (s.size() != horizon || horizon < 2)
      throw Error("PdmScorer::score: proposals need equal lengths >= 2");
  }
  states_ = &states;
  const std::size_t n = states.size();
  boxes_.assign(n, {});
  for (std::size_t p = 0; p < n; ++p) {
    boxes_[p].reserve(horizon);
    for (const auto& s : states[p]) boxes_[p].push_back(s.footprint(vehicle_));
  }
  areas_.assign(n, std::vector<std::array<bool, 3>>(horizon, {false, false, false}));
  multi_.assign(n, {0.0, 0.0, 0.0});
  weighted_.assign(n, {0.0, 0.0, 0.0});
  progress_raw_.assign(n, 0.0);
  collision_step_.assign(n, std::numeric_limits<double>::infinity());
  ttc_step_.assign(n, std::numeric_limits<double>::infinity());

  compute_areas(drivable);
  compute_collisions(observation);
  compute_driving_direction();
  for (std::size_t p = 0; p < n; ++p) {
    bool off_road = false;
    for (const auto& a : areas_[p]) off_road = off_road || a[kNonDrivableArea];
    multi_[p][1] = off_road ? 0.0 : 1.0;
  }
  compute_progress(centerline);
  compute_ttc(observation, map);
  compute_comfort();

  // Aggregate: multipliers times the weighted average; progress normalised by the best one.
  std::vector<double> product(n);
  std::vector<double> raw(n);
  for (std::size_t p = 0; p < n; ++p) {
    product[p] = multi_[p][0] * multi_[p][1] * multi_[p][2];
    raw[p] = progress_raw_[p] * product[p];
  }
  const double max_raw = *std::max_element(raw.begin(), raw.end());
  for (std::size_t p = 0; p < n; ++p) {
    if (max_raw > config_.progress_distance_threshold_m) {
      weighted_[p][0] = raw[p] / max_raw;
    } else {
      weighted_[p][0] = product[p] == 0.0 ? 0.0 : 1.0;
    }
  }
  const double weight_sum = config_.progress_weight + config_.ttc_weight + config_.comfort_weight;
  std::vector<double> out(n);
  for (std::size_t p = 0; p < n; ++p) {
    const double weighted =
        (weighted_[p][0] * config_.progress_weight + weighted_[p][1] * config_.ttc_weight +
         weighted_[p][2] * config_.comfort_weight) /
        weight_sum;
    out[p] = product[p] * weighted;
  }
  return out;
}

void PdmScorer::compute_areas(const DrivableAreaMap& drivable) {
  std::array<std::vector<std::size_t>, 5> in;
  for (std::size_t p = 0; p < boxes_.size(); ++p) {
    for (std::size_t t = 0; t < boxes_[p].size(); ++t) {
      const OrientedBox& box = boxes_[p][t];
      const auto corners = box.corners();
      for (std::size_t k = 0; k < 4; ++k) drivable.containing(corners[k], &in[k]);
      drivable.containing(box.center.position(), &in[4]);
      // Polygons holding at least one corner, and whether one holds all four.
      std::vector<std::size_t> any;
      int corners_inside = 0;
      for (std::size_t k = 0; k < 4; ++k) {
        if (!in[k].empty()) ++corners_inside;
        any.insert(any.end(), in[k].begin(), in[k].end());
      }
      std::sort(any.begin(), any.end());
      bool all_four = false;
      std::size_t distinct = 0;
      for (std::size_t i = 0; i < any.size();) {
        std::size_t j = i;
        while (j < any.size() && any[j] == any[i]) ++j;
        ++distinct;
        if (j - i == 4) all_four = true;
        i = j;
      }
      auto& a = areas_[p][t];
      a[kMultipleLanes] = distinct > 1 && !all_four;
      a[kNonDrivableArea] = corners_inside < 4;
      bool center_on_route = false;
      for (std::size_t i : in[4]) center_on_route = center_on_route || drivable.on_route(i);
      a[kOncomingTraffic] = !center_on_route;
    }
  }
}

void PdmScorer::compute_collisions(const PdmObservation& obs) {
  const auto& states = *states_;
  const auto& entries = obs.entries();
  std::vector<std::size_t> hits;
  for (std::size_t p = 0; p < states.size(); ++p) {
    std::vector<ObjectToken> ignored = obs.collided_tokens();
    double score = 1.0;
    for (std::size_t t = 0; t < states[p].size(); ++t) {
      hits.clear();
      obs.intersecting_objects(static_cast<int>(t), boxes_[p][t], &hits);
      for (std::size_t i : hits) {
        const auto& e = entries[i];
        if (std::find(ignored.begin(), ignored.end(), e.token) != ignored.end()) continue;
        const bool lanes_or_offroad =
            areas_[p][t][kMultipleLanes] || areas_[p][t][kNonDrivableArea];
        const CollisionType type =
            collision_type(states[p][t], boxes_[p][t], e, obs.box(i, static_cast<int>(t)),
                           config_.collision_stopped_speed_threshold_mps, config_.behind_angle_deg);
        const bool front_or_stopped =
            type == CollisionType::kActiveFront || type == CollisionType::kStoppedTrack;
        if (front_or_stopped || (lanes_or_offroad && type == CollisionType::kActiveLateral)) {
          score = std::min(score, e.is_agent ? 0.0 : 0.5);
          collision_step_[p] = std::min(collision_step_[p], static_cast<double>(t));
        } else {
          ignored.push_back(e.token);
        }
      }
    }
    multi_[p][0] = score;
  }
}

void PdmScorer::compute_driving_direction() {
  const auto& states = *states_;
  for (std::size_t p = 0; p < states.size(); ++p) {
    double best = 0.0;
    double run = 0.0;
    bool previous = false;
    for (std::size_t t = 0; t < states[p].size(); ++t) {
      const bool oncoming = areas_[p][t][kOncomingTraffic];
      if (t > 0 && oncoming != previous) run = 0.0;  // np.split where the mask changes
      if (oncoming && t > 0) {
        const Vec2 d = boxes_[p][t].center.position() - boxes_[p][t - 1].center.position();
        run += std::sqrt(d.x * d.x + d.y * d.y);
      }
      best = std::max(best, run);
      previous = oncoming;
    }
    multi_[p][2] = best < config_.driving_direction_compliance_threshold_m  ? 1.0
                   : best < config_.driving_direction_violation_threshold_m ? 0.5
                                                                            : 0.0;
  }
}

void PdmScorer::compute_progress(const PdmPath& centerline) {
  for (std::size_t p = 0; p < boxes_.size(); ++p) {
    if (centerline.empty()) {
      progress_raw_[p] = 0.0;
      continue;
    }
    const double start = centerline.project(boxes_[p].front().center.position());
    const double end = centerline.project(boxes_[p].back().center.position());
    progress_raw_[p] = std::max(0.0, end - start);  // tuplan b51d5d0: "clip negative progress"
  }
}

void PdmScorer::compute_ttc(const PdmObservation& obs, const scenario::Map& map) {
  const auto& states = *states_;
  const auto& entries = obs.entries();
  const int max_step = static_cast<int>(obs.num_maps()) * obs.config().sample_resolution - 1;
  std::vector<std::size_t> hits;
  for (std::size_t p = 0; p < states.size(); ++p) {
    std::vector<ObjectToken> ignored = obs.collided_tokens();
    double score = 1.0;
    for (std::size_t t = 0; t < states[p].size(); ++t) {
      const sim::EgoDynamicState& s = states[p][t];
      const double speed = std::hypot(s.v_lon, s.v_lat);
      if (speed < config_.ttc_stopped_speed_threshold_mps) continue;  // every hit would be skipped
      const Vec2 dxy{std::cos(s.rear_axle.heading) * speed, std::sin(s.rear_axle.heading) * speed};
      for (int future : config_.ttc_future_steps) {
        const int step = static_cast<int>(t) + future;
        if (step > max_step) continue;
        const double dt = static_cast<double>(future) * config_.interval_s;
        OrientedBox box = boxes_[p][t];
        box.center.x += dxy.x * dt;
        box.center.y += dxy.y * dt;
        hits.clear();
        obs.intersecting_objects(step, box, &hits);
        for (std::size_t i : hits) {
          const auto& e = entries[i];
          if (std::find(ignored.begin(), ignored.end(), e.token) != ignored.end()) continue;
          const bool lanes_or_offroad =
              areas_[p][t][kMultipleLanes] || areas_[p][t][kNonDrivableArea];
          const Vec2 track = obs.centroid(i, step);
          const bool ahead = is_ahead(s.rear_axle, track, config_.ahead_angle_deg);
          const bool fail =
              ahead || ((lanes_or_offroad || map.in_intersection(s.rear_axle.position())) &&
                        !is_behind(s.rear_axle, track, config_.behind_angle_deg));
          if (fail) {
            score = 0.0;
            ttc_step_[p] = std::min(ttc_step_[p], static_cast<double>(t));
          } else {
            ignored.push_back(e.token);
          }
        }
      }
    }
    weighted_[p][1] = score;
  }
}

void PdmScorer::compute_comfort() {
  const auto& states = *states_;
  for (std::size_t p = 0; p < states.size(); ++p) {
    weighted_[p][2] = comfort_.is_comfortable(states[p], config_.interval_s) ? 1.0 : 0.0;
  }
}

}  // namespace dplan::planners::pdm

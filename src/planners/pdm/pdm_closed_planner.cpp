#include "dplan/planners/pdm_closed_planner.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "dplan/core/error.hpp"

namespace dplan::planners {

using scenario::ElementId;
using scenario::Lane;

void PdmClosedConfig::validate() const {
  if (proposal_num_poses < 2) throw ConfigError("pdm-closed", "proposal_num_poses", "must be >= 2");
  if (trajectory_num_poses < proposal_num_poses) {
    throw ConfigError("pdm-closed", "trajectory_num_poses", "must be >= proposal_num_poses");
  }
  if (!(interval_s > 0.0)) throw ConfigError("pdm-closed", "interval_s", "must be > 0");
  for (double o : lateral_offsets_m) {
    if (!std::isfinite(o)) throw ConfigError("pdm-closed", "lateral_offsets_m", "must be finite");
  }
  if (!(map_radius_m > 0.0)) throw ConfigError("pdm-closed", "map_radius_m", "must be > 0");
  if (centerline_search_depth < 1)
    throw ConfigError("pdm-closed", "centerline_search_depth", "must be >= 1");
  if (leading_agent_update_rate < 1)
    throw ConfigError("pdm-closed", "leading_agent_update_rate", "must be >= 1");
  if (observation_sample_resolution < 1) {
    throw ConfigError("pdm-closed", "observation_sample_resolution", "must be >= 1");
  }
  idm.validate();
  forecast.validate();
  route_correction.validate();
  scorer.validate();
  emergency_brake.validate();
  tracker.validate();
  motion_model.validate();
}

std::string PdmClosedConfig::to_string() const {
  std::ostringstream s;
  s << "PdmClosedConfig(trajectory_num_poses=" << trajectory_num_poses
    << ", proposal_num_poses=" << proposal_num_poses << ", interval_s=" << interval_s
    << ", lateral_offsets_m=[";
  for (std::size_t i = 0; i < lateral_offsets_m.size(); ++i)
    s << (i ? ", " : "") << lateral_offsets_m[i];
  s << "], map_radius_m=" << map_radius_m << ", centerline_search_depth=" << centerline_search_depth
    << ", leading_agent_update_rate=" << leading_agent_update_rate
    << ", corridor_vertex_substring=" << (corridor_vertex_substring ? "true" : "false")
    << ", observation_sample_resolution=" << observation_sample_resolution << ", "
    << idm.to_string() << ", " << forecast.to_string() << ", " << route_correction.to_string()
    << ", " << scorer.to_string() << ", " << emergency_brake.to_string() << ")";
  return s.str();
}

namespace {

// The top-level sampling numbers are the source of truth for the pieces that repeat them.
PdmClosedConfig resolve(PdmClosedConfig c) {
  c.validate();
  c.forecast.map_radius_m = c.map_radius_m;
  c.forecast.interval_s = c.interval_s;
  c.forecast.proposal_num_poses = c.proposal_num_poses;
  c.forecast.trajectory_num_poses = c.trajectory_num_poses;
  c.forecast.sample_resolution = c.observation_sample_resolution;
  c.scorer.interval_s = c.interval_s;
  c.tracker.discretization_time_s = c.interval_s;  // tuplan sets the tracker's dt to the proposals'
  c.validate();
  return c;
}

pdm::GeneratorConfig generator_config(const PdmClosedConfig& c) {
  pdm::GeneratorConfig g;
  g.proposal_num_poses = c.proposal_num_poses;
  g.trajectory_num_poses = c.trajectory_num_poses;
  g.interval_s = c.interval_s;
  g.leading_agent_update_rate = c.leading_agent_update_rate;
  g.vertex_substring = c.corridor_vertex_substring;
  return g;
}

}  // namespace

PdmClosedPlanner::PdmClosedPlanner(PdmClosedConfig config)
    : config_(resolve(std::move(config))),
      observation_(config_.forecast),
      idm_(config_.idm),
      generator_(generator_config(config_), vehicle_),
      scorer_(config_.scorer, vehicle_) {}

void PdmClosedPlanner::initialize_impl(const sim::PlannerInitialization& init) {
  map_ = init.map;
  vehicle_ = init.vehicle;
  initial_route_ids_ = init.route.roadblock_ids;
  iteration_ = 0;
  route_ = pdm::PdmRoute::load(*map_, initial_route_ids_);
  drivable_ = std::make_unique<pdm::DrivableAreaMap>(*map_);
  observation_ = pdm::PdmObservation(config_.forecast);
  idm_ = pdm::BatchIdmPolicy(config_.idm);
  generator_ = pdm::ProposalGenerator(generator_config(config_), vehicle_);
  simulator_ =
      std::make_unique<pdm::ProposalSimulator>(vehicle_, config_.tracker, config_.motion_model);
  scorer_ = pdm::PdmScorer(config_.scorer, vehicle_);
  paths_.clear();
  centerline_lanes_.clear();
  last_scores_.clear();
  last_simulated_.clear();
  last_best_ = 0;
  last_brake_ = false;
}

// Not in tuplan (nuPlan always gives a route): without one, follow the nearest lane and, at each
// end, its straightest successor, for as many roadblocks as the centerline search would see.
void PdmClosedPlanner::fallback_route(const sim::EgoDynamicState& ego) {
  const auto near = map_->nearest_lane(ego.center(vehicle_).position(), 1e9, true);
  if (!near) return;
  std::vector<ElementId> ids;
  const Lane* lane = near->lane;
  for (int depth = 0; lane != nullptr && depth < config_.centerline_search_depth; ++depth) {
    if (lane->roadblock_id == scenario::kNoId ||
        std::find(ids.begin(), ids.end(), lane->roadblock_id) != ids.end()) {
      break;
    }
    ids.push_back(lane->roadblock_id);
    const Lane* next = nullptr;
    double best = std::numeric_limits<double>::infinity();
    for (ElementId id : lane->outgoing) {
      const Lane* candidate = map_->lane(id);
      if (candidate == nullptr) continue;
      const double k = std::abs(sim::curvature_at_start(candidate->centerline));
      if (k < best) {
        best = k;
        next = candidate;
      }
    }
    lane = next;
  }
  route_ = pdm::PdmRoute::load(*map_, ids);
}

const scenario::Lane* PdmClosedPlanner::update_context(const sim::PlannerInput& input,
                                                       sim::PlannerOutput& out) {
  const sim::EgoDynamicState& ego = input.ego();
  if (iteration_ == 0) {
    if (!route_.empty())
      route_ = pdm::PdmRoute::load(
          *map_, pdm::correct_route(*map_, ego.rear_axle, route_, config_.route_correction));
    if (route_.lanes.empty()) fallback_route(ego);
  }
  if (route_.lanes.empty()) {
    out.status = sim::PlanStatus::kFailed;
    out.message = "pdm-closed: no route lanes to follow";
    ++iteration_;
    return nullptr;
  }
  drivable_->update(ego.center(vehicle_).position(), config_.map_radius_m, route_.lane_ids);
  observation_.update(ego, vehicle_, input.detections(), input.traffic_lights, route_);
  const Lane* lane = pdm::starting_lane(route_, *drivable_, ego, vehicle_);
  if (iteration_ == 0) {
    const std::vector<geometry::Pose2> centerline = pdm::discrete_centerline(
        *map_, route_, *lane, config_.centerline_search_depth, &centerline_lanes_);
    paths_ = pdm::proposal_paths(centerline, config_.lateral_offsets_m);
  }
  ++iteration_;
  if (paths_.empty() || paths_.front().empty()) {
    out.status = sim::PlanStatus::kFailed;
    out.message = "pdm-closed: the centerline has fewer than two points";
    return nullptr;
  }
  return lane;
}

std::vector<double> PdmClosedPlanner::score_proposals(
    const sim::PlannerInput& input, const std::vector<std::vector<geometry::Pose2>>& proposals,
    std::string* why) {
  sim::PlannerOutput out;
  if (update_context(input, out) == nullptr) {
    if (why != nullptr) *why = out.message;
    return {};
  }
  const auto n = static_cast<std::size_t>(config_.proposal_num_poses) + 1;
  std::vector<std::vector<geometry::Pose2>> cut;
  cut.reserve(proposals.size());
  for (const auto& p : proposals) {
    if (p.size() < n) {
      throw Error("pdm-closed: a proposal to score has " + std::to_string(p.size()) +
                  " poses, fewer than " + std::to_string(n));
    }
    cut.emplace_back(p.begin(), p.begin() + static_cast<std::ptrdiff_t>(n));
  }
  last_simulated_ = simulator_->simulate(cut, input.ego());
  last_scores_ = scorer_.score(last_simulated_, observation_, paths_.front(), *drivable_, *map_);
  last_best_ = pdm::argmax(last_scores_);
  return last_scores_;
}

sim::PlannerOutput PdmClosedPlanner::compute_impl(const sim::PlannerInput& input) {
  const sim::EgoDynamicState& ego = input.ego();
  sim::PlannerOutput out;
  const Lane* lane = update_context(input, out);
  if (lane == nullptr) return out;
  idm_.update(lane->speed_limit_mps);
  generator_.generate(ego, observation_, paths_, idm_);
  last_simulated_ = simulator_->simulate(generator_.all_poses(), ego);
  last_scores_ = scorer_.score(last_simulated_, observation_, paths_.front(), *drivable_, *map_);
  last_best_ = pdm::argmax(last_scores_);
  last_brake_ = pdm::should_brake(config_.emergency_brake, ego,
                                  scorer_.time_to_at_fault_collision_s(last_best_),
                                  scorer_.time_to_ttc_infraction_s(last_best_));
  if (last_brake_) {
    out.trajectory = pdm::brake_trajectory(config_.emergency_brake, ego, vehicle_,
                                           config_.trajectory_num_poses, config_.interval_s);
    out.message = "emergency brake";
  } else {
    out.trajectory = generator_.trajectory(last_best_, ego);
  }
  return out;
}

}  // namespace dplan::planners

#include "dplan/planners/pdm/proposal_generator.hpp"

#include <algorithm>
#include <array>
#include <boost/geometry/index/rtree.hpp>
#include <cmath>
#include <limits>
#include <sstream>

#include "dplan/core/error.hpp"
#include "geometry/detail/boost_types.hpp"
#include "planners/pdm/detail/fast_geometry.hpp"

namespace dplan::planners::pdm {

namespace bgi = boost::geometry::index;
using geometry::OrientedBox;
using geometry::Pose2;
using geometry::Vec2;
using geometry::detail::BBox;

void GeneratorConfig::validate() const {
  if (proposal_num_poses < 2)
    throw ConfigError("pdm generator", "proposal_num_poses", "must be >= 2");
  if (trajectory_num_poses < proposal_num_poses) {
    throw ConfigError("pdm generator", "trajectory_num_poses", "must be >= proposal_num_poses");
  }
  if (!(interval_s > 0.0)) throw ConfigError("pdm generator", "interval_s", "must be > 0");
  if (leading_agent_update_rate < 1)
    throw ConfigError("pdm generator", "leading_agent_update_rate", "must be >= 1");
}

std::string GeneratorConfig::to_string() const {
  std::ostringstream s;
  s << "GeneratorConfig(proposal_num_poses=" << proposal_num_poses
    << ", trajectory_num_poses=" << trajectory_num_poses << ", interval_s=" << interval_s
    << ", leading_agent_update_rate=" << leading_agent_update_rate << ")";
  return s.str();
}

namespace {

geometry::Aabb bounds_of(const Vec2* pts, std::size_t n) {
  geometry::Aabb b{
      {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()},
      {-std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()}};
  for (std::size_t i = 0; i < n; ++i) {
    b.min.x = std::min(b.min.x, pts[i].x);
    b.min.y = std::min(b.min.y, pts[i].y);
    b.max.x = std::max(b.max.x, pts[i].x);
    b.max.y = std::max(b.max.y, pts[i].y);
  }
  return b;
}

// The convex hull of 4 points as 4 points (a triangle repeats a vertex): Andrew's monotone chain.
std::array<Vec2, 4> convex_quad(std::array<Vec2, 4> p) {
  auto convex = [&p]() {
    double sign = 0.0;
    for (std::size_t i = 0; i < 4; ++i) {
      const double c = (p[(i + 1) % 4] - p[i]).cross(p[(i + 2) % 4] - p[(i + 1) % 4]);
      if (c == 0.0) continue;
      if (sign == 0.0) sign = c;
      if (c * sign < 0.0) return false;
    }
    return true;
  };
  if (convex()) return p;
  std::sort(p.begin(), p.end(),
            [](const Vec2& a, const Vec2& b) { return a.x < b.x || (a.x == b.x && a.y < b.y); });
  std::vector<Vec2> hull;
  for (int pass = 0; pass < 2; ++pass) {
    const std::size_t start = hull.size();
    for (std::size_t k = 0; k < 4; ++k) {
      const Vec2& q = pass == 0 ? p[k] : p[3 - k];
      while (hull.size() >= start + 2 &&
             (hull[hull.size() - 1] - hull[hull.size() - 2]).cross(q - hull[hull.size() - 2]) <=
                 0.0) {
        hull.pop_back();
      }
      hull.push_back(q);
    }
    hull.pop_back();
  }
  std::array<Vec2, 4> out{};
  for (std::size_t i = 0; i < 4; ++i) out[i] = hull[std::min(i, hull.size() - 1)];
  return out;
}

OrientedBox ego_box(const Pose2& rear_axle, const scenario::VehicleParameters& v) {
  return {rear_axle.advanced(v.rear_axle_to_center_m()), v.length_m, v.width_m};
}

// The corridor's centre line between progress s0 and s1. The spec's exact substring by default;
// with `vertices_only`, tuplan's PDMPath.substring fast path: the path vertices whose progress
// lies in [s0, s1] when there are at least two (on sparse baselines that drops whole segments
// at both ends), else shapely's exact substring.
geometry::Polyline path_substring(const PdmPath& path, double s0, double s1, bool vertices_only) {
  const geometry::Polyline& line = path.line();
  s0 = std::clamp(s0, 0.0, line.length());
  s1 = std::clamp(s1, 0.0, line.length());
  if (vertices_only) {
    std::vector<Vec2> pts;
    const auto& arc = line.arc_lengths();
    for (std::size_t i = 0; i < arc.size(); ++i) {
      if (s0 <= arc[i] && arc[i] <= s1) pts.push_back(line.points()[i]);
    }
    if (pts.size() > 1) return geometry::Polyline(geometry::remove_duplicate_points(pts));
  }
  return geometry::Polyline(
      geometry::remove_duplicate_points(line.slice(s0, std::max(s0, s1)).points()));
}

}  // namespace

// The driving corridor of one path for this call: the path ahead of the ego buffered by half the
// ego width with square caps (offset vertices as sim::corridor_polygon places them), kept both as
// a polygon (for red-light polygons) and as the convex quadrilaterals between consecutive offset
// vertices, in an R-tree (for the many box tests).
struct ProposalGenerator::Corridor {
  using QuadValue = std::pair<BBox, std::size_t>;
  geometry::Polyline line;
  geometry::Polygon polygon;
  std::vector<std::array<Vec2, 4>> quads;
  bgi::rtree<QuadValue, bgi::quadratic<16>> quad_tree;
  geometry::Aabb bounds;
  double reach = 0.0;                  // max distance of a corridor point from `line`
  std::vector<signed char> fixed_hit;  // red lights: intersects (1) or not (0)
  // Objects: centre distance to the whole path at t = 0, a lower bound of that to `line`.
  std::vector<double> distance0;

  bool intersects(const std::array<Vec2, 4>& corners) const {
    const geometry::Aabb bb = bounds_of(corners.data(), 4);
    if (bb.max.x < bounds.min.x || bb.min.x > bounds.max.x || bb.max.y < bounds.min.y ||
        bb.min.y > bounds.max.y) {
      return false;
    }
    const BBox query{{bb.min.x, bb.min.y}, {bb.max.x, bb.max.y}};
    for (auto it = quad_tree.qbegin(bgi::intersects(query)); it != quad_tree.qend(); ++it) {
      if (detail::convex_quads_intersect(quads[it->second], corners)) return true;
    }
    return false;
  }
};

ProposalGenerator::ProposalGenerator(GeneratorConfig config, scenario::VehicleParameters vehicle)
    : config_(config), vehicle_(std::move(vehicle)) {
  config_.validate();
  vehicle_.validate();
}

const ProposalGenerator::Corridor& ProposalGenerator::corridor_for(std::size_t lateral,
                                                                   std::size_t proposal) {
  if (corridors_[lateral]) return *corridors_[lateral];
  auto c = std::make_shared<Corridor>();
  const PdmPath& path = (*paths_)[lateral];
  const double start = idm_[proposal][0].progress;
  const double end = start + std::abs(policies_->max_target_velocity()) *
                                 config_.trajectory_num_poses * config_.interval_s;
  c->line = path_substring(path, start, end, config_.vertex_substring);
  const double hw = 0.5 * vehicle_.width_m;
  std::vector<Vec2> pts = c->line.points();
  std::vector<Vec2> left;
  std::vector<Vec2> right;
  if (pts.size() < 2 || c->line.length() <= 0.0) {
    // A point buffered with square caps: the axis-aligned square around it.
    const Vec2 p = pts.empty() ? path.interpolate(start).position() : pts.front();
    c->line = geometry::Polyline({p});
    left = {{p.x - hw, p.y + hw}, {p.x + hw, p.y + hw}};
    right = {{p.x - hw, p.y - hw}, {p.x + hw, p.y - hw}};
  } else {
    pts.front() = pts.front() - (pts[1] - pts[0]).normalized() * hw;
    const std::size_t k = pts.size() - 1;
    pts.back() = pts.back() + (pts[k] - pts[k - 1]).normalized() * hw;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      Vec2 d;
      if (i > 0) d += (pts[i] - pts[i - 1]).normalized();
      if (i + 1 < pts.size()) d += (pts[i + 1] - pts[i]).normalized();
      if (d.squared_norm() < 1e-12) {
        d = (pts[std::min(i + 1, pts.size() - 1)] - pts[i > 0 ? i - 1 : 0]).normalized();
      }
      const Vec2 n = d.normalized().left_normal();
      left.push_back(pts[i] + n * hw);
      right.push_back(pts[i] - n * hw);
    }
  }
  c->polygon = geometry::polygon_from_boundaries(left, right);
  for (std::size_t i = 0; i + 1 < left.size(); ++i) {
    c->quads.push_back(convex_quad({right[i], right[i + 1], left[i + 1], left[i]}));
  }
  std::vector<Corridor::QuadValue> quad_boxes;
  for (std::size_t q = 0; q < c->quads.size(); ++q) {
    const geometry::Aabb b = bounds_of(c->quads[q].data(), 4);
    quad_boxes.emplace_back(BBox{{b.min.x, b.min.y}, {b.max.x, b.max.y}}, q);
  }
  c->quad_tree = decltype(c->quad_tree)(quad_boxes.begin(), quad_boxes.end());
  std::vector<Vec2> all = left;
  all.insert(all.end(), right.begin(), right.end());
  c->bounds = bounds_of(all.data(), all.size());
  c->reach = hw * std::sqrt(2.0) + 1e-6;  // the square caps' corners are the farthest points

  // Red lights do not move: one test for the whole call. Objects: a distance bound that lets
  // most of them skip the exact test at every step.
  const auto& entries = observation_->entries();
  c->fixed_hit.assign(entries.size(), -1);
  c->distance0.assign(entries.size(), 0.0);
  for (std::size_t i = 0; i < entries.size(); ++i) {
    const auto& e = entries[i];
    if (e.token.red_light()) {
      c->fixed_hit[i] = !c->polygon.empty() && e.polygon.intersects(c->polygon) ? 1 : 0;
      continue;
    }
    c->distance0[i] = path.projection(e.box.center.position()).distance;
  }
  corridors_[lateral] = c;
  return *c;
}

const geometry::Polygon& ProposalGenerator::corridor(std::size_t lateral) const {
  static const geometry::Polygon empty;
  if (lateral >= corridors_.size() || !corridors_[lateral]) return empty;
  return corridors_[lateral]->polygon;
}

void ProposalGenerator::generate(const sim::EgoDynamicState& ego, const PdmObservation& observation,
                                 const std::vector<PdmPath>& paths,
                                 const BatchIdmPolicy& policies) {
  if (paths.empty()) throw Error("ProposalGenerator::generate: no paths");
  observation_ = &observation;
  paths_ = &paths;
  policies_ = &policies;
  const std::size_t num_policies = policies.size();
  const std::size_t n = paths.size() * num_policies;
  const auto steps = static_cast<std::size_t>(config_.trajectory_num_poses) + 1;
  lateral_of_.resize(n);
  longitudinal_of_.resize(n);
  poses_.assign(n, std::vector<Pose2>(steps));
  idm_.assign(n, std::vector<IdmState>(steps));
  lead_.assign(n, std::vector<LeadState>(steps));
  corridors_.assign(paths.size(), nullptr);
  for (std::size_t lat = 0; lat < paths.size(); ++lat) {
    std::vector<std::size_t> batch;
    for (std::size_t lon = 0; lon < num_policies; ++lon) {
      const std::size_t p = lat * num_policies + lon;
      lateral_of_[p] = lat;
      longitudinal_of_[p] = lon;
      batch.push_back(p);
    }
    const PdmPath& path = paths[lat];
    const double progress = path.project(ego.rear_axle.position());
    const Pose2 pose0 = path.interpolate(progress);
    for (std::size_t p : batch) {
      idm_[p][0] = {progress, ego.v_lon};
      poses_[p][0] = pose0;
    }
    for (int t = 1; t <= config_.proposal_num_poses; ++t) {
      update_leading_agents(batch, t);
      update_idm_states(batch, t);
      update_poses(batch, t);
    }
  }
}

void ProposalGenerator::update_leading_agents(const std::vector<std::size_t>& batch, int step) {
  const auto t = static_cast<std::size_t>(step);
  if (step % config_.leading_agent_update_rate != 0) {
    for (std::size_t p : batch) lead_[p][t] = lead_[p][t - 1];
    return;
  }
  const std::size_t lateral = lateral_of_[batch.front()];
  const PdmPath& path = (*paths_)[lateral];
  const Corridor& c = corridor_for(lateral, batch.front());
  const PdmObservation& obs = *observation_;
  const auto& entries = obs.entries();
  const double time = obs.map_time_s(obs.map_index(step));

  // Objects in the corridor at this step, with their progress along the path.
  struct Hit {
    std::size_t entry;
    double progress;
  };
  std::vector<Hit> hits;
  for (std::size_t i = 0; i < entries.size(); ++i) {
    const auto& e = entries[i];
    bool inside = false;
    if (e.token.red_light()) {
      inside = c.fixed_hit[i] == 1;
    } else {
      const double moved = e.speed * time;
      if (c.distance0[i] - moved > c.reach + e.radius) continue;
      inside = c.intersects(obs.box(i, step).corners());
    }
    if (!inside || obs.collided(e.token)) continue;
    hits.push_back({i, path.project(obs.centroid(i, step))});
  }

  // tuplan reuses one lead array across the batch, so fields not written for a proposal keep the
  // previous proposal's values (e.g. length_rear after a free-road proposal).
  LeadState lead;
  for (std::size_t p : batch) {
    const double current = idm_[p][t - 1].progress;
    double best = std::numeric_limits<double>::infinity();
    const Hit* nearest = nullptr;
    const Pose2& pose = poses_[p][t - 1];
    const OrientedBox ego = ego_box(pose, vehicle_);
    geometry::Polygon ego_poly;
    for (const Hit& h : hits) {
      if (!(h.progress > current)) continue;
      const auto& e = entries[h.entry];
      double d = 0.0;
      if (e.token.red_light()) {
        if (ego_poly.empty()) ego_poly = ego.polygon();
        d = sim::polygon_distance(ego_poly, e.polygon);
      } else {
        d = std::max(0.0, geometry::signed_distance(ego, obs.box(h.entry, step)));
      }
      if (d < best) {
        best = d;
        nearest = &h;
      }
    }
    if (nearest != nullptr) {
      lead.progress = current + best;
      const auto& e = entries[nearest->entry];
      if (!e.token.red_light()) {
        lead.velocity =
            e.is_agent ? e.speed * std::cos(geometry::wrap_angle(e.heading - pose.heading)) : 0.0;
      }
    } else {
      lead.progress = path.length();
      lead.length_rear = 0.5 * vehicle_.length_m;
    }
    lead_[p][t] = lead;
  }
}

void ProposalGenerator::update_idm_states(const std::vector<std::size_t>& batch, int step) {
  const auto t = static_cast<std::size_t>(step);
  for (std::size_t p : batch) {
    idm_[p][t] =
        policies_->propagate(idm_[p][t - 1], lead_[p][t], longitudinal_of_[p], config_.interval_s);
  }
}

void ProposalGenerator::update_poses(const std::vector<std::size_t>& batch, int step) {
  const auto t = static_cast<std::size_t>(step);
  for (std::size_t p : batch) {
    const PdmPath& path = (*paths_)[lateral_of_[p]];
    poses_[p][t] = path.interpolate(idm_[p][t].progress);
  }
}

std::vector<Pose2> ProposalGenerator::poses(std::size_t proposal) const {
  const auto& all = poses_.at(proposal);
  return {all.begin(), all.begin() + config_.proposal_num_poses + 1};
}

std::vector<std::vector<Pose2>> ProposalGenerator::all_poses() const {
  std::vector<std::vector<Pose2>> out;
  out.reserve(poses_.size());
  for (std::size_t p = 0; p < poses_.size(); ++p) out.push_back(poses(p));
  return out;
}

const IdmState& ProposalGenerator::idm_state(std::size_t proposal, int step) const {
  return idm_.at(proposal).at(static_cast<std::size_t>(step));
}

const LeadState& ProposalGenerator::lead(std::size_t proposal, int step) const {
  return lead_.at(proposal).at(static_cast<std::size_t>(step));
}

sim::Trajectory ProposalGenerator::trajectory(std::size_t proposal,
                                              const sim::EgoDynamicState& ego) {
  if (proposal >= poses_.size() || observation_ == nullptr) {
    throw Error("ProposalGenerator::trajectory: generate() first, with proposal < num_proposals()");
  }
  const std::vector<std::size_t> batch{proposal};
  for (int t = config_.proposal_num_poses + 1; t <= config_.trajectory_num_poses; ++t) {
    update_leading_agents(batch, t);
    update_idm_states(batch, t);
    update_poses(batch, t);
  }
  const auto step_us = static_cast<std::int64_t>(config_.interval_s * 1e6);
  std::vector<sim::EgoDynamicState> states(static_cast<std::size_t>(config_.trajectory_num_poses) +
                                           1);
  for (std::size_t k = 0; k < states.size(); ++k) {
    states[k].time_us = ego.time_us + static_cast<std::int64_t>(k) * step_us;
    states[k].rear_axle = poses_[proposal][k];
  }
  return sim::Trajectory(std::move(states));
}

}  // namespace dplan::planners::pdm

#include "dplan/scenario/route_inference.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <set>

namespace dplan::scenario {

namespace {

struct Candidate {
  const Lane* lane;
  double distance;
};

// Lanes and connectors plausibly carrying the ego at this pose, best first.
std::vector<Candidate> candidates(const Map& map, const geometry::Pose2& pose,
                                  const RouteInferenceOptions& opt) {
  std::vector<Candidate> out;
  for (const LaneMatch& m : map.lanes_near(pose.position(), opt.max_match_distance_m, true)) {
    const double h = m.lane->centerline.heading_at(m.s_m);
    if (std::abs(geometry::angle_diff(h, pose.heading)) > opt.max_heading_diff_rad) continue;
    const bool inside = !m.lane->polygon.empty() && m.lane->polygon.contains(pose.position());
    // Containing lanes first, then by centerline distance.
    out.push_back({m.lane, inside ? m.distance_m : m.distance_m + 100.0});
  }
  std::sort(out.begin(), out.end(), [](const Candidate& a, const Candidate& b) {
    return a.distance != b.distance ? a.distance < b.distance : a.lane->id < b.lane->id;
  });
  return out;
}

bool contains_id(const std::vector<ElementId>& v, ElementId id) {
  return std::find(v.begin(), v.end(), id) != v.end();
}

}  // namespace

RouteInference infer_route(const Map& map, const EgoTrack& ego, const RouteInferenceOptions& opt) {
  RouteInference out;
  std::vector<ElementId>& chain = out.route.lane_ids;
  const Lane* current = nullptr;
  std::size_t last_valid = SIZE_MAX;
  for (std::size_t t = 0; t < ego.states.size(); ++t) {
    const EgoState& s = ego.states[t];
    if (!s.valid) continue;
    ++out.valid_steps;
    last_valid = t;
    const auto cands = candidates(map, s.rear_axle(), opt);
    if (cands.empty()) continue;
    const Lane* pick = nullptr;
    // Stay on the current lane while it fits; else prefer its successors (two deep), then its
    // neighbours (a lane change), then the best candidate.
    for (const auto& c : cands) {
      if (c.lane == current && c.distance < 100.0) pick = c.lane;
    }
    if (pick == nullptr && current != nullptr) {
      for (const auto& c : cands) {
        if (contains_id(current->outgoing, c.lane->id)) {
          pick = c.lane;
          break;
        }
      }
      if (pick == nullptr) {
        for (const auto& c : cands) {
          for (ElementId mid : current->outgoing) {
            const Lane* m = map.lane(mid);
            if (m != nullptr && contains_id(m->outgoing, c.lane->id) && pick == nullptr) {
              chain.push_back(mid);  // the skipped lane was driven too
              pick = c.lane;
            }
          }
        }
      }
      if (pick == nullptr) {
        for (const auto& c : cands) {
          if (c.lane->id == current->left_neighbor || c.lane->id == current->right_neighbor) {
            pick = c.lane;
            break;
          }
        }
      }
    }
    if (pick == nullptr) {
      // Off every polygon but still near the current lane: keep it; else the best candidate.
      for (const auto& c : cands) {
        if (c.lane == current) pick = current;
      }
      if (pick == nullptr) pick = cands.front().lane;
    }
    ++out.matched_steps;
    if (pick != current) {
      if (chain.empty() || chain.back() != pick->id) chain.push_back(pick->id);
      current = pick;
    }
  }
  if (out.valid_steps == 0) {
    out.notes.emplace_back("route: the ego has no valid state");
    return out;
  }
  if (current == nullptr) {
    out.notes.emplace_back("route: the ego is never on or near a lane; no route");
    return out;
  }

  // Extend along successors until horizon_s of driving (at the final speed) is covered.
  const EgoState& last = ego.states[last_valid];
  const double needed = std::max(opt.min_extension_m, opt.horizon_s * last.speed());
  double covered =
      current->centerline.length() - current->centerline.project(last.rear_axle().position()).s;
  std::set<ElementId> visited(chain.begin(), chain.end());
  const Lane* tip = current;
  while (covered < needed) {
    const Lane* next = nullptr;
    double best_turn = 1e9;
    const double h_end = tip->centerline.heading_at(tip->centerline.length());
    for (ElementId id : tip->outgoing) {
      const Lane* c = map.lane(id);
      if (c == nullptr || visited.count(id) != 0) continue;
      // Straightest continuation: heading change over the successor.
      const double turn =
          std::abs(geometry::angle_diff(c->centerline.heading_at(c->centerline.length()), h_end));
      if (turn < best_turn || (turn == best_turn && next != nullptr && c->id < next->id)) {
        best_turn = turn;
        next = c;
      }
    }
    if (next == nullptr) break;
    chain.push_back(next->id);
    visited.insert(next->id);
    covered += next->centerline.length();
    tip = next;
  }
  out.extension_m = covered;
  if (covered < needed) {
    out.notes.push_back(fmt::format("route: the map ends {:.0f} m past the log (wanted {:.0f} m)",
                                    std::max(0.0, covered), needed));
  }
  for (ElementId id : chain) {
    const Lane* l = map.lane(id);
    const ElementId rb = l != nullptr && l->roadblock_id != kNoId ? l->roadblock_id : id;
    if (out.route.roadblock_ids.empty() || out.route.roadblock_ids.back() != rb) {
      out.route.roadblock_ids.push_back(rb);
    }
  }
  return out;
}

}  // namespace dplan::scenario

#include "dplan/world/consistency.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <unordered_map>

#include "dplan/geometry/box.hpp"

namespace dplan::world {

using geometry::Vec2;
using scenario::ElementId;
using scenario::Lane;
using scenario::Layer;

namespace {

constexpr std::size_t kMaxProblems = 20;

void problem(ConsistencyReport& r, const std::string& what) {
  if (r.problems.size() < kMaxProblems) r.problems.push_back(what);
}

// Connectors containing p whose direction there is within 0.8 rad of `heading`.
std::set<ElementId> connectors_at(const scenario::Map& map, const Vec2& p, double heading) {
  std::set<ElementId> out;
  for (const Lane* c : map.lanes_containing(p, Layer::kLaneConnector)) {
    const double h = c->centerline.heading_at(c->centerline.project(p).s);
    if (std::abs(geometry::angle_diff(h, heading)) < 0.8) out.insert(c->id);
  }
  return out;
}

// Counts signalised connectors that a vehicle's front enters, and how many were red then. The
// connector taken is the one that keeps containing the front longest (several connectors of an
// approach lane overlap where they begin).
void check_entries(const scenario::Scenario& sc, const std::vector<Vec2>& front,
                   const std::vector<double>& heading, const std::vector<char>& valid,
                   const std::string& who,
                   const std::unordered_map<ElementId, const scenario::TrafficLightTimeline*>& tl,
                   ConsistencyReport& r) {
  const std::size_t n = front.size();
  std::vector<std::set<ElementId>> in(n);
  for (std::size_t k = 0; k < n; ++k) {
    if (valid[k]) in[k] = connectors_at(sc.map, front[k], heading[k]);
  }
  for (std::size_t k = 1; k < n; ++k) {
    if (!valid[k] || !valid[k - 1] || in[k].empty() || !in[k - 1].empty()) continue;
    if (sc.map.lanes_containing(front[k - 1], Layer::kLane).empty()) continue;
    std::set<ElementId> cand = in[k];
    std::size_t last = k;
    for (std::size_t j = k + 1; j < n && valid[j]; ++j) {
      std::set<ElementId> next;
      std::set_intersection(cand.begin(), cand.end(), in[j].begin(), in[j].end(),
                            std::inserter(next, next.begin()));
      if (next.empty()) break;
      cand = std::move(next);
      last = j;
    }
    // Still several (they part only beyond the crop or the recording): the one whose centreline
    // the front follows most closely.
    ElementId taken = *cand.begin();
    double best = std::numeric_limits<double>::infinity();
    for (ElementId id : cand) {
      const Lane* c = sc.map.lane(id);
      double sum = 0.0;
      for (std::size_t j = k; j <= last; ++j) sum += c->centerline.project(front[j]).distance;
      if (sum < best) {
        best = sum;
        taken = id;
      }
    }
    auto it = tl.find(taken);
    if (it == tl.end()) continue;
    ++r.signal_entries;
    if (it->second->states[k] == scenario::TrafficLightState::kRed) {
      ++r.red_entries;
      problem(r, fmt::format("{}: {} enters connector {} at step {} while it is red", sc.id, who,
                             taken, k));
    }
  }
}

}  // namespace

void ConsistencyReport::merge(const ConsistencyReport& o) {
  scenarios += o.scenarios;
  connectors += o.connectors;
  connectors_joined += o.connectors_joined;
  connectors_without_lanes += o.connectors_without_lanes;
  ego_steps += o.ego_steps;
  ego_steps_in_lane += o.ego_steps_in_lane;
  ego_heading_mismatches += o.ego_heading_mismatches;
  start_overlaps += o.start_overlaps;
  signal_entries += o.signal_entries;
  red_entries += o.red_entries;
  signal_gaps += o.signal_gaps;
  for (const auto& p : o.problems) {
    if (problems.size() < kMaxProblems) problems.push_back(p);
  }
}

std::string ConsistencyReport::to_string() const {
  return fmt::format(
      "{} scenarios: connectors joining real lanes {}/{} ({:.2f} %, {} cut off by the crop); "
      "ego inside a lane or connector {}/{} steps ({:.2f} %), moving off its heading {}; "
      "overlaps at the start {}; "
      "signalised entries {} of which on red {} ({:.2f} %); signal timelines with gaps {}",
      scenarios, connectors_joined, connectors - connectors_without_lanes,
      100.0 * connector_join_fraction(), connectors_without_lanes, ego_steps_in_lane, ego_steps,
      100.0 * ego_in_lane_fraction(), ego_heading_mismatches, start_overlaps, signal_entries,
      red_entries, 100.0 * red_entry_fraction(), signal_gaps);
}

ConsistencyReport check_scenario(const scenario::Scenario& sc) {
  ConsistencyReport r;
  r.scenarios = 1;
  const auto& data = sc.map.data();

  // Connectors join real lanes.
  for (const Lane& c : data.lane_connectors) {
    ++r.connectors;
    if (c.incoming.empty() && c.outgoing.empty()) {
      ++r.connectors_without_lanes;
      continue;
    }
    bool ok = c.centerline.size() >= 2;
    for (ElementId id : c.incoming) {
      const Lane* l = sc.map.lane(id);
      ok = ok && l != nullptr && !l->is_connector && l->centerline.size() >= 2 &&
           geometry::distance(l->centerline.back(), c.centerline.front()) < 0.5;
    }
    for (ElementId id : c.outgoing) {
      const Lane* l = sc.map.lane(id);
      ok = ok && l != nullptr && !l->is_connector && l->centerline.size() >= 2 &&
           geometry::distance(l->centerline.front(), c.centerline.back()) < 0.5;
    }
    if (ok) {
      ++r.connectors_joined;
    } else {
      problem(r, fmt::format("{}: connector {} ({}) does not join its lanes", sc.id, c.id,
                             c.source_id));
    }
  }

  // The ego drives on lanes and connectors.
  for (std::size_t k = 0; k < sc.ego.states.size(); ++k) {
    const auto& e = sc.ego.states[k];
    if (!e.valid) continue;
    ++r.ego_steps;
    const Vec2 p{e.x, e.y};
    if (!sc.map.lanes_containing(p, Layer::kLane).empty() ||
        !sc.map.lanes_containing(p, Layer::kLaneConnector).empty()) {
      ++r.ego_steps_in_lane;
    }
  }

  // The rear axle moves along the heading (no side slip).
  for (std::size_t k = 2; k + 2 < sc.ego.states.size(); ++k) {
    const auto& a = sc.ego.states[k - 2];
    const auto& b = sc.ego.states[k + 2];
    const auto& e = sc.ego.states[k];
    if (!a.valid || !b.valid || !e.valid || e.v_lon < 2.0) continue;
    const Vec2 d{b.x - a.x, b.y - a.y};
    if (d.norm() < 0.5) continue;
    if (std::abs(geometry::angle_diff(d.angle(), e.heading)) > 0.35) {
      ++r.ego_heading_mismatches;
      problem(r, fmt::format("{}: the ego moves off its heading at step {}", sc.id, k));
    }
  }

  // Nothing overlaps at the planning start.
  {
    const auto s = static_cast<std::size_t>(sc.current_step);
    std::vector<std::pair<std::string, geometry::OrientedBox>> boxes;
    if (sc.ego.states[s].valid) boxes.emplace_back("ego", sc.ego.box(s));
    for (const auto& t : sc.tracks) {
      if (const auto* a = t.at(s)) boxes.emplace_back(t.source_id, a->box());
    }
    for (std::size_t a = 0; a < boxes.size(); ++a) {
      for (std::size_t b = a + 1; b < boxes.size(); ++b) {
        if (boxes[a].second.intersects(boxes[b].second)) {
          ++r.start_overlaps;
          problem(r, fmt::format("{}: {} and {} overlap at the start", sc.id, boxes[a].first,
                                 boxes[b].first));
        }
      }
    }
  }

  // Signals: complete timelines, and nobody enters a red connector.
  std::unordered_map<ElementId, const scenario::TrafficLightTimeline*> tl;
  for (const auto& t : sc.traffic_lights) tl[t.lane_connector_id] = &t;
  for (const Lane& c : data.lane_connectors) {
    if (c.traffic_light_link.empty()) continue;
    auto it = tl.find(c.id);
    if (it == tl.end() ||
        std::any_of(it->second->states.begin(), it->second->states.end(),
                    [](auto s) { return s == scenario::TrafficLightState::kUnknown; })) {
      ++r.signal_gaps;
      problem(r, fmt::format("{}: signalised connector {} has no complete timeline", sc.id, c.id));
    }
  }
  const std::size_t n = sc.num_steps();
  {
    std::vector<Vec2> front(n);
    std::vector<double> heading(n);
    std::vector<char> valid(n);
    for (std::size_t k = 0; k < n; ++k) {
      const auto& e = sc.ego.states[k];
      valid[k] = e.valid;
      heading[k] = e.heading;
      front[k] = e.rear_axle().advanced(sc.ego.vehicle.rear_axle_to_front_m - 0.2).position();
    }
    check_entries(sc, front, heading, valid, "the ego", tl, r);
  }
  for (const auto& t : sc.tracks) {
    if (t.category != scenario::AgentCategory::kVehicle) continue;
    std::vector<Vec2> front(n);
    std::vector<double> heading(n);
    std::vector<char> valid(n);
    for (std::size_t k = 0; k < n; ++k) {
      const auto& a = t.states[k];
      valid[k] = a.valid;
      heading[k] = a.heading;
      front[k] = geometry::Pose2{a.x, a.y, a.heading}.advanced(0.5 * a.length - 0.2).position();
    }
    check_entries(sc, front, heading, valid, "vehicle " + t.source_id, tl, r);
  }
  return r;
}

}  // namespace dplan::world

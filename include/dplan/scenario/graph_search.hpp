// nuPlan's BreadthFirstSearch over the lane or roadblock graph (the IDM planner's route plan,
// PDM-Closed's route repair): depth levels separated by a null entry in the queue, no visited
// set, parents keyed by (id, depth). It stops at the first node `is_target(node, depth)`
// accepts, or when the queue passes `max_depth` levels; the path runs from `start` to the
// target when `*found`, else to the last node enqueued.
//
//   bool found = false;
//   auto path = layered_bfs<Lane>(start, 10,
//       [&](const Lane* l, auto push) { for (ElementId id : l->outgoing) push(map.lane(id)); },
//       [&](const Lane* l, int depth) { return l->roadblock_id == goal && depth == 10; }, &found);
#pragma once

#include <algorithm>
#include <deque>
#include <map>
#include <utility>
#include <vector>

#include "dplan/scenario/map_elements.hpp"

namespace dplan::scenario {

/// `for_each_next(node, push)` calls push(next) for every successor (null ones are skipped);
/// `is_target(node, depth)` ends the search. Returns [start, ..., end]; empty for a null start.
template <typename Node, typename ForEachNext, typename IsTarget>
std::vector<const Node*> layered_bfs(const Node* start, int max_depth, ForEachNext for_each_next,
                                     IsTarget is_target, bool* found) {
  *found = false;
  if (start == nullptr) return {};
  std::deque<const Node*> queue{start, nullptr};
  std::map<std::pair<ElementId, int>, const Node*> parent;
  int depth = 1;
  parent[{start->id, depth}] = nullptr;
  const Node* end_edge = start;
  int end_depth = 1;
  while (!queue.empty()) {
    const Node* current = queue.front();
    queue.pop_front();
    if (depth > max_depth) break;
    if (current == nullptr) {
      ++depth;
      queue.push_back(nullptr);
      if (queue.front() == nullptr) break;
      continue;
    }
    if (is_target(current, depth)) {
      end_edge = current;
      end_depth = depth;
      *found = true;
      break;
    }
    for_each_next(current, [&](const Node* next) {
      if (next == nullptr) return;
      queue.push_back(next);
      parent[{next->id, depth + 1}] = current;
      end_edge = next;
      end_depth = depth + 1;
    });
  }
  std::vector<const Node*> path{end_edge};
  for (;;) {
    auto it = parent.find({end_edge->id, end_depth});
    if (it == parent.end() || it->second == nullptr) break;
    end_edge = it->second;
    --end_depth;
    path.push_back(end_edge);
  }
  std::reverse(path.begin(), path.end());
  return path;
}

}  // namespace dplan::scenario

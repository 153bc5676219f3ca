// Baseline-vertex helpers shared by the route correction and the starting-lane search (private).
#pragma once

#include <cmath>
#include <limits>

#include "dplan/scenario/map_elements.hpp"

namespace dplan::planners::pdm::detail {

/// Heading of discrete-path vertex k: towards the next vertex, the last repeats the previous.
inline double vertex_heading(const geometry::Polyline& line, std::size_t k) {
  const auto& pts = line.points();
  if (pts.size() < 2) return 0.0;
  if (k + 1 < pts.size()) return (pts[k + 1] - pts[k]).angle();
  return (pts[k] - pts[k - 1]).angle();
}

/// The baseline vertex nearest to p (first on ties, numpy.argmin) and its distance.
struct NearestVertex {
  std::size_t index = 0;
  double distance = std::numeric_limits<double>::infinity();
  double heading = 0.0;
};
inline NearestVertex nearest_vertex(const scenario::Lane& lane, const geometry::Vec2& p) {
  NearestVertex best;
  const auto& pts = lane.centerline.points();
  for (std::size_t k = 0; k < pts.size(); ++k) {
    const double d =
        std::sqrt((pts[k].x - p.x) * (pts[k].x - p.x) + (pts[k].y - p.y) * (pts[k].y - p.y));
    if (d < best.distance) {
      best.distance = d;
      best.index = k;
    }
  }
  if (!pts.empty()) best.heading = vertex_heading(lane.centerline, best.index);
  return best;
}

}  // namespace dplan::planners::pdm::detail

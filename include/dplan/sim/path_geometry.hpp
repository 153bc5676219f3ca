// Geometry shared by the IDM agents and the IDM / PDM planners: corridors along a path, polygon
// distances, path concatenation, nuPlan's 3-point curvature and its interpolated paths.
//
//   InterpolatedPath path = InterpolatedPath::from_lanes(lanes);   // baselines end to end
//   double s = path.project(ego_center);
//   geometry::Pose2 p = path.pose_at(s + 10.0);                     // heading interpolated
//   geometry::Polygon corridor = corridor_polygon(path.line(), s, s + 50, 1.15, /*square=*/true);
#pragma once

#include <vector>

#include "dplan/geometry/polygon.hpp"
#include "dplan/geometry/polyline.hpp"
#include "dplan/scenario/map_elements.hpp"

namespace dplan::sim {

/// The path between arc lengths s0 < s1 buffered by `half_width`: flat caps (shapely's
/// cap_style=flat) or square caps (the ends extended by half_width), as the polygon between the
/// two offset lines.
geometry::Polygon corridor_polygon(const geometry::Polyline& path, double s0, double s1,
                                   double half_width, bool square_caps = false);

/// nuPlan's InterpolatedPath over a discrete path: vertices carry the heading to the next vertex
/// (the last repeats the previous one); poses in between are linear in x, y and the unwrapped
/// heading. Progress is arc length.
class InterpolatedPath {
 public:
  InterpolatedPath() = default;
  explicit InterpolatedPath(std::vector<geometry::Pose2> discrete);
  /// The baselines of consecutive lanes, end to end (duplicate joint points dropped).
  static InterpolatedPath from_lanes(const std::vector<const scenario::Lane*>& lanes);

  const geometry::Polyline& line() const { return line_; }
  const std::vector<geometry::Pose2>& discrete() const { return discrete_; }
  double length() const { return line_.length(); }
  bool empty() const { return discrete_.size() < 2; }
  /// Arc length of the nearest point (shapely's project).
  double project(const geometry::Vec2& p) const { return line_.project(p).s; }
  /// Pose at arc length s, clamped to [0, length].
  geometry::Pose2 pose_at(double s) const;
  /// The path shifted sideways by `offset` (> 0 left) at every vertex along its heading + pi/2.
  InterpolatedPath offset(double d) const;

 private:
  std::vector<geometry::Pose2> discrete_;
  std::vector<double> unwrapped_;
  geometry::Polyline line_;
};

/// Minimum distance between two polygons (0 when they intersect).
double polygon_distance(const geometry::Polygon& a, const geometry::Polygon& b);

/// `a` followed by `b` (a duplicate joint point is dropped).
geometry::Polyline concatenate(const geometry::Polyline& a, const geometry::Polyline& b);

/// Signed curvature from 3 points 2 m apart at the start of a baseline (Heron's formula).
double curvature_at_start(const geometry::Polyline& line);

}  // namespace dplan::sim

// Polygons as plain values, with the operations the map and metrics need. The heavy lifting
// (point-in-polygon, distances, intersection, unions) is done by Boost.Geometry in the .cpp.
//
//   Polygon lane = polygon_from_boundaries(left.points(), right.points());
//   bool inside = lane.contains({3.0, 0.5});
//   double d = lane.distance({3.0, 9.0});
#pragma once

#include <vector>

#include "dplan/geometry/vec2.hpp"

namespace dplan::geometry {

/// Axis-aligned bounding box.
struct Aabb {
  Vec2 min{0, 0};
  Vec2 max{0, 0};
  bool valid() const { return min.x <= max.x && min.y <= max.y; }
};

/// A simple polygon with optional holes. Rings are stored open (first vertex not repeated);
/// the outer ring is counter-clockwise and holes clockwise after normalized().
struct Polygon {
  std::vector<Vec2> outer;
  std::vector<std::vector<Vec2>> holes;

  bool empty() const { return outer.size() < 3; }
  /// Strict interior test (boundary points are outside), like shapely's `contains`.
  bool contains(const Vec2& p) const;
  /// Interior or boundary.
  bool covers(const Vec2& p) const;
  /// 0 inside, else the distance to the boundary, metres.
  double distance(const Vec2& p) const;
  bool intersects(const Polygon& other) const;
  double area() const;
  Aabb bounds() const;
  Vec2 centroid() const;
  /// Copy with open rings, ccw outer and cw holes, duplicate vertices removed.
  Polygon normalized() const;
  /// True when the polygon is simple and well-formed (Boost.Geometry's is_valid).
  bool is_valid() const;
};

/// The polygon enclosed by a left and a right boundary of the same lane (both in driving
/// direction): left forward, then right backward.
Polygon polygon_from_boundaries(const std::vector<Vec2>& left, const std::vector<Vec2>& right);

/// Union of polygons (e.g. lane polygons into a drivable area).
std::vector<Polygon> polygon_union(const std::vector<Polygon>& polygons);

/// Convex hull of a point set.
Polygon convex_hull(const std::vector<Vec2>& points);

}  // namespace dplan::geometry

// A polygon converted once for repeated intersection and distance tests (the simulator's and
// planners' inner loops), with a bounding-box rejection before the exact test.
//
//   PreparedPolygon corridor(corridor_polygon);
//   for (const PreparedPolygon& o : obstacles) if (corridor.intersects(o)) ...;
#pragma once

#include <memory>

#include "dplan/geometry/polygon.hpp"

namespace dplan::geometry {

class PreparedPolygon {
 public:
  PreparedPolygon() = default;
  explicit PreparedPolygon(const Polygon& polygon);

  bool empty() const { return impl_ == nullptr; }
  const Aabb& bounds() const { return bounds_; }
  bool intersects(const PreparedPolygon& other) const;
  /// 0 when they intersect; infinity when either is empty.
  double distance(const PreparedPolygon& other) const;
  bool contains(const Vec2& p) const;

  struct Impl;

 private:
  std::shared_ptr<const Impl> impl_;
  Aabb bounds_;
};

}  // namespace dplan::geometry

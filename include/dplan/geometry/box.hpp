// Oriented boxes (agent footprints). Corner order follows nuPlan: front-left, rear-left,
// rear-right, front-right.
//
//   OrientedBox car{{x, y, heading}, /*length=*/4.6, /*width=*/1.9};
//   auto c = car.corners();                 // c[0] = front-left
//   bool hit = car.intersects(other);
#pragma once

#include <array>

#include "dplan/geometry/polygon.hpp"
#include "dplan/geometry/vec2.hpp"

namespace dplan::geometry {

struct OrientedBox {
  Pose2 center;       ///< geometric centre and heading
  double length = 0;  ///< along the heading, metres
  double width = 0;   ///< across the heading, metres

  enum Corner { kFrontLeft = 0, kRearLeft = 1, kRearRight = 2, kFrontRight = 3 };

  std::array<Vec2, 4> corners() const;
  Polygon polygon() const;
  /// Exact test (separating axes), touching counts as intersecting.
  bool intersects(const OrientedBox& other) const;
  bool contains(const Vec2& p) const;
  /// Radius of the circumscribed circle.
  double circumradius() const;
};

/// Signed distance between two boxes: > 0 the gap between them, < 0 the penetration depth
/// (the smallest separating-axis overlap), both in metres.
double signed_distance(const OrientedBox& a, const OrientedBox& b);

}  // namespace dplan::geometry

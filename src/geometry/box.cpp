#include "dplan/geometry/box.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace dplan::geometry {

std::array<Vec2, 4> OrientedBox::corners() const {
  const Vec2 f = center.direction() * (0.5 * length);
  const Vec2 l = center.direction().left_normal() * (0.5 * width);
  const Vec2 c = center.position();
  return {c + f + l, c - f + l, c - f - l, c + f - l};
}

Polygon OrientedBox::polygon() const {
  const auto c = corners();
  // FL, RL, RR, FR is counter-clockwise.
  return Polygon{{c[0], c[1], c[2], c[3]}, {}};
}

double OrientedBox::circumradius() const { return 0.5 * std::hypot(length, width); }

bool OrientedBox::contains(const Vec2& p) const {
  const Vec2 local = center.to_local(p);
  return std::abs(local.x) <= 0.5 * length && std::abs(local.y) <= 0.5 * width;
}

namespace {

// Projects the corners of a box onto an axis: [min, max].
std::pair<double, double> project_onto(const std::array<Vec2, 4>& corners, const Vec2& axis) {
  double lo = std::numeric_limits<double>::infinity();
  double hi = -lo;
  for (const Vec2& c : corners) {
    const double v = c.dot(axis);
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  return {lo, hi};
}

// Largest separating-axis overlap (negative: penetration) or smallest gap over the 4 axes.
double sat_signed_distance(const OrientedBox& a, const OrientedBox& b) {
  const auto ca = a.corners();
  const auto cb = b.corners();
  const Vec2 axes[4] = {a.center.direction(), a.center.direction().left_normal(),
                        b.center.direction(), b.center.direction().left_normal()};
  double max_gap = -std::numeric_limits<double>::infinity();
  for (const Vec2& axis : axes) {
    const auto [amin, amax] = project_onto(ca, axis);
    const auto [bmin, bmax] = project_onto(cb, axis);
    const double gap = std::max(bmin - amax, amin - bmax);
    max_gap = std::max(max_gap, gap);
  }
  return max_gap;
}

double point_segment_distance(const Vec2& p, const Vec2& a, const Vec2& b) {
  const Vec2 ab = b - a;
  const double len2 = ab.squared_norm();
  const double u = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return distance(p, a + ab * u);
}

}  // namespace

bool OrientedBox::intersects(const OrientedBox& other) const {
  return sat_signed_distance(*this, other) <= 0.0;
}

double signed_distance(const OrientedBox& a, const OrientedBox& b) {
  const double sat = sat_signed_distance(a, b);
  if (sat <= 0.0) return sat;
  // Separated: the exact Euclidean gap is the smallest corner-to-edge distance either way.
  const auto ca = a.corners();
  const auto cb = b.corners();
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) {
      best = std::min(best, point_segment_distance(ca[i], cb[j], cb[(j + 1) % 4]));
      best = std::min(best, point_segment_distance(cb[i], ca[j], ca[(j + 1) % 4]));
    }
  }
  return best;
}

}  // namespace dplan::geometry

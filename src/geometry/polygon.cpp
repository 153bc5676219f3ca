#include "dplan/geometry/polygon.hpp"

#include <algorithm>
#include <limits>

#include "dplan/geometry/polyline.hpp"
#include "geometry/detail/boost_types.hpp"

namespace dplan::geometry {

using detail::BMultiPolygon;
using detail::BPoint;
using detail::BPolygon;
namespace bg = boost::geometry;

bool Polygon::contains(const Vec2& p) const {
  if (empty()) return false;
  return bg::within(detail::to_boost(p), detail::to_boost(*this));
}

bool Polygon::covers(const Vec2& p) const {
  if (empty()) return false;
  return bg::covered_by(detail::to_boost(p), detail::to_boost(*this));
}

double Polygon::distance(const Vec2& p) const {
  if (empty()) return std::numeric_limits<double>::infinity();
  return bg::distance(detail::to_boost(p), detail::to_boost(*this));
}

bool Polygon::intersects(const Polygon& other) const {
  if (empty() || other.empty()) return false;
  return bg::intersects(detail::to_boost(*this), detail::to_boost(other));
}

double Polygon::area() const {
  if (empty()) return 0.0;
  return bg::area(detail::to_boost(*this));
}

Aabb Polygon::bounds() const {
  Aabb b{{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity()},
         {-std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()}};
  for (const Vec2& v : outer) {
    b.min.x = std::min(b.min.x, v.x);
    b.min.y = std::min(b.min.y, v.y);
    b.max.x = std::max(b.max.x, v.x);
    b.max.y = std::max(b.max.y, v.y);
  }
  return b;
}

Vec2 Polygon::centroid() const {
  if (outer.empty()) return {};
  if (empty()) {
    Vec2 sum;
    for (const Vec2& v : outer) sum += v;
    return sum / static_cast<double>(outer.size());
  }
  BPoint c;
  bg::centroid(detail::to_boost(*this), c);
  return detail::from_boost(c);
}

Polygon Polygon::normalized() const {
  Polygon copy;
  copy.outer = remove_duplicate_points(outer, 1e-9);
  if (copy.outer.size() > 1 && copy.outer.front() == copy.outer.back()) copy.outer.pop_back();
  for (const auto& h : holes) {
    auto ring = remove_duplicate_points(h, 1e-9);
    if (ring.size() > 1 && ring.front() == ring.back()) ring.pop_back();
    if (ring.size() >= 3) copy.holes.push_back(std::move(ring));
  }
  if (copy.outer.size() < 3) return copy;
  return detail::from_boost(detail::to_boost(copy));
}

bool Polygon::is_valid() const {
  if (empty()) return false;
  return bg::is_valid(detail::to_boost(*this));
}

Polygon polygon_from_boundaries(const std::vector<Vec2>& left, const std::vector<Vec2>& right) {
  Polygon poly;
  poly.outer.reserve(left.size() + right.size());
  // Counter-clockwise for a lane driven along +x: right boundary forward, left boundary back.
  for (const Vec2& v : right) poly.outer.push_back(v);
  for (auto it = left.rbegin(); it != left.rend(); ++it) poly.outer.push_back(*it);
  poly.outer = remove_duplicate_points(poly.outer, 1e-9);
  if (poly.outer.size() > 1 && poly.outer.front() == poly.outer.back()) poly.outer.pop_back();
  return poly;
}

std::vector<Polygon> polygon_union(const std::vector<Polygon>& polygons) {
  BMultiPolygon acc;
  for (const Polygon& p : polygons) {
    if (p.empty()) continue;
    BPolygon bp = detail::to_boost(p);
    if (!bg::is_valid(bp)) continue;  // self-intersecting input would poison the union
    BMultiPolygon next;
    bg::union_(acc, bp, next);
    acc = std::move(next);
  }
  std::vector<Polygon> out;
  out.reserve(acc.size());
  for (const BPolygon& bp : acc) out.push_back(detail::from_boost(bp));
  return out;
}

Polygon convex_hull(const std::vector<Vec2>& points) {
  bg::model::multi_point<BPoint> mp;
  for (const Vec2& v : points) mp.push_back(detail::to_boost(v));
  BPolygon hull;
  bg::convex_hull(mp, hull);
  return detail::from_boost(hull);
}

}  // namespace dplan::geometry

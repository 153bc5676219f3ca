// Conversion between dplan's plain geometry values and Boost.Geometry models (private).
#pragma once

#include <boost/geometry.hpp>
#include <boost/geometry/geometries/box.hpp>
#include <boost/geometry/geometries/point_xy.hpp>
#include <boost/geometry/geometries/polygon.hpp>
#include <boost/geometry/geometries/segment.hpp>

#include "dplan/geometry/polygon.hpp"

namespace dplan::geometry::detail {

namespace bg = boost::geometry;
using BPoint = bg::model::d2::point_xy<double>;
using BPolygon = bg::model::polygon<BPoint, /*ClockWise=*/false, /*Closed=*/true>;
using BMultiPolygon = bg::model::multi_polygon<BPolygon>;
using BBox = bg::model::box<BPoint>;
using BSegment = bg::model::segment<BPoint>;
using BLinestring = bg::model::linestring<BPoint>;

inline BPoint to_boost(const Vec2& v) { return {v.x, v.y}; }
inline Vec2 from_boost(const BPoint& p) { return {p.x(), p.y()}; }

inline void ring_to_boost(const std::vector<Vec2>& ring, BPolygon::ring_type& out) {
  out.clear();
  out.reserve(ring.size() + 1);
  for (const Vec2& v : ring) out.push_back(to_boost(v));
  if (!ring.empty()) out.push_back(to_boost(ring.front()));
}

/// Converts and corrects orientation/closure.
inline BPolygon to_boost(const Polygon& poly) {
  BPolygon out;
  ring_to_boost(poly.outer, out.outer());
  out.inners().resize(poly.holes.size());
  for (std::size_t i = 0; i < poly.holes.size(); ++i) ring_to_boost(poly.holes[i], out.inners()[i]);
  bg::correct(out);
  return out;
}

inline std::vector<Vec2> ring_from_boost(const BPolygon::ring_type& ring) {
  std::vector<Vec2> out;
  out.reserve(ring.size());
  for (const BPoint& p : ring) out.push_back(from_boost(p));
  if (out.size() > 1 && out.front() == out.back()) out.pop_back();
  return out;
}

inline Polygon from_boost(const BPolygon& poly) {
  Polygon out;
  out.outer = ring_from_boost(poly.outer());
  for (const auto& inner : poly.inners()) out.holes.push_back(ring_from_boost(inner));
  return out;
}

inline BBox to_boost(const Aabb& b) { return {to_boost(b.min), to_boost(b.max)}; }

}  // namespace dplan::geometry::detail

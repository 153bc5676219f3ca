// Small exact predicates the PDM scorer and generator call thousands of times per step, where
// Boost.Geometry's general algorithms would dominate the run time (private).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "dplan/geometry/box.hpp"
#include "dplan/geometry/polygon.hpp"

namespace dplan::planners::pdm::detail {

using geometry::Vec2;

/// 1 strictly inside, 0 on the boundary, -1 outside (crossing number with an exact on-edge test).
inline int ring_side(const std::vector<Vec2>& ring, const Vec2& p) {
  const std::size_t n = ring.size();
  if (n < 3) return -1;
  bool inside = false;
  for (std::size_t i = 0, j = n - 1; i < n; j = i++) {
    const Vec2& a = ring[j];
    const Vec2& b = ring[i];
    const double cross = (b - a).cross(p - a);
    if (cross == 0.0 && p.x >= std::min(a.x, b.x) && p.x <= std::max(a.x, b.x) &&
        p.y >= std::min(a.y, b.y) && p.y <= std::max(a.y, b.y)) {
      return 0;
    }
    if ((a.y > p.y) != (b.y > p.y)) {
      const double x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
      if (p.x < x) inside = !inside;
    }
  }
  return inside ? 1 : -1;
}

/// Like ring_side, for a polygon with holes.
inline int polygon_side(const geometry::Polygon& poly, const Vec2& p) {
  const int outer = ring_side(poly.outer, p);
  if (outer <= 0) return outer;
  for (const auto& h : poly.holes) {
    const int s = ring_side(h, p);
    if (s >= 0) return s == 0 ? 0 : -1;
  }
  return 1;
}

/// shapely's contains (strict interior).
inline bool strictly_contains(const geometry::Polygon& poly, const Vec2& p) {
  return polygon_side(poly, p) > 0;
}
/// shapely's intersects for a point (interior or boundary).
inline bool covers(const geometry::Polygon& poly, const Vec2& p) {
  return polygon_side(poly, p) >= 0;
}

/// ring_side with the edges bucketed into horizontal bands, so a query looks only at the edges
/// whose y-range can hold the point (those are the only ones ring_side can count or touch).
class RingIndex {
 public:
  RingIndex() = default;
  explicit RingIndex(const std::vector<Vec2>& ring) : ring_(&ring) {
    const std::size_t n = ring.size();
    if (n < 3) return;
    y0_ = y1_ = ring[0].y;
    for (const Vec2& v : ring) {
      y0_ = std::min(y0_, v.y);
      y1_ = std::max(y1_, v.y);
    }
    bands_ = static_cast<int>(std::clamp<std::size_t>(n / 2, 1, 1024));
    inv_h_ = y1_ > y0_ ? bands_ / (y1_ - y0_) : 0.0;
    std::vector<std::vector<std::uint32_t>> lists(static_cast<std::size_t>(bands_));
    for (std::size_t i = 0, j = n - 1; i < n; j = i++) {
      const int b0 = band(std::min(ring[i].y, ring[j].y));
      const int b1 = band(std::max(ring[i].y, ring[j].y));
      for (int b = b0; b <= b1; ++b)
        lists[static_cast<std::size_t>(b)].push_back(static_cast<std::uint32_t>(i));
    }
    offsets_.assign(lists.size() + 1, 0);
    for (std::size_t b = 0; b < lists.size(); ++b)
      offsets_[b + 1] = offsets_[b] + static_cast<std::uint32_t>(lists[b].size());
    edges_.reserve(offsets_.back());
    for (const auto& l : lists) edges_.insert(edges_.end(), l.begin(), l.end());
  }

  /// Same answer as ring_side(ring, p).
  int side(const Vec2& p) const {
    if (ring_ == nullptr || ring_->size() < 3 || !(p.y >= y0_ && p.y <= y1_)) return -1;
    const std::vector<Vec2>& ring = *ring_;
    const std::size_t n = ring.size();
    const auto b = static_cast<std::size_t>(band(p.y));
    bool inside = false;
    for (std::uint32_t k = offsets_[b]; k < offsets_[b + 1]; ++k) {
      const std::size_t i = edges_[k];
      const Vec2& a = ring[i == 0 ? n - 1 : i - 1];
      const Vec2& c = ring[i];
      const double cross = (c - a).cross(p - a);
      if (cross == 0.0 && p.x >= std::min(a.x, c.x) && p.x <= std::max(a.x, c.x) &&
          p.y >= std::min(a.y, c.y) && p.y <= std::max(a.y, c.y)) {
        return 0;
      }
      if ((a.y > p.y) != (c.y > p.y)) {
        const double x = a.x + (p.y - a.y) * (c.x - a.x) / (c.y - a.y);
        if (p.x < x) inside = !inside;
      }
    }
    return inside ? 1 : -1;
  }

 private:
  int band(double y) const {
    const int b = static_cast<int>((y - y0_) * inv_h_);
    return std::clamp(b, 0, bands_ - 1);
  }

  const std::vector<Vec2>* ring_ = nullptr;
  double y0_ = 0.0;
  double y1_ = 0.0;
  double inv_h_ = 0.0;
  int bands_ = 1;
  std::vector<std::uint32_t> offsets_;
  std::vector<std::uint32_t> edges_;
};

/// Projection interval of points on an axis.
template <std::size_t N>
inline std::pair<double, double> project(const std::array<Vec2, N>& pts, const Vec2& axis) {
  double lo = pts[0].dot(axis);
  double hi = lo;
  for (std::size_t i = 1; i < N; ++i) {
    const double v = pts[i].dot(axis);
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  return {lo, hi};
}

/// Separating-axis test of two convex quadrilaterals (touching counts as intersecting).
inline bool convex_quads_intersect(const std::array<Vec2, 4>& a, const std::array<Vec2, 4>& b) {
  for (const auto* poly : {&a, &b}) {
    for (std::size_t i = 0; i < 4; ++i) {
      const Vec2 edge = (*poly)[(i + 1) % 4] - (*poly)[i];
      const Vec2 axis = edge.left_normal();
      if (axis.squared_norm() == 0.0) continue;
      const auto [amin, amax] = project(a, axis);
      const auto [bmin, bmax] = project(b, axis);
      if (amax < bmin || bmax < amin) return false;
    }
  }
  return true;
}

/// True when segments [p, q] and [r, s] share a point.
inline bool segments_intersect(const Vec2& p, const Vec2& q, const Vec2& r, const Vec2& s) {
  auto orient = [](const Vec2& a, const Vec2& b, const Vec2& c) {
    const double v = (b - a).cross(c - a);
    return (v > 0.0) - (v < 0.0);
  };
  auto on_segment = [](const Vec2& a, const Vec2& b, const Vec2& c) {
    return c.x >= std::min(a.x, b.x) && c.x <= std::max(a.x, b.x) && c.y >= std::min(a.y, b.y) &&
           c.y <= std::max(a.y, b.y);
  };
  const int o1 = orient(p, q, r);
  const int o2 = orient(p, q, s);
  const int o3 = orient(r, s, p);
  const int o4 = orient(r, s, q);
  if (o1 != o2 && o3 != o4) return true;
  if (o1 == 0 && on_segment(p, q, r)) return true;
  if (o2 == 0 && on_segment(p, q, s)) return true;
  if (o3 == 0 && on_segment(r, s, p)) return true;
  if (o4 == 0 && on_segment(r, s, q)) return true;
  return false;
}

/// shapely LineString([a, b]).intersects(box polygon): an end inside or an edge crossed.
inline bool segment_intersects_box(const Vec2& a, const Vec2& b, const geometry::OrientedBox& box) {
  const Vec2 la = box.center.to_local(a);
  const Vec2 lb = box.center.to_local(b);
  const double hl = 0.5 * box.length;
  const double hw = 0.5 * box.width;
  auto inside = [&](const Vec2& l) { return std::abs(l.x) <= hl && std::abs(l.y) <= hw; };
  if (inside(la) || inside(lb)) return true;
  const auto c = box.corners();
  for (std::size_t i = 0; i < 4; ++i) {
    if (segments_intersect(a, b, c[i], c[(i + 1) % 4])) return true;
  }
  return false;
}

/// shapely's polygon.intersects(box) for an axis-aligned box (touching counts).
inline bool polygon_intersects_box(const geometry::Polygon& poly, const geometry::Aabb& box) {
  if (poly.empty()) return false;
  const geometry::Aabb pb = poly.bounds();
  if (pb.max.x < box.min.x || pb.min.x > box.max.x || pb.max.y < box.min.y || pb.min.y > box.max.y)
    return false;
  auto in_box = [&box](const Vec2& v) {
    return v.x >= box.min.x && v.x <= box.max.x && v.y >= box.min.y && v.y <= box.max.y;
  };
  for (const Vec2& v : poly.outer) {
    if (in_box(v)) return true;
  }
  const std::array<Vec2, 4> c{Vec2{box.min.x, box.min.y}, Vec2{box.max.x, box.min.y},
                              Vec2{box.max.x, box.max.y}, Vec2{box.min.x, box.max.y}};
  if (polygon_side(poly, c[0]) >= 0) return true;
  // No outer vertex in the box and a box corner outside the polygon: they meet only where an
  // edge (of the outer ring or of a hole) crosses the box boundary.
  auto ring_crosses = [&](const std::vector<Vec2>& ring) {
    const std::size_t n = ring.size();
    for (std::size_t i = 0, j = n - 1; i < n; j = i++) {
      const Vec2& a = ring[j];
      const Vec2& b = ring[i];
      if (std::max(a.x, b.x) < box.min.x || std::min(a.x, b.x) > box.max.x ||
          std::max(a.y, b.y) < box.min.y || std::min(a.y, b.y) > box.max.y) {
        continue;
      }
      if (in_box(a) || in_box(b)) return true;
      for (std::size_t k = 0; k < 4; ++k) {
        if (segments_intersect(a, b, c[k], c[(k + 1) % 4])) return true;
      }
    }
    return false;
  };
  if (ring_crosses(poly.outer)) return true;
  for (const auto& h : poly.holes) {
    if (ring_crosses(h)) return true;
  }
  return false;
}

}  // namespace dplan::planners::pdm::detail

#include "dplan/geometry/polyline.hpp"

#include <algorithm>
#include <limits>

#include "dplan/core/error.hpp"

namespace dplan::geometry {

Polyline::Polyline(std::vector<Vec2> points) : points_(std::move(points)) {
  s_.resize(points_.size(), 0.0);
  for (std::size_t i = 1; i < points_.size(); ++i) {
    s_[i] = s_[i - 1] + distance(points_[i - 1], points_[i]);
  }
}

Projection Polyline::project(const Vec2& p) const {
  return project(p, 0, points_.size() > 1 ? points_.size() - 1 : 1);
}

Projection Polyline::project(const Vec2& p, std::size_t first, std::size_t last) const {
  if (points_.empty()) throw Error("Polyline::project on an empty polyline");
  Projection best;
  if (points_.size() == 1) {
    best.foot = points_[0];
    best.distance = distance(p, points_[0]);
    return best;
  }
  const std::size_t num_segments = points_.size() - 1;
  last = std::min(last, num_segments);
  first = std::min(first, last == 0 ? 0 : last - 1);
  double best_d2 = std::numeric_limits<double>::infinity();
  for (std::size_t i = first; i < last; ++i) {
    const Vec2& a = points_[i];
    const Vec2 ab = points_[i + 1] - a;
    const double len2 = ab.squared_norm();
    double u = len2 > 0.0 ? (p - a).dot(ab) / len2 : 0.0;
    u = std::clamp(u, 0.0, 1.0);
    const Vec2 foot = a + ab * u;
    const double d2 = (p - foot).squared_norm();
    if (d2 < best_d2) {
      best_d2 = d2;
      best.segment = i;
      best.foot = foot;
      best.s = s_[i] + u * (s_[i + 1] - s_[i]);
    }
  }
  best.distance = std::sqrt(best_d2);
  // Signed by the side of the nearest segment. Past either end, the lateral offset is measured
  // against the end segment's extended line (so a point 3 m beyond the end, 1 m left, gives +1).
  const Vec2& a = points_[best.segment];
  const Vec2 ab = points_[best.segment + 1] - a;
  const double len = ab.norm();
  const double line_offset = len > 0.0 ? ab.cross(p - a) / len : 0.0;
  const double along = len > 0.0 ? (p - a).dot(ab) / len : 0.0;
  const bool before_start = best.segment == 0 && along < 0.0;
  const bool after_end = best.segment + 1 == num_segments && along > len;
  if (before_start || after_end) {
    best.lateral = line_offset;
  } else {
    best.lateral = line_offset >= 0.0 ? best.distance : -best.distance;
  }
  return best;
}

std::size_t Polyline::segment_at(double s) const {
  if (points_.size() < 2) return 0;
  if (s <= 0.0) return 0;
  if (s >= s_.back()) return points_.size() - 2;
  auto it = std::upper_bound(s_.begin(), s_.end(), s);
  const auto idx = static_cast<std::size_t>(std::distance(s_.begin(), it));
  return std::min(idx - 1, points_.size() - 2);
}

Vec2 Polyline::point_at(double s) const {
  if (points_.empty()) throw Error("Polyline::point_at on an empty polyline");
  if (points_.size() == 1) return points_[0];
  s = std::clamp(s, 0.0, s_.back());
  const std::size_t i = segment_at(s);
  const double seg = s_[i + 1] - s_[i];
  const double u = seg > 0.0 ? (s - s_[i]) / seg : 0.0;
  return points_[i] + (points_[i + 1] - points_[i]) * u;
}

double Polyline::heading_at(double s) const {
  if (points_.size() < 2) return 0.0;
  std::size_t i = segment_at(std::clamp(s, 0.0, s_.back()));
  // Skip zero-length segments so the heading is defined.
  while (i + 1 < points_.size() - 1 && s_[i + 1] - s_[i] <= 0.0) ++i;
  return (points_[i + 1] - points_[i]).angle();
}

Pose2 Polyline::pose_at(double s) const {
  const Vec2 p = point_at(s);
  return {p.x, p.y, heading_at(s)};
}

std::vector<Vec2> Polyline::resample(std::size_t n) const {
  if (points_.empty()) throw Error("Polyline::resample on an empty polyline");
  if (n < 2) throw Error("Polyline::resample needs n >= 2");
  std::vector<Vec2> out;
  out.reserve(n);
  const double total = length();
  std::size_t seg = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const double s = total * static_cast<double>(k) / static_cast<double>(n - 1);
    if (points_.size() == 1) {
      out.push_back(points_[0]);
      continue;
    }
    while (seg + 2 < points_.size() && s_[seg + 1] < s) ++seg;
    const double len = s_[seg + 1] - s_[seg];
    const double u = len > 0.0 ? std::clamp((s - s_[seg]) / len, 0.0, 1.0) : 0.0;
    out.push_back(points_[seg] + (points_[seg + 1] - points_[seg]) * u);
  }
  return out;
}

std::vector<Vec2> Polyline::resample_by_distance(double step) const {
  if (points_.empty()) throw Error("Polyline::resample_by_distance on an empty polyline");
  if (!(step > 0.0)) throw Error("Polyline::resample_by_distance needs step > 0");
  std::vector<Vec2> out;
  const double total = length();
  const auto n = static_cast<std::size_t>(total / step);
  out.reserve(n + 2);
  for (std::size_t k = 0; k <= n; ++k) out.push_back(point_at(static_cast<double>(k) * step));
  if (total - static_cast<double>(n) * step > 1e-9) out.push_back(points_.back());
  return out;
}

Polyline Polyline::reversed() const {
  std::vector<Vec2> pts(points_.rbegin(), points_.rend());
  return Polyline(std::move(pts));
}

Polyline Polyline::slice(double s0, double s1) const {
  if (points_.empty()) return {};
  s0 = std::clamp(s0, 0.0, length());
  s1 = std::clamp(s1, s0, length());
  std::vector<Vec2> pts{point_at(s0)};
  for (std::size_t i = 0; i < points_.size(); ++i) {
    if (s_[i] > s0 && s_[i] < s1) pts.push_back(points_[i]);
  }
  pts.push_back(point_at(s1));
  return Polyline(std::move(pts));
}

std::vector<Vec2> remove_duplicate_points(const std::vector<Vec2>& points, double eps) {
  std::vector<Vec2> out;
  out.reserve(points.size());
  for (const Vec2& p : points) {
    if (out.empty() || distance(out.back(), p) > eps) out.push_back(p);
  }
  return out;
}

std::vector<Vec2> offset_polyline(const std::vector<Vec2>& pts, double d) {
  std::vector<Vec2> out;
  const std::size_t n = pts.size();
  out.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Vec2 a = i > 0 ? (pts[i] - pts[i - 1]).normalized() : Vec2{};
    const Vec2 b = i + 1 < n ? (pts[i + 1] - pts[i]).normalized() : Vec2{};
    Vec2 dir = (a + b).normalized();
    if (dir.norm() == 0.0) dir = i + 1 < n ? b : a;
    double scale = 1.0;
    if (i > 0 && i + 1 < n) {
      // Mitre: keep the offset lines parallel to both segments, bounded for sharp corners.
      const double c = std::max(0.5, dir.dot(b));
      scale = 1.0 / c;
    }
    out.push_back(pts[i] + dir.left_normal() * (d * scale));
  }
  return out;
}

}  // namespace dplan::geometry

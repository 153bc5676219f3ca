#include "dplan/sim/path_geometry.hpp"

#include <algorithm>
#include <cmath>

#include "geometry/detail/boost_types.hpp"

namespace dplan::sim {

using geometry::Polygon;
using geometry::Polyline;
using geometry::Vec2;

Polygon corridor_polygon(const Polyline& path, double s0, double s1, double half_width,
                         bool square_caps) {
  if (path.size() < 2 || !(s1 > s0)) return {};
  const Polyline piece = path.slice(s0, s1);
  if (piece.size() < 2 || piece.length() <= 0.0) return {};
  // Dense baselines (0.5 m vertices) make every later intersection and distance test slow; a
  // 2 cm Douglas-Peucker simplification keeps the corridor within 2 cm of the exact one.
  std::vector<Vec2> pts;
  if (piece.size() > 8) {
    namespace bg = boost::geometry;
    geometry::detail::BLinestring line;
    line.reserve(piece.size());
    for (const Vec2& p : piece.points()) line.push_back(geometry::detail::to_boost(p));
    geometry::detail::BLinestring simple;
    bg::simplify(line, simple, 0.02);
    pts.reserve(simple.size());
    for (const auto& p : simple) pts.push_back(geometry::detail::from_boost(p));
  } else {
    pts = piece.points();
  }
  if (pts.size() < 2) return {};
  if (square_caps) {
    pts.front() = pts.front() - (pts[1] - pts[0]).normalized() * half_width;
    const std::size_t k = pts.size() - 1;
    pts.back() = pts.back() + (pts[k] - pts[k - 1]).normalized() * half_width;
  }
  std::vector<Vec2> left;
  std::vector<Vec2> right;
  left.reserve(pts.size());
  right.reserve(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) {
    Vec2 d;
    if (i > 0) d += (pts[i] - pts[i - 1]).normalized();
    if (i + 1 < pts.size()) d += (pts[i + 1] - pts[i]).normalized();
    if (d.squared_norm() < 1e-12)
      d = (pts[std::min(i + 1, pts.size() - 1)] - pts[i > 0 ? i - 1 : 0]).normalized();
    const Vec2 n = d.normalized().left_normal();
    left.push_back(pts[i] + n * half_width);
    right.push_back(pts[i] - n * half_width);
  }
  return geometry::polygon_from_boundaries(left, right);
}

InterpolatedPath::InterpolatedPath(std::vector<geometry::Pose2> discrete)
    : discrete_(std::move(discrete)) {
  std::vector<Vec2> pts;
  pts.reserve(discrete_.size());
  unwrapped_.resize(discrete_.size());
  for (std::size_t i = 0; i < discrete_.size(); ++i) {
    pts.push_back(discrete_[i].position());
    unwrapped_[i] = i == 0 ? discrete_[i].heading
                           : unwrapped_[i - 1] + geometry::angle_diff(discrete_[i].heading,
                                                                      discrete_[i - 1].heading);
  }
  line_ = Polyline(std::move(pts));
}

InterpolatedPath InterpolatedPath::from_lanes(const std::vector<const scenario::Lane*>& lanes) {
  std::vector<geometry::Pose2> out;
  for (const scenario::Lane* lane : lanes) {
    const auto& pts = lane->centerline.points();
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const double h = i + 1 < pts.size() ? (pts[i + 1] - pts[i]).angle()
                                          : (i > 0 ? (pts[i] - pts[i - 1]).angle() : 0.0);
      if (!out.empty() && geometry::distance(out.back().position(), pts[i]) < 1e-6) continue;
      out.push_back({pts[i].x, pts[i].y, h});
    }
  }
  return InterpolatedPath(std::move(out));
}

geometry::Pose2 InterpolatedPath::pose_at(double s) const {
  if (discrete_.empty()) return {};
  if (discrete_.size() == 1) return discrete_[0];
  const auto& arc = line_.arc_lengths();
  s = std::clamp(s, 0.0, arc.back());
  auto it = std::upper_bound(arc.begin(), arc.end(), s);
  std::size_t i =
      it == arc.begin() ? 0 : static_cast<std::size_t>(std::distance(arc.begin(), it)) - 1;
  i = std::min(i, discrete_.size() - 2);
  const double len = arc[i + 1] - arc[i];
  const double u = len > 0.0 ? (s - arc[i]) / len : 0.0;
  const auto& a = discrete_[i];
  const auto& b = discrete_[i + 1];
  return {a.x + u * (b.x - a.x), a.y + u * (b.y - a.y),
          geometry::wrap_angle(unwrapped_[i] + u * (unwrapped_[i + 1] - unwrapped_[i]))};
}

InterpolatedPath InterpolatedPath::offset(double d) const {
  std::vector<geometry::Pose2> out = discrete_;
  for (auto& p : out) {
    p.x += d * std::cos(p.heading + geometry::kPi / 2);
    p.y += d * std::sin(p.heading + geometry::kPi / 2);
  }
  return InterpolatedPath(std::move(out));
}

double polygon_distance(const Polygon& a, const Polygon& b) {
  namespace bg = boost::geometry;
  return bg::distance(geometry::detail::to_boost(a), geometry::detail::to_boost(b));
}

Polyline concatenate(const Polyline& a, const Polyline& b) {
  std::vector<Vec2> pts = a.points();
  for (const Vec2& p : b.points()) {
    if (pts.empty() || geometry::distance(pts.back(), p) > 1e-6) pts.push_back(p);
  }
  return Polyline(std::move(pts));
}

double curvature_at_start(const Polyline& line) {
  if (line.length() <= 0.0) return 0.0;
  const Vec2 p0 = line.point_at(0.0);
  const Vec2 p1 = line.point_at(2.0);
  const Vec2 p2 = line.point_at(4.0);
  const double a = geometry::distance(p0, p1);
  const double b = geometry::distance(p1, p2);
  const double c = geometry::distance(p0, p2);
  if (a * b * c <= 1e-12) return 0.0;
  const double area2 = (p1 - p0).cross(p2 - p0);  // twice the signed area
  return 2.0 * area2 / (a * b * c);               // 4 * area / (abc)
}

}  // namespace dplan::sim

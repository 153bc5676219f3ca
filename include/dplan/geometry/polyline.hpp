// Polylines with arc-length parametrisation: projection, interpolation and resampling.
//
//   Polyline lane({{0, 0}, {10, 0}, {10, 10}});
//   auto proj = lane.project({4, 1});        // s = 4, lateral = +1 (left of the line)
//   Pose2 p = lane.pose_at(15.0);            // (10, 5), heading pi/2
//   std::vector<Vec2> pts = lane.resample(20);
#pragma once

#include <cstddef>
#include <vector>

#include "dplan/geometry/vec2.hpp"

namespace dplan::geometry {

/// Result of projecting a point onto a polyline.
struct Projection {
  double s = 0.0;         ///< arc length of the foot point from the start, metres
  double lateral = 0.0;   ///< signed offset, > 0 left of the driving direction, metres
  double distance = 0.0;  ///< unsigned distance to the foot point, metres
  std::size_t segment = 0;
  Vec2 foot;
};

class Polyline {
 public:
  Polyline() = default;
  explicit Polyline(std::vector<Vec2> points);

  const std::vector<Vec2>& points() const { return points_; }
  /// Cumulative arc length at each vertex; arc_lengths()[0] == 0.
  const std::vector<double>& arc_lengths() const { return s_; }
  std::size_t size() const { return points_.size(); }
  bool empty() const { return points_.empty(); }
  double length() const { return s_.empty() ? 0.0 : s_.back(); }
  const Vec2& front() const { return points_.front(); }
  const Vec2& back() const { return points_.back(); }

  /// Orthogonal projection onto the nearest segment. Beyond the ends, `s` is clamped to
  /// [0, length] and `lateral` is measured against the end segment's line.
  /// Throws dplan::Error on an empty polyline.
  Projection project(const Vec2& p) const;
  /// Like project(), but only searches segments in [first, last) (a hint from a previous call).
  Projection project(const Vec2& p, std::size_t first, std::size_t last) const;

  /// Point at arc length s (clamped to [0, length]); linear between vertices.
  Vec2 point_at(double s) const;
  /// Heading of the segment containing s.
  double heading_at(double s) const;
  /// Pose at arc length s: point_at(s) with heading_at(s).
  Pose2 pose_at(double s) const;

  /// `n` points at equal arc-length spacing from the first to the last vertex (n >= 2).
  std::vector<Vec2> resample(std::size_t n) const;
  /// Points every `step` metres from the start; the last vertex is always included.
  std::vector<Vec2> resample_by_distance(double step) const;

  /// The same line traversed backwards.
  Polyline reversed() const;
  /// Sub-line between arc lengths s0 < s1.
  Polyline slice(double s0, double s1) const;

 private:
  std::size_t segment_at(double s) const;

  std::vector<Vec2> points_;
  std::vector<double> s_;
};

/// Removes consecutive duplicates (closer than `eps` metres).
std::vector<Vec2> remove_duplicate_points(const std::vector<Vec2>& points, double eps = 1e-6);

/// A polyline offset sideways by `d` metres (> 0 left), mitred at the vertices.
std::vector<Vec2> offset_polyline(const std::vector<Vec2>& pts, double d);

}  // namespace dplan::geometry

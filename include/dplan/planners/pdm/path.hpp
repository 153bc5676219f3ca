// PDM's path (tuplan's PDMPath): a discrete path of poses, interpolated in x, y and the unwrapped
// heading over arc length, with shapely's nearest-point projection made fast by a segment R-tree.
//
//   pdm::PdmPath path(discrete_poses);             // e.g. pdm::discrete_centerline(...)
//   double s = path.project(ego.rear_axle.position());
//   geometry::Pose2 p = path.interpolate(s + 5.0);  // distances clipped to [1e-5, length]
//   pdm::PdmPath right = path.offset(-1.0);         // parallel_discrete_path
#pragma once

#include <memory>
#include <vector>

#include "dplan/sim/path_geometry.hpp"

namespace dplan::planners::pdm {

class PdmPath {
 public:
  PdmPath() = default;
  explicit PdmPath(std::vector<geometry::Pose2> discrete);

  const sim::InterpolatedPath& path() const { return path_; }
  const std::vector<geometry::Pose2>& discrete() const { return path_.discrete(); }
  const geometry::Polyline& line() const { return path_.line(); }
  double length() const { return path_.length(); }
  bool empty() const { return path_.empty(); }

  /// shapely's LineString.project: the nearest point's arc length and distance (the first
  /// segment on ties), exactly as Polyline::project but in O(log n).
  geometry::Projection projection(const geometry::Vec2& p) const;
  double project(const geometry::Vec2& p) const { return projection(p).s; }
  /// PDMPath.interpolate: the pose at arc length s clipped to [1e-5, length].
  geometry::Pose2 interpolate(double s) const;
  /// The path shifted by `offset` (> 0 left) at every vertex along heading + pi/2.
  PdmPath offset(double offset) const;

  struct Index;

 private:
  sim::InterpolatedPath path_;
  std::shared_ptr<const Index> index_;
};

}  // namespace dplan::planners::pdm

#include "dplan/geometry/prepared_polygon.hpp"

#include <limits>

#include "geometry/detail/boost_types.hpp"

namespace dplan::geometry {

struct PreparedPolygon::Impl {
  detail::BPolygon polygon;
};

PreparedPolygon::PreparedPolygon(const Polygon& polygon) {
  if (polygon.empty()) return;
  auto impl = std::make_shared<Impl>();
  impl->polygon = detail::to_boost(polygon);
  bounds_ = polygon.bounds();
  impl_ = std::move(impl);
}

namespace {

bool boxes_overlap(const Aabb& a, const Aabb& b) {
  return a.min.x <= b.max.x && b.min.x <= a.max.x && a.min.y <= b.max.y && b.min.y <= a.max.y;
}

}  // namespace

bool PreparedPolygon::intersects(const PreparedPolygon& other) const {
  if (!impl_ || !other.impl_ || !boxes_overlap(bounds_, other.bounds_)) return false;
  return boost::geometry::intersects(impl_->polygon, other.impl_->polygon);
}

double PreparedPolygon::distance(const PreparedPolygon& other) const {
  if (!impl_ || !other.impl_) return std::numeric_limits<double>::infinity();
  return boost::geometry::distance(impl_->polygon, other.impl_->polygon);
}

bool PreparedPolygon::contains(const Vec2& p) const {
  if (!impl_ || p.x < bounds_.min.x || p.x > bounds_.max.x || p.y < bounds_.min.y ||
      p.y > bounds_.max.y)
    return false;
  return boost::geometry::within(detail::to_boost(p), impl_->polygon);
}

}  // namespace dplan::geometry

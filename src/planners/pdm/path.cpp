#include "dplan/planners/pdm/path.hpp"

#include <algorithm>
#include <boost/geometry/index/rtree.hpp>
#include <limits>

#include "geometry/detail/boost_types.hpp"

namespace dplan::planners::pdm {

namespace bgi = boost::geometry::index;
using geometry::detail::BPoint;
using geometry::detail::BSegment;

struct PdmPath::Index {
  using Value = std::pair<BSegment, std::size_t>;
  bgi::rtree<Value, bgi::quadratic<16>> tree;
};

PdmPath::PdmPath(std::vector<geometry::Pose2> discrete) : path_(std::move(discrete)) {
  const auto& pts = path_.line().points();
  if (pts.size() < 2) return;
  std::vector<Index::Value> values;
  values.reserve(pts.size() - 1);
  for (std::size_t i = 0; i + 1 < pts.size(); ++i) {
    values.emplace_back(BSegment(BPoint(pts[i].x, pts[i].y), BPoint(pts[i + 1].x, pts[i + 1].y)),
                        i);
  }
  auto index = std::make_shared<Index>();
  index->tree = decltype(index->tree)(values.begin(), values.end());
  index_ = std::move(index);
}

geometry::Projection PdmPath::projection(const geometry::Vec2& p) const {
  const geometry::Polyline& line = path_.line();
  if (!index_) return line.project(p);
  // The few nearest segments by the tree, then Polyline's own arithmetic on each, keeping the
  // first (lowest) segment among equal distances as a full scan would.
  geometry::Projection best;
  best.distance = std::numeric_limits<double>::infinity();
  std::size_t best_segment = std::numeric_limits<std::size_t>::max();
  const BPoint bp(p.x, p.y);
  for (auto it = index_->tree.qbegin(bgi::nearest(bp, 4)); it != index_->tree.qend(); ++it) {
    const geometry::Projection q = line.project(p, it->second, it->second + 1);
    if (q.distance < best.distance || (q.distance == best.distance && it->second < best_segment)) {
      best = q;
      best_segment = it->second;
    }
  }
  return best;
}

geometry::Pose2 PdmPath::interpolate(double s) const {
  return path_.pose_at(std::clamp(s, 1e-5, std::max(1e-5, path_.length())));
}

PdmPath PdmPath::offset(double offset) const { return PdmPath(path_.offset(offset).discrete()); }

}  // namespace dplan::planners::pdm

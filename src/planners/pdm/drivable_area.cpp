#include "dplan/planners/pdm/drivable_area.hpp"

#include <algorithm>
#include <boost/geometry/index/rtree.hpp>

#include "geometry/detail/boost_types.hpp"
#include "planners/pdm/detail/fast_geometry.hpp"

namespace dplan::planners::pdm {

namespace bgi = boost::geometry::index;
using geometry::Vec2;
using geometry::detail::BBox;
using geometry::detail::BPoint;
using scenario::ElementId;

namespace {

using BoxValue = std::pair<BBox, std::size_t>;
using BoxTree = bgi::rtree<BoxValue, bgi::quadratic<16>>;

BBox envelope(const geometry::Polygon& p) {
  const geometry::Aabb b = p.bounds();
  return {{b.min.x, b.min.y}, {b.max.x, b.max.y}};
}

}  // namespace

struct DrivableAreaMap::Impl {
  // A candidate selection unit: a roadblock (its interior lanes) or a car park, in nuPlan's layer
  // order (roadblocks, roadblock connectors, car parks).
  struct Group {
    const geometry::Polygon* polygon = nullptr;  // tested against the patch
    std::vector<std::size_t> elements;           // into elements
  };
  struct Element {
    ElementId id = scenario::kNoId;
    const geometry::Polygon* polygon = nullptr;
    geometry::Aabb bounds;
    std::unique_ptr<detail::RingIndex> index;  // built when first selected
  };
  std::vector<Group> groups;
  std::vector<Element> elements;
  BoxTree group_tree;
  BoxTree element_tree;
  // Current selection.
  std::vector<std::size_t> selected;    // element indices, in order
  std::vector<int> selection_index;     // element -> index in selected, -1 when not selected
  std::vector<char> selected_on_route;  // per selection entry
};

DrivableAreaMap::DrivableAreaMap(const scenario::Map& map) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  const scenario::MapData& d = map.data();
  auto add_element = [&m](ElementId id, const geometry::Polygon& poly) {
    m.elements.push_back({id, &poly, poly.bounds(), nullptr});
    return m.elements.size() - 1;
  };
  for (const auto* blocks : {&d.roadblocks, &d.roadblock_connectors}) {
    for (const scenario::Roadblock& b : *blocks) {
      Impl::Group g;
      g.polygon = &b.polygon;
      for (ElementId lane_id : b.lane_ids) {
        const scenario::Lane* lane = map.lane(lane_id);
        if (lane == nullptr || lane->polygon.empty()) continue;
        g.elements.push_back(add_element(lane->id, lane->polygon));
      }
      if (!g.elements.empty()) m.groups.push_back(std::move(g));
    }
  }
  for (const scenario::DrivableArea& a : d.drivable_areas) {
    if (a.kind != "carpark" || a.polygon.empty()) continue;
    Impl::Group g;
    g.polygon = &a.polygon;
    g.elements.push_back(add_element(a.id, a.polygon));
    m.groups.push_back(std::move(g));
  }
  std::vector<BoxValue> group_boxes;
  for (std::size_t i = 0; i < m.groups.size(); ++i) {
    const Impl::Group& g = m.groups[i];
    if (!g.polygon->empty()) {
      group_boxes.emplace_back(envelope(*g.polygon), i);
    } else {
      // A roadblock without its own polygon: the union of its lanes' boxes.
      geometry::Aabb b = m.elements[g.elements.front()].bounds;
      for (std::size_t e : g.elements) {
        const auto& eb = m.elements[e].bounds;
        b.min.x = std::min(b.min.x, eb.min.x);
        b.min.y = std::min(b.min.y, eb.min.y);
        b.max.x = std::max(b.max.x, eb.max.x);
        b.max.y = std::max(b.max.y, eb.max.y);
      }
      group_boxes.emplace_back(BBox{{b.min.x, b.min.y}, {b.max.x, b.max.y}}, i);
    }
  }
  m.group_tree = BoxTree(group_boxes.begin(), group_boxes.end());
  std::vector<BoxValue> element_boxes;
  for (std::size_t i = 0; i < m.elements.size(); ++i)
    element_boxes.emplace_back(envelope(*m.elements[i].polygon), i);
  m.element_tree = BoxTree(element_boxes.begin(), element_boxes.end());
  m.selection_index.assign(m.elements.size(), -1);
}

DrivableAreaMap::~DrivableAreaMap() = default;
DrivableAreaMap::DrivableAreaMap(DrivableAreaMap&&) noexcept = default;
DrivableAreaMap& DrivableAreaMap::operator=(DrivableAreaMap&&) noexcept = default;

void DrivableAreaMap::update(const Vec2& center, double radius_m,
                             const std::unordered_set<ElementId>& route_lanes) {
  Impl& m = *impl_;
  for (std::size_t e : m.selected) m.selection_index[e] = -1;
  m.selected.clear();
  m.selected_on_route.clear();
  const BBox patch_box{{center.x - radius_m, center.y - radius_m},
                       {center.x + radius_m, center.y + radius_m}};
  const geometry::Aabb patch{{center.x - radius_m, center.y - radius_m},
                             {center.x + radius_m, center.y + radius_m}};
  std::vector<std::size_t> groups;
  for (auto it = m.group_tree.qbegin(bgi::intersects(patch_box)); it != m.group_tree.qend(); ++it) {
    groups.push_back(it->second);
  }
  std::sort(groups.begin(), groups.end());
  for (std::size_t gi : groups) {
    const Impl::Group& g = m.groups[gi];
    bool hit = false;
    if (!g.polygon->empty()) {
      // A box fully inside the patch needs no exact test.
      const geometry::Aabb b = g.polygon->bounds();
      hit = (b.min.x >= center.x - radius_m && b.max.x <= center.x + radius_m &&
             b.min.y >= center.y - radius_m && b.max.y <= center.y + radius_m) ||
            detail::polygon_intersects_box(*g.polygon, patch);
    } else {
      for (std::size_t e : g.elements)
        hit = hit || detail::polygon_intersects_box(*m.elements[e].polygon, patch);
    }
    if (!hit) continue;
    for (std::size_t e : g.elements) {
      if (m.selection_index[e] >= 0) continue;
      if (!m.elements[e].index)
        m.elements[e].index = std::make_unique<detail::RingIndex>(m.elements[e].polygon->outer);
      m.selection_index[e] = static_cast<int>(m.selected.size());
      m.selected.push_back(e);
      m.selected_on_route.push_back(route_lanes.count(m.elements[e].id) != 0 ? 1 : 0);
    }
  }
}

namespace {

// detail::polygon_side through the element's band index.
int side(const DrivableAreaMap::Impl::Element& e, const Vec2& p) {
  const int outer = e.index ? e.index->side(p) : detail::ring_side(e.polygon->outer, p);
  if (outer <= 0) return outer;
  for (const auto& h : e.polygon->holes) {
    const int s = detail::ring_side(h, p);
    if (s >= 0) return s == 0 ? 0 : -1;
  }
  return 1;
}

}  // namespace

std::size_t DrivableAreaMap::size() const { return impl_->selected.size(); }
ElementId DrivableAreaMap::id(std::size_t i) const {
  return impl_->elements[impl_->selected.at(i)].id;
}
const geometry::Polygon& DrivableAreaMap::polygon(std::size_t i) const {
  return *impl_->elements[impl_->selected.at(i)].polygon;
}
bool DrivableAreaMap::on_route(std::size_t i) const { return impl_->selected_on_route.at(i) != 0; }

void DrivableAreaMap::containing(const Vec2& p, std::vector<std::size_t>* out) const {
  out->clear();
  const Impl& m = *impl_;
  const BPoint bp(p.x, p.y);
  for (auto it = m.element_tree.qbegin(bgi::intersects(bp)); it != m.element_tree.qend(); ++it) {
    const int sel = m.selection_index[it->second];
    if (sel < 0) continue;
    if (side(m.elements[it->second], p) > 0) out->push_back(static_cast<std::size_t>(sel));
  }
  std::sort(out->begin(), out->end());
}

std::vector<std::size_t> DrivableAreaMap::intersecting(const Vec2& p) const {
  std::vector<std::size_t> out;
  const Impl& m = *impl_;
  const BPoint bp(p.x, p.y);
  for (auto it = m.element_tree.qbegin(bgi::intersects(bp)); it != m.element_tree.qend(); ++it) {
    const int sel = m.selection_index[it->second];
    if (sel < 0) continue;
    if (side(m.elements[it->second], p) >= 0) out.push_back(static_cast<std::size_t>(sel));
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace dplan::planners::pdm

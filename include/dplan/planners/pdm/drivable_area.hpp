// PDM's drivable-area map (get_drivable_area_map): the lane polygons of every roadblock, the lane
// connector polygons of every roadblock connector and the car-park polygons in the square patch
// around the ego centre, keyed by id, with point-in-polygon queries for the scorer.
//
//   pdm::DrivableAreaMap drivable(map);                  // indexes the whole map once
//   drivable.update(ego_center, 50.0, route.lane_ids);   // every iteration
//   drivable.containing(corner, &hits);                  // indices of polygons strictly containing
//   it bool on_route = drivable.on_route(hits[0]);
#pragma once

#include <memory>
#include <unordered_set>
#include <vector>

#include "dplan/geometry/polygon.hpp"
#include "dplan/scenario/map.hpp"

namespace dplan::planners::pdm {

class DrivableAreaMap {
 public:
  /// Indexes the map's roadblocks, roadblock connectors and car parks (DrivableArea kind
  /// "carpark"). The map must outlive this object.
  explicit DrivableAreaMap(const scenario::Map& map);
  ~DrivableAreaMap();
  DrivableAreaMap(const DrivableAreaMap&) = delete;
  DrivableAreaMap& operator=(const DrivableAreaMap&) = delete;
  DrivableAreaMap(DrivableAreaMap&&) noexcept;
  DrivableAreaMap& operator=(DrivableAreaMap&&) noexcept;

  /// Selects the elements whose polygon intersects the square [center +- radius] (nuPlan's
  /// get_proximal_map_objects): the interior lanes of the roadblocks, then those of the roadblock
  /// connectors, then the car parks. `route_lanes` marks the on-route ones.
  void update(const geometry::Vec2& center, double radius_m,
              const std::unordered_set<scenario::ElementId>& route_lanes);

  /// The selection, in order.
  std::size_t size() const;
  scenario::ElementId id(std::size_t i) const;
  const geometry::Polygon& polygon(std::size_t i) const;
  bool on_route(std::size_t i) const;

  /// Indices of the selected polygons that strictly contain p (shapely's contains), appended to
  /// `out` after clearing it.
  void containing(const geometry::Vec2& p, std::vector<std::size_t>* out) const;
  /// Indices of the selected polygons that intersect p (interior or boundary).
  std::vector<std::size_t> intersecting(const geometry::Vec2& p) const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace dplan::planners::pdm

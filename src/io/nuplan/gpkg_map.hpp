// The nuPlan map (.gpkg, GeoPackage via GDAL): the vector layers around a region, reprojected
// to the map's projected CRS, as raw rows (RawMap) with ids unique across layers (IdMap).
#pragma once

#include <cpl_error.h>
#include <gdal_priv.h>
#include <ogr_spatialref.h>
#include <ogrsf_frmts.h>

#include "io/nuplan/common.hpp"

namespace dplan::io::nuplan {

void gdal_init();

// GDAL prints errors to stderr by default; inside the importer they become DataErrors.
class QuietGdal {
 public:
  QuietGdal() : pusher_(CPLQuietErrorHandler) { CPLErrorReset(); }
  static std::string last_error() {
    const char* msg = CPLGetLastErrorMsg();
    return msg != nullptr && *msg != '\0' ? std::string(msg) : std::string("no detail from GDAL");
  }

 private:
  CPLErrorHandlerPusher pusher_;
};

struct CtDeleter {
  void operator()(OGRCoordinateTransformation* ct) const {
    OGRCoordinateTransformation::DestroyCT(ct);
  }
};

using CtPtr = std::unique_ptr<OGRCoordinateTransformation, CtDeleter>;

class ResultSet {
 public:
  ResultSet(GDALDataset& ds, OGRLayer* layer) : ds_(ds), layer_(layer) {}
  ResultSet(const ResultSet&) = delete;
  ResultSet& operator=(const ResultSet&) = delete;
  ResultSet(ResultSet&&) = delete;
  ResultSet& operator=(ResultSet&&) = delete;
  ~ResultSet() {
    if (layer_ != nullptr) ds_.ReleaseResultSet(layer_);
  }
  OGRLayer* get() const { return layer_; }

 private:
  GDALDataset& ds_;
  OGRLayer* layer_;
};

// Map element rows as the GPKG holds them, reprojected to the projected (UTM) frame.
struct GLane {
  Fid fid = 0;
  std::optional<Fid> group, left, right;
  std::optional<std::int64_t> index;
  std::optional<double> speed;
  Polygon polygon;
};

struct GConnector {
  Fid fid = 0;
  std::optional<Fid> exit_lane, entry_lane, group, intersection;
  std::optional<double> speed;
  std::vector<Fid> stop_lines;
  std::vector<Vec2> line;  // the layer's own geometry (fallback centerline)
};

struct GBaseline {
  std::optional<Fid> lane, connector;
  std::vector<Vec2> points;
};

struct GConnectorPolygon {
  std::optional<Fid> left, right;
  Polygon polygon;
};

struct GBlock {
  Fid fid = 0;
  std::optional<Fid> from, to, intersection;
  Polygon polygon;
};

struct GStop {
  Fid fid = 0;
  scenario::StopLineType type = scenario::StopLineType::kUnknown;
  std::vector<Fid> lanes;
  std::vector<Fid> connectors;
  Polygon polygon;
};

struct GArea {
  Fid fid = 0;
  int type = 0;
  std::vector<Polygon> parts;
};

enum MapLayer : std::size_t {
  kConnectors = 0,
  kLanes,
  kRoadblocks,
  kRoadblockConnectors,
  kStopLines,
  kIntersections,
  kCrosswalks,
  kRoadSegments,
  kGenericAreas,
  kCarparks,
  kBoundaries,
  kNumMapLayers
};

constexpr std::array<const char*, kNumMapLayers> kLayerNames = {"lane_connectors",
                                                                "lanes_polygons",
                                                                "lane_groups_polygons",
                                                                "lane_group_connectors",
                                                                "stop_polygons",
                                                                "intersections",
                                                                "crosswalks",
                                                                "road_segments",
                                                                "generic_drivable_areas",
                                                                "carpark_areas",
                                                                "boundaries"};

// GPKG fid -> scenario element id, per layer (see the file comment).
struct IdMap {
  std::array<ElementId, kNumMapLayers> offset{};
  std::array<std::unordered_set<Fid>, kNumMapLayers> fids;  // every fid of the layer, whole map
  std::vector<std::string> notes;

  ElementId id(MapLayer layer, Fid fid) const { return offset[layer] + fid; }
  bool has(MapLayer layer, Fid fid) const { return fids[layer].count(fid) != 0; }

  void build() {
    Fid max_fid = 0;
    for (const auto& s : fids) {
      for (Fid f : s) max_fid = std::max(max_fid, f);
    }
    ElementId base = 10;
    while (base <= max_fid) base *= 10;
    std::unordered_set<ElementId> taken;
    for (std::size_t l = 0; l < kNumMapLayers; ++l) {
      const bool collides =
          std::any_of(fids[l].begin(), fids[l].end(), [&](Fid f) { return taken.count(f) != 0; });
      offset[l] = collides ? static_cast<ElementId>(l + 1) * base : 0;
      if (collides) {
        notes.push_back(
            fmt::format("ids: {} fids collide with an earlier layer's; its ids are {} + fid",
                        kLayerNames[l], offset[l]));
      }
      for (Fid f : fids[l]) taken.insert(offset[l] + f);
    }
  }
};

struct RawMap {
  std::string crs;  // "EPSG:32619"
  std::vector<GLane> lanes;
  std::vector<GConnector> connectors;
  std::unordered_map<Fid, GBaseline> lane_baselines;       // by lane fid
  std::unordered_map<Fid, GBaseline> connector_baselines;  // by connector fid
  std::unordered_map<Fid, std::vector<Vec2>> boundaries;
  std::unordered_map<Fid, GConnectorPolygon> connector_polygons;  // by connector fid
  std::vector<GBlock> roadblocks;
  std::vector<GBlock> roadblock_connectors;
  std::vector<GStop> stop_lines;
  std::vector<GArea> intersections, crosswalks, road_segments, generic_areas, carparks;
  IdMap ids;
  std::vector<std::string> notes;
};

class GpkgReader {
 public:
  explicit GpkgReader(const fs::path& path) : file_(path.string()) {
    gdal_init();
    QuietGdal quiet;
    const char* drivers[] = {"GPKG", nullptr};
    ds_.reset(GDALDataset::Open(path.c_str(), GDAL_OF_VECTOR | GDAL_OF_READONLY, drivers, nullptr,
                                nullptr));
    if (!ds_)
      throw DataError(file_, "",
                      "cannot open as a GeoPackage (GDAL: " + QuietGdal::last_error() + ")");
    read_meta();
  }

  const std::string& file() const { return file_; }
  const std::string& crs() const { return crs_; }

  /// Every map element whose envelope meets `region` (projected metres).
  RawMap read(const geometry::Aabb& region, ImportReport& report, const std::string& log_file);

 private:
  void read_meta();
  OGRLayer* layer(const char* name, bool required) {
    OGRLayer* l = nullptr;
    {
      QuietGdal quiet;
      l = ds_->GetLayerByName(name);
    }
    if (l == nullptr && required) {
      throw DataError(file_, name, "layer is missing (not a nuPlan map?)");
    }
    return l;
  }
  int field(OGRLayer* l, const char* name, bool required) const {
    const int i = l->GetLayerDefn()->GetFieldIndex(name);
    if (i < 0 && required) {
      throw DataError(file_, std::string(l->GetName()) + "." + name, "field is missing");
    }
    return i;
  }

  // Source CRS (the layer's, or EPSG:4326 when it has none) -> projected CRS, and back.
  struct Transforms {
    CtPtr forward;
    CtPtr inverse;
  };
  Transforms& transforms(OGRLayer* l);

  // Features of `l` intersecting the region, reprojected; calls fn(feature, geometry).
  template <typename Fn>
  void for_each(OGRLayer* l, const geometry::Aabb& region, Fn&& fn);

  std::optional<Fid> fid_field(OGRFeature& f, int i, const char* layer, const char* name) const;
  std::vector<Fid> fid_list(OGRFeature& f, int i, const char* layer, const char* name) const;
  std::optional<double> real_field(OGRFeature& f, int i) const;

  std::vector<Vec2> line(const OGRGeometry* g, const char* layer, GIntBig fid) const;
  std::vector<Polygon> polygons(const OGRGeometry* g, const char* layer, GIntBig fid) const;
  Polygon largest(const std::vector<Polygon>& parts) const;

  // read()'s steps, layer by layer.
  using Layers = std::array<OGRLayer*, kNumMapLayers>;
  void read_all_fids(const Layers& layers, RawMap& m);
  void read_lanes(OGRLayer* l, const geometry::Aabb& region, RawMap& m);
  void read_connectors(OGRLayer* l, const geometry::Aabb& region, RawMap& m);
  void read_baselines(OGRLayer* baselines, const geometry::Aabb& region, RawMap& m);
  void read_connector_polygons(OGRLayer* l, const geometry::Aabb& region, RawMap& m);
  void read_roadblocks(const Layers& layers, const geometry::Aabb& region, RawMap& m);
  void read_stop_lines(OGRLayer* l, const geometry::Aabb& region, RawMap& m);
  void read_areas(const Layers& layers, MapLayer which, const geometry::Aabb& region,
                  std::vector<GArea>& out, const char* type_field);
  [[noreturn]] void fail_wrong_map(OGRLayer* lanes, const geometry::Aabb& region);

  std::string file_;
  GDALDatasetUniquePtr ds_;
  std::string crs_;
  OGRSpatialReference target_;
  std::map<std::string, Transforms> transforms_;  // by source CRS WKT
  std::vector<std::string> notes_;
};

}  // namespace dplan::io::nuplan

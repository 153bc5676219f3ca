#include "io/nuplan/gpkg_map.hpp"

namespace dplan::io::nuplan {

void gdal_init() {
  static std::once_flag once;
  std::call_once(once, [] { GDALAllRegister(); });
}

void GpkgReader::read_meta() {
  OGRLayer* meta = ds_->GetLayerByName("meta");
  std::unique_ptr<ResultSet> rs;
  if (meta == nullptr) {
    QuietGdal quiet;
    rs = std::make_unique<ResultSet>(
        *ds_, ds_->ExecuteSQL("SELECT key, value FROM meta", nullptr, nullptr));
    meta = rs->get();
  }
  if (meta == nullptr) {
    throw DataError(file_, "meta",
                    "table is missing (it names the map's projected coordinate system)");
  }
  const int key = meta->GetLayerDefn()->GetFieldIndex("key");
  const int value = meta->GetLayerDefn()->GetFieldIndex("value");
  if (key < 0) throw DataError(file_, "meta.key", "column is missing");
  if (value < 0) throw DataError(file_, "meta.value", "column is missing");
  std::optional<std::string> projected;
  meta->ResetReading();
  for (OGRFeatureUniquePtr f(meta->GetNextFeature()); f; f.reset(meta->GetNextFeature())) {
    if (f->IsFieldSetAndNotNull(key) &&
        std::string(f->GetFieldAsString(key)) == "projectedCoordSystem") {
      projected = f->IsFieldSetAndNotNull(value) ? f->GetFieldAsString(value) : "";
    }
  }
  if (!projected) throw DataError(file_, "meta.projectedCoordSystem", "key is missing");
  if (projected->empty()) throw DataError(file_, "meta.projectedCoordSystem", "value is empty");
  {
    QuietGdal quiet;
    if (target_.SetFromUserInput(projected->c_str()) != OGRERR_NONE) {
      throw DataError(file_, "meta.projectedCoordSystem",
                      "'" + *projected + "' is not a coordinate system PROJ knows (" +
                          QuietGdal::last_error() + ")");
    }
  }
  if (!target_.IsProjected()) {
    throw DataError(file_, "meta.projectedCoordSystem",
                    "'" + *projected + "' is not a projected (metric) coordinate system");
  }
  target_.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  const char* auth = target_.GetAuthorityName(nullptr);
  const char* code = target_.GetAuthorityCode(nullptr);
  crs_ = auth != nullptr && code != nullptr ? std::string(auth) + ":" + code : *projected;
}

GpkgReader::Transforms& GpkgReader::transforms(OGRLayer* l) {
  OGRSpatialReference src;
  const OGRSpatialReference* layer_srs = l->GetSpatialRef();
  if (layer_srs != nullptr) {
    src = *layer_srs;
  } else {
    src.importFromEPSG(4326);
    notes_.push_back(std::string("map: layer ") + l->GetName() +
                     " has no CRS; read as EPSG:4326 lon/lat");
  }
  src.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  char* wkt_raw = nullptr;
  src.exportToWkt(&wkt_raw);
  const std::string wkt = wkt_raw != nullptr ? wkt_raw : "";
  CPLFree(wkt_raw);
  auto it = transforms_.find(wkt);
  if (it != transforms_.end()) return it->second;
  QuietGdal quiet;
  Transforms t;
  t.forward.reset(OGRCreateCoordinateTransformation(&src, &target_));
  t.inverse.reset(OGRCreateCoordinateTransformation(&target_, &src));
  if (!t.forward || !t.inverse) {
    throw DataError(file_, "meta.projectedCoordSystem",
                    std::string("no transformation from layer ") + l->GetName() + "'s CRS to " +
                        crs_ + " (" + QuietGdal::last_error() + ")");
  }
  return transforms_.emplace(wkt, std::move(t)).first->second;
}

template <typename Fn>
void GpkgReader::for_each(OGRLayer* l, const geometry::Aabb& region, Fn&& fn) {
  Transforms& t = transforms(l);
  // The region in the layer's own CRS: the box's outline, densified, transformed back.
  std::vector<double> xs, ys;
  for (int i = 0; i <= 8; ++i) {
    const double u = i / 8.0;
    const double x = region.min.x + u * (region.max.x - region.min.x);
    const double y = region.min.y + u * (region.max.y - region.min.y);
    xs.insert(xs.end(), {x, x, region.min.x, region.max.x});
    ys.insert(ys.end(), {region.min.y, region.max.y, y, y});
  }
  {
    QuietGdal quiet;
    if (!t.inverse->Transform(static_cast<int>(xs.size()), xs.data(), ys.data())) {
      throw DataError(
          file_, "meta.projectedCoordSystem",
          fmt::format(
              "the log's area (x {:.0f}..{:.0f}, y {:.0f}..{:.0f} in {}) cannot be mapped to "
              "layer {}'s CRS: wrong projected coordinate system?",
              region.min.x, region.max.x, region.min.y, region.max.y, crs_, l->GetName()));
    }
  }
  const auto [x0, x1] = std::minmax_element(xs.begin(), xs.end());
  const auto [y0, y1] = std::minmax_element(ys.begin(), ys.end());
  const double pad_x = 0.05 * (*x1 - *x0) + 1e-9;
  const double pad_y = 0.05 * (*y1 - *y0) + 1e-9;
  l->SetSpatialFilterRect(*x0 - pad_x, *y0 - pad_y, *x1 + pad_x, *y1 + pad_y);
  l->ResetReading();
  QuietGdal quiet;
  for (OGRFeatureUniquePtr f(l->GetNextFeature()); f; f.reset(l->GetNextFeature())) {
    OGRGeometry* g = f->GetGeometryRef();
    if (g == nullptr || g->IsEmpty()) {
      notes_.push_back(
          fmt::format("map: {} fid {} has no geometry; skipped", l->GetName(), f->GetFID()));
      continue;
    }
    if (g->transform(t.forward.get()) != OGRERR_NONE) {
      throw DataError(file_, l->GetName(),
                      fmt::format("fid {}: reprojection to {} failed ({})", f->GetFID(), crs_,
                                  QuietGdal::last_error()));
    }
    fn(*f, *g);
  }
  l->SetSpatialFilter(nullptr);
  if (CPLGetLastErrorType() >= CE_Failure) {
    throw DataError(file_, l->GetName(),
                    "cannot read the layer (GDAL: " + QuietGdal::last_error() + ")");
  }
}

std::optional<Fid> GpkgReader::fid_field(OGRFeature& f, int i, const char* layer,
                                         const char* name) const {
  if (i < 0 || !f.IsFieldSetAndNotNull(i)) return std::nullopt;
  const OGRFieldType t = f.GetFieldDefnRef(i)->GetType();
  if (t == OFTInteger || t == OFTInteger64) return f.GetFieldAsInteger64(i);
  auto bad = [&](const std::string& got) {
    return DataError(file_, std::string(layer) + "." + name,
                     fmt::format("fid {}: expected an integer id, got '{}'", f.GetFID(), got));
  };
  if (t == OFTReal) {
    const double v = f.GetFieldAsDouble(i);
    if (!std::isfinite(v) || v != std::floor(v)) throw bad(f.GetFieldAsString(i));
    return static_cast<Fid>(v);
  }
  std::string s = f.GetFieldAsString(i);
  s.erase(std::remove_if(s.begin(), s.end(), [](unsigned char c) { return std::isspace(c); }),
          s.end());
  if (s.empty()) return std::nullopt;
  Fid v = 0;
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size()) throw bad(s);
  return v;
}

// "12,13, 14" (the devkit splits on commas after removing spaces); also accepts spaces alone.
std::vector<Fid> GpkgReader::fid_list(OGRFeature& f, int i, const char* layer,
                                      const char* name) const {
  std::vector<Fid> out;
  if (i < 0 || !f.IsFieldSetAndNotNull(i)) return out;
  const OGRFieldType t = f.GetFieldDefnRef(i)->GetType();
  if (t != OFTString) {
    if (auto v = fid_field(f, i, layer, name)) out.push_back(*v);
    return out;
  }
  const std::string s = f.GetFieldAsString(i);
  const auto parsed = parse_id_list(s);
  if (!parsed) {
    throw DataError(
        file_, std::string(layer) + "." + name,
        fmt::format("fid {}: expected a comma-separated list of ids, got '{}'", f.GetFID(), s));
  }
  out.insert(out.end(), parsed->begin(), parsed->end());
  return out;
}

std::optional<double> GpkgReader::real_field(OGRFeature& f, int i) const {
  if (i < 0 || !f.IsFieldSetAndNotNull(i)) return std::nullopt;
  const double v = f.GetFieldAsDouble(i);
  if (!std::isfinite(v)) return std::nullopt;  // the devkit reads NaN as "no value"
  return v;
}

std::vector<Vec2> GpkgReader::line(const OGRGeometry* g, const char* layer, GIntBig fid) const {
  const OGRwkbGeometryType t = wkbFlatten(g->getGeometryType());
  const OGRLineString* ls = nullptr;
  if (t == wkbLineString) {
    ls = g->toLineString();
  } else if (t == wkbMultiLineString) {
    // Several parts: the longest carries the path.
    double best = -1.0;
    for (const OGRLineString* part : *g->toMultiLineString()) {
      if (part->get_Length() > best) {
        best = part->get_Length();
        ls = part;
      }
    }
  }
  if (ls == nullptr) {
    throw DataError(
        file_, layer,
        fmt::format("fid {}: expected a LINESTRING, got {}", fid, g->getGeometryName()));
  }
  std::vector<Vec2> out;
  for (int i = 0; i < ls->getNumPoints(); ++i) {
    const Vec2 p{ls->getX(i), ls->getY(i)};
    if (!geometry::is_finite(p))
      throw DataError(file_, layer, fmt::format("fid {}: non-finite coordinate", fid));
    out.push_back(p);
  }
  return geometry::remove_duplicate_points(out);
}

std::vector<Polygon> GpkgReader::polygons(const OGRGeometry* g, const char* layer,
                                          GIntBig fid) const {
  auto ring = [&](const OGRLinearRing* r) {
    std::vector<Vec2> pts;
    for (int i = 0; i < r->getNumPoints(); ++i) {
      const Vec2 p{r->getX(i), r->getY(i)};
      if (!geometry::is_finite(p))
        throw DataError(file_, layer, fmt::format("fid {}: non-finite coordinate", fid));
      pts.push_back(p);
    }
    return pts;
  };
  auto convert = [&](const OGRPolygon* p) {
    Polygon out;
    if (p->getExteriorRing() != nullptr) out.outer = ring(p->getExteriorRing());
    for (int k = 0; k < p->getNumInteriorRings(); ++k)
      out.holes.push_back(ring(p->getInteriorRing(k)));
    return out.normalized();
  };
  std::vector<Polygon> out;
  const OGRwkbGeometryType t = wkbFlatten(g->getGeometryType());
  if (t == wkbPolygon) {
    out.push_back(convert(g->toPolygon()));
  } else if (t == wkbMultiPolygon) {
    for (const OGRPolygon* p : *g->toMultiPolygon()) out.push_back(convert(p));
  } else {
    throw DataError(file_, layer,
                    fmt::format("fid {}: expected a POLYGON, got {}", fid, g->getGeometryName()));
  }
  out.erase(std::remove_if(out.begin(), out.end(), [](const Polygon& p) { return p.empty(); }),
            out.end());
  return out;
}

Polygon GpkgReader::largest(const std::vector<Polygon>& parts) const {
  if (parts.empty()) return {};
  return *std::max_element(parts.begin(), parts.end(),
                           [](const Polygon& a, const Polygon& b) { return a.area() < b.area(); });
}

void GpkgReader::read_all_fids(const Layers& layers, RawMap& m) {
  QuietGdal quiet;
  for (std::size_t l = 0; l < kNumMapLayers; ++l) {
    OGRLayer* lyr = layers[l];
    if (lyr == nullptr) continue;
    CPLStringList ignored;
    ignored.AddString("OGR_GEOMETRY");
    ignored.AddString("OGR_STYLE");
    OGRFeatureDefn* defn = lyr->GetLayerDefn();
    for (int i = 0; i < defn->GetFieldCount(); ++i)
      ignored.AddString(defn->GetFieldDefn(i)->GetNameRef());
    lyr->SetIgnoredFields(const_cast<const char**>(ignored.List()));
    lyr->SetSpatialFilter(nullptr);
    lyr->ResetReading();
    for (OGRFeatureUniquePtr f(lyr->GetNextFeature()); f; f.reset(lyr->GetNextFeature())) {
      m.ids.fids[l].insert(f->GetFID());
    }
    lyr->SetIgnoredFields(nullptr);
  }
  m.ids.build();
}

void GpkgReader::read_lanes(OGRLayer* l, const geometry::Aabb& region, RawMap& m) {
  const char* n = kLayerNames[kLanes];
  const int group = field(l, "lane_group_fid", true);
  const int index = field(l, "lane_index", false);
  const int speed = field(l, "speed_limit_mps", false);
  const int left = field(l, "left_boundary_fid", false);
  const int right = field(l, "right_boundary_fid", false);
  for_each(l, region, [&](OGRFeature& f, const OGRGeometry& g) {
    GLane lane;
    lane.fid = f.GetFID();
    lane.group = fid_field(f, group, n, "lane_group_fid");
    lane.index = fid_field(f, index, n, "lane_index");
    lane.speed = real_field(f, speed);
    lane.left = fid_field(f, left, n, "left_boundary_fid");
    lane.right = fid_field(f, right, n, "right_boundary_fid");
    lane.polygon = largest(polygons(&g, n, lane.fid));
    m.lanes.push_back(std::move(lane));
  });
}

void GpkgReader::read_connectors(OGRLayer* l, const geometry::Aabb& region, RawMap& m) {
  const char* n = kLayerNames[kConnectors];
  const int exit = field(l, "exit_lane_fid", true);
  const int entry = field(l, "entry_lane_fid", true);
  const int group = field(l, "lane_group_connector_fid", true);
  const int inter = field(l, "intersection_fid", false);
  const int speed = field(l, "speed_limit_mps", false);
  const int stops = field(l, "traffic_light_stop_line_fids", false);
  for_each(l, region, [&](OGRFeature& f, const OGRGeometry& g) {
    GConnector c;
    c.fid = f.GetFID();
    c.exit_lane = fid_field(f, exit, n, "exit_lane_fid");
    c.entry_lane = fid_field(f, entry, n, "entry_lane_fid");
    c.group = fid_field(f, group, n, "lane_group_connector_fid");
    c.intersection = fid_field(f, inter, n, "intersection_fid");
    c.speed = real_field(f, speed);
    c.stop_lines = fid_list(f, stops, n, "traffic_light_stop_line_fids");
    c.line = line(&g, n, c.fid);
    m.connectors.push_back(std::move(c));
  });
}

void GpkgReader::read_baselines(OGRLayer* baselines, const geometry::Aabb& region, RawMap& m) {
  const char* n = "baseline_paths";
  const int lane = field(baselines, "lane_fid", true);
  const int conn = field(baselines, "lane_connector_fid", true);
  for_each(baselines, region, [&](OGRFeature& f, const OGRGeometry& g) {
    GBaseline b;
    b.lane = fid_field(f, lane, n, "lane_fid");
    b.connector = fid_field(f, conn, n, "lane_connector_fid");
    b.points = line(&g, n, f.GetFID());
    if (b.points.size() < 2) {
      notes_.push_back(
          fmt::format("map: baseline_paths fid {} has fewer than 2 points; skipped", f.GetFID()));
      return;
    }
    if (b.lane) m.lane_baselines.emplace(*b.lane, b);
    if (b.connector) m.connector_baselines.emplace(*b.connector, b);
  });
}

void GpkgReader::read_connector_polygons(OGRLayer* l, const geometry::Aabb& region, RawMap& m) {
  const char* n = "gen_lane_connectors_scaled_width_polygons";
  const int conn = field(l, "lane_connector_fid", true);
  const int left = field(l, "left_boundary_fid", false);
  const int right = field(l, "right_boundary_fid", false);
  for_each(l, region, [&](OGRFeature& f, const OGRGeometry& g) {
    const auto c = fid_field(f, conn, n, "lane_connector_fid");
    if (!c) return;
    GConnectorPolygon p;
    p.left = fid_field(f, left, n, "left_boundary_fid");
    p.right = fid_field(f, right, n, "right_boundary_fid");
    p.polygon = largest(polygons(&g, n, f.GetFID()));
    m.connector_polygons.emplace(*c, std::move(p));
  });
}

void GpkgReader::read_roadblocks(const Layers& layers, const geometry::Aabb& region, RawMap& m) {
  for_each(layers[kRoadblocks], region, [&](OGRFeature& f, const OGRGeometry& g) {
    GBlock b;
    b.fid = f.GetFID();
    b.polygon = largest(polygons(&g, kLayerNames[kRoadblocks], b.fid));
    m.roadblocks.push_back(std::move(b));
  });
  OGRLayer* l = layers[kRoadblockConnectors];
  const char* n = kLayerNames[kRoadblockConnectors];
  const int from = field(l, "from_lane_group_fid", true);
  const int to = field(l, "to_lane_group_fid", true);
  const int inter = field(l, "intersection_fid", false);
  for_each(l, region, [&](OGRFeature& f, const OGRGeometry& g) {
    GBlock b;
    b.fid = f.GetFID();
    b.from = fid_field(f, from, n, "from_lane_group_fid");
    b.to = fid_field(f, to, n, "to_lane_group_fid");
    b.intersection = fid_field(f, inter, n, "intersection_fid");
    b.polygon = largest(polygons(&g, n, b.fid));
    m.roadblock_connectors.push_back(std::move(b));
  });
}

void GpkgReader::read_stop_lines(OGRLayer* l, const geometry::Aabb& region, RawMap& m) {
  const char* n = kLayerNames[kStopLines];
  const int type = field(l, "stop_polygon_type_fid", false);
  const int lanes = field(l, "lane_fids", false);
  const int conns = field(l, "lane_connector_fids", false);
  for_each(l, region, [&](OGRFeature& f, const OGRGeometry& g) {
    GStop s;
    s.fid = f.GetFID();
    const auto t = fid_field(f, type, n, "stop_polygon_type_fid");
    s.type = t && *t >= 0 && *t <= 5 ? static_cast<scenario::StopLineType>(*t)
                                     : scenario::StopLineType::kUnknown;
    s.lanes = fid_list(f, lanes, n, "lane_fids");
    s.connectors = fid_list(f, conns, n, "lane_connector_fids");
    s.polygon = largest(polygons(&g, n, s.fid));
    m.stop_lines.push_back(std::move(s));
  });
}

void GpkgReader::read_areas(const Layers& layers, MapLayer which, const geometry::Aabb& region,
                            std::vector<GArea>& out, const char* type_field) {
  OGRLayer* l = layers[which];
  if (l == nullptr) return;
  const int type = type_field != nullptr ? field(l, type_field, false) : -1;
  for_each(l, region, [&](OGRFeature& f, const OGRGeometry& g) {
    GArea a;
    a.fid = f.GetFID();
    if (auto t = fid_field(f, type, kLayerNames[which], type_field != nullptr ? type_field : "")) {
      a.type = static_cast<int>(*t);
    }
    a.parts = polygons(&g, kLayerNames[which], a.fid);
    if (!a.parts.empty()) out.push_back(std::move(a));
  });
}

void GpkgReader::fail_wrong_map(OGRLayer* lanes, const geometry::Aabb& region) {
  OGREnvelope env;
  std::string where;
  QuietGdal quiet;
  if (lanes->GetExtent(&env, TRUE) == OGRERR_NONE) {
    double x = 0.5 * (env.MinX + env.MaxX);
    double y = 0.5 * (env.MinY + env.MaxY);
    if (transforms(lanes).forward->Transform(1, &x, &y)) {
      where = fmt::format(
          " (its lanes lie around x {:.0f}, y {:.0f}; the log's ego around x {:.0f}, y {:.0f})", x,
          y, 0.5 * (region.min.x + region.max.x), 0.5 * (region.min.y + region.max.y));
    }
  }
  throw DataError(file_, "meta.projectedCoordSystem",
                  "no lane of the map lies near the log's ego path in " + crs_ + where +
                      ": wrong map for this log, or a wrong projected coordinate system");
}

RawMap GpkgReader::read(const geometry::Aabb& region, ImportReport& report,
                        const std::string& log_file) {
  RawMap m;
  m.crs = crs_;
  Layers layers{};
  const std::array<bool, kNumMapLayers> required = {true,  true,  true,  true,  false, false,
                                                    false, false, false, false, false};
  for (std::size_t l = 0; l < kNumMapLayers; ++l) {
    layers[l] = layer(kLayerNames[l], required[l]);
    if (layers[l] == nullptr) notes_.push_back(std::string("map: no ") + kLayerNames[l] + " layer");
  }
  OGRLayer* baselines = layer("baseline_paths", true);
  OGRLayer* connector_polys = layer("gen_lane_connectors_scaled_width_polygons", false);
  if (connector_polys == nullptr) {
    notes_.emplace_back(
        "map: no gen_lane_connectors_scaled_width_polygons layer; connector polygons built "
        "from their boundaries");
  }
  // Every fid of the id-carrying layers (whole map), to keep the id mapping map-wide.
  read_all_fids(layers, m);

  read_lanes(layers[kLanes], region, m);
  read_connectors(layers[kConnectors], region, m);
  read_baselines(baselines, region, m);
  if (OGRLayer* l = layers[kBoundaries]) {
    for_each(l, region, [&](OGRFeature& f, const OGRGeometry& g) {
      m.boundaries.emplace(f.GetFID(), line(&g, kLayerNames[kBoundaries], f.GetFID()));
    });
  }
  if (connector_polys != nullptr) read_connector_polygons(connector_polys, region, m);
  read_roadblocks(layers, region, m);
  if (OGRLayer* l = layers[kStopLines]) read_stop_lines(l, region, m);
  read_areas(layers, kIntersections, region, m.intersections, "intersection_type_fid");
  read_areas(layers, kCrosswalks, region, m.crosswalks, nullptr);
  read_areas(layers, kRoadSegments, region, m.road_segments, nullptr);
  read_areas(layers, kGenericAreas, region, m.generic_areas, nullptr);
  read_areas(layers, kCarparks, region, m.carparks, nullptr);

  // A log whose ego never comes near a lane of the map was paired with the wrong map, or the map
  // names the wrong projected CRS.
  if (m.lanes.empty() && !m.ids.fids[kLanes].empty()) fail_wrong_map(layers[kLanes], region);
  for (const auto& n : m.ids.notes) m.notes.push_back(n);
  for (const auto& n : notes_) {
    m.notes.push_back(n);
    if (n.find("skipped") != std::string::npos) report.skip(log_file, "", n);
  }
  return m;
}

}  // namespace dplan::io::nuplan

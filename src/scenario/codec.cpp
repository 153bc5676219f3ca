#include "dplan/scenario/codec.hpp"

#include <openssl/evp.h>
#include <zlib.h>
#include <zstd.h>

#include <cmath>
#include <limits>

#include "dplan/core/error.hpp"
#include "dplan/scenario.pb.h"

namespace dplan::scenario {

namespace pb = dplan::store::v1;
using geometry::Polygon;
using geometry::Polyline;
using geometry::Vec2;

const char* to_string(Codec c) {
  switch (c) {
    case Codec::kProtobuf:
      return "protobuf";
    case Codec::kProtobufZlib:
      return "protobuf+zlib";
    case Codec::kProtobufZstd:
      return "protobuf+zstd";
  }
  return "?";
}

Codec parse_codec(const std::string& name, const std::string& origin) {
  if (name == "protobuf") return Codec::kProtobuf;
  if (name == "protobuf+zlib") return Codec::kProtobufZlib;
  if (name == "protobuf+zstd") return Codec::kProtobufZstd;
  throw DataError(origin, "codec", "unknown payload codec '" + name + "'");
}

namespace {

constexpr std::uint32_t kFormatVersion = 1;
// Decompressed payloads above this are refused (a corrupt length must not exhaust memory).
constexpr std::size_t kMaxPayloadBytes = std::size_t{2} << 30;
constexpr std::uint64_t kMaxDeflateRatio = 1032;  // zlib's documented worst case

// ---- encode -------------------------------------------------------------------------------

void put(pb::Polyline* out, const std::vector<Vec2>& pts) {
  out->mutable_x()->Reserve(static_cast<int>(pts.size()));
  out->mutable_y()->Reserve(static_cast<int>(pts.size()));
  for (const Vec2& v : pts) {
    out->add_x(v.x);
    out->add_y(v.y);
  }
}

void put(pb::Polygon* out, const Polygon& poly) {
  put(out->mutable_outer(), poly.outer);
  for (const auto& h : poly.holes) put(out->add_holes(), h);
}

void put(pb::Lane* out, const Lane& l) {
  out->set_id(l.id);
  out->set_source_id(l.source_id);
  out->set_is_connector(l.is_connector);
  out->set_type(static_cast<std::uint32_t>(l.type));
  put(out->mutable_centerline(), l.centerline.points());
  put(out->mutable_left_boundary(), l.left_boundary.points());
  put(out->mutable_right_boundary(), l.right_boundary.points());
  const auto rebuilt =
      geometry::polygon_from_boundaries(l.left_boundary.points(), l.right_boundary.points());
  if (!l.polygon.empty() && l.polygon.holes.empty() && rebuilt.outer == l.polygon.outer) {
    out->set_polygon_from_boundaries(true);
  } else {
    put(out->mutable_polygon(), l.polygon);
  }
  out->set_width_m(l.width_m);
  out->set_has_speed_limit(l.speed_limit_mps.has_value());
  out->set_speed_limit_mps(l.speed_limit_mps.value_or(0.0));
  out->set_roadblock_id(l.roadblock_id);
  for (auto id : l.incoming) out->add_incoming(id);
  for (auto id : l.outgoing) out->add_outgoing(id);
  out->set_left_neighbor(l.left_neighbor);
  out->set_right_neighbor(l.right_neighbor);
  out->set_traffic_light_link(l.traffic_light_link);
  for (auto id : l.stop_line_ids) out->add_stop_line_ids(id);
}

void put(pb::Roadblock* out, const Roadblock& b) {
  out->set_id(b.id);
  out->set_source_id(b.source_id);
  out->set_is_connector(b.is_connector);
  for (auto id : b.lane_ids) out->add_lane_ids(id);
  for (auto id : b.incoming) out->add_incoming(id);
  for (auto id : b.outgoing) out->add_outgoing(id);
  put(out->mutable_polygon(), b.polygon);
  out->set_intersection_id(b.intersection_id);
}

void put(pb::Map* out, const MapData& m) {
  out->set_name(m.name);
  for (const auto& l : m.lanes) put(out->add_lanes(), l);
  for (const auto& l : m.lane_connectors) put(out->add_lane_connectors(), l);
  for (const auto& b : m.roadblocks) put(out->add_roadblocks(), b);
  for (const auto& b : m.roadblock_connectors) put(out->add_roadblock_connectors(), b);
  for (const auto& s : m.stop_lines) {
    auto* o = out->add_stop_lines();
    o->set_id(s.id);
    o->set_source_id(s.source_id);
    o->set_type(static_cast<std::uint32_t>(s.type));
    put(o->mutable_polygon(), s.polygon);
    for (auto id : s.lane_ids) o->add_lane_ids(id);
  }
  for (const auto& c : m.crosswalks) {
    auto* o = out->add_crosswalks();
    o->set_id(c.id);
    o->set_source_id(c.source_id);
    put(o->mutable_polygon(), c.polygon);
  }
  for (const auto& i : m.intersections) {
    auto* o = out->add_intersections();
    o->set_id(i.id);
    o->set_source_id(i.source_id);
    o->set_type(static_cast<std::uint32_t>(i.type));
    put(o->mutable_polygon(), i.polygon);
  }
  for (const auto& r : m.road_lines) {
    auto* o = out->add_road_lines();
    o->set_id(r.id);
    o->set_source_id(r.source_id);
    o->set_type(static_cast<std::uint32_t>(r.type));
    put(o->mutable_line(), r.line.points());
  }
  for (const auto& a : m.drivable_areas) {
    auto* o = out->add_drivable_areas();
    o->set_id(a.id);
    o->set_source_id(a.source_id);
    o->set_kind(a.kind);
    put(o->mutable_polygon(), a.polygon);
  }
}

void put(pb::Track* out, const Track& t) {
  out->set_id(t.id);
  out->set_source_id(t.source_id);
  out->set_category(static_cast<std::uint32_t>(t.category));
  const int n = static_cast<int>(t.states.size());
  for (auto* f :
       {out->mutable_x(), out->mutable_y(), out->mutable_heading(), out->mutable_vx(),
        out->mutable_vy(), out->mutable_length(), out->mutable_width(), out->mutable_height()}) {
    f->Reserve(n);
  }
  out->mutable_valid()->Reserve(n);
  for (const AgentState& s : t.states) {
    out->add_x(s.x);
    out->add_y(s.y);
    out->add_heading(s.heading);
    out->add_vx(s.vx);
    out->add_vy(s.vy);
    out->add_length(s.length);
    out->add_width(s.width);
    out->add_height(s.height);
    out->add_valid(s.valid);
  }
}

void put(pb::Ego* out, const EgoTrack& e) {
  auto* v = out->mutable_vehicle();
  v->set_name(e.vehicle.name);
  v->set_width_m(e.vehicle.width_m);
  v->set_length_m(e.vehicle.length_m);
  v->set_height_m(e.vehicle.height_m);
  v->set_wheelbase_m(e.vehicle.wheelbase_m);
  v->set_rear_axle_to_front_m(e.vehicle.rear_axle_to_front_m);
  v->set_rear_axle_to_rear_m(e.vehicle.rear_axle_to_rear_m);
  v->set_cog_from_rear_axle_m(e.vehicle.cog_from_rear_axle_m);
  out->set_source_id(e.source_id);
  out->set_inferred(e.inferred);
  for (const EgoState& s : e.states) {
    out->add_x(s.x);
    out->add_y(s.y);
    out->add_heading(s.heading);
    out->add_v_lon(s.v_lon);
    out->add_v_lat(s.v_lat);
    out->add_a_lon(s.a_lon);
    out->add_a_lat(s.a_lat);
    out->add_steering_angle(s.steering_angle);
    out->add_yaw_rate(s.yaw_rate);
    out->add_valid(s.valid);
  }
}

// ---- decode -------------------------------------------------------------------------------

class Reader {
 public:
  explicit Reader(const std::string& origin) : origin_(origin) {}

  [[noreturn]] void fail(const std::string& field, const std::string& msg) const {
    throw DataError(origin_, field, msg);
  }

  std::vector<Vec2> points(const pb::Polyline& in, const std::string& field) const {
    if (in.x_size() != in.y_size()) fail(field, "x and y have different lengths");
    std::vector<Vec2> out(static_cast<std::size_t>(in.x_size()));
    for (int i = 0; i < in.x_size(); ++i) {
      out[static_cast<std::size_t>(i)] = {in.x(i), in.y(i)};
      if (!std::isfinite(in.x(i)) || !std::isfinite(in.y(i))) fail(field, "non-finite coordinate");
    }
    return out;
  }

  Polygon polygon(const pb::Polygon& in, const std::string& field) const {
    Polygon out;
    out.outer = points(in.outer(), field + ".outer");
    for (int i = 0; i < in.holes_size(); ++i) {
      out.holes.push_back(points(in.holes(i), field + ".holes[" + std::to_string(i) + "]"));
    }
    return out;
  }

  template <typename E>
  E enum_value(std::uint32_t v, std::uint32_t max, const std::string& field) const {
    if (v > max) fail(field, "enum value " + std::to_string(v) + " out of range");
    return static_cast<E>(v);
  }

  Lane lane(const pb::Lane& in, const std::string& field) const {
    Lane l;
    l.id = in.id();
    l.source_id = in.source_id();
    l.is_connector = in.is_connector();
    l.type = enum_value<LaneType>(in.type(), 3, field + ".type");
    l.centerline = Polyline(points(in.centerline(), field + ".centerline"));
    l.left_boundary = Polyline(points(in.left_boundary(), field + ".left_boundary"));
    l.right_boundary = Polyline(points(in.right_boundary(), field + ".right_boundary"));
    l.polygon =
        in.polygon_from_boundaries()
            ? geometry::polygon_from_boundaries(l.left_boundary.points(), l.right_boundary.points())
            : polygon(in.polygon(), field + ".polygon");
    l.width_m = in.width_m();
    if (in.has_speed_limit()) l.speed_limit_mps = in.speed_limit_mps();
    l.roadblock_id = in.roadblock_id();
    l.incoming.assign(in.incoming().begin(), in.incoming().end());
    l.outgoing.assign(in.outgoing().begin(), in.outgoing().end());
    l.left_neighbor = in.left_neighbor();
    l.right_neighbor = in.right_neighbor();
    l.traffic_light_link = in.traffic_light_link();
    l.stop_line_ids.assign(in.stop_line_ids().begin(), in.stop_line_ids().end());
    return l;
  }

  Roadblock roadblock(const pb::Roadblock& in, const std::string& field) const {
    Roadblock b;
    b.id = in.id();
    b.source_id = in.source_id();
    b.is_connector = in.is_connector();
    b.lane_ids.assign(in.lane_ids().begin(), in.lane_ids().end());
    b.incoming.assign(in.incoming().begin(), in.incoming().end());
    b.outgoing.assign(in.outgoing().begin(), in.outgoing().end());
    b.polygon = polygon(in.polygon(), field + ".polygon");
    b.intersection_id = in.intersection_id();
    return b;
  }

  MapData map(const pb::Map& in) const {
    MapData m;
    m.name = in.name();
    for (int i = 0; i < in.lanes_size(); ++i) {
      m.lanes.push_back(lane(in.lanes(i), "map.lanes[" + std::to_string(i) + "]"));
    }
    for (int i = 0; i < in.lane_connectors_size(); ++i) {
      m.lane_connectors.push_back(
          lane(in.lane_connectors(i), "map.lane_connectors[" + std::to_string(i) + "]"));
    }
    for (int i = 0; i < in.roadblocks_size(); ++i) {
      m.roadblocks.push_back(
          roadblock(in.roadblocks(i), "map.roadblocks[" + std::to_string(i) + "]"));
    }
    for (int i = 0; i < in.roadblock_connectors_size(); ++i) {
      m.roadblock_connectors.push_back(roadblock(
          in.roadblock_connectors(i), "map.roadblock_connectors[" + std::to_string(i) + "]"));
    }
    for (int i = 0; i < in.stop_lines_size(); ++i) {
      const auto& s = in.stop_lines(i);
      const std::string f = "map.stop_lines[" + std::to_string(i) + "]";
      StopLine o;
      o.id = s.id();
      o.source_id = s.source_id();
      o.type = enum_value<StopLineType>(s.type(), 5, f + ".type");
      o.polygon = polygon(s.polygon(), f + ".polygon");
      o.lane_ids.assign(s.lane_ids().begin(), s.lane_ids().end());
      m.stop_lines.push_back(std::move(o));
    }
    for (int i = 0; i < in.crosswalks_size(); ++i) {
      const auto& c = in.crosswalks(i);
      m.crosswalks.push_back({c.id(), c.source_id(),
                              polygon(c.polygon(), "map.crosswalks[" + std::to_string(i) + "]")});
    }
    for (int i = 0; i < in.intersections_size(); ++i) {
      const auto& s = in.intersections(i);
      const std::string f = "map.intersections[" + std::to_string(i) + "]";
      m.intersections.push_back({s.id(), s.source_id(),
                                 enum_value<IntersectionType>(s.type(), 5, f + ".type"),
                                 polygon(s.polygon(), f + ".polygon")});
    }
    for (int i = 0; i < in.road_lines_size(); ++i) {
      const auto& r = in.road_lines(i);
      const std::string f = "map.road_lines[" + std::to_string(i) + "]";
      m.road_lines.push_back({r.id(), r.source_id(),
                              enum_value<RoadLineType>(r.type(), 7, f + ".type"),
                              Polyline(points(r.line(), f + ".line"))});
    }
    for (int i = 0; i < in.drivable_areas_size(); ++i) {
      const auto& a = in.drivable_areas(i);
      m.drivable_areas.push_back(
          {a.id(), a.source_id(), a.kind(),
           polygon(a.polygon(), "map.drivable_areas[" + std::to_string(i) + "]")});
    }
    return m;
  }

  template <typename Field>
  void check_len(const Field& f, std::size_t n, const std::string& field) const {
    if (static_cast<std::size_t>(f.size()) != n) {
      fail(field,
           "has " + std::to_string(f.size()) + " values for " + std::to_string(n) + " steps");
    }
  }

  Track track(const pb::Track& in, std::size_t n, const std::string& field) const {
    Track t;
    t.id = in.id();
    t.source_id = in.source_id();
    t.category = enum_value<AgentCategory>(in.category(), 6, field + ".category");
    check_len(in.x(), n, field + ".x");
    check_len(in.y(), n, field + ".y");
    check_len(in.heading(), n, field + ".heading");
    check_len(in.vx(), n, field + ".vx");
    check_len(in.vy(), n, field + ".vy");
    check_len(in.length(), n, field + ".length");
    check_len(in.width(), n, field + ".width");
    check_len(in.height(), n, field + ".height");
    check_len(in.valid(), n, field + ".valid");
    t.states.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      const int k = static_cast<int>(i);
      t.states[i] = {in.x(k),      in.y(k),     in.heading(k), in.vx(k),   in.vy(k),
                     in.length(k), in.width(k), in.height(k),  in.valid(k)};
    }
    return t;
  }

  EgoTrack ego(const pb::Ego& in, std::size_t n) const {
    EgoTrack e;
    const auto& v = in.vehicle();
    e.vehicle.name = v.name();
    e.vehicle.width_m = v.width_m();
    e.vehicle.length_m = v.length_m();
    e.vehicle.height_m = v.height_m();
    e.vehicle.wheelbase_m = v.wheelbase_m();
    e.vehicle.rear_axle_to_front_m = v.rear_axle_to_front_m();
    e.vehicle.rear_axle_to_rear_m = v.rear_axle_to_rear_m();
    e.vehicle.cog_from_rear_axle_m = v.cog_from_rear_axle_m();
    try {
      e.vehicle.validate();
    } catch (const Error& err) {
      fail("ego.vehicle", err.what());
    }
    e.source_id = in.source_id();
    e.inferred = in.inferred();
    check_len(in.x(), n, "ego.x");
    check_len(in.y(), n, "ego.y");
    check_len(in.heading(), n, "ego.heading");
    check_len(in.v_lon(), n, "ego.v_lon");
    check_len(in.v_lat(), n, "ego.v_lat");
    check_len(in.a_lon(), n, "ego.a_lon");
    check_len(in.a_lat(), n, "ego.a_lat");
    check_len(in.steering_angle(), n, "ego.steering_angle");
    check_len(in.yaw_rate(), n, "ego.yaw_rate");
    check_len(in.valid(), n, "ego.valid");
    e.states.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      const int k = static_cast<int>(i);
      e.states[i] = {in.x(k),     in.y(k),     in.heading(k),        in.v_lon(k),    in.v_lat(k),
                     in.a_lon(k), in.a_lat(k), in.steering_angle(k), in.yaw_rate(k), in.valid(k)};
    }
    return e;
  }

 private:
  const std::string& origin_;
};

std::string zlib_compress(const std::string& in) {
  uLongf bound = compressBound(static_cast<uLong>(in.size()));
  std::string out(8 + bound, '\0');
  // 8-byte little-endian uncompressed size header.
  const std::uint64_t n = in.size();
  for (int i = 0; i < 8; ++i)
    out[static_cast<std::size_t>(i)] = static_cast<char>((n >> (8 * i)) & 0xff);
  const int rc =
      compress2(reinterpret_cast<Bytef*>(out.data() + 8), &bound,
                reinterpret_cast<const Bytef*>(in.data()), static_cast<uLong>(in.size()), 1);
  if (rc != Z_OK) throw Error("zlib compress2 failed with code " + std::to_string(rc));
  out.resize(8 + bound);
  return out;
}

std::string zlib_decompress(std::string_view in, const std::string& origin) {
  if (in.size() < 8) throw DataError(origin, "payload", "truncated compressed payload");
  std::uint64_t n = 0;
  for (int i = 0; i < 8; ++i)
    n |= static_cast<std::uint64_t>(static_cast<unsigned char>(in[static_cast<std::size_t>(i)]))
         << (8 * i);
  // The header is checked before the buffer is allocated: deflate expands at most 1032:1, so a
  // few corrupt bytes must not claim (and zero-fill) gigabytes.
  if (n > kMaxPayloadBytes || n > kMaxDeflateRatio * (in.size() - 8) + 64)
    throw DataError(origin, "payload", "implausible uncompressed size");
  std::string out(n, '\0');
  auto out_len = static_cast<uLongf>(n);
  const int rc =
      uncompress(reinterpret_cast<Bytef*>(out.data()), &out_len,
                 reinterpret_cast<const Bytef*>(in.data() + 8), static_cast<uLong>(in.size() - 8));
  if (rc != Z_OK || out_len != n) {
    throw DataError(origin, "payload",
                    "corrupt compressed payload (zlib code " + std::to_string(rc) + ")");
  }
  return out;
}

std::string zstd_compress(const std::string& in) {
  std::string out(ZSTD_compressBound(in.size()), '\0');
  const std::size_t n = ZSTD_compress(out.data(), out.size(), in.data(), in.size(), 1);
  if (ZSTD_isError(n) != 0)
    throw Error(std::string("zstd compression failed: ") + ZSTD_getErrorName(n));
  out.resize(n);
  return out;
}

std::string zstd_decompress(std::string_view in, const std::string& origin) {
  const unsigned long long size = ZSTD_getFrameContentSize(in.data(), in.size());
  if (size == ZSTD_CONTENTSIZE_ERROR || size == ZSTD_CONTENTSIZE_UNKNOWN) {
    throw DataError(origin, "payload", "not a zstd frame with a known size");
  }
  // A zstd block holds at most 128 KiB and takes at least 3 bytes (its header): a larger claim
  // is corrupt, refused before the buffer is allocated.
  const unsigned long long max_blocks = in.size() / 3 + 1;
  if (size > kMaxPayloadBytes || size > max_blocks * ZSTD_BLOCKSIZE_MAX)
    throw DataError(origin, "payload", "implausible uncompressed size");
  std::string out(static_cast<std::size_t>(size), '\0');
  const std::size_t n = ZSTD_decompress(out.data(), out.size(), in.data(), in.size());
  if (ZSTD_isError(n) != 0 || n != size) {
    throw DataError(origin, "payload",
                    std::string("corrupt zstd payload: ") +
                        (ZSTD_isError(n) != 0 ? ZSTD_getErrorName(n) : "size mismatch"));
  }
  return out;
}

}  // namespace

std::string compress_payload(std::string protobuf_bytes, Codec codec) {
  switch (codec) {
    case Codec::kProtobufZlib:
      return zlib_compress(protobuf_bytes);
    case Codec::kProtobufZstd:
      return zstd_compress(protobuf_bytes);
    case Codec::kProtobuf:
      break;
  }
  return protobuf_bytes;
}

std::string encode_scenario(const Scenario& sc, Codec codec) {
  pb::Scenario msg;
  msg.set_format_version(kFormatVersion);
  msg.set_id(sc.id);
  msg.set_source(sc.source);
  msg.set_dataset(sc.dataset);
  msg.set_split(sc.split);
  msg.set_city(sc.city);
  for (const auto& t : sc.tags) msg.add_tags(t);
  msg.set_crs(sc.frame.crs);
  msg.set_origin_x(sc.frame.origin_x);
  msg.set_origin_y(sc.frame.origin_y);
  msg.set_dt_s(sc.dt_s);
  for (auto t : sc.timestamps_us) msg.add_timestamps_us(t);
  msg.set_current_step(sc.current_step);
  put(msg.mutable_map(), sc.map.data());
  put(msg.mutable_ego(), sc.ego);
  for (const auto& t : sc.tracks) put(msg.add_tracks(), t);
  for (auto id : sc.route.roadblock_ids) msg.add_route_roadblock_ids(id);
  for (auto id : sc.route.lane_ids) msg.add_route_lane_ids(id);
  if (sc.mission_goal) {
    msg.mutable_mission_goal()->set_x(sc.mission_goal->x);
    msg.mutable_mission_goal()->set_y(sc.mission_goal->y);
    msg.mutable_mission_goal()->set_heading(sc.mission_goal->heading);
  }
  for (const auto& tl : sc.traffic_lights) {
    auto* o = msg.add_traffic_lights();
    o->set_lane_connector_id(tl.lane_connector_id);
    std::string states(tl.states.size(), '\0');
    for (std::size_t i = 0; i < tl.states.size(); ++i) states[i] = static_cast<char>(tl.states[i]);
    o->set_states(std::move(states));
  }
  for (const auto& n : sc.notes) msg.add_notes(n);
  msg.set_end_step(sc.end_step + 1);
  std::string bytes;
  if (!msg.SerializeToString(&bytes))
    throw Error("scenario '" + sc.id + "': protobuf serialization failed");
  return compress_payload(std::move(bytes), codec);
}

Scenario decode_scenario(std::string_view bytes, Codec codec, const std::string& origin) {
  std::string inflated;
  if (codec == Codec::kProtobufZlib) {
    inflated = zlib_decompress(bytes, origin);
    bytes = inflated;
  } else if (codec == Codec::kProtobufZstd) {
    inflated = zstd_decompress(bytes, origin);
    bytes = inflated;
  }
  pb::Scenario msg;
  if (bytes.size() > static_cast<std::size_t>(std::numeric_limits<int>::max()) ||
      !msg.ParseFromArray(bytes.data(), static_cast<int>(bytes.size()))) {
    throw DataError(origin, "payload", "not a valid dplan.store.v1.Scenario message");
  }
  if (msg.format_version() != kFormatVersion) {
    throw DataError(origin, "format_version",
                    "unsupported scenario format version " + std::to_string(msg.format_version()) +
                        " (this dplan reads version " + std::to_string(kFormatVersion) + ")");
  }
  Reader r(origin);
  Scenario sc;
  sc.id = msg.id();
  sc.source = msg.source();
  sc.dataset = msg.dataset();
  sc.split = msg.split();
  sc.city = msg.city();
  sc.tags.assign(msg.tags().begin(), msg.tags().end());
  sc.frame = {msg.crs(), msg.origin_x(), msg.origin_y()};
  sc.dt_s = msg.dt_s();
  sc.timestamps_us.assign(msg.timestamps_us().begin(), msg.timestamps_us().end());
  sc.current_step = msg.current_step();
  const std::size_t n = sc.timestamps_us.size();
  try {
    sc.map = Map(r.map(msg.map()));
  } catch (const DataError&) {
    throw;
  } catch (const Error& e) {
    throw DataError(origin, "map", e.what());
  }
  sc.ego = r.ego(msg.ego(), n);
  sc.tracks.reserve(static_cast<std::size_t>(msg.tracks_size()));
  for (int i = 0; i < msg.tracks_size(); ++i) {
    sc.tracks.push_back(r.track(msg.tracks(i), n, "tracks[" + std::to_string(i) + "]"));
  }
  sc.route.roadblock_ids.assign(msg.route_roadblock_ids().begin(), msg.route_roadblock_ids().end());
  sc.route.lane_ids.assign(msg.route_lane_ids().begin(), msg.route_lane_ids().end());
  if (msg.has_mission_goal()) {
    sc.mission_goal = geometry::Pose2{msg.mission_goal().x(), msg.mission_goal().y(),
                                      msg.mission_goal().heading()};
  }
  for (int i = 0; i < msg.traffic_lights_size(); ++i) {
    const auto& tl = msg.traffic_lights(i);
    TrafficLightTimeline out;
    out.lane_connector_id = tl.lane_connector_id();
    out.states.reserve(tl.states().size());
    for (char c : tl.states()) {
      out.states.push_back(r.enum_value<TrafficLightState>(
          static_cast<unsigned char>(c), 3, "traffic_lights[" + std::to_string(i) + "]"));
    }
    sc.traffic_lights.push_back(std::move(out));
  }
  sc.notes.assign(msg.notes().begin(), msg.notes().end());
  sc.end_step =
      static_cast<int>(std::max<std::int64_t>(-2, static_cast<std::int64_t>(msg.end_step()) - 1));
  try {
    sc.validate();
  } catch (const DataError& e) {
    throw DataError(origin, e.field(), e.message());
  }
  return sc;
}

std::string sha256_hex(std::string_view bytes) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  if (EVP_Digest(bytes.data(), bytes.size(), digest, &len, EVP_sha256(), nullptr) != 1) {
    throw Error("SHA-256 failed");
  }
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  out.reserve(2 * static_cast<std::size_t>(len));
  for (unsigned int i = 0; i < len; ++i) {
    out.push_back(kHex[digest[i] >> 4]);
    out.push_back(kHex[digest[i] & 0xf]);
  }
  return out;
}

}  // namespace dplan::scenario

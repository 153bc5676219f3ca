#include "dplan/features/feature_sample.hpp"

#include <fmt/format.h>

#include <cmath>
#include <limits>

#include "dplan/core/error.hpp"

namespace dplan::features {

namespace {

using io::NpyArray;
using io::NpyDtype;
using io::NpzArchive;

using Shape = std::vector<std::int64_t>;

std::int64_t i64(std::size_t v) { return static_cast<std::int64_t>(v); }

NpyArray bool_array(Shape shape, const std::vector<std::uint8_t>& v) {
  NpyArray a;
  a.dtype = NpyDtype::kBool;
  a.shape = std::move(shape);
  a.data.resize(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) a.data[i] = v[i] != 0 ? 1 : 0;
  return a;
}

std::string shape_text(const Shape& s) {
  std::string out = "[";
  for (std::size_t i = 0; i < s.size(); ++i) out += (i ? ", " : "") + std::to_string(s[i]);
  return out + "]";
}

// Reads keys of an archive, checking shapes; every error names the origin and the key.
class Reader {
 public:
  Reader(const NpzArchive& a, const std::string& origin) : a_(a), origin_(origin) {}

  const NpyArray* find(const std::string& key) const {
    const auto it = a_.find(key);
    return it == a_.end() ? nullptr : &it->second;
  }
  const NpyArray& get(const std::string& key) const {
    const NpyArray* a = find(key);
    if (a == nullptr) throw DataError(origin_, key, "missing");
    return *a;
  }
  /// Checks the rank and the dimensions given (-1: any) and returns the shape.
  Shape shape(const std::string& key, const Shape& expect) const {
    const NpyArray& a = get(key);
    bool ok = a.shape.size() == expect.size();
    for (std::size_t i = 0; ok && i < expect.size(); ++i) {
      ok = expect[i] < 0 || a.shape[i] == expect[i];
    }
    if (!ok) {
      std::string want = "[";
      for (std::size_t i = 0; i < expect.size(); ++i) {
        want += (i ? ", " : "") + (expect[i] < 0 ? std::string("*") : std::to_string(expect[i]));
      }
      throw DataError(origin_, key, "shape " + shape_text(a.shape) + ", expected " + want + "]");
    }
    return a.shape;
  }
  std::vector<float> floats(const std::string& key) const {
    try {
      return get(key).to_float32();
    } catch (const DataError&) {
      throw;
    } catch (const Error& e) {
      throw DataError(origin_, key, e.what());
    }
  }
  std::vector<std::uint8_t> mask(const std::string& key) const {
    try {
      const std::vector<std::int64_t> v = get(key).to_int64();
      std::vector<std::uint8_t> out(v.size());
      for (std::size_t i = 0; i < v.size(); ++i) out[i] = v[i] != 0 ? 1 : 0;
      return out;
    } catch (const DataError&) {
      throw;
    } catch (const Error& e) {
      throw DataError(origin_, key, e.what());
    }
  }
  std::vector<std::int64_t> ids(const std::string& key, std::size_t n) const {
    const NpyArray* a = find(key);
    // n copies of -1 (braces would make the two-element list {n, -1}).
    if (a == nullptr)
      return std::vector<std::int64_t>(n, -1);  // NOLINT(modernize-return-braced-init-list)
    shape(key, {i64(n)});
    try {
      return a->to_int64();
    } catch (const Error& e) {
      throw DataError(origin_, key, e.what());
    }
  }
  std::string text(const std::string& key) const {
    const NpyArray* a = find(key);
    if (a == nullptr) return {};
    try {
      return a->as_string();
    } catch (const Error& e) {
      throw DataError(origin_, key, e.what());
    }
  }
  const std::string& origin() const { return origin_; }

 private:
  const NpzArchive& a_;
  const std::string& origin_;
};

std::size_t dim(const Shape& s, std::size_t i) { return static_cast<std::size_t>(s[i]); }

}  // namespace

FeatureSample FeatureSample::zeros(const FeatureDims& d, bool with_future) {
  FeatureSample s;
  s.dims = d;
  s.ego_current_state.assign(kEgoStateDim, 0.0f);
  s.neighbor_agents_past.assign(d.agent_num * d.time_len * kAgentDim, 0.0f);
  s.static_objects.assign(d.static_num * kStaticDim, 0.0f);
  s.lanes.assign(d.lane_num * d.lane_len * kLaneDim, 0.0f);
  s.lanes_speed_limit.assign(d.lane_num, 0.0f);
  s.lanes_has_speed_limit.assign(d.lane_num, 0);
  s.route_lanes.assign(d.route_num * d.lane_len * kLaneDim, 0.0f);
  s.route_lanes_speed_limit.assign(d.route_num, 0.0f);
  s.route_lanes_has_speed_limit.assign(d.route_num, 0);
  if (with_future) {
    s.ego_agent_future.assign(d.future_len * kFutureDim, 0.0f);
    s.neighbor_agents_future.assign(d.agent_num * d.future_len * kFutureDim, 0.0f);
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  s.ego_pose = {nan, nan, nan};
  s.neighbor_ids.assign(d.agent_num, -1);
  s.lane_ids.assign(d.lane_num, -1);
  s.route_lane_ids.assign(d.route_num, -1);
  return s;
}

NpzArchive to_npz(const FeatureSample& s) {
  const FeatureDims& d = s.dims;
  const auto A = i64(d.agent_num), T = i64(d.time_len), S = i64(d.static_num), L = i64(d.lane_num),
             P = i64(d.lane_len), R = i64(d.route_num), F = i64(d.future_len);
  NpzArchive a;
  a.emplace("map_name", NpyArray::from_string(s.map_name));
  a.emplace("token", NpyArray::from_string(s.token));
  a.emplace("ego_current_state", NpyArray::from_float32({i64(kEgoStateDim)}, s.ego_current_state));
  a.emplace("neighbor_agents_past",
            NpyArray::from_float32({A, T, i64(kAgentDim)}, s.neighbor_agents_past));
  a.emplace("static_objects", NpyArray::from_float32({S, i64(kStaticDim)}, s.static_objects));
  a.emplace("lanes", NpyArray::from_float32({L, P, i64(kLaneDim)}, s.lanes));
  a.emplace("lanes_speed_limit", NpyArray::from_float32({L, 1}, s.lanes_speed_limit));
  a.emplace("lanes_has_speed_limit", bool_array({L, 1}, s.lanes_has_speed_limit));
  a.emplace("route_lanes", NpyArray::from_float32({R, P, i64(kLaneDim)}, s.route_lanes));
  a.emplace("route_lanes_speed_limit", NpyArray::from_float32({R, 1}, s.route_lanes_speed_limit));
  a.emplace("route_lanes_has_speed_limit", bool_array({R, 1}, s.route_lanes_has_speed_limit));
  if (s.has_future()) {
    a.emplace("ego_agent_future", NpyArray::from_float32({F, i64(kFutureDim)}, s.ego_agent_future));
    a.emplace("neighbor_agents_future",
              NpyArray::from_float32({A, F, i64(kFutureDim)}, s.neighbor_agents_future));
  }
  a.emplace("dplan_ego_pose",
            NpyArray::from_float64({3}, {s.ego_pose.x, s.ego_pose.y, s.ego_pose.heading}));
  a.emplace("dplan_neighbor_ids", NpyArray::from_int64({A}, s.neighbor_ids));
  a.emplace("dplan_lane_ids", NpyArray::from_int64({L}, s.lane_ids));
  a.emplace("dplan_route_lane_ids", NpyArray::from_int64({R}, s.route_lane_ids));
  return a;
}

FeatureSample from_npz(const NpzArchive& archive, const std::string& origin) {
  const Reader r(archive, origin);
  r.shape("ego_current_state", {i64(kEgoStateDim)});
  const Shape past = r.shape("neighbor_agents_past", {-1, -1, i64(kAgentDim)});
  const Shape stat = r.shape("static_objects", {-1, i64(kStaticDim)});
  const Shape lanes = r.shape("lanes", {-1, -1, i64(kLaneDim)});
  r.shape("lanes_speed_limit", {lanes[0], 1});
  r.shape("lanes_has_speed_limit", {lanes[0], 1});
  const Shape route = r.shape("route_lanes", {-1, lanes[1], i64(kLaneDim)});
  r.shape("route_lanes_speed_limit", {route[0], 1});
  r.shape("route_lanes_has_speed_limit", {route[0], 1});
  const bool has_ego_future = r.find("ego_agent_future") != nullptr;
  const bool has_nb_future = r.find("neighbor_agents_future") != nullptr;
  if (has_ego_future != has_nb_future) {
    throw DataError(origin, has_ego_future ? "neighbor_agents_future" : "ego_agent_future",
                    "missing (the futures come in pairs)");
  }
  FeatureDims d;
  d.agent_num = dim(past, 0);
  d.time_len = dim(past, 1);
  d.static_num = dim(stat, 0);
  d.lane_num = dim(lanes, 0);
  d.lane_len = dim(lanes, 1);
  d.route_num = dim(route, 0);
  d.future_len = 0;
  if (has_ego_future) {
    const Shape ef = r.shape("ego_agent_future", {-1, i64(kFutureDim)});
    r.shape("neighbor_agents_future", {-1, ef[0], i64(kFutureDim)});
    d.future_len = dim(ef, 0);
  }
  FeatureSample s;
  s.dims = d;
  s.ego_current_state = r.floats("ego_current_state");
  s.neighbor_agents_past = r.floats("neighbor_agents_past");
  s.static_objects = r.floats("static_objects");
  s.lanes = r.floats("lanes");
  s.lanes_speed_limit = r.floats("lanes_speed_limit");
  s.lanes_has_speed_limit = r.mask("lanes_has_speed_limit");
  s.route_lanes = r.floats("route_lanes");
  s.route_lanes_speed_limit = r.floats("route_lanes_speed_limit");
  s.route_lanes_has_speed_limit = r.mask("route_lanes_has_speed_limit");
  if (has_ego_future) {
    s.ego_agent_future = r.floats("ego_agent_future");
    // The official dataset crops this to the predicted neighbours; keep what the file holds.
    const Shape nf = r.get("neighbor_agents_future").shape;
    s.neighbor_agents_future = r.floats("neighbor_agents_future");
    if (dim(nf, 0) != d.agent_num) {
      // Pad or crop to agent_num rows so that the sample stays rectangular.
      s.neighbor_agents_future.resize(d.agent_num * d.future_len * kFutureDim, 0.0f);
    }
  }
  s.map_name = r.text("map_name");
  s.token = r.text("token");
  const double nan = std::numeric_limits<double>::quiet_NaN();
  s.ego_pose = {nan, nan, nan};
  if (const NpyArray* p = r.find("dplan_ego_pose")) {
    r.shape("dplan_ego_pose", {3});
    try {
      const std::vector<double> v = p->to_float64();
      s.ego_pose = {v[0], v[1], v[2]};
    } catch (const Error& e) {
      throw DataError(origin, "dplan_ego_pose", e.what());
    }
  }
  s.neighbor_ids = r.ids("dplan_neighbor_ids", d.agent_num);
  s.lane_ids = r.ids("dplan_lane_ids", d.lane_num);
  s.route_lane_ids = r.ids("dplan_route_lane_ids", d.route_num);
  return s;
}

}  // namespace dplan::features

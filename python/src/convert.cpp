// JSON values and feature samples as Python objects, and the dplan exceptions as Python ones.
#include <pybind11/stl.h>

#include <cstdlib>
#include <string>

#include "bindings.hpp"
#include "dplan/core/error.hpp"
#include "dplan/model/checkpoint.hpp"
#include "dplan/model/layers.hpp"

namespace dplan::python {

py::object to_python(const nlohmann::json& value) {
  const nlohmann::json& j = value;
  using V = nlohmann::json::value_t;
  switch (j.type()) {
    case V::null:
    case V::discarded:
      return py::none();
    case V::boolean:
      return py::bool_(j.get<bool>());
    case V::number_integer:
      return py::int_(j.get<std::int64_t>());
    case V::number_unsigned:
      return py::int_(j.get<std::uint64_t>());
    case V::number_float:
      return py::float_(j.get<double>());
    case V::string:
      return py::str(j.get_ref<const std::string&>());
    case V::array: {
      py::list out;
      for (const auto& e : j) out.append(to_python(e));
      return std::move(out);
    }
    case V::object: {
      py::dict out;
      for (const auto& [k, v] : j.items()) out[py::str(k)] = to_python(v);
      return std::move(out);
    }
    case V::binary:
      break;
  }
  throw Error("to_python: a binary JSON value");
}

py::array readonly_view(const py::dtype& dtype, std::vector<py::ssize_t> shape, const void* data,
                        const py::handle& owner) {
  py::array a(dtype, std::move(shape), data, owner);
  py::detail::array_proxy(a.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return a;
}

py::dict features_dict(std::shared_ptr<const features::FeatureSample> sample) {
  const features::FeatureSample& s = *sample;
  // The capsule owns one reference to the sample; every array's base is the capsule.
  const py::capsule owner(
      new std::shared_ptr<const features::FeatureSample>(std::move(sample)),
      [](void* p) { delete static_cast<std::shared_ptr<const features::FeatureSample>*>(p); });
  const features::FeatureDims& d = s.dims;
  const auto n = [](std::size_t v) { return static_cast<py::ssize_t>(v); };
  const py::ssize_t A = n(d.agent_num), T = n(d.time_len), S = n(d.static_num), L = n(d.lane_num),
                    P = n(d.lane_len), R = n(d.route_num), F = n(d.future_len);
  const py::dtype f4 = py::dtype::of<float>(), b1 = py::dtype("bool"),
                  i8 = py::dtype::of<std::int64_t>(), f8 = py::dtype::of<double>();
  py::dict out;
  out["map_name"] = s.map_name;
  out["token"] = s.token;
  out["ego_current_state"] =
      readonly_view(f4, {n(features::kEgoStateDim)}, s.ego_current_state.data(), owner);
  out["neighbor_agents_past"] =
      readonly_view(f4, {A, T, n(features::kAgentDim)}, s.neighbor_agents_past.data(), owner);
  out["static_objects"] =
      readonly_view(f4, {S, n(features::kStaticDim)}, s.static_objects.data(), owner);
  out["lanes"] = readonly_view(f4, {L, P, n(features::kLaneDim)}, s.lanes.data(), owner);
  out["lanes_speed_limit"] = readonly_view(f4, {L, 1}, s.lanes_speed_limit.data(), owner);
  out["lanes_has_speed_limit"] = readonly_view(b1, {L, 1}, s.lanes_has_speed_limit.data(), owner);
  out["route_lanes"] =
      readonly_view(f4, {R, P, n(features::kLaneDim)}, s.route_lanes.data(), owner);
  out["route_lanes_speed_limit"] =
      readonly_view(f4, {R, 1}, s.route_lanes_speed_limit.data(), owner);
  out["route_lanes_has_speed_limit"] =
      readonly_view(b1, {R, 1}, s.route_lanes_has_speed_limit.data(), owner);
  if (s.has_future()) {
    out["ego_agent_future"] =
        readonly_view(f4, {F, n(features::kFutureDim)}, s.ego_agent_future.data(), owner);
    out["neighbor_agents_future"] =
        readonly_view(f4, {A, F, n(features::kFutureDim)}, s.neighbor_agents_future.data(), owner);
  }
  static_assert(sizeof(geometry::Pose2) == 3 * sizeof(double), "Pose2 is x, y, heading");
  out["dplan_ego_pose"] = readonly_view(f8, {3}, &s.ego_pose.x, owner);
  out["dplan_neighbor_ids"] = readonly_view(i8, {A}, s.neighbor_ids.data(), owner);
  out["dplan_lane_ids"] = readonly_view(i8, {L}, s.lane_ids.data(), owner);
  out["dplan_route_lane_ids"] = readonly_view(i8, {R}, s.route_lane_ids.data(), owner);
  return out;
}

std::string checkpoint_or_environment(const std::optional<std::string>& checkpoint) {
  if (checkpoint) return *checkpoint;
  const char* v = std::getenv("DPLAN_MODEL");
  return v != nullptr ? std::string(v) : std::string();
}

void apply_environment() {
  const char* v = std::getenv("DPLAN_GEMM");
  if (v == nullptr || *v == '\0') return;
  try {
    model::set_linear_kernel_isa(v);
  } catch (const ConfigError& e) {
    throw ConfigError("environment", "DPLAN_GEMM", e.message());
  }
}

namespace {

// A Python exception class in the module, its docstring and bases.
py::object new_exception(py::module_& m, const char* name, const py::tuple& bases,
                         const char* doc) {
  const std::string qualified = std::string("dplan.") + name;
  PyObject* type = PyErr_NewExceptionWithDoc(qualified.c_str(), doc, bases.ptr(), nullptr);
  if (type == nullptr) throw py::error_already_set();
  auto t = py::reinterpret_steal<py::object>(type);
  m.attr(name) = t;
  return t;
}

}  // namespace

void register_errors(py::module_& m) {
  // Leaked on purpose: the translator below runs until the interpreter ends.
  static auto* error =
      new py::object(new_exception(m, "Error", py::make_tuple(py::handle(PyExc_RuntimeError)),
                                   "A dplan error: misuse or a broken contract (dplan::Error)."));
  static auto* data_error = new py::object(
      new_exception(m, "DataError", py::make_tuple(*error),
                    "Bad outside data; .file and .field name where (dplan::DataError)."));
  static auto* store_error = new py::object(new_exception(
      m, "StoreError", py::make_tuple(*data_error), "A store that cannot be opened or read."));
  static auto* config_error = new py::object(
      new_exception(m, "ConfigError", py::make_tuple(*data_error, py::handle(PyExc_ValueError)),
                    "An invalid configuration value or argument."));
  static auto* checkpoint_error = new py::object(new_exception(
      m, "CheckpointError", py::make_tuple(*data_error), "A checkpoint that cannot be read."));
  // pybind11's translator type takes the exception_ptr by value.
  py::register_exception_translator(
      [](std::exception_ptr p) {  // NOLINT(performance-unnecessary-value-param)
        const auto raise = [](const py::object& type, const DataError& e) {
          py::object exc = type(e.what());
          exc.attr("file") = e.file();
          exc.attr("field") = e.field();
          exc.attr("message") = e.message();
          PyErr_SetObject(type.ptr(), exc.ptr());
        };
        try {
          if (p) std::rethrow_exception(p);
        } catch (const model::CheckpointError& e) {
          raise(*checkpoint_error, e);
        } catch (const ConfigError& e) {
          raise(*config_error, e);
        } catch (const StoreError& e) {
          raise(*store_error, e);
        } catch (const DataError& e) {
          raise(*data_error, e);
        } catch (const Error& e) {
          PyErr_SetString(error->ptr(), e.what());
        }
      });
}

}  // namespace dplan::python

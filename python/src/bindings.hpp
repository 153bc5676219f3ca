// Shared pieces of the Python module `dplan` (pybind11): the conversions between dplan's C++
// values and Python / NumPy objects, and each part's registration function (module.cpp calls
// them in order). docs/python.md is the user's side of all of this.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "dplan/features/feature_sample.hpp"

namespace dplan::python {

namespace py = pybind11;

/// A JSON value as plain Python objects (dict, list, str, float, int, bool, None).
py::object to_python(const nlohmann::json& value);

/// A read-only NumPy array viewing `data` (no copy); `owner` keeps the memory alive.
py::array readonly_view(const py::dtype& dtype, std::vector<py::ssize_t> shape, const void* data,
                        const py::handle& owner);

/// A NumPy array owning a copy of `values` with the given shape.
template <class T>
py::array_t<T> copy_array(const std::vector<T>& values, std::vector<py::ssize_t> shape) {
  py::array_t<T> a(shape);
  std::copy(values.begin(), values.end(), a.mutable_data());
  return a;
}

/// The sample as a dict with the keys of its .npz file (features::to_npz): read-only float32 /
/// bool / int64 / float64 arrays viewing the sample's own memory (no copy), which the dict's
/// arrays keep alive; map_name and token as str.
py::dict features_dict(std::shared_ptr<const features::FeatureSample> sample);

/// The module maps the environment variables users know from the CLI, as the CLI does (the
/// library reads none): a checkpoint left None is $DPLAN_MODEL when set ("" otherwise: the
/// shipped model), and apply_environment() applies DPLAN_GEMM at import.
std::string checkpoint_or_environment(const std::optional<std::string>& checkpoint);
void apply_environment();

void register_errors(py::module_& m);
void register_store(py::module_& m);
void register_features(py::module_& m);
void register_simulate(py::module_& m);
void register_planner(py::module_& m);

}  // namespace dplan::python

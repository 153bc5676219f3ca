// dplan.features / dplan.features_batch: the model's input samples (the official .npz keys)
// from a scenario step, as `dplan features build` writes them, straight into NumPy.
#include <pybind11/stl.h>

#include <atomic>
#include <thread>

#include "bindings.hpp"
#include "dplan/core/error.hpp"
#include "dplan/features/dataset.hpp"
#include "dplan/features/feature_builder.hpp"
#include "dplan/features/feature_input.hpp"
#include "dplan/scenario/scenario.hpp"

namespace dplan::python {

namespace {

using features::FeatureSample;
using scenario::Scenario;

features::FeatureConfig feature_config(bool route_correction) {
  features::FeatureConfig cfg;
  cfg.route_correction = route_correction;
  return cfg;
}

std::shared_ptr<const FeatureSample> build_one(const Scenario& sc, std::size_t step,
                                               bool with_future,
                                               const features::FeatureConfig& cfg) {
  if (step >= sc.num_steps())
    throw ConfigError("arguments", "step",
                      "step " + std::to_string(step) + " is outside scenario '" + sc.id + "' (" +
                          std::to_string(sc.num_steps()) + " steps)");
  return std::make_shared<const FeatureSample>(
      features::build_features(features::from_scenario(sc, step, with_future, cfg), cfg));
}

// Stacks same-keyed arrays of the samples along a new first axis (one copy).
py::dict stack(const std::vector<py::dict>& dicts) {
  py::dict out;
  const py::module_ np = py::module_::import("numpy");
  for (const auto& [key, value] : dicts.front()) {
    py::list column;
    for (const py::dict& d : dicts) column.append(d[key]);
    out[key] = py::isinstance<py::str>(value) ? py::object(column) : np.attr("stack")(column);
  }
  return out;
}

}  // namespace

void register_features(py::module_& m) {
  m.def(
      "features",
      [](const Scenario& sc, std::size_t step, bool with_future, bool route_correction) {
        std::shared_ptr<const FeatureSample> s;
        {
          py::gil_scoped_release nogil;
          s = build_one(sc, step, with_future, feature_config(route_correction));
        }
        return features_dict(std::move(s));
      },
      py::arg("scenario"), py::arg("step"), py::arg("with_future") = true,
      py::arg("route_correction") = true,
      "One sample at a scenario step: a dict with the keys and dtypes of the .npz file that "
      "`dplan features build` writes (no copy: read-only arrays viewing the sample; np.array(x) "
      "for a writable copy). with_future needs future_len frames after the step.");
  m.def(
      "features_batch",
      [](const std::vector<std::pair<std::shared_ptr<Scenario>, std::size_t>>& items,
         bool with_future, bool route_correction, int jobs) {
        if (items.empty()) throw ConfigError("arguments", "items", "is empty");
        if (jobs < 1) throw ConfigError("arguments", "jobs", "must be >= 1");
        const features::FeatureConfig cfg = feature_config(route_correction);
        std::vector<std::shared_ptr<const FeatureSample>> samples(items.size());
        std::vector<std::string> errors(items.size());
        {
          py::gil_scoped_release nogil;
          std::atomic<std::size_t> next{0};
          auto work = [&] {
            for (std::size_t i = next++; i < items.size(); i = next++) {
              try {
                samples[i] = build_one(*items[i].first, items[i].second, with_future, cfg);
              } catch (const std::exception& e) {
                errors[i] = e.what();
              }
            }
          };
          std::vector<std::thread> pool;
          const auto n = std::min<std::size_t>(static_cast<std::size_t>(jobs), items.size());
          for (std::size_t k = 0; k < n; ++k) pool.emplace_back(work);
          for (auto& t : pool) t.join();
        }
        for (std::size_t i = 0; i < items.size(); ++i) {
          if (!errors[i].empty())
            throw Error("features_batch: item " + std::to_string(i) + ": " + errors[i]);
        }
        std::vector<py::dict> dicts;
        dicts.reserve(samples.size());
        for (auto& s : samples) dicts.push_back(features_dict(std::move(s)));
        return stack(dicts);
      },
      py::arg("items"), py::arg("with_future") = true, py::arg("route_correction") = true,
      py::arg("jobs") = 1,
      "Samples for (scenario, step) pairs, built on `jobs` threads and stacked along a new first "
      "axis (one copy); map_name and token become lists of str.");
  m.def(
      "planning_steps",
      [](const Scenario& sc, std::size_t stride_steps, double min_history_s) {
        return features::planning_steps(sc, features::FeatureConfig{}, stride_steps, min_history_s);
      },
      py::arg("scenario"), py::arg("stride_steps") = 10, py::arg("min_history_s") = 2.0,
      "The steps `dplan features build` samples (same defaults as its --stride, --min-history).");
  m.def("sample_file_name", &features::sample_file_name, py::arg("scenario_id"), py::arg("step"),
        "The .npz file name `dplan features build` gives the sample: '<safe id>_<step>.npz'.");
}

}  // namespace dplan::python

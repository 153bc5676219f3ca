// The Python module dplan._core; python/dplan/__init__.py re-exports it (docs/python.md).
#include "bindings.hpp"
#include "dplan/core/version.hpp"

PYBIND11_MODULE(_core, m) {
  m.doc() =
      "dplan: scenario stores, features, closed-loop simulation with nuPlan's metrics and "
      "the Diffusion Planner, at C++ speed (docs/python.md)";
  m.attr("__version__") = dplan::kVersion;
  m.attr("git_revision") = dplan::kGitRevision;
  dplan::python::register_errors(m);
  dplan::python::apply_environment();
  dplan::python::register_store(m);
  dplan::python::register_features(m);
  dplan::python::register_simulate(m);
  dplan::python::register_planner(m);
}

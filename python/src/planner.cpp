// dplan.DiffusionPlanner: the shipped planner (or any checkpoint) planning one logged scenario
// step, returning what `dplan plan` writes to plan.json.
#include <pybind11/stl.h>

#include "bindings.hpp"
#include "dplan/planners/diffusion_planner.hpp"
#include "dplan/planners/plan_json.hpp"

namespace dplan::python {

void register_planner(py::module_& m) {
  using planners::DiffusionPlanner;
  py::class_<DiffusionPlanner>(m, "DiffusionPlanner",
                               "The Diffusion Planner (DiT + DPM-Solver++), as `dplan plan`.")
      .def(py::init([](const std::optional<std::string>& checkpoint, std::int64_t samples,
                       const std::vector<std::string>& guidance, double guide_scale,
                       const std::string& guide_mode, double temperature, std::uint64_t seed,
                       int threads, bool use_route, bool use_speed_limits) {
             planners::DiffusionPlannerConfig cfg;
             cfg.checkpoint = checkpoint_or_environment(checkpoint);
             cfg.samples = samples;
             cfg.guide = guidance;
             cfg.guide_scale = guide_scale;
             cfg.guide_mode = guide_mode;
             cfg.temperature = temperature;
             cfg.seed = seed;
             cfg.threads = threads;
             cfg.use_route = use_route;
             cfg.use_speed_limits = use_speed_limits;
             py::gil_scoped_release nogil;
             return std::make_unique<DiffusionPlanner>(cfg);
           }),
           py::arg("checkpoint") = py::none(), py::arg("samples") = 1,
           py::arg("guidance") = std::vector<std::string>{}, py::arg("guide_scale") = 1.0,
           py::arg("guide_mode") = "network", py::arg("temperature") = 0.5, py::arg("seed") = 0,
           py::arg("threads") = 1, py::arg("use_route") = true, py::arg("use_speed_limits") = true,
           "checkpoint: .dpt or official .npz (None: $DPLAN_MODEL, else the shipped model); "
           "guidance: --guide specs "
           "such as 'collision:1' (docs/guidance.md). Raises dplan.CheckpointError / ConfigError.")
      .def_property_readonly("checkpoint",
                             [](const DiffusionPlanner& p) { return p.config().checkpoint; })
      .def(
          "plan",
          [](DiffusionPlanner& p, const scenario::Scenario& sc, std::optional<std::size_t> step) {
            nlohmann::json plan;
            {
              py::gil_scoped_release nogil;
              plan = planners::plan_scenario_step(
                  p, sc, step.value_or(static_cast<std::size_t>(std::max(0, sc.current_step))));
            }
            return to_python(plan);
          },
          py::arg("scenario"), py::arg("step") = py::none(),
          "One plan at a scenario step (default: its current step): the content of plan.json "
          "as a dict (status, ego, neighbors, samples for K > 1, guidance energies).")
      .def("reseed", &DiffusionPlanner::reseed, py::arg("seed"), "Re-seeds the noise.");
}

}  // namespace dplan::python

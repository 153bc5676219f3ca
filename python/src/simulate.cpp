// dplan.simulate: `dplan simulate` from Python, with a built-in planner by name or a Python
// callable, and dplan.run_metrics: the per-scenario metrics of a finished run directory.
//
// A Python planner is called from the runner's worker threads with the GIL held; everything
// else (features, tracking, the world, metrics) runs with the GIL released, so other Python
// threads go on meanwhile and jobs > 1 overlaps the C++ work of several scenarios.
#include <pybind11/stl.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <map>
#include <mutex>
#include <optional>
#include <thread>

#include "bindings.hpp"
#include "dplan/core/atomic_file.hpp"
#include "dplan/core/error.hpp"
#include "dplan/features/feature_builder.hpp"
#include "dplan/features/sim_adapter.hpp"
#include "dplan/planners/diffusion_planner.hpp"
#include "dplan/runner/runner.hpp"

namespace dplan::python {

namespace {

using nlohmann::json;

// Set once a KeyboardInterrupt reached a Python planner or a scenario start: every later
// scenario stops at once and simulate() raises KeyboardInterrupt.
struct Cancel {
  std::atomic<bool> requested{false};
};

// pybind11's "Type: message\n\nAt:\n  file(line): function\n..." as one line: the message and
// the innermost frame, "Type: message (at file(line): function)".
std::string one_line(const std::string& what) {
  const std::string marker = "\n\nAt:\n";
  const std::size_t at = what.find(marker);
  if (at == std::string::npos) return what;
  std::string frame = what.substr(at + marker.size());
  frame = frame.substr(0, frame.find('\n'));
  frame.erase(0, frame.find_first_not_of(' '));
  return what.substr(0, at) + (frame.empty() ? "" : " (at " + frame + ")");
}

py::dict ego_dict(const sim::PlannerInput& in) {
  const sim::EgoDynamicState& e = in.ego();
  py::dict d;
  d["x"] = e.rear_axle.x;
  d["y"] = e.rear_axle.y;
  d["heading"] = e.rear_axle.heading;
  d["v_lon"] = e.v_lon;
  d["v_lat"] = e.v_lat;
  d["a_lon"] = e.a_lon;
  d["a_lat"] = e.a_lat;
  d["steering_angle"] = e.steering_angle;
  d["yaw_rate"] = e.yaw_rate;
  d["time_us"] = in.time_us;
  d["iteration"] = in.iteration;
  return d;
}

// A Python callable as a closed-loop planner: plan(features, ego) -> (N, 3) array of x, y,
// heading in the ego rear-axle frame at 0.1 s, 0.2 s, ... (N >= 2; the official 80). The
// callable is borrowed: simulate() holds it for the whole run (and no Python object may be
// released here without the GIL, which the worker threads do not hold).
class PythonPlanner final : public sim::Planner {
 public:
  PythonPlanner(py::handle fn, std::string name, std::shared_ptr<Cancel> cancel, bool with_features)
      : fn_(fn), name_(std::move(name)), cancel_(std::move(cancel)), with_features_(with_features) {
    // One Python thread state for this worker thread while the planner lives (the runner makes,
    // uses and destroys a planner on one thread): each step's GIL acquire then reuses it
    // instead of creating and deleting a thread state (~50 us a step).
    thread_state_.emplace();
    released_.emplace();
  }
  // Members go in reverse order: the GIL is taken back (released_), then the thread state
  // goes (thread_state_), on the worker thread that made the planner.
  ~PythonPlanner() override = default;
  PythonPlanner(const PythonPlanner&) = delete;
  PythonPlanner& operator=(const PythonPlanner&) = delete;
  PythonPlanner(PythonPlanner&&) = delete;
  PythonPlanner& operator=(PythonPlanner&&) = delete;
  std::string name() const override { return name_; }

 private:
  void initialize_impl(const sim::PlannerInitialization& init) override;
  sim::PlannerOutput compute_impl(const sim::PlannerInput& input) override;
  // Calls the Python planner; the reason it gave no usable plan, or "" with `local` filled.
  std::string call(const std::shared_ptr<const features::FeatureSample>& sample,
                   const sim::PlannerInput& input, std::vector<geometry::Pose2>& local);

  py::handle fn_;
  std::string name_;
  std::shared_ptr<Cancel> cancel_;
  bool with_features_ = true;  ///< false: the callable gets None for the features
  std::optional<py::gil_scoped_acquire> thread_state_;  // first: destroyed last
  std::optional<py::gil_scoped_release> released_;
  sim::PlannerInitialization init_;
  features::FeatureConfig features_;
};

void PythonPlanner::initialize_impl(const sim::PlannerInitialization& init) {
  init_ = init;
  py::gil_scoped_acquire gil;
  if (!py::hasattr(fn_, "initialize")) return;
  py::dict info;
  info["route_roadblock_ids"] = init.route.roadblock_ids;
  info["route_lane_ids"] = init.route.lane_ids;
  info["mission_goal"] = init.mission_goal
                             ? py::object(py::make_tuple(init.mission_goal->x, init.mission_goal->y,
                                                         init.mission_goal->heading))
                             : py::object(py::none());
  info["wheelbase_m"] = init.vehicle.wheelbase_m;
  info["dt_s"] = init.dt_s;
  try {
    fn_.attr("initialize")(info);
  } catch (py::error_already_set& e) {
    if (e.matches(PyExc_KeyboardInterrupt)) cancel_->requested = true;
    throw Error("the Python planner's initialize raised " + one_line(e.what()));
  }
}

std::string PythonPlanner::call(const std::shared_ptr<const features::FeatureSample>& sample,
                                const sim::PlannerInput& input,
                                std::vector<geometry::Pose2>& local) {
  py::gil_scoped_acquire gil;
  try {
    const py::object result =
        fn_(sample ? py::object(features_dict(sample)) : py::object(py::none()), ego_dict(input));
    const auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(result);
    if (!a) {
      PyErr_Clear();
      return "the Python planner returned " + std::string(py::str(py::type::of(result))) +
             ", not an (N, 3) array";
    }
    if (a.ndim() != 2 || a.shape(1) != 3 || a.shape(0) < 2)
      return "the Python planner returned shape " + std::string(py::str(a.attr("shape"))) +
             ", not (N, 3) with N >= 2";
    const auto v = a.unchecked<2>();
    local.resize(static_cast<std::size_t>(a.shape(0)));
    for (py::ssize_t i = 0; i < a.shape(0); ++i) {
      if (!std::isfinite(v(i, 0)) || !std::isfinite(v(i, 1)) || !std::isfinite(v(i, 2)))
        return "the Python planner returned a non-finite value in row " + std::to_string(i);
      local[static_cast<std::size_t>(i)] = {v(i, 0), v(i, 1), v(i, 2)};
    }
    return "";
  } catch (py::error_already_set& e) {
    if (e.matches(PyExc_KeyboardInterrupt)) {
      cancel_->requested = true;
      throw Error("interrupted (KeyboardInterrupt)");
    }
    return "the Python planner raised " + one_line(e.what());
  }
}

sim::PlannerOutput PythonPlanner::compute_impl(const sim::PlannerInput& input) {
  if (cancel_->requested) throw Error("interrupted (KeyboardInterrupt)");
  sim::PlannerOutput out;
  std::shared_ptr<const features::FeatureSample> sample;
  std::string reason;
  try {
    if (with_features_) {
      sample = std::make_shared<const features::FeatureSample>(features::build_features(
          features::from_planner_input(input, init_, features_), features_));
    }
  } catch (const std::exception& e) {
    reason = std::string("features: ") + e.what();
  }
  std::vector<geometry::Pose2> local;
  if (reason.empty()) reason = call(sample, input, local);  // throws only when interrupted
  if (reason.empty()) {
    try {
      std::vector<geometry::Pose2> world(local.size());
      // The ego frame of the features: the rear axle now.
      const geometry::Pose2& frame = input.ego().rear_axle;
      for (std::size_t i = 0; i < local.size(); ++i) world[i] = frame.to_world(local[i]);
      const std::vector<sim::EgoDynamicState> history(input.ego_history->begin(),
                                                      input.ego_history->end());
      out.trajectory = planners::trajectory_from_poses(world, history, init_.dt_s);
      return out;
    } catch (const std::exception& e) {
      reason = std::string("trajectory: ") + e.what();
    }
  }
  out.trajectory = sim::braking_trajectory(input.ego());
  out.status = sim::PlanStatus::kFallback;
  out.message = reason;
  return out;
}

std::string planner_label(const py::handle& planner, const std::optional<std::string>& name) {
  if (name) return *name;
  if (py::hasattr(planner, "name") && py::isinstance<py::str>(planner.attr("name")))
    return planner.attr("name").cast<std::string>();
  if (py::hasattr(planner, "__name__")) return planner.attr("__name__").cast<std::string>();
  return py::type::of(planner).attr("__name__").cast<std::string>();
}

// The selection and options of `dplan simulate`, from the keyword arguments.
struct SimulateArgs {
  std::string store;
  py::object planner;
  std::string mode = "non-reactive";
  std::optional<std::string> split, tag, shard, out, checkpoint, name;
  std::optional<std::vector<std::string>> scenarios;
  std::size_t limit = 0;
  int jobs = 1;
  planners::PlannerOptions options;
  bool record_plans = false;
  std::optional<double> max_duration_s;
  std::string vehicle = "log";
  bool quiet = true;
  bool step_times = false;
  bool planner_features = true;
};

runner::RunSpec make_spec(const SimulateArgs& a, const std::shared_ptr<Cancel>& cancel) {
  runner::RunSpec spec;
  spec.sim.mode = sim::parse_observation_mode(a.mode);
  runner::Selection sel;
  sel.split = a.split.value_or("");
  sel.tag = a.tag.value_or("");
  if (a.scenarios) sel.ids = *a.scenarios;
  sel.limit = a.limit;
  if (a.shard) {
    sel.shard = runner::parse_shard(*a.shard, "shard");
    spec.shard = sel.shard;
  }
  spec.store = a.store;
  spec.entries = runner::select(a.store, sel);
  spec.sim.record_plans = a.record_plans;
  if (a.max_duration_s) spec.sim.max_duration_s = *a.max_duration_s;
  if (a.vehicle == "pacifica") {
    spec.sim.vehicle = scenario::VehicleParameters::pacifica();
  } else if (a.vehicle == "delivery") {
    spec.sim.vehicle = scenario::VehicleParameters::delivery_vehicle();
  } else if (a.vehicle != "log") {
    throw ConfigError("arguments", "vehicle",
                      "'" + a.vehicle + "' is not log, pacifica or delivery");
  }
  spec.jobs = a.jobs;
  spec.out = a.out.value_or("");
  spec.quiet = a.quiet;
  spec.planner_options = a.options;
  if (py::isinstance<py::str>(a.planner)) {
    spec.planner = a.planner.cast<std::string>();
  } else {
    if (!PyCallable_Check(a.planner.ptr()))
      throw ConfigError("arguments", "planner", "is neither a planner name nor callable");
    spec.planner = planner_label(a.planner, a.name);
  }
  const bool python = !py::isinstance<py::str>(a.planner);
  const py::handle fn = a.planner;
  const std::string label = spec.planner;
  const planners::PlannerOptions options = a.options;
  const std::string registry_name = python ? std::string() : spec.planner;
  const bool with_features = a.planner_features;
  spec.make_planner = [=](const scenario::StoreEntry&) -> std::unique_ptr<sim::Planner> {
    if (cancel->requested) throw Error("interrupted (KeyboardInterrupt)");
    if (python) return std::make_unique<PythonPlanner>(fn, label, cancel, with_features);
    return planners::make_planner(registry_name, options);
  };
  if (!python) (void)planners::make_planner(registry_name, options);  // a bad name fails now
  return spec;
}

py::dict simulate(const SimulateArgs& a) {
  const auto cancel = std::make_shared<Cancel>();
  runner::RunSpec spec = make_spec(a, cancel);
  std::map<std::string, std::vector<double>> step_seconds;
  if (a.step_times) {
    spec.on_scenario = [&step_seconds](
                           const scenario::Scenario& sc, const sim::SimulationHistory& h,
                           const metrics::ScenarioScore&) { step_seconds[sc.id] = h.plan_seconds; };
  }
  runner::RunResult r;
  std::exception_ptr failure;
  std::optional<py::error_already_set> signal;  // what a signal handler raised (Ctrl-C)
  {
    // The run on a thread of its own; this (the main) thread looks for signals every 50 ms,
    // which Python only handles here, and cancels the run when a handler raises.
    py::gil_scoped_release nogil;
    std::mutex mu;
    std::condition_variable cv;
    bool done = false;
    std::thread worker([&] {
      try {
        r = runner::run(spec);
      } catch (...) {
        failure = std::current_exception();
      }
      const std::lock_guard<std::mutex> lock(mu);
      done = true;
      cv.notify_one();
    });
    std::unique_lock<std::mutex> lock(mu);
    while (!cv.wait_for(lock, std::chrono::milliseconds(50), [&] { return done; })) {
      if (signal) continue;
      lock.unlock();
      {
        py::gil_scoped_acquire gil;
        if (PyErr_CheckSignals() != 0) {
          signal.emplace();
          cancel->requested = true;
        }
      }
      lock.lock();
    }
    lock.unlock();
    worker.join();
  }
  if (signal) {
    signal->restore();
    throw py::error_already_set();
  }
  if (failure) std::rethrow_exception(failure);
  if (cancel->requested) {
    PyErr_SetString(PyExc_KeyboardInterrupt, "dplan.simulate interrupted");
    throw py::error_already_set();
  }
  py::dict out = to_python(r.summary);
  if (a.step_times) out["plan_seconds"] = step_seconds;
  return out;
}

// Per scenario of a finished run: the row of summary.json and, from scenarios/<id>.json, each
// metric's score and statistics and the failure onsets.
py::list run_metrics(const std::string& dir) {
  const std::filesystem::path run(dir);
  const json summary = runner::read_json(run / "summary.json");
  if (!summary.contains("per_scenario"))
    throw DataError((run / "summary.json").string(), "per_scenario", "missing");
  py::list out;
  for (const json& row : summary["per_scenario"]) {
    const std::string id = row.at("id").get<std::string>();
    const json sc = runner::read_json(run / "scenarios" / (safe_file_name(id) + ".json"));
    json r = row;
    r["metrics"] = sc.value("metrics", json::object());
    r["failure_onsets"] = sc.value("failure_onsets", json::object());
    r["plan_messages"] = sc.value("plan_messages", json::array());
    out.append(to_python(r));
  }
  return out;
}

}  // namespace

void register_simulate(py::module_& m) {
  m.def(
      "simulate",
      [](const py::object& store, const py::object& planner, const std::string& mode,
         const std::optional<std::string>& split, const std::optional<std::string>& tag,
         const std::optional<std::vector<std::string>>& scenarios,
         const std::optional<std::size_t>& limit, const std::optional<std::string>& shard, int jobs,
         const std::optional<std::string>& out, const std::optional<std::string>& checkpoint,
         std::int64_t samples, std::uint64_t seed, double temperature, std::int64_t solver_steps,
         const std::vector<std::string>& guide, double guide_scale, const std::string& guide_mode,
         bool record_plans, const std::optional<double>& max_duration, const std::string& vehicle,
         const std::optional<std::string>& name, bool quiet, bool step_times,
         bool planner_features) {
        SimulateArgs a;
        a.store = py::hasattr(store, "path") ? store.attr("path").cast<std::string>()
                                             : py::str(store).cast<std::string>();
        a.planner = planner;
        a.mode = mode;
        a.split = split;
        a.tag = tag;
        a.scenarios = scenarios;
        a.limit = limit.value_or(0);
        a.shard = shard;
        a.jobs = jobs;
        a.out = out;
        a.options.checkpoint = checkpoint_or_environment(checkpoint);
        a.options.samples = samples;
        a.options.seed = seed;
        a.options.temperature = temperature;
        a.options.solver_steps = solver_steps;
        a.options.guide = guide;
        a.options.guide_scale = guide_scale;
        a.options.guide_mode = guide_mode;
        a.record_plans = record_plans;
        a.max_duration_s = max_duration;
        a.vehicle = vehicle;
        a.name = name;
        a.quiet = quiet;
        a.step_times = step_times;
        a.planner_features = planner_features;
        return simulate(a);
      },
      py::arg("store"), py::arg("planner"), py::kw_only(), py::arg("mode") = "non-reactive",
      py::arg("split") = py::none(), py::arg("tag") = py::none(), py::arg("scenarios") = py::none(),
      py::arg("limit") = py::none(), py::arg("shard") = py::none(), py::arg("jobs") = 1,
      py::arg("out") = py::none(), py::arg("checkpoint") = py::none(), py::arg("samples") = 0,
      py::arg("seed") = 0, py::arg("temperature") = 0.5, py::arg("solver_steps") = 10,
      py::arg("guide") = std::vector<std::string>{}, py::arg("guide_scale") = 1.0,
      py::arg("guide_mode") = "network", py::arg("record_plans") = false,
      py::arg("max_duration") = py::none(), py::arg("vehicle") = "log",
      py::arg("name") = py::none(), py::arg("quiet") = true, py::arg("step_times") = false,
      py::arg("planner_features") = true,
      "Closed-loop simulation with nuPlan's metrics, as `dplan simulate`: returns the summary "
      "(what summary.json holds) and writes the run directory when out= is given. planner: a "
      "built-in name (dplan.planner_names()) or a callable plan(features, ego) -> (N, 3) "
      "(docs/python.md).");
  m.def("run_metrics", &run_metrics, py::arg("run_dir"),
        "Per scenario of a finished run directory: its summary row with every metric's score "
        "and statistics, the failure onsets and the plan messages.");
  m.def("planner_names", &planners::planner_names, "The built-in planners' names.");
}

}  // namespace dplan::python

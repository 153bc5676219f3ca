#include "dplan/planners/diffusion_planner.hpp"

#include <dlfcn.h>
#include <fmt/format.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <utility>

#include "dplan/core/error.hpp"
#include "dplan/features/feature_builder.hpp"
#include "dplan/features/sim_adapter.hpp"
#include "dplan/features/tensors.hpp"
#include "dplan/metrics/savgol.hpp"
#include "dplan/model/checkpoint.hpp"
#include "dplan/model/inference.hpp"
#ifdef DPLAN_HAVE_GUIDANCE  // set by src/guidance/CMakeLists.txt
#include "dplan/guidance/drivable_sdf.hpp"
#include "dplan/guidance/guidance.hpp"
#endif

#ifndef DPLAN_DEFAULT_MODEL
#define DPLAN_DEFAULT_MODEL "models/dplan-world.dpt"
#endif

namespace dplan::planners {
namespace {

// The planner's intra-op thread count for the duration of one plan, then the caller's again:
// a planner's `threads` leaves the process's setting as it found it. (With OpenMP the count
// that matters is the calling thread's; threads that start meanwhile inherit the last value.)
class ThreadScope {
 public:
  explicit ThreadScope(int threads) : before_(at::get_num_threads()) {
    if (threads > 0 && threads != before_) {
      at::set_num_threads(threads);
      changed_ = true;
    }
  }
  ~ThreadScope() {
    if (changed_) at::set_num_threads(before_);
  }
  ThreadScope(const ThreadScope&) = delete;
  ThreadScope& operator=(const ThreadScope&) = delete;
  ThreadScope(ThreadScope&&) = delete;
  ThreadScope& operator=(ThreadScope&&) = delete;

 private:
  int before_;
  bool changed_ = false;
};

bool finite_pose(const geometry::Pose2& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.heading);
}

}  // namespace

void DiffusionPlannerConfig::validate() const {
  auto require = [](bool ok, const char* field, const std::string& what) {
    if (!ok) throw ConfigError("diffusion planner", field, what);
  };
  require(device == "cpu" || device.rfind("cuda", 0) == 0, "device",
          "cpu or cuda[:N], got '" + device + "'");
  require(threads >= 0, "threads", "must be >= 0");
  require(samples >= 1 && samples <= 256, "samples", "must be in [1, 256]");
  require(std::isfinite(temperature) && temperature >= 0.0, "temperature",
          "must be finite and >= 0");
  require(solver_steps >= 1 && solver_steps <= 100, "solver_steps", "must be in [1, 100]");
#ifdef DPLAN_HAVE_GUIDANCE
  if (!guide.empty()) (void)guidance::GuidanceConfig::from_specs(guide, guide_scale, guide_mode);
#else
  require(guide.empty(), "guide", "this build has no guidance module (DPLAN_SKIP_MODULES)");
#endif
}

std::string default_checkpoint() {
  // Installed code finds the model the package installed in PREFIX/share/dplan/models: the
  // file holding this function is PREFIX/bin/dplan (the CLI), a program linking the static
  // libraries, or the Python module PREFIX/lib/python3/dist-packages/dplan/_core*.so, so the
  // prefix is up to four directories above it. A build tree's code takes the source tree's.
  Dl_info info{};
  if (dladdr(reinterpret_cast<void*>(&default_checkpoint), &info) != 0 &&
      info.dli_fname != nullptr) {
    std::error_code ec;
    std::filesystem::path dir = std::filesystem::canonical(info.dli_fname, ec).parent_path();
    for (int up = 0; !ec && up < 4 && !dir.empty(); ++up, dir = dir.parent_path()) {
      const auto installed = dir.parent_path() / "share" / "dplan" / "models" / "dplan-world.dpt";
      if (std::filesystem::exists(installed, ec)) return installed.string();
      if (dir == dir.parent_path()) break;
    }
  }
  return DPLAN_DEFAULT_MODEL;
}

sim::Trajectory trajectory_from_poses(const std::vector<geometry::Pose2>& poses,
                                      const std::vector<sim::EgoDynamicState>& history,
                                      double dt_s) {
  if (history.empty()) throw Error("trajectory_from_poses: no ego history");
  if (poses.empty()) throw Error("trajectory_from_poses: no poses");
  const sim::EgoDynamicState& now = history.back();
  // History poses, then the plan: the derivative over both (nuPlan's approximate_derivatives).
  std::vector<double> xs, ys;
  xs.reserve(history.size() + poses.size());
  ys.reserve(history.size() + poses.size());
  for (const auto& h : history) {
    xs.push_back(h.rear_axle.x);
    ys.push_back(h.rear_axle.y);
  }
  for (const auto& p : poses) {
    xs.push_back(p.x);
    ys.push_back(p.y);
  }
  const int window = static_cast<int>(std::min<std::size_t>(5, xs.size()));
  const int order = std::min(2, window - 1);
  const auto vx = metrics::savgol_filter(xs, window, order, 1, dt_s);
  const auto vy = metrics::savgol_filter(ys, window, order, 1, dt_s);
  const auto ax = metrics::savgol_filter(xs, window, order, 2, dt_s);
  const auto ay = metrics::savgol_filter(ys, window, order, 2, dt_s);
  std::vector<sim::EgoDynamicState> states;
  states.reserve(poses.size() + 1);
  states.push_back(now);
  const std::size_t off = history.size();
  const auto step_us = static_cast<std::int64_t>(std::llround(dt_s * 1e6));
  for (std::size_t i = 0; i < poses.size(); ++i) {
    sim::EgoDynamicState s;
    s.time_us = now.time_us + static_cast<std::int64_t>(i + 1) * step_us;
    s.rear_axle = poses[i];
    const double c = std::cos(poses[i].heading), sn = std::sin(poses[i].heading);
    const std::size_t k = off + i;
    s.v_lon = c * vx[k] + sn * vy[k];
    s.v_lat = -sn * vx[k] + c * vy[k];
    s.a_lon = c * ax[k] + sn * ay[k];
    s.a_lat = -sn * ax[k] + c * ay[k];
    states.push_back(s);
  }
  return sim::Trajectory(std::move(states));
}

struct DiffusionPlanner::Impl {
  model::Checkpoint checkpoint;
  model::DiffusionPlanner net{nullptr};
  torch::Device device{torch::kCPU};
  at::Generator generator = model::make_generator(0);
#ifdef DPLAN_HAVE_GUIDANCE
  std::unique_ptr<guidance::Guidance> guidance;  // null: unguided
#endif
};

DiffusionPlanner::DiffusionPlanner(DiffusionPlannerConfig config)
    : config_(std::move(config)), impl_(std::make_unique<Impl>()) {
  config_.validate();
  if (config_.checkpoint.empty()) config_.checkpoint = default_checkpoint();
  if (!std::filesystem::exists(config_.checkpoint)) {
    throw DataError(config_.checkpoint, "",
                    "checkpoint not found (train one with `dplan train`, or set DPLAN_MODEL)");
  }
  impl_->checkpoint =
      model::load_any_weights(config_.checkpoint, model::ModelConfig::named("paper"));
  if (impl_->checkpoint.config.ego_state_input && config_.features.inference_ego_state) {
    throw ConfigError("diffusion planner", "features.inference_ego_state",
                      "the checkpoint's model reads the ego's velocity (ego_state_input); the "
                      "constant inference ego state would hand it zeros");
  }
  impl_->net = impl_->checkpoint.make_model(/*prefer_ema=*/true);
  impl_->net->eval();
  impl_->device = torch::Device(config_.device);
  impl_->net->to(impl_->device);
  reseed(config_.seed);
  set_guidance(config_.guide, config_.guide_scale, config_.guide_mode);
}

void DiffusionPlanner::set_guidance(const std::vector<std::string>& specs, double scale,
                                    const std::string& mode) {
#ifdef DPLAN_HAVE_GUIDANCE
  std::unique_ptr<guidance::Guidance> g;
  if (!specs.empty() && impl_->checkpoint.normalization.state.per_step) {
    // Guidance converts with the per-step scales (StateNormalizer::position_scale), but with
    // them it wrecks the closed loop: measured, collision + comfort,motion=0 on the shipped
    // per-step model scored CLS 0.00 on 36 val scenarios (docs/guidance.md, "Which model").
    throw ConfigError(config_.checkpoint, "normalization.state_per_step",
                      "guidance is not supported with per-step output normalisation (measured: "
                      "it drives the closed loop to CLS 0); use an official-output model");
  }
  if (!specs.empty()) {
    g = std::make_unique<guidance::Guidance>(
        guidance::GuidanceConfig::from_specs(specs, scale, mode));
  }
  impl_->guidance = std::move(g);
#else
  (void)scale;
  (void)mode;
  if (!specs.empty()) {
    throw ConfigError("diffusion planner", "guide",
                      "this build has no guidance module (DPLAN_SKIP_MODULES)");
  }
#endif
  config_.guide = specs;
  config_.guide_scale = scale;
  config_.guide_mode = mode;
}

DiffusionPlanner::~DiffusionPlanner() = default;

void DiffusionPlanner::reseed(std::uint64_t seed) {
  impl_->generator = model::make_generator(seed);
}

void DiffusionPlanner::initialize_impl(const sim::PlannerInitialization& init) {
  init_ = init;
  init_.log = nullptr;
  reseed(config_.seed);
}

DiffusionPlan DiffusionPlanner::plan_sample(const features::FeatureSample& sample,
                                            std::int64_t now_us, const scenario::Map* map) {
  const ThreadScope threads(config_.threads);
  DiffusionPlan out;
  try {
    if (!finite_pose(sample.ego_pose)) throw Error("the sample has no ego pose");
    model::ModelInputs raw =
        model::ModelInputs::from_map(features::stack_samples({&sample}, /*with_futures=*/false));
    if (!config_.use_route) {
      raw.route_lanes.zero_();
      raw.route_lanes_speed_limit.zero_();
      raw.route_lanes_has_speed_limit.zero_();
    }
    if (!config_.use_speed_limits) {
      raw.lanes_speed_limit.zero_();
      raw.lanes_has_speed_limit.zero_();
    }
    for (const auto& t : raw.to_map()) {
      if (t.second.is_floating_point() && !torch::isfinite(t.second).all().item<bool>()) {
        throw Error("non-finite feature '" + t.first + "'");
      }
    }
    torch::NoGradGuard no_grad;
    const model::ModelInputs in =
        impl_->checkpoint.normalization.observation.apply(raw).to(impl_->device);
    model::PlanOptions opt;
    opt.samples = config_.samples;
    opt.sampler.temperature = config_.temperature;
    opt.sampler.steps = config_.solver_steps;
#ifdef DPLAN_HAVE_GUIDANCE
    std::optional<guidance::GuidanceScene> scene;
    if (impl_->guidance) {
      scene = guidance::scene_from_inputs(raw);
      // The constant inference ego state is not the ego's motion (comfort's and the speed
      // profile's motion=1).
      if (config_.features.inference_ego_state) scene->ego_motion = torch::Tensor();
      if (impl_->guidance->needs_map()) {
        if (map == nullptr) throw Error("drivable-area guidance needs the map");
        scene->grid = impl_->guidance->sdf_grid();
        scene->sdf = guidance::drivable_sdf(*map, sample.ego_pose, scene->grid)
                         .to(torch::kFloat)
                         .unsqueeze(0);
      }
      *scene = scene->to(impl_->device);
      opt.guidance = impl_->guidance->hook(*scene);
    }
#else
    (void)map;
#endif
    const model::PlanResult r =
        model::plan(impl_->net, impl_->checkpoint.normalization.state, in, opt, impl_->generator);
#ifdef DPLAN_HAVE_GUIDANCE
    if (impl_->guidance) {
      for (const auto& e : impl_->guidance->evaluate(r.prediction.slice(0, 0, 1), *scene)) {
        out.energies.emplace_back(e.name, e.energy[0].item<double>());
      }
    }
#endif
    const torch::Tensor pred =
        r.prediction.to(torch::kCPU).to(torch::kDouble).contiguous();  // [K, 11, 80, 4]
    if (!torch::isfinite(pred).all().item<bool>())
      throw Error("the model produced non-finite values");
    const auto k = pred.size(0);
    const auto agents = pred.size(1);
    const auto len = pred.size(2);
    const auto acc = pred.accessor<double, 4>();
    const geometry::Pose2 frame = sample.ego_pose;
    auto world = [&](int64_t b, int64_t a, int64_t i) {
      const double x = acc[b][a][i][0], y = acc[b][a][i][1];
      const double h = std::atan2(acc[b][a][i][3], acc[b][a][i][2]);
      const double c = std::cos(frame.heading), s = std::sin(frame.heading);
      return geometry::Pose2{frame.x + c * x - s * y, frame.y + s * x + c * y,
                             geometry::wrap_angle(frame.heading + h)};
    };
    out.times_us.resize(static_cast<std::size_t>(len));
    for (int64_t i = 0; i < len; ++i)
      out.times_us[static_cast<std::size_t>(i)] = now_us + (i + 1) * 100000;
    for (int64_t b = 0; b < k; ++b) {
      std::vector<geometry::Pose2> poses;
      poses.reserve(static_cast<std::size_t>(len));
      for (int64_t i = 0; i < len; ++i) poses.push_back(world(b, 0, i));
      out.samples.push_back(std::move(poses));
    }
    out.ego = out.samples.front();
    // A finite plan can still be absurd (guidance that diverged: steps of kilometres, which the
    // tracker followed to simulated speeds of 1e9 m/s). Nothing drives 500 m in 0.1 s; the bound
    // is loose so that an untrained model's jumpy plans (tens of metres per step) still pass.
    {
      geometry::Pose2 prev{0.0, 0.0, 0.0};
      for (int64_t i = 0; i < len; ++i) {
        const double x = acc[0][0][i][0], y = acc[0][0][i][1];
        const double step = std::hypot(x - prev.x, y - prev.y);
        if (step > 500.0) {
          throw Error(
              fmt::format("the plan is not dynamically sane: it moves {:.1f} m between "
                          "{:.1f} s and {:.1f} s",
                          step, 0.1 * static_cast<double>(i), 0.1 * static_cast<double>(i + 1)));
        }
        prev = {x, y, 0.0};
      }
    }
    // Neighbour rows 1..10 are feature rows 0..9 (the nearest agents); rows of missing
    // neighbours come back as zeros and are skipped.
    for (int64_t a = 1; a < agents; ++a) {
      const auto row = static_cast<std::size_t>(a - 1);
      if (row >= sample.neighbor_ids.size() || sample.neighbor_ids[row] < 0) continue;
      if (pred[0][a].abs().sum().item<double>() == 0.0) continue;
      sim::Prediction p;
      p.track_id = sample.neighbor_ids[row];
      p.times_us = out.times_us;
      for (int64_t i = 0; i < len; ++i) p.poses.push_back(world(0, a, i));
      out.predictions.push_back(std::move(p));
    }
  } catch (const std::exception& e) {
    out = DiffusionPlan{};
    out.status = sim::PlanStatus::kFallback;
    out.message = e.what();
  }
  return out;
}

sim::PlannerOutput DiffusionPlanner::compute_impl(const sim::PlannerInput& input) {
  sim::PlannerOutput out;
  const sim::EgoDynamicState& now = input.ego();
  DiffusionPlan plan;
  try {
    const features::FeatureSample s = features::build_features(
        features::from_planner_input(input, init_, config_.features), config_.features);
    plan = plan_sample(s, now.time_us, init_.map);
  } catch (const std::exception& e) {
    plan.status = sim::PlanStatus::kFallback;
    plan.message = std::string("features: ") + e.what();
  }
  if (plan.status == sim::PlanStatus::kOk) {
    try {
      const std::vector<sim::EgoDynamicState> history(input.ego_history->begin(),
                                                      input.ego_history->end());
      out.trajectory = trajectory_from_poses(plan.ego, history, 0.1);
      out.predictions = std::move(plan.predictions);
      return out;
    } catch (const std::exception& e) {
      plan.status = sim::PlanStatus::kFallback;
      plan.message = std::string("trajectory: ") + e.what();
    }
  }
  out.trajectory = sim::braking_trajectory(now);
  out.status = plan.status;
  out.message = plan.message;
  return out;
}

}  // namespace dplan::planners

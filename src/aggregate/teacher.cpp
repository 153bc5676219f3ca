#include "dplan/aggregate/teacher.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "aggregate/detail/mix.hpp"
#include "dplan/core/error.hpp"
#include "dplan/features/feature_builder.hpp"
#include "dplan/features/sim_adapter.hpp"

namespace dplan::aggregate {

std::vector<geometry::Pose2> future_poses(const sim::Trajectory& plan, std::int64_t now_us,
                                          std::size_t n, double dt_s) {
  if (plan.empty()) throw Error("future_poses: the plan is empty");
  if (plan.start_time_us() > now_us)
    throw Error(fmt::format("future_poses: the plan starts {} us after now",
                            plan.start_time_us() - now_us));
  std::vector<geometry::Pose2> out;
  out.reserve(n);
  for (std::size_t k = 1; k <= n; ++k) {
    const auto t =
        now_us + static_cast<std::int64_t>(std::llround(static_cast<double>(k) * dt_s * 1e6));
    out.push_back(plan.at(t).rear_axle);
  }
  return out;
}

void fill_agent_futures(features::FeatureInput& input, const sim::SimulationHistory& history,
                        std::size_t iteration, std::size_t future_len,
                        std::size_t steps_per_frame) {
  std::unordered_map<std::int64_t, std::size_t> row_of;
  for (std::size_t r = 0; r < input.agents.size(); ++r) {
    input.agents[r].future.assign(future_len, scenario::AgentState{});
    row_of.emplace(input.agents[r].id, r);
  }
  for (std::size_t t = 0; t < future_len; ++t) {
    const std::size_t k = iteration + (t + 1) * steps_per_frame;
    if (k >= history.observations.size()) break;
    for (const sim::TrackedObject& o : history.observations[k].objects) {
      const auto it = row_of.find(o.track_id);
      if (it == row_of.end()) continue;
      input.agents[it->second].future[t] = {o.box.center.x, o.box.center.y, o.box.center.heading,
                                            o.velocity.x,   o.velocity.y,   o.box.length,
                                            o.box.width,    o.height,       true};
    }
  }
}

MixingPlanner::MixingPlanner(std::unique_ptr<sim::Planner> learner,
                             std::unique_ptr<sim::Planner> teacher, double beta, std::uint64_t seed,
                             std::size_t segment_steps)
    : learner_(std::move(learner)),
      teacher_(std::move(teacher)),
      beta_(beta),
      seed_(seed),
      segment_steps_(segment_steps) {
  if (!teacher_) throw ConfigError("mixing planner", "teacher", "is required");
  if (!(beta_ >= 0.0 && beta_ <= 1.0))
    throw ConfigError("mixing planner", "beta", fmt::format("{} is not in [0, 1]", beta_));
  if (beta_ < 1.0 && !learner_)
    throw ConfigError("mixing planner", "learner", "is required when beta < 1");
  if (segment_steps_ < 1) throw ConfigError("mixing planner", "segment_steps", "must be >= 1");
}

void MixingPlanner::initialize_impl(const sim::PlannerInitialization& init) {
  teacher_->initialize(init);
  if (learner_) learner_->initialize(init);
  calls_ = 0;
  teacher_steps_ = 0;
  learner_steps_ = 0;
}

sim::PlannerOutput MixingPlanner::compute_impl(const sim::PlannerInput& input) {
  if (calls_ % segment_steps_ == 0) {
    segment_teacher_ =
        beta_ >= 1.0 || (beta_ > 0.0 && detail::uniform(seed_, calls_ / segment_steps_) < beta_);
  }
  ++calls_;
  teacher_out_ = teacher_->compute_trajectory(input);
  // A teacher without a usable plan cannot drive; the learner takes over for this call.
  teacher_drove_ =
      segment_teacher_ && (teacher_out_.status != sim::PlanStatus::kFailed || !learner_);
  if (teacher_drove_) {
    ++teacher_steps_;
    return teacher_out_;
  }
  ++learner_steps_;
  return learner_->compute_trajectory(input);
}

void RolloutSpec::validate() const {
  sim.validate();
  features.validate();
  if (record_every < 1) throw ConfigError("rollout", "record_every", "must be >= 1");
  if (!(failure_window_s >= 0.0)) throw ConfigError("rollout", "failure_window_s", "must be >= 0");
  if (failure_weight < 1) throw ConfigError("rollout", "failure_weight", "must be >= 1");
}

RolloutResult rollout(const scenario::Scenario& sc, MixingPlanner& mix, const RolloutSpec& spec) {
  spec.validate();
  struct Record {
    std::size_t iteration;
    features::FeatureInput input;
    std::vector<geometry::Pose2> ego_future;
    bool teacher_drove;
  };
  std::vector<Record> records;
  RolloutResult result;
  const double frame_dt = spec.features.frame_dt_s;
  sim::SimulationConfig cfg = spec.sim;
  cfg.observer = [&](const sim::StepView& v) {
    if (spec.sim.observer) spec.sim.observer(v);
    if (v.iteration % spec.record_every != 0) return;
    const sim::PlannerOutput& teacher = mix.teacher_output();
    if (teacher.status == sim::PlanStatus::kFailed || teacher.trajectory.empty()) {
      ++result.skipped_states;
      return;
    }
    Record r{v.iteration, features::from_planner_input(v.input, v.init, spec.features),
             future_poses(teacher.trajectory, v.input.time_us, spec.features.future_len, frame_dt),
             mix.teacher_drove_last()};
    records.push_back(std::move(r));
  };
  const sim::SimulationHistory h = sim::simulate(sc, mix, cfg);
  result.score = metrics::score_scenario(h, sc);
  result.teacher_steps = mix.teacher_steps();
  result.learner_steps = mix.learner_steps();

  const std::size_t spf = features::steps_per_frame(sc, spec.features);
  const auto window = static_cast<std::size_t>(std::llround(spec.failure_window_s / sc.dt_s));
  const metrics::FailureOnsets& on = result.score.onsets;
  auto before_failure = [&](std::size_t i) {
    const auto all = {on.at_fault_collision, on.off_drivable_area, on.off_route};
    return std::any_of(all.begin(), all.end(),
                       [&](const auto& o) { return o && i <= *o && i + window >= *o; });
  };
  for (Record& r : records) {
    fill_agent_futures(r.input, h, r.iteration, spec.features.future_len, spf);
    r.input.ego_future = std::move(r.ego_future);
    r.input.map_name = sc.map.name();
    r.input.token =
        fmt::format("{}_{}_{}", sc.id, to_string(spec.sim.mode), h.start_step + r.iteration);
    LabelledSample s;
    s.sample = features::build_features(r.input, spec.features);
    s.iteration = r.iteration;
    s.weight = before_failure(r.iteration) ? spec.failure_weight : 1;
    s.teacher_drove = r.teacher_drove;
    result.samples.push_back(std::move(s));
  }
  return result;
}

}  // namespace dplan::aggregate

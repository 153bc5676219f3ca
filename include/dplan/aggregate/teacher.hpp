// PDM-Closed as a teacher for the Diffusion Planner (data aggregation, DAgger: Ross, Gordon and
// Bagnell 2011): roll a driver out in the closed loop, record the states it visits every 0.5 s
// and label each with the teacher's 8-s plan from that very state; the neighbours' targets are
// what they did next in that rollout (the log when non-reactive, the IDM agents when reactive).
// The samples are built by the same feature builder as logged samples (official layout), so the
// model and the trainer take them unchanged.
//
//   MixingPlanner mix(make_planner("diffusion", opts), make_planner("pdm-closed", {}), beta, seed);
//   RolloutResult r = rollout(scenario, mix, RolloutSpec{});
//   for (const LabelledSample& s : r.samples) io::write_npz(to_npz(s.sample), ...);
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "dplan/features/feature_config.hpp"
#include "dplan/features/feature_input.hpp"
#include "dplan/features/feature_sample.hpp"
#include "dplan/metrics/score.hpp"
#include "dplan/sim/simulator.hpp"

namespace dplan::aggregate {

/// The teacher's plan as the ego's training target: `n` rear-axle poses `dt_s` apart, from
/// `dt_s` after `now_us` (world frame, linear in time between the plan's states, as the
/// tracker reads them). Throws dplan::Error for an empty plan or one that starts after now.
std::vector<geometry::Pose2> future_poses(const sim::Trajectory& plan, std::int64_t now_us,
                                          std::size_t n, double dt_s);

/// Gives every agent of `input` the future the rollout shows for its track: its observed box
/// centre at the next `future_len` frames after `iteration` (one frame per
/// `steps_per_frame` iterations). Frames past the end of the history, or where the track is
/// not observed, stay invalid (zeros in the sample, which the loss masks).
void fill_agent_futures(features::FeatureInput& input, const sim::SimulationHistory& history,
                        std::size_t iteration, std::size_t future_len,
                        std::size_t steps_per_frame = 1);

/// Drives the teacher's plan (with probability beta) or the learner's, decided per segment of
/// `segment_steps` calls by a coin from (seed, segment); the teacher plans at every call, so its
/// plan labels every state and its own state (PDM's route, leading agents) stays as in a normal
/// run. The learner is only asked in the segments it drives. beta = 1: the teacher drives
/// (learner may be null); beta = 0: the learner drives.
class MixingPlanner final : public sim::Planner {
 public:
  MixingPlanner(std::unique_ptr<sim::Planner> learner, std::unique_ptr<sim::Planner> teacher,
                double beta, std::uint64_t seed, std::size_t segment_steps = 10);
  std::string name() const override { return "mix"; }
  /// A learner that replays the log (teacher labels on the logged states) needs the log.
  bool needs_log() const override { return learner_ && learner_->needs_log(); }

  /// The teacher's plan at the last call.
  const sim::PlannerOutput& teacher_output() const { return teacher_out_; }
  bool teacher_drove_last() const { return teacher_drove_; }
  std::size_t teacher_steps() const { return teacher_steps_; }
  std::size_t learner_steps() const { return learner_steps_; }

 private:
  void initialize_impl(const sim::PlannerInitialization& init) override;
  sim::PlannerOutput compute_impl(const sim::PlannerInput& input) override;

  std::unique_ptr<sim::Planner> learner_;
  std::unique_ptr<sim::Planner> teacher_;
  double beta_;
  std::uint64_t seed_;
  std::size_t segment_steps_;
  std::size_t calls_ = 0;
  bool segment_teacher_ = true;
  bool teacher_drove_ = true;
  std::size_t teacher_steps_ = 0;
  std::size_t learner_steps_ = 0;
  sim::PlannerOutput teacher_out_;
};

struct RolloutSpec {
  sim::SimulationConfig sim;         ///< mode, start perturbation, ... (observer is set here)
  std::size_t record_every = 5;      ///< iterations between recorded states (0.5 s)
  double failure_window_s = 3.0;     ///< samples this long before a failure's onset ...
  int failure_weight = 3;            ///< ... count this many times
  features::FeatureConfig features;  ///< the training feature config (official defaults)
  void validate() const;
};

struct LabelledSample {
  features::FeatureSample sample;
  std::size_t iteration = 0;  ///< of the rollout
  int weight = 1;             ///< failure_weight in the window before a failure, else 1
  bool teacher_drove = true;  ///< who drove the plan at this state
};

struct RolloutResult {
  std::vector<LabelledSample> samples;
  metrics::ScenarioScore score;  ///< of the rollout (nuPlan's metrics)
  std::size_t teacher_steps = 0;
  std::size_t learner_steps = 0;
  std::size_t skipped_states = 0;  ///< recorded states the teacher could not plan for
};

/// Simulates `scenario` with `mix` driving and returns the recorded states labelled by its
/// teacher, with weights from the rollout's failure onsets. Throws what simulate() throws.
RolloutResult rollout(const scenario::Scenario& scenario, MixingPlanner& mix,
                      const RolloutSpec& spec);

}  // namespace dplan::aggregate

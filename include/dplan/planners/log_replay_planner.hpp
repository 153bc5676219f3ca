// The expert: replays the logged ego future (nuPlan's LogFuturePlanner), and the
// constant-velocity baseline.
//
//   planners::LogReplayPlanner expert;          // needs_log() == true
//   planners::ConstantVelocityPlanner cv;
#pragma once

#include "dplan/sim/planner.hpp"

namespace dplan::planners {

class LogReplayPlanner final : public sim::Planner {
 public:
  std::string name() const override { return "log-replay"; }
  bool needs_log() const override { return true; }

 private:
  void initialize_impl(const sim::PlannerInitialization& init) override;
  sim::PlannerOutput compute_impl(const sim::PlannerInput& input) override;
  const scenario::Scenario* log_ = nullptr;
  std::size_t start_step_ = 0;
  double horizon_s_ = 8.0;
};

/// Drives straight on at the current speed and heading for 8 s.
class ConstantVelocityPlanner final : public sim::Planner {
 public:
  std::string name() const override { return "constant-velocity"; }

 private:
  void initialize_impl(const sim::PlannerInitialization&) override {}
  sim::PlannerOutput compute_impl(const sim::PlannerInput& input) override;
};

}  // namespace dplan::planners

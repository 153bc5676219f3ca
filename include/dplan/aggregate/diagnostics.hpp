// Open-loop diagnostics of a Diffusion Planner checkpoint on held-out samples (`dplan diagnose
// open-loop`): displacement errors of the ego plan and of the predicted neighbours at 1, 3 and
// 8 s next to constant velocity and standing still, where the first (0.1-s) point lands, and
// how often the plan's 8-s point lies on a route lane; overall and per scenario type.
//
//   OpenLoopOptions o;  o.checkpoint = "models/dplan-world.dpt";  o.data = "feat_val";
//   OpenLoopReport r = open_loop_diagnostics(o);   // r.groups["all"].model.neighbor_ade[0] ...
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <map>
#include <string>

namespace dplan::aggregate {

inline constexpr std::array<double, 3> kHorizonsS = {1.0, 3.0, 8.0};

/// Errors of one predictor (the model, constant velocity or standing still), metres.
struct PredictorErrors {
  std::array<double, 3> ego_ade{}, ego_fde{};
  std::array<double, 3> neighbor_ade{}, neighbor_fde{};
};

struct GroupReport {
  std::size_t samples = 0;
  std::size_t neighbors = 0;  ///< neighbour futures compared (valid at 8 s or not)
  PredictorErrors model, constant_velocity, standing_still;
  double ego_first_point_error_m = 0.0;              ///< median |predicted 0.1-s point - target's|
  double neighbor_first_point_from_current_m = 0.0;  ///< median |0.1-s point - current position|
  double ego_first_step_backwards = 0.0;  ///< share of plans whose 0.1-s point is > 5 cm behind
  double ego_end_on_route = 0.0;          ///< share of plans whose 8-s point lies on a route lane
  double target_end_on_route = 0.0;       ///< the same for the targets (the expert)
  /// Samples whose expert turns by more than 30 degrees in 8 s, and the share of them whose
  /// route lanes input lies within 2.5 m of the expert's whole future (the turn is shown).
  std::size_t turning_samples = 0;
  double turning_route_covered = 0.0;
};

struct OpenLoopOptions {
  std::string checkpoint;  ///< "" = the shipped model
  std::string data;        ///< .npz directory (dplan features build)
  std::string store;       ///< for scenario types (tags by the samples' scenario ids), optional
  std::size_t limit = 0;   ///< at most this many samples (evenly spaced), 0 = all
  std::uint64_t seed = 0;
  int batch = 16;
};

struct OpenLoopReport {
  std::map<std::string, GroupReport> groups;  ///< "all" and one per scenario type
};

/// Throws dplan::DataError naming the file for unreadable samples or checkpoints.
OpenLoopReport open_loop_diagnostics(const OpenLoopOptions& options);

/// A markdown table (rows: groups; columns: model / constant velocity / standing still ADE at
/// 1, 3, 8 s for the neighbours and the ego, first-point errors, route share) and JSON.
std::string to_markdown(const OpenLoopReport& report);
std::string to_json(const OpenLoopReport& report);

}  // namespace dplan::aggregate

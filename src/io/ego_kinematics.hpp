// Ego states from a logged box-centre track (private to dplan_io): rear-axle pose, body-frame
// velocity and acceleration (central differences), yaw rate. Shared by the JSON importers.
#pragma once

#include <vector>

#include "dplan/scenario/agents.hpp"

namespace dplan::io {

/// Vehicle parameters for a logged ego of the given size: the Pacifica's proportions scaled to
/// the box length (wheelbase 59.7 %, rear overhang 21.8 % of the length).
scenario::VehicleParameters vehicle_from_box(double length_m, double width_m, double height_m);

/// Converts centre-of-box states (world-frame velocity) to ego states. `dt_s` per step;
/// steering is left at 0 (unknown).
std::vector<scenario::EgoState> ego_states_from_track(
    const std::vector<scenario::AgentState>& track, const scenario::VehicleParameters& vehicle,
    const std::vector<double>& times_s);

}  // namespace dplan::io

// The official nuPlan feature extraction of Diffusion Planner (`data_process/*` of the official
// repository), reproduced rule by rule; the rules and the few deliberate differences are listed
// below (spec: ../shared/spec/official_model.md section 2).
//
//   FeatureConfig cfg;
//   FeatureInput in = from_scenario(scenario, step, /*with_future=*/true, cfg);
//   FeatureSample s = build_features(in, cfg);     // s.lanes: [70, 20, 12], ...
//
// Rules (Python function in brackets):
//  - Frame: the ego rear axle now; p_local = R(-h)(p - p_ego), headings h - h_ego wrapped to
//    (-pi, pi], velocities R(-h) v. float64 arithmetic, cast to float32 at the end.
//  - Ego [calculate_additional_ego_states]: (0, 0, 1, 0, vx, vy, ax, ay, steering, yaw rate);
//    yaw rate = ((h - h_prev + pi) mod 2pi - pi) / dt; |vx| < 0.2: steering = yaw rate = 0;
//    else steering = atan(yaw_rate * wheelbase / |vx|) clipped to +-2pi/3 (from the unclipped
//    yaw rate), then the yaw rate clipped to +-0.95. `inference_ego_state`: the constant
//    [0, 0, 1, 0, 0, ...] of observation_adapter.
//  - Neighbours [agent_past_process]: vehicles, pedestrians, bicycles present now; sorted by
//    distance now; with more than agent_num: the 10 nearest pedestrians/bicycles, all vehicles,
//    then further pedestrians/bicycles into free rows, re-sorted, cut. Missing past frames take
//    the nearest later observation [_pad_agent_states(reverse)]. Columns x, y, cos, sin, vx, vy,
//    width, length, one-hot (vehicle, pedestrian, bicycle); padding rows zero.
//  - Neighbour futures [agent_future_process]: the same rows, x, y, heading; zero in frames
//    where the agent is not observed.
//  - Static objects: present now, the nearest static_num; x, y, cos, sin, width, length,
//    one-hot (czone_sign, barrier, traffic_cone, generic_object).
//  - Lanes [_get_lane_polylines, _convert_lane_to_fixed_size]: lanes and connectors whose
//    polygon lies within 100 m; the lane_num with the smallest minimum distance of a centre-line
//    vertex to the rear axle; centre line and both boundaries each resampled to lane_len points
//    at equal arc length, endpoints included (shapely interpolate at linspace(0, L, n)).
//  - [_lane_polyline_process]: points to the ego frame and float32; a boundary is flipped when
//    its last point is closer than its first to the centre line's first point; (dx, dy) to the
//    next point (0 for the last), left - centre, right - centre, all in float32.
//  - Traffic lights [get_traffic_light_encoding]: unknown; green [1,0,0,0], then red [0,0,1,0]
//    (red wins); yellow stays unknown. Speed limit or (0, false).
//  - Route [route_roadblock_correction, _prune_route_by_connectivity]: the corrected route
//    (route_correction.hpp; skipped for an empty route, as the official training skips ['']),
//    pruned to its first contiguous run of roadblocks among the selected lanes' roadblocks; the
//    first route_num selected lanes on it, in lane order, copied with their speed limits.
//
// Deliberate differences (none changes a value on well-formed nuPlan data):
//  - Ties: sorts are stable (the official np.argsort is not). Lanes with equal minimum vertex
//    distance keep the order of the official earlier sort: polygon distance, lanes before
//    connectors, then id.
//  - The frame transform subtracts before rotating instead of inverting a 3x3 matrix (differences
//    around 1e-9 m at UTM magnitudes, far below float32 resolution).
//  - A boundary with fewer than two points (never in nuPlan maps) is taken as the centre line;
//    a non-finite speed limit counts as none (nuPlan maps NaN to None).
//  - The steering angle uses FeatureInput::wheelbase_m (the official code always uses the
//    Pacifica's 3.089 m, which is the wheelbase of nuPlan scenarios).
//  - Route ids that are not in the map are dropped before the correction (the official code
//    would fail on them).
#pragma once

#include "dplan/features/feature_config.hpp"
#include "dplan/features/feature_input.hpp"
#include "dplan/features/feature_sample.hpp"

namespace dplan::features {

/// Builds one sample. Throws dplan::ConfigError for an invalid config and dplan::Error when the
/// input does not match it (an agent's past is not time_len frames long, a future that is
/// neither empty nor future_len frames, non-finite ego state).
FeatureSample build_features(const FeatureInput& in, const FeatureConfig& cfg);

}  // namespace dplan::features

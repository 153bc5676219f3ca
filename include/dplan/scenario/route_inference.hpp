// Derives a route from the logged ego motion when the source gives none (Waymo, nuScenes):
// the chain of lanes the ego drives, extended along successors beyond the end of the log.
//
//   RouteInferenceOptions opt;            // horizon_s = 8: cover 8 s of driving past the log
//   RouteInference r = infer_route(map, ego, opt);
//   scenario.route = r.route;
#pragma once

#include <string>
#include <vector>

#include "dplan/scenario/agents.hpp"
#include "dplan/scenario/map.hpp"
#include "dplan/scenario/scenario.hpp"

namespace dplan::scenario {

struct RouteInferenceOptions {
  double horizon_s = 8.0;             ///< extend the route by this much driving past the log
  double min_extension_m = 30.0;      ///< ... but at least this far
  double max_heading_diff_rad = 1.0;  ///< lane direction vs ego heading when matching
  double max_match_distance_m = 4.0;  ///< off-lane tolerance when no lane contains the ego
};

struct RouteInference {
  Route route;
  std::size_t matched_steps = 0;  ///< valid ego steps on a route lane
  std::size_t valid_steps = 0;
  double extension_m = 0.0;        ///< route length past the ego's last position
  std::vector<std::string> notes;  ///< e.g. "map ends 12 m past the log"
};

RouteInference infer_route(const Map& map, const EgoTrack& ego,
                           const RouteInferenceOptions& options);

}  // namespace dplan::scenario

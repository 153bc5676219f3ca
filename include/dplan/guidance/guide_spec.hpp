// `--guide` specs: one energy with its weight and parameters, as the CLI and configs write it:
//
//   collision:1.0                         name, weight
//   speed:0.5,v_low=10,v_high=14          name, weight, parameters
//   comfort                               weight 1, defaults
//   drivable,omega_d=2,t_max=0.5,mode=x0  per-energy diffusion-time window and mode
//
//   GuideSpec s = parse_guide_spec("speed:0.5,v_low=10,v_high=14");
//   std::unique_ptr<Energy> e = make_energy(s);   // throws ConfigError naming a bad key
#pragma once

#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "dplan/guidance/energy.hpp"

namespace dplan::guidance {

/// How the gradient of the energy reaches x_t.
enum class GuidanceMode {
  kThroughNetwork,   ///< "network": d E(x0_hat(x_t)) / d x_t through the DiT (posterior sampling)
  kStraightThrough,  ///< "x0": d E / d x0_hat, the network's Jacobian taken as the identity
};
const char* to_string(GuidanceMode mode);
/// "network" or "x0" (also "dps", "straight-through"); throws ConfigError(origin, field, ...).
GuidanceMode parse_mode(const std::string& text, const std::string& origin,
                        const std::string& field);

struct GuideSpec {
  std::string text;  ///< as given (for messages)
  std::string name;  ///< one of energy_names()
  double weight = 1.0;
  std::map<std::string, double> params;  ///< energy parameters (validated by make_energy)
  std::optional<double> t_min;           ///< active for t_min < t <= t_max
  std::optional<double> t_max;
  std::optional<GuidanceMode> mode;
};

/// "collision", "collision-official", "speed", "comfort", "drivable".
const std::vector<std::string>& energy_names();
/// The parameter keys `name` takes (besides weight, t_min, t_max, mode).
std::vector<std::string> energy_keys(const std::string& name);

/// Parses `name[:weight][,key=value]*`. Throws dplan::ConfigError with the origin
/// "--guide '<text>'" and the bad field (the name, the weight or the key) on an unknown energy,
/// an unknown key, a repeated key, a value that is not a finite number, an empty item.
GuideSpec parse_guide_spec(const std::string& text);

/// The energy of a spec with its parameters; ConfigError on a bad value (e.g. v_low > v_high).
std::unique_ptr<Energy> make_energy(const GuideSpec& spec);

}  // namespace dplan::guidance

#include "dplan/planners/pdm/idm_policy.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "dplan/core/error.hpp"

namespace dplan::planners::pdm {

void IdmPolicyConfig::validate() const {
  if (speed_limit_fractions.empty())
    throw ConfigError("pdm idm", "speed_limit_fractions", "must not be empty");
  for (double f : speed_limit_fractions) {
    if (!(f > 0.0))
      throw ConfigError("pdm idm", "speed_limit_fractions", "every fraction must be > 0");
  }
  if (!(fallback_target_velocity_mps > 0.0)) {
    throw ConfigError("pdm idm", "fallback_target_velocity_mps", "must be > 0");
  }
  if (!(min_gap_to_lead_agent_m > 0.0))
    throw ConfigError("pdm idm", "min_gap_to_lead_agent_m", "must be > 0");
  if (!(headway_time_s >= 0.0)) throw ConfigError("pdm idm", "headway_time_s", "must be >= 0");
  if (!(accel_max_mps2 > 0.0)) throw ConfigError("pdm idm", "accel_max_mps2", "must be > 0");
  if (!(decel_max_mps2 > 0.0)) throw ConfigError("pdm idm", "decel_max_mps2", "must be > 0");
  if (!(acceleration_exponent > 0.0))
    throw ConfigError("pdm idm", "acceleration_exponent", "must be > 0");
}

std::string IdmPolicyConfig::to_string() const {
  std::ostringstream s;
  s << "IdmPolicyConfig(speed_limit_fractions=[";
  for (std::size_t i = 0; i < speed_limit_fractions.size(); ++i)
    s << (i ? ", " : "") << speed_limit_fractions[i];
  s << "], fallback_target_velocity_mps=" << fallback_target_velocity_mps
    << ", min_gap_to_lead_agent_m=" << min_gap_to_lead_agent_m
    << ", headway_time_s=" << headway_time_s << ", accel_max_mps2=" << accel_max_mps2
    << ", decel_max_mps2=" << decel_max_mps2 << ", acceleration_exponent=" << acceleration_exponent
    << ")";
  return s.str();
}

BatchIdmPolicy::BatchIdmPolicy(IdmPolicyConfig config) : config_(std::move(config)) {
  config_.validate();
  target_velocities_.assign(config_.speed_limit_fractions.size(), 0.0);
}

void BatchIdmPolicy::update(std::optional<double> speed_limit_mps) {
  const bool has_limit = speed_limit_mps.has_value() && *speed_limit_mps > 0.0;
  const double base = has_limit ? *speed_limit_mps : config_.fallback_target_velocity_mps;
  for (std::size_t i = 0; i < target_velocities_.size(); ++i) {
    target_velocities_[i] = config_.speed_limit_fractions[i] * base;
  }
}

double BatchIdmPolicy::max_target_velocity() const {
  return *std::max_element(target_velocities_.begin(), target_velocities_.end());
}

double BatchIdmPolicy::acceleration(const IdmState& state, const LeadState& lead,
                                    std::size_t policy) const {
  const double v = state.velocity;
  const double s0 = config_.min_gap_to_lead_agent_m;
  const double a = config_.accel_max_mps2;
  const double b = config_.decel_max_mps2;
  const double s_star =
      s0 + v * config_.headway_time_s + (v * (v - lead.velocity)) / (2.0 * std::sqrt(a * b));
  const double s_alpha = std::max(lead.progress - state.progress - lead.length_rear, s0);
  const double ratio = s_star / s_alpha;
  const double dv =
      a * (1.0 - std::pow(v / target_velocities_.at(policy), config_.acceleration_exponent) -
           ratio * ratio);
  return std::clamp(dv, -b, a);
}

IdmState BatchIdmPolicy::propagate(const IdmState& state, const LeadState& lead, std::size_t policy,
                                   double dt) const {
  const double dv = acceleration(state, lead, policy);
  return {state.progress + dt * state.velocity, state.velocity + dt * dv};
}

}  // namespace dplan::planners::pdm

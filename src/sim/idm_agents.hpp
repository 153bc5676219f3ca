// nuPlan's reactive IDM agents (private to dplan_sim; spec section 2.5).
#pragma once

#include <memory>

#include "dplan/sim/observation.hpp"

namespace dplan::sim {

std::unique_ptr<Observation> make_idm_agents_observation(const scenario::Scenario& scenario,
                                                         std::size_t start_step,
                                                         const IdmAgentsConfig& cfg);

}  // namespace dplan::sim

#include <fmt/format.h>
#include <torch/torch.h>

#include <cmath>

#include "dplan/core/error.hpp"
#include "dplan/guidance/drivable_sdf.hpp"
#include "dplan/guidance/energies.hpp"
#include "guidance/detail/boxes.hpp"

namespace dplan::guidance {

void DrivableConfig::validate() const {
  if (!(std::isfinite(omega_d) && omega_d > 0.0))
    throw ConfigError("drivable", "omega_d", "must be > 0");
  if (!(std::isfinite(cap) && cap > 0.0 && cap <= 50.0))
    throw ConfigError("drivable", "cap", "must be in (0, 50]");
  ego.validate("drivable");
  grid.validate();
}

DrivableEnergy::DrivableEnergy(DrivableConfig config) : config_(config) { config_.validate(); }

std::string DrivableEnergy::to_string() const {
  return fmt::format("drivable(omega_d={} /m, cap={}, grid {}x{} at {} m)", config_.omega_d,
                     config_.cap, config_.grid.width, config_.grid.height,
                     config_.grid.resolution_m);
}

torch::Tensor DrivableEnergy::corner_distances(const EnergyInput& in) const {
  const auto& ego = in.ego;  // [R, T, 4]
  auto u = detail::unit(ego.slice(-1, 2, 4));
  auto centre = ego.slice(-1, 0, 2) + config_.ego.rear_axle_to_center_m * u;
  auto ones = torch::ones({ego.size(0), ego.size(1)}, ego.options());
  auto corners = detail::box_corners(centre, u, ones * config_.ego.length_m,
                                     ones * config_.ego.width_m);  // [R, T, 4, 2]
  auto d = sdf_lookup(in.scene->sdf, in.scene->grid, corners.reshape({ego.size(0), -1, 2}));
  return d.view({ego.size(0), ego.size(1), 4});
}

torch::Tensor DrivableEnergy::evaluate(const EnergyInput& in) const {
  auto d = corner_distances(in).flatten(1);  // [R, T*4]
  auto outside = (d > 0).to(d.dtype());
  auto p = psi_bounded(config_.omega_d * torch::relu(d), config_.cap);
  return (p * outside).sum(1) / outside.sum(1).clamp_min(1.0);
}

}  // namespace dplan::guidance

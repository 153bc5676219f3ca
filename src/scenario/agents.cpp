#include "dplan/scenario/agents.hpp"

#include <cmath>

#include "dplan/core/error.hpp"

namespace dplan::scenario {

const char* to_string(AgentCategory c) {
  switch (c) {
    case AgentCategory::kVehicle:
      return "vehicle";
    case AgentCategory::kPedestrian:
      return "pedestrian";
    case AgentCategory::kBicycle:
      return "bicycle";
    case AgentCategory::kTrafficCone:
      return "traffic_cone";
    case AgentCategory::kBarrier:
      return "barrier";
    case AgentCategory::kConstructionSign:
      return "czone_sign";
    case AgentCategory::kGenericObject:
      return "generic_object";
  }
  return "?";
}

std::optional<AgentCategory> parse_agent_category(const std::string& name) {
  for (int i = 0; i <= static_cast<int>(AgentCategory::kGenericObject); ++i) {
    const auto c = static_cast<AgentCategory>(i);
    if (name == to_string(c)) return c;
  }
  return std::nullopt;
}

bool is_static(AgentCategory c) {
  return c == AgentCategory::kTrafficCone || c == AgentCategory::kBarrier ||
         c == AgentCategory::kConstructionSign || c == AgentCategory::kGenericObject;
}

double AgentState::speed() const { return std::hypot(vx, vy); }
double EgoState::speed() const { return std::hypot(v_lon, v_lat); }

std::size_t Track::valid_count() const {
  std::size_t n = 0;
  for (const auto& s : states) n += s.valid ? 1 : 0;
  return n;
}

void VehicleParameters::validate() const {
  auto positive = [this](double v, const char* field) {
    if (!(v > 0.0) || !std::isfinite(v)) {
      throw Error("vehicle '" + name + "': " + field + " must be a positive number");
    }
  };
  positive(width_m, "width_m");
  positive(length_m, "length_m");
  positive(height_m, "height_m");
  positive(wheelbase_m, "wheelbase_m");
  positive(rear_axle_to_front_m, "rear_axle_to_front_m");
  if (!(rear_axle_to_rear_m >= 0.0)) throw Error("vehicle '" + name + "': rear_axle_to_rear_m < 0");
  if (std::abs(rear_axle_to_front_m + rear_axle_to_rear_m - length_m) > 1e-3) {
    throw Error("vehicle '" + name + "': rear_axle_to_front_m + rear_axle_to_rear_m != length_m");
  }
}

VehicleParameters VehicleParameters::pacifica() { return {}; }

VehicleParameters VehicleParameters::delivery_vehicle() {
  VehicleParameters v;
  v.name = "delivery";
  v.width_m = 1.03;
  v.length_m = 2.34;
  v.height_m = 1.60;
  v.wheelbase_m = 1.20;
  // Axles centred in the body: overhangs of (2.34 - 1.20) / 2 = 0.57 m each.
  v.rear_axle_to_rear_m = 0.57;
  v.rear_axle_to_front_m = 2.34 - 0.57;
  v.cog_from_rear_axle_m = 0.60;
  return v;
}

geometry::Pose2 EgoTrack::center(std::size_t step) const {
  const EgoState& s = states.at(step);
  return s.rear_axle().advanced(vehicle.rear_axle_to_center_m());
}

geometry::OrientedBox EgoTrack::box(std::size_t step) const {
  return {center(step), vehicle.length_m, vehicle.width_m};
}

}  // namespace dplan::scenario

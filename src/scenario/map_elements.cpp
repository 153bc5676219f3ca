#include "dplan/scenario/map_elements.hpp"

namespace dplan::scenario {

const char* to_string(LaneType t) {
  switch (t) {
    case LaneType::kUndefined:
      return "undefined";
    case LaneType::kSurfaceStreet:
      return "surface_street";
    case LaneType::kFreeway:
      return "freeway";
    case LaneType::kBikeLane:
      return "bike_lane";
  }
  return "?";
}

const char* to_string(StopLineType t) {
  switch (t) {
    case StopLineType::kPedCrossing:
      return "ped_crossing";
    case StopLineType::kStopSign:
      return "stop_sign";
    case StopLineType::kTrafficLight:
      return "traffic_light";
    case StopLineType::kTurnStop:
      return "turn_stop";
    case StopLineType::kYield:
      return "yield";
    case StopLineType::kUnknown:
      return "unknown";
  }
  return "?";
}

const char* to_string(IntersectionType t) {
  switch (t) {
    case IntersectionType::kDefault:
      return "default";
    case IntersectionType::kTrafficLight:
      return "traffic_light";
    case IntersectionType::kStopSign:
      return "stop_sign";
    case IntersectionType::kLaneBranch:
      return "lane_branch";
    case IntersectionType::kLaneMerge:
      return "lane_merge";
    case IntersectionType::kPassThrough:
      return "pass_through";
  }
  return "?";
}

const char* to_string(RoadLineType t) {
  switch (t) {
    case RoadLineType::kUnknown:
      return "unknown";
    case RoadLineType::kRoadEdge:
      return "road_edge";
    case RoadLineType::kMedian:
      return "median";
    case RoadLineType::kSolidWhite:
      return "solid_white";
    case RoadLineType::kBrokenWhite:
      return "broken_white";
    case RoadLineType::kSolidYellow:
      return "solid_yellow";
    case RoadLineType::kBrokenYellow:
      return "broken_yellow";
    case RoadLineType::kDoubleYellow:
      return "double_yellow";
  }
  return "?";
}

}  // namespace dplan::scenario

#include "world/detail/recorder.hpp"

#include <libsumo/libsumo.h>

#include <cmath>
#include <ctime>
#include <deque>
#include <limits>
#include <unordered_map>
#include <unordered_set>

#include "dplan/geometry/vec2.hpp"

namespace dplan::world::detail {

namespace {

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

double sumo_heading(double angle_deg) {
  // SUMO: degrees clockwise from north. dplan: radians counter-clockwise from +x (east).
  return geometry::wrap_angle((90.0 - angle_deg) * kDegToRad);
}

struct Live {
  int object = -1;             // recorded object, -1 during warm-up
  std::deque<Vec2> trace;      // front positions, oldest first
  double trace_length = 0.0;   // arc length of the trace
  double first_heading = 0.0;  // SUMO heading when first seen (extrapolates the trace)
  int last_lane = -1;
  double last_lane_dir = std::numeric_limits<double>::quiet_NaN();  // at the front, last step
  bool has_rear = false;
  Vec2 rear;    // rear axle (tractrix model), vehicles up to kMaxRigidLength
  Vec2 middle;  // the point of the front's trace half a length back: the box centre
};

// Vehicles up to this length are rigid bodies whose rear axle trails the front (a kinematic
// bicycle: no side slip at the rear axle); longer ones (articulated trucks, long buses) bend
// along the lane like SUMO draws them, so they get the box along their front trace.
constexpr double kMaxRigidLength = 7.5;
// Rear overhang as a fraction of the length (nuPlan's Pacifica).
constexpr double kRearOverhang = 1.127 / 5.176;

// The point `length` behind the front along the front's trace (the SUMO back position).
Vec2 back_point(const Live& v, double length) {
  double left = length;
  for (std::size_t i = v.trace.size(); i-- > 1;) {
    const Vec2 a = v.trace[i], b = v.trace[i - 1];
    const double d = geometry::distance(a, b);
    if (d >= left) return a + (b - a) * (left / d);
    left -= d;
  }
  const Vec2 start = v.trace.front();
  return start - geometry::unit_from_angle(v.first_heading) * left;
}

void push_front_position(Live& v, const Vec2& p, double length) {
  if (!v.trace.empty()) {
    const double d = geometry::distance(v.trace.back(), p);
    if (d < 1e-3) return;
    v.trace_length += d;
  }
  v.trace.push_back(p);
  while (v.trace.size() > 2) {
    const double first = geometry::distance(v.trace[0], v.trace[1]);
    if (v.trace_length - first < length + 1.0) break;
    v.trace_length -= first;
    v.trace.pop_front();
  }
}

// Direction of a lane's shape at a SUMO lane position (SUMO's reported angle is not set yet in
// the step a vehicle is inserted).
double lane_heading(const RoadNetwork& net, int lane, double pos, double fallback) {
  if (lane < 0) return fallback;
  const auto& shape = net.lanes[lane].shape;
  if (shape.size() < 2) return fallback;
  double total = 0.0;
  for (std::size_t i = 1; i < shape.size(); ++i)
    total += geometry::distance(shape[i - 1], shape[i]);
  const double len = net.lanes[lane].length_m;
  double s = len > 0.0 ? pos * total / len : pos;
  for (std::size_t i = 1; i < shape.size(); ++i) {
    const double d = geometry::distance(shape[i - 1], shape[i]);
    if (s <= d || i + 1 == shape.size()) return (shape[i] - shape[i - 1]).angle();
    s -= d;
  }
  return fallback;
}

// SUMO's lane changes move a vehicle sideways at a fixed rate (lane width over
// --lanechange.duration), also when it barely moves forward or stands. Sideways motion (across
// the lane's direction at the front, averaged over the step) beyond kMaxSlip times the forward
// motion is taken as a rigid sideways shift of the whole vehicle (its trace and axle move with
// the front), not as a turn of its path: a front trace that turns sideways would drag the box
// forwards and around while the car stands. Returns whether it slid.
constexpr double kMaxSlip = 0.3;
bool slide_sideways(Live& v, const Vec2& front, double lane_dir) {
  const double before = v.last_lane_dir;
  v.last_lane_dir = lane_dir;
  if (v.trace.empty() || std::isnan(lane_dir) || std::isnan(before)) return false;
  const Vec2 along =
      (geometry::unit_from_angle(before) + geometry::unit_from_angle(lane_dir)).normalized();
  if (along.norm() < 0.5) return false;
  const Vec2 left = along.left_normal();
  const Vec2 delta = front - v.trace.back();
  const double lon = std::max(0.0, delta.dot(along)), lat = delta.dot(left);
  const double excess = std::abs(lat) - kMaxSlip * lon;
  if (excess <= 1e-3) return false;
  const Vec2 shift = left * std::copysign(excess, lat);
  for (Vec2& p : v.trace) p = p + shift;
  v.rear = v.rear + shift;
  v.middle = v.middle + shift;
  return true;
}

double cpu_seconds() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }

// record_simulation's steps: what SUMO reports after each simulation step, into `rec`.
struct StepRecorder {
  const RoadNetwork& net;
  Demand& demand;
  Recording& rec;
  std::unordered_map<std::string, Live> live;
  std::unordered_map<std::string, int> person_object;

  StepRecorder(const RoadNetwork& network, Demand& d, Recording& out)
      : net(network), demand(d), rec(out) {}

  // Teleported vehicles are marked and forgotten (a reappearance is a new vehicle), arrived ones
  // forgotten; returns the vehicles colliding now.
  std::unordered_set<std::string> departures_and_collisions(bool recording) {
    for (const auto& id : libsumo::Simulation::getStartingTeleportIDList()) {
      auto it = live.find(id);
      if (it != live.end()) {
        if (it->second.object >= 0) rec.objects[it->second.object].teleported = true;
        live.erase(it);
      }
      if (recording) ++rec.teleports;
    }
    for (const auto& id : libsumo::Simulation::getArrivedIDList()) live.erase(id);
    std::unordered_set<std::string> colliding;
    if (libsumo::Simulation::getCollidingVehiclesNumber() > 0) {
      for (const auto& id : libsumo::Simulation::getCollidingVehiclesIDList()) colliding.insert(id);
      if (recording) rec.collisions += static_cast<int>(colliding.size());
    }
    return colliding;
  }

  // The rear axle is dragged along by the middle of the vehicle, which SUMO's front has passed
  // half a length earlier (a tractrix): it moves along the heading. It is tracked from the
  // vehicle's insertion, warm-up included: started from a later heading, it could begin ahead
  // of the middle and be pushed backwards.
  static void drag_rear_axle(Live& v, double length) {
    const Vec2 middle = back_point(v, 0.5 * length);
    const double d = (0.5 - kRearOverhang) * length;
    if (!v.has_rear) {
      v.rear = middle - geometry::unit_from_angle(v.first_heading) * d;
      v.has_rear = true;
    } else {
      const Vec2 to_middle = middle - v.rear;
      if (to_middle.norm() > 1e-6) v.rear = middle - to_middle * (d / to_middle.norm());
    }
    v.middle = middle;
  }

  // The object of a vehicle first seen while recording.
  ObjectTrack vehicle_object(const std::string& id, double length, int rs) const {
    ObjectTrack o;
    o.sumo_id = id;
    o.type = demand.type_index(libsumo::Vehicle::getTypeID(id));
    const std::string kind = o.type >= 0 ? demand.types()[o.type].kind : "car";
    o.category =
        kind == "bicycle" ? scenario::AgentCategory::kBicycle : scenario::AgentCategory::kVehicle;
    o.pickup = demand.has_pickup(id);
    o.length_m = length;
    o.width_m = libsumo::Vehicle::getWidth(id);
    o.height_m = libsumo::Vehicle::getHeight(id);
    o.first = rs;
    for (const auto& e : libsumo::Vehicle::getRoute(id)) o.route.push_back(net.edge(e));
    return o;
  }

  // One recorded step of a vehicle: its box centre and heading (rigid vehicles from the rear
  // axle to the middle, long ones along the chord of their trace), speed, flags and lane.
  void record_vehicle(ObjectTrack& o, Live& v, const std::string& id, const Vec2& front,
                      double length, int lane, bool slid,
                      const std::unordered_set<std::string>& colliding) const {
    double heading = 0.0;
    Vec2 c;
    if (length <= kMaxRigidLength) {
      heading = (v.middle - v.rear).angle();
      c = v.middle;
    } else {
      const Vec2 back = back_point(v, length);
      const Vec2 chord = front - back;
      heading = chord.norm() > 0.5 * length ? chord.angle()
                                            : sumo_heading(libsumo::Vehicle::getAngle(id));
      c = chord.norm() > 0.5 * length ? (front + back) * 0.5
                                      : front - geometry::unit_from_angle(heading) * (0.5 * length);
    }
    o.x.push_back(static_cast<float>(c.x));
    o.y.push_back(static_cast<float>(c.y));
    o.heading.push_back(static_cast<float>(heading));
    o.speed.push_back(static_cast<float>(libsumo::Vehicle::getSpeed(id)));
    o.accel.push_back(static_cast<float>(libsumo::Vehicle::getAcceleration(id)));
    std::uint8_t flags = 0;
    if (o.pickup && (libsumo::Vehicle::getStopState(id) & 1) != 0) flags |= kFlagStopped;
    if (colliding.count(id) != 0) {
      flags |= kFlagColliding;
      o.collided = true;
    }
    if (slid) flags |= kFlagSlide;
    if (lane >= 0 && v.last_lane >= 0 && lane != v.last_lane && !net.lanes[lane].internal &&
        net.lanes[lane].edge == net.lanes[v.last_lane].edge)
      flags |= kFlagLaneChange;
    v.last_lane = lane;
    o.lane.push_back(lane);
    o.flags.push_back(flags);
    o.route_index.push_back(static_cast<std::int16_t>(libsumo::Vehicle::getRouteIndex(id)));
    o.leader.push_back(-1);
    o.leader_gap.push_back(0.0f);
  }

  // Every vehicle of this step (tracked through warm-up, recorded after it).
  void vehicles(const std::vector<std::string>& ids, bool recording, int rs,
                const std::unordered_set<std::string>& colliding) {
    for (const auto& id : ids) {
      const libsumo::TraCIPosition pos = libsumo::Vehicle::getPosition(id);
      const Vec2 front{pos.x, pos.y};
      auto [it, inserted] = live.try_emplace(id);
      Live& v = it->second;
      const int lane = net.lane(libsumo::Vehicle::getLaneID(id));
      const double lane_dir = lane_heading(net, lane, libsumo::Vehicle::getLanePosition(id),
                                           std::numeric_limits<double>::quiet_NaN());
      if (inserted) {
        v.first_heading =
            std::isnan(lane_dir) ? sumo_heading(libsumo::Vehicle::getAngle(id)) : lane_dir;
      }
      const double length = libsumo::Vehicle::getLength(id);
      const bool slid = slide_sideways(v, front, lane_dir);
      push_front_position(v, front, length);
      if (length <= kMaxRigidLength) drag_rear_axle(v, length);
      if (!recording) continue;
      if (v.object < 0) {
        v.object = static_cast<int>(rec.objects.size());
        rec.objects.push_back(vehicle_object(id, length, rs));
      }
      record_vehicle(rec.objects[v.object], v, id, front, length, lane, slid, colliding);
    }
  }

  // Leaders, once every vehicle of this step has its object.
  void leaders(const std::vector<std::string>& ids) {
    for (const auto& id : ids) {
      const Live& v = live.at(id);
      const auto [leader, gap] = libsumo::Vehicle::getLeader(id, 60.0);
      if (leader.empty()) continue;
      auto lt = live.find(leader);
      if (lt == live.end() || lt->second.object < 0) continue;
      rec.objects[v.object].leader.back() = lt->second.object;
      rec.objects[v.object].leader_gap.back() = static_cast<float>(gap);
    }
  }

  void persons(int rs) {
    for (const auto& id : libsumo::Person::getIDList()) {
      auto [it, inserted] = person_object.try_emplace(id, -1);
      if (it->second < 0) {
        ObjectTrack o;
        o.sumo_id = id;
        o.person = true;
        o.category = scenario::AgentCategory::kPedestrian;
        o.type = demand.type_index(libsumo::Person::getTypeID(id));
        const auto& t = o.type >= 0 ? demand.types()[o.type] : demand.types().back();
        o.length_m = t.length_m;
        o.width_m = t.width_m;
        o.height_m = t.height_m;
        o.first = rs;
        it->second = static_cast<int>(rec.objects.size());
        rec.objects.push_back(std::move(o));
      }
      ObjectTrack& o = rec.objects[it->second];
      if (o.last() != rs - 1) continue;  // a gap (should not happen): keep the first part
      const libsumo::TraCIPosition pos = libsumo::Person::getPosition(id);
      o.x.push_back(static_cast<float>(pos.x));
      o.y.push_back(static_cast<float>(pos.y));
      o.heading.push_back(static_cast<float>(sumo_heading(libsumo::Person::getAngle(id))));
      o.speed.push_back(static_cast<float>(libsumo::Person::getSpeed(id)));
      o.accel.push_back(0.0f);
      o.lane.push_back(net.lane(libsumo::Person::getLaneID(id)));
      o.leader.push_back(-1);
      o.leader_gap.push_back(0.0f);
      o.flags.push_back(0);
      o.route_index.push_back(0);
    }
  }
};

}  // namespace

Recording record_simulation(const RoadNetwork& net, Demand& demand, const SimulationConfig& cfg) {
  Recording rec;
  rec.dt_s = cfg.step_s;
  const double t_cpu0 = cpu_seconds();
  int offset = 0;
  for (const auto& t : net.tls) {
    rec.signal_offset.push_back(offset);
    offset += static_cast<int>(libsumo::TrafficLight::getRedYellowGreenState(t).size());
  }
  const int per_second = std::max(1, static_cast<int>(std::lround(1.0 / cfg.step_s)));
  const int warm = static_cast<int>(std::lround(cfg.warmup_s / cfg.step_s));
  const int total = warm + static_cast<int>(std::lround(cfg.record_s / cfg.step_s));
  StepRecorder step(net, demand, rec);
  rec.steps = total - warm;
  rec.signal_states.reserve(static_cast<std::size_t>(rec.steps));

  for (int k = 0; k < total; ++k) {
    if (k % per_second == 0) demand.tick(libsumo::Simulation::getTime());
    libsumo::Simulation::step();
    const bool recording = k >= warm;
    const int rs = k - warm;
    if (recording && rs == 0) rec.start_time_s = libsumo::Simulation::getTime();
    const std::unordered_set<std::string> colliding = step.departures_and_collisions(recording);
    const std::vector<std::string> ids = libsumo::Vehicle::getIDList();
    step.vehicles(ids, recording, rs, colliding);
    if (recording) {
      step.leaders(ids);
      step.persons(rs);
      std::string states;
      for (const auto& t : net.tls) states += libsumo::TrafficLight::getRedYellowGreenState(t);
      rec.signal_states.push_back(std::move(states));
    }
  }
  rec.sim_cpu_s = cpu_seconds() - t_cpu0;
  return rec;
}

}  // namespace dplan::world::detail

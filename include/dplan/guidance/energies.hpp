// The guidance energies of the paper's Appendix plus the official released collision function.
// Each takes a plain config struct (units in the names) and is an Energy (energy.hpp).
//
//   CollisionEnergy collision(CollisionConfig{});            // r = 1.5 m
//   SpeedEnergy speed(SpeedConfig{10.0, 14.0});              // band [10, 14] m/s
//   ComfortEnergy comfort(ComfortConfig{});                  // nuPlan's jerk / lat-accel bounds
//   DrivableEnergy drivable(DrivableConfig{});               // needs GuidanceScene::sdf
//   OfficialCollisionEnergy official(OfficialCollisionConfig{});
#pragma once

#include <string>

#include "dplan/guidance/energy.hpp"

namespace dplan::guidance {

/// The ego footprint (the Pacifica of nuPlan by default); the plan gives the rear axle.
struct EgoShape {
  double length_m = 5.176;
  double width_m = 2.297;
  double rear_axle_to_center_m = 1.461;  ///< length / 2 - rear overhang (1.127 m)

  void validate(const std::string& origin) const;
};

// ---------------------------------------------------------------------------------------------
/// Collision (paper, Appendix): D = signed distance between the ego box and each predicted
/// neighbour box at each step (minus the overlap depth when they intersect, the nearest-point
/// distance otherwise); x = max(1 - D / r, 0); E = mean of Psi(x) over the overlapping pairs
/// (D < 0) + mean of Psi(x) over the nearby ones (0 <= D < r), each mean over its own count.
struct CollisionConfig {
  double r_m = 1.5;          ///< collision-sensitive distance r
  double inflation_m = 0.0;  ///< added to every box's length and width
  EgoShape ego;

  void validate() const;
};

class CollisionEnergy final : public Energy {
 public:
  explicit CollisionEnergy(CollisionConfig config);
  std::string name() const override { return "collision"; }
  std::string to_string() const override;
  bool needs_neighbors() const override { return true; }
  const CollisionConfig& config() const { return config_; }

  /// [R, N, T] signed distances (metres) of the ego boxes to the neighbour boxes; +inf for
  /// invalid neighbours.
  torch::Tensor signed_distances(const EnergyInput& input) const;

 private:
  torch::Tensor evaluate(const EnergyInput& input) const override;
  CollisionConfig config_;
};

// ---------------------------------------------------------------------------------------------
/// Target speed. The paper's energy (profile off): v = the plan's mean speed (the progress of
/// each step along the plan's heading, from the current pose, over T * dt);
/// E = max(v - v_high, 0)^2 + max(v_low - v, 0)^2 (m/s)^2, zero inside the band.
/// The speed profile (on, the default): the same excess, squared and averaged, of every step's
/// speed v_i (its progress along its heading / dt) over a band [lo_i, hi_i] that opens from the
/// ego's current speed v0 (scene ego_motion; without it the band itself) towards
/// [v_low, v_high] as fast as a ramp of acceleration `accel` and jerk `jerk` allows, keeping
/// its width w = v_high - v_low: below the band lo_i = min(v_low, v0 + g(t_i)), hi_i = lo_i + w;
/// above it hi_i = max(v_high, v0 - g(t_i)), lo_i = hi_i - w; g the ramp's speed change.
/// The mean alone can be met by one long first step and a slow rest (measured: 42-91 m in the
/// first 0.1 s, docs/guidance.md); every step's speed cannot. The profile's energy moves the
/// plan along its Gauss-Newton step (gauss_newton_step, EnergyInput::newton_metric).
struct SpeedConfig {
  double v_low_mps = 10.0;
  double v_high_mps = 14.0;
  double dt_s = 0.1;
  bool profile = true;
  double accel_mps2 = 1.5;     ///< the ramp from the current speed (profile)
  double jerk_mps3 = 3.0;      ///< (profile)
  bool use_ego_motion = true;  ///< ramp from the ego's current speed (profile)

  void validate() const;
};

class SpeedEnergy final : public Energy {
 public:
  explicit SpeedEnergy(SpeedConfig config);
  std::string name() const override { return "speed"; }
  std::string to_string() const override;
  bool acceleration_space() const override { return !config_.profile; }
  const SpeedConfig& config() const { return config_; }

  /// [R] mean (longitudinal) speed of each plan row, m/s.
  static torch::Tensor mean_speed(const torch::Tensor& ego, double dt_s);
  /// [R, T] each step's progress along the heading of its end point / dt, from the current
  /// pose, m/s.
  static torch::Tensor step_speeds(const torch::Tensor& ego, double dt_s);

  struct Band {
    torch::Tensor low, high;  ///< [R, T] m/s
  };
  /// The profile's band for R plans of T steps (options: the tensors'), from the ego's current
  /// motion `motion` [R, 4] (vx, vy, ax, ay, ego frame) when given and used.
  Band band(std::int64_t rows, std::int64_t steps, const torch::Tensor& motion,
            const torch::TensorOptions& options) const;

  /// [R, T, 2] the profile's Gauss-Newton step of the plan's positions (headings and the
  /// current pose held): every step's speed onto its band where it is outside, the others
  /// held. Zero where the profile is inside its band.
  torch::Tensor gauss_newton_step(const torch::Tensor& ego, const torch::Tensor& motion = {}) const;

 private:
  torch::Tensor evaluate(const EnergyInput& input) const override;
  SpeedConfig config_;
};

// ---------------------------------------------------------------------------------------------
/// Comfort: the longitudinal jerk, the lateral and the longitudinal acceleration of the plan
/// (current pose first, or the two points the ego's motion implies before it), from finite
/// differences: accelerations the central second differences / dt^2 projected on each point's
/// heading and normal, the jerk their forward differences / dt. Not the Savitzky-Golay filters
/// of nuPlan's metrics: guidance's step hid in the oscillations they barely see (docs/
/// guidance.md). E = mean over steps of max(|j_lon| - j_max, 0)^2 + lat_weight * mean of
/// max(|a_lat| - a_lat_max, 0)^2 + lon_accel_weight * mean of the excess of a_lon over
/// [a_lon_min, a_lon_max], squared. Only the excess over each bound counts.
struct ComfortConfig {
  double j_max_mps3 = 4.13;       ///< nuPlan's max_abs_lon_jerk
  double a_lat_max_mps2 = 4.89;   ///< nuPlan's max_abs_lat_accel
  double lat_weight = 1.0;        ///< weight of the lateral term (0: jerk only)
  double a_lon_min_mps2 = -4.05;  ///< nuPlan's min_lon_accel
  double a_lon_max_mps2 = 2.40;   ///< nuPlan's max_lon_accel
  double lon_accel_weight = 1.0;  ///< weight of the longitudinal acceleration term (0: off)
  /// Judge the plan's start against the ego's current velocity and acceleration (scene
  /// ego_motion, when the scene has it) instead of the current pose alone. Measured on the tiny
  /// world's bench14 (docs/guidance.md): on, the driven comfort nearly reaches PDM-Closed's
  /// (comfortable 0.55 -> 0.88); off, the CLS gains most (48.72 -> 53.88) but the driven comfort
  /// does not improve.
  bool use_ego_motion = true;
  double dt_s = 0.1;

  void validate() const;
};

class ComfortEnergy final : public Energy {
 public:
  explicit ComfortEnergy(ComfortConfig config);
  std::string name() const override { return "comfort"; }
  std::string to_string() const override;
  const ComfortConfig& config() const { return config_; }

  struct Signals {
    torch::Tensor lon_jerk;   ///< [R, T + 1] m/s^3
    torch::Tensor lat_accel;  ///< [R, T + 1] m/s^2
    torch::Tensor lon_accel;  ///< [R, T + 1] m/s^2
  };
  /// The signals the energy bounds, for the current pose and the T plan poses ([R, T + 1]);
  /// with the ego's current motion `motion` [R, 4] (vx, vy, ax, ay, ego frame) also for the two
  /// points before it that this motion implies ([R, T + 3]), so that the plan's start is judged
  /// against how the ego moves now.
  Signals signals(const torch::Tensor& ego, const torch::Tensor& motion = {}) const;

  /// [R, T, 2] the Gauss-Newton step of the plan's positions, metres (headings and the current
  /// pose held): the signals are linear in the positions for fixed headings, and the step is
  /// the least-squares solution that puts every signal now beyond its bound onto it while
  /// holding the others where they are (weight 0.3). Zero where the plan is comfortable.
  /// Guidance moves the plan along it (see EnergyInput::newton_metric): the energy's own
  /// gradient is the excess differentiated three times, so stiff that any fixed gradient step
  /// large enough to matter diverges (measured: comfort energy 28 -> 45 at weight 0.1).
  torch::Tensor gauss_newton_step(const torch::Tensor& ego, const torch::Tensor& motion = {}) const;

 private:
  struct Operators {
    torch::Tensor xy, u, nrm;         ///< [R, n, 2] positions, heading unit vectors, normals
    torch::Tensor accel;              ///< [n, n] central second differences / dt^2
    torch::Tensor jerk_of_lon_accel;  ///< [n, n] forward first differences / dt
    std::int64_t held = 1;            ///< leading points that are not the plan's
  };
  Operators operators(const torch::Tensor& ego, const torch::Tensor& motion) const;
  static Signals signals_of(const Operators& op);
  torch::Tensor evaluate(const EnergyInput& input) const override;
  ComfortConfig config_;
};

// ---------------------------------------------------------------------------------------------
/// Drivable area (paper, Appendix): d = the drivable area's signed distance field (positive
/// outside) looked up bilinearly at the four corners of the ego footprint at every step;
/// E = mean of Psi(omega_d * d) over the corners that are outside (d > 0).
struct DrivableConfig {
  double omega_d = 1.0;  ///< per metre
  /// Psi(omega_d d) grows as e^d; beyond omega_d d = cap it continues linearly (psi_bounded),
  /// so a corner 100 m off the road pulls with the slope it has at cap / omega_d metres
  /// (e^3 - 1 = 19 by default) instead of e^100, which moved plans by kilometres.
  double cap = 3.0;
  EgoShape ego;
  SdfGrid grid;  ///< where the field is computed (ego frame), see drivable_sdf.hpp

  void validate() const;
};

class DrivableEnergy final : public Energy {
 public:
  explicit DrivableEnergy(DrivableConfig config);
  std::string name() const override { return "drivable"; }
  std::string to_string() const override;
  bool needs_map() const override { return true; }
  const DrivableConfig& config() const { return config_; }

  /// [R, T, 4] signed distance of each footprint corner (front-left, rear-left, rear-right,
  /// front-right), metres.
  torch::Tensor corner_distances(const EnergyInput& input) const;

 private:
  torch::Tensor evaluate(const EnergyInput& input) const override;
  DrivableConfig config_;
};

// ---------------------------------------------------------------------------------------------
/// The official collision_guidance_fn (spec/official_model.md section 4.2), for comparison:
/// boxes inflated by 1 m (ego centre 1.67 m ahead of the rear axle), an SAT distance, the
/// reward R = -exp(mean c over overlaps + mean c over near pairs), its gradient rotated into
/// each step's frame with the longitudinal part dropped and the lateral part smoothed over time
/// (21-tap kernel exp(-u^2/4), replicate padding). The value is the linear surrogate
/// E = -3 sum(g_hat . xy) (g_hat a constant), so dE/dxy = -3 g_hat: not >= 0, and only its
/// gradient means anything. Its window (0.005 < t < 0.1), straight-through mode and scale
/// (0.5) are the defaults of the `collision-official` spec, not of this class.
struct OfficialCollisionConfig {
  double inflation_m = 1.0;
  double clip_distance_m = 1.0;
  double cog_to_rear_m = 1.67;
  double ego_length_m = 5.176;
  double ego_width_m = 2.297;
  double surrogate_scale = 3.0;

  void validate() const;
};

class OfficialCollisionEnergy final : public Energy {
 public:
  explicit OfficialCollisionEnergy(OfficialCollisionConfig config);
  std::string name() const override { return "collision-official"; }
  std::string to_string() const override;
  bool needs_neighbors() const override { return true; }

  /// [R, T + 1, 2] g_hat: the smoothed lateral reward gradient (current pose first), metres.
  torch::Tensor smoothed_gradient(const EnergyInput& input) const;
  /// [R] the official reward R = -exp(...) (<= -1; -1 when nothing is within the clip distance).
  torch::Tensor reward(const EnergyInput& input) const;

 private:
  torch::Tensor evaluate(const EnergyInput& input) const override;
  OfficialCollisionConfig config_;
};

}  // namespace dplan::guidance

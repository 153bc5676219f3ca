#include "dplan/sim/controller.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "dplan/core/error.hpp"

namespace dplan::sim {

using Eigen::MatrixXd;
using Eigen::VectorXd;

void LqrTrackerConfig::validate() const {
  if (!(discretization_time_s > 0.0))
    throw Error("LqrTrackerConfig: discretization_time_s must be > 0");
  if (tracking_horizon < 1) throw Error("LqrTrackerConfig: tracking_horizon must be >= 1");
  if (!(r_longitudinal > 0.0) || !(r_lateral > 0.0)) throw Error("LqrTrackerConfig: R must be > 0");
}

void BicycleModelConfig::validate() const {
  if (!(max_steering_angle_rad > 0.0))
    throw Error("BicycleModelConfig: max_steering_angle_rad must be > 0");
  if (!(accel_time_constant_s >= 0.0) || !(steering_angle_time_constant_s >= 0.0)) {
    throw Error("BicycleModelConfig: time constants must be >= 0");
  }
}

namespace {

// numpy.linalg.pinv(M) @ b for a symmetric positive semi-definite M. The Cholesky solve gives
// the same answer when M is positive definite (the usual case) at a fraction of the cost; the
// SVD pseudo-inverse (rcond 1e-15, numpy's default) covers the singular case.
VectorXd pinv_solve(const MatrixXd& m, const VectorXd& b) {
  Eigen::LLT<MatrixXd> llt(m);
  if (llt.info() == Eigen::Success) {
    VectorXd x = llt.solve(b);
    if (x.allFinite() && (m * x - b).norm() <= 1e-9 * std::max(1.0, b.norm())) return x;
  }
  Eigen::JacobiSVD<MatrixXd> svd(m, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const VectorXd& s = svd.singularValues();
  const double cutoff = 1e-15 * (s.size() > 0 ? s(0) : 0.0);
  VectorXd inv = VectorXd::Zero(s.size());
  for (Eigen::Index i = 0; i < s.size(); ++i) {
    if (s(i) > cutoff) inv(i) = 1.0 / s(i);
  }
  return svd.matrixV() * inv.asDiagonal() * svd.matrixU().transpose() * b;
}

std::vector<double> profile_from_derivatives(double initial, const VectorXd& derivatives,
                                             double dt) {
  std::vector<double> out(static_cast<std::size_t>(derivatives.size()) + 1);
  out[0] = initial;
  for (Eigen::Index i = 0; i < derivatives.size(); ++i) {
    out[static_cast<std::size_t>(i) + 1] = out[static_cast<std::size_t>(i)] + derivatives(i) * dt;
  }
  return out;
}

// numpy.interp: linear, clamped to the end values.
double interp(double x, const std::vector<double>& xp, const std::vector<double>& fp) {
  if (x <= xp.front()) return fp.front();
  if (x >= xp[fp.size() - 1]) return fp.back();
  auto it = std::upper_bound(xp.begin(), xp.begin() + static_cast<long>(fp.size()), x);
  const std::size_t i = static_cast<std::size_t>(std::distance(xp.begin(), it)) - 1;
  const double u = (x - xp[i]) / (xp[i + 1] - xp[i]);
  return fp[i] + u * (fp[i + 1] - fp[i]);
}

}  // namespace

ReferenceProfiles fit_reference_profiles(const std::vector<double>& times_s,
                                         const std::vector<geometry::Pose2>& poses, double dt,
                                         double jerk_penalty, double curvature_rate_penalty,
                                         double initial_curvature_penalty) {
  if (poses.size() < 3 || times_s.size() != poses.size()) {
    throw Error("fit_reference_profiles: need at least 3 poses with matching times");
  }
  const auto m = static_cast<Eigen::Index>(poses.size() - 1);  // displacements
  const double dt2 = dt * dt;
  // Velocity: unknowns x = [v0, a_0 .. a_{M-2}]; displacement k ~ u_k dt (v0 + dt sum_{j<k} a_j)
  // with u_k the unit heading of pose k. Every row pair of A is a multiple of u_k, so
  // (A^T A)_ij = sum_k c_k(i) c_k(j) with c_k(0) = dt, c_k(j >= 1) = dt^2 [j <= k]: closed form
  // in suffix counts. A^T y needs suffix sums of w_k = u_k . dp_k.
  std::vector<double> w(static_cast<std::size_t>(m));
  for (Eigen::Index k = 0; k < m; ++k) {
    const auto& p0 = poses[static_cast<std::size_t>(k)];
    const auto& p1 = poses[static_cast<std::size_t>(k) + 1];
    w[static_cast<std::size_t>(k)] =
        std::cos(p0.heading) * (p1.x - p0.x) + std::sin(p0.heading) * (p1.y - p0.y);
  }
  MatrixXd ata(m, m);
  VectorXd aty(m);
  {
    double suffix = 0.0;
    for (Eigen::Index j = m - 1; j >= 0; --j) {
      suffix += w[static_cast<std::size_t>(j)];
      aty(j) = (j == 0 ? dt : dt2) * suffix;
    }
    ata(0, 0) = static_cast<double>(m) * dt2;
    for (Eigen::Index j = 1; j < m; ++j) {
      ata(0, j) = ata(j, 0) = dt * dt2 * static_cast<double>(m - j);
      for (Eigen::Index i = 1; i <= j; ++i)
        ata(i, j) = ata(j, i) = dt2 * dt2 * static_cast<double>(m - j);
    }
  }
  // Jerk regulariser R^T R: first differences of the accelerations (x[1..]), tridiagonal.
  for (Eigen::Index i = 0; i + 2 < m; ++i) {
    const Eigen::Index a0 = i + 1;
    const Eigen::Index a1 = i + 2;
    ata(a0, a0) += jerk_penalty;
    ata(a1, a1) += jerk_penalty;
    ata(a0, a1) -= jerk_penalty;
    ata(a1, a0) -= jerk_penalty;
  }
  const VectorXd xv = pinv_solve(ata, aty);
  ReferenceProfiles out;
  out.times_s = times_s;
  out.acceleration.assign(xv.data() + 1, xv.data() + xv.size());
  out.velocity = profile_from_derivatives(xv(0), xv.tail(m - 1), dt);

  // Curvature: heading change k ~ v_k dt kappa0 + v_k dt^2 sum_{1 <= j <= k} kappa_dot_{j-1};
  // again closed form, with suffix sums of v_k^2 and of v_k * dheading_k.
  MatrixXd hth(m, m);
  VectorXd hty(m);
  {
    std::vector<double> v2_suffix(static_cast<std::size_t>(m) + 1, 0.0);
    double vy_suffix = 0.0;
    for (Eigen::Index k = m - 1; k >= 0; --k) {
      const double v = out.velocity[static_cast<std::size_t>(k)];
      const double dh = geometry::angle_diff(poses[static_cast<std::size_t>(k) + 1].heading,
                                             poses[static_cast<std::size_t>(k)].heading);
      v2_suffix[static_cast<std::size_t>(k)] = v2_suffix[static_cast<std::size_t>(k) + 1] + v * v;
      vy_suffix += v * dh;
      hty(k) = (k == 0 ? dt : dt2) * vy_suffix;
    }
    hth(0, 0) = dt2 * v2_suffix[0] + initial_curvature_penalty;
    for (Eigen::Index j = 1; j < m; ++j) {
      const double s = v2_suffix[static_cast<std::size_t>(j)];
      hth(0, j) = hth(j, 0) = dt * dt2 * s;
      for (Eigen::Index i = 1; i <= j; ++i) hth(i, j) = hth(j, i) = dt2 * dt2 * s;
      hth(j, j) += curvature_rate_penalty;
    }
  }
  const VectorXd xk = pinv_solve(hth, hty);
  out.curvature_rate.assign(xk.data() + 1, xk.data() + xk.size());
  out.curvature = profile_from_derivatives(xk(0), xk.tail(m - 1), dt);
  return out;
}

LqrTracker::LqrTracker(scenario::VehicleParameters vehicle, LqrTrackerConfig config)
    : vehicle_(std::move(vehicle)), config_(config) {
  config_.validate();
  vehicle_.validate();
}

TrackerCommand LqrTracker::track(const EgoDynamicState& state, const Trajectory& trajectory) const {
  const double dt = config_.discretization_time_s;
  const auto step_us = static_cast<std::int64_t>(std::llround(dt * 1e6));
  // Reference poses every dt over the whole trajectory (one more if it fits).
  std::vector<std::int64_t> times_us;
  for (std::int64_t t = trajectory.start_time_us(); t < trajectory.end_time_us(); t += step_us)
    times_us.push_back(t);
  if (times_us.empty() || times_us.back() + step_us <= trajectory.end_time_us()) {
    times_us.push_back((times_us.empty() ? trajectory.start_time_us() : times_us.back() + step_us));
  }
  if (times_us.size() < 3) throw Error("LqrTracker: the trajectory must span at least 0.2 s");
  std::vector<double> times_s(times_us.size());
  std::vector<geometry::Pose2> poses(times_us.size());
  for (std::size_t i = 0; i < times_us.size(); ++i) {
    times_s[i] = static_cast<double>(times_us[i]) * 1e-6;
    poses[i] = trajectory.at(times_us[i]).rear_axle;
  }
  const ReferenceProfiles prof =
      fit_reference_profiles(times_s, poses, dt, config_.jerk_penalty,
                             config_.curvature_rate_penalty, config_.initial_curvature_penalty);
  const double now = state.time_s();
  const int horizon = config_.tracking_horizon;
  const double v_ref = interp(now + horizon * dt, times_s, prof.velocity);
  std::vector<double> kappa(static_cast<std::size_t>(horizon));
  for (int k = 0; k < horizon; ++k)
    kappa[static_cast<std::size_t>(k)] = interp(now + k * dt, times_s, prof.curvature);

  // Errors against the reference state at the current time.
  const EgoDynamicState ref = trajectory.at(state.time_us);
  const double ex = state.rear_axle.x - ref.rear_axle.x;
  const double ey = state.rear_axle.y - ref.rear_axle.y;
  const double th = ref.rear_axle.heading;
  const double lateral_error = -ex * std::sin(th) + ey * std::cos(th);
  const double heading_error = geometry::angle_diff(state.rear_axle.heading, th);
  const double v0 = state.v_lon;

  return lqr_command(config_, vehicle_.wheelbase_m, v0, v_ref,
                     {lateral_error, heading_error, state.steering_angle}, kappa,
                     LqrNumerics::kNuplan);
}

TrackerCommand lqr_command(const LqrTrackerConfig& config, double wheelbase_m, double v0,
                           double v_ref, const LqrErrors& errors, const std::vector<double>& kappa,
                           LqrNumerics numerics) {
  const bool nuplan = numerics == LqrNumerics::kNuplan;
  const double dt = config.discretization_time_s;
  const int horizon = config.tracking_horizon;
  TrackerCommand cmd;
  if (v_ref <= config.stopping_velocity_mps && v0 <= config.stopping_velocity_mps) {
    cmd.accel = -config.stopping_proportional_gain * (v0 - v_ref);
    cmd.steering_rate = 0.0;
    return cmd;
  }
  // Longitudinal: one-step LQR with A = 1, B = horizon * dt.
  const double b_lon = horizon * dt;
  const double lon_denominator = b_lon * config.q_longitudinal * b_lon + config.r_longitudinal;
  cmd.accel = nuplan ? -(b_lon * config.q_longitudinal) / lon_denominator * (v0 - v_ref)
                     : -1.0 / lon_denominator * b_lon * config.q_longitudinal * (v0 - v_ref);
  // Lateral: compose the horizon's linearised error dynamics, then one-step LQR.
  Eigen::Matrix3d a_acc = Eigen::Matrix3d::Identity();
  Eigen::Vector3d b_acc = Eigen::Vector3d::Zero();
  Eigen::Vector3d g_acc = Eigen::Vector3d::Zero();
  const Eigen::Vector3d b_in(0.0, 0.0, dt);
  double v_sum = v0;  // tuplan: v0 + cumsum(a dt)
  for (int k = 0; k < horizon; ++k) {
    const double v = nuplan ? v0 + cmd.accel * k * dt : v_sum;
    Eigen::Matrix3d ak = Eigen::Matrix3d::Identity();
    ak(0, 1) = v * dt;
    ak(1, 2) = v * dt / wheelbase_m;
    const Eigen::Vector3d gk(0.0, -v * kappa[static_cast<std::size_t>(k)] * dt, 0.0);
    a_acc = ak * a_acc;
    b_acc = ak * b_acc + b_in;
    g_acc = ak * g_acc + gk;
    v_sum += cmd.accel * dt;
  }
  const Eigen::Vector3d x0(errors.lateral, errors.heading, errors.steering);
  Eigen::Vector3d e = a_acc * x0 + g_acc;
  for (int i : {1, 2}) {
    e(i) = nuplan ? geometry::wrap_angle(e(i)) : std::atan2(std::sin(e(i)), std::cos(e(i)));
  }
  const Eigen::Vector3d q(config.q_lateral_error, config.q_heading_error, config.q_steering);
  const double btqb = b_acc.dot(q.cwiseProduct(b_acc));
  cmd.steering_rate = nuplan ? -(b_acc.dot(q.cwiseProduct(e))) / (btqb + config.r_lateral)
                             : -1.0 / (btqb + config.r_lateral) * b_acc.dot(q.cwiseProduct(e));
  return cmd;
}

KinematicBicycleModel::KinematicBicycleModel(scenario::VehicleParameters vehicle,
                                             BicycleModelConfig config)
    : vehicle_(std::move(vehicle)), config_(config) {
  config_.validate();
  vehicle_.validate();
}

EgoDynamicState KinematicBicycleModel::propagate(const EgoDynamicState& s,
                                                 const TrackerCommand& cmd, double dt) const {
  if (!(dt > 0.0)) throw Error("KinematicBicycleModel::propagate: dt must be > 0");
  // First-order actuator filters.
  const double a_f = s.a_lon + dt / (dt + config_.accel_time_constant_s) * (cmd.accel - s.a_lon);
  const double ideal_steer = s.steering_angle + dt * cmd.steering_rate;
  const double steer_f = s.steering_angle + dt / (dt + config_.steering_angle_time_constant_s) *
                                                (ideal_steer - s.steering_angle);
  const double steer_rate_f = (steer_f - s.steering_angle) / dt;
  // Forward Euler with the values before the update.
  const double v = s.v_lon;
  const double th = s.rear_axle.heading;
  EgoDynamicState n;
  n.time_us = s.time_us + static_cast<std::int64_t>(std::llround(dt * 1e6));
  n.rear_axle.x = s.rear_axle.x + dt * v * std::cos(th);
  n.rear_axle.y = s.rear_axle.y + dt * v * std::sin(th);
  n.rear_axle.heading =
      geometry::wrap_angle(th + dt * v * std::tan(s.steering_angle) / vehicle_.wheelbase_m);
  n.v_lon = v + dt * a_f;
  n.v_lat = 0.0;
  n.steering_angle = std::clamp(s.steering_angle + dt * steer_rate_f,
                                -config_.max_steering_angle_rad, config_.max_steering_angle_rad);
  n.steering_rate = steer_rate_f;
  n.a_lon = a_f;
  n.a_lat = 0.0;
  n.yaw_rate = n.v_lon * std::tan(n.steering_angle) / vehicle_.wheelbase_m;
  n.yaw_accel = (n.yaw_rate - s.yaw_rate) / dt;
  return n;
}

TwoStageController::TwoStageController(const scenario::VehicleParameters& vehicle,
                                       LqrTrackerConfig tracker, BicycleModelConfig model)
    : tracker_(vehicle, tracker), model_(vehicle, model) {}

EgoDynamicState TwoStageController::step(const EgoDynamicState& state, const Trajectory& trajectory,
                                         std::int64_t next_time_us) const {
  const double dt = static_cast<double>(next_time_us - state.time_us) * 1e-6;
  const TrackerCommand cmd = tracker_.track(state, trajectory);
  EgoDynamicState next = model_.propagate(state, cmd, dt);
  next.time_us = next_time_us;
  return next;
}

}  // namespace dplan::sim

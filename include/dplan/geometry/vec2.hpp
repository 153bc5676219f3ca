// Plane vectors, SE(2) poses and angle helpers. Metres and radians, counter-clockwise from +x.
//
//   Pose2 ego{10.0, 5.0, M_PI / 2};
//   Vec2 local = ego.to_local({10.0, 7.0});   // (2, 0): 2 m straight ahead
//   Vec2 world = ego.to_world(local);         // back to (10, 7)
#pragma once

#include <cmath>

namespace dplan::geometry {

inline constexpr double kPi = 3.14159265358979323846;

/// Wraps an angle to (-pi, pi].
inline double wrap_angle(double a) {
  if (a > -kPi && a <= kPi) return a;
  a = std::fmod(a + kPi, 2.0 * kPi);
  if (a <= 0.0) a += 2.0 * kPi;
  return a - kPi;
}

/// Smallest signed difference a - b, wrapped to (-pi, pi].
inline double angle_diff(double a, double b) { return wrap_angle(a - b); }

struct Vec2 {
  double x = 0.0;
  double y = 0.0;

  Vec2 operator+(const Vec2& o) const { return {x + o.x, y + o.y}; }
  Vec2 operator-(const Vec2& o) const { return {x - o.x, y - o.y}; }
  Vec2 operator*(double s) const { return {x * s, y * s}; }
  Vec2 operator/(double s) const { return {x / s, y / s}; }
  Vec2 operator-() const { return {-x, -y}; }
  Vec2& operator+=(const Vec2& o) {
    x += o.x;
    y += o.y;
    return *this;
  }
  Vec2& operator-=(const Vec2& o) {
    x -= o.x;
    y -= o.y;
    return *this;
  }
  bool operator==(const Vec2& o) const { return x == o.x && y == o.y; }
  bool operator!=(const Vec2& o) const { return !(*this == o); }

  double dot(const Vec2& o) const { return x * o.x + y * o.y; }
  /// z component of the 3-D cross product: > 0 when `o` is to the left of *this.
  double cross(const Vec2& o) const { return x * o.y - y * o.x; }
  double norm() const { return std::hypot(x, y); }
  double squared_norm() const { return x * x + y * y; }
  double angle() const { return std::atan2(y, x); }
  Vec2 rotated(double a) const {
    const double c = std::cos(a);
    const double s = std::sin(a);
    return {c * x - s * y, s * x + c * y};
  }
  /// Unit vector; returns (0, 0) for the zero vector.
  Vec2 normalized() const {
    const double n = norm();
    return n > 0.0 ? Vec2{x / n, y / n} : Vec2{};
  }
  /// Rotated by +90 degrees (points to the left).
  Vec2 left_normal() const { return {-y, x}; }
};

inline Vec2 operator*(double s, const Vec2& v) { return v * s; }
inline double distance(const Vec2& a, const Vec2& b) { return (a - b).norm(); }
inline Vec2 unit_from_angle(double a) { return {std::cos(a), std::sin(a)}; }
inline bool is_finite(const Vec2& v) { return std::isfinite(v.x) && std::isfinite(v.y); }

/// A rigid transform / oriented point in SE(2).
struct Pose2 {
  double x = 0.0;
  double y = 0.0;
  double heading = 0.0;

  Vec2 position() const { return {x, y}; }
  Vec2 direction() const { return unit_from_angle(heading); }

  /// Expresses a world point in this pose's frame (x forward, y left).
  Vec2 to_local(const Vec2& p) const { return (p - position()).rotated(-heading); }
  /// Maps a point in this pose's frame to the world.
  Vec2 to_world(const Vec2& p) const { return position() + p.rotated(heading); }
  /// Expresses another world pose in this pose's frame.
  Pose2 to_local(const Pose2& p) const {
    const Vec2 v = to_local(p.position());
    return {v.x, v.y, wrap_angle(p.heading - heading)};
  }
  Pose2 to_world(const Pose2& p) const {
    const Vec2 v = to_world(p.position());
    return {v.x, v.y, wrap_angle(p.heading + heading)};
  }
  /// The pose moved `d` metres along its own heading.
  Pose2 advanced(double d) const {
    return {x + d * std::cos(heading), y + d * std::sin(heading), heading};
  }
};

}  // namespace dplan::geometry

#include "dplan/geometry/polyline.hpp"

#include <gtest/gtest.h>

#include "dplan/core/error.hpp"

namespace dplan::geometry {
namespace {

TEST(Polyline, ArcLengthsAccumulate) {
  Polyline l({{0, 0}, {3, 4}, {3, 10}});
  ASSERT_EQ(l.arc_lengths().size(), 3U);
  EXPECT_DOUBLE_EQ(l.arc_lengths()[1], 5.0);
  EXPECT_DOUBLE_EQ(l.length(), 11.0);
}

TEST(Polyline, ProjectGivesArcLengthAndSignedLateral) {
  Polyline l({{0, 0}, {10, 0}, {10, 10}});
  auto p = l.project({4, 1});
  EXPECT_DOUBLE_EQ(p.s, 4.0);
  EXPECT_DOUBLE_EQ(p.lateral, 1.0);  // left of an eastbound line
  EXPECT_DOUBLE_EQ(p.distance, 1.0);
  auto q = l.project({11, 5});
  EXPECT_DOUBLE_EQ(q.s, 15.0);
  EXPECT_DOUBLE_EQ(q.lateral, -1.0);  // right of a northbound line
  EXPECT_EQ(q.segment, 1U);
}

TEST(Polyline, ProjectBeyondTheEndsClampsArcLength) {
  Polyline l({{0, 0}, {10, 0}});
  auto before = l.project({-3, 2});
  EXPECT_DOUBLE_EQ(before.s, 0.0);
  EXPECT_DOUBLE_EQ(before.lateral, 2.0);  // offset from the extended line
  EXPECT_NEAR(before.distance, std::hypot(3.0, 2.0), 1e-12);
  auto after = l.project({13, -1});
  EXPECT_DOUBLE_EQ(after.s, 10.0);
  EXPECT_DOUBLE_EQ(after.lateral, -1.0);
}

TEST(Polyline, ProjectOntoEmptyThrowsAndSinglePointWorks) {
  EXPECT_THROW(Polyline().project({0, 0}), Error);
  Polyline one({{1, 1}});
  EXPECT_DOUBLE_EQ(one.project({4, 5}).distance, 5.0);
  EXPECT_DOUBLE_EQ(one.length(), 0.0);
}

TEST(Polyline, PoseAtInterpolatesAndClamps) {
  Polyline l({{0, 0}, {10, 0}, {10, 10}});
  Pose2 p = l.pose_at(15.0);
  EXPECT_DOUBLE_EQ(p.x, 10.0);
  EXPECT_DOUBLE_EQ(p.y, 5.0);
  EXPECT_NEAR(p.heading, kPi / 2, 1e-12);
  EXPECT_DOUBLE_EQ(l.point_at(-5).x, 0.0);
  EXPECT_DOUBLE_EQ(l.point_at(100).y, 10.0);
  EXPECT_NEAR(l.heading_at(3.0), 0.0, 1e-12);
}

TEST(Polyline, HeadingSkipsZeroLengthSegments) {
  Polyline l({{0, 0}, {0, 0}, {0, 5}});
  EXPECT_NEAR(l.heading_at(0.0), kPi / 2, 1e-12);
}

TEST(Polyline, ResampleIsEquallySpacedAndKeepsEnds) {
  Polyline l({{0, 0}, {10, 0}, {10, 10}});
  auto pts = l.resample(21);
  ASSERT_EQ(pts.size(), 21U);
  for (std::size_t i = 1; i < pts.size(); ++i) {
    // Spacing 1 m along the line (the corner cuts a diagonal shortcut only at one sample).
    EXPECT_NEAR(l.project(pts[i]).s - l.project(pts[i - 1]).s, 1.0, 1e-9);
  }
  EXPECT_EQ(pts.front(), (Vec2{0, 0}));
  EXPECT_EQ(pts.back(), (Vec2{10, 10}));
  EXPECT_THROW(l.resample(1), Error);
}

TEST(Polyline, ResampleByDistanceIncludesLastVertex) {
  Polyline l({{0, 0}, {2.5, 0}});
  auto pts = l.resample_by_distance(1.0);
  ASSERT_EQ(pts.size(), 4U);
  EXPECT_DOUBLE_EQ(pts[2].x, 2.0);
  EXPECT_DOUBLE_EQ(pts[3].x, 2.5);
}

TEST(Polyline, SliceAndReverse) {
  Polyline l({{0, 0}, {10, 0}, {10, 10}});
  Polyline s = l.slice(5, 15);
  EXPECT_NEAR(s.length(), 10.0, 1e-12);
  EXPECT_EQ(s.front(), (Vec2{5, 0}));
  EXPECT_EQ(s.back(), (Vec2{10, 5}));
  Polyline r = l.reversed();
  EXPECT_EQ(r.front(), (Vec2{10, 10}));
  EXPECT_DOUBLE_EQ(r.length(), l.length());
}

TEST(Polyline, RemoveDuplicatePoints) {
  auto pts = remove_duplicate_points({{0, 0}, {0, 0}, {1, 0}, {1, 1e-9}, {2, 0}});
  EXPECT_EQ(pts.size(), 3U);
}

TEST(Angles, WrapAndDiff) {
  EXPECT_NEAR(wrap_angle(3 * kPi), kPi, 1e-12);
  EXPECT_NEAR(wrap_angle(-kPi), kPi, 1e-12);  // (-pi, pi]
  EXPECT_NEAR(wrap_angle(7.0), 7.0 - 2 * kPi, 1e-12);
  EXPECT_NEAR(angle_diff(0.1, 2 * kPi - 0.1), 0.2, 1e-12);
}

TEST(Pose2, LocalWorldRoundTrip) {
  Pose2 ego{10, 5, kPi / 2};
  Vec2 local = ego.to_local(Vec2{10, 7});
  EXPECT_NEAR(local.x, 2.0, 1e-12);
  EXPECT_NEAR(local.y, 0.0, 1e-12);
  Vec2 back = ego.to_world(local);
  EXPECT_NEAR(back.x, 10.0, 1e-12);
  EXPECT_NEAR(back.y, 7.0, 1e-12);
  Pose2 other{12, 5, 0};
  Pose2 rel = ego.to_local(other);
  EXPECT_NEAR(rel.y, -2.0, 1e-12);
  EXPECT_NEAR(rel.heading, -kPi / 2, 1e-12);
  Pose2 again = ego.to_world(rel);
  EXPECT_NEAR(again.x, 12.0, 1e-12);
  EXPECT_NEAR(again.heading, 0.0, 1e-12);
}

}  // namespace
}  // namespace dplan::geometry

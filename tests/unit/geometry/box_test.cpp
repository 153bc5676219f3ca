#include "dplan/geometry/box.hpp"

#include <gtest/gtest.h>

namespace dplan::geometry {
namespace {

TEST(OrientedBox, CornerOrderFollowsNuplan) {
  OrientedBox b{{0, 0, 0}, 4, 2};
  auto c = b.corners();
  EXPECT_EQ(c[OrientedBox::kFrontLeft], (Vec2{2, 1}));
  EXPECT_EQ(c[OrientedBox::kRearLeft], (Vec2{-2, 1}));
  EXPECT_EQ(c[OrientedBox::kRearRight], (Vec2{-2, -1}));
  EXPECT_EQ(c[OrientedBox::kFrontRight], (Vec2{2, -1}));
  EXPECT_NEAR(b.polygon().area(), 8.0, 1e-12);
}

TEST(OrientedBox, RotatedCorners) {
  OrientedBox b{{1, 1, kPi / 2}, 4, 2};
  auto c = b.corners();
  EXPECT_NEAR(c[0].x, 0.0, 1e-12);  // front-left of a north-facing box is at (-1, +2)
  EXPECT_NEAR(c[0].y, 3.0, 1e-12);
  EXPECT_TRUE(b.contains({1, 2.9}));
  EXPECT_FALSE(b.contains({2.5, 1}));
}

TEST(OrientedBox, IntersectionBySeparatingAxes) {
  OrientedBox a{{0, 0, 0}, 4, 2};
  OrientedBox touching{{4, 0, 0}, 4, 2};
  OrientedBox apart{{4.5, 0, 0}, 4, 2};
  OrientedBox diagonal{{2.9, 0.5, kPi / 4}, 2, 2};  // its corner (1.49, 0.5) is inside a
  EXPECT_TRUE(a.intersects(touching));
  EXPECT_FALSE(a.intersects(apart));
  // The rotated box's corner reaches toward a's front-left corner: close but separated.
  EXPECT_FALSE(a.intersects(OrientedBox{{3.5, 2.5, kPi / 4}, 2, 2}));
  EXPECT_TRUE(a.intersects(diagonal));
}

TEST(OrientedBox, SignedDistance) {
  OrientedBox a{{0, 0, 0}, 4, 2};
  EXPECT_NEAR(signed_distance(a, OrientedBox{{5, 0, 0}, 4, 2}), 1.0, 1e-12);
  EXPECT_NEAR(signed_distance(a, OrientedBox{{3, 0, 0}, 4, 2}), -1.0, 1e-12);
  // Diagonal gap: corner (2, 1) to corner (3, 2) of an offset box.
  EXPECT_NEAR(signed_distance(a, OrientedBox{{5, 3, 0}, 4, 2}), std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(a.circumradius(), std::sqrt(5.0), 1e-12);
}

}  // namespace
}  // namespace dplan::geometry

#include "dplan/geometry/polygon.hpp"

#include <gtest/gtest.h>

namespace dplan::geometry {
namespace {

Polygon square(double x0, double y0, double size) {
  return Polygon{{{x0, y0}, {x0 + size, y0}, {x0 + size, y0 + size}, {x0, y0 + size}}, {}};
}

TEST(Polygon, ContainsIsStrictCoversIsNot) {
  Polygon sq = square(0, 0, 10);
  EXPECT_TRUE(sq.contains({5, 5}));
  EXPECT_FALSE(sq.contains({0, 5}));  // on the boundary: outside, like shapely's contains
  EXPECT_TRUE(sq.covers({0, 5}));
  EXPECT_FALSE(sq.contains({11, 5}));
}

TEST(Polygon, ClockwiseInputWorks) {
  Polygon cw{{{0, 0}, {0, 10}, {10, 10}, {10, 0}}, {}};
  EXPECT_TRUE(cw.contains({5, 5}));
  EXPECT_NEAR(cw.area(), 100.0, 1e-9);
}

TEST(Polygon, HolesAreOutside) {
  Polygon ring = square(0, 0, 10);
  ring.holes.push_back({{4, 4}, {6, 4}, {6, 6}, {4, 6}});
  EXPECT_FALSE(ring.contains({5, 5}));
  EXPECT_TRUE(ring.contains({2, 2}));
  EXPECT_NEAR(ring.area(), 96.0, 1e-9);
  EXPECT_NEAR(ring.distance({5, 5}), 1.0, 1e-9);
}

TEST(Polygon, DistanceZeroInsideAndEuclideanOutside) {
  Polygon sq = square(0, 0, 10);
  EXPECT_DOUBLE_EQ(sq.distance({5, 5}), 0.0);
  EXPECT_NEAR(sq.distance({13, 14}), 5.0, 1e-12);
  EXPECT_NEAR(sq.distance({-0.3, 5}), 0.3, 1e-12);
}

TEST(Polygon, IntersectsAndUnion) {
  Polygon a = square(0, 0, 10);
  Polygon b = square(5, 5, 10);
  Polygon c = square(20, 20, 1);
  EXPECT_TRUE(a.intersects(b));
  EXPECT_FALSE(a.intersects(c));
  auto u = polygon_union({a, b, c});
  ASSERT_EQ(u.size(), 2U);
  double area = u[0].area() + u[1].area();
  EXPECT_NEAR(area, 100 + 100 - 25 + 1, 1e-9);
}

TEST(Polygon, FromBoundaries) {
  Polygon lane = polygon_from_boundaries({{0, 1}, {10, 1}}, {{0, -1}, {10, -1}});
  EXPECT_TRUE(lane.contains({5, 0}));
  EXPECT_NEAR(lane.area(), 20.0, 1e-9);
  EXPECT_TRUE(lane.is_valid());
}

TEST(Polygon, SelfIntersectingIsInvalid) {
  Polygon bow{{{0, 0}, {10, 10}, {10, 0}, {0, 10}}, {}};
  EXPECT_FALSE(bow.is_valid());
}

TEST(Polygon, EmptyAndDegenerate) {
  Polygon empty;
  EXPECT_TRUE(empty.empty());
  EXPECT_FALSE(empty.contains({0, 0}));
  EXPECT_TRUE(std::isinf(empty.distance({0, 0})));
  Polygon two{{{0, 0}, {1, 1}}, {}};
  EXPECT_TRUE(two.empty());
}

TEST(Polygon, BoundsCentroidHull) {
  Polygon sq = square(2, 3, 4);
  auto b = sq.bounds();
  EXPECT_EQ(b.min, (Vec2{2, 3}));
  EXPECT_EQ(b.max, (Vec2{6, 7}));
  Vec2 c = sq.centroid();
  EXPECT_NEAR(c.x, 4.0, 1e-12);
  EXPECT_NEAR(c.y, 5.0, 1e-12);
  Polygon hull = convex_hull({{0, 0}, {4, 0}, {2, 1}, {4, 4}, {0, 4}});
  EXPECT_NEAR(hull.area(), 16.0, 1e-9);
}

TEST(Polygon, NormalizedRemovesClosureAndDuplicates) {
  Polygon p{{{0, 0}, {0, 0}, {4, 0}, {4, 4}, {0, 4}, {0, 0}}, {}};
  Polygon n = p.normalized();
  EXPECT_EQ(n.outer.size(), 4U);
  EXPECT_NEAR(n.area(), 16.0, 1e-9);
}

}  // namespace
}  // namespace dplan::geometry

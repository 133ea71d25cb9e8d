// The symbolic perturbation of the point-in-moved-cell tests: a point exactly on a facet (grid
// inputs put circumcentres there routinely) is inside exactly one of the two cells that share
// the facet — never both, never neither — so every point of space has exactly one label.
#include "predicates.h"

#include <array>

#include "gtest/gtest.h"

namespace ddm::engine::internal {
namespace {

using Tet = std::array<Point, 4>;

// x inside t (by the perturbed predicate): on the positive side of each face, the faces ordered
// so that the opposite vertex is on their positive side.
bool Inside(const Tet& t, const Point& x) {
  for (int i = 0; i < 4; ++i) {
    std::array<Point, 3> f;
    int k = 0;
    for (int j = 0; j < 4; ++j) {
      if (j != i) f[k++] = t[j];
    }
    if (CGAL::orientation(f[0], f[1], f[2], t[i]) == CGAL::NEGATIVE) std::swap(f[0], f[1]);
    if (OrientPerturbed(f[0], f[1], f[2], x) <= 0) return false;
  }
  return true;
}

TEST(PredicatesTest, APointOnASharedFacetIsInExactlyOneCell) {
  const Point o(0, 0, 0), ex(1, 0, 0), ey(0, 1, 0), ez(0, 0, 1), far(1, 1, 1);
  const Tet a = {o, ex, ey, ez}, b = {ex, ey, ez, far};  // They share the facet x + y + z = 1.
  int checked = 0;
  // Points inside the shared facet (exact binary fractions on x + y + z = 1).
  for (const Point& x : {Point(0.25, 0.25, 0.5), Point(0.5, 0.25, 0.25), Point(0.125, 0.375, 0.5),
                         Point(0.375, 0.5, 0.125), Point(0.0625, 0.0625, 0.875)}) {
    EXPECT_NE(Inside(a, x), Inside(b, x)) << x;  // Exactly one of the two.
    ++checked;
  }
  EXPECT_EQ(checked, 5);
  // Strictly inside and strictly outside are unaffected.
  EXPECT_TRUE(Inside(a, Point(0.1, 0.1, 0.1)));
  EXPECT_FALSE(Inside(b, Point(0.1, 0.1, 0.1)));
  EXPECT_TRUE(Inside(b, Point(0.6, 0.6, 0.6)));
  // A vertex shared by the two cells (and by others around it) belongs to at most one of them.
  EXPECT_FALSE(Inside(a, ex) && Inside(b, ex));
}

}  // namespace
}  // namespace ddm::engine::internal

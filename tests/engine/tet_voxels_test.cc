// ForEachTetCandidate offers every grid point of a tetrahedron (by the exact, perturbed inside
// test the rasteriser applies) and, for slivers, a number of candidates proportional to the rows
// they cross, not to their bounding boxes.
#include "tet_voxels.h"

#include <CGAL/Triangulation_utils_3.h>

#include <random>
#include <set>
#include <tuple>

#include "gtest/gtest.h"
#include "predicates.h"

namespace ddm::engine::internal {
namespace {

using Tet = std::array<std::array<double, 3>, 4>;
using Key = std::tuple<int, int, int>;

// Positively oriented copy (swaps two vertices of a negative one); false for a flat one.
bool Orient(Tet* t) {
  auto P = [&](int i) { return Point((*t)[i][0], (*t)[i][1], (*t)[i][2]); };
  const CGAL::Orientation o = CGAL::orientation(P(0), P(1), P(2), P(3));
  if (o == CGAL::NEGATIVE) std::swap((*t)[0], (*t)[1]);
  return o != CGAL::COPLANAR;
}

bool Inside(const Tet& t, int i, int j, int k) {
  const Point x(i, j, k);
  for (int f = 0; f < 4; ++f) {
    const auto& a = t[CGAL::Triangulation_utils_3::vertex_triple_index(f, 0)];
    const auto& b = t[CGAL::Triangulation_utils_3::vertex_triple_index(f, 1)];
    const auto& c = t[CGAL::Triangulation_utils_3::vertex_triple_index(f, 2)];
    if (OrientPerturbed(Point(a[0], a[1], a[2]), Point(b[0], b[1], b[2]), Point(c[0], c[1], c[2]),
                        x) <= 0) {
      return false;
    }
  }
  return true;
}

// Checks the candidates against every grid point of the bounding box; returns their number.
int CheckTet(Tet t, const std::array<int, 3>& size) {
  if (!Orient(&t)) return 0;
  std::set<Key> offered;
  int count = 0;
  ForEachTetCandidate(t, size, [&](int i, int j, int k) {
    EXPECT_TRUE(i >= 0 && i < size[0] && j >= 0 && j < size[1] && k >= 0 && k < size[2]);
    EXPECT_TRUE(offered.insert({i, j, k}).second) << "offered twice";
    ++count;
  });
  for (int k = 0; k < size[2]; ++k) {
    for (int j = 0; j < size[1]; ++j) {
      for (int i = 0; i < size[0]; ++i) {
        if (Inside(t, i, j, k))
          EXPECT_EQ(offered.count({i, j, k}), 1u) << i << " " << j << " " << k;
      }
    }
  }
  return count;
}

TEST(TetVoxelsTest, EveryInsidePointIsOffered) {
  std::mt19937_64 rng(3);
  const std::array<int, 3> size = {12, 11, 10};
  std::uniform_real_distribution<double> u(-2, 13);
  std::uniform_int_distribution<int> g(-1, 12);
  for (int n = 0; n < 400; ++n) {
    Tet t;
    for (auto& v : t) {
      for (int a = 0; a < 3; ++a) {
        // Vertices on grid points, on half-integers and anywhere: facets through grid points.
        v[a] = n % 3 == 0 ? g(rng) : n % 3 == 1 ? g(rng) * 0.5 : u(rng);
      }
    }
    CheckTet(t, size);
  }
}

TEST(TetVoxelsTest, FlatSliversCostTheirRowsNotTheirBoxes) {
  const std::array<int, 3> size = {101, 101, 10};
  // Between grid planes (z in [2.3, 2.4]): nothing to offer, though its box spans 101² points.
  EXPECT_EQ(CheckTet({{{0, 0, 2.3}, {100, 0, 2.3}, {0, 100, 2.3}, {100, 100, 2.4}}}, size), 0);
  // Across the plane z = 2 with a thickness of 1e-3: about the triangle's 5 000 points.
  const int across =
      CheckTet({{{0, 0, 1.9995}, {100, 0, 2.0005}, {0, 100, 2.0005}, {100, 100, 1.9995}}}, size);
  EXPECT_GT(across, 4500);
  EXPECT_LT(across, 10500);
  // A needle along the diagonal of the box: its 10 slices, a few rows each.
  EXPECT_LT(CheckTet({{{0, 0, 0}, {0.2, 0, 0}, {0, 0.2, 0}, {100, 100, 9.5}}}, size), 60);
}

}  // namespace
}  // namespace ddm::engine::internal

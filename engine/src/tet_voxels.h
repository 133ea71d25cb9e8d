// The grid points (voxel centres) that may lie in a tetrahedron, slice by slice and row by row:
// the candidates an exact inside test then decides. The work is proportional to the slices and
// rows the tetrahedron crosses plus the points it holds, never to its bounding box (a flat sliver
// along a domain face spans a bounding box of the whole face).
#ifndef DDM_ENGINE_SRC_TET_VOXELS_H_
#define DDM_ENGINE_SRC_TET_VOXELS_H_

#include <algorithm>
#include <array>
#include <cmath>

namespace ddm::engine::internal {

// Calls visit(i, j, k) for every grid point (integer coordinates within [0, size)) of the
// tetrahedron q (continuous grid coordinates), and for a few just outside it: a superset, so an
// exact test must follow. `kSlack` (grid units) absorbs the rounding of the slices' and rows'
// interpolated crossings (about 1e-12 for coordinates up to 1e4); it only widens the candidates.
template <typename F>
void ForEachTetCandidate(const std::array<std::array<double, 3>, 4>& q,
                         const std::array<int, 3>& size, F&& visit) {
  constexpr double kSlack = 1e-6;
  static constexpr int kEdges[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
  auto first = [](double lo, int n) {
    const double v = std::ceil(lo - kSlack);
    return v < 0 ? 0 : v > n ? n : static_cast<int>(v);
  };
  auto last = [](double hi, int n) {  // n - 1 at most; -1 when hi is below the grid.
    const double v = std::floor(hi + kSlack);
    return v < -1 ? -1 : v > n - 1 ? n - 1 : static_cast<int>(v);
  };
  for (const auto& v : q) {
    if (!std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2])) return;
  }
  double zlo = q[0][2], zhi = q[0][2];
  for (int a = 1; a < 4; ++a) {
    zlo = std::min(zlo, q[a][2]);
    zhi = std::max(zhi, q[a][2]);
  }
  const int k0 = first(zlo, size[2]), k1 = last(zhi, size[2]);
  for (int k = k0; k <= k1; ++k) {
    // The slice's section: a convex polygon, the hull of the vertices on the plane and of the
    // crossings of the edges through it.
    double px[10], py[10];
    int n = 0;
    for (int a = 0; a < 4; ++a) {
      if (std::abs(q[a][2] - k) <= kSlack) {
        px[n] = q[a][0];
        py[n++] = q[a][1];
      }
    }
    for (const auto& e : kEdges) {
      const double da = q[e[0]][2] - k, db = q[e[1]][2] - k;
      if ((da < 0 && db > 0) || (da > 0 && db < 0)) {
        const double t = da / (da - db);
        px[n] = q[e[0]][0] + t * (q[e[1]][0] - q[e[0]][0]);
        py[n++] = q[e[0]][1] + t * (q[e[1]][1] - q[e[0]][1]);
      }
    }
    if (n == 0) continue;
    double ylo = py[0], yhi = py[0];
    for (int a = 1; a < n; ++a) {
      ylo = std::min(ylo, py[a]);
      yhi = std::max(yhi, py[a]);
    }
    const int j0 = first(ylo, size[1]), j1 = last(yhi, size[1]);
    for (int j = j0; j <= j1; ++j) {
      // The row's chord: the hull's crossings are among the crossings of all pairs of points.
      double xlo = 1e300, xhi = -1e300;
      for (int a = 0; a < n; ++a) {
        if (std::abs(py[a] - j) <= kSlack) {
          xlo = std::min(xlo, px[a]);
          xhi = std::max(xhi, px[a]);
        }
        for (int b = a + 1; b < n; ++b) {
          const double da = py[a] - j, db = py[b] - j;
          if ((da < 0 && db > 0) || (da > 0 && db < 0)) {
            const double x = px[a] + da / (da - db) * (px[b] - px[a]);
            xlo = std::min(xlo, x);
            xhi = std::max(xhi, x);
          }
        }
      }
      if (!(xlo <= xhi)) continue;
      const int i0 = first(xlo, size[0]), i1 = last(xhi, size[0]);
      for (int i = i0; i <= i1; ++i) visit(i, j, k);
    }
  }
}

}  // namespace ddm::engine::internal

#endif  // DDM_ENGINE_SRC_TET_VOXELS_H_

// Exact geometric predicates with a symbolic perturbation, for point-in-moved-cell tests.
// The query point x is moved to x + ε(1, ε, ε²): no point ever lies on a facet, consistently.
#ifndef DDM_ENGINE_SRC_PREDICATES_H_
#define DDM_ENGINE_SRC_PREDICATES_H_

#include "cgal_types.h"

namespace ddm::engine::internal {

// The direction of a query point's symbolic perturbation, x + ε(s₀, s₁ε, s₂ε²): s_a = −1 where x
// lies on the domain's upper face along axis a, +1 elsewhere. A point on the domain's boundary
// (a voxel centre of the first or last slice, a circumcentre clamped onto a face) is so
// perturbed into the domain, on every face alike (with (1, ε, ε²) the upper faces' points went
// out, to the frame's background cells). Every cell that tests one point perturbs it the same
// way, so the point still lies in exactly one cell.
struct Perturbation {
  int s[3] = {1, 1, 1};
};
inline Perturbation InwardPerturbation(const Point& x, const Box3& domain) {
  Perturbation p;
  if (x.x() == domain.hi.x) p.s[0] = -1;
  if (x.y() == domain.hi.y) p.s[1] = -1;
  if (x.z() == domain.hi.z) p.s[2] = -1;
  return p;
}

// Sign (+1 / −1) of orientation(a, b, c, x + ε(s₀, s₁ε, s₂ε²)); 0 only when a, b, c are
// collinear and x is on their line. All decisions are exact (Epick's filtered predicates).
inline int OrientPerturbed(const Point& a, const Point& b, const Point& c, const Point& x,
                           const Perturbation& p = {}) {
  const CGAL::Orientation o = CGAL::orientation(a, b, c, x);
  if (o != CGAL::COPLANAR) return o == CGAL::POSITIVE ? 1 : -1;
  // x is on the plane: the sign is that of n · (s₀, s₁ε, s₂ε²), n = (b − a) × (c − a), read
  // lexicographically. Each component of n is a 2D orientation of the projected triangle.
  using P2 = Kernel::Point_2;
  const CGAL::Orientation nx =
      CGAL::orientation(P2(a.y(), a.z()), P2(b.y(), b.z()), P2(c.y(), c.z()));
  if (nx != CGAL::COLLINEAR) return (nx == CGAL::POSITIVE ? 1 : -1) * p.s[0];
  const CGAL::Orientation ny =
      CGAL::orientation(P2(a.z(), a.x()), P2(b.z(), b.x()), P2(c.z(), c.x()));
  if (ny != CGAL::COLLINEAR) return (ny == CGAL::POSITIVE ? 1 : -1) * p.s[1];
  const CGAL::Orientation nz =
      CGAL::orientation(P2(a.x(), a.y()), P2(b.x(), b.y()), P2(c.x(), c.y()));
  if (nz != CGAL::COLLINEAR) return (nz == CGAL::POSITIVE ? 1 : -1) * p.s[2];
  return 0;
}

}  // namespace ddm::engine::internal

#endif  // DDM_ENGINE_SRC_PREDICATES_H_

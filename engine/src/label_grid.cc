// LabelGrid: index <-> physical conversions with the ITK frame convention.
#include <cmath>

#include "ddm/engine/seeds.h"

namespace ddm::engine {

Vec3 LabelGrid::IndexToPhysical(double i, double j, double k) const {
  const double u[3] = {i * spacing.x, j * spacing.y, k * spacing.z};
  const auto& d = direction;
  return {origin.x + d[0] * u[0] + d[1] * u[1] + d[2] * u[2],
          origin.y + d[3] * u[0] + d[4] * u[1] + d[5] * u[2],
          origin.z + d[6] * u[0] + d[7] * u[1] + d[8] * u[2]};
}

Vec3 LabelGrid::PhysicalToIndex(const Vec3& p) const {
  // The direction matrix is orthonormal: its inverse is its transpose.
  const Vec3 q = p - origin;
  const auto& d = direction;
  return {(d[0] * q.x + d[3] * q.y + d[6] * q.z) / spacing.x,
          (d[1] * q.x + d[4] * q.y + d[7] * q.z) / spacing.y,
          (d[2] * q.x + d[5] * q.y + d[8] * q.z) / spacing.z};
}

int32_t LabelGrid::LabelAtPhysical(const Vec3& p) const {
  const Vec3 c = PhysicalToIndex(p);
  const long i = std::lround(c.x), j = std::lround(c.y), k = std::lround(c.z);
  if (i < 0 || j < 0 || k < 0 || i >= size[0] || j >= size[1] || k >= size[2]) return 0;
  return At(static_cast<int>(i), static_cast<int>(j), static_cast<int>(k));
}

Box3 LabelGrid::PhysicalBounds() const {
  Box3 box{{1e300, 1e300, 1e300}, {-1e300, -1e300, -1e300}};
  for (int c = 0; c < 8; ++c) {
    const Vec3 p = IndexToPhysical((c & 1) ? size[0] - 1 : 0, (c & 2) ? size[1] - 1 : 0,
                                   (c & 4) ? size[2] - 1 : 0);
    box.lo = {std::fmin(box.lo.x, p.x), std::fmin(box.lo.y, p.y), std::fmin(box.lo.z, p.z)};
    box.hi = {std::fmax(box.hi.x, p.x), std::fmax(box.hi.y, p.y), std::fmax(box.hi.z, p.z)};
  }
  return box;
}

}  // namespace ddm::engine

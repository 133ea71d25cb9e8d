// ImageFrame conversions and image sampling.
#include "ddm/volume/image.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace ddm::volume {

Point3 ImageFrame::IndexToPhysical(double i, double j, double k) const {
  const double u[3] = {i * spacing[0], j * spacing[1], k * spacing[2]};
  const auto& d = direction;
  return {origin[0] + d[0] * u[0] + d[1] * u[1] + d[2] * u[2],
          origin[1] + d[3] * u[0] + d[4] * u[1] + d[5] * u[2],
          origin[2] + d[6] * u[0] + d[7] * u[1] + d[8] * u[2]};
}

Point3 ImageFrame::PhysicalToIndex(const Point3& p) const {
  // The direction matrix's true inverse (adjugate over determinant), not its transpose: files
  // hold direction cosines in single precision, orthonormal to about 1e-7 only, and the
  // transpose then put a point 1e-5 voxels off 100 voxels from the origin — more than the
  // rasteriser's slack, so voxel centres on a cell's face were missed by every cell.
  const double q[3] = {p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]};
  const auto& d = direction;
  const double c0 = d[4] * d[8] - d[5] * d[7], c1 = d[5] * d[6] - d[3] * d[8],
               c2 = d[3] * d[7] - d[4] * d[6];
  const double det = d[0] * c0 + d[1] * c1 + d[2] * c2;
  if (!(std::abs(det) > 1e-12)) return {std::nan(""), std::nan(""), std::nan("")};
  const double inv = 1 / det;
  // Rows of the inverse: the cofactors' columns.
  const double r0[3] = {c0, d[2] * d[7] - d[1] * d[8], d[1] * d[5] - d[2] * d[4]};
  const double r1[3] = {c1, d[0] * d[8] - d[2] * d[6], d[2] * d[3] - d[0] * d[5]};
  const double r2[3] = {c2, d[1] * d[6] - d[0] * d[7], d[0] * d[4] - d[1] * d[3]};
  return {(r0[0] * q[0] + r0[1] * q[1] + r0[2] * q[2]) * inv / spacing[0],
          (r1[0] * q[0] + r1[1] * q[1] + r1[2] * q[2]) * inv / spacing[1],
          (r2[0] * q[0] + r2[1] * q[1] + r2[2] * q[2]) * inv / spacing[2]};
}

std::array<Point3, 2> ImageFrame::PhysicalBounds() const {
  std::array<Point3, 2> box = {Point3{1e300, 1e300, 1e300}, Point3{-1e300, -1e300, -1e300}};
  for (int c = 0; c < 8; ++c) {
    const Point3 p = IndexToPhysical((c & 1) ? size[0] - 1 : 0, (c & 2) ? size[1] - 1 : 0,
                                     (c & 4) ? size[2] - 1 : 0);
    for (int a = 0; a < 3; ++a) {
      box[0][a] = std::min(box[0][a], p[a]);
      box[1][a] = std::max(box[1][a], p[a]);
    }
  }
  return box;
}

bool ImageFrame::SameGrid(const ImageFrame& o) const {
  if (size != o.size) return false;
  for (int a = 0; a < 3; ++a) {
    if (std::fabs(origin[a] - o.origin[a]) > 1e-6) return false;
    if (std::fabs(spacing[a] - o.spacing[a]) > 1e-6) return false;
  }
  for (int a = 0; a < 9; ++a) {
    if (std::fabs(direction[a] - o.direction[a]) > 1e-6) return false;
  }
  return true;
}

absl::Status ImageFrame::MatchesGrid(const ImageFrame& r, const std::string& what) const {
  const auto triple = [](const auto& v) {
    return absl::StrCat("(", v[0], ", ", v[1], ", ", v[2], ")");
  };
  if (size != r.size) {
    return absl::InvalidArgumentError(absl::StrCat(what, ": its size ", triple(size),
                                                   " differs from ", triple(r.size), " voxels"));
  }
  const double tol = 1e-4 * std::min({r.spacing[0], r.spacing[1], r.spacing[2]});
  for (int a = 0; a < 3; ++a) {
    if (!(std::fabs(spacing[a] - r.spacing[a]) <= tol)) {
      return absl::InvalidArgumentError(absl::StrCat(what, ": its spacing ", triple(spacing),
                                                     " differs from ", triple(r.spacing), " mm"));
    }
  }
  for (int a = 0; a < 3; ++a) {
    if (!(std::fabs(origin[a] - r.origin[a]) <= tol)) {
      return absl::InvalidArgumentError(absl::StrCat(what, ": its origin ", triple(origin),
                                                     " differs from ", triple(r.origin), " mm"));
    }
  }
  for (int a = 0; a < 9; ++a) {
    if (!(std::fabs(direction[a] - r.direction[a]) <= 1e-4)) {
      return absl::InvalidArgumentError(absl::StrCat(what, ": its direction matrix differs (entry ",
                                                     a, ": ", direction[a], " against ",
                                                     r.direction[a], ")"));
    }
  }
  return absl::OkStatus();
}

absl::Status ImageFrame::Validate(const char* what) const {
  for (int a = 0; a < 3; ++a) {
    if (size[a] <= 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(what, ".size[", a, "] must be > 0 (got ", size[a], ")"));
    }
    // Physical sizes a scanner or microscope can have: 1 nm to 1 km voxels, origins within
    // 1e9 mm (beyond, the geometry's arithmetic loses its meaning).
    if (!std::isfinite(spacing[a]) || !(spacing[a] >= 1e-6 && spacing[a] <= 1e6)) {
      return absl::InvalidArgumentError(
          absl::StrCat(what, ".spacing[", a, "] must be in [1e-6, 1e6] mm (got ", spacing[a], ")"));
    }
    if (!std::isfinite(origin[a]) || std::fabs(origin[a]) > 1e9) {
      return absl::InvalidArgumentError(
          absl::StrCat(what, ".origin[", a, "] must be finite, within 1e9 mm"));
    }
  }
  const auto& d = direction;
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) {
      const double dot = d[a] * d[b] + d[3 + a] * d[3 + b] + d[6 + a] * d[6 + b];
      if (!(std::fabs(dot - (a == b ? 1.0 : 0.0)) < 1e-6)) {
        return absl::InvalidArgumentError(absl::StrCat(what, ".direction must be orthonormal"));
      }
    }
  }
  return absl::OkStatus();
}

float SampleTrilinear(const Volume& volume, const Point3& p, float outside) {
  const ImageFrame& f = volume.frame;
  const Point3 c = f.PhysicalToIndex(p);
  if (!(c[0] >= 0 && c[1] >= 0 && c[2] >= 0 && c[0] <= f.size[0] - 1 && c[1] <= f.size[1] - 1 &&
        c[2] <= f.size[2] - 1)) {
    return outside;
  }
  int i0[3];
  double t[3];
  for (int a = 0; a < 3; ++a) {
    i0[a] = std::min(static_cast<int>(c[a]), std::max(f.size[a] - 2, 0));
    t[a] = f.size[a] > 1 ? c[a] - i0[a] : 0.0;
  }
  auto at = [&](int di, int dj, int dk) {
    return static_cast<double>(volume.At(std::min(i0[0] + di, f.size[0] - 1),
                                         std::min(i0[1] + dj, f.size[1] - 1),
                                         std::min(i0[2] + dk, f.size[2] - 1)));
  };
  const double c00 = at(0, 0, 0) * (1 - t[0]) + at(1, 0, 0) * t[0];
  const double c10 = at(0, 1, 0) * (1 - t[0]) + at(1, 1, 0) * t[0];
  const double c01 = at(0, 0, 1) * (1 - t[0]) + at(1, 0, 1) * t[0];
  const double c11 = at(0, 1, 1) * (1 - t[0]) + at(1, 1, 1) * t[0];
  const double c0 = c00 * (1 - t[1]) + c10 * t[1];
  const double c1 = c01 * (1 - t[1]) + c11 * t[1];
  return static_cast<float>(c0 * (1 - t[2]) + c1 * t[2]);
}

int32_t NearestLabel(const LabelImage& labels, const Point3& p) {
  const ImageFrame& f = labels.frame;
  const Point3 c = f.PhysicalToIndex(p);
  const long i = std::lround(c[0]), j = std::lround(c[1]), k = std::lround(c[2]);
  if (i < 0 || j < 0 || k < 0 || i >= f.size[0] || j >= f.size[1] || k >= f.size[2]) return 0;
  return labels.At(static_cast<int>(i), static_cast<int>(j), static_cast<int>(k));
}

}  // namespace ddm::volume

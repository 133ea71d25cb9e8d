// Region-based sizing fields with bounded gradient.
#include "ddm/engine/sizing_field.h"

#include <algorithm>
#include <cmath>

namespace ddm::engine {
namespace {

double Distance(const SizingRegion& r, const Vec3& p) {
  if (r.kind == SizingRegion::Kind::kHalfSpace) return std::max(0.0, r.offset - Dot(r.normal, p));
  const Vec3 q = r.box.Clamp(p);
  return Norm(p - q);
}

}  // namespace

double RegionSizing::EdgeLength(const Vec3& p) const {
  double fine = base_, coarse = base_;
  for (const SizingRegion& r : regions_) {
    const double d = Distance(r, p);
    if (r.edge_length < base_) {
      fine = std::min(fine, r.edge_length + grading_ * d);
    } else {
      coarse = std::max(coarse, r.edge_length - grading_ * d);
    }
  }
  // Finer regions win where a fine and a coarse one overlap.
  return fine < base_ ? fine : coarse;
}

double RegionSizing::MinEdgeLength() const {
  double h = base_;
  for (const SizingRegion& r : regions_) h = std::min(h, r.edge_length);
  return h;
}

RegionSizing RegionSizing::Scaled(double factor) const {
  std::vector<SizingRegion> regions = regions_;
  for (SizingRegion& r : regions) r.edge_length *= factor;
  return RegionSizing(base_ * factor, std::move(regions), grading_);
}

}  // namespace ddm::engine

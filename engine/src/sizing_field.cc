// Region-based sizing fields with bounded gradient.
#include "ddm/engine/sizing_field.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "ddm/engine/velocity_fields.h"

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

CurvatureSizing::CurvatureSizing(double h_min, double h_max, double accuracy, double grading)
    : h_min_(h_min), h_max_(h_max), accuracy_(accuracy), grading_(grading) {}

uint64_t CurvatureSizing::Key(int64_t x, int64_t y, int64_t z) const {
  return (static_cast<uint64_t>(x & 0x1fffff) << 42) | (static_cast<uint64_t>(y & 0x1fffff) << 21) |
         static_cast<uint64_t>(z & 0x1fffff);
}

void CurvatureSizing::Update(const InterfaceMesh& mesh) {
  const size_t n = mesh.num_vertices();
  std::vector<Vec3> lap;
  MeanCurvatureFlow::Laplacian(mesh, &lap);
  // κ per vertex, averaged over its one-ring (the Laplacian of noisy vertices is noisy).
  std::vector<double> kappa(n, 0.0), sum(n, 0.0);
  std::vector<int> count(n, 0);
  for (size_t i = 0; i < n; ++i) kappa[i] = 0.5 * Norm(lap[i]);
  for (const auto& t : mesh.triangles) {
    for (int a = 0; a < 3; ++a) {
      sum[t[a]] += kappa[t[(a + 1) % 3]];
      ++count[t[a]];
    }
  }
  positions_ = mesh.positions;
  h_.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const double k = count[i] > 0 ? 0.5 * (kappa[i] + sum[i] / count[i]) : kappa[i];
    h_[i] = std::clamp(k > 0 ? accuracy_ / k : h_max_, h_min_, h_max_);
  }
  cell_ = std::max(h_min_, (h_max_ - h_min_) / std::max(grading_, 1e-6));
  keys_.resize(n);
  order_.resize(n);
  std::iota(order_.begin(), order_.end(), 0u);
  auto key_of = [this](const Vec3& p) {
    return Key(static_cast<int64_t>(std::floor(p.x / cell_)),
               static_cast<int64_t>(std::floor(p.y / cell_)),
               static_cast<int64_t>(std::floor(p.z / cell_)));
  };
  std::vector<uint64_t> k(n);
  for (size_t i = 0; i < n; ++i) k[i] = key_of(positions_[i]);
  std::sort(order_.begin(), order_.end(), [&k](uint32_t a, uint32_t b) { return k[a] < k[b]; });
  for (size_t i = 0; i < n; ++i) keys_[i] = k[order_[i]];
}

double CurvatureSizing::EdgeLength(const Vec3& p) const {
  double h = h_max_;
  const int64_t cx = static_cast<int64_t>(std::floor(p.x / cell_)),
                cy = static_cast<int64_t>(std::floor(p.y / cell_)),
                cz = static_cast<int64_t>(std::floor(p.z / cell_));
  for (int64_t dz = -1; dz <= 1; ++dz) {
    for (int64_t dy = -1; dy <= 1; ++dy) {
      for (int64_t dx = -1; dx <= 1; ++dx) {
        const uint64_t key = Key(cx + dx, cy + dy, cz + dz);
        auto [lo, hi] = std::equal_range(keys_.begin(), keys_.end(), key);
        for (auto it = lo; it != hi; ++it) {
          const uint32_t v = order_[it - keys_.begin()];
          h = std::min(h, h_[v] + grading_ * Norm(p - positions_[v]));
        }
      }
    }
  }
  return scale_ * h;
}

}  // namespace ddm::engine

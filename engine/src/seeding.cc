// Sphere and label-image boundary sampling.
#include "seeding.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "absl/container/flat_hash_map.h"

namespace ddm::engine::internal {
namespace {

uint64_t SplitMix(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

double DistanceToSphere(const SphereSeed& s, const Vec3& p) {
  return Norm(p - s.center) - s.radius;
}

// A hash grid that rejects points closer than `radius` to an accepted one. Each cell is a list
// threaded through one array of the accepted points (no allocation per cell).
class PoissonFilter {
 public:
  explicit PoissonFilter(double radius) : r_(radius), inv_(1.0 / radius) {}
  bool Accept(const Vec3& p) {
    const int64_t cx = Cell(p.x), cy = Cell(p.y), cz = Cell(p.z);
    for (int64_t dz = -1; dz <= 1; ++dz) {
      for (int64_t dy = -1; dy <= 1; ++dy) {
        for (int64_t dx = -1; dx <= 1; ++dx) {
          auto it = heads_.find(Key(cx + dx, cy + dy, cz + dz));
          if (it == heads_.end()) continue;
          for (uint32_t q = it->second; q != kNone; q = next_[q]) {
            if (Norm(points_[q] - p) < r_) return false;
          }
        }
      }
    }
    auto [it, inserted] = heads_.try_emplace(Key(cx, cy, cz), kNone);
    next_.push_back(it->second);
    it->second = static_cast<uint32_t>(points_.size());
    points_.push_back(p);
    return true;
  }

 private:
  int64_t Cell(double v) const { return static_cast<int64_t>(std::floor(v * inv_)); }
  static uint64_t Key(int64_t x, int64_t y, int64_t z) {
    return (static_cast<uint64_t>(x & 0x1fffff) << 42) |
           (static_cast<uint64_t>(y & 0x1fffff) << 21) | static_cast<uint64_t>(z & 0x1fffff);
  }
  static constexpr uint32_t kNone = 0xffffffffu;
  double r_, inv_;
  absl::flat_hash_map<uint64_t, uint32_t> heads_;  // Cell -> its latest point.
  std::vector<Vec3> points_;                       // Accepted points.
  std::vector<uint32_t> next_;                     // Per point: the previous one of its cell.
};

// Samples between two polls of the caller's ShouldStop.
constexpr int64_t kPollEvery = 16384;

}  // namespace

double HashUnit(uint64_t key) { return (SplitMix(key) >> 11) * (1.0 / 9007199254740992.0); }

int32_t SeedLabelAt(const std::vector<SphereSeed>& seeds, const Vec3& p) {
  for (const SphereSeed& s : seeds) {
    if (DistanceToSphere(s, p) < 0) return s.label;
  }
  return 0;
}

absl::StatusOr<std::vector<Vec3>> SampleSpheres(const std::vector<SphereSeed>& all_seeds,
                                                const SizingField& sizing, const Box3& domain,
                                                double jitter, const ShouldStop& stop) {
  // Exact duplicates add nothing (and would hide each other's samples).
  std::vector<SphereSeed> seeds;
  for (const SphereSeed& s : all_seeds) {
    bool duplicate = false;
    for (const SphereSeed& t : seeds) {
      duplicate |= t.center == s.center && t.radius == s.radius && t.label == s.label;
    }
    if (!duplicate) seeds.push_back(s);
  }
  std::vector<Vec3> points;
  PoissonFilter filter(0.5 * sizing.MinEdgeLength());
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (size_t s = 0; s < seeds.size(); ++s) {
    if (StopNow(stop)) return ConstructionStopped();
    const SphereSeed& seed = seeds[s];
    // Spacing at the seed (a sphere small against the sizing field's gradient).
    const double h = sizing.EdgeLength(seed.center);
    // Hexagonal packing at spacing h covers (√3/2) h² per point.
    const double area = 4 * M_PI * seed.radius * seed.radius;
    const int64_t count = std::max<int64_t>(8, std::llround(area / (std::sqrt(3.0) / 2 * h * h)));
    for (int64_t i = 0; i < count; ++i) {
      if (i % kPollEvery == kPollEvery - 1 && StopNow(stop)) return ConstructionStopped();
      const double z = 1.0 - (2.0 * i + 1.0) / count;
      const double rho = std::sqrt(std::max(0.0, 1.0 - z * z));
      const double phi = golden * i;
      const uint64_t key = (static_cast<uint64_t>(s) << 40) ^ static_cast<uint64_t>(i);
      const double r = seed.radius + jitter * h * (2 * HashUnit(key) - 1);
      const Vec3 p = seed.center + Vec3{rho * std::cos(phi), rho * std::sin(phi), z} * r;
      bool boundary = true;
      for (size_t o = 0; o < seeds.size() && boundary; ++o) {
        if (o == s) continue;
        const bool inside = DistanceToSphere(seeds[o], p) < 0;
        if (inside && (o < s || seeds[o].label == seed.label)) boundary = false;
      }
      // Samples outside the domain are projected onto its boundary (where they sample the
      // ball's cut by the box), then thinned so that no two are closer than h/2.
      if (boundary && filter.Accept(domain.Clamp(p))) points.push_back(domain.Clamp(p));
    }
  }
  return points;
}

absl::StatusOr<std::vector<Vec3>> SampleLabelBoundaries(const volume::LabelImage& image,
                                                        const SizingField& sizing,
                                                        const Box3& domain,
                                                        const ShouldStop& stop) {
  std::vector<Vec3> points;
  PoissonFilter filter(0.6 * sizing.MinEdgeLength());
  const int nx = image.frame.size[0], ny = image.frame.size[1], nz = image.frame.size[2];
  uint64_t key = 0;
  for (int k = 0; k < nz; ++k) {
    if (StopNow(stop)) return ConstructionStopped();
    for (int j = 0; j < ny; ++j) {
      for (int i = 0; i < nx; ++i) {
        const int32_t l = image.At(i, j, k);
        const int next[3][3] = {{i + 1, j, k}, {i, j + 1, k}, {i, j, k + 1}};
        for (int axis = 0; axis < 3; ++axis) {
          ++key;
          const int* q = next[axis];
          if (q[0] >= nx || q[1] >= ny || q[2] >= nz) continue;
          if (image.At(q[0], q[1], q[2]) == l) continue;
          // The boundary crosses the segment between the two voxel centres.
          const double s = 0.3 + 0.4 * HashUnit(key);
          const Vec3 p = ToVec3(image.frame.IndexToPhysical(i + s * (q[0] - i), j + s * (q[1] - j),
                                                            k + s * (q[2] - k)));
          if (!domain.Contains(p)) continue;
          if (filter.Accept(p)) points.push_back(p);
        }
      }
    }
  }
  return points;
}

}  // namespace ddm::engine::internal

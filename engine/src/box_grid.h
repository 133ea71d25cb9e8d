// A uniform grid of buckets over a box, each listing the items whose bounding boxes overlap it
// (compressed rows). Built in batch; answers "which items may contain x" in O(1) expected.
#ifndef DDM_ENGINE_SRC_BOX_GRID_H_
#define DDM_ENGINE_SRC_BOX_GRID_H_

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#include "ddm/engine/geometry.h"

namespace ddm::engine::internal {

class BoxGrid {
 public:
  // Empties the grid and covers `extent` with about `target_buckets` cubic-ish buckets.
  void Reset(const Box3& extent, size_t target_buckets) {
    extent_ = extent;
    Vec3 e = extent.Extent();
    // An empty extent (no cells: lo = +inf, hi = -inf) or a flat one gets one bucket per axis.
    for (double* x : {&e.x, &e.y, &e.z}) {
      if (!(*x > 0) || !std::isfinite(*x)) *x = 0;
    }
    const double volume = std::max(e.x, 1e-100) * std::max(e.y, 1e-100) * std::max(e.z, 1e-100);
    const double side = std::cbrt(volume / std::max<size_t>(target_buckets, 1));
    // Buckets along an axis: ceil(q) within [1, 1024], NaN and infinities included.
    auto buckets = [](double q) {
      return q >= 1024 ? 1024 : q > 1 ? static_cast<int>(std::ceil(q)) : 1;
    };
    dims_[0] = buckets(e.x / side);
    dims_[1] = buckets(e.y / side);
    dims_[2] = buckets(e.z / side);
    inv_[0] = e.x > 0 ? dims_[0] / e.x : 0;
    inv_[1] = e.y > 0 ? dims_[1] / e.y : 0;
    inv_[2] = e.z > 0 ? dims_[2] / e.z : 0;
    pairs_.clear();
    offsets_.clear();
    items_.clear();
  }

  // Bucket range [lo, hi] (inclusive) overlapped by a box; false when it misses the extent.
  bool Range(const Box3& b, std::array<int, 3>* lo, std::array<int, 3>* hi) const {
    if (b.hi.x < extent_.lo.x || b.lo.x > extent_.hi.x || b.hi.y < extent_.lo.y ||
        b.lo.y > extent_.hi.y || b.hi.z < extent_.lo.z || b.lo.z > extent_.hi.z) {
      return false;
    }
    (*lo)[0] = Coord(b.lo.x, 0);
    (*lo)[1] = Coord(b.lo.y, 1);
    (*lo)[2] = Coord(b.lo.z, 2);
    (*hi)[0] = Coord(b.hi.x, 0);
    (*hi)[1] = Coord(b.hi.y, 1);
    (*hi)[2] = Coord(b.hi.z, 2);
    return true;
  }

  // Adds `item` to every bucket its box overlaps (before Finish()).
  void Add(const Box3& box, uint32_t item) {
    std::array<int, 3> lo, hi;
    if (!Range(box, &lo, &hi)) return;
    for (int k = lo[2]; k <= hi[2]; ++k) {
      for (int j = lo[1]; j <= hi[1]; ++j) {
        for (int i = lo[0]; i <= hi[0]; ++i) pairs_.push_back({Index(i, j, k), item});
      }
    }
  }

  // Builds the compressed rows (a counting sort: items keep their insertion order per bucket).
  void Finish() {
    const size_t n = static_cast<size_t>(dims_[0]) * dims_[1] * dims_[2];
    offsets_.assign(n + 1, 0);
    for (const auto& p : pairs_) ++offsets_[p.first + 1];
    for (size_t b = 0; b < n; ++b) offsets_[b + 1] += offsets_[b];
    items_.resize(pairs_.size());
    cursor_.assign(offsets_.begin(), offsets_.end() - 1);
    for (const auto& p : pairs_) items_[cursor_[p.first]++] = p.second;
    pairs_.clear();
  }

  bool empty() const { return items_.empty(); }

  // Items of the bucket containing `p` as [begin, end); empty outside the extent.
  std::pair<const uint32_t*, const uint32_t*> At(const Vec3& p) const {
    if (items_.empty() || !extent_.Contains(p)) return {nullptr, nullptr};
    const uint32_t b = Index(Coord(p.x, 0), Coord(p.y, 1), Coord(p.z, 2));
    return {items_.data() + offsets_[b], items_.data() + offsets_[b + 1]};
  }

  // Whether any bucket overlapped by `box` holds an item.
  bool Overlaps(const Box3& box) const {
    std::array<int, 3> lo, hi;
    if (items_.empty() || !Range(box, &lo, &hi)) return false;
    for (int k = lo[2]; k <= hi[2]; ++k) {
      for (int j = lo[1]; j <= hi[1]; ++j) {
        for (int i = lo[0]; i <= hi[0]; ++i) {
          const uint32_t b = Index(i, j, k);
          if (offsets_[b + 1] != offsets_[b]) return true;
        }
      }
    }
    return false;
  }

 private:
  int Coord(double v, int axis) const {
    const double lo = axis == 0 ? extent_.lo.x : axis == 1 ? extent_.lo.y : extent_.lo.z;
    // Clamped as a double: a point far outside (or NaN, for an empty extent) casts no
    // out-of-range value to int.
    const double q = (v - lo) * inv_[axis];
    if (!(q > 0)) return 0;
    return q >= dims_[axis] - 1 ? dims_[axis] - 1 : static_cast<int>(q);
  }
  uint32_t Index(int i, int j, int k) const {
    return static_cast<uint32_t>((k * dims_[1] + j) * dims_[0] + i);
  }

  Box3 extent_;
  std::array<int, 3> dims_ = {1, 1, 1};
  std::array<double, 3> inv_ = {1, 1, 1};
  std::vector<std::pair<uint32_t, uint32_t>> pairs_;
  std::vector<uint32_t> offsets_;
  std::vector<uint32_t> items_;
  std::vector<uint32_t> cursor_;
};

}  // namespace ddm::engine::internal

#endif  // DDM_ENGINE_SRC_BOX_GRID_H_

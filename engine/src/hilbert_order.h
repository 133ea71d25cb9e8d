// Hilbert-curve order of points in O(n): each point's index along a 3D Hilbert curve on a
// 2^kHilbertBits grid over a box (Skilling's transpose algorithm), then an LSD radix sort of the
// keys. Consecutive cells of the curve share a face, so queries visited in this order stay near
// each other — what CGAL::hilbert_sort gives, without its O(n log n) median splits.
#ifndef DDM_ENGINE_SRC_HILBERT_ORDER_H_
#define DDM_ENGINE_SRC_HILBERT_ORDER_H_

#include <algorithm>
#include <array>
#include <cstdint>
#include <vector>

#include "ddm/engine/geometry.h"

namespace ddm::engine::internal {

// Grid cells per axis: 2^10 (a 256 mm domain in 0.25 mm cells). Points in one cell keep their
// input order.
inline constexpr int kHilbertBits = 10;

// The index of grid cell `x` (each coordinate in [0, 2^bits)) along the Hilbert curve, 3·bits
// bits (J. Skilling, "Programming the Hilbert curve", AIP Conf. Proc. 707, 2004).
inline uint64_t HilbertIndex(std::array<uint32_t, 3> x, int bits) {
  const uint32_t top = uint32_t{1} << (bits - 1);
  // Inverse undo of the curve's rotations and reflections, from the top bit down.
  for (uint32_t q = top; q > 1; q >>= 1) {
    const uint32_t p = q - 1;
    for (int i = 0; i < 3; ++i) {
      if (x[i] & q) {
        x[0] ^= p;  // Invert the low bits of x[0].
      } else {
        const uint32_t t = (x[0] ^ x[i]) & p;  // Exchange the low bits of x[0] and x[i].
        x[0] ^= t;
        x[i] ^= t;
      }
    }
  }
  // Gray encode.
  x[1] ^= x[0];
  x[2] ^= x[1];
  uint32_t t = 0;
  for (uint32_t q = top; q > 1; q >>= 1) {
    if (x[2] & q) t ^= q - 1;
  }
  for (uint32_t& c : x) c ^= t;
  // The transposed index: bit b of x[0], x[1], x[2] are the index's bits 3b+2, 3b+1, 3b.
  uint64_t index = 0;
  for (int b = bits - 1; b >= 0; --b) {
    for (int i = 0; i < 3; ++i) index = (index << 1) | ((x[i] >> b) & 1);
  }
  return index;
}

// The grid cell of `p` in `box` (clamped to it), kHilbertBits per axis.
inline std::array<uint32_t, 3> HilbertCell(const Vec3& p, const Box3& box) {
  const Vec3 e = box.Extent();
  const double lo[3] = {box.lo.x, box.lo.y, box.lo.z}, ext[3] = {e.x, e.y, e.z},
               v[3] = {p.x, p.y, p.z};
  constexpr double kCells = double{1 << kHilbertBits};
  std::array<uint32_t, 3> c;
  for (int i = 0; i < 3; ++i) {
    const double u = ext[i] > 0 ? (v[i] - lo[i]) / ext[i] * kCells : 0.0;
    c[i] = static_cast<uint32_t>(std::clamp(u, 0.0, kCells - 1));  // NaN-free: p is clamped.
  }
  return c;
}

// Sorts `items` (key << 32 | input index, key < 2^(3·kHilbertBits)) by key, stably, with an LSD
// radix sort of kHilbertBits bits a pass; `scratch` is reused.
inline void RadixSortByKey(std::vector<uint64_t>* items, std::vector<uint64_t>* scratch) {
  constexpr int kDigit = kHilbertBits;
  constexpr size_t kBuckets = size_t{1} << kDigit;
  scratch->resize(items->size());
  std::array<uint32_t, kBuckets> count;
  for (int pass = 0; pass < 3; ++pass) {
    const int shift = 32 + pass * kDigit;
    count.fill(0);
    for (const uint64_t v : *items) ++count[(v >> shift) & (kBuckets - 1)];
    uint32_t start = 0;
    for (uint32_t& c : count) {
      const uint32_t n = c;
      c = start;
      start += n;
    }
    for (const uint64_t v : *items) (*scratch)[count[(v >> shift) & (kBuckets - 1)]++] = v;
    items->swap(*scratch);
  }
}

}  // namespace ddm::engine::internal

#endif  // DDM_ENGINE_SRC_HILBERT_ORDER_H_

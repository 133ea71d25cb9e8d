// The Hilbert order of the labelling step: the curve visits every grid cell once, each step to a
// face neighbour, and the radix sort orders by key and keeps ties in input order.
#include "hilbert_order.h"

#include <algorithm>
#include <cstdlib>
#include <random>
#include <set>
#include <vector>

#include "gtest/gtest.h"

namespace ddm::engine::internal {
namespace {

TEST(HilbertOrderTest, TheCurveVisitsEveryCellOnceByFaceSteps) {
  for (const int bits : {1, 2, 3, 5}) {
    const uint32_t n = uint32_t{1} << bits;
    std::vector<std::array<uint32_t, 3>> by_index(size_t{n} * n * n, {~0u, ~0u, ~0u});
    for (uint32_t z = 0; z < n; ++z) {
      for (uint32_t y = 0; y < n; ++y) {
        for (uint32_t x = 0; x < n; ++x) {
          const uint64_t i = HilbertIndex({x, y, z}, bits);
          ASSERT_LT(i, by_index.size());
          ASSERT_EQ(by_index[i][0], ~0u) << "two cells with index " << i;
          by_index[i] = {x, y, z};
        }
      }
    }
    EXPECT_EQ(by_index[0], (std::array<uint32_t, 3>{0, 0, 0}));
    for (size_t i = 1; i < by_index.size(); ++i) {
      int steps = 0;
      for (int a = 0; a < 3; ++a) {
        steps += std::abs(static_cast<int>(by_index[i][a]) - static_cast<int>(by_index[i - 1][a]));
      }
      ASSERT_EQ(steps, 1) << "bits " << bits << ", index " << i;
    }
  }
}

TEST(HilbertOrderTest, AtTheProductionResolutionIndicesAreDistinctAndInRange) {
  // 2^30 cells cannot all be listed: 200k random distinct cells get distinct indices < 2^30 (the
  // curve's face steps are checked on whole grids above).
  std::mt19937 rng(3);
  std::uniform_int_distribution<uint32_t> c(0, (1u << kHilbertBits) - 1);
  std::set<std::array<uint32_t, 3>> cells;
  std::set<uint64_t> indices;
  while (cells.size() < 200000) {
    const std::array<uint32_t, 3> x{c(rng), c(rng), c(rng)};
    if (!cells.insert(x).second) continue;
    const uint64_t i = HilbertIndex(x, kHilbertBits);
    ASSERT_LT(i, uint64_t{1} << (3 * kHilbertBits));
    ASSERT_TRUE(indices.insert(i).second) << "two cells with index " << i;
  }
  EXPECT_EQ(HilbertIndex({0, 0, 0}, kHilbertBits), 0u);
}

TEST(HilbertOrderTest, TheRadixSortIsAStableSortByKey) {
  std::mt19937_64 rng(7);
  std::vector<uint64_t> items, scratch;
  for (uint32_t i = 0; i < 100000; ++i) {
    // 5000 distinct keys spread over all 30 bits, so that ties are common and every pass counts.
    const uint64_t key = (rng() % 5000) * 214013 % (uint64_t{1} << (3 * kHilbertBits));
    items.push_back(key << 32 | i);
  }
  std::vector<uint64_t> expected = items;
  std::stable_sort(expected.begin(), expected.end(),
                   [](uint64_t a, uint64_t b) { return (a >> 32) < (b >> 32); });
  RadixSortByKey(&items, &scratch);
  EXPECT_EQ(items, expected);
}

TEST(HilbertOrderTest, PointsOutsideTheBoxGoToItsBorderCells) {
  const Box3 box{{0, 0, 0}, {1, 2, 4}};
  EXPECT_EQ(HilbertCell({-5, 0.5, 99}, box), (std::array<uint32_t, 3>{0, 256, 1023}));
  EXPECT_EQ(HilbertCell({1, 2, 4}, box), (std::array<uint32_t, 3>{1023, 1023, 1023}));
}

}  // namespace
}  // namespace ddm::engine::internal

// BoxTree answers exactly what a scan of all boxes answers (which boxes contain a point, whether
// any box overlaps a box), for random, equal, flat and nested boxes, in a fixed order.
#include "box_tree.h"

#include <random>
#include <vector>

#include "gtest/gtest.h"

namespace ddm::engine::internal {
namespace {

bool Touch(const Box3& a, const Box3& b) {
  return a.lo.x <= b.hi.x && b.lo.x <= a.hi.x && a.lo.y <= b.hi.y && b.lo.y <= a.hi.y &&
         a.lo.z <= b.hi.z && b.lo.z <= a.hi.z;
}

std::vector<Box3> MixedBoxes(int n, std::mt19937_64* rng) {
  std::uniform_real_distribution<double> u(0, 10), size(0, 2);
  std::vector<Box3> boxes;
  for (int i = 0; i < n; ++i) {
    const Vec3 lo{u(*rng), u(*rng), u(*rng)};
    Vec3 e{size(*rng), size(*rng), size(*rng)};
    switch (i % 5) {
      case 0:  // A flat sliver across the whole box, as on a domain face.
        e = {10, 10, 0};
        boxes.push_back({{0, 0, lo.z}, {10, 10, lo.z}});
        continue;
      case 1:  // The same box as the previous item.
        if (!boxes.empty()) {
          boxes.push_back(boxes.back());
          continue;
        }
        break;
      case 2:  // A point.
        e = {0, 0, 0};
        break;
      default:
        break;
    }
    boxes.push_back({lo, lo + e});
  }
  return boxes;
}

TEST(BoxTreeTest, ContainingAndOverlapsMatchAScan) {
  std::mt19937_64 rng(7);
  for (const int n : {0, 1, 3, 4, 5, 17, 1000}) {
    const std::vector<Box3> boxes = MixedBoxes(n, &rng);
    BoxTree tree;
    tree.Build(boxes);
    EXPECT_EQ(tree.empty(), n == 0);
    std::uniform_real_distribution<double> u(-1, 11);
    int hits = 0;
    for (int q = 0; q < 2000; ++q) {
      // Half the queries on box corners: the boundary counts as inside.
      Vec3 p{u(rng), u(rng), u(rng)};
      if (q % 2 == 0 && n > 0) p = q % 4 == 0 ? boxes[q % n].lo : boxes[q % n].hi;
      std::vector<uint32_t> expected, got, again;
      for (uint32_t i = 0; i < boxes.size(); ++i) {
        if (boxes[i].Contains(p)) expected.push_back(i);
      }
      tree.ForEachContaining(p, [&](uint32_t i) {
        got.push_back(i);
        return true;
      });
      tree.ForEachContaining(p, [&](uint32_t i) {
        again.push_back(i);
        return true;
      });
      EXPECT_EQ(got, again);  // A fixed order.
      std::sort(got.begin(), got.end());
      ASSERT_EQ(got, expected) << "n=" << n << " query " << q;
      hits += !expected.empty();
      // Stopping at the first answer visits one.
      int visited = 0;
      tree.ForEachContaining(p, [&](uint32_t) { return ++visited < 1; });
      EXPECT_EQ(visited, expected.empty() ? 0 : 1);
      // Overlaps against a small box around p.
      const Box3 b{p - Vec3{0.1, 0.1, 0.1}, p + Vec3{0.1, 0.1, 0.1}};
      bool any = false;
      for (const Box3& c : boxes) any = any || Touch(b, c);
      EXPECT_EQ(tree.Overlaps(b), any);
    }
    if (n >= 17) EXPECT_GT(hits, 100);  // The queries did meet boxes.
  }
}

TEST(BoxTreeTest, ManyLongFlatBoxesNeedMemoryPerBoxOnly) {
  // 200 000 face-spanning slivers: a uniform grid would list each in every bucket it crosses.
  std::vector<Box3> boxes;
  for (int i = 0; i < 200000; ++i) {
    const double z = (i % 1000) * 1e-3;
    boxes.push_back({{0, 0, z}, {100, 100, z}});
  }
  BoxTree tree;
  tree.Build(boxes);
  int found = 0;
  tree.ForEachContaining({50, 50, 0.5}, [&](uint32_t i) {
    EXPECT_DOUBLE_EQ(boxes[i].lo.z, 0.5);
    ++found;
    return true;
  });
  EXPECT_EQ(found, 200);
  EXPECT_FALSE(tree.Overlaps({{0, 0, 1.5}, {100, 100, 2}}));
  EXPECT_TRUE(tree.Overlaps({{99, 99, 0.999}, {200, 200, 2}}));
}

}  // namespace
}  // namespace ddm::engine::internal

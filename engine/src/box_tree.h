// A bounding-volume hierarchy over axis-aligned boxes: "which boxes contain x" and "does any box
// overlap b" in O(log n + answers), memory O(n) whatever the boxes' shapes. (A uniform grid of
// buckets needed memory per box and bucket crossed: gigabytes for the long flat slivers of an
// interface lying on the domain's faces.)
#ifndef DDM_ENGINE_SRC_BOX_TREE_H_
#define DDM_ENGINE_SRC_BOX_TREE_H_

#include <algorithm>
#include <cstdint>
#include <vector>

#include "ddm/engine/geometry.h"

namespace ddm::engine::internal {

class BoxTree {
 public:
  BoxTree() = default;
  // It points at the caller's boxes: a copy would point at the original's.
  BoxTree(const BoxTree&) = delete;
  BoxTree& operator=(const BoxTree&) = delete;

  // Replaces the contents: item i has the box boxes[i]. O(n log n); reuses its buffers.
  void Build(const std::vector<Box3>& boxes) {
    nodes_.clear();
    items_.resize(boxes.size());
    for (uint32_t i = 0; i < items_.size(); ++i) items_[i] = i;
    boxes_ = &boxes;
    if (!boxes.empty()) BuildNode(0, static_cast<uint32_t>(boxes.size()));
  }

  bool empty() const { return nodes_.empty(); }

  // Calls f(item) for the items whose boxes contain p (boundary included), in a fixed order,
  // until f returns false. Allocates nothing.
  template <typename F>
  void ForEachContaining(const Vec3& p, F&& f) const {
    if (nodes_.empty()) return;
    uint32_t stack[kMaxDepth];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
      const Node& n = nodes_[stack[--top]];
      if (!n.box.Contains(p)) continue;
      if (n.count > 0) {
        for (uint32_t i = n.first; i < n.first + n.count; ++i) {
          if ((*boxes_)[items_[i]].Contains(p) && !f(items_[i])) return;
        }
      } else {
        stack[top++] = n.first;                                     // Right child.
        stack[top++] = static_cast<uint32_t>(&n - &nodes_[0]) + 1;  // Left child.
      }
    }
  }

  // Whether any item's box overlaps `b` (boundary included).
  bool Overlaps(const Box3& b) const {
    if (nodes_.empty()) return false;
    uint32_t stack[kMaxDepth];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
      const uint32_t at = stack[--top];
      const Node& n = nodes_[at];
      if (!Touch(n.box, b)) continue;
      if (n.count > 0) {
        for (uint32_t i = n.first; i < n.first + n.count; ++i) {
          if (Touch((*boxes_)[items_[i]], b)) return true;
        }
      } else {
        stack[top++] = n.first;
        stack[top++] = at + 1;
      }
    }
    return false;
  }

 private:
  // Median splits halve the item count, so the depth stays below log2(n) + 2 < 40 for 32-bit
  // counts; the traversal stack holds at most one pending right child per level.
  static constexpr int kMaxDepth = 64;
  static constexpr uint32_t kLeafItems = 4;

  struct Node {
    Box3 box;            // Union of the boxes below.
    uint32_t first = 0;  // Leaf: first index into items_; inner node: the right child's index.
    uint32_t count = 0;  // Leaf: its number of items; 0 for an inner node (left child: next).
  };

  static bool Touch(const Box3& a, const Box3& b) {
    return a.lo.x <= b.hi.x && b.lo.x <= a.hi.x && a.lo.y <= b.hi.y && b.lo.y <= a.hi.y &&
           a.lo.z <= b.hi.z && b.lo.z <= a.hi.z;
  }

  static double Centre(const Box3& b, int axis) {
    return axis == 0 ? b.lo.x + b.hi.x : axis == 1 ? b.lo.y + b.hi.y : b.lo.z + b.hi.z;
  }

  uint32_t BuildNode(uint32_t begin, uint32_t end) {
    const std::vector<Box3>& boxes = *boxes_;
    const uint32_t at = static_cast<uint32_t>(nodes_.size());
    nodes_.emplace_back();
    Box3 box = boxes[items_[begin]];
    Box3 centres{{Centre(box, 0), Centre(box, 1), Centre(box, 2)},
                 {Centre(box, 0), Centre(box, 1), Centre(box, 2)}};
    for (uint32_t i = begin + 1; i < end; ++i) {
      const Box3& b = boxes[items_[i]];
      box.lo = {std::min(box.lo.x, b.lo.x), std::min(box.lo.y, b.lo.y), std::min(box.lo.z, b.lo.z)};
      box.hi = {std::max(box.hi.x, b.hi.x), std::max(box.hi.y, b.hi.y), std::max(box.hi.z, b.hi.z)};
      const Vec3 c{Centre(b, 0), Centre(b, 1), Centre(b, 2)};
      centres.lo = {std::min(centres.lo.x, c.x), std::min(centres.lo.y, c.y),
                    std::min(centres.lo.z, c.z)};
      centres.hi = {std::max(centres.hi.x, c.x), std::max(centres.hi.y, c.y),
                    std::max(centres.hi.z, c.z)};
    }
    nodes_[at].box = box;
    if (end - begin <= kLeafItems) {
      std::sort(items_.begin() + begin, items_.begin() + end);  // A fixed order within a leaf.
      nodes_[at].first = begin;
      nodes_[at].count = end - begin;
      return at;
    }
    // Split at the median centre along the axis where the centres spread most (the item index
    // breaks ties, so equal boxes still halve and the result does not depend on the library).
    const Vec3 spread = centres.Extent();
    const int axis = spread.x >= spread.y && spread.x >= spread.z ? 0
                     : spread.y >= spread.z                       ? 1
                                                                  : 2;
    const uint32_t mid = begin + (end - begin) / 2;
    std::nth_element(items_.begin() + begin, items_.begin() + mid, items_.begin() + end,
                     [&boxes, axis](uint32_t a, uint32_t b) {
                       const double ca = Centre(boxes[a], axis), cb = Centre(boxes[b], axis);
                       return ca < cb || (ca == cb && a < b);
                     });
    BuildNode(begin, mid);  // The left child is at + 1.
    const uint32_t right = BuildNode(mid, end);
    nodes_[at].first = right;
    nodes_[at].count = 0;
    return at;
  }

  const std::vector<Box3>* boxes_ = nullptr;  // The boxes of the last Build (kept by the caller).
  std::vector<Node> nodes_;                   // Depth-first: a node's left child follows it.
  std::vector<uint32_t> items_;               // Item indices, grouped by leaf.
};

}  // namespace ddm::engine::internal

#endif  // DDM_ENGINE_SRC_BOX_TREE_H_

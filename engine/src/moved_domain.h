// Ω_{n+1} (paper Eq. 3): the union of the previous triangulation's labelled cells after their
// vertices moved, without the inverted ones, and the query "which label covers point x".
#ifndef DDM_ENGINE_SRC_MOVED_DOMAIN_H_
#define DDM_ENGINE_SRC_MOVED_DOMAIN_H_

#include <cstdint>
#include <mutex>
#include <vector>

#include "box_tree.h"
#include "cgal_types.h"
#include "ddm/engine/snapshot.h"
#include "predicates.h"

namespace ddm::engine::internal {

// How a point is answered. The moved triangulation covers its fixed convex hull (the frame)
// with degree one, so a point inside no inverted cell lies in exactly one positively oriented
// moved cell: a walk through the moved cells finds it. Points inside inverted cells lie in
// 1 + m positive cells (overlaps, e.g. two objects pushed into each other); they are answered
// from a box tree of the positive labelled cells near inverted ones, with the rule: the label
// covering x most often; ties to the label whose cell holds x deepest (geometry: no label and
// no side is preferred). Points on facets are decided by a symbolic
// perturbation (predicates.h), inward on the domain's faces, so every answer is exact and
// deterministic.
class MovedDomain {
 public:
  // Computes the orientation of every finite cell of `tr`, whose vertices already carry their
  // moved positions (so it is no longer a valid Delaunay triangulation), stores it in the
  // cells' info and indexes the inverted cells. `domain`: the model's (queries on its faces
  // are perturbed into it).
  void Build(const Delaunay& tr, const Box3& domain, StepCounters* counters);

  // One thread's walk state: the walks' pseudo-random facet order and scratch space. Answers do
  // not depend on it (every point is in exactly one place), only the walks' paths do.
  struct Walker {
    uint64_t rng = 0x9E3779B97F4A7C15ull;
    std::vector<CellHandle> scratch;
  };

  // Label of Ω_{n+1} at `x`, walking from the old cell `*hint`; on return `*hint` is the moved
  // cell that contains x when the walk found one (a good start for a nearby query). Threads may
  // call it at once, each with its own walker and counters.
  int32_t LabelAt(const Point& x, CellHandle* hint, Walker* walker, StepCounters* counters) const;

 private:
  // +1 when x lies in the moved cell c (perturbed), else the index of a facet that separates.
  int Separating(CellHandle c, const Point& x, const Perturbation& p, unsigned first) const;
  bool Contains(CellHandle c, const Point& x, const Perturbation& p) const;
  int32_t LabelFromOverlaps(const Point& x, const Perturbation& p,
                            const std::vector<CellHandle>& candidates,
                            StepCounters* counters) const;
  static const Point& P(CellHandle c, int i) { return c->vertex(i)->point(); }

  const Delaunay* tr_ = nullptr;
  Box3 domain_;
  std::vector<CellHandle> inverted_;  // Inverted moved cells.
  std::vector<Box3> inverted_boxes_;  // Their bounding boxes (a cheap reject before Contains).
  BoxTree inverted_tree_;             // Over inverted_boxes_.
  std::vector<CellHandle> overlap_;   // Positive labelled cells whose boxes meet inverted ones.
  std::vector<Box3> overlap_boxes_;   // Their bounding boxes.
  BoxTree overlap_tree_;              // Over overlap_boxes_.
  // All positive labelled cells (for walk fallbacks), listed by the first fallback.
  mutable std::mutex labelled_mutex_;
  mutable bool labelled_ready_ = false;
  mutable std::vector<CellHandle> labelled_;
};

}  // namespace ddm::engine::internal

#endif  // DDM_ENGINE_SRC_MOVED_DOMAIN_H_

// Ω_{n+1}: moved-cell orientations, the inverted-cell index and the perturbed point walk.
#include "moved_domain.h"

#include <CGAL/Triangulation_utils_3.h>

#include <algorithm>
#include <map>

#include "predicates.h"

namespace ddm::engine::internal {
namespace {

constexpr int kMaxWalkSteps = 4096;

Box3 CellBox(const Point& a, const Point& b, const Point& c, const Point& d) {
  Box3 box{ToVec(a), ToVec(a)};
  for (const Point* p : {&b, &c, &d}) {
    box.lo.x = std::min(box.lo.x, p->x());
    box.lo.y = std::min(box.lo.y, p->y());
    box.lo.z = std::min(box.lo.z, p->z());
    box.hi.x = std::max(box.hi.x, p->x());
    box.hi.y = std::max(box.hi.y, p->y());
    box.hi.z = std::max(box.hi.z, p->z());
  }
  return box;
}

}  // namespace

void MovedDomain::Build(const Delaunay& tr, const Box3& domain, StepCounters* counters) {
  tr_ = &tr;
  domain_ = domain;
  inverted_.clear();
  inverted_boxes_.clear();
  overlap_.clear();
  labelled_.clear();
  labelled_ready_ = false;
  overlap_boxes_.clear();
  for (auto c = tr.finite_cells_begin(); c != tr.finite_cells_end(); ++c) {
    const CGAL::Orientation o = CGAL::orientation(P(c, 0), P(c, 1), P(c, 2), P(c, 3));
    c->info().moved = o == CGAL::POSITIVE ? 1 : (o == CGAL::NEGATIVE ? -1 : 0);
    if (o == CGAL::NEGATIVE) {
      inverted_.push_back(c);
      inverted_boxes_.push_back(CellBox(P(c, 0), P(c, 1), P(c, 2), P(c, 3)));
    }
    if (o != CGAL::POSITIVE) ++counters->inverted_cells;
  }
  inverted_tree_.Build(inverted_boxes_);
  // Positive labelled cells that may overlap an inverted one.
  if (!inverted_.empty()) {
    for (auto c = tr.finite_cells_begin(); c != tr.finite_cells_end(); ++c) {
      if (c->info().label == 0 || c->info().moved <= 0) continue;
      const Box3 b = CellBox(P(c, 0), P(c, 1), P(c, 2), P(c, 3));
      if (!inverted_tree_.Overlaps(b)) continue;
      overlap_.push_back(c);
      overlap_boxes_.push_back(b);
    }
  }
  overlap_tree_.Build(overlap_boxes_);
}

int MovedDomain::Separating(CellHandle c, const Point& x, const Perturbation& p,
                            unsigned first) const {
  for (unsigned k = 0; k < 4; ++k) {
    const int i = static_cast<int>((first + k) & 3);
    // The facet opposite i, ordered so that its normal points into the cell.
    const Point& a = P(c, CGAL::Triangulation_utils_3::vertex_triple_index(i, 0));
    const Point& b = P(c, CGAL::Triangulation_utils_3::vertex_triple_index(i, 1));
    const Point& d = P(c, CGAL::Triangulation_utils_3::vertex_triple_index(i, 2));
    if (OrientPerturbed(a, b, d, x, p) < 0) return i;
  }
  return -1;
}

bool MovedDomain::Contains(CellHandle c, const Point& x, const Perturbation& p) const {
  // For a positive cell: x on the inner side of all four facets; for an inverted one, of none.
  int inside = 0;
  for (int i = 0; i < 4; ++i) {
    const Point& a = P(c, CGAL::Triangulation_utils_3::vertex_triple_index(i, 0));
    const Point& b = P(c, CGAL::Triangulation_utils_3::vertex_triple_index(i, 1));
    const Point& d = P(c, CGAL::Triangulation_utils_3::vertex_triple_index(i, 2));
    inside += OrientPerturbed(a, b, d, x, p);
  }
  return c->info().moved > 0 ? inside == 4 : inside == -4;
}

namespace {

// How deep `x` lies inside the positive cell `c`: its smallest barycentric coordinate (0 on the
// boundary, 1/4 at the centroid). Used only to break ties between labels, so plain doubles do.
double Depth(CellHandle c, const Point& x) {
  // The vertices in slot order: the same rounding whatever order the cell stores them in (it
  // depends on how the triangulation was built), so that tied depths stay tied.
  VertexHandle v[4] = {c->vertex(0), c->vertex(1), c->vertex(2), c->vertex(3)};
  std::sort(v, v + 4, [](const VertexHandle& a, const VertexHandle& b) {
    return a->info().slot < b->info().slot;
  });
  const Point* p[4];
  for (int i = 0; i < 4; ++i) p[i] = &v[i]->point();
  auto vol = [](const Point& a, const Point& b, const Point& c, const Point& d) {
    const double bx = b.x() - a.x(), by = b.y() - a.y(), bz = b.z() - a.z();
    const double cx = c.x() - a.x(), cy = c.y() - a.y(), cz = c.z() - a.z();
    const double dx = d.x() - a.x(), dy = d.y() - a.y(), dz = d.z() - a.z();
    return bx * (cy * dz - cz * dy) - by * (cx * dz - cz * dx) + bz * (cx * dy - cy * dx);
  };
  const double total = vol(*p[0], *p[1], *p[2], *p[3]);  // Its sign: the sorted order's parity.
  if (!(total != 0) || !std::isfinite(total)) return 0;
  double depth = 1;
  for (int i = 0; i < 4; ++i) {
    const Point* q[4] = {p[0], p[1], p[2], p[3]};
    q[i] = &x;
    depth = std::min(depth, vol(*q[0], *q[1], *q[2], *q[3]) / total);
  }
  return depth;
}

}  // namespace

int32_t MovedDomain::LabelFromOverlaps(const Point& x, const Perturbation& p,
                                       const std::vector<CellHandle>& candidates,
                                       StepCounters* counters) const {
  // Count the positive labelled cells containing x, per label; the label covering x most often
  // wins. A tie goes to the label whose cell holds x deepest: a rule of geometry that favours no
  // label and no side (ties to the smaller label made label 1 win every symmetric collision).
  int32_t labels[8];
  int counts[8];
  double depths[8];
  int n = 0;
  for (const CellHandle c : candidates) {
    if (c->info().label == 0 || c->info().moved <= 0 || !Contains(c, x, p)) continue;
    const int32_t l = c->info().label;
    int k = 0;
    while (k < n && labels[k] != l) ++k;
    if (k == n) {
      if (n == 8) {
        // More than eight labels over one point: the eight smallest compete, whatever order the
        // candidates come in (a label pushed out is larger than every one kept, and stays so).
        k = static_cast<int>(std::max_element(labels, labels + 8) - labels);
        if (l > labels[k]) continue;
      } else {
        ++n;
      }
      labels[k] = l;
      counts[k] = 0;
      depths[k] = -1;
    }
    ++counts[k];
    depths[k] = std::max(depths[k], Depth(c, x));
  }
  int best = -1;
  for (int k = 0; k < n; ++k) {
    if (best < 0 || counts[k] > counts[best] ||
        (counts[k] == counts[best] &&
         (depths[k] > depths[best] || (depths[k] == depths[best] && labels[k] < labels[best])))) {
      best = k;
    }
  }
  if (n > 1) ++counters->collisions;
  return best < 0 ? 0 : labels[best];
}

int32_t MovedDomain::LabelAt(const Point& x, CellHandle* hint, Walker* walker,
                             StepCounters* counters) const {
  const Perturbation p = InwardPerturbation(x, domain_);
  // Inside an inverted cell: several positive cells overlap here.
  if (!inverted_tree_.empty()) {
    bool ambiguous = false;
    inverted_tree_.ForEachContaining(ToVec(x), [&](uint32_t i) {
      ambiguous = Contains(inverted_[i], x, p);
      return !ambiguous;
    });
    if (ambiguous) {
      ++counters->ambiguous_queries;
      walker->scratch.clear();
      overlap_tree_.ForEachContaining(ToVec(x), [this, walker](uint32_t i) {
        walker->scratch.push_back(overlap_[i]);
        return true;
      });
      return LabelFromOverlaps(x, p, walker->scratch, counters);
    }
  }
  // Elsewhere exactly one positive moved cell contains x: walk to it. The facet tried first is
  // chosen pseudo-randomly (deterministic sequence) so that the walk cannot cycle for ever.
  CellHandle c = *hint;
  for (int step = 0; step < kMaxWalkSteps; ++step) {
    if (tr_->is_infinite(c)) break;
    walker->rng = walker->rng * 6364136223846793005ull + 1442695040888963407ull;
    const int i = Separating(c, x, p, static_cast<unsigned>(walker->rng >> 62));
    if (i < 0) {
      if (c->info().moved <= 0) break;  // Not for non-positive cells: their signs disagree.
      *hint = c;
      return c->info().label;
    }
    c = c->neighbor(i);
    ++counters->walk_steps;
  }
  // The walk did not settle (tangled neighbourhood): answer from all labelled cells.
  ++counters->walk_fallbacks;
  {
    const std::lock_guard<std::mutex> lock(labelled_mutex_);
    if (!labelled_ready_) {
      for (auto it = tr_->finite_cells_begin(); it != tr_->finite_cells_end(); ++it) {
        if (it->info().label != 0 && it->info().moved > 0) labelled_.push_back(it);
      }
      labelled_ready_ = true;
    }
  }
  return LabelFromOverlaps(x, p, labelled_, counters);
}

}  // namespace ddm::engine::internal

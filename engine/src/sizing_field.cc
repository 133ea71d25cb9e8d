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
    : h_min_(h_min), h_max_(h_max), accuracy_(accuracy), grading_(std::max(grading, 0.01)) {}

int64_t CurvatureSizing::CellIndex(double x) const {
  // Clamped far beyond any domain (and NaN to 0): the cast stays defined.
  const double c = x / cell_;
  return static_cast<int64_t>(std::floor(std::isfinite(c) ? std::clamp(c, -1e15, 1e15) : 0.0));
}

uint64_t CurvatureSizing::Key(int64_t x, int64_t y, int64_t z) {
  return (static_cast<uint64_t>(x & 0x1fffff) << 42) | (static_cast<uint64_t>(y & 0x1fffff) << 21) |
         static_cast<uint64_t>(z & 0x1fffff);
}

uint64_t CurvatureSizing::Hash(uint64_t key) {
  // A 64-bit mix (splitmix64's finaliser): neighbouring cells land far apart.
  key ^= key >> 30;
  key *= 0xbf58476d1ce4e5b9ull;
  key ^= key >> 27;
  key *= 0x94d049bb133111ebull;
  return key ^ (key >> 31);
}

const CurvatureSizing::Cell* CurvatureSizing::Find(uint64_t key) const {
  if (table_.empty()) return nullptr;
  const size_t mask = table_.size() - 1;
  for (size_t i = Hash(key) & mask;; i = (i + 1) & mask) {
    if (table_[i].key == key) return &table_[i];
    if (table_[i].key == kEmpty) return nullptr;
  }
}

void CurvatureSizing::Update(const InterfaceMesh& mesh) {
  const size_t n = mesh.num_vertices();
  // κ per vertex from the mean-curvature normal integrated over a patch (the vertex, its
  // neighbours and theirs): |Σ A_u Δx_u| / 2 Σ A_u, A_u the barycentric area. The cotangent
  // Laplacian of one vertex does not converge on an irregular mesh (on a restricted Delaunay mesh
  // of a ball its κ·r spreads over 0.02–2.4); over the patch it is within ±15 %. The sum is of
  // vectors, which have no orientation: sheets of different label pairs meeting at a junction
  // add up instead of cancelling.
  MeanCurvatureFlow::Laplacian(mesh, &laplacian_);
  area_.assign(n, 0.0);
  double edge_sum = 0;
  for (const auto& t : mesh.triangles) {
    const double a = Norm(Cross(mesh.positions[t[1]] - mesh.positions[t[0]],
                                mesh.positions[t[2]] - mesh.positions[t[0]]));
    for (int k = 0; k < 3; ++k) {
      area_[t[k]] += a / 6;
      edge_sum += Norm(mesh.positions[t[k]] - mesh.positions[t[(k + 1) % 3]]);
    }
  }
  curvature_.resize(n);
  for (size_t v = 0; v < n; ++v) curvature_[v] = laplacian_[v] * area_[v];
  for (int pass = 0; pass < 2; ++pass) {
    next_curvature_ = curvature_;
    next_area_ = area_;
    for (const auto& t : mesh.triangles) {
      for (int a = 0; a < 3; ++a) {  // Each neighbour once, through the triangle after it.
        next_curvature_[t[a]] += curvature_[t[(a + 1) % 3]];
        next_area_[t[a]] += area_[t[(a + 1) % 3]];
      }
    }
    curvature_.swap(next_curvature_);
    area_.swap(next_area_);
  }
  // Cells of 1.5 mean edge lengths: the 2×2×2 of them nearest a point hold every vertex within
  // 0.75 of an edge length of it in each coordinate (an edge's midpoint finds its ends).
  const double mean_edge =
      mesh.triangles.empty() ? h_max_ : edge_sum / (3.0 * mesh.triangles.size());
  cell_ = 1.5 * std::max(h_min_, mean_edge);
  Index(mesh);
  for (size_t k = 0; k < n; ++k) {
    const uint32_t v = order_[k];
    const double kappa = area_[v] > 0 ? 0.5 * Norm(curvature_[v]) / area_[v] : 0.0;
    packed_[k] = {mesh.positions[v],
                  std::clamp(kappa > 0 ? accuracy_ / kappa : h_max_, h_min_, h_max_)};
  }
  Grade(mesh);
}

void CurvatureSizing::Index(const InterfaceMesh& mesh) {
  // Vertices grouped by cell (a sort of their keys), each cell's range in a hash table, and the
  // vertices renumbered in that order (everything after reads them in a row).
  const size_t n = mesh.num_vertices();
  keys_.resize(n);
  order_.resize(n);
  rank_.resize(n);
  packed_.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const Vec3& p = mesh.positions[i];
    keys_[i] = Key(CellIndex(p.x), CellIndex(p.y), CellIndex(p.z));
  }
  std::iota(order_.begin(), order_.end(), 0u);
  std::sort(order_.begin(), order_.end(), [this](uint32_t a, uint32_t b) {
    return keys_[a] < keys_[b] || (keys_[a] == keys_[b] && a < b);
  });
  size_t cells = 0;
  for (size_t k = 0; k < n; ++k) {
    rank_[order_[k]] = static_cast<uint32_t>(k);
    cells += k == 0 || keys_[order_[k]] != keys_[order_[k - 1]];
  }
  size_t slots = 16;
  while (slots < 2 * cells) slots *= 2;
  table_.assign(slots, Cell{});
  for (size_t i = 0; i < n;) {
    const uint64_t key = keys_[order_[i]];
    size_t j = i;
    while (j < n && keys_[order_[j]] == key) ++j;
    size_t s = Hash(key) & (slots - 1);
    while (table_[s].key != kEmpty) s = (s + 1) & (slots - 1);
    table_[s] = {key, static_cast<uint32_t>(i), static_cast<uint32_t>(j)};
    i = j;
  }
}

template <typename Visit>
bool CurvatureSizing::ForNearCells(const Vec3& p, Visit&& visit) const {
  // The 2×2×2 cells overlapping the cube of side cell_ centred at p.
  const double half = 0.5 * cell_;
  const int64_t x0 = CellIndex(p.x - half), y0 = CellIndex(p.y - half), z0 = CellIndex(p.z - half);
  bool found = false;
  for (int64_t z = z0; z <= z0 + 1; ++z) {
    for (int64_t y = y0; y <= y0 + 1; ++y) {
      for (int64_t x = x0; x <= x0 + 1; ++x) {
        if (const Cell* c = Find(Key(x, y, z)); c != nullptr) {
          found = true;
          visit(*c);
        }
      }
    }
  }
  return found;
}

void CurvatureSizing::Grade(const InterfaceMesh& mesh) {
  // The mesh's edges longer than half a cell in some coordinate, as CSR in cell order (the
  // others join vertices that are Near, which the hops below relax anyway). Each triangle's
  // corner links to the next corner both ways; an edge of several triangles is listed several
  // times, which Dijkstra does not mind.
  const size_t n = packed_.size();
  offsets_.assign(n + 1, 0);
  const auto long_edge = [this](uint32_t u, uint32_t v) {
    return !Near(packed_[u].p, packed_[v].p);
  };
  for (const auto& t : mesh.triangles) {
    for (int a = 0; a < 3; ++a) {
      const uint32_t u = rank_[t[a]], v = rank_[t[(a + 1) % 3]];
      if (!long_edge(u, v)) continue;
      ++offsets_[u + 1];
      ++offsets_[v + 1];
    }
  }
  for (size_t i = 0; i < n; ++i) offsets_[i + 1] += offsets_[i];
  neighbours_.resize(offsets_[n]);
  fill_.assign(offsets_.begin(), offsets_.end() - 1);
  for (const auto& t : mesh.triangles) {
    for (int a = 0; a < 3; ++a) {
      const uint32_t u = rank_[t[a]], v = rank_[t[(a + 1) % 3]];
      if (!long_edge(u, v)) continue;
      neighbours_[fill_[u]++] = v;
      neighbours_[fill_[v]++] = u;
    }
  }
  // Dijkstra from every vertex at once: H_v starts at h_v and only falls.
  heap_.clear();
  for (uint32_t v = 0; v < n; ++v) heap_.emplace_back(packed_[v].h, v);
  const auto later = [](const std::pair<double, uint32_t>& a,
                        const std::pair<double, uint32_t>& b) {
    return a.first > b.first || (a.first == b.first && a.second > b.second);
  };
  std::make_heap(heap_.begin(), heap_.end(), later);
  while (!heap_.empty()) {
    std::pop_heap(heap_.begin(), heap_.end(), later);
    const double hv = heap_.back().first;  // Not a structured binding: the lambda reads it.
    const uint32_t v = heap_.back().second;
    heap_.pop_back();
    if (hv > packed_[v].h) continue;  // A stale entry.
    const Vec3 p = packed_[v].p;
    const auto relax = [&](uint32_t u) {
      if (hv >= packed_[u].h) return;  // Cheap first: most neighbours are no coarser.
      const double via = hv + grading_ * Norm(packed_[u].p - p);
      if (via < packed_[u].h) {
        packed_[u].h = via;
        heap_.emplace_back(via, u);
        std::push_heap(heap_.begin(), heap_.end(), later);
      }
    };
    for (uint32_t k = offsets_[v]; k < offsets_[v + 1]; ++k) relax(neighbours_[k]);
    // And through space to every vertex within half a cell of v in each coordinate (those the
    // query at p_v reads): other sheets that close (across a crease, a thin gap) are graded like
    // space, and EdgeLength(p_u) = H_u exactly.
    ForNearCells(p, [&](const Cell& c) {
      for (uint32_t k = c.begin; k < c.end; ++k) {
        if (Near(packed_[k].p, p)) relax(k);
      }
    });
  }
}

double CurvatureSizing::EdgeLength(const Vec3& p) const {
  // The vertices within half a cell of p in each coordinate (an edge length; they lie in the
  // 2×2×2 cells nearest p), or, if there are none, those of the shells of cells around p's cell,
  // growing until the cones could no longer reach below h_max.
  double h = h_max_;
  if (packed_.empty() || !std::isfinite(p.x + p.y + p.z)) return scale_ * h;
  bool near = false;
  ForNearCells(p, [&](const Cell& c) {
    for (uint32_t k = c.begin; k < c.end; ++k) {
      if (!Near(packed_[k].p, p)) continue;
      near = true;
      Lower(packed_[k], p, &h);
    }
  });
  if (near) return scale_ * h;
  // Far from the interface: the exact envelope, shell by shell of cells around p's own (shell 0),
  // while a shell's vertices, at least (r − 1) cells away, could still lower h.
  const int64_t cx = CellIndex(p.x), cy = CellIndex(p.y), cz = CellIndex(p.z);
  for (int64_t r = 0; r <= 1 || h_min_ + grading_ * (r - 1) * cell_ < h; ++r) {
    for (int64_t dz = -r; dz <= r; ++dz) {
      for (int64_t dy = -r; dy <= r; ++dy) {
        const bool face = std::abs(dz) == r || std::abs(dy) == r;
        // Only the shell at r (its faces in z and y, and the two ends of the rows between).
        for (int64_t dx = -r; dx <= r; dx += (face || r == 0) ? 1 : 2 * r) {
          if (const Cell* c = Find(Key(cx + dx, cy + dy, cz + dz)); c != nullptr) {
            for (uint32_t k = c->begin; k < c->end; ++k) Lower(packed_[k], p, &h);
          }
        }
      }
    }
  }
  return scale_ * h;
}

}  // namespace ddm::engine

// Sizing fields: the target interface edge length h(x) that resampling keeps edges close to.
// Resampling merges edges shorter than l_min = min_ratio*h and splits those longer than l_max.
#ifndef DDM_ENGINE_SIZING_FIELD_H_
#define DDM_ENGINE_SIZING_FIELD_H_

#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#include "ddm/engine/geometry.h"
#include "ddm/engine/interface_mesh.h"

namespace ddm::engine {

// Target edge length at a point. Implementations must be positive, finite and graded
// (a bounded gradient) so that splits and merges do not oscillate across a change of h.
class SizingField {
 public:
  virtual ~SizingField() = default;
  // Target edge length at `p`, mm.
  virtual double EdgeLength(const Vec3& p) const = 0;
  // A lower bound of EdgeLength over the domain, mm (used to size spatial indices).
  virtual double MinEdgeLength() const = 0;
};

// The same edge length everywhere.
class UniformSizing final : public SizingField {
 public:
  explicit UniformSizing(double edge_length) : h_(edge_length) {}
  double EdgeLength(const Vec3&) const override { return h_; }
  double MinEdgeLength() const override { return h_; }

 private:
  double h_;
};

// A region of space with its own edge length: an axis-aligned box, or the half-space
// {x : n·x >= offset}.
struct SizingRegion {
  enum class Kind { kBox, kHalfSpace };
  Kind kind = Kind::kBox;
  Box3 box;                  // kBox: the region, mm.
  Vec3 normal = {0, 0, 1};   // kHalfSpace: unit normal pointing into the region.
  double offset = 0.0;       // kHalfSpace: n·x >= offset inside, mm.
  double edge_length = 1.0;  // Target edge length inside, mm; > 0.
};

// A base edge length with regions of their own, graded so that h changes by at most `grading`
// mm per mm of distance: h(x) = min(base, min_r h_r + grading·dist(x, r)) for regions finer than
// the base, and h(x) = max(base, max_r h_r − grading·dist(x, r)) for coarser ones.
class RegionSizing final : public SizingField {
 public:
  RegionSizing(double base, std::vector<SizingRegion> regions, double grading = 0.3)
      : base_(base), regions_(std::move(regions)), grading_(grading) {}
  double EdgeLength(const Vec3& p) const override;
  double MinEdgeLength() const override;
  // Every length multiplied by `factor` (coarse-to-fine levels).
  RegionSizing Scaled(double factor) const;

 private:
  double base_;
  std::vector<SizingRegion> regions_;
  double grading_;
};

// Curvature-adaptive sizing: at each interface vertex h_v = clamp(accuracy / κ_v, h_min, h_max)
// with κ_v its mean curvature (integrated over the vertex's two-ring), graded so that h rises by
// at most `grading` mm per mm away from a vertex. The grading runs along the interface: each
// vertex gets H_v = min_u (h_u + grading·d(u, v)) with d the shortest path over the mesh's edges
// and the hops between "near" vertices (Dijkstra's algorithm), and a point x gets
// min(h_max, min_u H_u + grading·|x − p_u|) over the vertices near it — within half a cell in
// each coordinate, on a hashed grid of 1.5 mean edge lengths (they lie in the 2×2×2 cells
// nearest x) — or over all vertices when none is near (shells of cells around x, as far as a
// cone could still lower h); at a vertex that is H_v. Update() is O(n log n) and EdgeLength()
// O(1) near the interface (a dozen vertices), where the envelope over all vertices in reach
// cost hundreds. Update() recomputes it from the current interface (the segmentation does,
// every iteration).
class CurvatureSizing final : public SizingField {
 public:
  // accuracy: the target h·κ (dimensionless; the chord error is about h²κ/8); grading: mm per mm,
  // at least 0.01. Meshes of fewer than 2^32 vertices (a server caps them at millions).
  CurvatureSizing(double h_min, double h_max, double accuracy = 0.5, double grading = 0.3);
  void Update(const InterfaceMesh& mesh);
  double EdgeLength(const Vec3& p) const override;
  double MinEdgeLength() const override { return h_min_; }
  // Every length multiplied by `factor` (coarse-to-fine levels), keeping the vertex data.
  void SetScale(double factor) { scale_ = factor; }

 private:
  struct Cell {
    uint64_t key = kEmpty;  // Packed cell coordinates; kEmpty marks a free slot.
    uint32_t begin = 0;     // The cell's vertices: packed_[begin, end).
    uint32_t end = 0;
  };
  struct Packed {
    Vec3 p;    // A vertex's position, mm...
    double h;  // ... and its H_v, mm; in cell order.
  };
  static constexpr uint64_t kEmpty = ~uint64_t{0};
  static uint64_t Key(int64_t x, int64_t y, int64_t z);
  int64_t CellIndex(double x) const;  // The grid cell of coordinate x.
  static uint64_t Hash(uint64_t key);
  const Cell* Find(uint64_t key) const;
  // Whether q is within half a cell of p in each coordinate.
  bool Near(const Vec3& q, const Vec3& p) const {
    const double half = 0.5 * cell_;
    return std::abs(q.x - p.x) <= half && std::abs(q.y - p.y) <= half &&
           std::abs(q.z - p.z) <= half;
  }
  // *h = min(*h, v.h + grading·|p − v.p|), with the square root only when it lowers *h.
  void Lower(const Packed& v, const Vec3& p, double* h) const {
    const double gap = *h - v.h;
    if (gap <= 0) return;
    const Vec3 d = p - v.p;
    const double d2 = Dot(d, d);
    if (grading_ * grading_ * d2 < gap * gap) *h = v.h + grading_ * std::sqrt(d2);
  }
  // Calls visit(cell) for the 2×2×2 cells nearest p that hold vertices; false if none does.
  template <typename Visit>
  bool ForNearCells(const Vec3& p, Visit&& visit) const;
  void Index(const InterfaceMesh& mesh);
  void Grade(const InterfaceMesh& mesh);

  double h_min_, h_max_, accuracy_, grading_;
  double scale_ = 1.0;
  double cell_ = 1.0;           // Grid cell size, mm: twice the mesh's mean edge length.
  std::vector<Cell> table_;     // Open addressing, a power of two of slots.
  std::vector<Packed> packed_;  // The vertices in cell order (the grid's cells are ranges).
  // Update()'s scratch, kept between calls.
  std::vector<uint32_t> order_, rank_;  // Cell order → vertex index, and back.
  std::vector<Vec3> laplacian_, curvature_, next_curvature_;
  std::vector<double> area_, next_area_;
  std::vector<uint32_t> offsets_, neighbours_, fill_;  // The mesh's edges, CSR in cell order.
  std::vector<uint64_t> keys_;
  std::vector<std::pair<double, uint32_t>> heap_;
};

}  // namespace ddm::engine

#endif  // DDM_ENGINE_SIZING_FIELD_H_

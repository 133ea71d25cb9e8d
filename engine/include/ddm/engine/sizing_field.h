// Sizing fields: the target interface edge length h(x) that resampling keeps edges close to.
// Resampling merges edges shorter than l_min = min_ratio*h and splits those longer than l_max.
#ifndef DDM_ENGINE_SIZING_FIELD_H_
#define DDM_ENGINE_SIZING_FIELD_H_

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
// with κ_v its mean curvature (|Δx|/2, averaged with its neighbours), graded so that h rises by
// at most `grading` mm per mm away from a vertex: h(x) = min(h_max, min_v h_v + grading·|x − p_v|).
// Update() recomputes it from the current interface (the segmentation does, every iteration).
class CurvatureSizing final : public SizingField {
 public:
  // accuracy: the target h·κ (dimensionless; the chord error is about h²κ/8).
  CurvatureSizing(double h_min, double h_max, double accuracy = 0.5, double grading = 0.3);
  void Update(const InterfaceMesh& mesh);
  double EdgeLength(const Vec3& p) const override;
  double MinEdgeLength() const override { return h_min_; }
  // Every length multiplied by `factor` (coarse-to-fine levels), keeping the vertex data.
  void SetScale(double factor) { scale_ = factor; }

 private:
  uint64_t Key(int64_t x, int64_t y, int64_t z) const;
  double h_min_, h_max_, accuracy_, grading_;
  double scale_ = 1.0;
  double cell_ = 1.0;  // Hash-grid cell size, mm: the reach of a vertex's grading.
  std::vector<Vec3> positions_;
  std::vector<double> h_;
  std::vector<uint64_t> keys_;   // Sorted cell keys of the vertices...
  std::vector<uint32_t> order_;  // ... and the vertex indices in that order.
};

}  // namespace ddm::engine

#endif  // DDM_ENGINE_SIZING_FIELD_H_

// Sizing fields: the target interface edge length h(x) that resampling keeps edges close to.
// Resampling merges edges shorter than l_min = min_ratio*h and splits those longer than l_max.
#ifndef DDM_ENGINE_SIZING_FIELD_H_
#define DDM_ENGINE_SIZING_FIELD_H_

#include <utility>
#include <vector>

#include "ddm/engine/geometry.h"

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

}  // namespace ddm::engine

#endif  // DDM_ENGINE_SIZING_FIELD_H_

// Sizing fields: the target interface edge length h(x) that resampling keeps edges close to.
// Resampling merges edges shorter than l_min = min_ratio*h and splits those longer than l_max.
#ifndef DDM_ENGINE_SIZING_FIELD_H_
#define DDM_ENGINE_SIZING_FIELD_H_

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

}  // namespace ddm::engine

#endif  // DDM_ENGINE_SIZING_FIELD_H_

// Options of a deformable model: its domain, its resolution and its resampling rule.
#ifndef DDM_ENGINE_MODEL_OPTIONS_H_
#define DDM_ENGINE_MODEL_OPTIONS_H_

#include <memory>

#include "ddm/engine/geometry.h"
#include "ddm/engine/sizing_field.h"

namespace ddm::engine {

struct ModelOptions {
  // The domain (usually the image box), mm. Vertices pushed out of it are projected back onto
  // its boundary; cells whose circumcentre lies outside it are background.
  Box3 domain = {{0, 0, 0}, {1, 1, 1}};
  // Target interface edge length h, mm; used when `sizing` is null. Must be > 0 and no larger
  // than the domain's diagonal.
  double edge_length = 0.02;
  // Optional spatially varying target edge length; overrides `edge_length`.
  std::shared_ptr<const SizingField> sizing;
  // Interface edges shorter than min_edge_ratio*h are merged into their midpoint (dimensionless).
  double min_edge_ratio = 0.5;
  // Interface edges longer than max_edge_ratio*h are split (dimensionless); must be
  // > 2*min_edge_ratio so a split edge is not merged back.
  double max_edge_ratio = 1.6;
  // Place split and merge points on the smooth surface through the edge's end points (Hermite
  // interpolation along the vertex normals) instead of on the chord. Chord midpoints shrink
  // convex parts a little at every split.
  bool smooth_resampling = true;
  // The eight fixed frame points sit this far outside the domain, as a fraction of its diagonal.
  double frame_margin = 0.5;
  // Number of float attributes tracked per vertex (colour, texture coordinates...); merges
  // average them, splits interpolate them.
  int attribute_dim = 0;
  // Radial jitter of seed samples, as a fraction of h (dimensionless); keeps samples off exactly
  // co-spherical positions (CGAL's slow path).
  double seed_jitter = 0.05;
  // Threads one step may use (1: the caller's only). The results do not depend on it: the same
  // vertex ids and positions with any number (only the walk counters of StepCounters do).
  int threads = 1;
};

}  // namespace ddm::engine

#endif  // DDM_ENGINE_MODEL_OPTIONS_H_

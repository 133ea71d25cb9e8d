// A snapshot of a deformable model after an iteration: the interface mesh, per-label
// measurements (volume, components, Euler characteristic), counts and per-step timings.
#ifndef DDM_ENGINE_SNAPSHOT_H_
#define DDM_ENGINE_SNAPSHOT_H_

#include <cstdint>
#include <vector>

#include "ddm/engine/interface_mesh.h"

namespace ddm::engine {

// Measurements of one material (label > 0).
struct LabelStats {
  int32_t label = 0;
  double volume = 0.0;          // Volume of the label's cells, mm³ (from their boundary).
  double area = 0.0;            // Area of the label's boundary surface, mm².
  int64_t boundary_facets = 0;  // Interface facets with this label on one side.
  // Topology (0 unless Snapshot::has_topology):
  int components = 0;            // Connected components of the region (cells joined by facets).
  int euler_characteristic = 0;  // V − E + F of the label's boundary surface.
  // Where the label's boundary is not a 2-manifold: edges not on exactly two of its triangles,
  // and vertices whose triangles form more than one fan (or that end such an edge). Both 0 for
  // a region bounded by closed surfaces.
  int64_t non_manifold_edges = 0;
  int64_t non_manifold_vertices = 0;
};

// Wall time of each step of the last iteration, seconds.
struct StepTimings {
  double velocity = 0;  // Velocity model.
  double advect = 0;    // Moving the vertices, clamping to the domain.
  double resample = 0;  // Merges and splits of interface edges.
  double omega = 0;     // Orientation of the moved cells and the index of inverted ones.
  // Delaunay triangulation of the new point set (with several threads `omega` runs beside it,
  // on another: the two overlap).
  double delaunay = 0;
  double labelling = 0;  // Circumcentre location in the moved cells.
  double cleanup = 0;    // Removal of useless vertices.
  double interface = 0;  // Extraction of the new interface mesh.
  double total = 0;      // The whole iteration.
};

// What one iteration did, beyond the timings.
struct StepCounters {
  int64_t merges = 0;             // Interface edges collapsed to one point.
  int64_t splits = 0;             // Points added on long interface edges.
  int64_t removed_vertices = 0;   // Useless vertices removed (all incident cells alike).
  int64_t inverted_cells = 0;     // Moved cells with non-positive orientation (dropped).
  int64_t ambiguous_queries = 0;  // Circumcentres inside inverted moved cells (overlaps).
  int64_t walk_steps = 0;         // Cells visited by the circumcentre walks in all.
  int64_t walk_fallbacks = 0;     // Walks that did not settle and used the grid instead.
  int64_t collisions = 0;         // Circumcentres covered by two different labels.
};

// What DeformableModel::TakeSnapshot() measures beyond the counts, volumes and areas.
struct SnapshotParts {
  bool mesh = true;      // A copy of the interface mesh.
  bool topology = true;  // Components, Euler characteristics, non-manifold edges and vertices.
};

struct Snapshot {
  int64_t iteration = 0;           // Iterations done so far.
  double time = 0.0;               // Model time after them (sum of the steps' dt).
  InterfaceMesh mesh;              // The interface.
  std::vector<LabelStats> labels;  // One entry per label > 0 present, sorted by label.
  bool has_topology = false;       // The labels' components, χ and non-manifold counts are set.
  int64_t num_vertices = 0;        // Non-frame vertices of the triangulation.
  int64_t num_cells = 0;           // Finite cells.
  int64_t num_interface_facets = 0;
  StepTimings timings;
  StepCounters counters;

  // The entry of `label`, or nullptr.
  const LabelStats* Find(int32_t label) const {
    for (const LabelStats& s : labels) {
      if (s.label == label) return &s;
    }
    return nullptr;
  }
};

}  // namespace ddm::engine

#endif  // DDM_ENGINE_SNAPSHOT_H_

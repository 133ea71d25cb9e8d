// The state that rebuilds a deformable model or a segmentation exactly (server checkpoints):
// interface vertices with their ids, the labels of the cells between them, and the drivers'
// counters. Plain values; the server serialises them.
#ifndef DDM_ENGINE_MODEL_STATE_H_
#define DDM_ENGINE_MODEL_STATE_H_

#include <array>
#include <cstdint>
#include <optional>
#include <utility>
#include <vector>

#include "ddm/engine/geometry.h"
#include "ddm/engine/image_forces.h"
#include "ddm/engine/snapshot.h"

namespace ddm::engine {

struct ModelState {
  std::vector<uint64_t> ids;      // Interface vertex ids, ascending.
  std::vector<Vec3> positions;    // Their positions, mm; parallel to `ids`.
  std::vector<float> attributes;  // attribute_dim floats per vertex, parallel to `ids`.
  // The labelled (label > 0) cells as four indices into `positions`, and their labels. Every
  // other cell of the Delaunay triangulation of frame + positions is background.
  std::vector<std::array<uint32_t, 4>> cells;
  std::vector<int32_t> cell_labels;  // Parallel to `cells`.
  uint64_t next_id = 0;              // The id the next split point will take.
  int64_t iteration = 0;             // Iterations done.
  double time = 0.0;                 // Model time (sum of the steps' dt).
};

enum class StopReason { kRunning, kConverged, kMaxIterations, kMaxVertices, kMaxTime };

// Where a coarse level began: a material that vanishes at that level (a seed too small for its
// edge length) sends the run back here, to go on at the next, finer level.
struct LevelStart {
  ModelState model;
  std::vector<IntensityModel> models;  // The intensity models then.
  std::vector<int32_t> materials;      // The materials present then (on the interface), sorted.
};

// A run of consecutive iterations of the convergence window (ConvergenceOptions::check_every
// of them once complete).
struct WindowSegment {
  int iterations = 0;                            // Iterations it covers.
  std::vector<std::pair<uint64_t, Vec3>> moved;  // Summed displacement per id, mm; ids ascending.
  std::vector<LabelStats> start;                 // Per-label volumes at its start.
};

struct SegmentationState {
  ModelState model;
  int level = 0;               // Coarse-to-fine level.
  std::vector<double> levels;  // The levels' edge lengths, mm (empty: the options').
  // The convergence window's segments, oldest first, the last one filling. Empty in checkpoints
  // from before segments: then the three fields below are its only segment.
  std::vector<WindowSegment> window;
  int in_window = 0;                             // Older checkpoints: iterations into the window.
  std::vector<std::pair<uint64_t, Vec3>> moved;  // Older checkpoints: summed displacement per id.
  std::vector<LabelStats> window_start;          // Older checkpoints: volumes at its start.
  std::vector<IntensityModel> models;            // Intensity models in use.
  StopReason stop = StopReason::kRunning;
  double seconds = 0.0;                   // Wall time spent iterating so far, s.
  std::optional<LevelStart> level_start;  // At a coarse level (none in older checkpoints).
};

}  // namespace ddm::engine

#endif  // DDM_ENGINE_MODEL_STATE_H_

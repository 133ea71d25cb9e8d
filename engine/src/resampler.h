// Resampling of the moved interface (paper §3.2): interface edges shorter than l_min collapse to
// one point, edges longer than l_max get new points, on the smooth surface through the edge.
#ifndef DDM_ENGINE_SRC_RESAMPLER_H_
#define DDM_ENGINE_SRC_RESAMPLER_H_

#include <cstdint>
#include <vector>

#include "ddm/engine/interface_mesh.h"
#include "ddm/engine/model_options.h"
#include "ddm/engine/sizing_field.h"
#include "ddm/engine/snapshot.h"

namespace ddm::engine::internal {

// The point sample E_{n+1}, parallel arrays.
struct PointSample {
  std::vector<Vec3> positions;
  std::vector<uint64_t> ids;
  std::vector<uint32_t> origins;  // Index, in the resampled mesh, of the vertex each came from.
  std::vector<float> attributes;  // attribute_dim floats per point.

  void Clear() {
    positions.clear();
    ids.clear();
    origins.clear();
    attributes.clear();
  }
};

class Resampler {
 public:
  // Resamples `mesh` whose vertices moved to `moved` (parallel to mesh.positions) and writes the
  // new sample to `out`. Each vertex takes part in at most one merge; merges go shortest edge
  // first; a merge keeps the smaller id, a split point gets a fresh id from `next_id`.
  void Run(const InterfaceMesh& mesh, const std::vector<Vec3>& moved,
           const std::vector<float>& attributes, const SizingField& sizing,
           const ModelOptions& options, uint64_t* next_id, PointSample* out,
           StepCounters* counters);

 private:
  struct Edge {
    uint32_t a, b;
    double length;
  };
  void ComputeNormals(const InterfaceMesh& mesh, const std::vector<Vec3>& moved);
  // Point at parameter s in (0, 1) of the curve from moved[a] to moved[b].
  Vec3 CurvePoint(const std::vector<Vec3>& moved, uint32_t a, uint32_t b, double s,
                  bool smooth) const;

  std::vector<uint64_t> keys_;
  std::vector<Edge> merges_;
  std::vector<Edge> splits_;
  std::vector<uint32_t> merged_with_;
  std::vector<Vec3> normals_;
  std::vector<uint8_t> normal_ok_;
  std::vector<std::array<int32_t, 2>> vertex_pair_;
};

}  // namespace ddm::engine::internal

#endif  // DDM_ENGINE_SRC_RESAMPLER_H_

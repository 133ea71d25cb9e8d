// DeformableModel: the Delaunay deformable model (Pons & Boissonnat 2007) for any number of
// materials. A labelled 3D Delaunay triangulation whose interface is re-derived every iteration
// as the restricted Delaunay triangulation of the moved objects. CGAL stays behind the pimpl.
#ifndef DDM_ENGINE_DEFORMABLE_MODEL_H_
#define DDM_ENGINE_DEFORMABLE_MODEL_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "ddm/engine/geometry.h"
#include "ddm/engine/interrupt.h"
#include "ddm/engine/model_options.h"
#include "ddm/engine/model_state.h"
#include "ddm/engine/seeds.h"
#include "ddm/engine/snapshot.h"
#include "ddm/engine/velocity.h"
#include "ddm/volume/image.h"

namespace ddm::engine {

class DeformableModel {
 public:
  // A model whose materials are the given balls. InvalidArgument names the bad parameter. The
  // constructors poll `stop` (optional) while they build: Cancelled once it returns true.
  static absl::StatusOr<std::unique_ptr<DeformableModel>> FromSpheres(
      const ModelOptions& options, const std::vector<SphereSeed>& seeds,
      const ShouldStop& stop = {});
  // A model whose materials are the labelled regions of `image` (its label boundaries are
  // sampled at the target edge length, cells are labelled by the voxel at their circumcentre).
  static absl::StatusOr<std::unique_ptr<DeformableModel>> FromLabelImage(
      const ModelOptions& options, const volume::LabelImage& image, const ShouldStop& stop = {});
  // A model from explicit points (interface samples) labelled by `label_at` at each cell's
  // circumcentre; points must lie inside the domain. For tests of degenerate inputs.
  static absl::StatusOr<std::unique_ptr<DeformableModel>> FromPoints(
      const ModelOptions& options, const std::vector<Vec3>& points,
      const std::function<int32_t(const Vec3&)>& label_at);

  // The model saved by ExportState(), rebuilt exactly (same triangulation, labels, ids and
  // counters) given the same options. DataLoss when the state does not fit them.
  static absl::StatusOr<std::unique_ptr<DeformableModel>> FromState(const ModelOptions& options,
                                                                    const ModelState& state);

  ~DeformableModel();
  DeformableModel(const DeformableModel&) = delete;
  DeformableModel& operator=(const DeformableModel&) = delete;

  // One iteration over [time(), time() + dt]: velocity, advection, resampling, moved domain,
  // restricted Delaunay triangulation, removal of useless vertices.
  absl::Status Step(const VelocityModel& velocity, double dt);

  // The current interface (cheap: kept up to date by every iteration).
  const InterfaceMesh& mesh() const;
  // A snapshot: per-label volume, area and facets, counts, the last iteration's timings and
  // counters; the interface and the labels' topology (components, Euler characteristic,
  // non-manifold counts) as `parts` asks. Volumes cost a pass over the interface, the topology
  // one over the labelled cells too.
  Snapshot TakeSnapshot(const SnapshotParts& parts = {}) const;

  int64_t iteration() const;
  double time() const;
  const ModelOptions& options() const;

  // The labelled triangulation rasterised onto a grid: each voxel takes the label of the cell
  // containing its centre (exactly, with the symbolic perturbation deciding ties).
  volume::LabelImage Rasterize(const volume::ImageFrame& frame) const;

  // Replaces the sizing field used by the next iterations' resampling (coarse-to-fine);
  // null restores the uniform options().edge_length.
  absl::Status SetSizing(std::shared_ptr<const SizingField> sizing);
  // Threads the next steps may use (clamped to 1..256); the results do not depend on it.
  void SetThreads(int threads);
  const SizingField& sizing() const;

  // Everything FromState() needs to rebuild this model.
  ModelState ExportState() const;

  // An edit between iterations (interactive sessions): the ball painted with ball.label over
  // the current regions (0: the background, which erases). In place: vertices farther than a
  // quarter edge length from its sphere keep their ids and positions, and cells away from it
  // their labels; the sphere is sampled at the local edge length where it bounds the new region.
  // The iteration count and time are unchanged. InvalidArgument names a bad field (a centre not
  // finite or outside the domain, a radius <= 0, a label outside 0..kMaxLabel); on any error
  // the model is unchanged.
  absl::Status PaintBall(const SphereSeed& ball);

  // Label of the cell containing `p` (0 for background or outside the domain).
  int32_t LabelAt(const Vec3& p) const;
  // The triangulation's own validity check plus label consistency (infinite cells background,
  // labels >= 0, every non-frame vertex on the interface).
  bool IsValid() const;

  // The fixed frame points (outside the domain; never moved), mm. For benchmarks that rebuild
  // the same point set with plain CGAL.
  std::vector<Vec3> FramePoints() const;

  // Per-vertex tracked attributes, options().attribute_dim floats per vertex, parallel to
  // mesh().ids.
  const std::vector<float>& attributes() const;
  // Sets every vertex's attributes from its position.
  void SetAttributes(const std::function<void(const Vec3&, float*)>& f);

 private:
  struct Impl;
  explicit DeformableModel(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace ddm::engine

#endif  // DDM_ENGINE_DEFORMABLE_MODEL_H_

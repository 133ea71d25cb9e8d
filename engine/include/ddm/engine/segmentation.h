// Segmentation: a deformable model driven by an image (ImageForces) from seeds or an initial
// label image, with re-estimated intensity models, a coarse-to-fine schedule, convergence tests
// and the result as a label image on the input grid.
#ifndef DDM_ENGINE_SEGMENTATION_H_
#define DDM_ENGINE_SEGMENTATION_H_

#include <array>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "ddm/engine/deformable_model.h"
#include "ddm/engine/image_forces.h"
#include "ddm/engine/interrupt.h"
#include "ddm/engine/model_state.h"
#include "ddm/engine/seeds.h"
#include "ddm/engine/sizing_field.h"
#include "ddm/volume/image.h"

namespace ddm::engine {

struct ConvergenceOptions {
  // Iterations per convergence window (K).
  int window = 8;
  // Iterations between two checks of the window (>= 1; at most `window` is used): every check
  // looks at the last `window` iterations (up to check_every - 1 more), so a level ends as soon
  // as its last `window` iterations qualify, not at the end of the next window laid end to end
  // (check_every = window, the rule before). Tori, default flags, checks every 8 / 2 / 1:
  // 128³ 88 / 74 / 71 iterations, 256³ 96 / 92 / 84, the same Dice.
  int check_every = 1;
  // The window at the coarse levels, iterations (0: `window`). Longer: a front that stalls for
  // a few iterations (a seed that barely touches a thin tube, tori 128³ with tube 0.05 of the
  // side) must not end a coarse level, whose cheap large steps then give way to the final
  // level's small ones (a window of 8 there: 218 iterations, 11 s; 12: 100, 2.9 s). The
  // default tori and the head phantom take 5-8 more iterations than with 8.
  int coarse_window = 12;
  // Converged when, over a window, no vertex's summed velocity displacement (resampling moves
  // and tangential sliding excluded; all of it on junction vertices) exceeds
  // displacement_tolerance·step·h (dimensionless, in steps; above 1, since a vertex that
  // settled may still alternate by one step across its boundary) ...
  double displacement_tolerance = 2.5;
  // ... but for this fraction of the vertices (dimensionless, in [0, 1)), which may exceed it up
  // to twice the tolerance (and less than 0.75·window steps: a front still moving travels about
  // `window` steps per window). On a large noisy interface a few vertices always wander by two
  // or three steps (head phantom, three materials: 10–20 of 170 000 from the 16th iteration
  // on), and the strict rule never ended the run.
  double outlier_fraction = 0.001;
  // ... and no label's volume changed by more than this fraction (dimensionless).
  double volume_tolerance = 0.002;
  // A coarse level ends with looser tolerances (dimensionless; displacement in steps, as above):
  // it only has to find the shape and topology for the next level. A front still moving
  // travels `window` steps per window.
  double coarse_displacement_tolerance = 4.0;
  double coarse_volume_tolerance = 0.01;
  // Caps: iterations in all, interface vertices, wall time (s). Reaching one stops the run.
  int max_iterations = 1000;
  int64_t max_vertices = 5'000'000;
  double max_seconds = 3600;
};

// What the user says a material looks like, without painting it (ITK-SNAP's and Slicer's
// brush strokes): the voxels train the intensity models of their labels, in addition to the
// regions; label 0 trains the background's. Labels > 0 must also have a seed or an initial region.
struct ExampleOptions {
  // A label image on any grid (sampled in physical space): a voxel of label l >= 0 is an example
  // of l, a negative one is unknown. Null: none.
  std::shared_ptr<const volume::LabelImage> image;
  // Balls of examples (the background seeds: label 0), mm.
  std::vector<SphereSeed> balls;
  // The material seeds the regions started from, mm: a region the estimation grid hardly
  // samples (a small seed in a thin structure) learns from their voxels too. FromSeeds sets
  // them; give them again to FromState (as the balls).
  std::vector<SphereSeed> seeds;
};

struct SegmentationOptions {
  // The velocity model's terms and weights.
  ImageForceOptions forces;
  // Training examples for the intensity models (FromSeeds also moves label-0 seeds here).
  ExampleOptions examples;
  // Final target edge length h, mm; 0: 1.5 times the smallest voxel spacing, but no more than the
  // smallest material seed's radius (FromSeeds, when the model starts from the balls; and no
  // less than the smallest spacing).
  double edge_length = 0.0;
  // Coarse-to-fine: the edge lengths of the levels run before the final one, mm, coarsest
  // first (each > edge_length). A level ends when it converges.
  std::vector<double> coarse_levels;
  // With coarse_levels empty, FromSeeds chooses them: doublings of the final edge length up to
  // half the smallest material seed's radius and 1/24 of the volume's smallest extent (none
  // when the seeds are small). False: one level. At any coarse level, a material that vanishes
  // there sends the run back to the level's start, to go on at the next level.
  bool automatic_levels = true;
  // FromSeeds with seeds too small for automatic coarse levels (none given): before the model
  // moves, the seeds' regions grown on the voxel grid through the voxels their intensity models
  // explain best (GrowRegions), the models re-estimated from the grown regions and the growth
  // redone (up to Segmentation::kGrowthRounds times, until the regions change by less than
  // 1 %); the model then starts from that label image. A thin sheet (a cortex, a CSF space)
  // from a seed of a millimetre is found in seconds, not in hundreds of iterations. Seeds
  // large enough for coarse levels keep those (a flood on voxels follows every partial-volume
  // bridge out of an object; a coarse mesh does not see them). With background seeds (label 0)
  // among the seeds, whatever their sizes, the seeds compete instead (CompeteSeeds: each voxel
  // to the seed of least intensity-change path, as 3D Slicer's "Grow from seeds"), the models
  // are estimated from the result and the model starts from it at the final edge length. Both
  // skipped (the model grows from the balls) when off, with no region term, with a balloon
  // force or with coarse_levels given.
  bool grow_seeds = true;
  // FromSeeds (and FromState, given the seeds as examples.seeds): the region term's smoothing
  // forces.region_sigma is at most this fraction of the smallest material seed's radius
  // (dimensionless; 0: no cap). A seed says how thin its structure is: a 1.2 mm seed in a
  // 2.5 mm cortex, smoothed over 1 mm, reads its own tissue blended with its neighbours' and
  // gives them the layer (head phantom, three materials: CSF Dice 0.70 at σ = 1 mm, 0.87 at
  // 0.5 mm). The default 1 mm holds for seeds of 4 mm and more.
  double region_sigma_per_seed_radius = 0.25;
  // Regions with their own edge length (paper Fig. 5); scaled with the levels.
  std::vector<SizingRegion> sizing_regions;
  // Curvature-adaptive sizing at the final level (overrides edge_length and sizing_regions
  // there): h = clamp(accuracy / κ, min_edge, max_edge), updated every iteration.
  struct AdaptiveSizing {
    bool enabled = false;
    double min_edge = 1.0;  // mm, > 0.
    double max_edge = 4.0;  // mm, >= min_edge.
    double accuracy = 0.5;  // Target h·κ (dimensionless, > 0).
  } adaptive;
  // Largest displacement per iteration, as a fraction of the local edge length (dimensionless;
  // region and balloon terms allow large steps, inverted cells are simply dropped).
  double step = 0.3;
  // The step at the coarse levels (0: `step`); larger steps get there in fewer iterations
  // (tori 128³ and the head phantom: 88 and 80 iterations at 0.6, 136 and 128 at 0.3, the same
  // Dice).
  double coarse_step = 0.6;
  // Iterations between re-estimations of the automatic intensity models (0: only at start).
  int reestimate_every = 5;
  ConvergenceOptions convergence;
};

const char* StopReasonName(StopReason reason);

class Segmentation {
 public:
  // Seeds in physical mm; label 0 seeds are background seeds (options.examples.balls: they
  // train, and with grow_seeds all the seeds compete on the voxels first), the others the
  // initial regions. InvalidArgument names the bad field: seeds[i].center outside
  // the volume, no seed of a material, an intensity model or an example for a label no seed
  // has, examples outside the volume, NaN parameters. Both constructors poll `stop` (optional)
  // while they filter the image and build the model, and return Cancelled once it returns true.
  static absl::StatusOr<std::unique_ptr<Segmentation>> FromSeeds(
      const volume::Volume& image, const std::vector<SphereSeed>& seeds,
      const SegmentationOptions& options, const ShouldStop& stop = {});
  // From an initial label image on any grid (sampled in physical space).
  static absl::StatusOr<std::unique_ptr<Segmentation>> FromLabels(
      const volume::Volume& image, const volume::LabelImage& initial,
      const SegmentationOptions& options, const ShouldStop& stop = {});

  // A segmentation saved by ExportState(), rebuilt exactly: the same image and options give
  // the same iterations from there on. DataLoss when the state does not fit them.
  static absl::StatusOr<std::unique_ptr<Segmentation>> FromState(const volume::Volume& image,
                                                                 const SegmentationOptions& options,
                                                                 const SegmentationState& state);
  // Everything FromState() needs (a checkpoint).
  SegmentationState ExportState() const;

  // Threads the next iterations may use (labelling and the per-vertex image samples; clamped to
  // 1..256). The results do not depend on it. A server sets it from the sessions running.
  void SetThreads(int threads);
  // One iteration; returns the stop reason (kRunning while it goes on).
  absl::StatusOr<StopReason> Step();
  // Iterates until a stop; `on_iteration` (optional) sees every iteration's snapshot.
  absl::StatusOr<StopReason> Run(const std::function<void(const Snapshot&)>& on_iteration = {});

  // Edits between iterations (interactive sessions).
  //
  // Paints `ball` with ball.label over the regions, in place (DeformableModel::PaintBall; label
  // 0 is the background: an erase). With `as_seed`, a material's ball then also trains its
  // intensity model as a seed does (options().examples.seeds); the models are re-estimated at
  // once and the evolution resumes (Resume()). InvalidArgument names the bad field (ball.center
  // outside the volume, ball.radius, ball.label); ResourceExhausted when its sampling could
  // exceed convergence.max_vertices; the segmentation is unchanged on any error.
  absl::Status Paint(const SphereSeed& ball, bool as_seed = true);
  // The label most of the sphere of `radius` about `center` lies in, mm (a ball erased "to the
  // label that surrounds it"); ties go to the smaller label.
  int32_t LabelAround(const Vec3& center, double radius) const;
  // Evolves again after an edit: the stop reason back to kRunning, a new convergence window
  // (and, at a coarse level, the level's start here).
  void Resume();
  // The options in use (FromState with these and ExportState() rebuilds this segmentation).
  const SegmentationOptions& options() const { return options_; }

  // Summed velocity displacements by vertex id (ids ascending), mm.
  struct Displacements {
    std::vector<uint64_t> ids;
    std::vector<std::array<float, 3>> d;  // Parallel to `ids`.
  };

  const DeformableModel& model() const { return *model_; }
  const ImageForces& forces() const { return *forces_; }
  StopReason stop_reason() const { return stop_; }
  // Coarse-to-fine level (0-based; the last is the final edge length) and its edge length, mm.
  int level() const { return level_; }
  // The levels' edge lengths, coarsest first, mm (the last is the final edge length).
  const std::vector<double>& levels() const { return levels_; }
  double level_edge_length() const;
  // Wall time spent in Step() so far, s.
  double elapsed_seconds() const { return seconds_; }
  // How far the current level is from converging, as of its last check.
  struct ConvergenceProgress {
    int window_iterations = 0;  // Iterations the window covers now (of `window`).
    int window = 0;             // The level's window, iterations.
    bool measured = false;      // A full window was checked at this level (the ratios hold).
    // The window's vertex displacement against its tolerance (over the vertices, leaving out
    // the outlier_fraction allowed; or the largest one against the hard limit of twice the
    // tolerance, whichever is worse), and the largest relative volume change of a label
    // against its tolerance: the level converges when both are at most 1.
    double displacement_ratio = 0;
    double volume_ratio = 0;
  };
  const ConvergenceProgress& convergence() const { return convergence_; }
  // The current regions rasterised on the input image's grid.
  volume::LabelImage Labels() const { return model_->Rasterize(image_.frame); }

 private:
  Segmentation(const volume::Volume& image, const SegmentationOptions& options);
  // `grow_from` (FromSeeds with grow_seeds): the seeds whose regions are grown first (with
  // background seeds among them: all of them compete).
  absl::Status Init(std::unique_ptr<DeformableModel> model, const ShouldStop& stop,
                    const std::vector<SphereSeed>* grow_from = nullptr);
  // The seeds' regions grown on the image's grid with re-estimated models (grow_seeds), or the
  // competition of all the seeds when background seeds are among them, and the model rebuilt
  // from them.
  absl::Status GrowSeeds(const std::vector<SphereSeed>& seeds, const ShouldStop& stop);
  // Takes the model, creates the forces and applies `level` (no model estimation).
  absl::Status Attach(std::unique_ptr<DeformableModel> model, int level,
                      const ShouldStop& stop = {});
  void ApplyLevel();
  // At a coarse level: remembers its start (level_start_); else forgets it.
  void SaveLevelStart();
  // A material present at the level's start has vanished: back to that start, at the next level.
  absl::Status RollBackLevel();
  double CurrentStep() const;
  // Whether the window that ends with per-label measurements `now` converged; measures it into
  // convergence_ (the same decision as an early-out test would make).
  bool WindowConverged(const std::vector<LabelStats>& now);
  // A new window from here, whose first segment starts with the current volumes.
  void RestartWindow();

  // GrowSeeds: growths (each after the models' re-estimation from the last) at most.
  static constexpr int kGrowthRounds = 4;

  const volume::Volume& image_;
  SegmentationOptions options_;
  std::unique_ptr<DeformableModel> model_;
  std::unique_ptr<ImageForces> forces_;
  std::shared_ptr<const SizingField> sizing_;
  std::shared_ptr<CurvatureSizing> adaptive_;  // Set at the final level when enabled.
  std::vector<double> levels_;
  int threads_ = 1;
  volume::ImageFrame estimation_grid_;  // Sub-grid of the image for intensity statistics.
  int level_ = 0;
  // The convergence window's segments, oldest first: the last one gathers the iterations until
  // the next check. Each sums the velocity displacement per vertex id.
  struct Segment {
    int iterations = 0;
    Displacements moved;
    std::vector<LabelStats> start;  // Per-label volumes at its start.
  };
  std::deque<Segment> window_;
  ConvergenceProgress convergence_;
  std::vector<double> moved_scratch_;  // WindowConverged's per-vertex displacements.
  StopReason stop_ = StopReason::kRunning;
  double seconds_ = 0;
  std::optional<LevelStart> level_start_;  // At a coarse level: where it began.
};

}  // namespace ddm::engine

#endif  // DDM_ENGINE_SEGMENTATION_H_

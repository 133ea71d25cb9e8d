// Image-driven velocities for segmentation (paper §4.2): multi-label region competition with
// Gaussian intensity models, geodesic-active-contour edge attraction, per-label balloon forces and
// mean-curvature smoothing, combined with weights.
#ifndef DDM_ENGINE_IMAGE_FORCES_H_
#define DDM_ENGINE_IMAGE_FORCES_H_

#include <algorithm>
#include <cstdint>
#include <map>
#include <memory>
#include <set>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "ddm/engine/intensity_model.h"
#include "ddm/engine/interrupt.h"
#include "ddm/engine/sizing_field.h"
#include "ddm/engine/velocity.h"
#include "ddm/volume/image.h"

namespace ddm::engine {

struct ImageForceOptions {
  // Weight of region competition (dimensionless). Across a facet between labels a (behind) and b
  // (in front), the facet moves into the label that fits I(x) worse, at speed
  // tanh((e_b − e_a)/s) with e_k = ½((I − μ_k)/σ_k)² + log σ_k, s = region_saturation. Two
  // labels: Chan–Vese.
  double region_weight = 1.0;
  // Energy difference s at which the region speed reaches tanh(1) ≈ 0.76 of its maximum
  // (dimensionless, >= 0): larger values slow vertices near the boundary, where noise flips
  // the sign of e_b − e_a, and so damp their jitter. 0: by the models either side — 8 between
  // two Gaussians, whose energies span tens of units across a boundary; ln(1/kMinClassWeight)
  // ≈ 4.6 when a mixture or a density is on one side, whose log-likelihood ratios a class's
  // weight floor bounds by about that.
  double region_saturation = 0.0;
  // The region term reads I from the image smoothed by a Gaussian of this σ, mm (0: the raw
  // image); it tames the noise that makes vertices jitter around the boundary.
  double region_sigma = 1.0;
  // Weight of mean-curvature smoothing, as h·Δx (dimensionless; stable at any weight: it is
  // integrated in explicit substeps of at most 0.05 h²).
  double curvature_weight = 0.2;
  // Weight of the geodesic-active-contour edge attraction −h (∇g·n) n, g = 1/(1 + (|∇G_σ∗I|/K)²)
  // (dimensionless). When > 0, balloon and curvature speeds are also multiplied by g.
  double edge_weight = 0.0;
  // σ of the Gaussian smoothing before the gradient, mm; > 0.
  double edge_sigma = 1.0;
  // Contrast K of the edge-stopping function, image units per mm; 0: the 90th percentile of
  // |∇G_σ∗I| over the image.
  double edge_contrast = 0.0;
  // Per-label inflation speeds (label, speed), dimensionless: a label's region grows (speed > 0)
  // or shrinks into its neighbours.
  std::vector<std::pair<int32_t, double>> balloon;
  // Given intensity models (Gaussians). Labels without one (the background included) are
  // estimated from the current regions by EstimateModels().
  std::vector<IntensityModel> intensity_models;
  // How the estimated models are fitted: robust Gaussians (from the raw image, spread at least
  // 0.1 % of the range), the image's tissue classes reweighted per region (kMixture), Parzen
  // densities of the smoothed image, or per region whichever of a Gaussian and its mixture the
  // classes call for (kAuto, the default: one class or several); the multi-modal kinds' spreads
  // are at least the noise level and 1 % of the robust intensity range. With mixtures, a class
  // that a material (label > 0) is mostly made of keeps only its floor weight in the
  // background's model (tests/bench/README.md, "Intensity models").
  IntensityModelKind intensity_model = IntensityModelKind::kAuto;
  // Further co-registered channels of the image (a T2-weighted scan beside a T1, CT at two
  // windows): at most kMaxChannels − 1, each on the image's grid. Each channel has its own
  // models per label (given ones name their channel; the others are fitted as the image's are)
  // and region competition sums the channels' energies: the channels independent given the
  // label, as in Chan, Sandberg and Vese's active contours for vector-valued images (J. Visual
  // Communication and Image Representation 11:130–141, 2000). The edge term reads the combined
  // contrast Σ_c (|∇G_σ∗I_c| / K_c)² (K_c: each channel's own 90th percentile; edge_contrast,
  // when given, is the image's).
  std::vector<std::shared_ptr<const volume::Volume>> channels;
};

// Channels a segmentation reads at most: the image and three more.
inline constexpr int kMaxChannels = 4;

class ImageForces final : public VelocityModel {
 public:
  // InvalidArgument names the bad field (forces.<name>); Cancelled once `stop` returns true
  // (polled while the image is filtered).
  static absl::StatusOr<std::unique_ptr<ImageForces>> Create(const volume::Volume& image,
                                                             const ImageForceOptions& options,
                                                             const ShouldStop& stop = {});

  // `dt` is the step: the largest data-driven displacement is dt·h (h: the local target edge
  // length from the sizing field). Curvature smoothing adds curvature_weight·dt·h²·Δx.
  absl::Status Displacements(const InterfaceMesh& mesh, double t, double dt,
                             std::vector<Vec3>* displacement) const override;

  // The sizing field giving h (not owned; must outlive the calls). Default: h = 1 mm.
  void set_sizing(const SizingField* sizing) { sizing_ = sizing; }
  // Threads Displacements() may use for its per-vertex image samples (≥ 1).
  void set_threads(int threads) { threads_ = std::max(1, threads); }
  // Re-estimates the automatic intensity models (median and 1.4826·MAD, robust to partial
  // volume) from the voxels of each label in `regions`, on the image's grid or a sub-grid of it.
  // `present`: the materials that have a region now (the labels on the interface mesh). One of
  // them that `regions` misses (a thin seed the sub-grid does not sample) owns the tissue class
  // its seeds' voxels are made of, as a sampled region owns its own; a material that vanished
  // claims nothing.
  void EstimateModels(const volume::LabelImage& regions, const std::set<int32_t>& present = {});
  // Raw intensities the user gave as examples of each label (0: the background): they train the
  // label's model with the weight of its whole region (mixtures: half the class weights come
  // from the examples; Gaussians: the examples join the region's sample; Parzen densities, of
  // the smoothed image, do not use them), and the classes the background's examples hold are
  // never left to a material. Used by the next EstimateModels().
  // Per channel: `examples` are channel `channel`'s intensities (0: the image's).
  void SetExamples(int channel, std::map<int32_t, std::vector<float>> examples) {
    channels_[channel].examples = std::move(examples);
  }
  // Raw intensities inside each material's seed balls: a region that the estimation grid
  // hardly samples (fewer than kMinRegionSamples voxels: a small seed in a thin structure)
  // learns from them too, so that it has a model of its own tissue from the first iteration.
  // Per channel, as SetExamples.
  void SetSeedSamples(int channel, std::map<int32_t, std::vector<float>> samples) {
    channels_[channel].seed_samples = std::move(samples);
  }
  // Channels read: 1 + options.channels.size().
  int num_channels() const { return static_cast<int>(channels_.size()); }
  // Channel c's volume (0: the image).
  const volume::Volume& channel(int c) const { return *channels_[c].image; }
  // Replaces the models in use (a checkpoint's); labels with a given model keep theirs. Models
  // of channels this segmentation does not read are ignored.
  void RestoreModels(const std::vector<IntensityModel>& models);
  // The models in use, sorted by label, then channel.
  const std::vector<IntensityModel>& models() const { return models_; }
  // The model of `label` on channel `c` in use, or null.
  const IntensityModel* ModelOf(int32_t label, int c) const { return Model(label, c); }
  // The image channel `c`'s region term reads (smoothed by region_sigma), on the image's grid.
  const volume::Volume& RegionImage(int c) const { return channels_[c].region_image(); }
  // The image channel `c`'s estimated models describe: the smoothed one for Parzen densities,
  // the raw one for mixtures and Gaussians (fitted to raw voxels), on the image's grid.
  const volume::Volume& ModelImage(int c) const {
    return options_.intensity_model == IntensityModelKind::kParzen ? RegionImage(c)
                                                                   : *channels_[c].image;
  }
  // Largest displacement of the last Displacements() call, mm.
  double last_max_displacement() const { return last_max_displacement_; }

 private:
  ImageForces(const volume::Volume& image, const ImageForceOptions& options);
  // What the forces keep per channel.
  struct Channel {
    const volume::Volume* image = nullptr;  // Not owned (the image, or options_.channels[c − 1]).
    volume::Volume smoothed;                // G_σ ∗ I for the region term (empty: use image).
    double noise = 0;  // NoiseSigma() of the image the region term reads (densities' floor).
    std::vector<GaussianComponent> classes;              // kMixture: fitted to the channel, once.
    std::map<int32_t, std::vector<float>> examples;      // Per label (SetExamples).
    std::map<int32_t, std::vector<float>> seed_samples;  // Per label (SetSeedSamples).
    // The image the region term reads.
    const volume::Volume& region_image() const {
      return smoothed.voxels.empty() ? *image : smoothed;
    }
  };
  // The model of `label` on `channel` in use, or null.
  const IntensityModel* Model(int32_t label, int channel) const;
  double Balloon(int32_t label) const;
  // EstimateModels for one channel, leaving out the voxels of `regions` marked `foreign` (none
  // when empty).
  void EstimateChannel(int c, const volume::LabelImage& regions,
                       const std::vector<uint8_t>& foreign, const std::set<int32_t>& present);
  // The joint class of intensities intensity(c), c = 0 .. num_channels() − 1.
  template <typename Intensity>
  uint16_t JointClass(const Intensity& intensity) const;
  // Several channels: per voxel of `regions`, 1 when its joint class (its tissue class on every
  // channel) is the most frequent one of a material other than its label's. Those voxels are
  // left out of their label's models — the multi-channel form of a material owning its class
  // (one channel's class can be a material's and also half the background's: bright on T1 and
  // dark on T2 is not bright on both).
  std::vector<uint8_t> ForeignVoxels(const volume::LabelImage& regions,
                                     const std::set<int32_t>& present) const;
  void SortModels();

  const volume::Volume& image_;
  ImageForceOptions options_;
  std::vector<Channel> channels_;  // [0]: the image.
  volume::Volume g_;  // Edge-stopping function on the image grid (when edge terms are on).
  // Tissue classes of kMixture: at most this many; a region holds each with at least this weight.
  static constexpr int kMaxClasses = 6;
  static constexpr double kMinClassWeight = 0.01;
  // kAuto: a region whose second class holds less than this weight is one class (a Gaussian).
  static constexpr double kSecondClassWeight = 2 * kMinClassWeight;
  double saturation_ = 8.0;        // region_saturation resolved, between two Gaussians.
  double table_saturation_ = 8.0;  // ... and when a mixture or a density is on either side.
  // Fewer samples than this in a region: its band's samples, and its seeds', join them.
  static constexpr size_t kMinRegionSamples = 64;
  std::vector<IntensityModel> models_;
  std::vector<uint8_t> given_;  // Parallel to models_: user-given (never re-estimated).
  const SizingField* sizing_ = nullptr;
  int threads_ = 1;
  mutable double last_max_displacement_ = 0;
};

}  // namespace ddm::engine

#endif  // DDM_ENGINE_IMAGE_FORCES_H_

// Per-material intensity models for region competition: a Gaussian, or a smoothed histogram
// (Parzen) density that can be multi-modal (a background of air, bone, fat and muscle). Both give
// the energy −log p(I) that region competition compares between the labels either side of a facet.
#ifndef DDM_ENGINE_INTENSITY_MODEL_H_
#define DDM_ENGINE_INTENSITY_MODEL_H_

#include <cstdint>
#include <vector>

#include "ddm/volume/image.h"

namespace ddm::engine {

// How automatic (re-estimated) intensity models are fitted.
enum class IntensityModelKind {
  kGaussian = 0,  // Median and 1.4826·MAD of the region's intensities.
  kMixture = 1,   // The image's tissue classes (a Gaussian mixture fitted to the whole image,
                  // up to 6 components by BIC), reweighted per region: multi-modal, stable.
  kParzen = 2,    // Smoothed histogram of the region's intensities (multi-modal, light tails).
  kAuto = 3,      // Per region: its robust Gaussian when the tissue classes find it made of one
                  // class (no other above 2 % of its weight), else its mixture (kMixture).
};

// The intensity model of one material.
struct IntensityModel {
  int32_t label = 0;   // Material; 0 is the background.
  double mean = 0.0;   // Centre (Gaussian mean; for a density, the sample's median), image units.
  double sigma = 1.0;  // Spread (Gaussian σ; for a density, its robust σ), image units; > 0.
  // A density instead of the Gaussian (empty `energy`: the Gaussian): −log p at energy.size()
  // intensities equally spaced over [lo, hi]; linear in between, the end values beyond.
  double lo = 0.0;
  double hi = 0.0;
  std::vector<float> energy;
  // The channel it describes: 0 the image, c >= 1 the c-th further channel
  // (ImageForceOptions::channels[c − 1]). Last, so that {label, mean, sigma} still reads so.
  int32_t channel = 0;

  // −log p(intensity) − ½ log 2π (the constant left out of the Gaussian's, so both kinds
  // compare and the Gaussian's energy is bit for bit what it always was).
  double Energy(double intensity) const;
};

struct DensityOptions {
  // Histogram bins over the intensity range (>= 16).
  int bins = 256;
  // Weight of a uniform density over the range mixed in (dimensionless, in (0, 1)): an intensity
  // no voxel of the region had costs at most log((hi − lo)/uniform_weight), never infinity.
  double uniform_weight = 1e-3;
};

// A Gaussian fitted robustly (median, 1.4826·MAD, at least `floor`) to `values` (reordered).
IntensityModel FitGaussian(int32_t label, std::vector<float>* values, double floor);

// A Parzen density of `values` over [lo, hi] (lo < hi): a histogram smoothed by a Gaussian
// kernel of Silverman's bandwidth, robust spread, at least `floor` (so that a region of constant
// intensity, like air, still has a density as wide as the noise). `values` is reordered.
IntensityModel FitDensity(int32_t label, std::vector<float>* values, double lo, double hi,
                          double floor, const DensityOptions& options = {});

// One Gaussian of a mixture.
struct GaussianComponent {
  double weight = 1.0;  // Mixing weight, in (0, 1]; a mixture's weights sum to 1.
  double mean = 0.0;    // Image units.
  double sigma = 1.0;   // Image units; > 0.
};

// A Gaussian mixture fitted to `values` by EM on their histogram (`bins` bins over [lo, hi]),
// with 1 to `max_components` components (the count of least BIC), each σ at least `floor`;
// sorted by mean. Empty for no values.
std::vector<GaussianComponent> FitGaussianMixture(const std::vector<float>& values, double lo,
                                                  double hi, double floor, int max_components,
                                                  int bins = 256);

// The mixture as a density model of `label`, tabulated with exact Gaussian tails.
IntensityModel TabulateMixture(int32_t label, const std::vector<GaussianComponent>& mixture,
                               double lo, double hi, int bins = 256);

// FitGaussianMixture then TabulateMixture.
IntensityModel FitMixture(int32_t label, std::vector<float>* values, double lo, double hi,
                          double floor, int max_components = 4, const DensityOptions& options = {});

// The shared `classes` (the image's tissue classes) reweighted for one region: each class's
// weight is its mean responsibility over `values`, at least `min_weight`, then normalised. The
// classes' means and spreads stay: a region can only change how much of each class it holds, so
// its model cannot grow a component out of the other regions' edge voxels.
std::vector<GaussianComponent> ReweightClasses(const std::vector<GaussianComponent>& classes,
                                               const std::vector<float>& values, double min_weight);

// The image's noise level, image units: 1.4826·MAD of the differences between voxels adjacent
// along i, divided by √2 (robust to edges, which are few), over at most `max_samples` pairs.
double NoiseSigma(const volume::Volume& image, int64_t max_samples = 1 << 20);

}  // namespace ddm::engine

#endif  // DDM_ENGINE_INTENSITY_MODEL_H_

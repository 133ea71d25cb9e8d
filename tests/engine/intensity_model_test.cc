// Intensity models: mixtures find the modes a sample has (a bimodal background is bimodal), no
// model is narrower than its floor (a region of air does not collapse to a zero-width model),
// tissue classes reweighted per region keep their shapes, and the energies are −log p.
#include "ddm/engine/intensity_model.h"

#include <cmath>
#include <random>

#include "ddm/engine/image_forces.h"
#include "ddm/engine/segmentation.h"
#include "ddm/volume/phantoms.h"
#include "gtest/gtest.h"

namespace ddm::engine {
namespace {

std::vector<float> Sample(const std::vector<GaussianComponent>& mix, int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<float> out;
  for (int i = 0; i < n; ++i) {
    double r = u(rng);
    size_t c = 0;
    while (c + 1 < mix.size() && r > mix[c].weight) r -= mix[c++].weight;
    out.push_back(
        static_cast<float>(std::normal_distribution<double>(mix[c].mean, mix[c].sigma)(rng)));
  }
  return out;
}

double NormalEnergy(double x, double mean, double sigma) {
  const double z = (x - mean) / sigma;
  return 0.5 * z * z + std::log(sigma) + 0.5 * std::log(2 * M_PI);
}

TEST(IntensityModelTest, ABimodalSampleIsFittedAsBimodal) {
  const std::vector<float> v = Sample({{0.7, 20, 5}, {0.3, 120, 10}}, 50000, 1);
  const auto fit = FitGaussianMixture(v, -20, 180, 1.0, 6);
  ASSERT_EQ(fit.size(), 2u);  // BIC: two components, not one, not six.
  EXPECT_NEAR(fit[0].mean, 20, 0.5);
  EXPECT_NEAR(fit[0].sigma, 5, 0.5);
  EXPECT_NEAR(fit[0].weight, 0.7, 0.02);
  EXPECT_NEAR(fit[1].mean, 120, 1.0);
  EXPECT_NEAR(fit[1].sigma, 10, 1.0);
  // A unimodal sample stays one component.
  const std::vector<float> one = Sample({{1, 50, 8}}, 50000, 2);
  ASSERT_EQ(FitGaussianMixture(one, 0, 100, 1.0, 6).size(), 1u);
  // A small third class far from the others is found (greedy insertion where the fit is worst).
  const std::vector<float> three =
      Sample({{0.9, 20, 3}, {0.095, 80, 3}, {0.005, 200, 3}}, 100000, 3);
  const auto fit3 = FitGaussianMixture(three, 0, 255, 1.0, 6);
  ASSERT_GE(fit3.size(), 3u);
  EXPECT_NEAR(fit3.back().mean, 200, 1.0);
}

TEST(IntensityModelTest, NoModelIsNarrowerThanItsFloor) {
  std::vector<float> air(10000, 0.0f);  // A region of constant intensity (air, no noise).
  std::vector<float> copy = air;
  const IntensityModel g = FitGaussian(0, &copy, 4.0);
  EXPECT_EQ(g.sigma, 4.0);
  copy = air;
  const auto mix = FitGaussianMixture(copy, -50, 200, 4.0, 6);
  ASSERT_FALSE(mix.empty());
  for (const auto& c : mix) EXPECT_GE(c.sigma, 4.0);
  copy = air;
  const IntensityModel parzen = FitDensity(0, &copy, -50, 200, 4.0);
  // The density is at least as wide as the floor: 4 units away costs about ½ more, not ∞.
  EXPECT_LT(parzen.Energy(4.0) - parzen.Energy(0.0), 1.0);
  for (const double x : {-50.0, 0.0, 100.0, 200.0}) EXPECT_TRUE(std::isfinite(parzen.Energy(x)));
}

TEST(IntensityModelTest, EnergiesAreMinusLogDensities) {
  // Up to the same constant, ½ log 2π, left out (the Gaussian's energy as it always was).
  const double c = 0.5 * std::log(2 * M_PI);
  IntensityModel g;
  g.mean = 10;
  g.sigma = 2;
  EXPECT_EQ(g.Energy(13), 0.5 * 1.5 * 1.5 + std::log(2.0));  // Bit for bit.
  EXPECT_NEAR(g.Energy(13), NormalEnergy(13, 10, 2) - c, 1e-12);
  // A tabulated mixture: −log of the weighted sum, with exact tails far out (no floor).
  const std::vector<GaussianComponent> mix = {{0.25, 0, 1}, {0.75, 10, 2}};
  const IntensityModel t = TabulateMixture(1, mix, -10, 30, 401);  // Bins 0.1 apart.
  for (const double x : {-5.0, 0.0, 4.0, 10.0, 25.0}) {
    const double p =
        0.25 * std::exp(-NormalEnergy(x, 0, 1)) + 0.75 * std::exp(-NormalEnergy(x, 10, 2));
    EXPECT_NEAR(t.Energy(x), -std::log(p) - c, 1e-4 * std::max(1.0, -std::log(p))) << x;
  }
  EXPECT_GT(t.Energy(30), 40);  // 10 σ out: still the Gaussian tail, not a cap.
}

TEST(IntensityModelTest, ReweightedClassesKeepTheirShapes) {
  const std::vector<GaussianComponent> classes = {{0.5, 20, 5}, {0.5, 120, 10}};
  const std::vector<float> v = Sample({{1, 120, 10}}, 20000, 4);
  const auto w = ReweightClasses(classes, v, 0.01);
  ASSERT_EQ(w.size(), 2u);
  EXPECT_NEAR(w[0].weight, 0.01 / 1.01, 1e-3);  // The floor, then normalised.
  EXPECT_NEAR(w[1].weight, 1 / 1.01, 1e-3);
  EXPECT_EQ(w[0].mean, 20);
  EXPECT_EQ(w[1].sigma, 10);
}

TEST(IntensityModelTest, NoiseSigmaMeasuresThePhantomsNoise) {
  volume::PhantomOptions o;
  o.frame.size = {48, 48, 48};
  o.noise_sigma = 15;
  EXPECT_NEAR(NoiseSigma(volume::SpherePhantom(o).image), 15, 1.5);
  o.noise_sigma = 0;
  EXPECT_LT(NoiseSigma(volume::SpherePhantom(o).image), 0.5);
}

TEST(IntensityModelTest, ABimodalBackgroundGetsABimodalModel) {
  // Background: air (0) below z = 24, a bright shell (160) above; the object (label 1, 80) is a
  // ball in the middle. The mixture's background is likely at both 0 and 160, not between.
  volume::Volume image;
  image.frame.size = {48, 48, 48};
  volume::LabelImage regions;
  regions.frame = image.frame;
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0, 4);
  for (int k = 0; k < 48; ++k) {
    for (int j = 0; j < 48; ++j) {
      for (int i = 0; i < 48; ++i) {
        const double r = std::hypot(i - 23.5, j - 23.5, k - 23.5);
        const int32_t l = r < 10 ? 1 : 0;
        image.voxels.push_back(static_cast<float>((l ? 80 : k < 24 ? 0 : 160) + noise(rng)));
        regions.voxels.push_back(l);
      }
    }
  }
  ImageForceOptions o;
  o.intensity_model = IntensityModelKind::kMixture;
  auto forces = ImageForces::Create(image, o);
  ASSERT_TRUE(forces.ok()) << forces.status();
  (*forces)->EstimateModels(regions);
  const auto& m = (*forces)->models();
  ASSERT_EQ(m.size(), 2u);
  EXPECT_EQ(m[0].label, 0);
  EXPECT_LT(m[0].Energy(0), m[1].Energy(0) - 3);      // Air: background.
  EXPECT_LT(m[0].Energy(160), m[1].Energy(160) - 3);  // The shell: background too.
  EXPECT_LT(m[1].Energy(80), m[0].Energy(80) - 3);    // The object's intensity: label 1.
  // The Gaussian background sits between its two modes and claims the object's intensity.
  o.intensity_model = IntensityModelKind::kGaussian;
  auto gauss = ImageForces::Create(image, o);
  ASSERT_TRUE(gauss.ok());
  (*gauss)->EstimateModels(regions);
  EXPECT_GT((*gauss)->models()[0].sigma, 40);
}

// Background `bg(i, j, k)` with a ball of label 1 (intensity `object`) in the middle, noise 4.
void BallIn(double object, double (*bg)(int, int, int), volume::Volume* image,
            volume::LabelImage* regions, double radius = 10) {
  image->frame.size = {48, 48, 48};
  regions->frame = image->frame;
  std::mt19937_64 rng(7);
  std::normal_distribution<double> noise(0, 4);
  for (int k = 0; k < 48; ++k) {
    for (int j = 0; j < 48; ++j) {
      for (int i = 0; i < 48; ++i) {
        const int32_t l = std::hypot(i - 23.5, j - 23.5, k - 23.5) < radius ? 1 : 0;
        image->voxels.push_back(static_cast<float>((l ? object : bg(i, j, k)) + noise(rng)));
        regions->voxels.push_back(l);
      }
    }
  }
}

TEST(IntensityModelTest, AutoGivesOneClassRegionsAGaussianAndOthersTheirMixture) {
  // The object is one class: a Gaussian (no table) with the object's mean; the background of air
  // and a bright shell is two: a mixture, likely at both of its modes.
  volume::Volume image;
  volume::LabelImage regions;
  BallIn(
      80, [](int, int, int k) { return k < 24 ? 0.0 : 160.0; }, &image, &regions);
  ImageForceOptions o;
  ASSERT_EQ(o.intensity_model, IntensityModelKind::kAuto);  // The default.
  auto forces = ImageForces::Create(image, o);
  ASSERT_TRUE(forces.ok()) << forces.status();
  (*forces)->EstimateModels(regions);
  const auto& m = (*forces)->models();
  ASSERT_EQ(m.size(), 2u);
  EXPECT_TRUE(m[1].energy.empty());
  EXPECT_NEAR(m[1].mean, 80, 1);
  EXPECT_FALSE(m[0].energy.empty());
  EXPECT_LT(m[0].Energy(0), m[1].Energy(0) - 3);
  EXPECT_LT(m[0].Energy(160), m[1].Energy(160) - 3);
  EXPECT_LT(m[1].Energy(80), m[0].Energy(80) - 3);
  // A one-class background too is a Gaussian: two Gaussians, as with kGaussian.
  volume::Volume flat;
  volume::LabelImage flat_regions;
  BallIn(
      80, [](int, int, int) { return 10.0; }, &flat, &flat_regions);
  auto two = ImageForces::Create(flat, o);
  ASSERT_TRUE(two.ok());
  (*two)->EstimateModels(flat_regions);
  ASSERT_EQ((*two)->models().size(), 2u);
  EXPECT_TRUE((*two)->models()[0].energy.empty());
  EXPECT_NEAR((*two)->models()[0].mean, 10, 1);
  EXPECT_TRUE((*two)->models()[1].energy.empty());
}

TEST(IntensityModelTest, TheBackgroundLeavesAMaterialsTissueToTheMaterial) {
  // A small seed (label 1) in a large object of the same intensity (still background): the
  // mixture background would hold the object's class with its share of the background's voxels
  // and the seed could hardly grow. The material's class keeps only its floor weight there: at
  // the object's intensity the seed's label wins by the floor's margin, ln(0.99/0.01) ≈ 4.6
  // (less the background's other classes' tails).
  volume::Volume image;
  volume::LabelImage regions;
  BallIn(
      120,
      [](int i, int j, int k) {
        if (std::hypot(i - 23.5, j - 23.5, k - 23.5) < 16) return 120.0;  // The object.
        return k < 24 ? 0.0 : 200.0;                                      // Air and a bright shell.
      },
      &image, &regions, /*radius=*/4);
  ImageForceOptions o;
  o.intensity_model = IntensityModelKind::kMixture;
  auto forces = ImageForces::Create(image, o);
  ASSERT_TRUE(forces.ok()) << forces.status();
  (*forces)->EstimateModels(regions);
  const auto& m = (*forces)->models();
  ASSERT_EQ(m.size(), 2u);
  EXPECT_GT(m[0].Energy(120) - m[1].Energy(120), 3.5);
  // The background still describes its own classes.
  EXPECT_LT(m[0].Energy(0), m[1].Energy(0) - 3);
  EXPECT_LT(m[0].Energy(200), m[1].Energy(200) - 3);
}

TEST(IntensityModelTest, AHugeSmoothingDoesNotMakeTheInteriorTestScanTheGrid) {
  // The interior band grows with region_sigma; once, each voxel's test walked band/spacing
  // steps (10^6 here, for every voxel and every re-estimation).
  volume::PhantomOptions po;
  po.frame.size = {32, 32, 32};
  const volume::Phantom ph = volume::SpherePhantom(po);
  ImageForceOptions o;
  o.intensity_model = IntensityModelKind::kMixture;
  o.region_sigma = 1e6;
  auto forces = ImageForces::Create(ph.image, o);
  ASSERT_TRUE(forces.ok()) << forces.status();
  (*forces)->EstimateModels(ph.truth);
  ASSERT_EQ((*forces)->models().size(), 2u);
  for (const auto& m : (*forces)->models()) EXPECT_TRUE(std::isfinite(m.Energy(100)));
}

TEST(IntensityModelTest, AMixtureSegmentationResumesIdentically) {
  volume::PhantomOptions po;
  po.frame.size = {40, 40, 40};
  const volume::Phantom ph = volume::SpherePhantom(po);
  SegmentationOptions options;
  options.forces.intensity_model = IntensityModelKind::kMixture;
  options.convergence.max_iterations = 30;
  auto seg = Segmentation::FromSeeds(ph.image, {{{22, 18, 21}, 4, 1}}, options);
  ASSERT_TRUE(seg.ok()) << seg.status();
  for (int i = 0; i < 12; ++i) ASSERT_TRUE((*seg)->Step().ok());
  auto copy = Segmentation::FromState(ph.image, options, (*seg)->ExportState());
  ASSERT_TRUE(copy.ok()) << copy.status();
  ASSERT_TRUE((*seg)->Run().ok());
  ASSERT_TRUE((*copy)->Run().ok());
  EXPECT_EQ((*seg)->model().mesh().positions, (*copy)->model().mesh().positions);
  ASSERT_EQ((*seg)->forces().models().size(), (*copy)->forces().models().size());
  for (size_t i = 0; i < (*seg)->forces().models().size(); ++i) {
    EXPECT_FALSE((*seg)->forces().models()[i].energy.empty());
    EXPECT_EQ((*seg)->forces().models()[i].energy, (*copy)->forces().models()[i].energy);
  }
}

}  // namespace
}  // namespace ddm::engine

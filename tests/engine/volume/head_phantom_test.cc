// The head phantom is what it says: the brain envelope's analytic volume, BrainWeb's contrasts
// between the tissues, Rician noise of the stated level in the air, an oblique anisotropic grid,
// seed points in their tissues, and the same image for the same seed.
#include "ddm/volume/head_phantom.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <vector>

#include "gtest/gtest.h"

namespace ddm::volume {
namespace {

constexpr double kPi = 3.14159265358979323846;

HeadPhantomOptions Coarse() {
  HeadPhantomOptions o;
  o.spacing = {2.0, 2.0, 2.4};
  return o;
}

double Median(std::vector<float> v) {
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

TEST(HeadPhantomTest, TheBrainMaskIsTheEnvelopesVolume) {
  const HeadPhantom ph = MakeHeadPhantom(Coarse());
  const auto& f = ph.brain.frame;
  int64_t inside = 0;
  for (const int32_t v : ph.brain.voxels) inside += v;
  const double voxel = f.spacing[0] * f.spacing[1] * f.spacing[2];
  const double envelope = 4.0 / 3.0 * kPi * 66 * 82 * 58;  // mm³, the documented semi-axes.
  EXPECT_NEAR(inside * voxel / envelope, 1.0, 0.01);
  // Every brain voxel holds brain tissue or CSF (ventricles, sulci, the fissure); none is skull,
  // fat, muscle, skin or air.
  std::map<int32_t, int64_t> in_brain;
  for (size_t i = 0; i < ph.brain.voxels.size(); ++i) {
    if (ph.brain.voxels[i]) ++in_brain[ph.tissues.voxels[i]];
  }
  for (const auto& [tissue, n] : in_brain) {
    EXPECT_TRUE(tissue == kCsf || tissue == kGreyMatter || tissue == kWhiteMatter)
        << tissue << ": " << n;
  }
  // Grey matter is a substantial part of it (cortex, sulcal banks, deep nuclei).
  const double gm = static_cast<double>(in_brain[kGreyMatter]) / inside;
  EXPECT_GT(gm, 0.2);
  EXPECT_LT(gm, 0.6);
}

// Intensities of `image` per tissue over voxels whose 6 neighbours have the same tissue (no
// partial volume).
std::map<int32_t, std::vector<float>> InteriorValues(const HeadPhantom& ph, const Volume& image) {
  std::map<int32_t, std::vector<float>> values;
  const auto& f = ph.tissues.frame;
  for (int k = 1; k + 1 < f.size[2]; ++k) {
    for (int j = 1; j + 1 < f.size[1]; ++j) {
      for (int i = 1; i + 1 < f.size[0]; ++i) {
        const int32_t t = ph.tissues.At(i, j, k);
        if (ph.tissues.At(i - 1, j, k) != t || ph.tissues.At(i + 1, j, k) != t ||
            ph.tissues.At(i, j - 1, k) != t || ph.tissues.At(i, j + 1, k) != t ||
            ph.tissues.At(i, j, k - 1) != t || ph.tissues.At(i, j, k + 1) != t) {
          continue;
        }
        values[t].push_back(image.At(i, j, k));
      }
    }
  }
  return values;
}

TEST(HeadPhantomTest, TheT2ScanIsBrainWebsSpinEchoOnTheSameGrid) {
  HeadPhantomOptions o = Coarse();
  o.bias_percent = 0;
  const HeadPhantom ph = MakeHeadPhantom(o);
  EXPECT_TRUE(ph.t2.frame.SameGrid(ph.image.frame));
  ASSERT_EQ(ph.t2.voxels.size(), ph.image.voxels.size());
  std::map<int32_t, std::vector<float>> values = InteriorValues(ph, ph.t2);
  for (const int32_t t : {kAir, kCsf, kGreyMatter, kWhiteMatter, kFat, kMuscle}) {
    ASSERT_GT(values[t].size(), 100u) << t;
  }
  std::vector<float> skull;  // Every skull voxel (the coarse grid has no interior ones).
  for (size_t i = 0; i < ph.t2.voxels.size(); ++i) {
    if (ph.tissues.voxels[i] == kSkull) skull.push_back(ph.t2.voxels[i]);
  }
  ASSERT_GT(skull.size(), 100u);
  // Spin echo (TR 3300 ms, TE 120 ms) of Kwan et al.'s T1, T2, PD, CSF at 1000: CSF bright,
  // the skull (no signal) as dark as air — on T1 both are dark.
  EXPECT_NEAR(Median(values[kCsf]), 1000, 10);
  EXPECT_NEAR(Median(values[kGreyMatter]) / 1000, 0.396, 0.015);
  EXPECT_NEAR(Median(values[kWhiteMatter]) / 1000, 0.276, 0.015);
  EXPECT_NEAR(Median(values[kFat]) / 1000, 0.359, 0.015);
  EXPECT_NEAR(Median(values[kMuscle]) / 1000, 0.151, 0.015);
  EXPECT_LT(Median(skull), 0.2 * Median(values[kCsf]));
  // Its own noise: the two scans' air voxels are not the same draws.
  size_t same = 0;
  for (size_t i = 0; i < ph.image.voxels.size(); ++i) {
    same += ph.tissues.voxels[i] == kAir && ph.image.voxels[i] == ph.t2.voxels[i];
  }
  EXPECT_LT(same, 10u);
}

TEST(HeadPhantomTest, ContrastsAreBrainWebsAndTheNoiseIsRician) {
  HeadPhantomOptions o = Coarse();
  o.bias_percent = 0;
  const HeadPhantom ph = MakeHeadPhantom(o);
  std::map<int32_t, std::vector<float>> values = InteriorValues(ph, ph.image);
  for (const int32_t t : {kAir, kCsf, kGreyMatter, kWhiteMatter, kFat, kMuscle}) {
    ASSERT_GT(values[t].size(), 100u) << t;
  }
  // Spoiled FLASH (TR 18 ms, TE 10 ms, 30°) of Kwan et al.'s T1, T2*, PD, white matter at 1000.
  EXPECT_NEAR(Median(values[kWhiteMatter]), 1000, 10);
  EXPECT_NEAR(Median(values[kGreyMatter]) / 1000, 0.741, 0.015);
  EXPECT_NEAR(Median(values[kCsf]) / 1000, 0.299, 0.015);
  EXPECT_NEAR(Median(values[kFat]) / 1000, 1.69, 0.03);
  EXPECT_NEAR(Median(values[kMuscle]) / 1000, 0.667, 0.015);
  // Air: Rayleigh with σ = 3 % of white matter, mean σ·√(π/2).
  double sum = 0;
  for (const float v : values[kAir]) sum += v;
  EXPECT_NEAR(sum / values[kAir].size(), 30 * std::sqrt(kPi / 2), 1.5);
  // The bias field: white matter's spread grows with it.
  const HeadPhantom biased = MakeHeadPhantom(Coarse());
  std::vector<float> wm;
  for (size_t i = 0; i < biased.tissues.voxels.size(); ++i) {
    if (biased.tissues.voxels[i] == kWhiteMatter) wm.push_back(biased.image.voxels[i]);
  }
  std::sort(wm.begin(), wm.end());
  const double spread = wm[wm.size() * 95 / 100] - wm[wm.size() * 5 / 100];
  std::sort(values[kWhiteMatter].begin(), values[kWhiteMatter].end());
  const auto& flat = values[kWhiteMatter];
  EXPECT_GT(spread, 1.5 * (flat[flat.size() * 95 / 100] - flat[flat.size() * 5 / 100]));
}

TEST(HeadPhantomTest, TheGridIsObliqueAndAnisotropicAndTheSeedPointsAreInTheirTissues) {
  const HeadPhantom ph = MakeHeadPhantom({});
  const ImageFrame& f = ph.image.frame;
  EXPECT_EQ(f.spacing[2], 1.2);
  EXPECT_EQ(f.spacing[0], 1.0);
  EXPECT_LT(f.direction[4], std::cos(11.0 * kPi / 180));  // 12° about x, then 5° about z.
  EXPECT_NE(f.direction[1], 0.0);
  const auto tissue_at = [&ph](const Point3& p) { return NearestLabel(ph.tissues, p); };
  EXPECT_EQ(tissue_at(ph.brain_center), kWhiteMatter);
  EXPECT_EQ(tissue_at(ph.white_matter), kWhiteMatter);
  EXPECT_EQ(tissue_at(ph.grey_matter), kGreyMatter);
  EXPECT_EQ(tissue_at(ph.ventricle), kCsf);
  EXPECT_EQ(NearestLabel(ph.brain, ph.ventricle), 1);  // Ventricles are brain.
  EXPECT_EQ(tissue_at(ph.csf), kCsf);
  EXPECT_EQ(NearestLabel(ph.brain, ph.csf), 0);  // Outside the brain's surface.
  for (const Point3& q : ph.skull) EXPECT_EQ(tissue_at(q), kSkull);
}

TEST(HeadPhantomTest, TheSameSeedGivesTheSameImage) {
  const HeadPhantom a = MakeHeadPhantom(Coarse()), b = MakeHeadPhantom(Coarse());
  EXPECT_EQ(a.image.voxels, b.image.voxels);
  HeadPhantomOptions other = Coarse();
  other.seed = 2;
  const HeadPhantom c = MakeHeadPhantom(other);
  EXPECT_NE(a.image.voxels, c.image.voxels);
  EXPECT_NE(a.tissues.voxels, c.tissues.voxels);  // Another gyral pattern.
}

}  // namespace
}  // namespace ddm::volume

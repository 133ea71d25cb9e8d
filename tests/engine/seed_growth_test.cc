// Seeded region growing on the voxel grid (GrowRegions, PaintSeeds) and its use by a
// segmentation whose seeds are too small for coarse levels: a thin shell from a one-voxel seed.
#include "ddm/engine/seed_growth.h"

#include <cmath>
#include <random>

#include "ddm/engine/metrics.h"
#include "ddm/engine/segmentation.h"
#include "gtest/gtest.h"

namespace ddm::engine {
namespace {

constexpr int kN = 48;
constexpr double kCentre = 23.5;
constexpr double kShellIn = 14, kShellOut = 17;  // A spherical shell 3 voxels thick.

double Radius(int i, int j, int k) {
  return std::sqrt((i - kCentre) * (i - kCentre) + (j - kCentre) * (j - kCentre) +
                   (k - kCentre) * (k - kCentre));
}
bool InShell(int i, int j, int k) {
  const double r = Radius(i, j, k);
  return r >= kShellIn && r < kShellOut;
}
// A ball of the shell's tissue that does not touch it (a corner).
bool InBlob(int i, int j, int k) {
  return (i - 5) * (i - 5) + (j - 5) * (j - 5) + (k - 5) * (k - 5) < 16;
}

// The shell and the blob at 100, the rest 0, with Gaussian noise of σ `noise`; `core` > 0:
// the ball inside the shell (r < kShellIn) at `core`.
struct Phantom {
  volume::Volume image;
  volume::LabelImage shell, core;  // Truths: 1 inside.
};
Phantom MakePhantom(double noise, float core = 0) {
  Phantom p;
  volume::ImageFrame f;
  f.size = {kN, kN, kN};
  p.image.frame = p.shell.frame = p.core.frame = f;
  p.image.voxels.resize(f.num_voxels());
  p.shell.voxels.assign(f.num_voxels(), 0);
  p.core.voxels.assign(f.num_voxels(), 0);
  std::mt19937 rng(11);
  std::normal_distribution<float> gauss(0, static_cast<float>(noise));
  for (int k = 0; k < kN; ++k) {
    for (int j = 0; j < kN; ++j) {
      for (int i = 0; i < kN; ++i) {
        const size_t o = f.Offset(i, j, k);
        float v = 0;
        if (InShell(i, j, k) || InBlob(i, j, k)) v = 100;
        if (Radius(i, j, k) < kShellIn) v = core;
        p.image.voxels[o] = v + gauss(rng);
        p.shell.voxels[o] = InShell(i, j, k) ? 1 : 0;
        p.core.voxels[o] = Radius(i, j, k) < kShellIn ? 1 : 0;
      }
    }
  }
  return p;
}

std::unique_ptr<ImageForces> Forces(const volume::Volume& image,
                                    const std::vector<IntensityModel>& models) {
  ImageForceOptions o;
  o.region_sigma = 0;  // The raw image: the test knows its noise.
  o.intensity_models = models;
  auto forces = ImageForces::Create(image, o);
  EXPECT_TRUE(forces.ok()) << forces.status();
  return forces.ok() ? std::move(*forces) : nullptr;
}

volume::LabelImage Seeds(const volume::ImageFrame& f, const std::vector<SphereSeed>& seeds) {
  volume::LabelImage start;
  start.frame = f;
  start.voxels.assign(f.num_voxels(), 0);
  PaintSeeds(seeds, &start);
  return start;
}

double Dice(const volume::LabelImage& a, int32_t la, const volume::LabelImage& b, int32_t lb) {
  double na = 0, nb = 0, both = 0;
  for (size_t o = 0; o < a.voxels.size(); ++o) {
    na += a.voxels[o] == la;
    nb += b.voxels[o] == lb;
    both += a.voxels[o] == la && b.voxels[o] == lb;
  }
  return na + nb > 0 ? 2 * both / (na + nb) : 0;
}

// A seed voxel in the shell, on the +x axis.
const SphereSeed kShellSeed = {{kCentre + 15.5, kCentre, kCentre}, 0.5, 1};

TEST(PaintSeedsTest, ABallSmallerThanAVoxelMarksTheVoxelNearestItsCentre) {
  volume::ImageFrame f;
  f.size = {8, 8, 8};
  const volume::LabelImage l = Seeds(f, {{{3.2, 4.4, 5.1}, 0.1, 3}});
  int marked = 0;
  for (const int32_t v : l.voxels) marked += v != 0;
  EXPECT_EQ(marked, 1);
  EXPECT_EQ(l.At(3, 4, 5), 3);
}

TEST(PaintSeedsTest, ACentreHalfAVoxelOutsideTheGridMarksNothing) {
  // Index −0.5 rounds to −1: the voxel "nearest" it would be the previous row's last.
  volume::ImageFrame f;
  f.size = {8, 8, 8};
  const volume::LabelImage l = Seeds(f, {{{-0.5, 3, 3}, 0.1, 1}});
  for (const int32_t v : l.voxels) EXPECT_EQ(v, 0);
}

TEST(PaintSeedsTest, TheFirstSeedWinsAndBackgroundSeedsAreNotPainted) {
  volume::ImageFrame f;
  f.size = {12, 12, 12};
  const volume::LabelImage l =
      Seeds(f, {{{5, 5, 5}, 2.5, 1}, {{6, 5, 5}, 2.5, 2}, {{2, 9, 9}, 1.5, 0}});
  EXPECT_EQ(l.At(5, 5, 5), 1);
  EXPECT_EQ(l.At(6, 5, 5), 1);  // In both balls.
  EXPECT_EQ(l.At(8, 5, 5), 2);  // Only in the second.
  EXPECT_EQ(l.At(2, 9, 9), 0);  // A background example.
  // Inside: distance to the centre below the radius, and nothing else.
  int first = 0;
  for (int k = 0; k < 12; ++k) {
    for (int j = 0; j < 12; ++j) {
      for (int i = 0; i < 12; ++i) {
        first += (i - 5) * (i - 5) + (j - 5) * (j - 5) + (k - 5) * (k - 5) < 6.25;
      }
    }
  }
  int ones = 0;
  for (const int32_t v : l.voxels) ones += v == 1;
  EXPECT_EQ(ones, first);
}

TEST(GrowRegionsTest, FillsTheConnectedShellAndNotTheSeparateBlob) {
  const Phantom p = MakePhantom(15);
  auto forces = Forces(p.image, {{1, 100, 15}, {0, 0, 15}});
  ASSERT_NE(forces, nullptr);
  const auto grown = GrowRegions(*forces, Seeds(p.image.frame, {kShellSeed}), {1});
  ASSERT_TRUE(grown.has_value());
  EXPECT_GT(Dice(*grown, 1, p.shell, 1), 0.99);
  for (int k = 0; k < kN; ++k) {
    for (int j = 0; j < kN; ++j) {
      for (int i = 0; i < kN; ++i) {
        if (InBlob(i, j, k)) ASSERT_EQ(grown->At(i, j, k), 0) << i << " " << j << " " << k;
      }
    }
  }
}

TEST(GrowRegionsTest, TwoMaterialsMeetAndNeitherCrossesTheOther) {
  // The core (200) touches the shell (100) from inside; a seed in each.
  const Phantom p = MakePhantom(15, 200);
  auto forces = Forces(p.image, {{1, 100, 15}, {2, 200, 15}, {0, 0, 15}});
  ASSERT_NE(forces, nullptr);
  const auto grown = GrowRegions(
      *forces, Seeds(p.image.frame, {kShellSeed, {{kCentre, kCentre, kCentre}, 2, 2}}), {1, 2});
  ASSERT_TRUE(grown.has_value());
  EXPECT_GT(Dice(*grown, 1, p.shell, 1), 0.99);
  EXPECT_GT(Dice(*grown, 2, p.core, 1), 0.99);
}

TEST(GrowRegionsTest, ASeedTheBackgroundFitsBetterDoesNotGrow) {
  const Phantom p = MakePhantom(15);
  auto forces = Forces(p.image, {{1, 100, 15}, {0, 0, 15}});
  ASSERT_NE(forces, nullptr);
  // In the air between the shell and the blob.
  const volume::LabelImage start = Seeds(p.image.frame, {{{kCentre, kCentre, kCentre}, 2, 1}});
  const auto grown = GrowRegions(*forces, start, {1});
  ASSERT_TRUE(grown.has_value());
  EXPECT_EQ(grown->voxels, start.voxels);
}

TEST(GrowRegionsTest, APocketGoesToTheMaterialAndACavityStaysBackground) {
  // The core inside the shell, unreachable from the outside air: at 100 (the shell's tissue,
  // but no face-adjacent path from the seed as the core is set apart by a gap of air below)
  // it is a pocket of the material; at 0 (air) a cavity that stays background.
  for (const float core : {100.f, 0.f}) {
    Phantom p = MakePhantom(5, core);
    // A gap of air 1 voxel thick between the shell and the core.
    for (int k = 0; k < kN; ++k) {
      for (int j = 0; j < kN; ++j) {
        for (int i = 0; i < kN; ++i) {
          const double r = Radius(i, j, k);
          if (r >= kShellIn - 1.5 && r < kShellIn)
            p.image.voxels[p.image.frame.Offset(i, j, k)] = 0;
        }
      }
    }
    auto forces = Forces(p.image, {{1, 100, 15}, {0, 0, 15}});
    ASSERT_NE(forces, nullptr);
    const auto grown = GrowRegions(*forces, Seeds(p.image.frame, {kShellSeed}), {1});
    ASSERT_TRUE(grown.has_value());
    const int32_t centre = grown->At(24, 24, 24);
    EXPECT_EQ(centre, core > 0 ? 1 : 0) << "core " << core;
    EXPECT_EQ(grown->At(24 + 13, 24, 24), 0) << "the gap stays background (core " << core << ")";
  }
}

TEST(GrowRegionsTest, StopsWhenAsked) {
  // A uniform volume of the material: the flood visits every voxel, 110³ > 2^20 of them.
  volume::Volume image;
  image.frame.size = {110, 110, 110};
  image.voxels.assign(image.frame.num_voxels(), 100.f);
  auto forces = Forces(image, {{1, 100, 15}, {0, 0, 15}});
  ASSERT_NE(forces, nullptr);
  int polls = 0;
  const auto grown = GrowRegions(*forces, Seeds(image.frame, {{{50, 50, 50}, 1, 1}}), {1},
                                 [&polls] { return ++polls >= 1; });
  EXPECT_FALSE(grown.has_value());
  EXPECT_EQ(polls, 1);
}

// A segmentation from a seed of one voxel in the 3-voxel shell: grown first, it has the shell
// at its first iteration and converges on it; from the ball alone, the same iterations leave it
// a patch.
TEST(SeedGrowthSegmentationTest, AThinShellFromATinySeedIsFoundAtOnce) {
  const Phantom p = MakePhantom(15);
  const SphereSeed seed = {{kCentre + 15.5, kCentre, kCentre}, 1, 1};
  SegmentationOptions o;
  o.convergence.max_iterations = 60;
  auto grown = Segmentation::FromSeeds(p.image, {seed}, o);
  ASSERT_TRUE(grown.ok()) << grown.status();
  EXPECT_EQ((*grown)->level(), 0);
  auto first = DiceScores((*grown)->Labels(), p.shell);
  ASSERT_TRUE(first.ok());
  ASSERT_FALSE(first->empty());
  EXPECT_GT((*first)[0].dice, 0.85);
  auto r = (*grown)->Run();
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(*r, StopReason::kConverged);
  auto last = DiceScores((*grown)->Labels(), p.shell);
  ASSERT_TRUE(last.ok());
  EXPECT_GT((*last)[0].dice, 0.9);
  const int64_t iterations = (*grown)->model().ExportState().iteration;

  o.grow_seeds = false;
  o.convergence.max_iterations = static_cast<int>(iterations);
  auto ball = Segmentation::FromSeeds(p.image, {seed}, o);
  ASSERT_TRUE(ball.ok()) << ball.status();
  ASSERT_TRUE((*ball)->Run().ok());
  auto without = DiceScores((*ball)->Labels(), p.shell);
  ASSERT_TRUE(without.ok());
  const double dice = without->empty() ? 0.0 : (*without)[0].dice;
  std::printf("shell Dice after %lld iterations: grown first %.3f, from the ball %.3f\n",
              static_cast<long long>(iterations), (*last)[0].dice, dice);
  EXPECT_LT(dice, 0.5);
}

// A grown segmentation's checkpoint resumes identically (given its seeds again, as the server
// does: they cap the region term's smoothing).
TEST(SeedGrowthSegmentationTest, AGrownSegmentationResumesIdentically) {
  const Phantom p = MakePhantom(15);
  const SphereSeed seed = {{kCentre + 15.5, kCentre, kCentre}, 1, 1};
  SegmentationOptions o;
  o.convergence.max_iterations = 20;
  auto seg = Segmentation::FromSeeds(p.image, {seed}, o);
  ASSERT_TRUE(seg.ok()) << seg.status();
  for (int i = 0; i < 6; ++i) ASSERT_TRUE((*seg)->Step().ok());
  SegmentationOptions resumed = o;
  resumed.examples.seeds = {seed};
  auto copy = Segmentation::FromState(p.image, resumed, (*seg)->ExportState());
  ASSERT_TRUE(copy.ok()) << copy.status();
  ASSERT_TRUE((*seg)->Run().ok() && (*copy)->Run().ok());
  EXPECT_EQ((*seg)->model().mesh().positions, (*copy)->model().mesh().positions);
  EXPECT_EQ((*seg)->model().mesh().ids, (*copy)->model().mesh().ids);
}

// Seeds that compete (CompeteSeeds): a head in miniature — a core (the brain, 100) inside a dark
// ring (20) inside a bright shell of the core's intensity (the scalp, 100), air outside — with
// a bridge of partial volume (60) through the ring along +x, 3 × 3 voxels, noise σ 8.
constexpr double kCoreOut = 11, kRingOut = 14, kScalpOut = 18;
struct Head {
  volume::Volume image;
  volume::LabelImage core, scalp;  // Truths: 1 inside.
};
Head MakeHead() {
  Head h;
  volume::ImageFrame f;
  f.size = {kN, kN, kN};
  h.image.frame = h.core.frame = h.scalp.frame = f;
  h.image.voxels.resize(f.num_voxels());
  h.core.voxels.assign(f.num_voxels(), 0);
  h.scalp.voxels.assign(f.num_voxels(), 0);
  std::mt19937 rng(5);
  std::normal_distribution<float> gauss(0, 8);
  for (int k = 0; k < kN; ++k) {
    for (int j = 0; j < kN; ++j) {
      for (int i = 0; i < kN; ++i) {
        const size_t o = f.Offset(i, j, k);
        const double r = Radius(i, j, k);
        const bool tunnel =
            i > kCentre && std::abs(j - kCentre) < 1.5 && std::abs(k - kCentre) < 1.5;
        float v = 0;
        if (r < kCoreOut)
          v = 100;
        else if (r < kRingOut && tunnel)
          v = 60;
        else if (r < kRingOut)
          v = 20;
        else if (r < kScalpOut)
          v = 100;
        h.image.voxels[o] = v + gauss(rng);
        h.core.voxels[o] = r < kCoreOut ? 1 : 0;
        h.scalp.voxels[o] = r >= kRingOut && r < kScalpOut ? 1 : 0;
      }
    }
  }
  return h;
}
const SphereSeed kCoreSeed = {{kCentre, kCentre, kCentre}, 4, 1};
// Background seeds on the scalp, one on each side (as a user clicks around a head).
const std::vector<SphereSeed> kScalpSeeds = {
    {{kCentre + 16, kCentre, kCentre}, 1.5, 0}, {{kCentre - 16, kCentre, kCentre}, 1.5, 0},
    {{kCentre, kCentre + 16, kCentre}, 1.5, 0}, {{kCentre, kCentre - 16, kCentre}, 1.5, 0},
    {{kCentre, kCentre, kCentre + 16}, 1.5, 0}, {{kCentre, kCentre, kCentre - 16}, 1.5, 0}};
std::vector<SphereSeed> AllSeeds() {
  std::vector<SphereSeed> all = {kCoreSeed};
  all.insert(all.end(), kScalpSeeds.begin(), kScalpSeeds.end());
  return all;
}

// Label-1 voxels of `l` in the truth's region.
double Share(const volume::LabelImage& l, const volume::LabelImage& truth) {
  double in = 0, all = 0;
  for (size_t o = 0; o < l.voxels.size(); ++o) {
    all += truth.voxels[o] == 1;
    in += truth.voxels[o] == 1 && l.voxels[o] == 1;
  }
  return in / all;
}

TEST(CompeteSeedsTest, BackgroundSeedsKeepTheScalpOutWhereAFloodGoesThroughTheBridge) {
  const Head h = MakeHead();
  auto forces = Forces(h.image, {{1, 100, 8}, {0, 0, 8}});
  ASSERT_NE(forces, nullptr);
  volume::LabelImage sources;
  sources.frame = h.image.frame;
  sources.voxels.assign(h.image.frame.num_voxels(), -1);
  PaintSeeds(AllSeeds(), &sources, /*background=*/true);
  EXPECT_EQ(sources.At(39, 23, 23), 0);  // The background seed is painted.
  const auto competed = CompeteSeeds(*forces, sources);
  ASSERT_TRUE(competed.has_value());
  for (const int32_t l : competed->voxels) ASSERT_TRUE(l == 0 || l == 1);
  // The core is the material's; the scalp the background's. (The ring, of neither's
  // intensity, goes to whichever seed is nearer along the noise.)
  EXPECT_GT(Share(*competed, h.core), 0.95);
  EXPECT_LT(Share(*competed, h.scalp), 0.05);
  // Again: the same labels.
  EXPECT_EQ(CompeteSeeds(*forces, sources)->voxels, competed->voxels);
  // The flood of voxels the material's model explains best takes the scalp through the bridge.
  const auto flooded = GrowRegions(*forces, Seeds(h.image.frame, {kCoreSeed}), {1});
  ASSERT_TRUE(flooded.has_value());
  EXPECT_GT(Share(*flooded, h.scalp), 0.9);
}

TEST(CompeteSeedsTest, StopsWhenAsked) {
  volume::Volume image;
  image.frame.size = {110, 110, 110};
  image.voxels.assign(image.frame.num_voxels(), 100.f);
  auto forces = Forces(image, {{1, 100, 15}, {0, 0, 15}});
  ASSERT_NE(forces, nullptr);
  volume::LabelImage sources;
  sources.frame = image.frame;
  sources.voxels.assign(image.frame.num_voxels(), -1);
  PaintSeeds({{{50, 50, 50}, 1, 1}, {{5, 5, 5}, 1, 0}}, &sources, true);
  int polls = 0;
  EXPECT_FALSE(CompeteSeeds(*forces, sources, [&polls] { return ++polls >= 1; }).has_value());
  EXPECT_EQ(polls, 1);
}

// Through a segmentation: a background seed makes the seeds compete first, and the model,
// started from the result at the final edge length, keeps the scalp out; the same core seed
// alone (its balls grown by the mesh over coarse levels) takes the scalp through the bridge.
TEST(CompeteSeedsTest, ASegmentationWithBackgroundSeedsKeepsTheScalpOut) {
  const Head h = MakeHead();
  SegmentationOptions o;
  o.convergence.max_iterations = 150;
  auto with = Segmentation::FromSeeds(h.image, AllSeeds(), o);
  ASSERT_TRUE(with.ok()) << with.status();
  EXPECT_EQ((*with)->levels().size(), 1u);
  EXPECT_GT(Share((*with)->Labels(), h.core), 0.95);
  auto r = (*with)->Run();
  ASSERT_TRUE(r.ok()) << r.status();
  const volume::LabelImage labels = (*with)->Labels();
  auto without = Segmentation::FromSeeds(h.image, {kCoreSeed}, o);
  ASSERT_TRUE(without.ok()) << without.status();
  ASSERT_TRUE((*without)->Run().ok());
  const volume::LabelImage alone = (*without)->Labels();
  std::printf(
      "core and scalp shares: with the background seeds %.3f, %.3f (%s after %lld "
      "iterations); without %.3f, %.3f\n",
      Share(labels, h.core), Share(labels, h.scalp), StopReasonName(*r),
      static_cast<long long>((*with)->model().ExportState().iteration), Share(alone, h.core),
      Share(alone, h.scalp));
  EXPECT_EQ(*r, StopReason::kConverged);
  EXPECT_GT(Share(labels, h.core), 0.95);
  EXPECT_LT(Share(labels, h.scalp), 0.1);
  EXPECT_GT(Share(alone, h.scalp), 0.5);
}

}  // namespace
}  // namespace ddm::engine

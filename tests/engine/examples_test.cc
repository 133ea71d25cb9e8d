// Examples train the models without painting: label-0 seeds and an examples image (on its own
// grid) keep a tissue in the background's model that a material would otherwise take; examples
// of a material teach it a class its seed lacks; a seed too small for the estimation grid learns
// from its own voxels and, while on the mesh, owns its seeds' class; a material leaves another
// material's class to it; bad examples are refused naming the field.
#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include "ddm/engine/segmentation.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace ddm::engine {
namespace {

using ::testing::HasSubstr;

// 48³, 1 mm: air (10) but for two balls of tissue A (120) — the object at (14, 24, 24) and a
// look-alike at (36, 24, 24) — and a slab of tissue B (200) at z >= 40. Noise 4.
volume::Volume TwoLookAlikes() {
  volume::Volume v;
  v.frame.size = {48, 48, 48};
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0, 4);
  for (int k = 0; k < 48; ++k) {
    for (int j = 0; j < 48; ++j) {
      for (int i = 0; i < 48; ++i) {
        double x = 10;
        if (std::hypot(i - 14, j - 24, k - 24) < 9 || std::hypot(i - 36, j - 24, k - 24) < 9) {
          x = 120;
        }
        if (k >= 40) x = 200;
        v.voxels.push_back(static_cast<float>(x + noise(rng)));
      }
    }
  }
  return v;
}

SegmentationOptions Options() {
  SegmentationOptions o;
  o.forces.intensity_model = IntensityModelKind::kMixture;
  return o;
}

double Energy(const Segmentation& s, int32_t label, double x) {
  for (const IntensityModel& m : s.forces().models()) {
    if (m.label == label) return m.Energy(x);
  }
  return NAN;
}

const SphereSeed kObject{{14, 24, 24}, 3, 1};

TEST(ExamplesTest, ABackgroundSeedKeepsItsTissueInTheBackground) {
  const volume::Volume image = TwoLookAlikes();
  // Label-0 seeds only train here: with growth they also compete on the voxels first
  // (CompeteSeeds), and the air, which no seed marks, would be shared between the two balls.
  SegmentationOptions o = Options();
  o.grow_seeds = false;
  auto plain = Segmentation::FromSeeds(image, {kObject}, o);
  ASSERT_TRUE(plain.ok()) << plain.status();
  // Without examples tissue A is the object's: the background keeps only its floor of it.
  const double before = Energy(**plain, 0, 120);
  auto shown = Segmentation::FromSeeds(image, {kObject, {{36, 24, 24}, 5, 0}}, o);
  ASSERT_TRUE(shown.ok()) << shown.status();
  const double after = Energy(**shown, 0, 120);
  EXPECT_LT(after, before - 2);  // A is background too: far likelier there.
  EXPECT_LT(Energy(**shown, 0, 10), Energy(**shown, 1, 10) - 3);  // Still the air's.
  // Not painted: the model has one material, and the look-alike is background in it.
  const auto labels = (*shown)->model().TakeSnapshot().labels;
  ASSERT_EQ(labels.size(), 1u);
  EXPECT_EQ(labels[0].label, 1);
  EXPECT_EQ(volume::NearestLabel((*shown)->Labels(), {36, 24, 24}), 0);
}

TEST(ExamplesTest, AnExamplesImageOnItsOwnGridTrainsItsLabels) {
  const volume::Volume image = TwoLookAlikes();
  // 2 mm voxels, shifted by half a voxel, oblique: the look-alike is background (0), the slab is
  // the object's (1), the rest unknown (-1).
  auto ex = std::make_shared<volume::LabelImage>();
  ex->frame.size = {26, 26, 26};
  ex->frame.spacing = {2, 2, 2};
  ex->frame.origin = {-1.5, -1.5, -1.5};
  const double c = std::cos(0.17), sn = std::sin(0.17);  // 10° about z.
  ex->frame.direction = {c, -sn, 0, sn, c, 0, 0, 0, 1};
  for (int k = 0; k < 26; ++k) {
    for (int j = 0; j < 26; ++j) {
      for (int i = 0; i < 26; ++i) {
        const volume::Point3 p = ex->frame.IndexToPhysical(i, j, k);
        int32_t l = -1;
        if (std::hypot(p[0] - 36, p[1] - 24, p[2] - 24) < 5) l = 0;
        if (p[2] >= 42 && p[2] <= 46) l = 1;
        ex->voxels.push_back(l);
      }
    }
  }
  auto plain = Segmentation::FromSeeds(image, {kObject}, Options());
  SegmentationOptions o = Options();
  o.examples.image = ex;
  auto shown = Segmentation::FromSeeds(image, {kObject}, o);
  ASSERT_TRUE(plain.ok() && shown.ok()) << shown.status();
  EXPECT_LT(Energy(**shown, 0, 120), Energy(**plain, 0, 120) - 2);
  // The object's model learnt tissue B from its examples.
  EXPECT_LT(Energy(**shown, 1, 200), Energy(**plain, 1, 200) - 2);
}

TEST(ExamplesTest, ASegmentationWithExamplesResumesIdentically) {
  // The background seed makes the seeds compete first: the model starts from a label image
  // (whose construction removes samples off the interface, leaving the cells in another order
  // than a rebuilt copy's; the interface's triangles are in slot order so that both sum alike).
  // A checkpoint keeps no examples: the caller gives them again (the server: the label-0 seeds
  // of the request as options.examples.balls, its material seeds as options.examples.seeds —
  // they also cap the region term's smoothing — and the examples volume as
  // options.examples.image).
  const volume::Volume image = TwoLookAlikes();
  const SphereSeed background{{36, 24, 24}, 5, 0};
  SegmentationOptions o = Options();
  o.convergence.max_iterations = 40;
  auto seg = Segmentation::FromSeeds(image, {kObject, background}, o);
  ASSERT_TRUE(seg.ok()) << seg.status();
  for (int i = 0; i < 7; ++i) ASSERT_TRUE((*seg)->Step().ok());
  SegmentationOptions resumed = o;
  resumed.examples.balls = {background};
  resumed.examples.seeds = {kObject};
  auto copy = Segmentation::FromState(image, resumed, (*seg)->ExportState());
  ASSERT_TRUE(copy.ok()) << copy.status();
  ASSERT_TRUE((*seg)->Run().ok() && (*copy)->Run().ok());
  EXPECT_EQ((*seg)->model().mesh().positions, (*copy)->model().mesh().positions);
  EXPECT_EQ(Energy(**seg, 0, 120), Energy(**copy, 0, 120));
}

TEST(ExamplesTest, ThousandsOfHugeBackgroundSeedsCostOneScanOfTheirBudget) {
  // 4096 label-0 seeds each as large as the volume: sampled together within one budget (before,
  // each scanned the grid: 4096 × 110 592 voxel tests here, 4096 × 7·10⁶ on a head scan).
  const volume::Volume image = TwoLookAlikes();
  std::vector<SphereSeed> seeds = {kObject};
  for (int i = 0; i < 4096; ++i) seeds.push_back({{24, 24, 44}, 1e6, 0});
  auto seg = Segmentation::FromSeeds(image, seeds, Options());
  ASSERT_TRUE(seg.ok()) << seg.status();
  // They are examples of the whole volume: the background's model holds every tissue.
  EXPECT_LT(Energy(**seg, 0, 200), Energy(**seg, 1, 200));
}

// 96³, 1 mm (the estimation grid samples every second voxel along each axis): air (10) but for
// a slab of tissue (120) 3 mm thick at 46 <= z < 49. Noise 4.
volume::Volume ThinSlab() {
  volume::Volume v;
  v.frame.size = {96, 96, 96};
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0, 4);
  v.voxels.reserve(96 * 96 * 96);
  for (int k = 0; k < 96; ++k) {
    for (int j = 0; j < 96; ++j) {
      for (int i = 0; i < 96; ++i) {
        v.voxels.push_back(static_cast<float>((k >= 46 && k < 49 ? 120 : 10) + noise(rng)));
      }
    }
  }
  return v;
}

// A seed of radius 1.2 mm in a 3 mm sheet holds about one sample of the estimation grid: it
// learns its model from its own voxels (before, it had none, and vanished in a few
// iterations), then spreads along the sheet.
TEST(ExamplesTest, ASeedTooSmallForTheEstimationGridLearnsFromItsVoxels) {
  const volume::Volume image = ThinSlab();
  for (const IntensityModelKind kind : {IntensityModelKind::kAuto, IntensityModelKind::kGaussian}) {
    SegmentationOptions o;
    o.forces.intensity_model = kind;
    o.edge_length = 1.0;
    o.convergence.max_iterations = 40;
    auto seg = Segmentation::FromSeeds(image, {{{48, 48, 47.5}, 1.2, 1}}, o);
    ASSERT_TRUE(seg.ok()) << seg.status();
    const IntensityModel* model = nullptr;
    for (const IntensityModel& m : (*seg)->forces().models()) {
      if (m.label == 1) model = &m;
    }
    ASSERT_NE(model, nullptr);
    EXPECT_NEAR(model->mean, 120, 8);
    EXPECT_LT(Energy(**seg, 1, 120), Energy(**seg, 0, 120) - 3);
    ASSERT_TRUE((*seg)->Run().ok());
    const auto labels = (*seg)->model().TakeSnapshot().labels;
    ASSERT_EQ(labels.size(), 1u);
    // From 7 mm³: tens of times larger after 40 iterations, and still a sheet (in the slab).
    EXPECT_GT(labels[0].volume, 300);
    const volume::LabelImage out = (*seg)->Labels();
    int64_t outside = 0, inside = 0;
    for (int k = 0; k < 96; ++k) {
      for (int j = 0; j < 96; ++j) {
        for (int i = 0; i < 96; ++i) {
          if (out.At(i, j, k) != 1) continue;
          ++(k >= 45 && k < 50 ? inside : outside);
        }
      }
    }
    EXPECT_LT(outside, inside / 20) << static_cast<int>(kind);
  }
}

// Two materials, one seeded across the other's boundary: the ball of material 1 is 77 % air
// and 23 % slab (z >= 40), material 2's is all slab. Material 1's mixture keeps only its floor
// weight of the slab's class, which is material 2's own: the slab's voxels stay material 2's
// (a region's weights are proportions; 23 % would outbid a larger region's smaller share).
TEST(ExamplesTest, AMaterialLeavesAnotherMaterialsClassToIt) {
  const volume::Volume image = TwoLookAlikes();
  const std::vector<SphereSeed> seeds = {{{24, 24, 38.5}, 4, 1}, {{24, 24, 44}, 3, 2}};
  auto seg = Segmentation::FromSeeds(image, seeds, Options());
  ASSERT_TRUE(seg.ok()) << seg.status();
  EXPECT_GT(Energy(**seg, 1, 200), Energy(**seg, 2, 200) + 3.5);
  EXPECT_LT(Energy(**seg, 1, 10), Energy(**seg, 2, 10) - 3);
}

// A ball of tissue A (120, radius 20) inside a 4 mm shell of tissue B (160) in air (10), 96³,
// 1 mm, noise 4: white matter in its cortex (about their T1 contrast). The estimation grid's stride
// is 2 here.
volume::Volume BallInAShell() {
  volume::Volume v;
  v.frame.size = {96, 96, 96};
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0, 4);
  for (int k = 0; k < 96; ++k) {
    for (int j = 0; j < 96; ++j) {
      for (int i = 0; i < 96; ++i) {
        const double r = std::hypot(i - 48, j - 48, k - 48);
        v.voxels.push_back(static_cast<float>((r < 20 ? 120 : r < 24 ? 160 : 10) + noise(rng)));
      }
    }
  }
  return v;
}

// The shell's material starts from a 1.2 mm seed that no estimation-grid voxel falls in (the
// nearest are 1.41 mm away): while it is on the mesh it owns its seeds' class, so the ball's
// material, whose mixture gains that class over partial-volume voxels, does not take the shell,
// and the shell's material spreads along it.
TEST(ExamplesTest, AThinMaterialOnTheMeshOwnsItsSeedsClass) {
  const volume::Volume image = BallInAShell();
  SegmentationOptions o = Options();
  o.edge_length = 1.2;
  o.convergence.max_iterations = 40;
  const std::vector<SphereSeed> seeds = {{{48, 48, 48}, 12, 1}, {{70, 47, 47}, 1.2, 2}};
  auto seg = Segmentation::FromSeeds(image, seeds, o);
  ASSERT_TRUE(seg.ok()) << seg.status();
  ASSERT_TRUE((*seg)->Run().ok());
  EXPECT_GT(Energy(**seg, 1, 160), Energy(**seg, 2, 160) + 3);
  double shell = 0, ball = 0;
  for (const LabelStats& l : (*seg)->model().TakeSnapshot().labels) {
    if (l.label == 2) shell = l.volume;
    if (l.label == 1) ball = l.volume;
  }
  // From 7 mm³ to 378 after 40 iterations (the whole shell is about 24 000 mm³); claiming
  // nothing, it had 266: the ball's material and the background held its class at their
  // proportions. The ball's material stays in the ball (33 510 mm³).
  EXPECT_GT(shell, 320);
  EXPECT_LT(ball, 1.05 * 33510);
}

// Seeds of labels that have no region (overpainted, or never painted: a hostile request can list
// thousands) give those labels a model from their voxels, within one budget for all of them,
// and claim no class from the others: the background and material 1 keep theirs.
TEST(ExamplesTest, SeedsOfLabelsWithoutARegionClaimNothing) {
  const volume::Volume image = TwoLookAlikes();
  volume::LabelImage initial;
  initial.frame = image.frame;
  initial.voxels.assign(image.voxels.size(), 0);
  for (int k = 20; k < 29; ++k) {
    for (int j = 20; j < 29; ++j) {
      for (int i = 10; i < 19; ++i) initial.voxels[initial.frame.Offset(i, j, k)] = 1;
    }
  }
  auto plain = Segmentation::FromLabels(image, initial, Options());
  ASSERT_TRUE(plain.ok()) << plain.status();
  SegmentationOptions o = Options();
  for (int i = 0; i < 4096; ++i) {
    // Balls in the slab, and balls larger than the volume.
    o.examples.seeds.push_back({{24, 24, 44}, i % 2 == 0 ? 3.0 : 1e6, 2 + i % 100});
  }
  auto seeded = Segmentation::FromLabels(image, initial, o);
  ASSERT_TRUE(seeded.ok()) << seeded.status();
  // The slab's class (the seed balls' dominant one) is still the background's.
  EXPECT_NEAR(Energy(**seeded, 0, 200), Energy(**plain, 0, 200), 0.05);
  EXPECT_NEAR(Energy(**seeded, 1, 120), Energy(**plain, 1, 120), 0.05);
  EXPECT_NEAR(Energy(**seeded, 0, 10), Energy(**plain, 0, 10), 0.05);
}

TEST(ExamplesTest, BadExamplesAreRefusedNamingTheField) {
  const volume::Volume image = TwoLookAlikes();
  auto only_background = Segmentation::FromSeeds(image, {{{36, 24, 24}, 5, 0}}, Options());
  EXPECT_EQ(only_background.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(only_background.status().message(), HasSubstr("seeds: at least one seed"));
  auto negative = Segmentation::FromSeeds(image, {kObject, {{36, 24, 24}, 5, -2}}, Options());
  EXPECT_THAT(negative.status().message(), HasSubstr("seeds[1].label"));

  auto ex = std::make_shared<volume::LabelImage>();
  ex->frame.size = {4, 4, 4};
  ex->voxels.assign(64, -1);
  ex->voxels[0] = 3;  // No seed has label 3.
  SegmentationOptions o = Options();
  o.examples.image = ex;
  auto unseeded = Segmentation::FromSeeds(image, {kObject}, o);
  EXPECT_EQ(unseeded.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(unseeded.status().message(), HasSubstr("examples: label 3"));
  // Another frame: nothing labelled lands in the volume.
  ex->voxels[0] = 0;
  ex->frame.origin = {300, 0, 0};
  auto elsewhere = Segmentation::FromSeeds(image, {kObject}, o);
  EXPECT_THAT(elsewhere.status().message(), HasSubstr("examples: no labelled voxel"));
  // A grid whose voxel count is not its size's.
  ex->frame.origin = {0, 0, 0};
  ex->voxels.pop_back();
  auto short_grid = Segmentation::FromSeeds(image, {kObject}, o);
  EXPECT_THAT(short_grid.status().message(), HasSubstr("examples: 63 voxels"));
  // The same checks on the label-image path.
  volume::LabelImage initial;
  initial.frame = image.frame;
  initial.voxels.assign(image.voxels.size(), 0);
  initial.voxels[initial.frame.Offset(14, 24, 24)] = 1;
  auto from_labels = Segmentation::FromLabels(image, initial, o);
  EXPECT_THAT(from_labels.status().message(), HasSubstr("examples: 63 voxels"));
}

}  // namespace
}  // namespace ddm::engine

// Segmentations with known answers: the sphere phantom from a small off-centre seed, in an
// axis-aligned and in an anisotropic, oblique frame; bad input names the field.
#include "ddm/engine/segmentation.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <set>

#include "ddm/engine/metrics.h"
#include "ddm/volume/phantoms.h"
#include "ddm/volume/volume_io.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace ddm::engine {
namespace {

using ::testing::HasSubstr;

volume::PhantomOptions Grid(int n, volume::Point3 spacing = {1, 1, 1}) {
  volume::PhantomOptions o;
  o.frame.size = {n, n, n};
  o.frame.spacing = spacing;
  return o;
}

double SegmentSphere(const volume::Phantom& ph, const Vec3& seed, double radius, StopReason* reason,
                     int64_t* iterations) {
  SegmentationOptions options;
  auto seg = Segmentation::FromSeeds(ph.image, {{seed, radius, 1}}, options);
  EXPECT_TRUE(seg.ok()) << seg.status();
  if (!seg.ok()) return 0;
  absl::StatusOr<StopReason> r = (*seg)->Run();
  EXPECT_TRUE(r.ok()) << r.status();
  *reason = r.ok() ? *r : StopReason::kRunning;
  *iterations = (*seg)->model().iteration();
  auto dice = DiceScores((*seg)->Labels(), ph.truth);
  EXPECT_TRUE(dice.ok());
  EXPECT_TRUE((*seg)->model().IsValid());
  return dice.ok() && dice->size() == 1 ? (*dice)[0].dice : 0.0;
}

TEST(SegmentationTest, SpherePhantomFromSmallOffCentreSeed) {
  const volume::Phantom ph = volume::SpherePhantom(Grid(64));
  // Centre (31.5, 31.5, 31.5), radius 0.3·63 = 18.9 mm; the seed: radius 4 mm, 8 mm off.
  StopReason reason;
  int64_t iterations;
  const double dice = SegmentSphere(ph, {36, 29, 34}, 4, &reason, &iterations);
  std::printf("dice %.4f after %lld iterations (%s)\n", dice, static_cast<long long>(iterations),
              StopReasonName(reason));
  EXPECT_GE(dice, 0.97);
  EXPECT_EQ(reason, StopReason::kConverged);
}

// Convergence checks do not change the evolution: the window checked after every iteration ends
// the run no later than windows laid end to end (check_every = window), at an iteration of the
// same trajectory; checks every 3 iterations end it at a multiple of 3.
TEST(SegmentationTest, ASlidingWindowEndsNoLaterThanWindowsEndToEnd) {
  const volume::Phantom ph = volume::SpherePhantom(Grid(48));
  SegmentationOptions options;
  options.automatic_levels = false;  // One level, from the ball: no growth on the voxels.
  options.grow_seeds = false;
  options.convergence.max_iterations = 300;
  auto run = [&](int check_every, std::vector<double>* volumes) -> int64_t {
    SegmentationOptions o = options;
    o.convergence.check_every = check_every;
    auto seg = Segmentation::FromSeeds(ph.image, {{{26, 22, 25}, 5, 1}}, o);
    EXPECT_TRUE(seg.ok()) << seg.status();
    if (!seg.ok()) return -1;
    auto reason = (*seg)->Run([&](const Snapshot& s) {
      if (volumes) volumes->push_back(s.labels.empty() ? 0.0 : s.labels[0].volume);
    });
    EXPECT_TRUE(reason.ok() && *reason == StopReason::kConverged);
    auto dice = DiceScores((*seg)->Labels(), ph.truth);
    EXPECT_TRUE(dice.ok() && dice->size() == 1 && (*dice)[0].dice >= 0.97);
    return (*seg)->model().iteration();
  };
  const int window = options.convergence.window;
  std::vector<double> end_to_end, sliding;
  const int64_t a = run(window, &end_to_end);
  const int64_t b = run(1, &sliding);
  const int64_t c = run(3, nullptr);
  std::printf("converged after %lld (checks every %d), %lld (every 1), %lld (every 3)\n",
              static_cast<long long>(a), window, static_cast<long long>(b),
              static_cast<long long>(c));
  EXPECT_EQ(a % window, 0);
  EXPECT_GE(b, window);
  EXPECT_LE(b, a);
  EXPECT_LE(c, a + 2);
  EXPECT_EQ(c % 3, 0);
  ASSERT_EQ(sliding.size(), static_cast<size_t>(b));
  ASSERT_GE(end_to_end.size(), sliding.size());
  for (size_t i = 0; i < sliding.size(); ++i) EXPECT_EQ(sliding[i], end_to_end[i]) << i;
}

// A coarse level is checked over its own, longer window: it cannot end before that many
// iterations. (Not monotonic in the window: a sum over a longer window may cancel what a
// shorter one sees, and the hard limit grows with the window.)
TEST(SegmentationTest, ACoarseLevelRunsItsOwnWindow) {
  const volume::Phantom ph = volume::SpherePhantom(Grid(48));
  auto first_level_ends = [&](int coarse_window) -> int64_t {
    SegmentationOptions o;
    o.coarse_levels = {5.0};
    o.convergence.coarse_window = coarse_window;
    auto seg = Segmentation::FromSeeds(ph.image, {{{26, 22, 25}, 8, 1}}, o);
    EXPECT_TRUE(seg.ok()) << seg.status();
    if (!seg.ok()) return -1;
    while ((*seg)->level() == 0 && (*seg)->stop_reason() == StopReason::kRunning) {
      if (!(*seg)->Step().ok()) return -1;
    }
    return (*seg)->level() == 1 ? (*seg)->model().iteration() : -1;
  };
  const int64_t at8 = first_level_ends(8), at12 = first_level_ends(12), at20 = first_level_ends(20);
  std::printf("the coarse level ends after %lld / %lld / %lld iterations (windows 8 / 12 / 20)\n",
              static_cast<long long>(at8), static_cast<long long>(at12),
              static_cast<long long>(at20));
  EXPECT_GE(at8, 8);
  EXPECT_GE(at12, 12);
  EXPECT_GE(at20, 20);
  SegmentationOptions bad;
  bad.convergence.coarse_window = -1;
  auto refused = Segmentation::FromSeeds(ph.image, {{{26, 22, 25}, 8, 1}}, bad);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(refused.status().message(), HasSubstr("convergence.coarse_window"));
}

TEST(SegmentationTest, PhysicalFrameMatters) {
  // The same sphere in an anisotropic (1 × 1 × 2.5 mm) grid with an oblique direction matrix and
  // an origin far from 0: seeds in physical mm, meshes and label images in the volume's frame.
  volume::PhantomOptions o;
  o.frame.size = {64, 64, 26};
  o.frame.spacing = {1, 1, 2.5};
  o.frame.origin = {-120, 35, 410};
  const double a = 0.5, b = 0.3;  // Rotations about z then x.
  const double ca = std::cos(a), sa = std::sin(a), cb = std::cos(b), sb = std::sin(b);
  o.frame.direction = {ca, -sa * cb, sa * sb, sa, ca * cb, -ca * sb, 0, sb, cb};
  const volume::Phantom ph = volume::SpherePhantom(o);
  // The sphere's centre in physical space, and a seed 5.8 mm from it.
  const auto bounds = o.frame.PhysicalBounds();
  const volume::Point3 center = {0.5 * (bounds[0][0] + bounds[1][0]),
                                 0.5 * (bounds[0][1] + bounds[1][1]),
                                 0.5 * (bounds[0][2] + bounds[1][2])};
  StopReason reason;
  int64_t iterations;
  const double dice =
      SegmentSphere(ph, {center[0] + 4, center[1] - 3, center[2] + 3}, 4, &reason, &iterations);
  std::printf("oblique frame: dice %.4f after %lld iterations (%s)\n", dice,
              static_cast<long long>(iterations), StopReasonName(reason));
  EXPECT_GE(dice, 0.97);
  EXPECT_EQ(reason, StopReason::kConverged);
}

TEST(SegmentationTest, ResultsLandInTheVolumesFrame) {
  // The oblique sphere again, through NIfTI files: the label image written next to the volume
  // reads back on the same grid, and the mesh lies on the phantom's sphere in physical mm.
  volume::PhantomOptions o;
  o.frame.size = {48, 48, 20};
  o.frame.spacing = {1, 1, 2.5};
  o.frame.origin = {-120, 35, 410};
  const double a = 0.5, ca = std::cos(a), sa = std::sin(a);
  o.frame.direction = {ca, -sa, 0, sa, ca, 0, 0, 0, 1};
  const volume::Phantom ph = volume::SpherePhantom(o);
  const std::string dir = ::testing::TempDir();
  ASSERT_TRUE(volume::WriteVolume(dir + "/oblique.nii.gz", ph.image).ok());
  absl::StatusOr<volume::Volume> image = volume::ReadVolume(dir + "/oblique.nii.gz");
  ASSERT_TRUE(image.ok()) << image.status();
  const Box3 box = BoundsOf(image->frame);
  const Vec3 c = (box.lo + box.hi) * 0.5;
  auto seg = Segmentation::FromSeeds(*image, {{c + Vec3{3, -2, 2}, 4, 1}}, SegmentationOptions{});
  ASSERT_TRUE(seg.ok()) << seg.status();
  ASSERT_TRUE((*seg)->Run().ok());
  ASSERT_TRUE(volume::WriteLabelImage(dir + "/labels.nii.gz", (*seg)->Labels()).ok());
  absl::StatusOr<volume::LabelImage> labels = volume::ReadLabelImage(dir + "/labels.nii.gz");
  ASSERT_TRUE(labels.ok()) << labels.status();
  EXPECT_TRUE(labels->frame.SameGrid(ph.truth.frame));
  auto dice = DiceScores(*labels, ph.truth);
  ASSERT_TRUE(dice.ok()) << dice.status();
  EXPECT_GE((*dice)[0].dice, 0.97);
  // Hausdorff distance between the mesh and the true boundary: within two voxel diagonals.
  absl::StatusOr<double> hd = HausdorffDistance((*seg)->model().mesh(), 1, ph.truth);
  ASSERT_TRUE(hd.ok()) << hd.status();
  std::printf("Hausdorff %.2f mm\n", *hd);
  EXPECT_LT(*hd, 2 * std::sqrt(1 + 1 + 2.5 * 2.5));
  // The mesh is in physical mm: its vertices are near the phantom's sphere.
  const double r = 0.3 * std::min({box.hi.x - box.lo.x, box.hi.y - box.lo.y, box.hi.z - box.lo.z});
  double worst = 0;
  for (const Vec3& p : (*seg)->model().mesh().positions) {
    worst = std::max(worst, std::fabs(Norm(p - c) - r));
  }
  EXPECT_LT(worst, 3.0);
}

// An organ cut by the field of view: a bright slab through every slice and every column, so
// the front presses against four faces of the volume's box (x and z, lower and upper), where the
// model holds it. It converges there (it ran to max_iterations when the pushes the box stopped
// still counted as motion), fills the slab, and keeps its voxels on the first and last slices
// and columns alike (the upper ones were empty when points on the box's faces were perturbed
// outwards); the label image is the same with one thread and with two.
TEST(SegmentationTest, ARegionCutByTheFieldOfViewConverges) {
  volume::Volume image;
  image.frame.size = {32, 32, 10};
  image.frame.spacing = {1, 1, 2};
  image.voxels.resize(image.frame.num_voxels());
  volume::LabelImage truth;
  truth.frame = image.frame;
  truth.voxels.assign(image.frame.num_voxels(), 0);
  std::mt19937 rng(7);
  std::normal_distribution<float> noise(0, 5);
  for (int k = 0; k < 10; ++k)
    for (int j = 0; j < 32; ++j)
      for (int i = 0; i < 32; ++i) {
        const bool inside = j >= 8 && j < 24;
        image.At(i, j, k) = (inside ? 100.0f : 0.0f) + noise(rng);
        truth.At(i, j, k) = inside ? 1 : 0;
      }
  auto seg = Segmentation::FromSeeds(image, {{{15.5, 15.5, 9}, 3, 1}}, SegmentationOptions{});
  ASSERT_TRUE(seg.ok()) << seg.status();
  absl::StatusOr<StopReason> r = (*seg)->Run();
  ASSERT_TRUE(r.ok()) << r.status();
  const int64_t iterations = (*seg)->model().iteration();
  const volume::LabelImage labels = (*seg)->Labels();
  auto dice = DiceScores(labels, truth);
  ASSERT_TRUE(dice.ok() && dice->size() == 1);
  // Voxels of the label on the first and last slice (k) and column plane (i).
  auto on_slice = [&](int k) {
    int n = 0;
    for (int j = 0; j < 32; ++j)
      for (int i = 0; i < 32; ++i) n += labels.At(i, j, k) == 1;
    return n;
  };
  auto on_column = [&](int i) {
    int n = 0;
    for (int k = 0; k < 10; ++k)
      for (int j = 0; j < 32; ++j) n += labels.At(i, j, k) == 1;
    return n;
  };
  std::printf(
      "%s after %lld iterations, Dice %.4f; slices 0, 9: %d, %d of 512; columns 0, 31: "
      "%d, %d of 160\n",
      StopReasonName(*r), static_cast<long long>(iterations), (*dice)[0].dice, on_slice(0),
      on_slice(9), on_column(0), on_column(31));
  EXPECT_EQ(*r, StopReason::kConverged);
  EXPECT_LT(iterations, 300);
  EXPECT_GE((*dice)[0].dice, 0.95);
  EXPECT_GE(on_slice(0), 0.8 * 512);
  EXPECT_GE(on_slice(9), 0.8 * 512);
  EXPECT_GE(on_column(0), 0.8 * 160);
  EXPECT_GE(on_column(31), 0.8 * 160);
  EXPECT_TRUE((*seg)->model().IsValid());
  (*seg)->SetThreads(1);
  const volume::LabelImage one = (*seg)->model().Rasterize(image.frame);
  (*seg)->SetThreads(2);
  const volume::LabelImage two = (*seg)->model().Rasterize(image.frame);
  EXPECT_EQ(one.voxels, two.voxels);
  EXPECT_EQ(one.voxels, labels.voxels);
}

TEST(SegmentationTest, CoarseToFineReachesTheFinalLevel) {
  const volume::Phantom ph = volume::SpherePhantom(Grid(64));
  SegmentationOptions options;
  options.edge_length = 2;
  options.coarse_levels = {6, 4};
  options.coarse_step = 0.6;
  auto seg = Segmentation::FromSeeds(ph.image, {{{36, 29, 34}, 4, 1}}, options);
  ASSERT_TRUE(seg.ok()) << seg.status();
  absl::StatusOr<StopReason> reason = (*seg)->Run();
  ASSERT_TRUE(reason.ok());
  EXPECT_EQ(*reason, StopReason::kConverged);
  EXPECT_EQ((*seg)->level(), 2);
  EXPECT_EQ((*seg)->level_edge_length(), 2);
  auto dice = DiceScores((*seg)->Labels(), ph.truth);
  ASSERT_TRUE(dice.ok());
  EXPECT_GE((*dice)[0].dice, 0.97);
  // The final sampling follows the final edge length: mean edge within [l_min, l_max].
  double sum = 0;
  int n = 0;
  for (const auto& t : (*seg)->model().mesh().triangles) {
    for (int k = 0; k < 3; ++k) {
      sum += Norm((*seg)->model().mesh().positions[t[k]] -
                  (*seg)->model().mesh().positions[t[(k + 1) % 3]]);
      ++n;
    }
  }
  EXPECT_GT(sum / n, 0.5 * 2);
  EXPECT_LT(sum / n, 1.6 * 2);
}

// The default schedule follows the voxel size, the seeds and the volume: 1.5 voxels at the end
// (at most the smallest seed's radius when the model grows from the balls), doublings of it first
// while they stay within half that radius and 1/24 of the smallest extent; seeds too small for
// any coarse level are grown on the voxels first, and the model starts from those regions at
// 1.5 voxels; a checkpoint keeps the levels it started with.
TEST(SegmentationTest, DefaultLevelsFollowTheSeedsAndTheVolume) {
  const volume::Phantom ph = volume::SpherePhantom(Grid(96, {1, 1, 1.25}));
  struct Case {
    std::vector<SphereSeed> seeds;
    std::vector<double> levels;  // Coarsest first, the final last (grow_seeds off).
    std::vector<double> grown;   // The same with grow_seeds on (the default).
  };
  const std::vector<Case> cases = {
      // r = 19: half is 9.5, 96/24 = 4: 3 then 1.5 (no growth: coarse levels).
      {{{{48, 48, 60}, 19, 1}}, {3, 1.5}, {3, 1.5}},
      // The smallest seed (r = 5) rules: 1.25 allows no doubling of 1.5.
      {{{{48, 48, 60}, 19, 1}, {{20, 20, 60}, 5, 2}}, {1.5}, {1.5}},
      // A seed thinner than the default edge: from the balls, h = its radius (and no coarse
      // level); grown, 1.5 voxels.
      {{{{48, 48, 60}, 19, 1}, {{20, 20, 60}, 1.2, 2}}, {1.2}, {1.5}},
      // Never below the voxel.
      {{{{48, 48, 60}, 19, 1}, {{20, 20, 60}, 0.3, 2}}, {1}, {1.5}},
  };
  for (const bool grow : {false, true}) {
    for (const Case& c : cases) {
      SegmentationOptions o;
      o.grow_seeds = grow;
      o.convergence.max_iterations = 3;
      const std::vector<double>& levels = grow ? c.grown : c.levels;
      auto seg = Segmentation::FromSeeds(ph.image, c.seeds, o);
      ASSERT_TRUE(seg.ok()) << seg.status();
      EXPECT_EQ((*seg)->level_edge_length(), levels.front()) << c.seeds.back().radius;
      const SegmentationState state = (*seg)->ExportState();
      EXPECT_EQ(state.levels, levels) << c.seeds.back().radius << " grow " << grow;
      // Resumed with options that would choose nothing (FromState has no seeds): the state's.
      auto resumed = Segmentation::FromState(ph.image, o, state);
      ASSERT_TRUE(resumed.ok()) << resumed.status();
      EXPECT_EQ((*resumed)->ExportState().levels, levels);
    }
  }
  SegmentationOptions one;
  one.automatic_levels = false;
  auto seg = Segmentation::FromSeeds(ph.image, cases[0].seeds, one);
  ASSERT_TRUE(seg.ok());
  EXPECT_EQ((*seg)->ExportState().levels, std::vector<double>{1.5});
  // A state whose levels are not decreasing edge lengths, or go below a tenth of a voxel, is
  // refused.
  SegmentationState bad = (*seg)->ExportState();
  for (const std::vector<double>& levels :
       std::vector<std::vector<double>>{{1.5, 3}, {3, 1e-6}, {NAN}, {-1}}) {
    bad.levels = levels;
    EXPECT_EQ(Segmentation::FromState(ph.image, one, bad).status().code(),
              absl::StatusCode::kDataLoss)
        << levels.back();
  }
  // A checkpoint from before the levels were kept resumes with the rule it was made with: the
  // options' coarse levels, then edge_length or two voxels.
  bad.levels = {};
  auto old = Segmentation::FromState(ph.image, one, bad);
  ASSERT_TRUE(old.ok()) << old.status();
  EXPECT_EQ((*old)->ExportState().levels, std::vector<double>{2});
  // The two-level default runs to its final level and converges there.
  SegmentationOptions o;
  auto run = Segmentation::FromSeeds(ph.image, cases[0].seeds, o);
  ASSERT_TRUE(run.ok());
  ASSERT_TRUE((*run)->Run().ok());
  EXPECT_EQ((*run)->stop_reason(), StopReason::kConverged);
  EXPECT_EQ((*run)->level(), 1);
  auto dice = DiceScores((*run)->Labels(), ph.truth);
  ASSERT_TRUE(dice.ok());
  EXPECT_GE((*dice)[0].dice, 0.97);
}

TEST(SegmentationTest, AMaterialThatVanishesAtACoarseLevelGoesOnAtTheNext) {
  // A 4.5 mm ball seeded whole, with a coarse level of 4 mm and strong curvature: at 4 mm the
  // seed is a few edges across and curvature shrinks it away (by iteration 2); the run goes
  // back to the level's start and finds the ball at 1.5 mm. Without that it ends empty.
  const volume::Phantom ph = volume::SpherePhantom(Grid(40), 4.5 / 39);
  SegmentationOptions o;
  o.coarse_levels = {4};
  o.edge_length = 1.5;
  o.forces.curvature_weight = 1.0;
  o.convergence.max_iterations = 300;
  const std::vector<SphereSeed> seeds = {{{19.5, 19.5, 19.5}, 4, 1}};
  auto seg = Segmentation::FromSeeds(ph.image, seeds, o);
  ASSERT_TRUE(seg.ok()) << seg.status();
  const SegmentationState start = (*seg)->ExportState();
  ASSERT_TRUE(start.level_start.has_value());
  EXPECT_EQ(start.level_start->materials, std::vector<int32_t>{1});
  int64_t last = 0, final_level_from = -1;
  auto r = (*seg)->Run([&](const Snapshot& s) {
    EXPECT_GT(s.iteration, last);  // Iterations keep counting up through the rollback.
    last = s.iteration;
    if ((*seg)->level() == 1 && final_level_from < 0) final_level_from = s.iteration;
  });
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(*r, StopReason::kConverged);
  // A level converges over a window of 8 iterations at the least: this one was given up.
  EXPECT_GE(final_level_from, 1);
  EXPECT_LT(final_level_from, 8);
  auto dice = DiceScores((*seg)->Labels(), ph.truth);
  ASSERT_TRUE(dice.ok());
  ASSERT_EQ(dice->size(), 1u);
  EXPECT_GT((*dice)[0].dice, 0.75);  // Curvature 1.0 keeps it a little small.
  EXPECT_FALSE((*seg)->ExportState().level_start.has_value());  // At the final level.
  // A checkpoint taken at the coarse level resumes to the same result.
  auto again = Segmentation::FromSeeds(ph.image, seeds, o);
  ASSERT_TRUE(again.ok());
  ASSERT_TRUE((*again)->Step().ok());
  auto resumed = Segmentation::FromState(ph.image, o, (*again)->ExportState());
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  ASSERT_TRUE((*resumed)->Run().ok());
  EXPECT_EQ((*resumed)->model().iteration(), (*seg)->model().iteration());
  EXPECT_EQ((*resumed)->Labels().voxels, (*seg)->Labels().voxels);
}

// A big ball (r = 18 mm, centre `big`) and a small one (r = 5 mm, centre `small`), noisy, 64³.
constexpr Vec3 kBig{31.5, 31.5, 31.5}, kSmall{52, 52, 52};
volume::Phantom TwoBallsPhantom() {
  const Vec3 small = kSmall;
  volume::PhantomOptions o = Grid(64);
  o.noise_sigma = 10;
  volume::Phantom ph = volume::SpherePhantom(o);
  for (int k = 0; k < 64; ++k) {
    for (int j = 0; j < 64; ++j) {
      for (int i = 0; i < 64; ++i) {
        const double d = Norm(Vec3{double(i), double(j), double(k)} - small) - 5;
        if (d < 0.5) {
          const double w = std::clamp(0.5 - d, 0.0, 1.0);
          ph.image.At(i, j, k) = static_cast<float>(ph.image.At(i, j, k) * (1 - w) + 180 * w);
        }
        if (d < 0) ph.truth.At(i, j, k) = 1;
      }
    }
  }
  return ph;
}

TEST(SegmentationTest, CurvatureAdaptiveSizing) {
  // Finer edges where the curvature is high.
  const volume::Phantom ph = TwoBallsPhantom();
  const Vec3 big = kBig, small = kSmall;
  SegmentationOptions options;
  options.edge_length = 2;
  options.adaptive.enabled = true;
  options.adaptive.min_edge = 1.0;
  options.adaptive.max_edge = 4.0;
  options.adaptive.accuracy = 0.3;
  auto seg = Segmentation::FromSeeds(ph.image, {{big, 6, 1}, {small, 2.5, 1}}, options);
  ASSERT_TRUE(seg.ok()) << seg.status();
  ASSERT_TRUE((*seg)->Run().ok());
  const InterfaceMesh& m = (*seg)->model().mesh();
  double sum[2] = {0, 0};
  int count[2] = {0, 0};
  for (const auto& t : m.triangles) {
    for (int k = 0; k < 3; ++k) {
      const Vec3& p = m.positions[t[k]];
      const int which = Norm(p - small) < Norm(p - big) ? 1 : 0;
      sum[which] += Norm(p - m.positions[t[(k + 1) % 3]]);
      ++count[which];
    }
  }
  ASSERT_GT(count[0], 0);
  ASSERT_GT(count[1], 0);
  const double on_big = sum[0] / count[0], on_small = sum[1] / count[1];
  std::printf("adaptive: mean edge %.2f mm on the big ball, %.2f mm on the small one\n", on_big,
              on_small);
  EXPECT_GT(on_big, 1.5 * on_small);
  auto dice = DiceScores((*seg)->Labels(), ph.truth);
  ASSERT_TRUE(dice.ok());
  EXPECT_GE((*dice)[0].dice, 0.95);
  EXPECT_EQ((*seg)->model().TakeSnapshot().labels[0].components, 2);
}

TEST(SegmentationTest, TheThreadCountChangesNothing) {
  // The two balls with adaptive sizing (its queries from every thread), 40 iterations on 1 and
  // on 2 threads: the same vertex ids and positions, bit for bit.
  const volume::Phantom ph = TwoBallsPhantom();
  SegmentationOptions options;
  options.edge_length = 1.5;
  options.adaptive.enabled = true;
  options.adaptive.min_edge = 0.7;
  options.adaptive.max_edge = 1.4;
  options.adaptive.accuracy = 0.3;
  options.convergence.max_iterations = 40;
  InterfaceMesh meshes[2];
  for (const int threads : {1, 2}) {
    auto seg = Segmentation::FromSeeds(ph.image, {{kBig, 6, 1}, {kSmall, 2.5, 1}}, options);
    ASSERT_TRUE(seg.ok()) << seg.status();
    (*seg)->SetThreads(threads);
    ASSERT_TRUE((*seg)->Run().ok());
    meshes[threads - 1] = (*seg)->model().mesh();
  }
  // Big enough that the steps split (1024 items a thread at least).
  ASSERT_GT(meshes[0].num_vertices(), 2 * 1024);
  ASSERT_EQ(meshes[0].ids, meshes[1].ids);
  for (size_t i = 0; i < meshes[0].num_vertices(); ++i) {
    ASSERT_TRUE(meshes[0].positions[i] == meshes[1].positions[i]) << "vertex " << i;
  }
  EXPECT_EQ(meshes[0].triangles, meshes[1].triangles);
}

TEST(SegmentationTest, GeodesicActiveContourWithBalloon) {
  // No region term: a balloon inflates the seed and the edge term stops it at the sphere.
  const volume::Phantom ph = volume::SpherePhantom(Grid(64));
  SegmentationOptions options;
  options.forces.region_weight = 0;
  options.forces.edge_weight = 1.0;
  options.forces.edge_sigma = 1.0;
  options.forces.balloon = {{1, 1.0}};
  options.convergence.max_iterations = 300;
  auto seg = Segmentation::FromSeeds(ph.image, {{{36, 29, 34}, 4, 1}}, options);
  ASSERT_TRUE(seg.ok()) << seg.status();
  ASSERT_TRUE((*seg)->Run().ok());
  auto dice = DiceScores((*seg)->Labels(), ph.truth);
  ASSERT_TRUE(dice.ok());
  std::printf("GAC: dice %.4f after %lld iterations\n", (*dice)[0].dice,
              static_cast<long long>((*seg)->model().iteration()));
  EXPECT_GE((*dice)[0].dice, 0.9);
}

TEST(SegmentationTest, LinkedToriFromOneSphereWithNonUniformResolution) {
  // Paper Fig. 5: two linked tori segmented from one sphere that overlaps both, with a coarser
  // sampling in the upper half (z above the centre).
  const int n = 80;
  const volume::Phantom ph = volume::LinkedToriPhantom(Grid(n));
  const double c = 0.5 * (n - 1), ring = 0.25 * (n - 1);
  SegmentationOptions options;
  options.edge_length = 1.5;
  SizingRegion upper;
  upper.kind = SizingRegion::Kind::kHalfSpace;
  upper.normal = {0, 0, 1};
  upper.offset = c;
  upper.edge_length = 1.5 * options.edge_length;
  options.sizing_regions = {upper};
  auto seg = Segmentation::FromSeeds(ph.image, {{{c, c, c}, 0.6 * ring, 1}}, options);
  ASSERT_TRUE(seg.ok()) << seg.status();
  absl::StatusOr<StopReason> reason = (*seg)->Run();
  ASSERT_TRUE(reason.ok()) << reason.status();
  const Snapshot s = (*seg)->model().TakeSnapshot();
  ASSERT_EQ(s.labels.size(), 1u);
  auto dice = DiceScores((*seg)->Labels(), ph.truth);
  ASSERT_TRUE(dice.ok());
  std::printf("tori: dice %.4f components %d chi %d after %lld iterations (%s)\n", (*dice)[0].dice,
              s.labels[0].components, s.labels[0].euler_characteristic,
              static_cast<long long>(s.iteration), StopReasonName(*reason));
  EXPECT_EQ(*reason, StopReason::kConverged);
  EXPECT_EQ(s.labels[0].components, 2);
  EXPECT_EQ(s.labels[0].euler_characteristic, 0);  // Two tori: 0 + 0.
  EXPECT_GE((*dice)[0].dice, 0.95);
  // Vertex density: mean edge length in each half follows the sizing field.
  double sum[2] = {0, 0};
  int count[2] = {0, 0};
  for (const auto& t : s.mesh.triangles) {
    for (int k = 0; k < 3; ++k) {
      const Vec3& p = s.mesh.positions[t[k]];
      const Vec3& q = s.mesh.positions[t[(k + 1) % 3]];
      const double zmid = 0.5 * (p.z + q.z);
      if (std::fabs(zmid - c) < 6) continue;  // Skip the graded band.
      const int half = zmid > c ? 1 : 0;
      sum[half] += Norm(p - q);
      ++count[half];
    }
  }
  ASSERT_GT(count[0], 0);
  ASSERT_GT(count[1], 0);
  const double lower = sum[0] / count[0], upper_len = sum[1] / count[1];
  std::printf("mean edge length: lower %.2f mm, upper %.2f mm\n", lower, upper_len);
  EXPECT_NEAR(upper_len / lower, 1.5, 0.25);
}

TEST(SegmentationTest, MultiMaterialSeedsGrowMergeAndMeet) {
  // Background + three materials of distinct intensities, adjacent and nested; four random seeds
  // per material (inside it, by the ground truth). Same-label seeds grow and merge; different
  // labels meet at triple junctions.
  const int n = 64;
  const volume::Phantom ph = volume::MultiMaterialPhantom(Grid(n));
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(2, n - 3);
  std::vector<SphereSeed> seeds;
  std::map<int32_t, int> per_label;
  while (seeds.size() < 12) {
    const Vec3 p{u(rng), u(rng), u(rng)};
    const int32_t l = volume::NearestLabel(ph.truth, ToPoint3(p));
    // Well inside its material: the 3×3×3 neighbourhood 3 mm apart has the same label.
    bool inside = l > 0 && per_label[l] < 4;
    for (int d = 0; d < 27 && inside; ++d) {
      const Vec3 q = p + Vec3{3.0 * (d % 3 - 1), 3.0 * (d / 3 % 3 - 1), 3.0 * (d / 9 - 1)};
      inside = volume::NearestLabel(ph.truth, ToPoint3(q)) == l;
    }
    if (!inside) continue;
    seeds.push_back({p, 2.5, l});
    ++per_label[l];
  }
  SegmentationOptions options;
  options.edge_length = 2.0;
  auto seg = Segmentation::FromSeeds(ph.image, seeds, options);
  ASSERT_TRUE(seg.ok()) << seg.status();
  absl::StatusOr<StopReason> reason = (*seg)->Run();
  ASSERT_TRUE(reason.ok()) << reason.status();
  const Snapshot s = (*seg)->model().TakeSnapshot();
  auto dice = DiceScores((*seg)->Labels(), ph.truth);
  ASSERT_TRUE(dice.ok());
  ASSERT_EQ(dice->size(), 3u);
  for (const LabelDice& d : *dice) {
    std::printf("label %d dice %.4f\n", d.label, d.dice);
    EXPECT_GE(d.dice, 0.9) << "label " << d.label;
  }
  std::printf("multi: %lld iterations (%s)\n", static_cast<long long>(s.iteration),
              StopReasonName(*reason));
  EXPECT_EQ(*reason, StopReason::kConverged);
  // Triple junctions: edges around which three labels meet, among them 0/1/2 and 0/1/3.
  std::map<std::pair<uint32_t, uint32_t>, std::set<int32_t>> around;
  for (size_t t = 0; t < s.mesh.num_triangles(); ++t) {
    for (int k = 0; k < 3; ++k) {
      uint32_t a = s.mesh.triangles[t][k], b = s.mesh.triangles[t][(k + 1) % 3];
      if (a > b) std::swap(a, b);
      around[{a, b}].insert(s.mesh.triangle_labels[t][0]);
      around[{a, b}].insert(s.mesh.triangle_labels[t][1]);
    }
  }
  int j012 = 0, j013 = 0;
  for (const auto& [e, labels] : around) {
    j012 += labels == std::set<int32_t>{0, 1, 2};
    j013 += labels == std::set<int32_t>{0, 1, 3};
  }
  std::printf("triple-junction edges: 0/1/2 %d, 0/1/3 %d\n", j012, j013);
  EXPECT_GT(j012, 5);
  EXPECT_GT(j013, 5);
  EXPECT_TRUE((*seg)->model().IsValid());
}

TEST(SegmentationTest, BadInputNamesTheField) {
  const volume::Phantom ph = volume::SpherePhantom(Grid(16));
  SegmentationOptions options;
  auto expect = [](const absl::Status& s, const std::string& field) {
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
    EXPECT_THAT(std::string(s.message()), HasSubstr(field));
  };
  expect(Segmentation::FromSeeds(ph.image, {}, options).status(), "seeds");
  expect(
      Segmentation::FromSeeds(ph.image, {{{7, 7, 7}, 2, 1}, {{40, 7, 7}, 2, 1}}, options).status(),
      "seeds[1].center");
  expect(Segmentation::FromSeeds(ph.image, {{{7, 7, 7}, -2, 1}}, options).status(),
         "seeds[0].radius");
  SegmentationOptions unknown = options;
  unknown.forces.intensity_models = {{1, 180, 15}, {4, 100, 15}};
  expect(Segmentation::FromSeeds(ph.image, {{{7, 7, 7}, 2, 1}}, unknown).status(),
         "forces.intensity_models[1].label");
  SegmentationOptions nan = options;
  nan.forces.curvature_weight = std::nan("");
  expect(Segmentation::FromSeeds(ph.image, {{{7, 7, 7}, 2, 1}}, nan).status(),
         "forces.curvature_weight");
  nan = options;
  nan.step = std::nan("");
  expect(Segmentation::FromSeeds(ph.image, {{{7, 7, 7}, 2, 1}}, nan).status(), "step");
  nan = options;
  nan.forces.intensity_models = {{1, 180, 0}};
  expect(Segmentation::FromSeeds(ph.image, {{{7, 7, 7}, 2, 1}}, nan).status(),
         "forces.intensity_models[0].sigma");
}

}  // namespace
}  // namespace ddm::engine

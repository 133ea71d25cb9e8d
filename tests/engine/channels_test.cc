// Several channels (ImageForceOptions::channels): an object that each channel alone confuses
// with half of the background is found from both together; bad channels name the field; a
// checkpoint keeps every channel's models.
#include <cmath>
#include <memory>
#include <random>
#include <string>

#include "ddm/engine/metrics.h"
#include "ddm/engine/segmentation.h"
#include "ddm/volume/phantoms.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace ddm::engine {
namespace {

using ::testing::HasSubstr;

constexpr int kN = 40;

// Each channel alone confuses the ball with half of the background (phantoms.h).
volume::TwoChannelPhantom MakePhantom() {
  volume::PhantomOptions o;
  o.frame.size = {kN, kN, kN};
  o.noise_sigma = 20;
  o.seed = 7;
  return volume::MakeTwoChannelPhantom(o);
}

SegmentationOptions Options() {
  SegmentationOptions o;
  o.convergence.max_iterations = 200;
  return o;
}

const std::vector<SphereSeed> kSeed = {{{19.5, 19.5, 19.5}, 4, 1}};

double Segment(const volume::Volume& image, const volume::LabelImage& truth,
               const SegmentationOptions& options, StopReason* reason = nullptr) {
  auto seg = Segmentation::FromSeeds(image, kSeed, options);
  EXPECT_TRUE(seg.ok()) << seg.status();
  if (!seg.ok()) return 0;
  auto r = (*seg)->Run();
  EXPECT_TRUE(r.ok()) << r.status();
  if (reason != nullptr) *reason = r.ok() ? *r : StopReason::kRunning;
  auto dice = DiceScores((*seg)->Labels(), truth);
  EXPECT_TRUE(dice.ok());
  return dice.ok() && !dice->empty() ? (*dice)[0].dice : 0.0;
}

TEST(ChannelsTest, TwoChannelsSeparateWhatNeitherDoesAlone) {
  const volume::TwoChannelPhantom p = MakePhantom();
  const double a_alone = Segment(p.a, p.truth, Options());
  const double b_alone = Segment(p.b, p.truth, Options());
  SegmentationOptions both = Options();
  both.forces.channels = {std::make_shared<volume::Volume>(p.b)};
  StopReason reason;
  const double together = Segment(p.a, p.truth, both, &reason);
  std::printf("Dice: channel 0 alone %.3f, channel 1 alone %.3f, both %.3f\n", a_alone, b_alone,
              together);
  // Alone, the ball vanishes or takes some of the half of the background that looks like it
  // (found alone, it would score about 0.97).
  EXPECT_LT(a_alone, 0.8);
  EXPECT_LT(b_alone, 0.8);
  EXPECT_GT(together, 0.95);
  EXPECT_EQ(reason, StopReason::kConverged);
}

TEST(ChannelsTest, TwoMaterialsOfOneTissueBothKeepTheirVoxels) {
  // Two balls of the same tissue, (200, 200), labels 1 and 2, in the two-channel background: a
  // joint class that two materials are made of stays in both materials' models.
  volume::ImageFrame f;
  f.size = {56, 32, 32};
  volume::Volume a, b;
  volume::LabelImage truth;
  a.frame = b.frame = truth.frame = f;
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0, 20);
  for (int k = 0; k < 32; ++k) {
    for (int j = 0; j < 32; ++j) {
      for (int i = 0; i < 56; ++i) {
        const double d1 = std::hypot(i - 13.5, j - 15.5, k - 15.5);
        const double d2 = std::hypot(i - 41.5, j - 15.5, k - 15.5);
        const int32_t label = d1 < 8 ? 1 : d2 < 8 ? 2 : 0;
        const bool left = i < 28;
        truth.voxels.push_back(label);
        a.voxels.push_back(static_cast<float>((label > 0 || left ? 200 : 0) + noise(rng)));
        b.voxels.push_back(static_cast<float>((label > 0 || !left ? 200 : 0) + noise(rng)));
      }
    }
  }
  SegmentationOptions o = Options();
  o.forces.channels = {std::make_shared<volume::Volume>(b)};
  // From initial regions (no seed voxels to fall back on): balls of radius 4 inside each.
  volume::LabelImage initial = truth;
  for (int k = 0; k < 32; ++k) {
    for (int j = 0; j < 32; ++j) {
      for (int i = 0; i < 56; ++i) {
        int32_t& l = initial.At(i, j, k);
        const double x = i < 28 ? 13.5 : 41.5;
        l = std::hypot(i - x, j - 15.5, k - 15.5) < 4 ? l : 0;
      }
    }
  }
  auto seg = Segmentation::FromLabels(a, initial, o);
  ASSERT_TRUE(seg.ok()) << seg.status();
  auto run = (*seg)->Run();
  ASSERT_TRUE(run.ok());
  auto dice = DiceScores((*seg)->Labels(), truth);
  ASSERT_TRUE(dice.ok());
  ASSERT_EQ(dice->size(), 2u);
  // Each found (alone about 0.95; independent channels' energies leave the background's
  // marginals a margin of only about 2 ln 2 against the balls' tissue, so they settle a little
  // small).
  EXPECT_GT((*dice)[0].dice, 0.85);
  EXPECT_GT((*dice)[1].dice, 0.85);
  EXPECT_EQ(*run, StopReason::kConverged);
}

TEST(ChannelsTest, EveryLabelHasAModelPerChannelAndCheckpointsKeepThem) {
  const volume::TwoChannelPhantom p = MakePhantom();
  SegmentationOptions o = Options();
  o.forces.channels = {std::make_shared<volume::Volume>(p.b)};
  o.convergence.max_iterations = 6;
  auto seg = Segmentation::FromSeeds(p.a, kSeed, o);
  ASSERT_TRUE(seg.ok()) << seg.status();
  ASSERT_TRUE((*seg)->Run().ok());
  const auto& models = (*seg)->forces().models();
  ASSERT_EQ(models.size(), 4u);  // Labels 0 and 1, channels 0 and 1.
  for (size_t m = 0; m < models.size(); ++m) {
    EXPECT_EQ(models[m].label, static_cast<int32_t>(m / 2));
    EXPECT_EQ(models[m].channel, static_cast<int32_t>(m % 2));
  }
  // The ball's models: 200 on both channels.
  EXPECT_NEAR(models[2].mean, 200, 10);
  EXPECT_NEAR(models[3].mean, 200, 10);
  const SegmentationState state = (*seg)->ExportState();
  auto copy = Segmentation::FromState(p.a, o, state);
  ASSERT_TRUE(copy.ok()) << copy.status();
  ASSERT_EQ((*copy)->forces().models().size(), models.size());
  for (size_t m = 0; m < models.size(); ++m) {
    EXPECT_EQ((*copy)->forces().models()[m].channel, models[m].channel);
    EXPECT_EQ((*copy)->forces().models()[m].mean, models[m].mean);
  }
  // The same state without the second channel does not fit.
  auto fewer = Segmentation::FromState(p.a, Options(), state);
  EXPECT_EQ(fewer.status().code(), absl::StatusCode::kDataLoss) << fewer.status();
}

TEST(ChannelsTest, AGivenModelNamesItsChannel) {
  const volume::TwoChannelPhantom p = MakePhantom();
  SegmentationOptions o = Options();
  o.forces.channels = {std::make_shared<volume::Volume>(p.b)};
  IntensityModel given{1, 200, 20};
  given.channel = 1;
  o.forces.intensity_models = {given};
  o.convergence.max_iterations = 3;
  auto seg = Segmentation::FromSeeds(p.a, kSeed, o);
  ASSERT_TRUE(seg.ok()) << seg.status();
  ASSERT_TRUE((*seg)->Run().ok());
  int given_seen = 0;
  for (const IntensityModel& m : (*seg)->forces().models()) {
    if (m.label == 1 && m.channel == 1) {
      EXPECT_EQ(m.mean, 200);
      EXPECT_EQ(m.sigma, 20);
      ++given_seen;
    }
  }
  EXPECT_EQ(given_seen, 1);
}

TEST(ChannelsTest, BadChannelsNameTheField) {
  const volume::TwoChannelPhantom p = MakePhantom();
  auto expect = [&](const SegmentationOptions& o, const std::string& field) {
    auto s = Segmentation::FromSeeds(p.a, kSeed, o).status();
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
    EXPECT_THAT(std::string(s.message()), HasSubstr(field));
  };
  const auto b = std::make_shared<volume::Volume>(p.b);
  SegmentationOptions many = Options();
  many.forces.channels = {b, b, b, b};
  expect(many, "forces.channels: at most 3");
  SegmentationOptions null = Options();
  null.forces.channels = {nullptr};
  expect(null, "forces.channels[0]");
  for (int what = 0; what < 4; ++what) {
    auto other = std::make_shared<volume::Volume>(p.b);
    if (what == 0) {
      other->frame.size[2] -= 1;
      other->voxels.resize(other->frame.num_voxels());
    }
    if (what == 1) other->frame.spacing[1] = 1.01;
    if (what == 2) other->frame.origin[0] = 0.5;
    if (what == 3) other->frame.direction = {0, 1, 0, 1, 0, 0, 0, 0, 1};
    SegmentationOptions o = Options();
    o.forces.channels = {b, other};
    const char* differs[] = {"size", "spacing", "origin", "direction"};
    expect(o, std::string("forces.channels[1]: its ") + differs[what]);
  }
  // A header rounded differently (NIfTI's float32 offsets) is the same grid.
  auto rounded = std::make_shared<volume::Volume>(p.b);
  rounded->frame.origin[0] += 2e-6;
  SegmentationOptions o = Options();
  o.forces.channels = {rounded};
  o.convergence.max_iterations = 1;
  EXPECT_TRUE(Segmentation::FromSeeds(p.a, kSeed, o).ok());
  SegmentationOptions model = Options();
  model.forces.channels = {b};
  IntensityModel on_two{1, 200, 20};
  on_two.channel = 2;
  model.forces.intensity_models = {on_two};
  expect(model, "forces.intensity_models[0].channel");
}

}  // namespace
}  // namespace ddm::engine

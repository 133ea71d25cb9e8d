// Model construction stops when asked: the image filters, the triangulation and the labelling
// poll ShouldStop, and a construction that sees it return true ends with Cancelled, at every
// point where it polls; one that is never stopped builds the same model as without a predicate.
#include <cstdint>

#include "ddm/engine/deformable_model.h"
#include "ddm/engine/interrupt.h"
#include "ddm/engine/segmentation.h"
#include "ddm/volume/filters.h"
#include "ddm/volume/phantoms.h"
#include "gtest/gtest.h"

namespace ddm::engine {
namespace {

volume::Phantom Phantom(int n) {
  volume::PhantomOptions po;
  po.frame.size = {n, n, n};
  return volume::SpherePhantom(po);
}

// A predicate that counts its calls and says "stop" from the `stop_at`-th on (0: never).
struct CountingStop {
  int64_t calls = 0;
  int64_t stop_at = 0;
  ShouldStop Get() {
    return [this] { return ++calls >= stop_at && stop_at > 0; };
  }
};

TEST(InterruptTest, FiltersStopInsideItk) {
  const volume::Phantom ph = Phantom(64);
  CountingStop never;
  ASSERT_TRUE(volume::GaussianSmooth(ph.image, 1.0, never.Get()).ok());
  EXPECT_GT(never.calls, 1);  // ITK's progress reports reach the predicate.
  CountingStop at_once{0, 1};
  const auto smooth = volume::GaussianSmooth(ph.image, 1.0, at_once.Get());
  EXPECT_EQ(smooth.status().code(), absl::StatusCode::kCancelled) << smooth.status();
  CountingStop grad{0, 2};
  EXPECT_EQ(volume::GradientMagnitude(ph.image, 1.0, grad.Get()).status().code(),
            absl::StatusCode::kCancelled);
}

TEST(InterruptTest, EveryPollOfASeedConstructionStopsIt) {
  const volume::Phantom ph = Phantom(48);
  SegmentationOptions o;
  o.edge_length = 0.22;  // About 45 000 interface points on the ball: several polls per stage.
  o.automatic_levels = false;
  const std::vector<SphereSeed> seeds = {{{24, 24, 24}, 12, 1}};
  CountingStop never;
  auto full = Segmentation::FromSeeds(ph.image, seeds, o, never.Get());
  ASSERT_TRUE(full.ok()) << full.status();
  const size_t vertices = (*full)->model().mesh().num_vertices();
  ASSERT_GT(vertices, 40000u);
  // Insertion and labelling poll every 16384 points and cells, the stages in between too.
  EXPECT_GE(never.calls, static_cast<int64_t>(vertices / 16384) + 4);
  auto plain = Segmentation::FromSeeds(ph.image, seeds, o);
  ASSERT_TRUE(plain.ok());
  EXPECT_EQ((*plain)->model().mesh().positions, (*full)->model().mesh().positions);
  for (int64_t k = 1; k <= never.calls; ++k) {
    CountingStop at{0, k};
    auto s = Segmentation::FromSeeds(ph.image, seeds, o, at.Get());
    EXPECT_EQ(s.status().code(), absl::StatusCode::kCancelled) << "poll " << k;
    // It stopped there: ours poll once; ITK's filters report progress up to four more times
    // before they throw ProcessAborted.
    EXPECT_GE(at.calls, k);
    EXPECT_LE(at.calls, k + 5) << "poll " << k;
  }
}

TEST(InterruptTest, ATwoThreadConstructionStopsAtEveryPoll) {
  // 45 000 points inserted by two threads (with TBB) poll between rounds of 32 768; every poll
  // stops the construction, and one never stopped builds the one-thread model.
  ModelOptions o;
  o.domain = {{0, 0, 0}, {48, 48, 48}};
  o.edge_length = 0.22;
  const std::vector<SphereSeed> seeds = {{{24, 24, 24}, 12, 1}};
  auto one = DeformableModel::FromSpheres(o, seeds);
  ASSERT_TRUE(one.ok()) << one.status();
  ASSERT_GT((*one)->mesh().num_vertices(), 40000u);
  o.threads = 2;
  CountingStop never;
  auto two = DeformableModel::FromSpheres(o, seeds, never.Get());
  ASSERT_TRUE(two.ok()) << two.status();
  EXPECT_EQ((*two)->mesh().ids, (*one)->mesh().ids);
  EXPECT_EQ((*two)->mesh().positions, (*one)->mesh().positions);
  EXPECT_EQ((*two)->mesh().triangles, (*one)->mesh().triangles);
  ASSERT_GE(never.calls, 2);
  for (int64_t k = 1; k <= never.calls; ++k) {
    CountingStop at{0, k};
    auto s = DeformableModel::FromSpheres(o, seeds, at.Get());
    EXPECT_EQ(s.status().code(), absl::StatusCode::kCancelled) << "poll " << k;
    EXPECT_EQ(at.calls, k) << "poll " << k;
  }
}

TEST(InterruptTest, ALabelImageConstructionStops) {
  const volume::Phantom ph = Phantom(40);
  SegmentationOptions o;
  o.edge_length = 1.0;
  CountingStop never;
  ASSERT_TRUE(Segmentation::FromLabels(ph.image, ph.truth, o, never.Get()).ok());
  ASSERT_GT(never.calls, 2);
  for (const int64_t k : {int64_t{1}, never.calls / 2, never.calls}) {
    CountingStop at{0, k};
    EXPECT_EQ(Segmentation::FromLabels(ph.image, ph.truth, o, at.Get()).status().code(),
              absl::StatusCode::kCancelled)
        << "poll " << k;
  }
}

}  // namespace
}  // namespace ddm::engine

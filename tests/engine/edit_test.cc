// Edits between iterations (DeformableModel::PaintBall, Segmentation::Paint): balls painted and
// erased in place, with analytic volumes, component counts and Euler characteristics, and the
// vertices away from the edit keeping their ids and positions.
#include <cmath>
#include <map>

#include "ddm/engine/deformable_model.h"
#include "ddm/engine/segmentation.h"
#include "ddm/engine/velocity_fields.h"
#include "gtest/gtest.h"
#include "mesh_checks.h"
#include "test_fields.h"

namespace ddm::engine {
namespace {

using testing::ExpectWatertight;
using testing::UnitCube;

double BallVolume(double r) { return 4.0 / 3.0 * M_PI * r * r * r; }

// Volume of the intersection of balls of radii R and r whose centres are d apart (|R − r| < d <
// R + r).
double LensVolume(double R, double r, double d) {
  return M_PI * std::pow(R + r - d, 2) *
         (d * d + 2 * d * r - 3 * r * r + 2 * d * R + 6 * r * R - 3 * R * R) / (12 * d);
}

// Vertex positions by id.
std::map<uint64_t, Vec3> ById(const InterfaceMesh& mesh) {
  std::map<uint64_t, Vec3> out;
  for (size_t i = 0; i < mesh.num_vertices(); ++i) out[mesh.ids[i]] = mesh.positions[i];
  return out;
}

// Relative error of a polyhedral sphere's volume at h = 0.02 and r ≈ 0.1: about 1 %.
constexpr double kVolumeTolerance = 0.03;

TEST(EditTest, APaintedBallIsANewComponentAndTheRestStaysInPlace) {
  auto model = DeformableModel::FromSpheres(UnitCube(0.02), {{{0.3, 0.5, 0.5}, 0.15, 1}});
  ASSERT_TRUE(model.ok()) << model.status();
  const Snapshot before = (*model)->TakeSnapshot();
  const std::map<uint64_t, Vec3> old = ById(before.mesh);
  ASSERT_TRUE((*model)->PaintBall({{0.72, 0.5, 0.5}, 0.1, 1}).ok());
  const Snapshot after = (*model)->TakeSnapshot();
  const LabelStats* l = after.Find(1);
  ASSERT_NE(l, nullptr);
  EXPECT_EQ(l->components, 2);
  EXPECT_EQ(l->euler_characteristic, 4);  // Two sphere-like surfaces.
  EXPECT_NEAR(l->volume - before.Find(1)->volume, BallVolume(0.1),
              kVolumeTolerance * BallVolume(0.1));
  ExpectWatertight(after);
  EXPECT_TRUE((*model)->IsValid());
  EXPECT_EQ(after.iteration, before.iteration);
  // Every vertex of the first sphere is still there, where it was.
  const std::map<uint64_t, Vec3> now = ById(after.mesh);
  for (const auto& [id, p] : old) {
    auto it = now.find(id);
    ASSERT_NE(it, now.end()) << "vertex " << id << " is gone";
    EXPECT_EQ(it->second, p);
  }
  EXPECT_GT(now.size(), old.size() + 50);  // The new ball's samples.
}

TEST(EditTest, ABallOfAnotherLabelTakesItsLensFromTheRegionItOverlaps) {
  const double R = 0.15, r = 0.08, d = 0.15;
  auto model = DeformableModel::FromSpheres(UnitCube(0.015), {{{0.4, 0.5, 0.5}, R, 1}});
  ASSERT_TRUE(model.ok()) << model.status();
  const double v1 = (*model)->TakeSnapshot().Find(1)->volume;
  ASSERT_TRUE((*model)->PaintBall({{0.4 + d, 0.5, 0.5}, r, 2}).ok());
  const Snapshot s = (*model)->TakeSnapshot();
  ASSERT_NE(s.Find(2), nullptr);
  const double lens = LensVolume(R, r, d);
  EXPECT_NEAR(s.Find(2)->volume, BallVolume(r), kVolumeTolerance * BallVolume(r));
  EXPECT_NEAR(v1 - s.Find(1)->volume, lens, kVolumeTolerance * BallVolume(r));
  EXPECT_EQ(s.Find(1)->components, 1);
  EXPECT_EQ(s.Find(2)->components, 1);
  ExpectWatertight(s);
  EXPECT_TRUE((*model)->IsValid());
  // It keeps evolving: a few steps of a converging field later the model is still valid.
  const testing::ConvergingField field(0.5, 1.0);
  for (int i = 0; i < 3; ++i) ASSERT_TRUE((*model)->Step(field, 0.005).ok());
  EXPECT_TRUE((*model)->IsValid());
}

TEST(EditTest, ErasingMakesACavityOrRemovesTheRegion) {
  auto model = DeformableModel::FromSpheres(UnitCube(0.02), {{{0.5, 0.5, 0.5}, 0.25, 1}});
  ASSERT_TRUE(model.ok()) << model.status();
  const double v = (*model)->TakeSnapshot().Find(1)->volume;
  ASSERT_TRUE((*model)->PaintBall({{0.5, 0.5, 0.5}, 0.12, 0}).ok());
  Snapshot s = (*model)->TakeSnapshot();
  ASSERT_NE(s.Find(1), nullptr);
  EXPECT_EQ(s.Find(1)->components, 1);
  EXPECT_EQ(s.Find(1)->euler_characteristic, 4);  // The outer sphere and the cavity's.
  EXPECT_NEAR(v - s.Find(1)->volume, BallVolume(0.12), kVolumeTolerance * BallVolume(0.12));
  ExpectWatertight(s);
  // A ball covering it all leaves nothing.
  ASSERT_TRUE((*model)->PaintBall({{0.5, 0.5, 0.5}, 0.4, 0}).ok());
  s = (*model)->TakeSnapshot();
  EXPECT_EQ(s.Find(1), nullptr);
  EXPECT_EQ(s.mesh.num_vertices(), 0u);
  EXPECT_TRUE((*model)->IsValid());
}

TEST(EditTest, ABallAcrossTheBoxIsCutByIt) {
  auto model = DeformableModel::FromSpheres(UnitCube(0.02), {{{0.3, 0.5, 0.5}, 0.1, 1}});
  ASSERT_TRUE(model.ok()) << model.status();
  const double v = (*model)->TakeSnapshot().Find(1)->volume;
  // Centred on the face x = 1: half of it is in the domain.
  ASSERT_TRUE((*model)->PaintBall({{1.0, 0.5, 0.5}, 0.15, 2}).ok());
  const Snapshot s = (*model)->TakeSnapshot();
  ASSERT_NE(s.Find(2), nullptr);
  EXPECT_NEAR(s.Find(2)->volume, BallVolume(0.15) / 2, kVolumeTolerance * BallVolume(0.15) / 2);
  EXPECT_NEAR(s.Find(1)->volume, v, 1e-12);
  EXPECT_TRUE((*model)->IsValid());
}

TEST(EditTest, BadBallsAreRefusedAndChangeNothing) {
  auto model = DeformableModel::FromSpheres(UnitCube(0.02), {{{0.3, 0.5, 0.5}, 0.1, 1}});
  ASSERT_TRUE(model.ok()) << model.status();
  const std::map<uint64_t, Vec3> old = ById((*model)->mesh());
  struct Case {
    SphereSeed ball;
    const char* field;
  };
  for (const Case& c : {Case{{{1.5, 0.5, 0.5}, 0.1, 1}, "ball.center"},
                        Case{{{0.5, NAN, 0.5}, 0.1, 1}, "ball.center"},
                        Case{{{0.5, 0.5, 0.5}, 0.0, 1}, "ball.radius"},
                        Case{{{0.5, 0.5, 0.5}, -1.0, 1}, "ball.radius"},
                        Case{{{0.5, 0.5, 0.5}, 0.1, -1}, "ball.label"},
                        Case{{{0.5, 0.5, 0.5}, 0.1, kMaxLabel + 1}, "ball.label"}}) {
    const absl::Status st = (*model)->PaintBall(c.ball);
    EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << st;
    EXPECT_NE(st.message().find(c.field), std::string::npos) << st;
  }
  EXPECT_EQ(ById((*model)->mesh()), old);
}

// Two bright balls of different intensities, the first seeded at creation; once it has
// converged, a seed of a new label painted in the second grows to fill it with a model of its
// own, and the segmentation converges again.
volume::Volume BrightBalls() {
  volume::Volume v;
  v.frame.size = {40, 40, 40};
  v.frame.spacing = {1, 1, 1};
  v.voxels.resize(v.frame.num_voxels());
  for (int k = 0; k < 40; ++k) {
    for (int j = 0; j < 40; ++j) {
      for (int i = 0; i < 40; ++i) {
        const double a = std::hypot(i - 12.0, j - 20.0, k - 20.0);
        const double b = std::hypot(i - 28.0, j - 20.0, k - 20.0);
        v.voxels[v.frame.Offset(i, j, k)] = (a < 7 ? 100.0f : 0.0f) + (b < 7 ? 200.0f : 0.0f);
      }
    }
  }
  return v;
}

TEST(EditTest, ASeedPaintedDuringASegmentationSegmentsItsOwnObject) {
  const volume::Volume image = BrightBalls();
  SegmentationOptions o;
  o.convergence.max_iterations = 200;
  auto seg = Segmentation::FromSeeds(image, {{{12, 20, 20}, 3, 1}}, o);
  ASSERT_TRUE(seg.ok()) << seg.status();
  auto stop = (*seg)->Run();
  ASSERT_TRUE(stop.ok()) << stop.status();
  ASSERT_EQ(*stop, StopReason::kConverged);
  const double v1 = (*seg)->model().TakeSnapshot().Find(1)->volume;
  // Smoothed (region σ 1 mm, curvature) a ball of 7 voxels comes out at a radius of about 6.6.
  EXPECT_NEAR(v1, BallVolume(7), 0.2 * BallVolume(7));
  // The second ball, as a new material from a small seed.
  ASSERT_TRUE((*seg)->Paint({{28, 20, 20}, 3, 2}).ok());
  EXPECT_EQ((*seg)->stop_reason(), StopReason::kRunning);
  EXPECT_EQ((*seg)->LabelAround({28, 20, 20}, 1.0), 2);
  stop = (*seg)->Run();
  ASSERT_TRUE(stop.ok()) << stop.status();
  EXPECT_EQ(*stop, StopReason::kConverged);
  const Snapshot s = (*seg)->model().TakeSnapshot();
  ASSERT_NE(s.Find(2), nullptr);
  // The same object, seeded once it was running: the same volume as the first.
  EXPECT_NEAR(s.Find(2)->volume, v1, 0.05 * v1);
  EXPECT_NEAR(s.Find(1)->volume, v1, 0.02 * v1);
  EXPECT_EQ(s.Find(2)->components, 1);
  // Erased to the label around it: the first ball's centre, background again after a ball
  // larger than the object is erased there.
  EXPECT_EQ((*seg)->LabelAround({12, 20, 20}, 10.0), 0);
  ASSERT_TRUE((*seg)->Paint({{12, 20, 20}, 10.0, 0}).ok());
  EXPECT_EQ((*seg)->model().TakeSnapshot().Find(1), nullptr);
  // A bad ball: refused, nothing changed.
  const int64_t vertices = static_cast<int64_t>((*seg)->model().mesh().num_vertices());
  EXPECT_EQ((*seg)->Paint({{50, 20, 20}, 3, 2}).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(static_cast<int64_t>((*seg)->model().mesh().num_vertices()), vertices);
}

}  // namespace
}  // namespace ddm::engine

// The same input gives the same output, bit for bit, and label images initialise models.
#include <algorithm>
#include <cmath>

#include "ddm/engine/deformable_model.h"
#include "ddm/engine/velocity_fields.h"
#include "gtest/gtest.h"
#include "test_fields.h"

namespace ddm::engine {
namespace {

Snapshot RunScenario(double edge_length = 0.025, int threads = 1, int steps = 10) {
  ModelOptions options;
  options.domain = {{0, 0, 0}, {1, 1, 1}};
  options.edge_length = edge_length;
  options.threads = threads;
  auto model = DeformableModel::FromSpheres(
      options, {{{0.3, 0.5, 0.5}, 0.15, 1}, {{0.7, 0.5, 0.5}, 0.15, 2}});
  EXPECT_TRUE(model.ok());
  const testing::ConvergingField field(0.5, 1.0);
  for (int i = 0; i < steps; ++i) EXPECT_TRUE((*model)->Step(field, 0.01).ok());
  return (*model)->TakeSnapshot();
}

void ExpectSameModel(const Snapshot& a, const Snapshot& b) {
  ASSERT_EQ(a.mesh.ids, b.mesh.ids);
  ASSERT_EQ(a.mesh.num_vertices(), b.mesh.num_vertices());
  for (size_t i = 0; i < a.mesh.num_vertices(); ++i) {
    ASSERT_TRUE(a.mesh.positions[i] == b.mesh.positions[i]) << "vertex " << i;
  }
  EXPECT_EQ(a.mesh.triangles, b.mesh.triangles);
  EXPECT_EQ(a.mesh.triangle_labels, b.mesh.triangle_labels);
  EXPECT_EQ(a.num_cells, b.num_cells);
}

void ExpectSameVolumes(const Snapshot& a, const Snapshot& b) {
  ASSERT_EQ(a.labels.size(), b.labels.size());
  for (size_t l = 0; l < a.labels.size(); ++l) {
    EXPECT_EQ(a.labels[l].volume, b.labels[l].volume) << "label " << a.labels[l].label;
  }
}

// The label image is rasterised by the model's threads, each over its own cells: the same
// voxels with 1 and 2 threads, and the balls' volumes.
TEST(DeterminismTest, RasterisedLabelsDoNotDependOnTheThreads) {
  ModelOptions options;
  options.domain = {{0, 0, 0}, {1, 1, 1}};
  options.edge_length = 0.02;
  auto model = DeformableModel::FromSpheres(
      options, {{{0.3, 0.5, 0.5}, 0.15, 1}, {{0.7, 0.5, 0.5}, 0.15, 2}});
  ASSERT_TRUE(model.ok());
  volume::ImageFrame frame;  // Voxel centres on a lattice through the balls' centres.
  frame.size = {100, 100, 100};
  frame.spacing = {0.01, 0.01, 0.01};
  frame.origin = {0.005, 0.005, 0.005};
  (*model)->SetThreads(1);
  const volume::LabelImage one = (*model)->Rasterize(frame);
  (*model)->SetThreads(2);
  const volume::LabelImage two = (*model)->Rasterize(frame);
  ASSERT_EQ(one.voxels, two.voxels);
  const double ball = 4.0 / 3.0 * M_PI * 0.15 * 0.15 * 0.15;
  for (const int32_t label : {1, 2}) {
    const double volume =
        std::count(one.voxels.begin(), one.voxels.end(), label) * 1e-6;  // Voxels of 0.01³.
    EXPECT_NEAR(volume, ball, 0.03 * ball) << "label " << label;
  }
}

TEST(DeterminismTest, TheThreadCountChangesNothing) {
  // Enough cells that labelling splits into chunks (1024 queries at least per chunk) and enough
  // points (over 8192) that the triangulation is built by several threads, which stores its
  // cells in an order of their race: the same vertex ids, positions, triangles and volumes (bit
  // for bit) with 1, 2 and 3 threads, and from one 2-thread run to the next (checkpoints,
  // rewinds and failover replay on whatever machine they land).
  const Snapshot one = RunScenario(0.005, 1, 6);
  ASSERT_GT(one.num_vertices, 8192);
  EXPECT_GT(one.counters.merges + one.counters.removed_vertices, 0);
  for (const int threads : {2, 3, 2}) {
    SCOPED_TRACE(threads);
    const Snapshot other = RunScenario(0.005, threads, 6);
    ExpectSameModel(one, other);
    ExpectSameVolumes(one, other);
  }
}

TEST(DeterminismTest, SameInputSameOutput) {
  const Snapshot a = RunScenario();
  const Snapshot b = RunScenario();
  EXPECT_GT(a.counters.merges + a.counters.removed_vertices + a.counters.inverted_cells, 0);
  ExpectSameModel(a, b);
  ExpectSameVolumes(a, b);
}

TEST(LabelImageTest, BallImageInitialisesABall) {
  // A 40³ image with 1 mm voxels, an oblique frame, a ball of radius 12 mm labelled 3.
  volume::LabelImage grid;
  grid.frame.size = {40, 40, 40};
  grid.frame.origin = {-10, 5, 20};
  grid.frame.spacing = {1, 1, 1};
  const double c = std::cos(0.3), s = std::sin(0.3);
  grid.frame.direction = {c, -s, 0, s, c, 0, 0, 0, 1};
  const Vec3 center = ToVec3(grid.frame.IndexToPhysical(19.5, 19.5, 19.5));
  grid.voxels.resize(40 * 40 * 40);
  for (int k = 0; k < 40; ++k) {
    for (int j = 0; j < 40; ++j) {
      for (int i = 0; i < 40; ++i) {
        const bool in = Norm(ToVec3(grid.frame.IndexToPhysical(i, j, k)) - center) < 12;
        grid.At(i, j, k) = in ? 3 : 0;
      }
    }
  }
  ModelOptions options;
  options.domain = BoundsOf(grid.frame);
  options.edge_length = 1.5;
  auto model = DeformableModel::FromLabelImage(options, grid);
  ASSERT_TRUE(model.ok()) << model.status();
  const Snapshot snap = (*model)->TakeSnapshot();
  ASSERT_EQ(snap.labels.size(), 1u);
  EXPECT_EQ(snap.labels[0].label, 3);
  EXPECT_EQ(snap.labels[0].components, 1);
  EXPECT_EQ(snap.labels[0].euler_characteristic, 2);
  EXPECT_NEAR(snap.labels[0].volume / (4.0 / 3.0 * M_PI * 12 * 12 * 12), 1.0, 0.05);
  EXPECT_EQ((*model)->LabelAt(center), 3);
  EXPECT_TRUE((*model)->IsValid());
}

}  // namespace
}  // namespace ddm::engine

// Checkpoints: a model or segmentation rebuilt from ExportState() continues bit for bit like the
// original, and a state that does not fit is refused with DataLoss.
#include <algorithm>
#include <array>
#include <cmath>
#include <map>

#include "ddm/engine/deformable_model.h"
#include "ddm/engine/geometry.h"
#include "ddm/engine/segmentation.h"
#include "ddm/volume/phantoms.h"
#include "gtest/gtest.h"
#include "test_fields.h"

namespace ddm::engine {
namespace {

// The interface as a sorted list of (vertex ids rotated to the smallest first, labels): the
// same surface whatever the order the triangulation lists its cells in.
std::vector<std::array<uint64_t, 5>> CanonicalTriangles(const InterfaceMesh& m) {
  std::vector<std::array<uint64_t, 5>> out;
  for (size_t t = 0; t < m.num_triangles(); ++t) {
    std::array<uint64_t, 3> v;
    for (int k = 0; k < 3; ++k) v[k] = m.ids[m.triangles[t][k]];
    std::rotate(v.begin(), std::min_element(v.begin(), v.end()), v.end());
    out.push_back({v[0], v[1], v[2], static_cast<uint64_t>(m.triangle_labels[t][0]),
                   static_cast<uint64_t>(m.triangle_labels[t][1])});
  }
  std::sort(out.begin(), out.end());
  return out;
}

// The same vertices (ids, bit-identical positions) and the same oriented, labelled triangles;
// volumes agree to rounding (they are summed in cell order).
void ExpectSameSnapshot(const Snapshot& a, const Snapshot& b) {
  EXPECT_EQ(a.iteration, b.iteration);
  EXPECT_EQ(a.time, b.time);
  ASSERT_EQ(a.mesh.ids, b.mesh.ids);
  for (size_t i = 0; i < a.mesh.num_vertices(); ++i) {
    ASSERT_TRUE(a.mesh.positions[i] == b.mesh.positions[i]) << "vertex " << i;
  }
  EXPECT_TRUE(CanonicalTriangles(a.mesh) == CanonicalTriangles(b.mesh));
  EXPECT_EQ(a.num_cells, b.num_cells);
  ASSERT_EQ(a.labels.size(), b.labels.size());
  for (size_t l = 0; l < a.labels.size(); ++l) {
    EXPECT_NEAR(a.labels[l].volume, b.labels[l].volume, 1e-12 * a.labels[l].volume);
    EXPECT_EQ(a.labels[l].components, b.labels[l].components);
    EXPECT_EQ(a.labels[l].euler_characteristic, b.labels[l].euler_characteristic);
  }
}

ModelOptions TwoBallOptions() {
  ModelOptions options;
  options.domain = {{0, 0, 0}, {1, 1, 1}};
  options.edge_length = 0.025;
  options.attribute_dim = 1;
  return options;
}

TEST(CheckpointTest, RestoredModelContinuesIdentically) {
  auto model = DeformableModel::FromSpheres(
      TwoBallOptions(), {{{0.3, 0.5, 0.5}, 0.15, 1}, {{0.7, 0.5, 0.5}, 0.15, 2}});
  ASSERT_TRUE(model.ok()) << model.status();
  (*model)->SetAttributes([](const Vec3& p, float* a) { a[0] = static_cast<float>(p.x); });
  const testing::ConvergingField field(0.5, 1.0);
  for (int i = 0; i < 6; ++i) ASSERT_TRUE((*model)->Step(field, 0.01).ok());
  const ModelState state = (*model)->ExportState();
  EXPECT_EQ(state.iteration, 6);
  EXPECT_GT(state.cells.size(), 0u);
  auto copy = DeformableModel::FromState(TwoBallOptions(), state);
  ASSERT_TRUE(copy.ok()) << copy.status();
  EXPECT_TRUE((*copy)->IsValid());
  ExpectSameSnapshot((*model)->TakeSnapshot(), (*copy)->TakeSnapshot());
  // The balls meet during the next iterations: merges, inverted cells, removals.
  for (int i = 0; i < 8; ++i) {
    ASSERT_TRUE((*model)->Step(field, 0.01).ok());
    ASSERT_TRUE((*copy)->Step(field, 0.01).ok());
  }
  const Snapshot a = (*model)->TakeSnapshot(), b = (*copy)->TakeSnapshot();
  EXPECT_GT(a.counters.merges + a.counters.removed_vertices, 0);
  ExpectSameSnapshot(a, b);
  EXPECT_EQ((*model)->attributes(), (*copy)->attributes());
}

// A model built from a label image removes the samples off the interface from its
// triangulation, which leaves the cells in another order than a copy rebuilt from its state;
// the interface's triangles are listed in slot order all the same, so that sums over them (the
// velocities) agree to the bit and the copy replays the original exactly.
TEST(CheckpointTest, ALabelImageModelContinuesIdentically) {
  volume::LabelImage image;
  image.frame.size = {24, 24, 24};
  image.frame.spacing = {0.04, 0.04, 0.04};
  for (int k = 0; k < 24; ++k) {
    for (int j = 0; j < 24; ++j) {
      for (int i = 0; i < 24; ++i) {
        const double x = i - 11.5, y = j - 11.5, z = k - 11.5;
        int32_t l = x * x + y * y + z * z < 49 ? 1 : 0;
        if (l == 0 && std::abs(x - 6) < 3 && std::abs(y) < 3 && std::abs(z) < 3) l = 2;
        // Specks of one voxel, thinner than an edge: their samples end up off the interface.
        if (l == 0 && (i * 7 + j * 13 + k * 29) % 37 == 0) l = 1;
        image.voxels.push_back(l);
      }
    }
  }
  ModelOptions options;
  options.domain = BoundsOf(image.frame);
  options.edge_length = 0.06;
  auto model = DeformableModel::FromLabelImage(options, image);
  ASSERT_TRUE(model.ok()) << model.status();
  const ModelState state = (*model)->ExportState();
  auto copy = DeformableModel::FromState(options, state);
  ASSERT_TRUE(copy.ok()) << copy.status();
  EXPECT_EQ((*model)->mesh().triangles, (*copy)->mesh().triangles);
  EXPECT_EQ((*model)->mesh().triangle_labels, (*copy)->mesh().triangle_labels);
  const testing::ConvergingField field(0.5, 1.0);
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE((*model)->Step(field, 0.01).ok());
    ASSERT_TRUE((*copy)->Step(field, 0.01).ok());
  }
  ExpectSameSnapshot((*model)->TakeSnapshot(), (*copy)->TakeSnapshot());
}

TEST(CheckpointTest, CorruptStateIsDataLoss) {
  auto model = DeformableModel::FromSpheres(TwoBallOptions(), {{{0.5, 0.5, 0.5}, 0.2, 1}});
  ASSERT_TRUE(model.ok());
  ModelState state = (*model)->ExportState();
  ModelState bad_index = state;
  bad_index.cells[0][2] = static_cast<uint32_t>(state.positions.size());
  EXPECT_EQ(DeformableModel::FromState(TwoBallOptions(), bad_index).status().code(),
            absl::StatusCode::kDataLoss);
  // A moved point changes the triangulation: some labelled cells no longer exist.
  ModelState moved = state;
  moved.positions[0] = moved.positions[0] * 0.9 + Vec3{0.05, 0.05, 0.05};
  EXPECT_EQ(DeformableModel::FromState(TwoBallOptions(), moved).status().code(),
            absl::StatusCode::kDataLoss);
  ModelState short_ids = state;
  short_ids.ids.pop_back();
  EXPECT_EQ(DeformableModel::FromState(TwoBallOptions(), short_ids).status().code(),
            absl::StatusCode::kDataLoss);
}

TEST(CheckpointTest, RestoredSegmentationFinishesIdentically) {
  volume::PhantomOptions o;
  o.frame.size = {48, 48, 48};
  o.frame.spacing = {1, 1, 1};
  const volume::Phantom ph = volume::SpherePhantom(o);
  SegmentationOptions options;
  options.coarse_levels = {5.0};
  options.convergence.max_iterations = 200;
  auto seg = Segmentation::FromSeeds(ph.image, {{{26, 22, 25}, 4, 1}}, options);
  ASSERT_TRUE(seg.ok()) << seg.status();
  // Stop with a full window behind, after a re-estimation of the models.
  for (int i = 0; i < 13; ++i) ASSERT_TRUE((*seg)->Step().ok());
  const SegmentationState state = (*seg)->ExportState();
  int covered = 0;
  for (const WindowSegment& w : state.window) {
    covered += w.iterations;
    EXPECT_EQ(w.moved.empty(), w.iterations == 0);  // The last one fills from the next step.
    EXPECT_TRUE(std::is_sorted(w.moved.begin(), w.moved.end(),
                               [](const auto& a, const auto& b) { return a.first < b.first; }));
  }
  // Still at the coarse level (the window did not converge yet), it holds the last 11
  // iterations: the next check, after one more, looks at the coarse window's 12.
  ASSERT_EQ((*seg)->level(), 0);
  EXPECT_EQ(covered, options.convergence.coarse_window - 1);
  auto copy = Segmentation::FromState(ph.image, options, state);
  ASSERT_TRUE(copy.ok()) << copy.status();
  auto a = (*seg)->Run();
  auto b = (*copy)->Run();
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(*a, StopReason::kConverged);
  EXPECT_EQ(*a, *b);
  EXPECT_EQ((*seg)->level(), (*copy)->level());
  ExpectSameSnapshot((*seg)->model().TakeSnapshot(), (*copy)->model().TakeSnapshot());
  ASSERT_EQ((*seg)->forces().models().size(), (*copy)->forces().models().size());
  for (size_t m = 0; m < (*seg)->forces().models().size(); ++m) {
    EXPECT_EQ((*seg)->forces().models()[m].mean, (*copy)->forces().models()[m].mean);
  }
  // A state from other options is refused, and so is a window longer than the options'.
  SegmentationState bad = state;
  bad.level = 5;
  EXPECT_EQ(Segmentation::FromState(ph.image, options, bad).status().code(),
            absl::StatusCode::kDataLoss);
  SegmentationState long_window = state;
  long_window.window.push_back(state.window.front());
  long_window.window.push_back(state.window.front());
  EXPECT_EQ(Segmentation::FromState(ph.image, options, long_window).status().code(),
            absl::StatusCode::kDataLoss);
}

// `state` as a checkpoint from before the window had segments writes it: one window laid end to
// end (in_window: the iterations covered, moved: their sums, window_start: the first volumes).
// Returns the iterations covered.
int ToOlderWindow(SegmentationState* state) {
  int covered = 0;
  std::map<uint64_t, Vec3> sums;
  for (const WindowSegment& w : state->window) {
    covered += w.iterations;
    for (const auto& [id, d] : w.moved) sums[id] += d;
  }
  state->in_window = covered;
  state->moved.assign(sums.begin(), sums.end());
  state->window_start = state->window.front().start;
  state->window.clear();
  return covered;
}

// A checkpoint written before the window had segments still resumes, and converges as the
// live run does.
TEST(CheckpointTest, AStateWithTheOlderWindowResumes) {
  volume::PhantomOptions o;
  o.frame.size = {40, 40, 40};
  o.frame.spacing = {1, 1, 1};
  const volume::Phantom ph = volume::SpherePhantom(o);
  SegmentationOptions options;
  options.coarse_levels = {5.0};
  options.convergence.max_iterations = 200;
  auto seg = Segmentation::FromSeeds(ph.image, {{{21, 18, 20}, 4, 1}}, options);
  ASSERT_TRUE(seg.ok()) << seg.status();
  for (int i = 0; i < 5; ++i) ASSERT_TRUE((*seg)->Step().ok());
  SegmentationState state = (*seg)->ExportState();
  ASSERT_EQ(ToOlderWindow(&state), 5);
  auto copy = Segmentation::FromState(ph.image, options, state);
  ASSERT_TRUE(copy.ok()) << copy.status();
  auto a = (*seg)->Run();
  auto b = (*copy)->Run();
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(*a, StopReason::kConverged);
  EXPECT_EQ(*b, StopReason::kConverged);
  EXPECT_EQ((*copy)->level(), static_cast<int>((*copy)->levels().size()) - 1);
  // Not bit for bit (the older window is checked less often), the same sphere.
  const Snapshot sa = (*seg)->model().TakeSnapshot(), sb = (*copy)->model().TakeSnapshot();
  ASSERT_EQ(sa.labels.size(), 1u);
  ASSERT_EQ(sb.labels.size(), 1u);
  EXPECT_NEAR(sb.labels[0].volume, sa.labels[0].volume, 0.02 * sa.labels[0].volume);
  // An older window longer than the options' is refused.
  state.in_window = options.convergence.window;
  EXPECT_EQ(Segmentation::FromState(ph.image, options, state).status().code(),
            absl::StatusCode::kDataLoss);
  // At the final level, an older window of 7 iterations resumed, then a few steps: the state it
  // exports (its old segment still the oldest, past the window) resumes too.
  SegmentationOptions one_level = options;
  one_level.coarse_levels.clear();
  one_level.automatic_levels = false;
  one_level.grow_seeds = false;
  auto single = Segmentation::FromSeeds(ph.image, {{{21, 18, 20}, 4, 1}}, one_level);
  ASSERT_TRUE(single.ok()) << single.status();
  for (int i = 0; i < 7; ++i) ASSERT_TRUE((*single)->Step().ok());
  SegmentationState older = (*single)->ExportState();
  ASSERT_EQ(ToOlderWindow(&older), 7);
  auto resumed = Segmentation::FromState(ph.image, one_level, older);
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  for (int i = 0; i < 3; ++i) ASSERT_TRUE((*resumed)->Step().ok());
  const SegmentationState again = (*resumed)->ExportState();
  ASSERT_GE(again.window.size(), 2u);
  EXPECT_GT(again.window.front().iterations, 1);  // The older segment, still there.
  EXPECT_TRUE(Segmentation::FromState(ph.image, one_level, again).ok());
  // Non-finite sums are refused.
  SegmentationState nan_sum = again;
  nan_sum.window.back().moved.push_back({1u << 30, {std::nan(""), 0, 0}});
  EXPECT_EQ(Segmentation::FromState(ph.image, one_level, nan_sum).status().code(),
            absl::StatusCode::kDataLoss);
}

}  // namespace
}  // namespace ddm::engine

// Step() has the strong guarantee: a step that fails at any stage (a fault injected after each
// of its steps, also after the new triangulation replaced the old one) leaves the model exactly
// as it was — same vertices, ids, cells and labels, valid — and the next step gives what an
// undisturbed model gives.
#include <algorithm>
#include <array>
#include <utility>
#include <vector>

#include "ddm/engine/deformable_model.h"
#include "ddm/engine/internal/fault_injection.h"
#include "gtest/gtest.h"
#include "test_fields.h"

namespace ddm::engine {
namespace {

using internal::StepStage;

std::unique_ptr<DeformableModel> TwoBalls() {
  ModelOptions options;
  options.domain = {{0, 0, 0}, {1, 1, 1}};
  options.edge_length = 0.04;
  auto m = DeformableModel::FromSpheres(options,
                                        {{{0.35, 0.5, 0.5}, 0.15, 1}, {{0.65, 0.5, 0.5}, 0.12, 2}});
  EXPECT_TRUE(m.ok()) << m.status();
  return std::move(m).value();
}

void ExpectSameState(const ModelState& a, const ModelState& b) {
  EXPECT_EQ(a.ids, b.ids);
  ASSERT_EQ(a.positions.size(), b.positions.size());
  for (size_t i = 0; i < a.positions.size(); ++i) {
    EXPECT_EQ(a.positions[i].x, b.positions[i].x);
    EXPECT_EQ(a.positions[i].y, b.positions[i].y);
    EXPECT_EQ(a.positions[i].z, b.positions[i].z);
  }
  EXPECT_EQ(a.cells, b.cells);
  EXPECT_EQ(a.cell_labels, b.cell_labels);
  EXPECT_EQ(a.next_id, b.next_id);
  EXPECT_EQ(a.iteration, b.iteration);
  EXPECT_EQ(a.time, b.time);
}

TEST(StepGuaranteeTest, AFailedStepLeavesTheModelAsItWas) {
  // Growing balls: every step moves, splits (new ids) and relabels.
  const testing::ExpansionField grow({0.5, 0.5, 0.5}, 2.0);
  for (const StepStage stage :
       {StepStage::kAfterOmega, StepStage::kAfterDelaunay, StepStage::kAfterLabelling,
        StepStage::kAfterSwap, StepStage::kAfterCleanup, StepStage::kInReindex}) {
    SCOPED_TRACE(static_cast<int>(stage));
    auto faulty = TwoBalls();
    auto reference = TwoBalls();
    for (int i = 0; i < 2; ++i) {
      ASSERT_TRUE(faulty->Step(grow, 0.1).ok());
      ASSERT_TRUE(reference->Step(grow, 0.1).ok());
    }
    const ModelState before = faulty->ExportState();
    internal::FailStepAtForTesting(stage);
    const absl::Status failed = faulty->Step(grow, 0.1);
    internal::FailStepAtForTesting(StepStage::kNone);
    EXPECT_EQ(failed.code(), absl::StatusCode::kInternal);
    EXPECT_NE(failed.message().find("injected fault"), absl::string_view::npos) << failed;
    EXPECT_TRUE(faulty->IsValid());
    ExpectSameState(faulty->ExportState(), before);
    // And it goes on as if nothing had happened.
    ASSERT_TRUE(faulty->Step(grow, 0.1).ok());
    ASSERT_TRUE(reference->Step(grow, 0.1).ok());
    EXPECT_TRUE(faulty->IsValid());
    ExpectSameState(faulty->ExportState(), reference->ExportState());
    EXPECT_GT(reference->ExportState().next_id, before.next_id);  // The step did split edges.
  }
}

// The cells as sets of vertex slots with their labels, sorted: a triangulation built by two
// threads stores its cells (and each cell its vertices) in the order of their race.
std::vector<std::pair<std::array<uint32_t, 4>, int32_t>> SortedCells(const ModelState& s) {
  std::vector<std::pair<std::array<uint32_t, 4>, int32_t>> out;
  for (size_t c = 0; c < s.cells.size(); ++c) {
    std::array<uint32_t, 4> k = s.cells[c];
    std::sort(k.begin(), k.end());
    out.push_back({k, s.cell_labels[c]});
  }
  std::sort(out.begin(), out.end());
  return out;
}

TEST(StepGuaranteeTest, AThreadThatThrowsWhileInsertingInParallelLeavesNoLockBehind) {
  // Over 8192 points on two threads (with TBB): the inserting threads throw while they hold
  // their zones' locks. The step fails, the model is as it was, and the next steps (which
  // insert in parallel again) neither hang nor differ from an undisturbed model's.
  ModelOptions options;
  options.domain = {{0, 0, 0}, {1, 1, 1}};
  options.edge_length = 0.007;
  options.threads = 2;
  const std::vector<SphereSeed> balls = {{{0.35, 0.5, 0.5}, 0.15, 1}, {{0.65, 0.5, 0.5}, 0.12, 2}};
  auto faulty = DeformableModel::FromSpheres(options, balls);
  auto reference = DeformableModel::FromSpheres(options, balls);
  ASSERT_TRUE(faulty.ok() && reference.ok());
  ASSERT_GT((*faulty)->mesh().num_vertices(), 8192u);
  const testing::ExpansionField grow({0.5, 0.5, 0.5}, 2.0);
  const ModelState before = (*faulty)->ExportState();
  internal::FailStepAtForTesting(StepStage::kInParallelInsert);
  const absl::Status failed = (*faulty)->Step(grow, 0.02);
  internal::FailStepAtForTesting(StepStage::kNone);
  const ModelState after = (*faulty)->ExportState();
  EXPECT_EQ(after.ids, before.ids);
  EXPECT_EQ(after.next_id, before.next_id);
  EXPECT_EQ(SortedCells(after), SortedCells(before));
  if (failed.ok()) GTEST_SKIP() << "built without TBB: no parallel insertion to fail";
  EXPECT_NE(failed.message().find("injected fault"), absl::string_view::npos) << failed;
  EXPECT_TRUE((*faulty)->IsValid());
  for (int i = 0; i < 2; ++i) {
    ASSERT_TRUE((*faulty)->Step(grow, 0.02).ok());
    ASSERT_TRUE((*reference)->Step(grow, 0.02).ok());
  }
  EXPECT_TRUE((*faulty)->IsValid());
  const ModelState a = (*faulty)->ExportState(), b = (*reference)->ExportState();
  EXPECT_EQ(a.ids, b.ids);
  EXPECT_EQ(a.positions.size(), b.positions.size());
  EXPECT_EQ(SortedCells(a), SortedCells(b));
}

}  // namespace
}  // namespace ddm::engine

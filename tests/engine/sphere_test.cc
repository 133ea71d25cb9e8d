// A sphere seed: topology, volume, orientation and edge lengths of the initial interface and
// after resampling.
#include <cmath>

#include "ddm/engine/deformable_model.h"
#include "ddm/engine/velocity_fields.h"
#include "gtest/gtest.h"
#include "mesh_checks.h"
#include "test_fields.h"

namespace ddm::engine {
namespace {

using testing::BoundaryOf;
using testing::EdgeLengths;
using testing::EnclosedVolume;
using testing::NonManifoldEdges;
using testing::UnmatchedEdges;

// h = r/10; l_min = 0.5 h, l_max = 1.6 h (ModelOptions defaults; l_max > 2 l_min).
constexpr double kRadius = 0.3;
constexpr double kH = kRadius / 10;

std::unique_ptr<DeformableModel> MakeSphere() {
  ModelOptions options;
  options.domain = {{0, 0, 0}, {1, 1, 1}};
  options.edge_length = kH;
  auto model = DeformableModel::FromSpheres(options, {{{0.5, 0.5, 0.5}, kRadius, 1}});
  EXPECT_TRUE(model.ok()) << model.status();
  return std::move(model).value();
}

void ExpectClosedSphere(const DeformableModel& model) {
  const Snapshot s = model.TakeSnapshot();
  ASSERT_EQ(s.labels.size(), 1u);
  const LabelStats& l = s.labels[0];
  EXPECT_EQ(l.label, 1);
  EXPECT_EQ(l.components, 1);
  EXPECT_EQ(l.euler_characteristic, 2);
  const double exact = 4.0 / 3.0 * M_PI * std::pow(kRadius, 3);
  EXPECT_NEAR(l.volume / exact, 1.0, 0.01);
  // A closed, oriented 2-manifold whose enclosed volume is the region's volume.
  const auto tris = BoundaryOf(s.mesh, 1);
  EXPECT_EQ(UnmatchedEdges(tris), 0);
  EXPECT_EQ(NonManifoldEdges(tris), 0);
  EXPECT_NEAR(EnclosedVolume(s.mesh, tris), l.volume, 1e-9);
  EXPECT_TRUE(model.IsValid());
}

TEST(SphereTest, InitialInterfaceIsAClosedSphere) {
  auto model = MakeSphere();
  ExpectClosedSphere(*model);
  // Every vertex lies on the sphere (up to the seed jitter of 5% of h).
  for (const Vec3& p : model->mesh().positions) {
    EXPECT_NEAR(Norm(p - Vec3{0.5, 0.5, 0.5}), kRadius, 0.05 * kH + 1e-12);
  }
}

TEST(SphereTest, ResampledEdgesStayWithinBounds) {
  auto model = MakeSphere();
  const TranslationField still({0, 0, 0});
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(model->Step(still, 0.0).ok());
    ExpectClosedSphere(*model);
    const std::vector<double> lengths = EdgeLengths(model->mesh());
    ASSERT_FALSE(lengths.empty());
    const double l_min = model->options().min_edge_ratio * kH;
    const double l_max = model->options().max_edge_ratio * kH;
    int inside = 0;
    double longest = 0;
    for (const double l : lengths) {
      inside += l >= l_min && l <= l_max;
      longest = std::max(longest, l);
    }
    EXPECT_GE(static_cast<double>(inside) / lengths.size(), 0.99) << "iteration " << i + 1;
    EXPECT_LE(longest, 2 * l_max);
  }
}

TEST(SphereTest, GrowingSphereSplitsAndInterpolatesAttributes) {
  // A ball of radius 0.1 doubling in radius: splits keep the edges bounded, and new vertices
  // interpolate the tracked attribute (here the direction from the centre, which radial growth
  // leaves unchanged at every particle).
  const Vec3 c{0.5, 0.5, 0.5};
  ModelOptions options;
  options.domain = {{0, 0, 0}, {1, 1, 1}};
  options.edge_length = 0.02;
  options.attribute_dim = 3;
  auto model = DeformableModel::FromSpheres(options, {{c, 0.1, 1}});
  ASSERT_TRUE(model.ok());
  const size_t n0 = (*model)->mesh().num_vertices();
  (*model)->SetAttributes([&c](const Vec3& p, float* a) {
    const Vec3 d = (p - c) * (1.0 / Norm(p - c));
    a[0] = static_cast<float>(d.x);
    a[1] = static_cast<float>(d.y);
    a[2] = static_cast<float>(d.z);
  });
  const testing::ExpansionField field(c, std::log(2.0));
  int64_t splits = 0;
  for (int i = 0; i < 20; ++i) {
    ASSERT_TRUE((*model)->Step(field, 0.05).ok());
    splits += (*model)->TakeSnapshot().counters.splits;
  }
  const Snapshot s = (*model)->TakeSnapshot();
  EXPECT_GT(splits, 0);
  EXPECT_GT(s.mesh.num_vertices(), 3 * n0);  // Area × 4, vertex count × ~4.
  EXPECT_EQ(s.labels[0].euler_characteristic, 2);
  EXPECT_NEAR(s.labels[0].volume / (4.0 / 3.0 * M_PI * 0.008), 1.0, 0.01);
  const std::vector<float>& a = (*model)->attributes();
  for (size_t i = 0; i < s.mesh.num_vertices(); ++i) {
    const Vec3 d = (s.mesh.positions[i] - c) * (1.0 / Norm(s.mesh.positions[i] - c));
    EXPECT_LT(Norm(Vec3{a[3 * i], a[3 * i + 1], a[3 * i + 2]} - d), 0.05) << "vertex " << i;
  }
}

}  // namespace
}  // namespace ddm::engine

namespace ddm::engine {
namespace {

// Label values are names, not sizes: two balls labelled 7 and kMaxLabel have the statistics of
// two balls labelled 1 and 2, and labels outside 1..kMaxLabel are refused.
TEST(SphereTest, LabelValuesUpToTheMaximumCostNothing) {
  ModelOptions options;
  options.domain = {{0, 0, 0}, {1, 1, 1}};
  options.edge_length = 0.03;
  auto model = DeformableModel::FromSpheres(
      options, {{{0.3, 0.5, 0.5}, 0.2, 7}, {{0.75, 0.5, 0.5}, 0.2, kMaxLabel}});
  ASSERT_TRUE(model.ok()) << model.status();
  const Snapshot s = (*model)->TakeSnapshot();
  ASSERT_EQ(s.labels.size(), 2u);
  const double exact = 4.0 / 3.0 * M_PI * std::pow(0.2, 3);
  EXPECT_EQ(s.labels[0].label, 7);
  EXPECT_EQ(s.labels[1].label, kMaxLabel);
  for (const LabelStats& l : s.labels) {
    EXPECT_NEAR(l.volume, exact, 0.05 * exact) << l.label;
    EXPECT_EQ(l.components, 1) << l.label;
    EXPECT_EQ(l.euler_characteristic, 2) << l.label;
  }
  for (const int32_t bad : {0, -1, kMaxLabel + 1, 2147483647}) {
    auto m = DeformableModel::FromSpheres(options, {{{0.5, 0.5, 0.5}, 0.2, bad}});
    EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_NE(m.status().message().find("seeds[0].label"), absl::string_view::npos) << bad;
  }
  volume::LabelImage image;
  image.frame.size = {8, 8, 8};
  image.voxels.assign(512, 0);
  image.voxels[100] = 1'000'000'000;
  auto from_image = DeformableModel::FromLabelImage(options, image);
  EXPECT_EQ(from_image.status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace ddm::engine

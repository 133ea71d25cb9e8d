// Mean-curvature flow of a sphere: r(t) = sqrt(r0² − 4t) until r ≈ 3h, then a clean vanishing.
#include <cmath>

#include "ddm/engine/deformable_model.h"
#include "ddm/engine/velocity_fields.h"
#include "gtest/gtest.h"

namespace ddm::engine {
namespace {

TEST(MeanCurvatureTest, LaplacianOfASphereIsItsMeanCurvatureNormal) {
  ModelOptions options;
  options.domain = {{0, 0, 0}, {1, 1, 1}};
  options.edge_length = 0.02;
  options.seed_jitter = 0.0;  // Exactly on the sphere (the jitter's own curvature is ~δ/h²).
  const Vec3 c{0.5, 0.5, 0.5};
  auto model = DeformableModel::FromSpheres(options, {{c, 0.3, 1}});
  ASSERT_TRUE(model.ok());
  std::vector<Vec3> lap;
  MeanCurvatureFlow::Laplacian((*model)->mesh(), &lap);
  // Δx = −(2/r) n: averaged over the vertices, within 2%; pointing inwards everywhere.
  double mean = 0;
  const auto& pos = (*model)->mesh().positions;
  for (size_t i = 0; i < pos.size(); ++i) {
    const Vec3 n = (pos[i] - c) * (1.0 / Norm(pos[i] - c));
    EXPECT_LT(Dot(lap[i], n), 0);
    mean += -Dot(lap[i], n);
  }
  mean /= pos.size();
  EXPECT_NEAR(mean, 2 / 0.3, 0.02 * 2 / 0.3);
}

TEST(MeanCurvatureTest, SphereShrinksAsSqrtOfR0SquaredMinus4t) {
  const double r0 = 0.3, h = r0 / 10;
  ModelOptions options;
  options.domain = {{0, 0, 0}, {1, 1, 1}};
  options.edge_length = h;
  auto model = DeformableModel::FromSpheres(options, {{{0.5, 0.5, 0.5}, r0, 1}});
  ASSERT_TRUE(model.ok());
  const MeanCurvatureFlow flow;
  const double dt = 0.05 * h * h;  // Explicit Euler: stable for dt of order l_min² / 5.
  // r measured from the enclosed volume; its discretisation at t = 0 is the reference.
  auto radius = [](const Snapshot& s) {
    const LabelStats* l = s.Find(1);
    return l == nullptr ? 0.0 : std::cbrt(3 * l->volume / (4 * M_PI));
  };
  const double r_start = radius((*model)->TakeSnapshot());
  int checked = 0;
  bool vanished = false;
  for (int i = 0; i < 2000 && !vanished; ++i) {
    ASSERT_TRUE((*model)->Step(flow, dt).ok()) << "iteration " << i + 1;
    const Snapshot s = (*model)->TakeSnapshot();
    const double expected_sq = r_start * r_start - 4 * s.time;
    if (expected_sq > (3 * h) * (3 * h)) {
      EXPECT_NEAR(radius(s) / std::sqrt(expected_sq), 1.0, 0.02) << "t = " << s.time;
      ASSERT_NE(s.Find(1), nullptr);
      EXPECT_EQ(s.Find(1)->components, 1) << "t = " << s.time;
      ++checked;
    }
    vanished = s.mesh.num_vertices() == 0;
    if (vanished) {
      EXPECT_TRUE(s.labels.empty());
      EXPECT_EQ(s.mesh.num_triangles(), 0u);
      // It vanished near the predicted extinction time r0²/4 (within the last 3h of radius).
      EXPECT_GT(s.time, (r_start * r_start - 9 * h * h) / 4);
    }
  }
  EXPECT_GT(checked, 100);
  EXPECT_TRUE(vanished);
  EXPECT_TRUE((*model)->IsValid());
  // Stepping an empty model is fine.
  EXPECT_TRUE((*model)->Step(flow, dt).ok());
  EXPECT_EQ((*model)->mesh().num_vertices(), 0u);
}

}  // namespace
}  // namespace ddm::engine

// Enright's deformation field with period T = 1 at h = 1/100: after the flow reverses, the
// model returns to the initial sphere with its volume kept within 0.5%.
#include <cmath>

#include "ddm/engine/deformable_model.h"
#include "ddm/engine/velocity_fields.h"
#include "gtest/gtest.h"

namespace ddm::engine {
namespace {

TEST(EnrightTest, MildPeriodReturnsToTheSphere) {
  const double h = 0.01, period = 1.0;
  const Vec3 c{0.35, 0.35, 0.35};
  ModelOptions options;
  options.domain = {{0, 0, 0}, {1, 1, 1}};
  options.edge_length = h;
  auto model = DeformableModel::FromSpheres(options, {{c, 0.15, 1}});
  ASSERT_TRUE(model.ok());
  const double v0 = (*model)->TakeSnapshot().labels[0].volume;
  const EnrightField field(period);
  // |v| <= √6 ≈ 2.45: at most h/2 per step.
  const int steps = 490;
  for (int i = 0; i < steps; ++i) {
    ASSERT_TRUE((*model)->Step(field, period / steps).ok()) << "iteration " << i + 1;
  }
  const Snapshot s = (*model)->TakeSnapshot();
  ASSERT_EQ(s.labels.size(), 1u);
  EXPECT_NEAR(s.labels[0].volume / v0, 1.0, 0.005);
  EXPECT_EQ(s.labels[0].components, 1);
  EXPECT_EQ(s.labels[0].euler_characteristic, 2);
  double max_dist = 0;
  for (const Vec3& p : s.mesh.positions)
    max_dist = std::max(max_dist, std::fabs(Norm(p - c) - 0.15));
  EXPECT_LT(max_dist, h);
  EXPECT_TRUE((*model)->IsValid());
}

}  // namespace
}  // namespace ddm::engine

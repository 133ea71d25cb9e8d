// Rigid motions over 100+ iterations keep volume, area and vertex ids.
#include <algorithm>
#include <cmath>
#include <map>

#include "ddm/engine/deformable_model.h"
#include "ddm/engine/velocity_fields.h"
#include "gtest/gtest.h"
#include "mesh_checks.h"

namespace ddm::engine {
namespace {

constexpr double kH = 0.025;

std::unique_ptr<DeformableModel> MakeSphere(const Vec3& center, double radius) {
  ModelOptions options;
  options.domain = {{0, 0, 0}, {1, 1, 1}};
  options.edge_length = kH;
  auto model = DeformableModel::FromSpheres(options, {{center, radius, 1}});
  EXPECT_TRUE(model.ok()) << model.status();
  return std::move(model).value();
}

std::map<uint64_t, Vec3> Positions(const InterfaceMesh& m) {
  std::map<uint64_t, Vec3> out;
  for (size_t i = 0; i < m.num_vertices(); ++i) out[m.ids[i]] = m.positions[i];
  return out;
}

void RunRigid(DeformableModel* model, const AnalyticField& field, int steps, double dt) {
  const Snapshot s0 = model->TakeSnapshot();
  ASSERT_EQ(s0.labels.size(), 1u);
  const std::map<uint64_t, Vec3> start = Positions(s0.mesh);
  for (int i = 0; i < steps; ++i) {
    ASSERT_TRUE(model->Step(field, dt).ok());
    const Snapshot s = model->TakeSnapshot();
    ASSERT_EQ(s.labels.size(), 1u) << "iteration " << i + 1;
    EXPECT_NEAR(s.labels[0].volume / s0.labels[0].volume, 1.0, 0.005) << "iteration " << i + 1;
    EXPECT_NEAR(s.labels[0].area / s0.labels[0].area, 1.0, 0.005) << "iteration " << i + 1;
    EXPECT_EQ(s.labels[0].euler_characteristic, 2);
  }
  ASSERT_TRUE(model->IsValid());
  // The same ids, each where the exact flow took it.
  const std::map<uint64_t, Vec3> end = Positions(model->mesh());
  ASSERT_EQ(end.size(), start.size());
  for (const auto& [id, p0] : start) {
    auto it = end.find(id);
    ASSERT_NE(it, end.end()) << "vertex id " << id << " disappeared";
    Vec3 expected = p0;
    for (int i = 0; i < steps; ++i) expected = field.Flow(expected, i * dt, dt);
    EXPECT_NEAR(Norm(it->second - expected), 0.0, 1e-9) << "vertex id " << id;
  }
}

TEST(RigidMotionTest, TranslationKeepsVolumeAreaAndIds) {
  auto model = MakeSphere({0.3, 0.35, 0.4}, 0.2);
  const TranslationField field({1.0, 0.8, 0.6});
  RunRigid(model.get(), field, 100, 0.004);
}

TEST(RigidMotionTest, RotationKeepsVolumeAreaAndIds) {
  auto model = MakeSphere({0.65, 0.5, 0.5}, 0.2);
  const RotationField field({0.5, 0.5, 0.5}, {0.2, 0.3, 1.0}, 2 * M_PI);
  RunRigid(model.get(), field, 120, 1.0 / 120);
}

TEST(RigidMotionTest, AttributesTravelWithTheirVertices) {
  // Each vertex tracks its initial position as three float attributes; after a full turn the
  // vertices are back where they started, attributes and all.
  ModelOptions options;
  options.domain = {{0, 0, 0}, {1, 1, 1}};
  options.edge_length = kH;
  options.attribute_dim = 3;
  auto model = DeformableModel::FromSpheres(options, {{{0.65, 0.5, 0.5}, 0.2, 1}});
  ASSERT_TRUE(model.ok());
  (*model)->SetAttributes([](const Vec3& p, float* a) {
    a[0] = static_cast<float>(p.x);
    a[1] = static_cast<float>(p.y);
    a[2] = static_cast<float>(p.z);
  });
  const RotationField field({0.5, 0.5, 0.5}, {0.2, 0.3, 1.0}, 2 * M_PI);
  for (int i = 0; i < 60; ++i) ASSERT_TRUE((*model)->Step(field, 1.0 / 60).ok());
  const InterfaceMesh& m = (*model)->mesh();
  const std::vector<float>& a = (*model)->attributes();
  ASSERT_EQ(a.size(), 3 * m.num_vertices());
  for (size_t i = 0; i < m.num_vertices(); ++i) {
    const Vec3 initial{a[3 * i], a[3 * i + 1], a[3 * i + 2]};
    EXPECT_LT(Norm(initial - m.positions[i]), 1e-6) << "vertex id " << m.ids[i];
  }
}

}  // namespace
}  // namespace ddm::engine

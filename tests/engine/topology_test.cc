// Topology changes: merges, splits, genus and triple junctions.
#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include "absl/strings/str_cat.h"
#include "ddm/engine/deformable_model.h"
#include "ddm/engine/velocity_fields.h"
#include "gtest/gtest.h"
#include "mesh_checks.h"
#include "test_fields.h"

namespace ddm::engine {
namespace {

using testing::ExpectWatertight;
using testing::UnitCube;

TEST(TopologyTest, TwoSpheresDrivenIntoEachOtherMerge) {
  auto model = DeformableModel::FromSpheres(
      UnitCube(0.02), {{{0.3, 0.5, 0.5}, 0.15, 1}, {{0.7, 0.5, 0.5}, 0.15, 1}});
  ASSERT_TRUE(model.ok()) << model.status();
  ASSERT_EQ((*model)->TakeSnapshot().Find(1)->components, 2);
  // The gap of 0.1 closes after five steps; the small background pockets trapped at first
  // contact (cavities: the Euler characteristic goes up) collapse within a few more.
  const testing::ConvergingField field(0.5, 1.0);
  for (int i = 0; i < 12; ++i) ASSERT_TRUE((*model)->Step(field, 0.01).ok());
  const Snapshot s = (*model)->TakeSnapshot();
  const LabelStats* l = s.Find(1);
  ASSERT_NE(l, nullptr);
  EXPECT_EQ(l->components, 1);
  EXPECT_EQ(l->euler_characteristic, 2);  // One sphere-like surface.
  EXPECT_GT(s.counters.removed_vertices + s.counters.merges, 0);
  ExpectWatertight(s);
  EXPECT_TRUE((*model)->IsValid());
}

// Two equal balls of different labels driven symmetrically into each other: where their moved
// cells overlap, no label is preferred. Swapping the labels gives the same shapes (with ties to
// the smaller label, the left ball's volume differed by 0.14 % between the two orders and label 1
// ended up to 0.6 % larger), and the two volumes stay equal within 0.5 % (what differs is the
// sampling, not the labels).
TEST(TopologyTest, EqualBallsCollidingSymmetricallyKeepEqualVolumes) {
  double left_volume[2], right_volume[2];
  int run = 0;
  for (const auto& [left, right] : {std::pair{1, 2}, std::pair{2, 1}}) {
    SCOPED_TRACE(absl::StrCat("left ", left, ", right ", right));
    auto model = DeformableModel::FromSpheres(
        UnitCube(0.02), {{{0.3, 0.5, 0.5}, 0.15, left}, {{0.7, 0.5, 0.5}, 0.15, right}});
    ASSERT_TRUE(model.ok()) << model.status();
    const Snapshot s0 = (*model)->TakeSnapshot();
    const double start_diff = s0.Find(left)->volume - s0.Find(right)->volume;
    const testing::ConvergingField field(0.5, 1.0);
    int64_t collisions = 0;
    for (int i = 0; i < 40; ++i) {  // 0.2 each way: the gap of 0.1, then deep into each other.
      ASSERT_TRUE((*model)->Step(field, 0.005).ok());
      collisions += (*model)->TakeSnapshot().counters.collisions;
    }
    const Snapshot s = (*model)->TakeSnapshot();
    const double vl = s.Find(left)->volume, vr = s.Find(right)->volume;
    EXPECT_GT(collisions, 100);  // They did collide.
    EXPECT_LT(vl + vr, 0.9 * (s0.Find(left)->volume + s0.Find(right)->volume));  // Squeezed.
    EXPECT_LT(std::abs((vl - vr) - start_diff), 0.005 * 0.5 * (vl + vr))
        << "left " << vl << " right " << vr << " (start difference " << start_diff << ")";
    EXPECT_TRUE((*model)->IsValid());
    left_volume[run] = vl;
    right_volume[run++] = vr;
  }
  EXPECT_NEAR(left_volume[0], left_volume[1], 1e-4 * left_volume[0]);
  EXPECT_NEAR(right_volume[0], right_volume[1], 1e-4 * right_volume[0]);
}

// Two balls touching at x = 0.5 each move one edge length into the other
// (the segmentation caps steps at 0.3 of one), so a lens 2·h thick is covered by moved cells of
// both labels. The overlap rule (coverage, then depth) splits it at the plane of symmetry.
TEST(TopologyTest, OneDeepCollisionStepSplitsTheLensAtThePlane) {
  const double h = 0.02;
  auto model = DeformableModel::FromSpheres(
      UnitCube(h), {{{0.35, 0.5, 0.5}, 0.15, 1}, {{0.65, 0.5, 0.5}, 0.15, 2}});
  ASSERT_TRUE(model.ok()) << model.status();
  const testing::ConvergingField field(0.5, 1.0);
  ASSERT_TRUE((*model)->Step(field, h).ok());
  const Snapshot s = (*model)->TakeSnapshot();
  EXPECT_GT(s.counters.ambiguous_queries, 20);
  double worst = 0;
  size_t between = 0;
  for (size_t t = 0; t < s.mesh.num_triangles(); ++t) {
    const auto& l = s.mesh.triangle_labels[t];
    if (std::min(l[0], l[1]) != 1 || std::max(l[0], l[1]) != 2) continue;
    ++between;
    for (const uint32_t v : s.mesh.triangles[t]) {
      worst = std::max(worst, std::abs(s.mesh.positions[v].x - 0.5));
    }
  }
  EXPECT_GT(between, 20u);
  EXPECT_LT(worst, 1.5 * h) << "the 1|2 interface strays " << worst << " from x = 0.5";
  EXPECT_NEAR(s.Find(1)->volume, s.Find(2)->volume, 0.005 * s.Find(1)->volume);
}

TEST(TopologyTest, PinchedDumbbellSplits) {
  std::vector<SphereSeed> seeds = {{{0.3, 0.5, 0.5}, 0.14, 1}, {{0.7, 0.5, 0.5}, 0.14, 1}};
  for (double x = 0.3; x <= 0.7 + 1e-9; x += 0.02) seeds.push_back({{x, 0.5, 0.5}, 0.07, 1});
  auto model = DeformableModel::FromSpheres(UnitCube(0.02), seeds);
  ASSERT_TRUE(model.ok()) << model.status();
  Snapshot s = (*model)->TakeSnapshot();
  ASSERT_EQ(s.Find(1)->components, 1);
  ASSERT_EQ(s.Find(1)->euler_characteristic, 2);
  const testing::PinchField field(0.5, 0.5, 0.06, 1.0);
  int steps = 0;
  for (; steps < 30 && s.Find(1)->components == 1; ++steps) {
    ASSERT_TRUE((*model)->Step(field, 0.01).ok());
    s = (*model)->TakeSnapshot();
  }
  const LabelStats* l = s.Find(1);
  EXPECT_EQ(l->components, 2) << "after " << steps << " steps";
  EXPECT_EQ(l->euler_characteristic, 4);  // Two spheres.
  ExpectWatertight(s);
  EXPECT_TRUE((*model)->IsValid());
}

TEST(TopologyTest, TorusKeepsEulerCharacteristicZero) {
  // A torus (ring radius R, tube radius r) sampled on a jittered parametric lattice.
  const double R = 0.25, r = 0.1, h = 0.02;
  const Vec3 c{0.5, 0.5, 0.5};
  std::vector<Vec3> points;
  const int nu = static_cast<int>(2 * M_PI * (R + r) / h), nv = static_cast<int>(2 * M_PI * r / h);
  for (int i = 0; i < nu; ++i) {
    for (int j = 0; j < nv; ++j) {
      const double u = 2 * M_PI * (i + 0.5 * (j % 2)) / nu, v = 2 * M_PI * j / nv;
      const double rr = r * (1 + 0.01 * std::sin(7.0 * i + 3.0 * j));
      points.push_back(c + Vec3{(R + rr * std::cos(v)) * std::cos(u),
                                (R + rr * std::cos(v)) * std::sin(u), rr * std::sin(v)});
    }
  }
  auto inside = [&](const Vec3& p) {
    const Vec3 q = p - c;
    const double d = std::hypot(q.x, q.y) - R;
    return d * d + q.z * q.z < r * r ? 1 : 0;
  };
  auto model = DeformableModel::FromPoints(UnitCube(h), points, inside);
  ASSERT_TRUE(model.ok()) << model.status();
  const RotationField field(c, {1, 1, 0}, 1.0);
  for (int i = 0; i <= 20; ++i) {
    const Snapshot s = (*model)->TakeSnapshot();
    const LabelStats* l = s.Find(1);
    ASSERT_NE(l, nullptr);
    EXPECT_EQ(l->components, 1) << "iteration " << i;
    EXPECT_EQ(l->euler_characteristic, 0) << "iteration " << i;
    if (i < 20) ASSERT_TRUE((*model)->Step(field, 0.02).ok());
  }
  ExpectWatertight((*model)->TakeSnapshot());
  EXPECT_TRUE((*model)->IsValid());
}

// Edges around which at least three different labels meet.
int TripleJunctionEdges(const InterfaceMesh& m) {
  std::map<std::pair<uint32_t, uint32_t>, std::set<int32_t>> labels;
  for (size_t t = 0; t < m.num_triangles(); ++t) {
    for (int k = 0; k < 3; ++k) {
      uint32_t a = m.triangles[t][k], b = m.triangles[t][(k + 1) % 3];
      if (a > b) std::swap(a, b);
      labels[{a, b}].insert(m.triangle_labels[t][0]);
      labels[{a, b}].insert(m.triangle_labels[t][1]);
    }
  }
  int n = 0;
  for (const auto& [e, s] : labels) n += s.size() >= 3;
  return n;
}

TEST(TopologyTest, ThreeLabelsInContactHaveTripleJunctions) {
  // Three overlapping balls (the first listed wins where they overlap), then rotated.
  auto model = DeformableModel::FromSpheres(
      UnitCube(0.02),
      {{{0.37, 0.42, 0.5}, 0.17, 1}, {{0.63, 0.42, 0.5}, 0.17, 2}, {{0.5, 0.645, 0.5}, 0.17, 3}});
  ASSERT_TRUE(model.ok()) << model.status();
  const RotationField field({0.5, 0.5, 0.5}, {0.3, 0.2, 1.0}, 2.0);
  for (int i = 0; i <= 10; ++i) {
    const Snapshot s = (*model)->TakeSnapshot();
    ASSERT_EQ(s.labels.size(), 3u) << "iteration " << i;
    for (const LabelStats& l : s.labels) EXPECT_EQ(l.components, 1) << "label " << l.label;
    EXPECT_GT(TripleJunctionEdges(s.mesh), 10) << "iteration " << i;
    ExpectWatertight(s);
    if (i < 10) ASSERT_TRUE((*model)->Step(field, 0.01).ok());
  }
  EXPECT_TRUE((*model)->IsValid());
}

TEST(TopologyTest, VolumesFromTheBoundaryAreTheSumOfTheCells) {
  // The snapshot's volumes come from the interface (divergence theorem); the exported state lists
  // the labelled cells themselves. Three labels in contact (triple junctions), a second
  // component of label 1 away from them, some steps of motion.
  auto model = DeformableModel::FromSpheres(UnitCube(0.03), {{{0.37, 0.42, 0.5}, 0.17, 1},
                                                             {{0.63, 0.42, 0.5}, 0.17, 2},
                                                             {{0.5, 0.645, 0.5}, 0.17, 3},
                                                             {{0.2, 0.2, 0.2}, 0.12, 1}});
  ASSERT_TRUE(model.ok()) << model.status();
  const RotationField field({0.5, 0.5, 0.5}, {0.3, 0.2, 1.0}, 2.0);
  for (int i = 0; i < 3; ++i) ASSERT_TRUE((*model)->Step(field, 0.01).ok());
  const ModelState state = (*model)->ExportState();
  std::map<int32_t, double> cells;
  for (size_t c = 0; c < state.cells.size(); ++c) {
    const auto& v = state.cells[c];
    const Vec3 a = state.positions[v[0]];
    const double det =
        Dot(state.positions[v[1]] - a, Cross(state.positions[v[2]] - a, state.positions[v[3]] - a));
    cells[state.cell_labels[c]] += std::fabs(det) / 6;
  }
  const Snapshot full = (*model)->TakeSnapshot();
  const Snapshot light = (*model)->TakeSnapshot({/*mesh=*/false, /*topology=*/false});
  EXPECT_TRUE(full.has_topology);
  EXPECT_FALSE(light.has_topology);
  EXPECT_TRUE(light.mesh.triangles.empty());
  ASSERT_EQ(full.labels.size(), 3u);
  ASSERT_EQ(light.labels.size(), 3u);
  for (size_t k = 0; k < 3; ++k) {
    const LabelStats& l = full.labels[k];
    SCOPED_TRACE(absl::StrCat("label ", l.label));
    ASSERT_EQ(cells.count(l.label), 1u);
    EXPECT_NEAR(l.volume, cells[l.label], 1e-12 * cells[l.label]);
    EXPECT_EQ(light.labels[k].volume, l.volume);
    EXPECT_EQ(light.labels[k].area, l.area);
    EXPECT_EQ(light.labels[k].boundary_facets, l.boundary_facets);
    EXPECT_EQ(l.components, l.label == 1 ? 2 : 1);
    EXPECT_EQ(light.labels[k].components, 0);  // Not measured.
  }
}

}  // namespace
}  // namespace ddm::engine

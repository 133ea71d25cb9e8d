// Sizing fields: curvature-adaptive sizing on real model meshes (balls of known curvature) — its
// values at the vertices, its bounds, its grading and its agreement with the envelope of cones
// over all vertices that it answers locally — and the region sizing's grading.
#include "ddm/engine/sizing_field.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include "ddm/engine/deformable_model.h"
#include "gtest/gtest.h"

namespace ddm::engine {
namespace {

constexpr double kGrading = 0.3;

// The interface mesh of `balls` at edge length `h` in the unit cube.
InterfaceMesh MeshOf(const std::vector<SphereSeed>& balls, double h) {
  ModelOptions options;
  options.domain = {{0, 0, 0}, {1, 1, 1}};
  options.edge_length = h;
  auto model = DeformableModel::FromSpheres(options, balls);
  EXPECT_TRUE(model.ok()) << model.status();
  return model.ok() ? (*model)->mesh() : InterfaceMesh{};
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// Points near the interface, as resampling and the image forces ask: vertices moved by up to
// `reach` in a random direction.
std::vector<Vec3> NearPoints(const InterfaceMesh& mesh, double reach, int count, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<size_t> pick(0, mesh.num_vertices() - 1);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Vec3> points;
  while (static_cast<int>(points.size()) < count) {
    const Vec3 d{u(rng), u(rng), u(rng)};
    if (Norm(d) > 1) continue;
    points.push_back(mesh.positions[pick(rng)] + d * reach);
  }
  return points;
}

TEST(CurvatureSizingTest, AtTheVerticesOfABallItIsAccuracyOverCurvature) {
  // κ = 1/r, so h = accuracy·r = 0.25 · 0.2 = 0.05 between the bounds.
  const InterfaceMesh mesh = MeshOf({{{0.5, 0.5, 0.5}, 0.2, 1}}, 0.02);
  CurvatureSizing sizing(0.005, 0.2, 0.25, kGrading);
  sizing.Update(mesh);
  std::vector<double> h;
  for (const Vec3& p : mesh.positions) h.push_back(sizing.EdgeLength(p));
  EXPECT_NEAR(Median(h), 0.05, 0.05 * 0.15);
  EXPECT_GT(*std::min_element(h.begin(), h.end()), 0.05 * 0.6);
  EXPECT_LT(*std::max_element(h.begin(), h.end()), 0.05 * 1.2);
  // The scale multiplies every length (coarse-to-fine levels).
  sizing.SetScale(2.0);
  EXPECT_DOUBLE_EQ(sizing.EdgeLength(mesh.positions[7]), 2.0 * h[7]);
}

TEST(CurvatureSizingTest, StaysWithinItsBoundsAndIsTheMaximumOutOfReach) {
  const InterfaceMesh mesh = MeshOf({{{0.5, 0.5, 0.5}, 0.1, 1}}, 0.01);
  const double h_min = 0.004, h_max = 0.05;
  CurvatureSizing sizing(h_min, h_max, 0.05, kGrading);  // Asks for 0.005 on the ball.
  sizing.Update(mesh);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.5, 1.5);
  for (int i = 0; i < 2000; ++i) {
    const Vec3 p{u(rng), u(rng), u(rng)};
    const double h = sizing.EdgeLength(p);
    ASSERT_GE(h, h_min);
    ASSERT_LE(h, h_max);
    // No vertex's cone reaches below h_max from farther than (h_max − h_min)/grading.
    const double reach = (h_max - h_min) / kGrading;
    if (Norm(p - Vec3{0.5, 0.5, 0.5}) > 0.1 + reach + 0.01) ASSERT_EQ(h, h_max);
  }
  // On the ball it is the curvature's 0.005 (not the floor, not the ceiling).
  EXPECT_NEAR(sizing.EdgeLength(mesh.positions[0]), 0.005, 0.0015);
}

TEST(CurvatureSizingTest, AnEmptyInterfaceAsksForTheMaximum) {
  CurvatureSizing sizing(0.01, 0.08, 0.5, kGrading);
  EXPECT_EQ(sizing.EdgeLength({0.5, 0.5, 0.5}), 0.08);  // Before any Update.
  sizing.Update(InterfaceMesh{});
  EXPECT_EQ(sizing.EdgeLength({0.5, 0.5, 0.5}), 0.08);
}

// The distance from `x` to the nearest vertex of `mesh` (brute force).
double Nearest(const InterfaceMesh& mesh, const Vec3& x) {
  double d = 1e9;
  for (const Vec3& p : mesh.positions) d = std::min(d, Norm(x - p));
  return d;
}

// A small ball (fine) and a big one (coarse), farther apart than the small one's cones reach.
class FarBallsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    mesh_ = MeshOf({{{0.12, 0.5, 0.5}, 0.06, 1}, {{0.62, 0.5, 0.5}, 0.28, 2}}, 0.012);
    sizing_.Update(mesh_);
  }
  InterfaceMesh mesh_;
  // Asks for 0.3·0.06 = 0.018 on the small ball and 0.084 → h_max 0.06 on the big one.
  CurvatureSizing sizing_{0.004, 0.06, 0.3, kGrading};
};

TEST_F(FarBallsTest, EachBallGetsItsOwnEdgeLength) {
  std::vector<double> small, big;
  for (const Vec3& p : mesh_.positions) {
    (p.x < 0.3 ? small : big).push_back(sizing_.EdgeLength(p));
  }
  EXPECT_NEAR(Median(small), 0.018, 0.018 * 0.2);
  EXPECT_NEAR(Median(big), 0.06, 0.06 * 0.05);
}

TEST_F(FarBallsTest, AgreesWithTheEnvelopeOfConesOverAllVertices) {
  // E(x) = min_v h(p_v) + grading·|x − p_v| over every vertex: the exact graded field of the
  // vertex values. The local answer is never below it, and above it by at most 2·grading·d
  // (d the distance to the nearest vertex) on convex surfaces, where the distance along the
  // surface between near vertices is their distance in space.
  std::vector<double> at_vertex;
  for (const Vec3& p : mesh_.positions) at_vertex.push_back(sizing_.EdgeLength(p));
  int off = 0;
  const int n = 3000;
  for (const Vec3& x : NearPoints(mesh_, 0.006, n, 17)) {
    double envelope = 0.06, nearest = 1e9;
    for (size_t v = 0; v < mesh_.num_vertices(); ++v) {
      const double d = Norm(x - mesh_.positions[v]);
      envelope = std::min(envelope, at_vertex[v] + kGrading * d);
      nearest = std::min(nearest, d);
    }
    const double h = sizing_.EdgeLength(x);
    ASSERT_GE(h, envelope - 1e-12);
    ASSERT_LE(h, envelope + 2 * kGrading * nearest + 1e-12);
    off += h > envelope + 1e-9;
  }
  EXPECT_LT(off, n / 10);  // Mostly exact: the nearest vertices' cones are the lowest.
}

TEST_F(FarBallsTest, AwayFromTheInterfaceItIsTheExactEnvelope) {
  // Points one to three cells off the surface: where no vertex is near, the answer is the
  // envelope over every vertex exactly (the shells around the point), never above it.
  std::vector<double> at_vertex;
  for (const Vec3& p : mesh_.positions) at_vertex.push_back(sizing_.EdgeLength(p));
  int far = 0;
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> u(0.02, 0.06);
  for (const Vec3& base : NearPoints(mesh_, 0.0, 1500, 29)) {
    const Vec3 x = base + Vec3{u(rng), -u(rng), u(rng)};
    double envelope = 0.06, nearest_inf = 1e9;
    for (size_t v = 0; v < mesh_.num_vertices(); ++v) {
      const Vec3 d = x - mesh_.positions[v];
      envelope = std::min(envelope, at_vertex[v] + kGrading * Norm(d));
      nearest_inf = std::min(nearest_inf, std::max({std::abs(d.x), std::abs(d.y), std::abs(d.z)}));
    }
    const double h = sizing_.EdgeLength(x);
    ASSERT_GE(h, envelope - 1e-12);
    if (nearest_inf > 0.02) {  // Farther than any cell's half (1.5 mean edges ≤ 0.027).
      ++far;
      ASSERT_NEAR(h, envelope, 1e-12);
    }
  }
  EXPECT_GT(far, 500);
}

TEST(CurvatureSizingTest, SheetsMeetingAtAJunctionDoNotCancel) {
  // Two overlapping balls of labels 1 and 2: their outer sheets (0|1, 0|2) meet the flat 1|2
  // disk along a circle of triple junctions. The curvature there adds up across the sheets
  // (whose normals point different ways): the junction is no coarser than the balls.
  const InterfaceMesh mesh = MeshOf({{{0.4, 0.5, 0.5}, 0.15, 1}, {{0.6, 0.5, 0.5}, 0.15, 2}}, 0.01);
  CurvatureSizing sizing(0.002, 0.2, 0.3, kGrading);  // Asks for 0.3 · 0.15 = 0.045 on the balls.
  sizing.Update(mesh);
  std::vector<int> pairs(mesh.num_vertices(), 0);  // Bit 0: 0|1, bit 1: 0|2, bit 2: 1|2.
  for (size_t t = 0; t < mesh.num_triangles(); ++t) {
    const auto& l = mesh.triangle_labels[t];
    const int bit = l[0] == 0 ? (l[1] == 1 ? 1 : 2) : 4;
    for (const uint32_t v : mesh.triangles[t]) pairs[v] |= bit;
  }
  std::vector<double> outer;
  double junction = 0;
  int junctions = 0;
  for (size_t v = 0; v < mesh.num_vertices(); ++v) {
    const double h = sizing.EdgeLength(mesh.positions[v]);
    if (pairs[v] == 7) {
      junction = std::max(junction, h);
      ++junctions;
    } else if (pairs[v] != 4 && std::abs(mesh.positions[v].x - 0.5) > 0.08) {
      outer.push_back(h);
    }
  }
  ASSERT_GT(junctions, 20);
  EXPECT_NEAR(Median(outer), 0.045, 0.045 * 0.2);
  EXPECT_LE(junction, 1.2 * Median(outer));
}

// One region made of a small ball and a big one that overlap: fine on the small ball, coarse on
// the big one, graded in between along the surface (across the crease where they meet).
class UnionOfBallsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    mesh_ = MeshOf({{{0.3, 0.5, 0.5}, 0.08, 1}, {{0.55, 0.5, 0.5}, 0.25, 1}}, 0.01);
    sizing_.Update(mesh_);
  }
  InterfaceMesh mesh_;
  // Asks for 0.3·0.08 = 0.024 on the small ball, 0.075 → h_max 0.06 on the big one.
  CurvatureSizing sizing_{0.004, 0.06, 0.3, kGrading};
};

TEST_F(UnionOfBallsTest, ItIsFineOnTheSmallBallAndCoarseOnTheBigOne) {
  double tip = 0, far = 0;
  for (const Vec3& p : mesh_.positions) {
    if (p.x < 0.23) tip = std::max(tip, sizing_.EdgeLength(p));  // The small ball's cap.
    if (p.x > 0.75) far = std::max(far, sizing_.EdgeLength(p));  // The big ball's far side.
  }
  EXPECT_LT(tip, 0.024 * 1.25);
  EXPECT_EQ(far, 0.06);
}

TEST_F(UnionOfBallsTest, ItRisesAtMostByTheGradingAlongTheSurface) {
  // Along every edge: |h(p_u) − h(p_v)| ≤ grading·|p_u − p_v|.
  double worst = 0, largest_step = 0;
  for (const auto& t : mesh_.triangles) {
    for (int k = 0; k < 3; ++k) {
      const Vec3 &a = mesh_.positions[t[k]], &b = mesh_.positions[t[(k + 1) % 3]];
      const double step = std::abs(sizing_.EdgeLength(a) - sizing_.EdgeLength(b));
      worst = std::max(worst, step - kGrading * Norm(a - b));
      largest_step = std::max(largest_step, step);
    }
  }
  EXPECT_LE(worst, 1e-12);
  EXPECT_GT(largest_step, 0.001);  // The field does vary here.
  // Between nearby points near the surface, up to the local answer's error 2·grading·d (d the
  // distance from each point to its nearest vertex).
  const std::vector<Vec3> points = NearPoints(mesh_, 0.005, 2000, 11);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.004, 0.004);
  for (const Vec3& x : points) {
    const Vec3 y = x + Vec3{u(rng), u(rng), u(rng)};
    const double step = std::abs(sizing_.EdgeLength(x) - sizing_.EdgeLength(y));
    ASSERT_LE(step, kGrading * Norm(x - y) +
                        2 * kGrading * (Nearest(mesh_, x) + Nearest(mesh_, y)) + 1e-12);
  }
}

TEST(RegionSizingTest, IsGradedAwayFromAFineBox) {
  const RegionSizing sizing(
      0.1, {{SizingRegion::Kind::kBox, {{0.4, 0.4, 0.4}, {0.6, 0.6, 0.6}}, {0, 0, 1}, 0.0, 0.02}},
      0.3);
  EXPECT_DOUBLE_EQ(sizing.EdgeLength({0.5, 0.5, 0.5}), 0.02);
  EXPECT_DOUBLE_EQ(sizing.EdgeLength({0.7, 0.5, 0.5}), 0.02 + 0.3 * 0.1);
  EXPECT_DOUBLE_EQ(sizing.EdgeLength({0.95, 0.5, 0.5}), 0.1);
  EXPECT_DOUBLE_EQ(sizing.MinEdgeLength(), 0.02);
}

}  // namespace
}  // namespace ddm::engine

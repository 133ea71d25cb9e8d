// Degenerate inputs: co-spherical grid points, duplicates, seeds touching the domain box, an
// object pushed out of the box. The triangulation stays valid and labels stay consistent.
#include <cmath>

#include "ddm/engine/deformable_model.h"
#include "ddm/engine/geometry.h"
#include "ddm/engine/velocity_fields.h"
#include "gtest/gtest.h"
#include "mesh_checks.h"

namespace ddm::engine {
namespace {

using testing::ExpectWatertight;
using testing::UnitCube;

void ExpectConsistent(const DeformableModel& model) {
  EXPECT_TRUE(model.IsValid());
  ExpectWatertight(model.TakeSnapshot());
}

// The boundary of a cube of side 0.4 sampled on a regular lattice: every 8 neighbours are
// co-spherical and circumcentres land exactly on facets.
std::vector<Vec3> CubeLattice(double spacing) {
  std::vector<Vec3> points;
  const int n = static_cast<int>(std::lround(0.4 / spacing));
  for (int i = 0; i <= n; ++i) {
    for (int j = 0; j <= n; ++j) {
      for (int k = 0; k <= n; ++k) {
        if (i != 0 && j != 0 && k != 0 && i != n && j != n && k != n) continue;
        points.push_back({0.3 + i * spacing, 0.3 + j * spacing, 0.3 + k * spacing});
      }
    }
  }
  return points;
}

int32_t InCube(const Vec3& p) {
  return p.x > 0.3 && p.x < 0.7 && p.y > 0.3 && p.y < 0.7 && p.z > 0.3 && p.z < 0.7 ? 1 : 0;
}

TEST(DegenerateInputTest, CoSphericalGridPoints) {
  auto model = DeformableModel::FromPoints(UnitCube(0.04), CubeLattice(0.04), InCube);
  ASSERT_TRUE(model.ok()) << model.status();
  Snapshot s = (*model)->TakeSnapshot();
  ASSERT_EQ(s.labels.size(), 1u);
  EXPECT_NEAR(s.labels[0].volume, 0.064, 1e-12);  // Exactly the cube.
  EXPECT_EQ(s.labels[0].euler_characteristic, 2);
  EXPECT_EQ(s.labels[0].non_manifold_edges, 0);
  EXPECT_EQ(s.labels[0].non_manifold_vertices, 0);
  ExpectConsistent(**model);
  // Translate by whole lattice steps: the points stay on a (moved) lattice.
  const TranslationField field({1, 0, 0});
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE((*model)->Step(field, 0.02).ok());
    ExpectConsistent(**model);
  }
  s = (*model)->TakeSnapshot();
  ASSERT_EQ(s.labels.size(), 1u);
  EXPECT_NEAR(s.labels[0].volume, 0.064, 0.064 * 0.01);
  EXPECT_EQ(s.labels[0].components, 1);
}

TEST(DegenerateInputTest, DuplicatePointsAndSeeds) {
  std::vector<Vec3> points = CubeLattice(0.05);
  const size_t n = points.size();
  for (size_t i = 0; i < n; ++i) points.push_back(points[i]);
  auto model = DeformableModel::FromPoints(UnitCube(0.05), points, InCube);
  ASSERT_TRUE(model.ok()) << model.status();
  EXPECT_EQ((*model)->mesh().num_vertices(), n);
  ExpectConsistent(**model);

  const SphereSeed seed{{0.5, 0.5, 0.5}, 0.2, 1};
  auto twice = DeformableModel::FromSpheres(UnitCube(0.03), {seed, seed});
  auto once = DeformableModel::FromSpheres(UnitCube(0.03), {seed});
  ASSERT_TRUE(twice.ok() && once.ok());
  EXPECT_EQ((*twice)->mesh().num_vertices(), (*once)->mesh().num_vertices());
  EXPECT_DOUBLE_EQ((*twice)->TakeSnapshot().labels[0].volume,
                   (*once)->TakeSnapshot().labels[0].volume);
  ExpectConsistent(**twice);
}

TEST(DegenerateInputTest, LatticeAndDuplicatesBuiltByTwoThreadsAreTheSequentialModel) {
  // Over 8192 points, so that two threads insert them together (with TBB): a co-spherical
  // lattice (every insertion meets ties that the symbolic perturbation breaks) gives the
  // triangulation one thread builds; with every point twice, the ids one thread keeps.
  std::vector<Vec3> points = CubeLattice(0.4 / 48);
  ASSERT_GT(points.size(), 8192u);
  for (const bool twice : {false, true}) {
    SCOPED_TRACE(twice ? "every point twice" : "once");
    std::vector<Vec3> input = points;
    if (twice) input.insert(input.end(), points.begin(), points.end());
    Snapshot s[2];
    for (const int threads : {1, 2}) {
      ModelOptions options = UnitCube(0.4 / 48);
      options.threads = threads;
      auto model = DeformableModel::FromPoints(options, input, InCube);
      ASSERT_TRUE(model.ok()) << model.status();
      const TranslationField field({1, 0, 0});
      ASSERT_TRUE((*model)->Step(field, 0.4 / 48).ok());  // One lattice step: still a lattice.
      EXPECT_TRUE((*model)->IsValid());
      s[threads - 1] = (*model)->TakeSnapshot();
    }
    EXPECT_EQ(s[0].mesh.num_vertices(), points.size());
    EXPECT_EQ(s[0].mesh.ids, s[1].mesh.ids);
    EXPECT_EQ(s[0].mesh.triangles, s[1].mesh.triangles);
    EXPECT_EQ(s[0].num_cells, s[1].num_cells);
    ASSERT_EQ(s[0].labels.size(), 1u);
    ASSERT_EQ(s[1].labels.size(), 1u);
    EXPECT_NEAR(s[0].labels[0].volume, 0.064, 1e-9);  // The cube, moved by a lattice step.
    EXPECT_EQ(s[0].labels[0].volume, s[1].labels[0].volume);
  }
}

TEST(DegenerateInputTest, SeedTouchingTheDomainBox) {
  // A ball centred on the face x = 0 and one sticking out of a corner.
  auto model = DeformableModel::FromSpheres(
      UnitCube(0.03), {{{0.0, 0.5, 0.5}, 0.25, 1}, {{0.95, 0.95, 0.95}, 0.2, 2}});
  ASSERT_TRUE(model.ok()) << model.status();
  ExpectConsistent(**model);
  const Snapshot s = (*model)->TakeSnapshot();
  ASSERT_EQ(s.labels.size(), 2u);
  // The parts inside the box: half a ball, and a ball cut by three faces (mostly inside).
  const double half = 0.5 * 4.0 / 3.0 * M_PI * std::pow(0.25, 3);
  EXPECT_GT(s.labels[0].volume, 0.9 * half);
  EXPECT_LT(s.labels[0].volume, 1.0 * half);
  EXPECT_EQ(s.labels[0].components, 1);
  EXPECT_EQ(s.labels[1].components, 1);
  for (const Vec3& p : s.mesh.positions) EXPECT_TRUE(UnitCube(0.03).domain.Contains(p));
}

TEST(DegenerateInputTest, ObjectPushedOutOfTheBox) {
  auto model = DeformableModel::FromSpheres(UnitCube(0.03), {{{0.7, 0.5, 0.5}, 0.2, 1}});
  ASSERT_TRUE(model.ok());
  const double v0 = (*model)->TakeSnapshot().labels[0].volume;
  const TranslationField field({1, 0, 0});
  double previous = v0;
  for (int i = 0; i < 40; ++i) {
    ASSERT_TRUE((*model)->Step(field, 0.02).ok()) << "iteration " << i + 1;
    ExpectConsistent(**model);
    for (const Vec3& p : (*model)->mesh().positions) {
      ASSERT_TRUE(UnitCube(0.03).domain.Contains(p));
    }
    const Snapshot s = (*model)->TakeSnapshot();
    const double v = s.labels.empty() ? 0.0 : s.labels[0].volume;
    EXPECT_LE(v, previous * 1.01 + 1e-12) << "iteration " << i + 1;  // Squashed, never grown.
    previous = v;
  }
  // Pushed 0.8 to the right: everything was flattened against the face x = 1.
  EXPECT_LT(previous, 0.05 * v0);
}

// Every point of a 0.1 lattice over [0.2, 0.8]³: each lattice cube is labelled as a whole (its
// tetrahedra share the cube's circumcentre).
std::vector<Vec3> FullLattice() {
  std::vector<Vec3> points;
  for (int i = 0; i <= 6; ++i) {
    for (int j = 0; j <= 6; ++j) {
      for (int k = 0; k <= 6; ++k) points.push_back({0.2 + 0.1 * i, 0.2 + 0.1 * j, 0.2 + 0.1 * k});
    }
  }
  return points;
}

bool InBox(const Vec3& p, const Vec3& lo, const Vec3& hi) {
  return p.x > lo.x && p.x < hi.x && p.y > lo.y && p.y < hi.y && p.z > lo.z && p.z < hi.z;
}

// Two cubes of one label touching along an edge (x = y = 0.5, z in [0.2, 0.5]: three lattice
// edges, four lattice points), then at a corner only: the snapshot reports where the label's
// boundary stops being a 2-manifold.
TEST(DegenerateInputTest, RegionsTouchingAlongAnEdgeOrAtAPointAreNonManifold) {
  auto edge = DeformableModel::FromPoints(UnitCube(0.1), FullLattice(), [](const Vec3& p) {
    return InBox(p, {0.2, 0.2, 0.2}, {0.5, 0.5, 0.5}) || InBox(p, {0.5, 0.5, 0.2}, {0.8, 0.8, 0.5})
               ? 1
               : 0;
  });
  ASSERT_TRUE(edge.ok()) << edge.status();
  Snapshot s = (*edge)->TakeSnapshot();
  ASSERT_EQ(s.labels.size(), 1u);
  EXPECT_NEAR(s.labels[0].volume, 2 * 0.027, 1e-12);
  EXPECT_EQ(s.labels[0].non_manifold_edges, 3);
  EXPECT_EQ(s.labels[0].non_manifold_vertices, 4);
  auto corner = DeformableModel::FromPoints(UnitCube(0.1), FullLattice(), [](const Vec3& p) {
    return InBox(p, {0.2, 0.2, 0.2}, {0.5, 0.5, 0.5}) || InBox(p, {0.5, 0.5, 0.5}, {0.8, 0.8, 0.8})
               ? 1
               : 0;
  });
  ASSERT_TRUE(corner.ok()) << corner.status();
  s = (*corner)->TakeSnapshot();
  ASSERT_EQ(s.labels.size(), 1u);
  EXPECT_EQ(s.labels[0].non_manifold_edges, 0);
  EXPECT_EQ(s.labels[0].non_manifold_vertices, 1);
  // Apart, the same cubes are two closed surfaces.
  auto apart = DeformableModel::FromPoints(UnitCube(0.1), FullLattice(), [](const Vec3& p) {
    return InBox(p, {0.2, 0.2, 0.2}, {0.4, 0.4, 0.4}) || InBox(p, {0.5, 0.5, 0.5}, {0.8, 0.8, 0.8})
               ? 1
               : 0;
  });
  ASSERT_TRUE(apart.ok()) << apart.status();
  s = (*apart)->TakeSnapshot();
  ASSERT_EQ(s.labels.size(), 1u);
  EXPECT_EQ(s.labels[0].components, 2);
  EXPECT_EQ(s.labels[0].non_manifold_edges, 0);
  EXPECT_EQ(s.labels[0].non_manifold_vertices, 0);
}

// Thin layers (2.5 voxels) of a label image on an oblique grid, as a scanner tilts its slices:
// the model built from the image gives the image back at its own voxel centres. The boundary
// samples once lay on the grid's lines of voxel centres; rounding on the oblique grid left them
// not quite coplanar, and their flat slivers, lying in the planes of voxel centres and labelled
// at their far circumcentres, took a third of the layers' voxels (Dice 0.8).
TEST(DegenerateInputTest, ThinLayersOfAnObliqueLabelImageComeBack) {
  volume::LabelImage image;
  image.frame.size = {48, 48, 40};
  image.frame.spacing = {1.0, 1.0, 1.2};
  const double a = 12 * M_PI / 180, b = 5 * M_PI / 180;
  const double ca = std::cos(a), sa = std::sin(a), cb = std::cos(b), sb = std::sin(b);
  image.frame.direction = {cb, -sb * ca, sb * sa, sb, cb * ca, -cb * sa, 0, sa, ca};
  // As a NIfTI file stores it (single precision): orthonormal to about 1e-7 only.
  for (double& d : image.frame.direction) d = static_cast<float>(d);
  // Centred on the origin, as a scanner's frame is.
  const volume::Point3 half = image.frame.IndexToPhysical(23.5, 23.5, 19.5);
  image.frame.origin = {-half[0], -half[1], -half[2]};
  image.voxels.assign(image.frame.num_voxels(), 0);
  const volume::Point3 c = image.frame.IndexToPhysical(23.5, 23.5, 19.5);
  for (int k = 0; k < 40; ++k) {
    for (int j = 0; j < 48; ++j) {
      for (int i = 0; i < 48; ++i) {
        const volume::Point3 p = image.frame.IndexToPhysical(i, j, k);
        const double r = std::sqrt((p[0] - c[0]) * (p[0] - c[0]) + (p[1] - c[1]) * (p[1] - c[1]) +
                                   (p[2] - c[2]) * (p[2] - c[2]));
        image.voxels[image.frame.Offset(i, j, k)] = r < 10 ? 3 : r < 12.5 ? 2 : r < 15 ? 1 : 0;
      }
    }
  }
  ModelOptions options;
  options.domain = BoundsOf(image.frame);
  options.edge_length = 1.5;
  auto model = DeformableModel::FromLabelImage(options, image);
  ASSERT_TRUE(model.ok()) << model.status();
  ExpectConsistent(**model);
  const volume::LabelImage back = (*model)->Rasterize(image.frame);
  for (int32_t l = 1; l <= 3; ++l) {
    double both = 0, in_image = 0, in_back = 0;
    for (size_t o = 0; o < back.voxels.size(); ++o) {
      in_image += image.voxels[o] == l;
      in_back += back.voxels[o] == l;
      both += image.voxels[o] == l && back.voxels[o] == l;
    }
    EXPECT_GT(2 * both / (in_image + in_back), 0.97) << "label " << l;
  }
}

TEST(DegenerateInputTest, EmptyModel) {
  auto model = DeformableModel::FromSpheres(UnitCube(0.05), {});
  ASSERT_TRUE(model.ok());
  EXPECT_EQ((*model)->mesh().num_vertices(), 0u);
  EXPECT_TRUE((*model)->TakeSnapshot().labels.empty());
  ASSERT_TRUE((*model)->Step(TranslationField({1, 0, 0}), 0.1).ok());
  EXPECT_TRUE((*model)->IsValid());
  EXPECT_EQ((*model)->LabelAt({0.5, 0.5, 0.5}), 0);
}

}  // namespace
}  // namespace ddm::engine

// Dice and Hausdorff metrics (CGAL's AABB tree for point–triangle distances, kd-tree for
// point–point distances).
#include "ddm/engine/metrics.h"

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Orthogonal_k_neighbor_search.h>
#include <CGAL/Search_traits_3.h>

#include <algorithm>
#include <cmath>
#include <map>

#include "absl/strings/str_cat.h"
#include "cgal_types.h"

namespace ddm::engine {
namespace {

using internal::Kernel;
using internal::Point;
using Triangle = Kernel::Triangle_3;
using TriangleIterator = std::vector<Triangle>::const_iterator;
using Primitive = CGAL::AABB_triangle_primitive<Kernel, TriangleIterator>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, Primitive>>;
using SearchTraits = CGAL::Search_traits_3<Kernel>;
using NeighborSearch = CGAL::Orthogonal_k_neighbor_search<SearchTraits>;

}  // namespace

absl::StatusOr<std::vector<LabelDice>> DiceScores(const volume::LabelImage& result,
                                                  const volume::LabelImage& reference) {
  if (!result.frame.SameGrid(reference.frame) || result.voxels.size() != reference.voxels.size()) {
    return absl::InvalidArgumentError("result and reference are not on the same grid");
  }
  std::map<int32_t, LabelDice> by_label;
  for (size_t i = 0; i < result.voxels.size(); ++i) {
    const int32_t a = result.voxels[i], b = reference.voxels[i];
    if (a > 0) ++by_label[a].voxels_result;
    if (b > 0) ++by_label[b].voxels_reference;
    if (a > 0 && a == b) by_label[a].dice += 1;  // Intersection count, for now.
  }
  std::vector<LabelDice> out;
  for (auto& [label, d] : by_label) {
    d.label = label;
    d.dice = 2 * d.dice / static_cast<double>(d.voxels_result + d.voxels_reference);
    out.push_back(d);
  }
  return out;
}

absl::StatusOr<double> HausdorffDistance(const InterfaceMesh& mesh, int32_t label,
                                         const volume::LabelImage& reference) {
  std::vector<Triangle> triangles;
  for (size_t t = 0; t < mesh.num_triangles(); ++t) {
    if (mesh.triangle_labels[t][0] != label && mesh.triangle_labels[t][1] != label) continue;
    const auto& tri = mesh.triangles[t];
    triangles.emplace_back(internal::ToPoint(mesh.positions[tri[0]]),
                           internal::ToPoint(mesh.positions[tri[1]]),
                           internal::ToPoint(mesh.positions[tri[2]]));
  }
  std::vector<Point> boundary;
  const volume::ImageFrame& f = reference.frame;
  for (int k = 0; k < f.size[2]; ++k) {
    for (int j = 0; j < f.size[1]; ++j) {
      for (int i = 0; i < f.size[0]; ++i) {
        const bool in = reference.At(i, j, k) == label;
        const int next[3][3] = {{i + 1, j, k}, {i, j + 1, k}, {i, j, k + 1}};
        for (const auto& q : next) {
          if (q[0] >= f.size[0] || q[1] >= f.size[1] || q[2] >= f.size[2]) continue;
          if ((reference.At(q[0], q[1], q[2]) == label) == in) continue;
          const volume::Point3 p =
              f.IndexToPhysical(0.5 * (i + q[0]), 0.5 * (j + q[1]), 0.5 * (k + q[2]));
          boundary.emplace_back(p[0], p[1], p[2]);
        }
      }
    }
  }
  if (triangles.empty()) {
    return absl::NotFoundError(absl::StrCat("label ", label, " has no surface in the mesh"));
  }
  if (boundary.empty()) {
    return absl::NotFoundError(absl::StrCat("label ", label, " has no boundary in the reference"));
  }
  Tree tree(triangles.begin(), triangles.end());
  tree.accelerate_distance_queries();
  double d = 0;
  for (const Point& p : boundary) d = std::max(d, std::sqrt(tree.squared_distance(p)));
  NeighborSearch::Tree points(boundary.begin(), boundary.end());
  for (const auto& t : triangles) {
    for (int v = 0; v < 3; ++v) {
      NeighborSearch search(points, t.vertex(v), 1);
      d = std::max(d, std::sqrt(search.begin()->second));
    }
  }
  return d;
}

}  // namespace ddm::engine

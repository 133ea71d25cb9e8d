// The interface mesh: the facets of the labelled Delaunay triangulation whose two cells carry
// different labels, as plain arrays. Velocity models read it; snapshots carry a copy.
#ifndef DDM_ENGINE_INTERFACE_MESH_H_
#define DDM_ENGINE_INTERFACE_MESH_H_

#include <array>
#include <cstdint>
#include <vector>

#include "ddm/engine/geometry.h"

namespace ddm::engine {

struct InterfaceMesh {
  // Stable vertex ids, kept across iterations (a merge keeps one id, a split makes a new one).
  std::vector<uint64_t> ids;
  // Vertex positions, mm; parallel to `ids`.
  std::vector<Vec3> positions;
  // Triangles as indices into `positions`. Each is oriented so that its normal (right-hand rule)
  // points into the region of its `front` label.
  std::vector<std::array<uint32_t, 3>> triangles;
  // (front, back) labels of each triangle, front < back; parallel to `triangles`.
  std::vector<std::array<int32_t, 2>> triangle_labels;

  size_t num_vertices() const { return positions.size(); }
  size_t num_triangles() const { return triangles.size(); }
};

}  // namespace ddm::engine

#endif  // DDM_ENGINE_INTERFACE_MESH_H_

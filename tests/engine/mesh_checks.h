// Geometric checks on interface meshes shared by the engine tests: watertightness, signed
// volumes by the divergence theorem, edge-length statistics.
#ifndef DDM_TESTS_ENGINE_MESH_CHECKS_H_
#define DDM_TESTS_ENGINE_MESH_CHECKS_H_

#include <algorithm>
#include <cstdint>
#include <map>
#include <vector>

#include "ddm/engine/interface_mesh.h"
#include "ddm/engine/model_options.h"
#include "ddm/engine/snapshot.h"
#include "gtest/gtest.h"

namespace ddm::engine::testing {

// The triangles of `mesh` that bound `label`, oriented outwards of it.
inline std::vector<std::array<uint32_t, 3>> BoundaryOf(const InterfaceMesh& mesh, int32_t label) {
  std::vector<std::array<uint32_t, 3>> out;
  for (size_t t = 0; t < mesh.num_triangles(); ++t) {
    const auto& tri = mesh.triangles[t];
    // The normal points into the front label: outwards of the back label.
    if (mesh.triangle_labels[t][1] == label) out.push_back(tri);
    if (mesh.triangle_labels[t][0] == label) out.push_back({tri[0], tri[2], tri[1]});
  }
  return out;
}

// Volume enclosed by oriented triangles (divergence theorem), mm³.
inline double EnclosedVolume(const InterfaceMesh& mesh,
                             const std::vector<std::array<uint32_t, 3>>& tris) {
  double v = 0;
  for (const auto& t : tris) {
    v += Dot(mesh.positions[t[0]], Cross(mesh.positions[t[1]], mesh.positions[t[2]])) / 6.0;
  }
  return v;
}

// Every directed edge of a closed, consistently oriented surface is matched by its reverse:
// the number of unmatched directed edges (0 for a watertight, oriented surface).
inline int64_t UnmatchedEdges(const std::vector<std::array<uint32_t, 3>>& tris) {
  std::map<std::pair<uint32_t, uint32_t>, int> count;
  for (const auto& t : tris) {
    for (int k = 0; k < 3; ++k) {
      const uint32_t a = t[k], b = t[(k + 1) % 3];
      if (a < b) {
        ++count[{a, b}];
      } else {
        --count[{b, a}];
      }
    }
  }
  int64_t unmatched = 0;
  for (const auto& [e, c] : count) unmatched += c < 0 ? -c : c;
  return unmatched;
}

// Number of edges of `tris` used by a number of triangles other than two.
inline int64_t NonManifoldEdges(const std::vector<std::array<uint32_t, 3>>& tris) {
  std::map<std::pair<uint32_t, uint32_t>, int> count;
  for (const auto& t : tris) {
    for (int k = 0; k < 3; ++k) {
      uint32_t a = t[k], b = t[(k + 1) % 3];
      if (a > b) std::swap(a, b);
      ++count[{a, b}];
    }
  }
  int64_t bad = 0;
  for (const auto& [e, c] : count) bad += c != 2;
  return bad;
}

// Lengths of the unique edges of the mesh's triangles.
inline std::vector<double> EdgeLengths(const InterfaceMesh& mesh) {
  std::vector<std::pair<uint32_t, uint32_t>> edges;
  for (const auto& t : mesh.triangles) {
    for (int k = 0; k < 3; ++k) {
      uint32_t a = t[k], b = t[(k + 1) % 3];
      if (a > b) std::swap(a, b);
      edges.push_back({a, b});
    }
  }
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  std::vector<double> lengths;
  for (const auto& [a, b] : edges) lengths.push_back(Norm(mesh.positions[a] - mesh.positions[b]));
  return lengths;
}

// Options on the unit cube with target edge length h.
inline ModelOptions UnitCube(double h) {
  ModelOptions options;
  options.domain = {{0, 0, 0}, {1, 1, 1}};
  options.edge_length = h;
  return options;
}

// Every label's boundary is closed and consistently oriented and encloses the label's volume.
inline void ExpectWatertight(const Snapshot& s) {
  for (const LabelStats& l : s.labels) {
    const auto tris = BoundaryOf(s.mesh, l.label);
    EXPECT_EQ(UnmatchedEdges(tris), 0) << "label " << l.label;
    EXPECT_NEAR(EnclosedVolume(s.mesh, tris), l.volume, 1e-9) << "label " << l.label;
  }
}

}  // namespace ddm::engine::testing

#endif  // DDM_TESTS_ENGINE_MESH_CHECKS_H_

// Vertex-clustering decimation of an interface mesh for lighter snapshots: vertices in the same
// cell of a uniform grid merge into their mean (keeping the cluster's first id); triangles that
// collapse are dropped. Plain code on the mesh (no CGAL); the server uses it for snapshots.
#ifndef DDM_ENGINE_MESH_DECIMATION_H_
#define DDM_ENGINE_MESH_DECIMATION_H_

#include "ddm/engine/interface_mesh.h"

namespace ddm::engine {

// `cell` in mm, > 0.
InterfaceMesh DecimateByClustering(const InterfaceMesh& mesh, double cell);

}  // namespace ddm::engine

#endif  // DDM_ENGINE_MESH_DECIMATION_H_

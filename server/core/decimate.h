// Vertex-clustering decimation of an interface mesh for lighter snapshots: vertices in the same
// cell of a uniform grid merge into their mean (keeping the cluster's first id); triangles that
// collapse are dropped.
#ifndef DDM_SERVER_CORE_DECIMATE_H_
#define DDM_SERVER_CORE_DECIMATE_H_

#include "ddm/engine/interface_mesh.h"

namespace ddm::server {

// `cell` in mm, > 0.
engine::InterfaceMesh DecimateByClustering(const engine::InterfaceMesh& mesh, double cell);

}  // namespace ddm::server

#endif  // DDM_SERVER_CORE_DECIMATE_H_

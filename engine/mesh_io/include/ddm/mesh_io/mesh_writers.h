// Writers of interface meshes in the formats people open them with: VTK XML PolyData (.vtp) and
// ParaView time series (.pvd) for ParaView and 3D Slicer, and STL / PLY / OBJ for everything
// else. Plain code on engine::InterfaceMesh (no CGAL), shared by the engine tools and the client.
// Every file is written to a temp name and renamed: a failure never leaves half a file.
#ifndef DDM_MESH_IO_MESH_WRITERS_H_
#define DDM_MESH_IO_MESH_WRITERS_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "ddm/engine/interface_mesh.h"

namespace ddm::mesh_io {

using engine::InterfaceMesh;

// Writes `mesh` to `path` as VTK XML PolyData: points (mm), triangles, the point array
// "vertex_id" and the cell arrays "front_label" and "back_label", in binary (base64) arrays.
absl::Status WriteVtp(const std::string& path, const InterfaceMesh& mesh);

// One entry of a ParaView collection: a dataset file (relative to the .pvd) at a time.
struct PvdEntry {
  double time = 0.0;  // Model time (or iteration) of the dataset.
  std::string file;   // Path relative to the .pvd file.
};

// Writes a ParaView .pvd collection listing `entries` as a time series.
absl::Status WritePvd(const std::string& path, const std::vector<PvdEntry>& entries);

// Binary STL of the boundary of material `label` (> 0): the triangles with `label` on one side,
// oriented with their normals pointing out of it.
absl::Status WriteStl(const std::string& path, const InterfaceMesh& mesh, int32_t label);

// Binary little-endian PLY: vertices (float32 x y z, uint64-as-two-uint32 not needed: a uint32
// "vertex_id" low word and "vertex_id_high" high word), faces with "front_label"/"back_label".
absl::Status WritePly(const std::string& path, const InterfaceMesh& mesh);

// Wavefront OBJ with one group per label pair ("g labels_<front>_<back>").
absl::Status WriteObj(const std::string& path, const InterfaceMesh& mesh);

// The materials (labels > 0) that appear on the mesh, ascending.
std::vector<int32_t> MeshLabels(const InterfaceMesh& mesh);

}  // namespace ddm::mesh_io

#endif  // DDM_MESH_IO_MESH_WRITERS_H_

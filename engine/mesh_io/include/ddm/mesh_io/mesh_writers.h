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

// The patient coordinate system a file's positions are in (meshes are LPS mm in the engine:
// ITK's and DICOM's physical space). RAS negates x and y (what 3D Slicer shows); the files say
// which (VTP: a "SPACE" string in the field data; STL, PLY, OBJ: "SPACE=LPS" in a header or
// comment — 3D Slicer's convention).
enum class MeshSpace { kLps, kRas };
const char* MeshSpaceName(MeshSpace space);

// How VTK XML files' arrays are stored: appended raw and compressed (VTK's
// vtkLZMADataCompressor, read by VTK 8.1 / ParaView 5.5 / 3D Slicer 4.10 and later, or its
// vtkZLibDataCompressor), or inline base64 uncompressed (any VTK XML reader).
enum class VtkCompression { kNone, kZlib, kLzma };

struct MeshWriteOptions {
  MeshSpace space = MeshSpace::kLps;  // Coordinate system of the written positions.
  // VTP arrays. LZMA: 22 % smaller than zlib on meshes (positions barely compress, indices and
  // ids do), about 3× zlib's time to write.
  VtkCompression compression = VtkCompression::kLzma;
};

// Writes `mesh` to `path` as VTK XML PolyData: points (mm), triangles, the point array
// "vertex_id" and the cell arrays "front_label" and "back_label", exact binary arrays.
absl::Status WriteVtp(const std::string& path, const InterfaceMesh& mesh,
                      const MeshWriteOptions& options = {});

// One entry of a ParaView collection: a dataset file (relative to the .pvd) at a time.
struct PvdEntry {
  double time = 0.0;  // Model time (or iteration) of the dataset.
  std::string file;   // Path relative to the .pvd file.
};

// Writes a ParaView .pvd collection listing `entries` as a time series.
absl::Status WritePvd(const std::string& path, const std::vector<PvdEntry>& entries);

// Binary STL of the boundary of material `label` (> 0): the triangles with `label` on one side,
// oriented with their normals pointing out of it.
absl::Status WriteStl(const std::string& path, const InterfaceMesh& mesh, int32_t label,
                      const MeshWriteOptions& options = {});

// Binary little-endian PLY: vertices (float32 x y z, uint64-as-two-uint32 not needed: a uint32
// "vertex_id" low word and "vertex_id_high" high word), faces with "front_label"/"back_label".
absl::Status WritePly(const std::string& path, const InterfaceMesh& mesh,
                      const MeshWriteOptions& options = {});

// Wavefront OBJ with one group per label pair ("g labels_<front>_<back>").
absl::Status WriteObj(const std::string& path, const InterfaceMesh& mesh,
                      const MeshWriteOptions& options = {});

// The materials (labels > 0) that appear on the mesh, ascending.
std::vector<int32_t> MeshLabels(const InterfaceMesh& mesh);

}  // namespace ddm::mesh_io

#endif  // DDM_MESH_IO_MESH_WRITERS_H_

// Writers of interface meshes as VTK XML PolyData (.vtp) and ParaView time series (.pvd), the
// formats ParaView and 3D Slicer open directly.
#ifndef DDM_ENGINE_VTK_WRITER_H_
#define DDM_ENGINE_VTK_WRITER_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "ddm/engine/interface_mesh.h"

namespace ddm::engine {

// Writes `mesh` to `path` as VTK XML PolyData: points (mm), triangles, the point array
// "vertex_id" and the cell arrays "front_label" and "back_label".
absl::Status WriteVtp(const std::string& path, const InterfaceMesh& mesh);

// One entry of a ParaView collection: a dataset file (relative to the .pvd) at a time.
struct PvdEntry {
  double time = 0.0;  // Model time of the dataset.
  std::string file;   // Path relative to the .pvd file.
};

// Writes a ParaView .pvd collection listing `entries` as a time series.
absl::Status WritePvd(const std::string& path, const std::vector<PvdEntry>& entries);

}  // namespace ddm::engine

#endif  // DDM_ENGINE_VTK_WRITER_H_

// Files that put the meshes on the anatomy in ParaView: images as VTK XML ImageData (.vti, with
// their origin, spacing and direction, in LPS or RAS like the meshes) and a ParaView state
// (.pvsm) that opens the mesh series, the final mesh and the volume together.
#ifndef DDM_MESH_IO_PARAVIEW_FILES_H_
#define DDM_MESH_IO_PARAVIEW_FILES_H_

#include <array>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "ddm/mesh_io/mesh_writers.h"
#include "ddm/volume/image.h"

namespace ddm::mesh_io {

// `image` as a .vti: its voxels as the point array `name` (exactly: whole numbers as UInt8 or
// Int16 when they fit, else Float32; labels UInt8 or Int32), zlib-compressed, and its grid in
// `space` (RAS: the origin's and the direction's x and y negated); a "SPACE" field-data string
// says which.
absl::Status WriteVti(const std::string& path, const volume::Volume& image, const std::string& name,
                      MeshSpace space = MeshSpace::kLps);
absl::Status WriteVti(const std::string& path, const volume::LabelImage& image,
                      const std::string& name, MeshSpace space = MeshSpace::kLps);

// What a ParaView state shows, by file name relative to the state's directory ("": none).
struct ParaViewScene {
  std::string series;                         // A .pvd of meshes (played over time).
  std::string final_mesh;                     // A .vtp (shown when there is no series).
  std::string volume;                         // A .vti of intensities: three orthogonal slices.
  std::string labels;                         // A .vti of labels: not shown, loaded for the user.
  double intensity_lo = 0, intensity_hi = 1;  // The volume's colour window.
  std::array<double, 3> centre = {0, 0, 0};   // The slices' common point, in the files' space.
  double extent = 100;                        // The data's diagonal, mm (the camera's distance).
  MeshSpace space = MeshSpace::kLps;          // The files' (the camera looks from the front left).
  int num_labels = 1;                         // The meshes are coloured by back_label 0..this.
  // Colours of labels 1, 2, ... (those given; the rest: volume::DefaultColour).
  std::vector<std::array<uint8_t, 3>> colours;
};

// A ParaView state file (.pvsm, for ParaView 5.10 and later) at `path` opening `scene`'s files
// with absolute paths (the directory of `path` made absolute): the meshes as surfaces coloured
// by label, the volume's mid slices in grey, the camera on the data.
absl::Status WriteParaViewState(const std::string& path, const ParaViewScene& scene);

}  // namespace ddm::mesh_io

#endif  // DDM_MESH_IO_PARAVIEW_FILES_H_

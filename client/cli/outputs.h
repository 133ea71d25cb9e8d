// The files `ddm segment`, `ddm watch` and `ddm result` leave in --out: the mesh series
// (mesh/iter_NNNNN.vtp every k-th iteration and the last, + evolution.pvd for ParaView),
// final.vtp (+ STL/PLY/OBJ on request; meshes in LPS or RAS, saying which),
// labels.nii.gz on the input's grid with ITK-SNAP and 3D Slicer label tables beside it, slice
// overlays (PNG), labels.seg.dcm (DICOM SEG, for a DICOM series) and summary.json. Every file is
// written under a temp name and renamed.
#ifndef DDM_CLIENT_CLI_OUTPUTS_H_
#define DDM_CLIENT_CLI_OUTPUTS_H_

#include <chrono>
#include <future>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "ddm/client/client.h"
#include "ddm/engine/interface_mesh.h"
#include "ddm/mesh_io/mesh_writers.h"
#include "ddm/v1/segmentation.pb.h"
#include "ddm/volume/image.h"
#include "ddm/volume/overlay.h"
#include "dicom_seg.h"
#include "seeds.h"

namespace ddm::client {

struct OutputOptions {
  std::string dir;                        // Created if missing.
  std::vector<std::string> mesh_formats;  // Extra formats of the final mesh: stl, ply, obj.
  std::vector<LabelInfo> labels;          // Names and colours (labels without one get defaults).
  bool series = true;                     // Write the received snapshots' meshes (a series).
  // The series keeps snapshots at least this many iterations apart, and the last one (>= 1).
  int series_every = 10;
  mesh_io::MeshSpace space = mesh_io::MeshSpace::kLps;  // Of every mesh written.
  // Seed balls to draw on the overlays (LPS mm).
  std::vector<volume::SeedMark> seeds;
  // scene.pvsm (ParaView opens the meshes, with the volume's slices when it is written).
  bool paraview = true;
  // With the input volume and paraview: volume.vti (ParaView reads no NIfTI) when the volume
  // has at most this many voxels (0: never; a noisy float volume does not compress, and its
  // copy would be most of the output). labels.vti is written with paraview in any case.
  int64_t volume_copy_max_voxels = 0;
  // With a value (--dicom_seg and a DICOM series as the volume): labels.seg.dcm, a DICOM SEG of
  // the result referencing this series' images.
  std::optional<DicomSource> dicom_source;
};

// What summary.json records beyond the final snapshot.
struct RunInfo {
  std::string server;
  std::string session_id;
  std::string volume;       // The input file.
  double wall_seconds = 0;  // Client-side wall time of the run before Finish(), s.
  // When set: wall_seconds is instead the time from it to the summary's writing (the last file).
  std::optional<std::chrono::steady_clock::time_point> started;
  // Optional ground truth on the result's grid: summary.json then has per-label Dice.
  const volume::LabelImage* truth = nullptr;
  // With `started`: the client's phases as they ended (name, time), in order; summary.json
  // gives each one's duration from the previous (the first from `started`) and "write" from
  // the last to the summary.
  std::vector<std::pair<std::string, std::chrono::steady_clock::time_point>> phases;
};

// Where a label image's labels (> 0) are: their centroid and the box of their voxels, LPS mm
// (the volume's centre and box without labels), and the largest label.
struct LabelExtent {
  volume::Point3 centroid = {0, 0, 0}, lo = {0, 0, 0}, hi = {0, 0, 0};
  int32_t max_label = 0;
};
LabelExtent ExtentOf(const volume::LabelImage& labels);

// Dice coefficient of each label > 0 present in `a` or `b` (same grid), ascending by label.
std::vector<std::pair<int32_t, double>> Dice(const volume::LabelImage& a,
                                             const volume::LabelImage& b);

engine::InterfaceMesh MeshFromProto(const ddm::v1::Mesh& mesh);

// Whether the outputs can be written, without creating anything: known mesh formats, and a
// directory that is one we may write in or whose nearest existing ancestor is. InvalidArgument
// naming the flag otherwise.
absl::Status CheckOutputs(const OutputOptions& options);

class OutputWriter {
 public:
  // InvalidArgument when a mesh format is unknown or the directory cannot be made.
  static absl::StatusOr<std::unique_ptr<OutputWriter>> Create(OutputOptions options);
  // Writes the snapshot's mesh into the series (if it has one and its iteration is one of every
  // series_every-th) and rewrites evolution.pvd.
  absl::Status AddSnapshot(const ddm::v1::Snapshot& snapshot);
  // final.vtp (+ formats), labels.nii.gz and its label tables, overlays (when `input` is given:
  // the volume on the result's grid), summary.json. Returns the files written.
  // The Dice of each label against RunInfo::truth (computed beside the writing), after Finish.
  const std::vector<std::pair<int32_t, double>>& dice() const { return dice_; }
  absl::StatusOr<std::vector<std::string>> Finish(const Result& result, const volume::Volume* input,
                                                  const RunInfo& info);
  // Starts writing volume.vti (options' paraview and volume_copy_max_voxels permitting) on a
  // thread of its own, from `input` (the volume on the result's grid, alive until Finish());
  // Finish() does it otherwise.
  void StartVolumeCopy(const volume::Volume* input);
  // Removes what AddSnapshot() and StartVolumeCopy() wrote (the series, evolution.pvd,
  // volume.vti), and the directories
  // Create() made if nothing else is in them: a run that stops before its results leaves
  // nothing behind.
  void Discard();

 private:
  explicit OutputWriter(OutputOptions options) : options_(std::move(options)) {}
  std::string Path(const std::string& name) const;
  // Writes mesh/iter_NNNNN.vtp and rewrites evolution.pvd.
  absl::Status AddToSeries(int64_t iteration, const engine::InterfaceMesh& mesh);
  std::string NameOf(int32_t label) const;
  std::array<uint8_t, 3> ColourOf(int32_t label) const;
  // Finish()'s volume.vti, labels.vti and scene.pvsm (their names into `files`).
  // `input` may be null (no volume copy).
  absl::Status WriteParaView(const Result& result, const volume::Volume* input,
                             std::vector<std::string>* files);
  // Finish()'s label tables and overlays (their names into overlay_files_), then its summary.
  absl::Status WriteTablesAndOverlays(const Result& result, const volume::Volume* input);
  absl::StatusOr<std::vector<std::string>> WriteSummary(const Result& result, const RunInfo& info,
                                                        std::vector<std::string> files);

  OutputOptions options_;
  std::vector<std::string> overlay_files_;        // WriteTablesAndOverlays()'s files, in order.
  std::vector<std::pair<int32_t, double>> dice_;  // Finish()'s, against the truth.
  std::vector<mesh_io::PvdEntry> series_;
  std::vector<std::string> created_dirs_;  // Create()'s, innermost first.
  std::future<absl::Status> volume_copy_;  // StartVolumeCopy()'s.
  LabelExtent extent_;  // Finish()'s (the overlays' and the state's slices go through it).
};

}  // namespace ddm::client

#endif  // DDM_CLIENT_CLI_OUTPUTS_H_

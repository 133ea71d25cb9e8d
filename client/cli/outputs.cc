// OutputWriter: meshes, label image, label tables, overlays and the run summary.
#include "outputs.h"

#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <future>
#include <limits>
#include <map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "ddm/client/names.h"
#include "ddm/mesh_io/paraview_files.h"
#include "ddm/volume/overlay.h"
#include "ddm/volume/volume_io.h"

#ifndef DDM_VERSION
#define DDM_VERSION "unknown"
#endif

namespace ddm::client {
namespace {

absl::Status WriteText(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    out << text;
    if (!out) return absl::InternalError(absl::StrCat("cannot write ", tmp));
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return absl::InternalError(absl::StrCat("cannot rename ", tmp, " to ", path));
  }
  return absl::OkStatus();
}

}  // namespace

LabelExtent ExtentOf(const volume::LabelImage& labels) {
  const volume::ImageFrame& f = labels.frame;
  double sum[3] = {0, 0, 0};
  size_t count = 0;
  int lo[3] = {f.size[0], f.size[1], f.size[2]}, hi[3] = {-1, -1, -1};
  LabelExtent e;
  for (int k = 0; k < f.size[2]; ++k) {
    for (int j = 0; j < f.size[1]; ++j) {
      for (int i = 0; i < f.size[0]; ++i) {
        const int32_t l = labels.At(i, j, k);
        if (l <= 0) continue;
        e.max_label = std::max(e.max_label, l);
        const int idx[3] = {i, j, k};
        for (int a = 0; a < 3; ++a) {
          sum[a] += idx[a];
          lo[a] = std::min(lo[a], idx[a]);
          hi[a] = std::max(hi[a], idx[a]);
        }
        ++count;
      }
    }
  }
  if (count == 0) {
    for (int a = 0; a < 3; ++a) {
      lo[a] = 0;
      hi[a] = f.size[a] - 1;
      sum[a] = 0.5 * (f.size[a] - 1);
    }
    count = 1;
  }
  e.centroid = f.IndexToPhysical(sum[0] / count, sum[1] / count, sum[2] / count);
  // The box of the index box's corners in physical space.
  for (int a = 0; a < 3; ++a) {
    e.lo[a] = std::numeric_limits<double>::max();
    e.hi[a] = std::numeric_limits<double>::lowest();
  }
  for (int corner = 0; corner < 8; ++corner) {
    const volume::Point3 p = f.IndexToPhysical(
        (corner & 1) ? hi[0] : lo[0], (corner & 2) ? hi[1] : lo[1], (corner & 4) ? hi[2] : lo[2]);
    for (int a = 0; a < 3; ++a) {
      e.lo[a] = std::min(e.lo[a], p[a]);
      e.hi[a] = std::max(e.hi[a], p[a]);
    }
  }
  return e;
}

engine::InterfaceMesh MeshFromProto(const ddm::v1::Mesh& m) {
  engine::InterfaceMesh out;
  out.ids.assign(m.ids().begin(), m.ids().end());
  out.positions.resize(m.ids_size());
  for (int i = 0; i < m.ids_size() && 3 * i + 2 < m.positions_size(); ++i) {
    out.positions[i] = {m.positions(3 * i), m.positions(3 * i + 1), m.positions(3 * i + 2)};
  }
  const int n = std::min(m.triangles_size() / 3, m.triangle_labels_size() / 2);
  out.triangles.resize(n);
  out.triangle_labels.resize(n);
  for (int t = 0; t < n; ++t) {
    out.triangles[t] = {m.triangles(3 * t), m.triangles(3 * t + 1), m.triangles(3 * t + 2)};
    out.triangle_labels[t] = {m.triangle_labels(2 * t), m.triangle_labels(2 * t + 1)};
  }
  return out;
}

std::vector<std::pair<int32_t, double>> Dice(const volume::LabelImage& a,
                                             const volume::LabelImage& b) {
  // |A|, |B|, |A ∩ B| per label: in an array for the usual small labels, a map beyond.
  constexpr int32_t kDirect = 1 << 16;
  std::vector<std::array<int64_t, 3>> direct;
  std::map<int32_t, std::array<int64_t, 3>> other;
  auto count = [&](int32_t l) -> std::array<int64_t, 3>& {
    if (l < kDirect) {
      if (static_cast<size_t>(l) >= direct.size()) direct.resize(l + 1, {0, 0, 0});
      return direct[l];
    }
    return other[l];
  };
  for (size_t i = 0; i < a.voxels.size() && i < b.voxels.size(); ++i) {
    const int32_t x = a.voxels[i], y = b.voxels[i];
    if (x > 0) ++count(x)[x == y ? 2 : 0];
    if (y > 0) ++count(y)[1];
  }
  std::vector<std::pair<int32_t, double>> out;
  auto add = [&](int32_t l, const std::array<int64_t, 3>& c) {
    const int64_t a_count = c[0] + c[2];  // [0] counts A's voxels outside B's label.
    if (a_count + c[1] > 0) out.push_back({l, 2.0 * c[2] / (a_count + c[1])});
  };
  for (size_t l = 1; l < direct.size(); ++l) add(static_cast<int32_t>(l), direct[l]);
  for (const auto& [l, c] : other) add(l, c);
  return out;
}

absl::Status CheckOutputs(const OutputOptions& options) {
  for (const std::string& f : options.mesh_formats) {
    if (f != "stl" && f != "ply" && f != "obj") {
      return absl::InvalidArgumentError(
          absl::StrCat("--mesh_format ", f, ": expected stl, ply or obj"));
    }
  }
  namespace fs = std::filesystem;
  const std::string& dir = options.dir;
  std::error_code ec;
  fs::path p = fs::absolute(dir, ec);
  if (ec) return absl::InvalidArgumentError(absl::StrCat("--out ", dir, ": ", ec.message()));
  while (!fs::exists(p, ec)) {
    if (!p.has_parent_path() || p.parent_path() == p) break;
    p = p.parent_path();
  }
  if (!fs::is_directory(p, ec)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--out ", dir, ": ", p.string(), " is not a directory"));
  }
  if (access(p.c_str(), W_OK | X_OK) != 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--out ", dir, ": ", p.string(), " is not writable (", std::strerror(errno), ")"));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<OutputWriter>> OutputWriter::Create(OutputOptions options) {
  if (auto st = CheckOutputs(options); !st.ok()) return st;
  std::error_code ec;
  std::vector<std::string> created;
  const std::filesystem::path inner = options.series ? std::filesystem::path(options.dir) / "mesh"
                                                     : std::filesystem::path(options.dir);
  for (std::filesystem::path p = inner; !p.empty() && !std::filesystem::exists(p, ec);
       p = p.parent_path()) {
    created.push_back(p.string());
  }
  std::filesystem::create_directories(inner, ec);
  if (ec) {
    return absl::InvalidArgumentError(
        absl::StrCat("--out ", options.dir, ": cannot create it (", ec.message(), ")"));
  }
  auto writer = std::unique_ptr<OutputWriter>(new OutputWriter(std::move(options)));
  writer->created_dirs_ = std::move(created);
  return writer;
}

void OutputWriter::Discard() {
  std::error_code ec;
  if (volume_copy_.valid()) {  // Only what this run wrote (a reused --out keeps the rest).
    volume_copy_.wait();
    std::filesystem::remove(Path("volume.vti"), ec);
  }
  if (!series_.empty()) std::filesystem::remove(Path("evolution.pvd"), ec);
  for (const mesh_io::PvdEntry& e : series_) std::filesystem::remove(Path(e.file), ec);
  series_.clear();
  for (const std::string& d : created_dirs_) std::filesystem::remove(d, ec);  // If empty.
}

std::string OutputWriter::Path(const std::string& name) const {
  return (std::filesystem::path(options_.dir) / name).string();
}

std::string OutputWriter::NameOf(int32_t label) const {
  for (const LabelInfo& l : options_.labels) {
    if (l.label == label) return l.name;
  }
  return absl::StrCat("label ", label);
}

std::array<uint8_t, 3> OutputWriter::ColourOf(int32_t label) const {
  for (const LabelInfo& l : options_.labels) {
    if (l.label == label && l.has_colour) return l.rgb;
  }
  return volume::DefaultColour(label);
}

absl::Status OutputWriter::AddSnapshot(const ddm::v1::Snapshot& s) {
  if (!options_.series || s.mesh().ids_size() == 0) return absl::OkStatus();
  // At least series_every iterations after the last one kept (not multiples of it: a stream
  // with --every, or one that skipped snapshots for a slow client, would keep few or none).
  if (!series_.empty() && s.iteration() < static_cast<int64_t>(series_.back().time) +
                                              std::max(1, options_.series_every)) {
    return absl::OkStatus();
  }
  return AddToSeries(s.iteration(), MeshFromProto(s.mesh()));
}

absl::Status OutputWriter::AddToSeries(int64_t iteration, const engine::InterfaceMesh& mesh) {
  const std::string name = absl::StrFormat("mesh/iter_%05d.vtp", iteration);
  if (auto st = mesh_io::WriteVtp(Path(name), mesh, {options_.space}); !st.ok()) return st;
  if (series_.empty() || series_.back().file != name) {
    series_.push_back({static_cast<double>(iteration), name});
  }
  return mesh_io::WritePvd(Path("evolution.pvd"), series_);
}

absl::StatusOr<std::vector<std::string>> OutputWriter::Finish(const Result& result,
                                                              const volume::Volume* input,
                                                              const RunInfo& info) {
  std::vector<std::string> files;
  const engine::InterfaceMesh mesh = MeshFromProto(result.snapshot.mesh());
  // The series ends with the result, whatever k.
  if (options_.series && mesh.num_vertices() > 0 &&
      (series_.empty() ||
       series_.back().time != static_cast<double>(result.snapshot.iteration()))) {
    if (auto st = AddToSeries(result.snapshot.iteration(), mesh); !st.ok()) return st;
  }
  if (!series_.empty()) files.push_back("evolution.pvd");
  // Dice against the truth, beside the writing (a pass over both label images).
  std::future<std::vector<std::pair<int32_t, double>>> dice;
  if (info.truth != nullptr && info.truth->frame.size == result.labels.frame.size) {
    dice = std::async(std::launch::async, [&] { return Dice(result.labels, *info.truth); });
  }
  extent_ = ExtentOf(result.labels);
  // The meshes and the label image (its compression) are written on threads of their own while
  // this one writes the tables and the overlays; errors are reported in the files' order.
  std::vector<std::string> mesh_files;
  auto meshes = std::async(std::launch::async, [&]() -> absl::Status {
    const mesh_io::MeshWriteOptions mo{options_.space};
    if (auto st = mesh_io::WriteVtp(Path("final.vtp"), mesh, mo); !st.ok()) return st;
    mesh_files.push_back("final.vtp");
    for (const std::string& f : options_.mesh_formats) {
      if (f == "ply") {
        if (auto st = mesh_io::WritePly(Path("final.ply"), mesh, mo); !st.ok()) return st;
        mesh_files.push_back("final.ply");
      } else if (f == "obj") {
        if (auto st = mesh_io::WriteObj(Path("final.obj"), mesh, mo); !st.ok()) return st;
        mesh_files.push_back("final.obj");
      } else {
        for (const int32_t l : mesh_io::MeshLabels(mesh)) {
          const std::string name = absl::StrCat("final_label_", l, ".stl");
          if (auto st = mesh_io::WriteStl(Path(name), mesh, l, mo); !st.ok()) return st;
          mesh_files.push_back(name);
        }
      }
    }
    return absl::OkStatus();
  });
  auto label_image = std::async(std::launch::async, [&] {
    return volume::WriteLabelImage(Path("labels.nii.gz"), result.labels);
  });
  std::future<absl::StatusOr<DicomSegInfo>> dicom_seg;
  if (options_.dicom_source) {
    std::vector<DicomSegment> segments;
    for (const auto& l : result.snapshot.labels()) {
      if (l.label() > 0) segments.push_back({l.label(), NameOf(l.label()), ColourOf(l.label())});
    }
    dicom_seg = std::async(std::launch::async, [this, &result, segments] {
      DicomSegOptions o;
      o.software_version = DDM_VERSION;
      return WriteDicomSeg(*options_.dicom_source, result.labels, segments, Path("labels.seg.dcm"),
                           o);
    });
  }
  std::vector<std::string> paraview_files;
  auto paraview = std::async(std::launch::async, [&]() -> absl::Status {
    if (!options_.paraview) return absl::OkStatus();
    const bool copy = input != nullptr && input->frame.SameGrid(result.labels.frame) &&
                      static_cast<int64_t>(input->voxels.size()) <= options_.volume_copy_max_voxels;
    if (!copy && volume_copy_.valid()) {  // Started, but not the result's grid after all.
      volume_copy_.wait();
      std::error_code ec;
      std::filesystem::remove(Path("volume.vti"), ec);
    }
    return WriteParaView(result, copy ? input : nullptr, &paraview_files);
  });
  absl::Status tables_and_overlays = WriteTablesAndOverlays(result, input);
  absl::Status meshes_status = meshes.get();
  absl::Status paraview_status = paraview.get();
  if (!meshes_status.ok()) {
    label_image.wait();
    return meshes_status;
  }
  files.insert(files.end(), mesh_files.begin(), mesh_files.end());
  if (auto st = label_image.get(); !st.ok()) return st;
  files.push_back("labels.nii.gz");
  // A SEG that cannot be written fails the command once the rest, summary.json too, is.
  absl::Status dicom_seg_status;
  if (dicom_seg.valid()) {
    if (auto st = dicom_seg.get(); st.ok()) {
      files.push_back("labels.seg.dcm");
    } else {
      dicom_seg_status = st.status();
    }
  }
  if (!paraview_status.ok()) return paraview_status;
  files.insert(files.end(), paraview_files.begin(), paraview_files.end());
  if (!tables_and_overlays.ok()) return tables_and_overlays;
  files.insert(files.end(), overlay_files_.begin(), overlay_files_.end());
  if (dice.valid()) dice_ = dice.get();
  auto written = WriteSummary(result, info, std::move(files));
  if (written.ok() && !dicom_seg_status.ok()) return dicom_seg_status;
  return written;
}

void OutputWriter::StartVolumeCopy(const volume::Volume* input) {
  if (volume_copy_.valid() || input == nullptr || !options_.paraview ||
      static_cast<int64_t>(input->voxels.size()) > options_.volume_copy_max_voxels) {
    return;
  }
  auto write = [this, input] {
    return mesh_io::WriteVti(Path("volume.vti"), *input, "intensity", options_.space);
  };
  try {
    volume_copy_ = std::async(std::launch::async, write);
  } catch (const std::system_error&) {  // No thread: now.
    std::promise<absl::Status> done;
    done.set_value(write());
    volume_copy_ = done.get_future();
  }
}

absl::Status OutputWriter::WriteParaView(const Result& result, const volume::Volume* input,
                                         std::vector<std::string>* files) {
  const mesh_io::MeshSpace space = options_.space;
  mesh_io::ParaViewScene scene;
  scene.series = options_.series && !series_.empty() ? "evolution.pvd" : "";
  scene.final_mesh = "final.vtp";
  if (input != nullptr) {
    StartVolumeCopy(input);  // Usually long done: started when the voxels were read.
    if (auto st = volume_copy_.get(); !st.ok()) return st;
    files->push_back("volume.vti");
    scene.volume = "volume.vti";
  }
  // The labels always (a few kB compressed): the scene loads them for the user (not shown).
  if (auto st = mesh_io::WriteVti(Path("labels.vti"), result.labels, "label", space); !st.ok()) {
    return st;
  }
  files->push_back("labels.vti");
  scene.labels = "labels.vti";
  // The grey window: the 0.5th to 99.5th percentile of about a million voxels.
  std::vector<float> sample;
  const size_t n = input != nullptr ? input->voxels.size() : 0;
  const size_t stride = std::max<size_t>(1, n / (1 << 20));
  for (size_t i = 0; i < n; i += stride) sample.push_back(input->voxels[i]);
  if (!sample.empty()) {
    auto at = [&](double q) {
      const size_t k = static_cast<size_t>(q * (sample.size() - 1));
      std::nth_element(sample.begin(), sample.begin() + k, sample.end());
      return sample[k];
    };
    scene.intensity_lo = at(0.005);
    scene.intensity_hi = std::max(at(0.995), static_cast<float>(scene.intensity_lo + 1e-6));
  }
  // The slices through the labels' centroid (the volume's centre without labels).
  const volume::ImageFrame& f = result.labels.frame;
  const volume::Point3 c = extent_.centroid;
  int32_t max_label = extent_.max_label;
  const double sign = space == mesh_io::MeshSpace::kRas ? -1 : 1;
  scene.centre = {sign * c[0], sign * c[1], c[2]};
  scene.space = space;
  scene.extent =
      std::hypot(f.size[0] * f.spacing[0], f.size[1] * f.spacing[1], f.size[2] * f.spacing[2]);
  for (const auto& l : result.snapshot.labels()) max_label = std::max(max_label, l.label());
  scene.num_labels = std::max(1, max_label);
  for (int32_t l = 1; l <= scene.num_labels && l <= 256; ++l) scene.colours.push_back(ColourOf(l));
  if (auto st = mesh_io::WriteParaViewState(Path("scene.pvsm"), scene); !st.ok()) return st;
  files->push_back("scene.pvsm");
  return absl::OkStatus();
}

absl::Status OutputWriter::WriteTablesAndOverlays(const Result& result,
                                                  const volume::Volume* input) {
  overlay_files_.clear();
  std::vector<std::string>& files = overlay_files_;
  // Label tables: every label of the result plus the named ones.
  std::vector<int32_t> labels;
  for (const auto& l : result.snapshot.labels()) labels.push_back(l.label());
  for (const LabelInfo& l : options_.labels) {
    if (std::find(labels.begin(), labels.end(), l.label) == labels.end()) labels.push_back(l.label);
  }
  std::sort(labels.begin(), labels.end());
  std::string snap =
      "################################################\n"
      "# ITK-SnAP Label Description File (written by ddm)\n"
      "# IDX   -R-  -G-  -B-  -A--  VIS MSH  LABEL\n"
      "################################################\n"
      "    0     0    0    0        0  0  0    \"Clear Label\"\n";
  std::string slicer =
      "# 3D Slicer color table (written by ddm): label name R G B A\n0 background 0 0 0 0\n";
  for (const int32_t l : labels) {
    const auto c = ColourOf(l);
    // ITK-SNAP's names are quoted (a quote in one becomes an apostrophe, control characters
    // spaces); Slicer's are one word (whitespace becomes '_').
    std::string quoted = NameOf(l);
    for (char& ch : quoted) {
      if (ch == '"') ch = '\'';
      if (static_cast<unsigned char>(ch) < 0x20) ch = ' ';
    }
    absl::StrAppendFormat(&snap, "%5d %5d %4d %4d        1  1  1    \"%s\"\n", l, c[0], c[1], c[2],
                          quoted);
    std::string name = NameOf(l);
    for (char& ch : name) {
      if (static_cast<unsigned char>(ch) <= 0x20) ch = '_';
    }
    absl::StrAppendFormat(&slicer, "%d %s %d %d %d 255\n", l, name, c[0], c[1], c[2]);
  }
  if (auto st = WriteText(Path("labels_itksnap.txt"), snap); !st.ok()) return st;
  if (auto st = WriteText(Path("labels.ctbl"), slicer); !st.ok()) return st;
  files.push_back("labels_itksnap.txt");
  files.push_back("labels.ctbl");
  if (input != nullptr && input->frame.SameGrid(result.labels.frame)) {
    volume::OverlayOptions o;
    for (const int32_t l : labels) o.colours.push_back({l, ColourOf(l)});
    o.seeds = options_.seeds;
    // Patient planes through the labels' centroid (radiological convention), then a montage
    // of three slices per plane across the labels' box.
    for (const volume::PatientView view :
         {volume::PatientView::kSagittal, volume::PatientView::kCoronal,
          volume::PatientView::kAxial}) {
      const std::string name = absl::StrCat("overlay_", volume::PatientViewName(view), ".png");
      if (auto st =
              volume::WriteOverlayPng(Path(name), *input, result.labels, view, extent_.centroid, o);
          !st.ok()) {
        return st;
      }
      files.push_back(name);
    }
    if (auto st = volume::WriteMontagePng(Path("montage.png"), *input, result.labels,
                                          extent_.centroid, extent_.lo, extent_.hi, 3, 200, o);
        !st.ok()) {
      return st;
    }
    files.push_back("montage.png");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<std::string>> OutputWriter::WriteSummary(
    const Result& result, const RunInfo& info, std::vector<std::string> files) {
  const double wall_seconds =
      info.started
          ? std::chrono::duration<double>(std::chrono::steady_clock::now() - *info.started).count()
          : info.wall_seconds;
  const ddm::v1::Snapshot& s = result.snapshot;
  std::string json = "{\n";
  absl::StrAppendFormat(&json, "  \"server\": %s,\n  \"session_id\": %s,\n  \"volume\": %s,\n",
                        JsonString(info.server), JsonString(info.session_id),
                        JsonString(info.volume));
  // Where the numbers and files are: the label image on the input's grid, the meshes (and the
  // ParaView copies) in LPS or RAS mm, volumes in mm³, areas in mm².
  absl::StrAppendFormat(&json, "  \"mesh_space\": \"%s\",\n",
                        mesh_io::MeshSpaceName(options_.space));
  absl::StrAppendFormat(&json,
                        "  \"state\": \"%s\",\n  \"stop_reason\": \"%s\",\n  \"iterations\": "
                        "%d,\n  \"wall_seconds\": %.3f,\n  \"evolution_seconds\": %.3f,\n  "
                        "\"vertices\": %d,\n  \"triangles\": %d,\n  \"labels\": [",
                        SessionStateWord(s.state()), StopReasonWord(s.stop_reason()), s.iteration(),
                        wall_seconds, s.elapsed_seconds(), s.mesh().ids_size(),
                        s.mesh().triangles_size() / 3);
  for (int i = 0; i < s.labels_size(); ++i) {
    const auto& l = s.labels(i);
    absl::StrAppendFormat(&json,
                          "%s\n    {\"label\": %d, \"name\": %s, \"volume_mm3\": %.6g, "
                          "\"area_mm2\": %.6g, \"components\": %d, \"euler_characteristic\": %d}",
                          i ? "," : "", l.label(), JsonString(NameOf(l.label())), l.volume(),
                          l.area(), l.components(), l.euler_characteristic());
  }
  json += "\n  ],\n";
  if (info.truth != nullptr && info.truth->frame.size == result.labels.frame.size) {
    json += "  \"dice\": {";
    bool first = true;
    for (const auto& [l, d] : dice_) {
      absl::StrAppendFormat(&json, "%s\"%d\": %.4f", first ? "" : ", ", l, d);
      first = false;
    }
    json += "},\n";
  }
  if (info.started && !info.phases.empty()) {
    // Where the client's wall time went (the evolution's own time is evolution_seconds).
    json += "  \"phases_seconds\": {";
    auto last = *info.started;
    for (const auto& [name, at] : info.phases) {
      absl::StrAppendFormat(&json, "%s: %.3f, ", JsonString(name),
                            std::chrono::duration<double>(at - last).count());
      last = at;
    }
    absl::StrAppendFormat(
        &json, "\"write\": %.3f},\n",
        std::chrono::duration<double>(std::chrono::steady_clock::now() - last).count());
  }
  json += "  \"files\": [";
  files.push_back("summary.json");
  for (size_t i = 0; i < files.size(); ++i) {
    absl::StrAppend(&json, i ? ", " : "", JsonString(files[i]));
  }
  json += "]\n}\n";
  if (auto st = WriteText(Path("summary.json"), json); !st.ok()) return st;
  return files;
}

}  // namespace ddm::client

// ParaView's files: VTK ImageData and a state.
#include "ddm/mesh_io/paraview_files.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "ddm/volume/overlay.h"
#include "vtk_xml_arrays.h"

namespace ddm::mesh_io {
namespace {

template <typename T>
absl::Status WriteImage(const std::string& path, const volume::Image<T>& image,
                        const std::string& name, const char* type, const std::string& bytes,
                        MeshSpace space) {
  const std::string tmp = path + ".tmp";
  std::ofstream out(tmp, std::ios::binary);
  if (!out) return absl::InvalidArgumentError(absl::StrCat("cannot open ", tmp, " for writing"));
  const volume::ImageFrame& f = image.frame;
  const double sign = space == MeshSpace::kRas ? -1.0 : 1.0;
  // RAS: the physical x and y of every point negated, so the origin's, and the direction
  // matrix's first two rows.
  std::array<double, 9> d = f.direction;
  for (int c = 0; c < 3; ++c) {
    d[c] *= sign;
    d[3 + c] *= sign;
  }
  // zlib: LZMA took 1.3 s for a noisy 128³ float volume (and is little smaller), zlib 0.1 s.
  internal::VtkXmlArrays arrays(VtkCompression::kZlib);
  const std::string array = arrays.Array(type, name.c_str(), 1, bytes);
  const std::string extent =
      absl::StrFormat("0 %d 0 %d 0 %d", f.size[0] - 1, f.size[1] - 1, f.size[2] - 1);
  out << "<?xml version=\"1.0\"?>\n"
      << "<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" "
         "header_type=\"UInt64\""
      << arrays.CompressorAttribute() << ">\n"
      << absl::StrFormat(
             "<ImageData WholeExtent=\"%s\" Origin=\"%.17g %.17g %.17g\" Spacing=\"%.17g %.17g "
             "%.17g\" Direction=\"%.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g\">\n",
             extent, sign * f.origin[0], sign * f.origin[1], f.origin[2], f.spacing[0],
             f.spacing[1], f.spacing[2], d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7], d[8])
      << "<FieldData>\n"
      << internal::StringArray("SPACE", MeshSpaceName(space)) << "</FieldData>\n"
      << "<Piece Extent=\"" << extent << "\">\n<PointData Scalars=\"" << name << "\">\n"
      << array << "</PointData>\n<CellData>\n</CellData>\n</Piece>\n</ImageData>\n";
  arrays.WriteAppended(out);
  out << "</VTKFile>\n";
  return internal::Commit(out, tmp, path);
}

}  // namespace

absl::Status WriteVti(const std::string& path, const volume::Volume& image, const std::string& name,
                      MeshSpace space) {
  // Whole numbers (most scans: they were integers in their files) as UInt8 or Int16 when they
  // fit, exactly; else Float32.
  bool whole = true, byte = true;
  for (const float v : image.voxels) {
    whole &= v == std::floor(v) && v >= -32768.0f && v <= 32767.0f;
    byte &= v >= 0.0f && v <= 255.0f;
    if (!whole) break;
  }
  std::string bytes;
  const char* type = "Float32";
  if (whole && byte) {
    type = "UInt8";
    bytes.resize(image.voxels.size());
    for (size_t i = 0; i < image.voxels.size(); ++i) {
      bytes[i] = static_cast<char>(static_cast<uint8_t>(image.voxels[i]));
    }
  } else if (whole) {
    type = "Int16";
    bytes.resize(image.voxels.size() * 2);
    for (size_t i = 0; i < image.voxels.size(); ++i) {
      const int16_t v = static_cast<int16_t>(image.voxels[i]);
      std::memcpy(&bytes[2 * i], &v, 2);
    }
  } else {
    bytes.resize(image.voxels.size() * 4);
    std::memcpy(bytes.data(), image.voxels.data(), bytes.size());
  }
  return WriteImage(path, image, name, type, bytes, space);
}

absl::Status WriteVti(const std::string& path, const volume::LabelImage& image,
                      const std::string& name, MeshSpace space) {
  bool small = true;
  for (const int32_t v : image.voxels) small &= v >= 0 && v <= 255;
  std::string bytes;
  if (small) {
    bytes.resize(image.voxels.size());
    for (size_t i = 0; i < image.voxels.size(); ++i) bytes[i] = static_cast<char>(image.voxels[i]);
  } else {
    bytes.resize(image.voxels.size() * 4);
    std::memcpy(bytes.data(), image.voxels.data(), bytes.size());
  }
  return WriteImage(path, image, name, small ? "UInt8" : "Int32", bytes, space);
}

}  // namespace ddm::mesh_io

namespace ddm::mesh_io {
namespace {

// One proxy of a state: its properties as <Property> elements.
class StateProxy {
 public:
  StateProxy(const char* group, const char* type, int id, int servers)
      : id_(id),
        xml_(absl::StrFormat("    <Proxy group=\"%s\" type=\"%s\" id=\"%d\" servers=\"%d\">\n",
                             group, type, id, servers)) {}
  StateProxy& Values(const char* name, const std::vector<std::string>& values) {
    absl::StrAppendFormat(&xml_,
                          "      <Property name=\"%s\" id=\"%d.%s\" number_of_elements=\"%d\">\n",
                          name, id_, name, values.size());
    for (size_t i = 0; i < values.size(); ++i) {
      absl::StrAppendFormat(&xml_, "        <Element index=\"%d\" value=\"%s\"/>\n", i,
                            Escape(values[i]));
    }
    xml_ += "      </Property>\n";
    return *this;
  }
  StateProxy& Numbers(const char* name, const std::vector<double>& values) {
    std::vector<std::string> text;
    for (const double v : values) text.push_back(absl::StrFormat("%.17g", v));
    return Values(name, text);
  }
  StateProxy& Proxies(const char* name, const std::vector<int>& ids, bool port = false) {
    absl::StrAppendFormat(&xml_,
                          "      <Property name=\"%s\" id=\"%d.%s\" number_of_elements=\"%d\">\n",
                          name, id_, name, ids.size());
    for (const int p : ids) {
      absl::StrAppendFormat(&xml_, "        <Proxy value=\"%d\"%s/>\n", p,
                            port ? " output_port=\"0\"" : "");
    }
    xml_ += "      </Property>\n";
    return *this;
  }
  std::string Xml() const { return xml_ + "    </Proxy>\n"; }

  static std::string Escape(const std::string& s) {
    std::string out;
    for (const char c : s) {
      switch (c) {
        case '&':
          out += "&amp;";
          break;
        case '<':
          out += "&lt;";
          break;
        case '>':
          out += "&gt;";
          break;
        case '"':
          out += "&quot;";
          break;
        default:
          out += c;
      }
    }
    return out;
  }

 private:
  int id_;
  std::string xml_;
};

}  // namespace

absl::Status WriteParaViewState(const std::string& path, const ParaViewScene& scene) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path dir = fs::absolute(fs::path(path), ec).parent_path();
  if (ec) return absl::InvalidArgumentError(absl::StrCat(path, ": ", ec.message()));
  auto file = [&](const std::string& name) { return (dir / name).lexically_normal().string(); };
  const std::string mesh = !scene.series.empty() ? scene.series : scene.final_mesh;
  std::vector<StateProxy> proxies;
  std::vector<std::pair<std::string, std::string>> sources, representations, luts;
  std::vector<int> shown;
  constexpr int kView = 300, kLayout = 310, kTimeKeeper = 320, kScene = 330, kCue = 331;
  // The meshes: surfaces coloured by the label behind them.
  if (!mesh.empty()) {
    const bool series = !scene.series.empty();
    proxies.emplace_back("sources", series ? "PVDReader" : "XMLPolyDataReader", 100, 1);
    proxies.back().Values("FileName", {file(mesh)});
    sources.emplace_back("100", mesh);
    std::vector<double> points;  // x, r, g, b: the default palette's order is ParaView's own.
    for (int l = 0; l <= scene.num_labels; ++l) {
      const std::array<uint8_t, 3> c = l >= 1 && l <= static_cast<int>(scene.colours.size())
                                           ? scene.colours[l - 1]
                                           : volume::DefaultColour(l);
      for (const double v : {static_cast<double>(l), c[0] / 255.0, c[1] / 255.0, c[2] / 255.0}) {
        points.push_back(v);
      }
    }
    proxies.emplace_back("lookup_tables", "PVLookupTable", 140, 21);
    proxies.back()
        .Numbers("RGBPoints", points)
        .Values("ColorSpace", {"0"})
        .Values("Discretize", {"1"})
        .Numbers("NumberOfTableValues", {static_cast<double>(scene.num_labels + 1)})
        .Values("AutomaticRescaleRangeMode", {"-1"});
    luts.emplace_back("140", "back_label.PVLookupTable");
    proxies.emplace_back("representations", "GeometryRepresentation", 200, 21);
    proxies.back()
        .Proxies("Input", {100}, true)
        .Values("Visibility", {"1"})
        .Values("Representation", {"Surface"})
        .Values("ColorArrayName", {"", "", "", "1", "back_label"})
        .Proxies("LookupTable", {140})
        .Numbers("Opacity", {scene.volume.empty() ? 1.0 : 0.85});
    representations.emplace_back("200", "mesh");
    shown.push_back(200);
  }
  // The volume: three orthogonal slices through its centre (LPS or RAS axes), in grey.
  if (!scene.volume.empty()) {
    proxies.emplace_back("sources", "XMLImageDataReader", 110, 1);
    proxies.back().Values("FileName", {file(scene.volume)});
    sources.emplace_back("110", scene.volume);
    proxies.emplace_back("lookup_tables", "PVLookupTable", 141, 21);
    proxies.back()
        .Numbers("RGBPoints", {scene.intensity_lo, 0, 0, 0, scene.intensity_hi, 1, 1, 1})
        .Values("ColorSpace", {"0"})
        .Values("AutomaticRescaleRangeMode", {"-1"});
    luts.emplace_back("141", "intensity.PVLookupTable");
    const char* names[3] = {"sagittal", "coronal", "axial"};
    for (int axis = 0; axis < 3; ++axis) {
      std::vector<double> normal = {0, 0, 0};
      normal[axis] = 1;
      proxies.emplace_back("implicit_functions", "Plane", 120 + axis, 21);
      proxies.back()
          .Numbers("Normal", normal)
          .Numbers("Origin", {scene.centre[0], scene.centre[1], scene.centre[2]});
      proxies.emplace_back("filters", "Cut", 130 + axis, 1);
      proxies.back().Proxies("Input", {110}, true).Proxies("CutFunction", {120 + axis});
      sources.emplace_back(absl::StrCat(130 + axis), names[axis]);
      proxies.emplace_back("representations", "GeometryRepresentation", 210 + axis, 21);
      proxies.back()
          .Proxies("Input", {130 + axis}, true)
          .Values("Visibility", {"1"})
          .Values("Representation", {"Surface"})
          .Values("ColorArrayName", {"", "", "", "0", "intensity"})
          .Proxies("LookupTable", {141})
          .Values("MapScalars", {"1"})
          .Values("Interpolation", {"0"});
      representations.emplace_back(absl::StrCat(210 + axis), names[axis]);
      shown.push_back(210 + axis);
    }
  }
  if (!scene.labels.empty()) {  // Loaded, not shown.
    proxies.emplace_back("sources", "XMLImageDataReader", 111, 1);
    proxies.back().Values("FileName", {file(scene.labels)});
    sources.emplace_back("111", scene.labels);
  }
  // The camera: from the patient's front, left and above (LPS +x, -y, +z), head up.
  const double sign = scene.space == MeshSpace::kRas ? -1 : 1;
  const double from[3] = {0.45 * sign, -1.0 * sign, 0.55};
  const double norm = std::sqrt(from[0] * from[0] + from[1] * from[1] + from[2] * from[2]);
  const double distance = 1.6 * scene.extent;
  std::vector<double> position(3);
  for (int a = 0; a < 3; ++a) position[a] = scene.centre[a] + distance * from[a] / norm;
  proxies.emplace_back("views", "RenderView", kView, 21);
  proxies.back()
      .Numbers("CameraPosition", position)
      .Numbers("CameraFocalPoint", {scene.centre[0], scene.centre[1], scene.centre[2]})
      .Numbers("CameraViewUp", {0, 0, 1})
      .Numbers("CenterOfRotation", {scene.centre[0], scene.centre[1], scene.centre[2]})
      .Proxies("Representations", shown)
      .Values("OrientationAxesVisibility", {"1"})
      .Numbers("Background", {0.1, 0.1, 0.15})
      .Values("UseColorPaletteForBackground", {"0"});
  proxies.emplace_back("misc", "TimeKeeper", kTimeKeeper, 16);
  proxies.back()
      .Proxies("TimeSources", mesh.empty() ? std::vector<int>{} : std::vector<int>{100})
      .Proxies("Views", {kView});
  proxies.emplace_back("animation", "TimeAnimationCue", kCue, 16);
  proxies.back()
      .Values("AnimatedPropertyName", {"Time"})
      .Proxies("AnimatedProxy", {kTimeKeeper})
      .Values("Enabled", {"1"})
      .Values("UseAnimationTime", {"1"});
  proxies.emplace_back("animation", "AnimationScene", kScene, 16);
  proxies.back()
      .Proxies("Cues", {kCue})
      .Values("PlayMode", {"2"})  // Snap to the series' time steps.
      .Proxies("TimeKeeper", {kTimeKeeper})
      .Proxies("ViewModules", {kView});
  std::string xml =
      "<?xml version=\"1.0\"?>\n<ParaView>\n  <ServerManagerState version=\"5.10.0\">\n";
  for (const StateProxy& p : proxies) xml += p.Xml();
  absl::StrAppendFormat(&xml,
                        "    <Proxy group=\"misc\" type=\"ViewLayout\" id=\"%d\" servers=\"20\">\n"
                        "      <Layout number_of_elements=\"1\">\n"
                        "        <Item direction=\"0\" fraction=\"0.5\" view=\"%d\"/>\n"
                        "      </Layout>\n    </Proxy>\n",
                        kLayout, kView);
  auto collection = [&](const char* name,
                        const std::vector<std::pair<std::string, std::string>>& items) {
    absl::StrAppendFormat(&xml, "    <ProxyCollection name=\"%s\">\n", name);
    for (const auto& [id, item] : items) {
      absl::StrAppendFormat(&xml, "      <Item id=\"%s\" name=\"%s\"/>\n", id,
                            StateProxy::Escape(item));
    }
    xml += "    </ProxyCollection>\n";
  };
  collection("sources", sources);
  collection("representations", representations);
  collection("lookup_tables", luts);
  collection("views", {{absl::StrCat(kView), "RenderView1"}});
  collection("layouts", {{absl::StrCat(kLayout), "Layout #1"}});
  collection("animation", {{absl::StrCat(kScene), "AnimationScene1"},
                           {absl::StrCat(kCue), "TimeAnimationCue1"}});
  collection("timekeeper", {{absl::StrCat(kTimeKeeper), "TimeKeeper1"}});
  xml += "  </ServerManagerState>\n</ParaView>\n";
  const std::string tmp = path + ".tmp";
  std::ofstream out(tmp);
  if (!out) return absl::InvalidArgumentError(absl::StrCat("cannot open ", tmp, " for writing"));
  out << xml;
  return internal::Commit(out, tmp, path);
}

}  // namespace ddm::mesh_io

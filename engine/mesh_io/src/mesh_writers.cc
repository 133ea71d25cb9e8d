// Mesh writers: VTK XML PolyData (compressed binary), ParaView collections, binary STL and PLY,
// OBJ; positions in LPS or RAS, the files saying which.
#include "ddm/mesh_io/mesh_writers.h"

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <set>

#include "absl/strings/str_cat.h"
#include "vtk_xml_arrays.h"

namespace ddm::mesh_io {
namespace {

using engine::Vec3;

template <typename T>
void Put(std::ofstream& out, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  out.write(b, sizeof(T));
}

}  // namespace

const char* MeshSpaceName(MeshSpace space) { return space == MeshSpace::kRas ? "RAS" : "LPS"; }

absl::Status WriteVtp(const std::string& path, const InterfaceMesh& mesh,
                      const MeshWriteOptions& options) {
  const std::string tmp = path + ".tmp";
  std::ofstream out(tmp, std::ios::binary);
  if (!out) return absl::InvalidArgumentError(absl::StrCat("cannot open ", tmp, " for writing"));
  // Exact binary arrays (ASCII text took 10 times the time for as many bytes, and rounded the
  // positions), compressed and appended or inline base64.
  internal::VtkXmlArrays arrays(options.compression);
  std::string xml, bytes;
  auto array = [&](const char* type, const char* name, int components, auto&& fill) {
    bytes.clear();
    fill(&bytes);
    xml += arrays.Array(type, name, components, bytes);
  };
  auto append = [](std::string* b, const void* p, size_t n) {
    b->append(static_cast<const char*>(p), n);
  };
  const double sign = options.space == MeshSpace::kRas ? -1.0 : 1.0;  // x and y.
  array("UInt64", "vertex_id", 1, [&](std::string* b) {
    for (const uint64_t id : mesh.ids) append(b, &id, 8);
  });
  const std::string point_data = std::move(xml);
  xml.clear();
  for (int side = 0; side < 2; ++side) {
    array("Int32", side == 0 ? "front_label" : "back_label", 1, [&](std::string* b) {
      for (const auto& l : mesh.triangle_labels) append(b, &l[side], 4);
    });
  }
  const std::string cell_data = std::move(xml);
  xml.clear();
  // Float32 when every coordinate is one (meshes from the wire are), else Float64: exact both
  // ways. Int32 indices when they fit (always, short of 2^31 vertices).
  const bool single = std::all_of(mesh.positions.begin(), mesh.positions.end(), [](const Vec3& p) {
    return static_cast<double>(static_cast<float>(p.x)) == p.x &&
           static_cast<double>(static_cast<float>(p.y)) == p.y &&
           static_cast<double>(static_cast<float>(p.z)) == p.z;
  });
  array(single ? "Float32" : "Float64", nullptr, 3, [&](std::string* b) {
    for (const Vec3& p : mesh.positions) {
      if (single) {
        const float xyz[3] = {static_cast<float>(sign * p.x), static_cast<float>(sign * p.y),
                              static_cast<float>(p.z)};
        append(b, xyz, sizeof(xyz));
      } else {
        const double xyz[3] = {sign * p.x, sign * p.y, p.z};
        append(b, xyz, sizeof(xyz));
      }
    }
  });
  const std::string points = std::move(xml);
  xml.clear();
  const bool narrow =
      3 * mesh.num_triangles() < (size_t{1} << 31) && mesh.num_vertices() < (size_t{1} << 31);
  array(narrow ? "Int32" : "Int64", "connectivity", 1, [&](std::string* b) {
    for (const auto& t : mesh.triangles) {
      if (narrow) {
        const int32_t v[3] = {static_cast<int32_t>(t[0]), static_cast<int32_t>(t[1]),
                              static_cast<int32_t>(t[2])};
        append(b, v, sizeof(v));
      } else {
        const int64_t v[3] = {t[0], t[1], t[2]};
        append(b, v, sizeof(v));
      }
    }
  });
  array(narrow ? "Int32" : "Int64", "offsets", 1, [&](std::string* b) {
    for (int64_t i = 1; i <= static_cast<int64_t>(mesh.num_triangles()); ++i) {
      if (narrow) {
        const int32_t o = static_cast<int32_t>(3 * i);
        append(b, &o, 4);
      } else {
        const int64_t o = 3 * i;
        append(b, &o, 8);
      }
    }
  });
  const std::string polys = std::move(xml);
  // The coordinate system as 3D Slicer reads it: a "SPACE" string in the field data.
  out << "<?xml version=\"1.0\"?>\n"
      << "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" "
         "header_type=\"UInt64\""
      << arrays.CompressorAttribute() << ">\n"
      << "<PolyData>\n<FieldData>\n"
      << internal::StringArray("SPACE", MeshSpaceName(options.space)) << "</FieldData>\n"
      << "<Piece NumberOfPoints=\"" << mesh.num_vertices() << "\" NumberOfPolys=\""
      << mesh.num_triangles() << "\">\n"
      << "<PointData Scalars=\"vertex_id\">\n"
      << point_data << "</PointData>\n<CellData Scalars=\"back_label\">\n"
      << cell_data << "</CellData>\n<Points>\n"
      << points << "</Points>\n<Polys>\n"
      << polys << "</Polys>\n</Piece>\n</PolyData>\n";
  arrays.WriteAppended(out);
  out << "</VTKFile>\n";
  return internal::Commit(out, tmp, path);
}

absl::Status WritePvd(const std::string& path, const std::vector<PvdEntry>& entries) {
  const std::string tmp = path + ".tmp";
  std::ofstream out(tmp);
  if (!out) return absl::InvalidArgumentError(absl::StrCat("cannot open ", tmp, " for writing"));
  out.precision(12);
  out << "<?xml version=\"1.0\"?>\n"
      << "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
      << "<Collection>\n";
  for (const PvdEntry& e : entries) {
    out << "<DataSet timestep=\"" << e.time << "\" group=\"\" part=\"0\" file=\"" << e.file
        << "\"/>\n";
  }
  out << "</Collection>\n</VTKFile>\n";
  return internal::Commit(out, tmp, path);
}

std::vector<int32_t> MeshLabels(const InterfaceMesh& mesh) {
  std::set<int32_t> labels;
  for (const auto& l : mesh.triangle_labels) {
    for (const int32_t v : l) {
      if (v > 0) labels.insert(v);
    }
  }
  return {labels.begin(), labels.end()};
}

absl::Status WriteStl(const std::string& path, const InterfaceMesh& mesh, int32_t label,
                      const MeshWriteOptions& options) {
  const std::string tmp = path + ".tmp";
  std::ofstream out(tmp, std::ios::binary);
  if (!out) return absl::InvalidArgumentError(absl::StrCat("cannot open ", tmp, " for writing"));
  char header[80] = {};
  std::snprintf(header, sizeof(header), "ddm: boundary of label %d, mm SPACE=%s", label,
                MeshSpaceName(options.space));
  const double sign = options.space == MeshSpace::kRas ? -1.0 : 1.0;
  out.write(header, 80);
  uint32_t count = 0;
  for (const auto& l : mesh.triangle_labels) count += (l[0] == label) != (l[1] == label);
  Put(out, count);
  for (size_t t = 0; t < mesh.num_triangles(); ++t) {
    const auto& l = mesh.triangle_labels[t];
    if ((l[0] == label) == (l[1] == label)) continue;
    // The normal points into the front label: out of `label` when it is the back one.
    std::array<uint32_t, 3> v = mesh.triangles[t];
    if (l[0] == label) std::swap(v[1], v[2]);
    const Vec3 a = mesh.positions[v[0]], b = mesh.positions[v[1]], c = mesh.positions[v[2]];
    Vec3 n = engine::Cross(b - a, c - a);
    const double len = engine::Norm(n);
    if (len > 0) n = n * (1 / len);
    for (const double x : {sign * n.x, sign * n.y, n.z}) Put(out, static_cast<float>(x));
    for (const Vec3& p : {a, b, c}) {
      for (const double x : {sign * p.x, sign * p.y, p.z}) Put(out, static_cast<float>(x));
    }
    Put(out, uint16_t{0});
  }
  return internal::Commit(out, tmp, path);
}

absl::Status WritePly(const std::string& path, const InterfaceMesh& mesh,
                      const MeshWriteOptions& options) {
  const std::string tmp = path + ".tmp";
  std::ofstream out(tmp, std::ios::binary);
  if (!out) return absl::InvalidArgumentError(absl::StrCat("cannot open ", tmp, " for writing"));
  const double sign = options.space == MeshSpace::kRas ? -1.0 : 1.0;
  out << "ply\nformat binary_little_endian 1.0\ncomment ddm interface mesh, mm\ncomment SPACE="
      << MeshSpaceName(options.space) << "\n"
      << "element vertex " << mesh.num_vertices() << "\n"
      << "property float x\nproperty float y\nproperty float z\n"
      << "property uint vertex_id\nproperty uint vertex_id_high\n"
      << "element face " << mesh.num_triangles() << "\n"
      << "property list uchar int vertex_indices\n"
      << "property int front_label\nproperty int back_label\nend_header\n";
  for (size_t i = 0; i < mesh.num_vertices(); ++i) {
    const Vec3& p = mesh.positions[i];
    for (const double x : {sign * p.x, sign * p.y, p.z}) Put(out, static_cast<float>(x));
    Put(out, static_cast<uint32_t>(mesh.ids[i] & 0xffffffffu));
    Put(out, static_cast<uint32_t>(mesh.ids[i] >> 32));
  }
  for (size_t t = 0; t < mesh.num_triangles(); ++t) {
    Put(out, uint8_t{3});
    for (const uint32_t v : mesh.triangles[t]) Put(out, static_cast<int32_t>(v));
    Put(out, mesh.triangle_labels[t][0]);
    Put(out, mesh.triangle_labels[t][1]);
  }
  return internal::Commit(out, tmp, path);
}

absl::Status WriteObj(const std::string& path, const InterfaceMesh& mesh,
                      const MeshWriteOptions& options) {
  const std::string tmp = path + ".tmp";
  std::ofstream out(tmp);
  if (!out) return absl::InvalidArgumentError(absl::StrCat("cannot open ", tmp, " for writing"));
  out.precision(9);
  const double sign = options.space == MeshSpace::kRas ? -1.0 : 1.0;
  out << "# ddm interface mesh, mm; one group per (front, back) label pair\n# SPACE="
      << MeshSpaceName(options.space) << "\n";
  for (const Vec3& p : mesh.positions) {
    out << "v " << sign * p.x << ' ' << sign * p.y << ' ' << p.z << '\n';
  }
  std::vector<size_t> order(mesh.num_triangles());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return mesh.triangle_labels[a] < mesh.triangle_labels[b];
  });
  std::array<int32_t, 2> group = {-1, -1};
  for (const size_t t : order) {
    if (mesh.triangle_labels[t] != group) {
      group = mesh.triangle_labels[t];
      out << "g labels_" << group[0] << '_' << group[1] << '\n';
    }
    const auto& v = mesh.triangles[t];
    out << "f " << v[0] + 1 << ' ' << v[1] + 1 << ' ' << v[2] + 1 << '\n';
  }
  return internal::Commit(out, tmp, path);
}

}  // namespace ddm::mesh_io

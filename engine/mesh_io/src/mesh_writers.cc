// Mesh writers: VTK XML PolyData (binary), ParaView collections, binary STL and PLY, OBJ.
#include "ddm/mesh_io/mesh_writers.h"

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <set>

#include "absl/strings/str_cat.h"

namespace ddm::mesh_io {
namespace {

using engine::Vec3;

template <typename T>
void Put(std::ofstream& out, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  out.write(b, sizeof(T));
}

// Standard base64 (RFC 4648, with padding).
std::string Base64(const std::string& in) {
  static constexpr char kAlphabet[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((in.size() + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 3 <= in.size(); i += 3) {
    const uint32_t v = static_cast<uint8_t>(in[i]) << 16 | static_cast<uint8_t>(in[i + 1]) << 8 |
                       static_cast<uint8_t>(in[i + 2]);
    out += kAlphabet[v >> 18];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += kAlphabet[v & 63];
  }
  if (i < in.size()) {
    const bool two = i + 1 < in.size();
    const uint32_t v =
        static_cast<uint8_t>(in[i]) << 16 | (two ? static_cast<uint8_t>(in[i + 1]) << 8 : 0);
    out += kAlphabet[v >> 18];
    out += kAlphabet[(v >> 12) & 63];
    out += two ? kAlphabet[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

absl::Status Commit(std::ofstream& out, const std::string& tmp, const std::string& path) {
  out.close();
  if (!out) return absl::InternalError(absl::StrCat("cannot write ", tmp));
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    return absl::InternalError(absl::StrCat("cannot rename ", tmp, " to ", path));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status WriteVtp(const std::string& path, const InterfaceMesh& mesh) {
  const std::string tmp = path + ".tmp";
  std::ofstream out(tmp, std::ios::binary);
  if (!out) return absl::InvalidArgumentError(absl::StrCat("cannot open ", tmp, " for writing"));
  // VTK's inline binary arrays: base64 of a UInt64 byte count and the little-endian values, exact
  // (ASCII text took 10 times the time for as many bytes, and rounded the positions).
  std::string bytes;
  auto array = [&](const char* type, const char* name, int components, auto&& fill) {
    bytes.assign(8, '\0');
    fill(&bytes);
    const uint64_t n = bytes.size() - 8;
    std::memcpy(bytes.data(), &n, 8);
    out << "<DataArray type=\"" << type << "\"";
    if (name != nullptr) out << " Name=\"" << name << "\"";
    if (components > 1) out << " NumberOfComponents=\"" << components << "\"";
    out << " format=\"binary\">\n" << Base64(bytes) << "\n</DataArray>\n";
  };
  auto append = [](std::string* b, const void* p, size_t n) {
    b->append(static_cast<const char*>(p), n);
  };
  out << "<?xml version=\"1.0\"?>\n"
      << "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" "
         "header_type=\"UInt64\">\n"
      << "<PolyData>\n"
      << "<Piece NumberOfPoints=\"" << mesh.num_vertices() << "\" NumberOfPolys=\""
      << mesh.num_triangles() << "\">\n";
  out << "<PointData Scalars=\"vertex_id\">\n";
  array("UInt64", "vertex_id", 1, [&](std::string* b) {
    for (const uint64_t id : mesh.ids) append(b, &id, 8);
  });
  out << "</PointData>\n<CellData Scalars=\"back_label\">\n";
  for (int side = 0; side < 2; ++side) {
    array("Int32", side == 0 ? "front_label" : "back_label", 1, [&](std::string* b) {
      for (const auto& l : mesh.triangle_labels) append(b, &l[side], 4);
    });
  }
  out << "</CellData>\n<Points>\n";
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
        const float xyz[3] = {static_cast<float>(p.x), static_cast<float>(p.y),
                              static_cast<float>(p.z)};
        append(b, xyz, sizeof(xyz));
      } else {
        const double xyz[3] = {p.x, p.y, p.z};
        append(b, xyz, sizeof(xyz));
      }
    }
  });
  out << "</Points>\n<Polys>\n";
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
  out << "</Polys>\n</Piece>\n</PolyData>\n</VTKFile>\n";
  return Commit(out, tmp, path);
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
  return Commit(out, tmp, path);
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

absl::Status WriteStl(const std::string& path, const InterfaceMesh& mesh, int32_t label) {
  const std::string tmp = path + ".tmp";
  std::ofstream out(tmp, std::ios::binary);
  if (!out) return absl::InvalidArgumentError(absl::StrCat("cannot open ", tmp, " for writing"));
  char header[80] = {};
  std::snprintf(header, sizeof(header), "ddm: boundary of label %d, mm", label);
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
    for (const double x : {n.x, n.y, n.z}) Put(out, static_cast<float>(x));
    for (const Vec3& p : {a, b, c}) {
      for (const double x : {p.x, p.y, p.z}) Put(out, static_cast<float>(x));
    }
    Put(out, uint16_t{0});
  }
  return Commit(out, tmp, path);
}

absl::Status WritePly(const std::string& path, const InterfaceMesh& mesh) {
  const std::string tmp = path + ".tmp";
  std::ofstream out(tmp, std::ios::binary);
  if (!out) return absl::InvalidArgumentError(absl::StrCat("cannot open ", tmp, " for writing"));
  out << "ply\nformat binary_little_endian 1.0\ncomment ddm interface mesh, mm\n"
      << "element vertex " << mesh.num_vertices() << "\n"
      << "property float x\nproperty float y\nproperty float z\n"
      << "property uint vertex_id\nproperty uint vertex_id_high\n"
      << "element face " << mesh.num_triangles() << "\n"
      << "property list uchar int vertex_indices\n"
      << "property int front_label\nproperty int back_label\nend_header\n";
  for (size_t i = 0; i < mesh.num_vertices(); ++i) {
    const Vec3& p = mesh.positions[i];
    for (const double x : {p.x, p.y, p.z}) Put(out, static_cast<float>(x));
    Put(out, static_cast<uint32_t>(mesh.ids[i] & 0xffffffffu));
    Put(out, static_cast<uint32_t>(mesh.ids[i] >> 32));
  }
  for (size_t t = 0; t < mesh.num_triangles(); ++t) {
    Put(out, uint8_t{3});
    for (const uint32_t v : mesh.triangles[t]) Put(out, static_cast<int32_t>(v));
    Put(out, mesh.triangle_labels[t][0]);
    Put(out, mesh.triangle_labels[t][1]);
  }
  return Commit(out, tmp, path);
}

absl::Status WriteObj(const std::string& path, const InterfaceMesh& mesh) {
  const std::string tmp = path + ".tmp";
  std::ofstream out(tmp);
  if (!out) return absl::InvalidArgumentError(absl::StrCat("cannot open ", tmp, " for writing"));
  out.precision(9);
  out << "# ddm interface mesh, mm; one group per (front, back) label pair\n";
  for (const Vec3& p : mesh.positions) out << "v " << p.x << ' ' << p.y << ' ' << p.z << '\n';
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
  return Commit(out, tmp, path);
}

}  // namespace ddm::mesh_io

// VTK XML PolyData and ParaView collection writers (ASCII, written atomically via a temp file).
#include "ddm/engine/vtk_writer.h"

#include <cstdio>
#include <fstream>

#include "absl/strings/str_cat.h"

namespace ddm::engine {
namespace {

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
  std::ofstream out(tmp);
  if (!out) return absl::InvalidArgumentError(absl::StrCat("cannot open ", tmp, " for writing"));
  out.precision(9);
  out << "<?xml version=\"1.0\"?>\n"
      << "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\">\n"
      << "<PolyData>\n"
      << "<Piece NumberOfPoints=\"" << mesh.num_vertices() << "\" NumberOfPolys=\""
      << mesh.num_triangles() << "\">\n";
  out << "<PointData Scalars=\"vertex_id\">\n"
      << "<DataArray type=\"UInt64\" Name=\"vertex_id\" format=\"ascii\">\n";
  for (const uint64_t id : mesh.ids) out << id << '\n';
  out << "</DataArray>\n</PointData>\n";
  out << "<CellData Scalars=\"back_label\">\n"
      << "<DataArray type=\"Int32\" Name=\"front_label\" format=\"ascii\">\n";
  for (const auto& l : mesh.triangle_labels) out << l[0] << '\n';
  out << "</DataArray>\n<DataArray type=\"Int32\" Name=\"back_label\" format=\"ascii\">\n";
  for (const auto& l : mesh.triangle_labels) out << l[1] << '\n';
  out << "</DataArray>\n</CellData>\n";
  out << "<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n";
  for (const Vec3& p : mesh.positions) out << p.x << ' ' << p.y << ' ' << p.z << '\n';
  out << "</DataArray>\n</Points>\n";
  out << "<Polys>\n<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n";
  for (const auto& t : mesh.triangles) out << t[0] << ' ' << t[1] << ' ' << t[2] << '\n';
  out << "</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n";
  for (size_t i = 1; i <= mesh.num_triangles(); ++i) out << 3 * i << '\n';
  out << "</DataArray>\n</Polys>\n</Piece>\n</PolyData>\n</VTKFile>\n";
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

}  // namespace ddm::engine

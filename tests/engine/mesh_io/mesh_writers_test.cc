// The mesh writers against real readers: every position, index, id and label of a VTP read back
// exactly by VTK's XML reader, compressed or not, in LPS or RAS, with its SPACE; the compressed
// file smaller; STL, PLY and OBJ name their space and negate x and y in RAS.
#include "ddm/mesh_io/mesh_writers.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace ddm::mesh_io {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

// A wavy sheet on an n × n grid: two labels, ids with gaps; positions floats unless `wide`.
InterfaceMesh Sheet(int n, bool wide) {
  InterfaceMesh m;
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      double x = -40.0 + 0.5 * i, y = 12.0 + 0.5 * j,
             z = 3.0 * std::sin(0.1 * i) * std::cos(0.07 * j);
      if (!wide) {
        x = static_cast<float>(x);
        y = static_cast<float>(y);
        z = static_cast<float>(z);
      }
      m.positions.push_back({x, y, z});
      m.ids.push_back(1000 + 3 * static_cast<uint64_t>(m.ids.size()) + (uint64_t{1} << 40));
    }
  }
  for (int j = 0; j + 1 < n; ++j) {
    for (int i = 0; i + 1 < n; ++i) {
      const uint32_t a = j * n + i, b = a + 1, c = a + n, d = c + 1;
      const std::array<int32_t, 2> l =
          i < n / 2 ? std::array<int32_t, 2>{1, 0} : std::array<int32_t, 2>{2, 1};
      m.triangles.push_back({a, b, d});
      m.triangles.push_back({a, d, c});
      m.triangle_labels.push_back(l);
      m.triangle_labels.push_back(l);
    }
  }
  return m;
}

std::string Run(const std::string& cmd) {
  std::string out;
  FILE* p = popen(cmd.c_str(), "r");
  if (p == nullptr) return out;
  char buf[1 << 16];
  size_t n;
  while ((n = fread(buf, 1, sizeof(buf), p)) > 0) out.append(buf, n);
  pclose(p);
  return out;
}

// Reads `path` with VTK and compares every value with `m` (x and y negated for RAS).
void ExpectReadsBack(const std::string& path, const InterfaceMesh& m, MeshSpace space) {
  const std::string dump = Run(absl::StrCat("/usr/bin/python3 ", DDM_VTP_DUMP, " ", path));
  std::istringstream in(dump);
  std::string word;
  ASSERT_TRUE(in >> word && word == "space") << dump.substr(0, 200);
  std::string s;
  in >> s;
  EXPECT_EQ(s, MeshSpaceName(space));
  size_t n = 0;
  ASSERT_TRUE(in >> word >> n && word == "points");
  ASSERT_EQ(n, m.num_vertices());
  const double sign = space == MeshSpace::kRas ? -1 : 1;
  size_t bad = 0;
  for (size_t i = 0; i < n; ++i) {
    std::string x, y, z;
    in >> word >> x >> y >> z;
    const engine::Vec3& p = m.positions[i];
    bad += std::strtod(x.c_str(), nullptr) != sign * p.x ||
           std::strtod(y.c_str(), nullptr) != sign * p.y || std::strtod(z.c_str(), nullptr) != p.z;
  }
  EXPECT_EQ(bad, 0u) << "positions differ";
  for (size_t t = 0; t < m.num_triangles(); ++t) {
    uint64_t a, b, c;
    int32_t f, k;
    ASSERT_TRUE(in >> word >> a >> b >> c >> f >> k && word == "t") << t;
    bad += a != m.triangles[t][0] || b != m.triangles[t][1] || c != m.triangles[t][2] ||
           f != m.triangle_labels[t][0] || k != m.triangle_labels[t][1];
  }
  EXPECT_EQ(bad, 0u) << "triangles differ";
  for (size_t i = 0; i < n; ++i) {
    uint64_t id;
    ASSERT_TRUE(in >> word >> id && word == "id");
    bad += id != m.ids[i];
  }
  EXPECT_EQ(bad, 0u) << "ids differ";
}

TEST(MeshWritersTest, VtpReadsBackExactlyCompressedOrNotInEitherSpace) {
  const fs::path dir = fs::path(::testing::TempDir()) / absl::StrCat("mesh_io_", getpid());
  fs::create_directories(dir);
  for (const bool wide : {false, true}) {
    const InterfaceMesh m = Sheet(100, wide);  // 10^4 points: arrays of several zlib blocks.
    std::map<VtkCompression, uintmax_t> sizes;
    for (const VtkCompression compression :
         {VtkCompression::kLzma, VtkCompression::kZlib, VtkCompression::kNone}) {
      for (const MeshSpace space : {MeshSpace::kLps, MeshSpace::kRas}) {
        SCOPED_TRACE(absl::StrCat("wide ", wide, " compression ", static_cast<int>(compression),
                                  " ", MeshSpaceName(space)));
        const std::string path = (dir / absl::StrCat("m", wide, static_cast<int>(compression),
                                                     static_cast<int>(space), ".vtp"))
                                     .string();
        ASSERT_TRUE(WriteVtp(path, m, {space, compression}).ok());
        ExpectReadsBack(path, m, space);
        sizes[compression] = fs::file_size(path);
      }
    }
    EXPECT_LT(sizes[VtkCompression::kZlib], sizes[VtkCompression::kNone] / 2);
    EXPECT_LT(sizes[VtkCompression::kLzma], sizes[VtkCompression::kZlib]);
  }
  fs::remove_all(dir);
}

TEST(MeshWritersTest, StlPlyObjNameTheirSpace) {
  const fs::path dir = fs::path(::testing::TempDir()) / absl::StrCat("mesh_io_h_", getpid());
  fs::create_directories(dir);
  const InterfaceMesh m = Sheet(4, false);
  auto slurp = [](const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  for (const MeshSpace space : {MeshSpace::kLps, MeshSpace::kRas}) {
    const std::string name = MeshSpaceName(space);
    ASSERT_TRUE(WriteStl((dir / "a.stl").string(), m, 1, {space}).ok());
    ASSERT_TRUE(WritePly((dir / "a.ply").string(), m, {space}).ok());
    ASSERT_TRUE(WriteObj((dir / "a.obj").string(), m, {space}).ok());
    const std::string stl = slurp(dir / "a.stl"), ply = slurp(dir / "a.ply"),
                      obj = slurp(dir / "a.obj");
    EXPECT_THAT(stl.substr(0, 80), HasSubstr("SPACE=" + name));
    EXPECT_THAT(ply, HasSubstr("comment SPACE=" + name + "\n"));
    EXPECT_THAT(obj, HasSubstr("# SPACE=" + name + "\n"));
    // The first vertex of the OBJ: x and y negated in RAS.
    const size_t v = obj.find("\nv ");
    ASSERT_NE(v, std::string::npos);
    const std::vector<std::string> xyz =
        absl::StrSplit(obj.substr(v + 3, obj.find('\n', v + 1) - v - 3), ' ');
    ASSERT_EQ(xyz.size(), 3u);
    const double sign = space == MeshSpace::kRas ? -1 : 1;
    EXPECT_DOUBLE_EQ(std::stod(xyz[0]), sign * m.positions[0].x);
    EXPECT_DOUBLE_EQ(std::stod(xyz[1]), sign * m.positions[0].y);
    EXPECT_DOUBLE_EQ(std::stod(xyz[2]), m.positions[0].z);
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace ddm::mesh_io

// Vertex clustering on a hashed grid.
#include "ddm/engine/mesh_decimation.h"

#include <cmath>
#include <cstdint>

#include "absl/container/flat_hash_map.h"

namespace ddm::engine {

InterfaceMesh DecimateByClustering(const InterfaceMesh& mesh, double cell) {
  InterfaceMesh out;
  absl::flat_hash_map<uint64_t, uint32_t> cluster_of_cell;
  std::vector<uint32_t> cluster(mesh.num_vertices());
  std::vector<double> count;
  for (size_t i = 0; i < mesh.num_vertices(); ++i) {
    const Vec3& p = mesh.positions[i];
    const auto q = [cell](double x) {
      return static_cast<uint64_t>(static_cast<int64_t>(std::floor(x / cell)) + (1 << 20)) &
             0x1fffff;
    };
    const uint64_t key = (q(p.x) << 42) | (q(p.y) << 21) | q(p.z);
    auto [it, inserted] =
        cluster_of_cell.try_emplace(key, static_cast<uint32_t>(out.positions.size()));
    if (inserted) {
      out.ids.push_back(mesh.ids[i]);
      out.positions.push_back({0, 0, 0});
      count.push_back(0);
    }
    cluster[i] = it->second;
    out.positions[it->second] += p;
    count[it->second] += 1;
  }
  for (size_t c = 0; c < out.positions.size(); ++c)
    out.positions[c] = out.positions[c] * (1 / count[c]);
  for (size_t t = 0; t < mesh.num_triangles(); ++t) {
    const auto& tri = mesh.triangles[t];
    const uint32_t a = cluster[tri[0]], b = cluster[tri[1]], c = cluster[tri[2]];
    if (a == b || b == c || a == c) continue;
    out.triangles.push_back({a, b, c});
    out.triangle_labels.push_back(mesh.triangle_labels[t]);
  }
  return out;
}

}  // namespace ddm::engine

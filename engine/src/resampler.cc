// Interface-edge merges and splits with Hermite (normal-based) placement of the new points.
#include "resampler.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace ddm::engine::internal {
namespace {

constexpr uint32_t kNone = std::numeric_limits<uint32_t>::max();

}  // namespace

void Resampler::ComputeNormals(const InterfaceMesh& mesh, const std::vector<Vec3>& moved) {
  const size_t n = moved.size();
  normals_.assign(n, Vec3{});
  normal_ok_.assign(n, 1);
  vertex_pair_.assign(n, {-1, -1});
  for (size_t t = 0; t < mesh.triangles.size(); ++t) {
    const auto& tri = mesh.triangles[t];
    const auto& pair = mesh.triangle_labels[t];
    // Area-weighted normal (the cross product is twice the area times the unit normal).
    const Vec3 nrm = Cross(moved[tri[1]] - moved[tri[0]], moved[tri[2]] - moved[tri[0]]);
    for (const uint32_t v : tri) {
      normals_[v] += nrm;
      // A vertex on facets of two label pairs is on a junction: no single normal there.
      if (vertex_pair_[v][0] < 0) {
        vertex_pair_[v] = pair;
      } else if (vertex_pair_[v] != pair) {
        normal_ok_[v] = 0;
      }
    }
  }
  for (size_t v = 0; v < n; ++v) {
    const double len = Norm(normals_[v]);
    if (len > 0) {
      normals_[v] *= 1.0 / len;
    } else {
      normal_ok_[v] = 0;
    }
  }
}

Vec3 Resampler::CurvePoint(const std::vector<Vec3>& moved, uint32_t a, uint32_t b, double s,
                           bool smooth) const {
  const Vec3& pa = moved[a];
  const Vec3& pb = moved[b];
  const Vec3 chord = pa * (1 - s) + pb * s;
  if (!smooth || !normal_ok_[a] || !normal_ok_[b]) return chord;
  const Vec3& na = normals_[a];
  const Vec3& nb = normals_[b];
  if (Dot(na, nb) < 0.5) return chord;  // A crease (over 60°): no smooth surface to follow.
  // Cubic Hermite curve whose end tangents are the chord projected on the tangent planes.
  const Vec3 e = pb - pa;
  const Vec3 ta = e - na * Dot(e, na);
  const Vec3 tb = e - nb * Dot(e, nb);
  const double s2 = s * s, s3 = s2 * s;
  return pa * (2 * s3 - 3 * s2 + 1) + ta * (s3 - 2 * s2 + s) + pb * (-2 * s3 + 3 * s2) +
         tb * (s3 - s2);
}

void Resampler::Run(const InterfaceMesh& mesh, const std::vector<Vec3>& moved,
                    const std::vector<float>& attributes, const SizingField& sizing,
                    const ModelOptions& options, uint64_t* next_id, PointSample* out,
                    StepCounters* counters) {
  const size_t n = moved.size();
  const int dim = options.attribute_dim;
  out->Clear();
  if (options.smooth_resampling) ComputeNormals(mesh, moved);

  // Unique interface edges (a < b), in a deterministic order.
  keys_.clear();
  for (const auto& tri : mesh.triangles) {
    for (int k = 0; k < 3; ++k) {
      uint64_t a = tri[k], b = tri[(k + 1) % 3];
      if (a > b) std::swap(a, b);
      keys_.push_back((a << 32) | b);
    }
  }
  std::sort(keys_.begin(), keys_.end());
  keys_.erase(std::unique(keys_.begin(), keys_.end()), keys_.end());

  merges_.clear();
  splits_.clear();
  for (const uint64_t key : keys_) {
    const uint32_t a = static_cast<uint32_t>(key >> 32);
    const uint32_t b = static_cast<uint32_t>(key & 0xffffffffu);
    const double length = Norm(moved[b] - moved[a]);
    const double h = sizing.EdgeLength((moved[a] + moved[b]) * 0.5);
    if (length < options.min_edge_ratio * h) {
      merges_.push_back({a, b, length});
    } else if (length > options.max_edge_ratio * h) {
      splits_.push_back({a, b, length / h});  // Length in units of h, for the split count.
    }
  }
  std::stable_sort(merges_.begin(), merges_.end(),
                   [](const Edge& x, const Edge& y) { return x.length < y.length; });
  merged_with_.assign(n, kNone);
  for (const Edge& e : merges_) {
    if (merged_with_[e.a] != kNone || merged_with_[e.b] != kNone) continue;
    merged_with_[e.a] = e.b;
    merged_with_[e.b] = e.a;
    ++counters->merges;
  }

  const bool smooth = options.smooth_resampling;
  auto push = [&](const Vec3& p, uint64_t id, uint32_t origin) {
    out->positions.push_back(p);
    out->ids.push_back(id);
    out->origins.push_back(origin);
  };
  // Kept and merged vertices, in mesh order.
  for (uint32_t v = 0; v < n; ++v) {
    const uint32_t w = merged_with_[v];
    if (w == kNone) {
      push(moved[v], mesh.ids[v], v);
      for (int k = 0; k < dim; ++k) out->attributes.push_back(attributes[v * dim + k]);
    } else if (v < w) {
      const uint32_t keep = mesh.ids[v] < mesh.ids[w] ? v : w;
      push(CurvePoint(moved, v, w, 0.5, smooth), mesh.ids[keep], keep);
      for (int k = 0; k < dim; ++k) {
        out->attributes.push_back(0.5f * (attributes[v * dim + k] + attributes[w * dim + k]));
      }
    }
  }
  // Split points: an edge of length L (in units of h) gets ceil(L / max_ratio) - 1 new points,
  // so that its pieces are no longer than l_max and, as l_max > 2 l_min, no shorter than l_min.
  for (const Edge& e : splits_) {
    if (merged_with_[e.a] != kNone || merged_with_[e.b] != kNone) continue;
    const int pieces = std::max(2, static_cast<int>(std::ceil(e.length / options.max_edge_ratio)));
    for (int j = 1; j < pieces; ++j) {
      const double s = static_cast<double>(j) / pieces;
      push(CurvePoint(moved, e.a, e.b, s, smooth), (*next_id)++, s < 0.5 ? e.a : e.b);
      for (int k = 0; k < dim; ++k) {
        out->attributes.push_back(static_cast<float>((1 - s) * attributes[e.a * dim + k] +
                                                     s * attributes[e.b * dim + k]));
      }
      ++counters->splits;
    }
  }
}

}  // namespace ddm::engine::internal

// Seeded region growing: a breadth-first flood from the seeds' voxels through the voxels each
// label explains best.
#include "ddm/engine/seed_growth.h"

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <queue>
#include <utility>

namespace ddm::engine {
namespace {

// A pocket voxel stays background when the background's energy is lower than the best
// material's by more than this (nats): ln(1/0.01), the mixtures' class-weight floor — a class
// the background holds and the material only at its floor.
constexpr double kPocketMargin = 4.6;

}  // namespace

void PaintSeeds(const std::vector<SphereSeed>& seeds, volume::LabelImage* labels, bool background) {
  const volume::ImageFrame& f = labels->frame;
  if (labels->voxels.size() != f.num_voxels() || f.num_voxels() == 0) return;
  const uint32_t nx = static_cast<uint32_t>(f.size[0]);
  // Per row, the first voxel at or after i not painted yet: next[o] == i while o is unpainted,
  // and painting i links it to i + 1 (nx: the row's end). Each ball walks only its rows and the
  // voxels it paints (path halving), so thousands of balls the size of the volume cost their
  // rows, not their voxels, each.
  std::vector<uint32_t> next(labels->voxels.size());
  for (size_t o = 0; o < next.size(); ++o) next[o] = static_cast<uint32_t>(o % nx);
  auto find = [&](size_t row, uint32_t i) {
    while (i < nx && next[row + i] != i) {
      const uint32_t up = next[row + i];
      next[row + i] = up < nx ? next[row + up] : up;
      i = next[row + i];
    }
    return i;
  };
  auto paint = [&](size_t row, uint32_t i, int32_t label) {
    labels->voxels[row + i] = label;
    next[row + i] = i + 1;
  };
  // Rows and slices painted through: a ball skips them without solving (4096 balls the size of
  // a 512³ volume would otherwise solve 10⁹ rows).
  const int ny = f.size[1], nz = f.size[2];
  std::vector<uint8_t> row_full(static_cast<size_t>(ny) * nz, 0);
  std::vector<int> rows_left(nz, ny);
  auto note_full = [&](int j, int k, size_t row) {
    uint8_t& full = row_full[static_cast<size_t>(k) * ny + j];
    if (!full && find(row, 0) == nx) {
      full = 1;
      --rows_left[k];
    }
  };
  for (const SphereSeed& s : seeds) {
    if (s.label < 0 || (s.label == 0 && !background)) continue;
    double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
    for (int c = 0; c < 8; ++c) {
      const volume::Point3 q = f.PhysicalToIndex({s.center.x + ((c & 1) ? s.radius : -s.radius),
                                                  s.center.y + ((c & 2) ? s.radius : -s.radius),
                                                  s.center.z + ((c & 4) ? s.radius : -s.radius)});
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], q[a]);
        hi[a] = std::max(hi[a], q[a]);
      }
    }
    int from[3], to[3];
    for (int a = 0; a < 3; ++a) {
      // NaN and out-of-range boxes clamp to the grid (an empty box when the ball misses it).
      from[a] = static_cast<int>(std::clamp(std::floor(lo[a]), 0.0, f.size[a] - 1.0));
      to[a] = static_cast<int>(std::clamp(std::ceil(hi[a]), 0.0, f.size[a] - 1.0));
    }
    auto inside = [&](int i, int j, int k) {
      return Norm(ToVec3(f.IndexToPhysical(i, j, k)) - s.center) < s.radius;
    };
    const volume::Point3 origin = f.IndexToPhysical(0, 0, 0), step = f.IndexToPhysical(1, 0, 0);
    const Vec3 u = ToVec3(step) - ToVec3(origin);  // One voxel along i, mm.
    const double a2 = Dot(u, u);
    for (int k = from[2]; k <= to[2]; ++k) {
      if (rows_left[k] == 0) continue;
      for (int j = from[1]; j <= to[1]; ++j) {
        if (row_full[static_cast<size_t>(k) * ny + j]) continue;
        // The row's voxels in the ball: |d + i·u| < r, an interval of i (the ball is convex),
        // its ends checked by the exact test.
        const Vec3 d = ToVec3(f.IndexToPhysical(0, j, k)) - s.center;
        const double b = Dot(d, u), c = Dot(d, d) - s.radius * s.radius;
        const double disc = b * b - a2 * c;
        if (!(disc >= 0) || !(a2 > 0)) continue;
        const double root = std::sqrt(disc);
        int i0 = static_cast<int>(std::clamp(std::ceil((-b - root) / a2), -1.0, 1.0 * nx));
        int i1 = static_cast<int>(std::clamp(std::floor((-b + root) / a2), -1.0, 1.0 * nx));
        i0 = std::max(i0, 0);
        i1 = std::min(i1, static_cast<int>(nx) - 1);
        while (i0 > 0 && inside(i0 - 1, j, k)) --i0;
        while (i0 <= i1 && !inside(i0, j, k)) ++i0;
        while (i1 + 1 < static_cast<int>(nx) && inside(i1 + 1, j, k)) ++i1;
        while (i1 >= i0 && !inside(i1, j, k)) --i1;
        if (i0 > i1) continue;
        const size_t row = f.Offset(0, j, k);
        for (uint32_t i = find(row, static_cast<uint32_t>(i0)); i <= static_cast<uint32_t>(i1);
             i = find(row, i + 1)) {
          paint(row, i, s.label);
        }
        note_full(j, k, row);
      }
    }
    const volume::Point3 c = f.PhysicalToIndex({s.center.x, s.center.y, s.center.z});
    int at[3];
    bool in_grid = true;
    for (int a = 0; a < 3; ++a) {
      in_grid &= c[a] > -0.5 && c[a] < f.size[a] - 0.5;  // False for NaN; lround(−0.5) is −1.
      at[a] = in_grid ? static_cast<int>(std::lround(c[a])) : 0;
    }
    if (in_grid) {
      const size_t row = f.Offset(0, at[1], at[2]);
      if (next[row + at[0]] == static_cast<uint32_t>(at[0])) {
        paint(row, static_cast<uint32_t>(at[0]), s.label);
        note_full(at[1], at[2], row);
      }
    }
  }
}

std::optional<volume::LabelImage> GrowRegions(const ImageForces& forces,
                                              const volume::LabelImage& start,
                                              const std::vector<int32_t>& labels,
                                              const ShouldStop& stop) {
  const volume::ImageFrame& f = start.frame;
  const size_t n = f.num_voxels();
  volume::LabelImage out = start;
  if (start.voxels.size() != n) return out;
  const int nc = forces.num_channels();
  for (int c = 0; c < nc; ++c) {
    if (forces.ModelImage(c).voxels.size() != n) return out;  // Not the image's grid.
  }
  // Candidates: the background, then the materials; their models per channel. A channel no
  // candidate has a model of says nothing; a candidate without a model on a channel that others
  // read fits nothing there.
  std::vector<int32_t> candidates = {0};
  for (const int32_t l : labels) {
    if (l > 0 && std::find(candidates.begin(), candidates.end(), l) == candidates.end()) {
      candidates.push_back(l);
    }
  }
  const size_t nl = candidates.size();
  std::vector<const IntensityModel*> model(nl * nc, nullptr);
  std::vector<uint8_t> channel_used(nc, 0);
  for (size_t li = 0; li < nl; ++li) {
    for (int c = 0; c < nc; ++c) {
      model[li * nc + c] = forces.ModelOf(candidates[li], c);
      channel_used[c] |= model[li * nc + c] != nullptr;
    }
  }
  constexpr double kInf = std::numeric_limits<double>::infinity();
  // The best-fitting label of a voxel, computed when first needed (kUnknown until then).
  constexpr int32_t kUnknown = -1;
  std::vector<int32_t> best(n, kUnknown);
  auto energy = [&](size_t li, size_t o) {
    double e = 0;
    for (int c = 0; c < nc && e < kInf; ++c) {
      if (!channel_used[c]) continue;
      const IntensityModel* m = model[li * nc + c];
      e += m ? m->Energy(forces.ModelImage(c).voxels[o]) : kInf;
    }
    return e;
  };
  auto best_at = [&](size_t o) {
    if (best[o] != kUnknown) return best[o];
    int32_t winner = 0;
    double lowest = kInf;
    for (size_t li = 0; li < nl; ++li) {
      const double e = energy(li, o);
      // Strictly lower: ties (and NaN intensities) stay with the background.
      if (e < lowest) {
        lowest = e;
        winner = candidates[li];
      }
    }
    return best[o] = winner;
  };
  std::deque<size_t> queue;
  for (size_t o = 0; o < n; ++o) {
    if (start.voxels[o] > 0) queue.push_back(o);
  }
  const size_t sx = 1, sy = static_cast<size_t>(f.size[0]),
               sz = static_cast<size_t>(f.size[0]) * f.size[1];
  size_t popped = 0;
  while (!queue.empty()) {
    if ((++popped & ((size_t{1} << 20) - 1)) == 0 && StopNow(stop)) return std::nullopt;
    const size_t o = queue.front();
    queue.pop_front();
    const int32_t l = out.voxels[o];
    const int i = static_cast<int>(o % sy), j = static_cast<int>((o / sy) % f.size[1]),
              k = static_cast<int>(o / sz);
    const size_t next[6] = {o - sx, o + sx, o - sy, o + sy, o - sz, o + sz};
    const bool ok[6] = {i > 0, i + 1 < f.size[0], j > 0, j + 1 < f.size[1],
                        k > 0, k + 1 < f.size[2]};
    for (int d = 0; d < 6; ++d) {
      if (!ok[d]) continue;
      const size_t u = next[d];
      if (out.voxels[u] != 0 || best_at(u) != l) continue;
      out.voxels[u] = l;
      queue.push_back(u);
    }
  }
  // Pockets: background voxels the background outside cannot reach (face-adjacent background
  // voxels from the grid's faces) lie inside the materials — a sulcus' partial-volume CSF
  // within the cortex, a ventricle within white matter, noise specks. Each goes to the
  // material that fits it best, unless the background fits it better by more than
  // kPocketMargin (a real cavity: air in a hollow organ). The deformable model could never
  // open such a pocket later, nor close one: it is decided here.
  std::vector<uint8_t> outside(n, 0);
  queue.clear();
  for (int k = 0; k < f.size[2]; ++k) {
    for (int j = 0; j < f.size[1]; ++j) {
      for (int i = 0; i < f.size[0]; ++i) {
        const bool face = i == 0 || j == 0 || k == 0 || i + 1 == f.size[0] || j + 1 == f.size[1] ||
                          k + 1 == f.size[2];
        const size_t o = f.Offset(i, j, k);
        if (face && out.voxels[o] == 0) {
          outside[o] = 1;
          queue.push_back(o);
        }
      }
    }
  }
  while (!queue.empty()) {
    if ((++popped & ((size_t{1} << 20) - 1)) == 0 && StopNow(stop)) return std::nullopt;
    const size_t o = queue.front();
    queue.pop_front();
    const int i = static_cast<int>(o % sy), j = static_cast<int>((o / sy) % f.size[1]),
              k = static_cast<int>(o / sz);
    const size_t next[6] = {o - sx, o + sx, o - sy, o + sy, o - sz, o + sz};
    const bool ok[6] = {i > 0, i + 1 < f.size[0], j > 0, j + 1 < f.size[1],
                        k > 0, k + 1 < f.size[2]};
    for (int d = 0; d < 6; ++d) {
      if (!ok[d] || outside[next[d]] || out.voxels[next[d]] != 0) continue;
      outside[next[d]] = 1;
      queue.push_back(next[d]);
    }
  }
  for (size_t o = 0; o < n; ++o) {
    if (out.voxels[o] != 0 || outside[o]) continue;
    if ((o & ((size_t{1} << 20) - 1)) == 0 && StopNow(stop)) return std::nullopt;
    int32_t winner = 0;
    double lowest = kInf;
    for (size_t li = 1; li < nl; ++li) {
      const double e = energy(li, o);
      if (e < lowest) {
        lowest = e;
        winner = candidates[li];
      }
    }
    if (lowest - energy(0, o) <= kPocketMargin) out.voxels[o] = winner;
  }
  return out;
}

std::optional<volume::LabelImage> CompeteSeeds(const ImageForces& forces,
                                               const volume::LabelImage& sources,
                                               const ShouldStop& stop) {
  const volume::ImageFrame& f = sources.frame;
  const size_t n = f.num_voxels();
  volume::LabelImage out;
  out.frame = f;
  out.voxels.assign(n, 0);
  if (sources.voxels.size() != n) return out;
  // The seeds themselves, where the competition cannot run (more voxels than its 32-bit queue
  // entries address: beyond the server's limit).
  for (size_t o = 0; o < n; ++o) out.voxels[o] = std::max(sources.voxels[o], 0);
  if (n > std::numeric_limits<uint32_t>::max()) return out;
  const int nc = forces.num_channels();
  std::vector<const float*> channel(nc);
  std::vector<float> scale(nc);
  for (int c = 0; c < nc; ++c) {
    const volume::Volume& v = forces.channel(c);
    if (v.voxels.size() != n) return out;  // Not the image's grid.
    channel[c] = v.voxels.data();
    const double noise = NoiseSigma(v);
    // A noiseless channel (a synthetic image): its steps count in its own units.
    scale[c] = static_cast<float>(noise > 0 && std::isfinite(noise) ? 1 / noise : 1.0);
  }
  // Dijkstra's algorithm with lazy deletion: (cost, offset) entries, least cost first and, at
  // equal costs, the smaller offset.
  using Entry = std::pair<float, uint32_t>;
  std::priority_queue<Entry, std::vector<Entry>, std::greater<Entry>> queue;
  std::vector<float> cost(n, std::numeric_limits<float>::infinity());
  const int nx = f.size[0], ny = f.size[1], nz = f.size[2];
  const size_t sy = static_cast<size_t>(nx), sz = sy * ny;
  // The seeds' voxels cost 0; only those with a neighbour outside the seeds start the queue
  // (balls as large as the volume would otherwise queue every voxel).
  for (size_t o = 0; o < n; ++o) {
    if (sources.voxels[o] < 0) continue;
    cost[o] = 0;
    const int i = static_cast<int>(o % sy), j = static_cast<int>((o / sy) % ny),
              k = static_cast<int>(o / sz);
    const bool frontier =
        (i > 0 && sources.voxels[o - 1] < 0) || (i + 1 < nx && sources.voxels[o + 1] < 0) ||
        (j > 0 && sources.voxels[o - sy] < 0) || (j + 1 < ny && sources.voxels[o + sy] < 0) ||
        (k > 0 && sources.voxels[o - sz] < 0) || (k + 1 < nz && sources.voxels[o + sz] < 0);
    if (frontier) queue.push({0.0f, static_cast<uint32_t>(o)});
  }
  size_t visited = 0;
  while (!queue.empty()) {
    // Not a structured binding: the lambda below captures them (C++17 forbids it; clang says so).
    const float c0 = queue.top().first;
    const uint32_t o = queue.top().second;
    queue.pop();
    if (c0 > cost[o]) continue;  // A stale entry: o was reached cheaper since.
    if ((++visited & ((1 << 20) - 1)) == 0 && stop && stop()) return std::nullopt;
    const int i = static_cast<int>(o % sy), j = static_cast<int>((o / sy) % ny),
              k = static_cast<int>(o / sz);
    auto relax = [&](size_t p) {
      float step = 0;
      for (int c = 0; c < nc; ++c) step += std::fabs(channel[c][p] - channel[c][o]) * scale[c];
      const float next = c0 + step;
      if (next < cost[p]) {  // False for NaN intensities: such a voxel is never entered.
        cost[p] = next;
        out.voxels[p] = out.voxels[o];
        queue.push({next, static_cast<uint32_t>(p)});
      }
    };
    if (i > 0) relax(o - 1);
    if (i + 1 < nx) relax(o + 1);
    if (j > 0) relax(o - sy);
    if (j + 1 < ny) relax(o + sy);
    if (k > 0) relax(o - sz);
    if (k + 1 < nz) relax(o + sz);
  }
  return out;
}
}  // namespace ddm::engine

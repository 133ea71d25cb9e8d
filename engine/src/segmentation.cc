// Segmentation driver: levels, re-estimation, convergence windows and caps.
#include "ddm/engine/segmentation.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <map>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "ddm/engine/seed_growth.h"
#include "ddm/engine/status_macros.h"

namespace ddm::engine {
namespace {

// The convergence window compares volumes only.

// The longest convergence window (ConvergenceOptions::window, coarse_window), iterations.
constexpr int kMaxWindow = 64;

// The convergence window at a coarse level or at the final one, iterations.
int WindowAt(const ConvergenceOptions& c, bool coarse) {
  return coarse && c.coarse_window > 0 ? c.coarse_window : c.window;
}
constexpr SnapshotParts kVolumesOnly{/*mesh=*/false, /*topology=*/false};

// Passes the image forces through and adds each vertex's velocity displacement to `moved`'s
// sum for its id: its normal component (tangential sliding does not change the shape), or all of
// it on junctions where facets of several label pairs meet. In floats (plenty for a tolerance
// of steps), rounded as they are recorded: a checkpoint stores them exactly. What is recorded is
// the move the model makes, inside `domain`: a front pressed against the volume's box (an organ
// cut by the field of view) stands still there, and must not look as if it were moving.
class RecordingVelocity final : public VelocityModel {
 public:
  RecordingVelocity(const ImageForces& forces, const Box3& domain,
                    Segmentation::Displacements* moved)
      : forces_(forces), domain_(domain), moved_(moved) {}
  absl::Status Displacements(const InterfaceMesh& mesh, double t, double dt,
                             std::vector<Vec3>* displacement) const override {
    DDM_RETURN_IF_ERROR(forces_.Displacements(mesh, t, dt, displacement));
    const size_t n = mesh.num_vertices();
    normals_.assign(n, Vec3{});
    pairs_.assign(n, {-1, -1});
    junction_.assign(n, 0);
    for (size_t t = 0; t < mesh.num_triangles(); ++t) {
      const auto& tri = mesh.triangles[t];
      const Vec3 nrm = Cross(mesh.positions[tri[1]] - mesh.positions[tri[0]],
                             mesh.positions[tri[2]] - mesh.positions[tri[0]]);
      for (const uint32_t v : tri) {
        normals_[v] += nrm;
        if (pairs_[v][0] < 0) pairs_[v] = mesh.triangle_labels[t];
        junction_[v] |= pairs_[v] != mesh.triangle_labels[t];
      }
    }
    // Merged into the sums so far; both lists by ascending id (the mesh's order).
    Segmentation::Displacements& sum = *moved_;
    merged_.ids.clear();
    merged_.d.clear();
    size_t j = 0;
    for (size_t i = 0; i < n; ++i) {
      const Vec3 d = domain_.Clamp(mesh.positions[i] + (*displacement)[i]) - mesh.positions[i];
      const double len = Norm(normals_[i]);
      Vec3 m = d;
      if (!junction_[i] && len > 0) {
        const Vec3 u = normals_[i] * (1.0 / len);
        m = u * Dot(d, u);
      }
      const uint64_t id = mesh.ids[i];
      for (; j < sum.ids.size() && sum.ids[j] < id; ++j) {
        merged_.ids.push_back(sum.ids[j]);
        merged_.d.push_back(sum.d[j]);
      }
      std::array<float, 3> f = {static_cast<float>(m.x), static_cast<float>(m.y),
                                static_cast<float>(m.z)};
      if (j < sum.ids.size() && sum.ids[j] == id) {
        for (int k = 0; k < 3; ++k) f[k] += sum.d[j][k];
        ++j;
      }
      merged_.ids.push_back(id);
      merged_.d.push_back(f);
    }
    for (; j < sum.ids.size(); ++j) {
      merged_.ids.push_back(sum.ids[j]);
      merged_.d.push_back(sum.d[j]);
    }
    std::swap(sum, merged_);
    return absl::OkStatus();
  }

 private:
  const ImageForces& forces_;
  const Box3 domain_;
  Segmentation::Displacements* moved_;
  mutable Segmentation::Displacements merged_;
  mutable std::vector<Vec3> normals_;
  mutable std::vector<std::array<int32_t, 2>> pairs_;
  mutable std::vector<uint8_t> junction_;
};

// The materials with a region now: the labels on the interface mesh.
std::set<int32_t> PresentMaterials(const InterfaceMesh& mesh) {
  std::set<int32_t> present;
  for (const auto& l : mesh.triangle_labels) {
    for (const int32_t x : l) {
      if (x > 0) present.insert(x);
    }
  }
  return present;
}

absl::Status ValidateOptions(const SegmentationOptions& o, const volume::Volume& image) {
  DDM_RETURN_IF_ERROR(image.frame.Validate("volume"));
  if (image.voxels.size() != image.frame.num_voxels()) {
    return absl::InvalidArgumentError("volume: voxel count does not match its size");
  }
  for (int a = 0; a < 3; ++a) {
    if (image.frame.size[a] < 2) {
      return absl::InvalidArgumentError(absl::StrCat(
          "volume: ", image.frame.size[0], "×", image.frame.size[1], "×", image.frame.size[2],
          " voxels, one slice along axis ", std::string(1, "ijk"[a]),
          ": a 3D segmentation needs at least 2 voxels along every axis"));
    }
  }
  if (!std::isfinite(o.edge_length) || o.edge_length < 0) {
    return absl::InvalidArgumentError("edge_length must be finite and >= 0");
  }
  // No edge shorter than 1/10 of a voxel: finer sampling sees nothing more of the image and
  // only costs memory (an adaptive min_edge of 1e-6 mm filled 14 GB in one iteration; 1/100 of
  // a voxel still grew a 3 mm seed to millions of vertices).
  const auto& sp = image.frame.spacing;
  const double floor = 0.1 * std::min({sp[0], sp[1], sp[2]});
  auto check_floor = [&](double h, const std::string& field) {
    if (h > 0 && h < floor) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s (%g mm) must be at least 1/10 of the smallest voxel spacing (%g mm)",
                          field, h, floor));
    }
    return absl::OkStatus();
  };
  DDM_RETURN_IF_ERROR(check_floor(o.edge_length, "edge_length"));
  for (size_t i = 0; i < o.coarse_levels.size(); ++i) {
    DDM_RETURN_IF_ERROR(check_floor(o.coarse_levels[i], absl::StrCat("coarse_levels[", i, "]")));
  }
  for (size_t i = 0; i < o.sizing_regions.size(); ++i) {
    DDM_RETURN_IF_ERROR(check_floor(o.sizing_regions[i].edge_length,
                                    absl::StrCat("sizing_regions[", i, "].edge_length")));
  }
  if (o.adaptive.enabled)
    DDM_RETURN_IF_ERROR(check_floor(o.adaptive.min_edge, "adaptive.min_edge"));
  for (size_t i = 0; i < o.coarse_levels.size(); ++i) {
    if (!std::isfinite(o.coarse_levels[i]) || o.coarse_levels[i] <= 0) {
      return absl::InvalidArgumentError(absl::StrCat("coarse_levels[", i, "] must be > 0"));
    }
  }
  for (size_t i = 0; i < o.sizing_regions.size(); ++i) {
    const SizingRegion& r = o.sizing_regions[i];
    if (!std::isfinite(r.edge_length) || r.edge_length <= 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("sizing_regions[", i, "].edge_length must be > 0"));
    }
    if (!IsFinite(r.box.lo) || !IsFinite(r.box.hi) || !IsFinite(r.normal) ||
        !std::isfinite(r.offset)) {
      return absl::InvalidArgumentError(absl::StrCat("sizing_regions[", i, "] must be finite"));
    }
  }
  if (o.adaptive.enabled) {
    const auto& a = o.adaptive;
    if (!std::isfinite(a.min_edge) || a.min_edge <= 0 || !std::isfinite(a.max_edge) ||
        a.max_edge < a.min_edge) {
      return absl::InvalidArgumentError("adaptive: need 0 < min_edge <= max_edge");
    }
    if (!std::isfinite(a.accuracy) || a.accuracy <= 0) {
      return absl::InvalidArgumentError("adaptive.accuracy must be > 0");
    }
  }
  if (!std::isfinite(o.step) || o.step <= 0 || o.step > 2) {
    return absl::InvalidArgumentError(absl::StrCat("step must be in (0, 2] (got ", o.step, ")"));
  }
  if (!std::isfinite(o.coarse_step) || o.coarse_step < 0 || o.coarse_step > 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("coarse_step must be in [0, 2] (got ", o.coarse_step, ")"));
  }
  if (o.reestimate_every < 0) return absl::InvalidArgumentError("reestimate_every must be >= 0");
  const ConvergenceOptions& c = o.convergence;
  // The window keeps one set of sums per iteration (20 bytes per vertex each): bounded.
  if (c.window < 1 || c.window > kMaxWindow) {
    return absl::InvalidArgumentError(
        absl::StrCat("convergence.window must be in [1, ", kMaxWindow, "]"));
  }
  if (c.check_every < 1) {
    return absl::InvalidArgumentError("convergence.check_every must be >= 1");
  }
  if (c.coarse_window < 0 || c.coarse_window > kMaxWindow) {
    return absl::InvalidArgumentError(
        absl::StrCat("convergence.coarse_window must be in [0, ", kMaxWindow, "] (0: window)"));
  }
  if (!std::isfinite(c.displacement_tolerance) || c.displacement_tolerance < 0) {
    return absl::InvalidArgumentError("convergence.displacement_tolerance must be >= 0");
  }
  if (!std::isfinite(c.volume_tolerance) || c.volume_tolerance < 0) {
    return absl::InvalidArgumentError("convergence.volume_tolerance must be >= 0");
  }
  if (!(c.outlier_fraction >= 0 && c.outlier_fraction < 1)) {
    return absl::InvalidArgumentError("convergence.outlier_fraction must be in [0, 1)");
  }
  if (!std::isfinite(c.coarse_displacement_tolerance) || c.coarse_displacement_tolerance < 0) {
    return absl::InvalidArgumentError("convergence.coarse_displacement_tolerance must be >= 0");
  }
  if (!std::isfinite(c.coarse_volume_tolerance) || c.coarse_volume_tolerance < 0) {
    return absl::InvalidArgumentError("convergence.coarse_volume_tolerance must be >= 0");
  }
  if (c.max_iterations < 1) {
    return absl::InvalidArgumentError("convergence.max_iterations must be >= 1");
  }
  if (c.max_vertices < 1)
    return absl::InvalidArgumentError("convergence.max_vertices must be >= 1");
  if (!(c.max_seconds > 0))
    return absl::InvalidArgumentError("convergence.max_seconds must be > 0");
  return absl::OkStatus();
}

absl::Status ValidateModelLabels(const SegmentationOptions& o, const std::set<int32_t>& labels) {
  for (size_t i = 0; i < o.forces.intensity_models.size(); ++i) {
    const int32_t l = o.forces.intensity_models[i].label;
    if (l != 0 && labels.count(l) == 0) {
      return absl::InvalidArgumentError(absl::StrCat("forces.intensity_models[", i, "].label ", l,
                                                     " is not the label of any seed"));
    }
  }
  return absl::OkStatus();
}

// The default final edge length, in voxels (of the smallest spacing). At 2 voxels the chords of
// a 7.7 mm tube cut 1.7 % of its volume off (tori 128³: Dice 0.989); at 1.5, 0.994.
constexpr double kDefaultEdgeVoxels = 1.5;

std::vector<double> ChooseLevels(const SegmentationOptions& o, const volume::ImageFrame& frame,
                                 const std::vector<SphereSeed>& materials);

// Whether FromSeeds grows the seeds' regions on the voxel grid first: the seeds are too small
// for any automatic coarse level (a seed in a thin structure) or background seeds are given
// (then all the seeds compete), no level is given, and the region term alone decides where a
// region goes (no balloon pushes it on). Seeds large enough for
// coarse levels keep them: a flood on voxels follows every partial-volume bridge out of an
// object, a coarse mesh does not see them.
bool GrowthApplies(const SegmentationOptions& o, const volume::ImageFrame& frame,
                   const std::vector<SphereSeed>& materials, bool background_seeds) {
  if (!o.grow_seeds || !(o.forces.region_weight > 0) || !o.coarse_levels.empty()) return false;
  for (const auto& [label, speed] : o.forces.balloon) {
    if (speed != 0) return false;
  }
  if (background_seeds) return true;  // The seeds compete (CompeteSeeds).
  SegmentationOptions automatic = o;
  automatic.automatic_levels = true;
  return ChooseLevels(automatic, frame, materials).size() == 1;
}

// The options with the region term's smoothing capped by the seeds (region_sigma_per_seed_radius
// times the smallest material seed's radius). FromSeeds and FromState (given the seeds again as
// examples.seeds) apply it alike, so that a resumed session reads the same smoothed image.
SegmentationOptions WithSeedScale(const SegmentationOptions& o,
                                  const std::vector<SphereSeed>& materials) {
  SegmentationOptions out = o;
  if (!(o.region_sigma_per_seed_radius > 0)) return out;
  for (const SphereSeed& seed : materials) {
    if (seed.label > 0 && seed.radius > 0) {
      out.forces.region_sigma =
          std::min(out.forces.region_sigma, o.region_sigma_per_seed_radius * seed.radius);
    }
  }
  return out;
}

// The levels' edge lengths, coarsest first, the final one last (mm). The final edge length is
// options.edge_length, or 1.5 times the smallest voxel spacing but not more than the smallest
// material seed's radius (not less than the spacing): a seed of a thin structure is a sphere of
// a few edges, not a tetrahedron. The coarse levels are options.coarse_levels; when there are
// none and automatic_levels is on (seeds only), doublings of the final edge length while they
// stay within half the smallest seed's radius (a seed is then a sphere of a few edges; one that
// still vanishes at a coarse level — on a real T1 scan a 15 mm brain seed did at 6 mm — sends
// the run back to that level's start, at the next level: RollBackLevel) and 1/24 of the
// volume's smallest extent (the coarsest mesh still sees the anatomy).

std::vector<double> ChooseLevels(const SegmentationOptions& o, const volume::ImageFrame& frame,
                                 const std::vector<SphereSeed>& materials) {
  const auto& sp = frame.spacing;
  const double voxel = std::min({sp[0], sp[1], sp[2]});
  double r_min = std::numeric_limits<double>::infinity();
  for (const SphereSeed& seed : materials) r_min = std::min(r_min, seed.radius);
  double h = o.edge_length;
  if (!(h > 0)) h = std::clamp(r_min, voxel, kDefaultEdgeVoxels * voxel);
  std::vector<double> levels = o.coarse_levels;
  if (levels.empty() && o.automatic_levels && !materials.empty()) {
    double extent = std::numeric_limits<double>::infinity();
    for (int a = 0; a < 3; ++a) extent = std::min(extent, frame.size[a] * sp[a]);
    const double limit = std::min(0.5 * r_min, extent / 24);
    for (double c = 2 * h; c <= limit && levels.size() < 8; c *= 2) {
      levels.insert(levels.begin(), c);
    }
  }
  levels.push_back(h);
  return levels;
}

ModelOptions ModelOptionsFor(const volume::Volume& image, const std::vector<double>& levels) {
  ModelOptions m;
  m.domain = BoundsOf(image.frame);
  m.edge_length = std::min(levels.front(), 0.5 * m.domain.Diagonal());
  return m;
}

// The smallest edge length the model will have, mm (the final level, and the regions that
// refine it): a start that the final level could not hold is refused before it is built, even
// when the coarse levels would hold it for a while.
double FinestEdgeLength(const SegmentationOptions& o, const std::vector<double>& levels) {
  double h = levels.back();
  for (const SizingRegion& r : o.sizing_regions) h = std::min(h, r.edge_length);
  return h;
}

// Refuses, before anything is built, a start whose interface (of area `area` mm², sampled at
// edge length `h`) would already exceed the vertex cap: a tiny edge length on a large seed once
// kept a thread busy past every deadline.
absl::Status CheckInitialVertices(const char* what, double area, double h, int64_t max_vertices) {
  const double estimate = area / (std::sqrt(3.0) / 2 * h * h);
  if (!std::isfinite(estimate)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: the interface (%.3g mm² at an edge length of %.3g mm) gives no usable sampling", what,
        area, h));
  }
  if (!(estimate <= static_cast<double>(max_vertices))) {
    return absl::ResourceExhaustedError(absl::StrFormat(
        "%s: the initial interface (%.3g mm² at an edge length of %.3g mm) needs about %.3g "
        "vertices, over convergence.max_vertices (%d); use a larger edge length or smaller seeds",
        what, area, h, estimate, max_vertices));
  }
  return absl::OkStatus();
}

// A label image's boundary area, mm²: the voxel faces between different labels over √3 (their
// area overestimates the smooth surface's by at most √3).
double BoundaryArea(const volume::LabelImage& labels) {
  const auto& f = labels.frame;
  const double face[3] = {f.spacing[1] * f.spacing[2], f.spacing[0] * f.spacing[2],
                          f.spacing[0] * f.spacing[1]};
  double area = 0;
  for (int k = 0; k < f.size[2]; ++k) {
    for (int j = 0; j < f.size[1]; ++j) {
      for (int i = 0; i < f.size[0]; ++i) {
        const int32_t l = labels.At(i, j, k);
        if (i + 1 < f.size[0] && labels.At(i + 1, j, k) != l) area += face[0];
        if (j + 1 < f.size[1] && labels.At(i, j + 1, k) != l) area += face[1];
        if (k + 1 < f.size[2] && labels.At(i, j, k + 1) != l) area += face[2];
      }
    }
  }
  return area / std::sqrt(3.0);
}

// The examples' checks: a valid frame, labels in range, no example of a material that has no
// region (it could never grow), and at least one labelled voxel inside the volume.
absl::Status ValidateExamples(const ExampleOptions& e, const volume::Volume& image,
                              const std::set<int32_t>& labels) {
  const Box3 bounds = BoundsOf(image.frame);
  for (size_t i = 0; i < e.balls.size(); ++i) {
    const SphereSeed& b = e.balls[i];
    if (!IsFinite(b.center) || !bounds.Contains(b.center)) {
      return absl::InvalidArgumentError(
          absl::StrCat("examples.balls[", i, "].center must be inside the volume"));
    }
    if (!(b.radius > 0) || !std::isfinite(b.radius)) {
      return absl::InvalidArgumentError(absl::StrCat("examples.balls[", i, "].radius must be > 0"));
    }
    if (b.label < 0 || b.label > kMaxLabel || (b.label > 0 && labels.count(b.label) == 0)) {
      return absl::InvalidArgumentError(absl::StrCat("examples.balls[", i, "].label ", b.label,
                                                     " is neither 0 nor the label of a seed"));
    }
  }
  if (!e.image) return absl::OkStatus();
  const volume::LabelImage& x = *e.image;
  DDM_RETURN_IF_ERROR(x.frame.Validate("examples"));
  if (x.voxels.size() != x.frame.num_voxels()) {
    return absl::InvalidArgumentError(absl::StrCat("examples: ", x.voxels.size(),
                                                   " voxels for a grid of ", x.frame.num_voxels()));
  }
  int64_t inside = 0;
  const auto& f = x.frame;
  for (int k = 0; k < f.size[2]; ++k) {
    for (int j = 0; j < f.size[1]; ++j) {
      for (int i = 0; i < f.size[0]; ++i) {
        const int32_t l = x.At(i, j, k);
        if (l < 0) continue;
        if (l > kMaxLabel || (l > 0 && labels.count(l) == 0)) {
          return absl::InvalidArgumentError(
              absl::StrCat("examples: label ", l, " (voxel ", i, ", ", j, ", ", k,
                           ") is neither 0 nor the label of a seed or an initial region"));
        }
        if (bounds.Contains(ToVec3(f.IndexToPhysical(i, j, k)))) ++inside;
      }
    }
  }
  if (inside == 0) {
    return absl::InvalidArgumentError(
        "examples: no labelled voxel lies inside the volume (another frame, or nothing labelled; "
        "negative voxels are unknown)");
  }
  return absl::OkStatus();
}

// The raw intensities of the examples (the nearest image voxel to each example voxel's centre,
// and the image voxels inside the balls), per label, at most kMaxExamples per label (an even
// subsample).
// `total_visits` > 0 bounds the voxels all balls together visit (seeds: thousands of them must
// not cost thousands of budgets), `max_kept` the samples kept per label.
std::map<int32_t, std::vector<float>> ExampleSamples(const volume::Volume& image,
                                                     const ExampleOptions& e,
                                                     double total_visits = 0,
                                                     size_t max_kept = size_t{1} << 16) {
  const size_t kMaxExamples = max_kept;
  std::map<int32_t, std::vector<float>> out;
  const volume::ImageFrame& g = image.frame;
  auto sample = [&](const volume::Point3& p, std::vector<float>* to) {
    const volume::Point3 c = g.PhysicalToIndex(p);
    for (int a = 0; a < 3; ++a) {
      if (!(c[a] >= -0.5 && c[a] < g.size[a] - 0.5)) return;  // NaN too.
    }
    to->push_back(image.At(static_cast<int>(std::lround(c[0])), static_cast<int>(std::lround(c[1])),
                           static_cast<int>(std::lround(c[2]))));
  };
  if (e.image) {
    // Two passes: the labelled voxels per label, then an even subsample of them (a scribble is
    // sparse; a whole label image is not, and must not be held as samples).
    const auto& f = e.image->frame;
    std::map<int32_t, size_t> count;
    for (const int32_t l : e.image->voxels) {
      if (l >= 0) ++count[l];
    }
    std::map<int32_t, size_t> seen;
    for (int k = 0; k < f.size[2]; ++k) {
      for (int j = 0; j < f.size[1]; ++j) {
        for (int i = 0; i < f.size[0]; ++i) {
          const int32_t l = e.image->At(i, j, k);
          if (l < 0) continue;
          const size_t n = seen[l]++, of = count[l];
          // Keep voxel n of `of` when it starts a new one of kMaxExamples equal parts.
          if (of > kMaxExamples && (n * kMaxExamples) / of == ((n + 1) * kMaxExamples) / of) {
            continue;
          }
          sample(f.IndexToPhysical(i, j, k), &out[l]);
        }
      }
    }
  }
  // Balls: all of them together visit at most about 2^18 voxels per label (hundreds of balls as
  // large as the volume must not make the build scan the grid hundreds of times).
  std::map<int32_t, int> balls_of;
  for (const SphereSeed& b : e.balls) ++balls_of[b.label];
  const double diagonal = BoundsOf(g).Diagonal();
  for (const SphereSeed& b : e.balls) {
    const double radius = std::min(b.radius, diagonal);
    // The ball's box in index space (the 8 corners of its physical box).
    double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
    for (int c = 0; c < 8; ++c) {
      const volume::Point3 q = g.PhysicalToIndex({b.center.x + ((c & 1) ? radius : -radius),
                                                  b.center.y + ((c & 2) ? radius : -radius),
                                                  b.center.z + ((c & 4) ? radius : -radius)});
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], q[a]);
        hi[a] = std::max(hi[a], q[a]);
      }
    }
    int from[3], to[3];
    for (int a = 0; a < 3; ++a) {
      from[a] = static_cast<int>(std::clamp(std::floor(lo[a]), 0.0, g.size[a] - 1.0));
      to[a] = static_cast<int>(std::clamp(std::ceil(hi[a]), 0.0, g.size[a] - 1.0));
    }
    const double visited =
        (to[0] - from[0] + 1.0) * (to[1] - from[1] + 1.0) * (to[2] - from[2] + 1.0);
    double budget = std::max(64.0, static_cast<double>(1 << 18) / balls_of[b.label]);
    if (total_visits > 0) budget = std::min(budget, std::max(64.0, total_visits / e.balls.size()));
    const int stride = std::max(1, static_cast<int>(std::ceil(std::cbrt(visited / budget))));
    std::vector<float>& v = out[b.label];
    for (int k = from[2]; k <= to[2]; k += stride) {
      for (int j = from[1]; j <= to[1]; j += stride) {
        for (int i = from[0]; i <= to[0]; i += stride) {
          if (Norm(ToVec3(g.IndexToPhysical(i, j, k)) - b.center) < radius) {
            v.push_back(image.At(i, j, k));
          }
        }
      }
    }
  }
  for (auto it = out.begin(); it != out.end();) {
    std::vector<float>& v = it->second;
    if (v.empty()) {
      it = out.erase(it);
      continue;
    }
    if (v.size() > kMaxExamples) {
      std::vector<float> kept;
      kept.reserve(kMaxExamples);
      for (size_t i = 0; i < kMaxExamples; ++i) kept.push_back(v[i * v.size() / kMaxExamples]);
      v = std::move(kept);
    }
    ++it;
  }
  return out;
}

// For new segmentations only (a checkpoint taken before this rule still resumes): levels run
// coarsest first, each coarser than the next and than the final edge length.
absl::Status ValidateLevels(const SegmentationOptions& o, const volume::Volume& image) {
  const auto& sp = image.frame.spacing;
  const double final_h =
      o.edge_length > 0 ? o.edge_length : kDefaultEdgeVoxels * std::min({sp[0], sp[1], sp[2]});
  for (size_t i = 0; i < o.coarse_levels.size(); ++i) {
    const double next = i + 1 < o.coarse_levels.size() ? o.coarse_levels[i + 1] : final_h;
    if (!(o.coarse_levels[i] > next)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "coarse_levels[%d] (%g mm) must be coarser than the next level (%g mm): levels run "
          "coarsest first, down to edge_length",
          i, o.coarse_levels[i], next));
    }
  }
  return absl::OkStatus();
}

}  // namespace

const char* StopReasonName(StopReason reason) {
  switch (reason) {
    case StopReason::kRunning:
      return "running";
    case StopReason::kConverged:
      return "converged";
    case StopReason::kMaxIterations:
      return "max_iterations";
    case StopReason::kMaxVertices:
      return "max_vertices";
    case StopReason::kMaxTime:
      return "max_time";
  }
  return "unknown";
}

Segmentation::Segmentation(const volume::Volume& image, const SegmentationOptions& options)
    : image_(image), options_(options) {}

absl::StatusOr<std::unique_ptr<Segmentation>> Segmentation::FromSeeds(
    const volume::Volume& image, const std::vector<SphereSeed>& seeds,
    const SegmentationOptions& options, const ShouldStop& stop) {
  DDM_RETURN_IF_ERROR(ValidateOptions(options, image));
  DDM_RETURN_IF_ERROR(ValidateLevels(options, image));
  if (seeds.empty()) return absl::InvalidArgumentError("seeds: at least one seed is needed");
  const Box3 bounds = BoundsOf(image.frame);
  std::set<int32_t> labels;
  // Label-0 seeds are background seeds: they train and are not painted; with grow_seeds all the
  // seeds compete on the voxels first (GrowSeeds).
  std::vector<SphereSeed> materials;
  bool compete = false;  // Background seeds: with grow_seeds, all the seeds compete.
  SegmentationOptions with_examples = options;
  for (size_t i = 0; i < seeds.size(); ++i) {
    if (seeds[i].label < 0 || seeds[i].label > kMaxLabel) {
      return absl::InvalidArgumentError(absl::StrCat("seeds[", i, "].label must be in 0..",
                                                     kMaxLabel, " (0: a background example)"));
    }
    if (!(seeds[i].radius > 0) || !std::isfinite(seeds[i].radius)) {
      return absl::InvalidArgumentError(absl::StrCat("seeds[", i, "].radius must be > 0 mm"));
    }
    if (!IsFinite(seeds[i].center)) {
      return absl::InvalidArgumentError(absl::StrCat("seeds[", i, "].center must be finite"));
    }
    if (!bounds.Contains(seeds[i].center)) {
      return absl::InvalidArgumentError(
          absl::StrCat("seeds[", i, "].center (", seeds[i].center.x, ", ", seeds[i].center.y, ", ",
                       seeds[i].center.z, ") mm is outside the volume"));
    }
    if (seeds[i].label == 0) {
      compete = true;
      with_examples.examples.balls.push_back(seeds[i]);
    } else {
      labels.insert(seeds[i].label);
      materials.push_back(seeds[i]);
    }
  }
  if (materials.empty()) {
    return absl::InvalidArgumentError(
        "seeds: at least one seed of a material (label >= 1) is needed; label-0 seeds only "
        "train the background");
  }
  DDM_RETURN_IF_ERROR(ValidateModelLabels(options, labels));
  DDM_RETURN_IF_ERROR(ValidateExamples(with_examples.examples, image, labels));
  with_examples.examples.seeds = materials;
  std::unique_ptr<Segmentation> s(new Segmentation(image, WithSeedScale(with_examples, materials)));
  s->levels_ = ChooseLevels(options, image.frame, materials);
  const bool grow = GrowthApplies(options, image.frame, materials, compete);
  if (grow) {
    // The model starts from the grown regions, not from the balls: its edge length need not
    // fit the smallest ball, and the competition of the seeds did the coarse levels' work.
    if (!(options.edge_length > 0)) {
      const auto& sp = image.frame.spacing;
      s->levels_.back() = kDefaultEdgeVoxels * std::min({sp[0], sp[1], sp[2]});
    }
    s->levels_.erase(s->levels_.begin(), s->levels_.end() - 1);
  }
  const ModelOptions m = ModelOptionsFor(image, s->levels_);
  // A ball larger than the volume's diagonal labels the same voxels as one of that radius (the
  // centres are inside): the clamp keeps the sampling bounded.
  std::vector<SphereSeed> clamped = materials;
  double area = 0;
  for (SphereSeed& seed : clamped) {
    seed.radius = std::min(seed.radius, m.domain.Diagonal());
    area += 4 * M_PI * seed.radius * seed.radius;
  }
  DDM_RETURN_IF_ERROR(CheckInitialVertices("seeds", area, FinestEdgeLength(options, s->levels_),
                                           options.convergence.max_vertices));
  if (options.adaptive.enabled) {
    // Adaptive sizing may refine all of the seeds' surface down to min_edge at the last level.
    DDM_RETURN_IF_ERROR(CheckInitialVertices("adaptive.min_edge", area, options.adaptive.min_edge,
                                             options.convergence.max_vertices));
  }
  DDM_ASSIGN_OR_RETURN(std::unique_ptr<DeformableModel> model,
                       DeformableModel::FromSpheres(m, clamped, stop));
  std::vector<SphereSeed> all = materials;
  if (compete) {
    for (const SphereSeed& seed : seeds) {
      if (seed.label == 0) all.push_back(seed);
    }
  }
  DDM_RETURN_IF_ERROR(s->Init(std::move(model), stop, grow ? &all : nullptr));
  return s;
}

absl::StatusOr<std::unique_ptr<Segmentation>> Segmentation::FromLabels(
    const volume::Volume& image, const volume::LabelImage& initial,
    const SegmentationOptions& options, const ShouldStop& stop) {
  DDM_RETURN_IF_ERROR(ValidateOptions(options, image));
  DDM_RETURN_IF_ERROR(ValidateLevels(options, image));
  std::set<int32_t> labels;
  for (const int32_t l : initial.voxels) {
    if (l > 0) labels.insert(l);
  }
  if (labels.empty()) {
    return absl::InvalidArgumentError("initial_labels: no voxel has a label > 0");
  }
  DDM_RETURN_IF_ERROR(ValidateModelLabels(options, labels));
  DDM_RETURN_IF_ERROR(ValidateExamples(options.examples, image, labels));
  std::unique_ptr<Segmentation> s(new Segmentation(image, options));
  s->levels_ = ChooseLevels(options, image.frame, {});
  const ModelOptions m = ModelOptionsFor(image, s->levels_);
  if (initial.voxels.size() == initial.frame.num_voxels()) {
    DDM_RETURN_IF_ERROR(CheckInitialVertices("initial_labels", BoundaryArea(initial),
                                             FinestEdgeLength(options, s->levels_),
                                             options.convergence.max_vertices));
  }
  if (StopNow(stop)) return ConstructionStopped();
  DDM_ASSIGN_OR_RETURN(std::unique_ptr<DeformableModel> model,
                       DeformableModel::FromLabelImage(m, initial, stop));
  DDM_RETURN_IF_ERROR(s->Init(std::move(model), stop));
  return s;
}

absl::Status Segmentation::Init(std::unique_ptr<DeformableModel> model, const ShouldStop& stop,
                                const std::vector<SphereSeed>* grow_from) {
  DDM_RETURN_IF_ERROR(Attach(std::move(model), 0, stop));
  if (StopNow(stop)) return ConstructionStopped();
  forces_->EstimateModels(model_->Rasterize(estimation_grid_), PresentMaterials(model_->mesh()));
  if (StopNow(stop)) return ConstructionStopped();
  if (grow_from != nullptr) DDM_RETURN_IF_ERROR(GrowSeeds(*grow_from, stop));
  RestartWindow();
  SaveLevelStart();
  return absl::OkStatus();
}

absl::Status Segmentation::GrowSeeds(const std::vector<SphereSeed>& seeds, const ShouldStop& stop) {
  // Background seeds among them: all the seeds compete (CompeteSeeds), once.
  const bool compete =
      std::any_of(seeds.begin(), seeds.end(), [](const SphereSeed& s) { return s.label == 0; });
  volume::LabelImage start;
  start.frame = image_.frame;
  start.voxels.assign(image_.frame.num_voxels(), compete ? -1 : 0);
  PaintSeeds(seeds, &start, compete);
  std::set<int32_t> materials;
  for (const SphereSeed& s : seeds) {
    if (s.label > 0) materials.insert(s.label);
  }
  const std::vector<int32_t> labels(materials.begin(), materials.end());
  // The grown regions on the estimation grid (a sub-grid of the image's: every stride-th voxel).
  const int stride =
      static_cast<int>(std::lround(estimation_grid_.spacing[0] / image_.frame.spacing[0]));
  auto subsample = [&](const volume::LabelImage& full) {
    volume::LabelImage sub;
    sub.frame = estimation_grid_;
    sub.voxels.resize(estimation_grid_.num_voxels());
    const auto& g = estimation_grid_.size;
    for (int k = 0; k < g[2]; ++k) {
      for (int j = 0; j < g[1]; ++j) {
        for (int i = 0; i < g[0]; ++i) {
          sub.voxels[estimation_grid_.Offset(i, j, k)] =
              full.At(i * stride, j * stride, k * stride);
        }
      }
    }
    return sub;
  };
  volume::LabelImage grown;
  int64_t last = -1;
  for (int round = 0; round < kGrowthRounds; ++round) {
    std::optional<volume::LabelImage> g =
        compete ? CompeteSeeds(*forces_, start, stop) : GrowRegions(*forces_, start, labels, stop);
    if (!g) return ConstructionStopped();
    grown = std::move(*g);
    int64_t count = 0;
    for (const int32_t l : grown.voxels) count += l > 0;
    forces_->EstimateModels(subsample(grown), materials);
    if (StopNow(stop)) return ConstructionStopped();
    if (compete) {  // The competition does not read the models.
      std::vector<int32_t>().swap(start.voxels);
      break;
    }
    if (last >= 0 && std::abs(count - last) <= 0.01 * last) break;
    last = count;
  }
  DDM_RETURN_IF_ERROR(CheckInitialVertices("seeds (grown on the voxel grid)", BoundaryArea(grown),
                                           FinestEdgeLength(options_, levels_),
                                           options_.convergence.max_vertices));
  DDM_ASSIGN_OR_RETURN(
      model_, DeformableModel::FromLabelImage(ModelOptionsFor(image_, levels_), grown, stop));
  ApplyLevel();
  return absl::OkStatus();
}

void Segmentation::SaveLevelStart() {
  if (level_ + 1 >= static_cast<int>(levels_.size())) {
    level_start_.reset();
    return;
  }
  const std::set<int32_t> present = PresentMaterials(model_->mesh());
  level_start_ = LevelStart{model_->ExportState(), forces_->models(),
                            std::vector<int32_t>(present.begin(), present.end())};
}

absl::Status Segmentation::RollBackLevel() {
  // The model as the level began, with the iteration count, time and ids going on (snapshots'
  // iterations only increase; a vertex id is never given twice).
  ModelState s = level_start_->model;
  const ModelState now = model_->ExportState();
  s.iteration = now.iteration;
  s.time = now.time;
  s.next_id = std::max(s.next_id, now.next_id);
  DDM_ASSIGN_OR_RETURN(model_, DeformableModel::FromState(ModelOptionsFor(image_, levels_), s));
  forces_->RestoreModels(level_start_->models);
  ++level_;
  ApplyLevel();
  RestartWindow();
  convergence_ = {};  // A new level: nothing measured yet.
  if (level_ + 1 < static_cast<int>(levels_.size())) {
    level_start_->model = std::move(s);  // The next level starts there too.
  } else {
    level_start_.reset();
  }
  return absl::OkStatus();
}

absl::Status Segmentation::Attach(std::unique_ptr<DeformableModel> model, int level,
                                  const ShouldStop& stop) {
  model_ = std::move(model);
  DDM_ASSIGN_OR_RETURN(forces_, ImageForces::Create(image_, options_.forces, stop));
  for (int c = 0; c < forces_->num_channels(); ++c) {
    // The channels share the grid: the same voxels, each channel's intensities.
    const volume::Volume& channel = forces_->channel(c);
    forces_->SetExamples(c, ExampleSamples(channel, options_.examples));
    // The seeds' voxels are a fallback for regions too small for the estimation grid: a few
    // thousand per label, 2^20 voxel visits for all the seeds together.
    forces_->SetSeedSamples(
        c, ExampleSamples(channel, ExampleOptions{nullptr, options_.examples.seeds, {}}, 1 << 20,
                          4096));
  }
  options_.examples.image.reset();  // Sampled: the image is not needed again.
  level_ = level;
  ApplyLevel();
  // Intensity statistics from about 2^18 voxels: a sub-grid with one stride along every axis.
  const volume::ImageFrame& f = image_.frame;
  const int stride = std::max(
      1, static_cast<int>(std::ceil(std::cbrt(static_cast<double>(f.num_voxels()) / (1 << 18)))));
  estimation_grid_ = f;
  for (int a = 0; a < 3; ++a) {
    estimation_grid_.size[a] = (f.size[a] + stride - 1) / stride;
    estimation_grid_.spacing[a] = f.spacing[a] * stride;
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<Segmentation>> Segmentation::FromState(
    const volume::Volume& image, const SegmentationOptions& options,
    const SegmentationState& state) {
  DDM_RETURN_IF_ERROR(ValidateOptions(options, image));
  std::unique_ptr<Segmentation> s(
      new Segmentation(image, WithSeedScale(options, options.examples.seeds)));
  // The levels it started with (a checkpoint from before they were kept: the options' own).
  const auto& sp = image.frame.spacing;
  const double voxel = std::min({sp[0], sp[1], sp[2]});
  s->levels_ = state.levels;
  if (s->levels_.empty()) {  // The rule those checkpoints were made with.
    s->levels_ = options.coarse_levels;
    s->levels_.push_back(options.edge_length > 0 ? options.edge_length : 2 * voxel);
  }
  for (size_t i = 0; i < s->levels_.size(); ++i) {
    const double h = s->levels_[i];
    // ValidateOptions' floor too: a tiny edge length once filled 14 GB in one iteration.
    if (!std::isfinite(h) || !(h >= 0.1 * voxel) || (i > 0 && !(h < s->levels_[i - 1])) ||
        s->levels_.size() > 64) {
      return absl::DataLossError("segmentation state: levels are not decreasing edge lengths");
    }
  }
  const ModelOptions m = ModelOptionsFor(image, s->levels_);
  if (state.level < 0 || state.level >= static_cast<int>(s->levels_.size())) {
    return absl::DataLossError(absl::StrCat("segmentation state: level ", state.level,
                                            " but the options have ", s->levels_.size()));
  }
  if (state.window.empty() &&
      (state.in_window < 0 || state.in_window >= options.convergence.window)) {
    return absl::DataLossError("segmentation state: in_window out of range");
  }
  // What Step() keeps: segments of at most a window's iterations (either window: an older
  // checkpoint's one segment was laid out for the final one), and past the oldest less than the
  // level's window (the coarse one below the last level).
  const int window =
      WindowAt(options.convergence, state.level + 1 < static_cast<int>(s->levels_.size()));
  const int longest = std::max(options.convergence.window, WindowAt(options.convergence, true));
  int64_t covered = 0;
  for (const WindowSegment& w : state.window) {
    if (w.iterations < 0 || w.iterations > longest) {
      return absl::DataLossError("segmentation state: a window segment's iterations out of range");
    }
    for (const auto& [id, d] : w.moved) {
      if (!IsFinite(d)) {
        return absl::DataLossError("segmentation state: a window segment's sum is not finite");
      }
    }
    covered += w.iterations;
  }
  if (state.window.size() > 1 && covered - state.window.front().iterations >= window) {
    return absl::DataLossError("segmentation state: the window covers too many iterations");
  }
  DDM_ASSIGN_OR_RETURN(std::unique_ptr<DeformableModel> model,
                       DeformableModel::FromState(m, state.model));
  DDM_RETURN_IF_ERROR(s->Attach(std::move(model), state.level));
  for (const IntensityModel& im : state.models) {
    if (im.channel < 0 || im.channel >= s->forces_->num_channels()) {
      return absl::DataLossError(absl::StrCat("segmentation state: a model of channel ", im.channel,
                                              " but the session reads ", s->forces_->num_channels(),
                                              " channels"));
    }
  }
  s->forces_->RestoreModels(state.models);
  s->window_.clear();
  auto restore = [&](int iterations, std::vector<std::pair<uint64_t, Vec3>> moved,
                     const std::vector<LabelStats>& start) {
    std::sort(moved.begin(), moved.end(),
              [](const auto& a, const auto& b) { return a.first < b.first; });
    Segment& w = s->window_.emplace_back();
    w.iterations = iterations;
    w.start = start;
    for (const auto& [id, d] : moved) {
      if (!w.moved.ids.empty() && w.moved.ids.back() == id) continue;  // A duplicate id.
      w.moved.ids.push_back(id);
      w.moved.d.push_back(
          {static_cast<float>(d.x), static_cast<float>(d.y), static_cast<float>(d.z)});
    }
  };
  // An older checkpoint: its window is one segment.
  if (state.window.empty()) restore(state.in_window, state.moved, state.window_start);
  for (const WindowSegment& w : state.window) restore(w.iterations, w.moved, w.start);
  s->stop_ = state.stop;
  s->seconds_ = state.seconds;
  if (state.level_start && state.level + 1 < static_cast<int>(s->levels_.size())) {
    for (const IntensityModel& im : state.level_start->models) {
      if (im.channel < 0 || im.channel >= s->forces_->num_channels()) {
        return absl::DataLossError("segmentation state: a level-start model of another channel");
      }
    }
    // Rebuilt now, so that a state that does not fit is refused here, not at a rollback.
    DDM_RETURN_IF_ERROR(DeformableModel::FromState(m, state.level_start->model).status());
    s->level_start_ = state.level_start;
  }
  return s;
}

SegmentationState Segmentation::ExportState() const {
  SegmentationState s;
  s.model = model_->ExportState();
  s.level = level_;
  s.levels = levels_;
  for (const Segment& w : window_) {
    WindowSegment& out = s.window.emplace_back();
    out.iterations = w.iterations;
    out.moved.reserve(w.moved.ids.size());
    for (size_t i = 0; i < w.moved.ids.size(); ++i) {
      out.moved.push_back({w.moved.ids[i], {w.moved.d[i][0], w.moved.d[i][1], w.moved.d[i][2]}});
    }
    out.start = w.start;
  }
  s.models = forces_->models();
  s.stop = stop_;
  s.seconds = seconds_;
  s.level_start = level_start_;
  return s;
}

double Segmentation::level_edge_length() const { return levels_[level_]; }

double Segmentation::CurrentStep() const {
  const bool coarse = level_ + 1 < static_cast<int>(levels_.size());
  return coarse && options_.coarse_step > 0 ? options_.coarse_step : options_.step;
}

void Segmentation::SetThreads(int threads) {
  threads_ = std::clamp(threads, 1, 256);
  if (model_) model_->SetThreads(threads_);
  if (forces_) forces_->set_threads(threads_);
}

void Segmentation::ApplyLevel() {
  SetThreads(threads_);  // A new model (growth, a rolled-back level) takes the thread count.
  const double h = levels_[level_];
  adaptive_.reset();
  if (options_.adaptive.enabled && level_ + 1 == static_cast<int>(levels_.size())) {
    const auto& a = options_.adaptive;
    adaptive_ = std::make_shared<CurvatureSizing>(a.min_edge, a.max_edge, a.accuracy);
    adaptive_->Update(model_->mesh());
    sizing_ = adaptive_;
  } else if (options_.sizing_regions.empty()) {
    sizing_ = std::make_shared<UniformSizing>(h);
  } else {
    const RegionSizing final_sizing(levels_.back(), options_.sizing_regions);
    sizing_ = std::make_shared<RegionSizing>(final_sizing.Scaled(h / levels_.back()));
  }
  model_->SetSizing(sizing_).IgnoreError();  // Positive by validation.
  forces_->set_sizing(sizing_.get());
}

void Segmentation::RestartWindow() {
  window_.clear();
  window_.push_back({0, {}, model_->TakeSnapshot(kVolumesOnly).labels});
}

bool Segmentation::WindowConverged(const std::vector<LabelStats>& now) {
  const bool coarse = level_ + 1 < static_cast<int>(levels_.size());
  const double volume_tolerance =
      coarse ? options_.convergence.coarse_volume_tolerance : options_.convergence.volume_tolerance;
  const double displacement_tolerance = coarse ? options_.convergence.coarse_displacement_tolerance
                                               : options_.convergence.displacement_tolerance;
  // Each vertex against its own target edge length. A few wanderers (outlier_fraction of the
  // vertices) may exceed the tolerance, none the hard limit: twice the tolerance, and less than
  // the `window` steps a front still moving travels in a window.
  const InterfaceMesh& mesh = model_->mesh();
  const double hard =
      std::min(2 * displacement_tolerance, 0.75 * WindowAt(options_.convergence, coarse));
  const double allowed = options_.convergence.outlier_fraction * mesh.num_vertices();
  moved_scratch_.clear();
  double largest = 0;
  // A cursor per segment through its ids (ascending, as the mesh's).
  std::vector<size_t> at(window_.size(), 0);
  for (size_t i = 0; i < mesh.num_vertices(); ++i) {
    const uint64_t id = mesh.ids[i];
    Vec3 sum{};
    bool seen = false;
    for (size_t s = 0; s < window_.size(); ++s) {  // Oldest first: the same sum on every replay.
      const Displacements& w = window_[s].moved;
      size_t& j = at[s];
      while (j < w.ids.size() && w.ids[j] < id) ++j;
      if (j == w.ids.size() || w.ids[j] != id) continue;
      sum += Vec3{w.d[j][0], w.d[j][1], w.d[j][2]};
      seen = true;
    }
    if (!seen) continue;
    const double h = sizing_->EdgeLength(mesh.positions[i]);
    const double moved = Norm(sum) / (CurrentStep() * h);  // Steps.
    if (std::isnan(moved)) continue;  // As the early-out test had it: no comparison holds.
    largest = std::max(largest, moved);
    moved_scratch_.push_back(moved);
  }
  // Converged: none over the hard limit and at most `allowed` over the tolerance, i.e. the
  // (floor(allowed) + 1)-th largest displacement within it.
  double kept = 0;
  const size_t skip = static_cast<size_t>(std::floor(allowed));
  if (moved_scratch_.size() > skip) {
    auto kth = moved_scratch_.begin() + skip;
    std::nth_element(moved_scratch_.begin(), kth, moved_scratch_.end(), std::greater<double>());
    kept = *kth;
  }
  const bool moved_ok = largest <= hard && kept <= displacement_tolerance;
  convergence_.displacement_ratio = std::max(
      displacement_tolerance > 0 ? kept / displacement_tolerance : (kept > 0 ? HUGE_VAL : 0.0),
      hard > 0 ? largest / hard : (largest > 0 ? HUGE_VAL : 0.0));
  const std::vector<LabelStats>& start = window_.front().start;
  bool volumes_ok = now.size() == start.size();
  double volume_ratio = volumes_ok ? 0 : HUGE_VAL;
  for (size_t i = 0; volumes_ok && i < now.size(); ++i) {
    if (now[i].label != start[i].label) {
      volumes_ok = false;
      volume_ratio = HUGE_VAL;
      break;
    }
    const double change = std::fabs(now[i].volume - start[i].volume);
    const double limit = volume_tolerance * std::max(now[i].volume, 1e-300);
    if (change > limit) volumes_ok = false;
    volume_ratio = std::max(volume_ratio, limit > 0 ? change / limit : HUGE_VAL);
  }
  convergence_.volume_ratio = volume_ratio;
  convergence_.measured = true;
  return moved_ok && volumes_ok;
}

absl::StatusOr<StopReason> Segmentation::Step() {
  if (stop_ != StopReason::kRunning) return stop_;
  // All of Step() counts in elapsed_seconds(), as it says: the convergence window's
  // measurements and a new level's resampling too (they used to be left out).
  const auto t0 = std::chrono::steady_clock::now();
  struct Clock {
    std::chrono::steady_clock::time_point t0;
    double* seconds;
    ~Clock() {
      *seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    }
  } clock{t0, &seconds_};
  const int64_t it = model_->iteration();
  if (options_.reestimate_every > 0 && it > 0 && it % options_.reestimate_every == 0) {
    forces_->EstimateModels(model_->Rasterize(estimation_grid_), PresentMaterials(model_->mesh()));
  }
  if (adaptive_) adaptive_->Update(model_->mesh());
  RecordingVelocity velocity(*forces_, model_->options().domain, &window_.back().moved);
  DDM_RETURN_IF_ERROR(model_->Step(velocity, CurrentStep()));
  const ConvergenceOptions& c = options_.convergence;
  bool rolled_back = false;
  if (level_start_) {
    // A material that vanished at a coarse level (its seed too small for the level's edge
    // length) is not gone: the level is given up for the next one, from where it began.
    const std::set<int32_t> present = PresentMaterials(model_->mesh());
    for (const int32_t m : level_start_->materials) {
      if (present.count(m) == 0) {
        DDM_RETURN_IF_ERROR(RollBackLevel());
        rolled_back = true;
        break;
      }
    }
  }
  const int window = WindowAt(c, level_ + 1 < static_cast<int>(levels_.size()));
  const int stride = std::min(c.check_every, window);
  if (!rolled_back && ++window_.back().iterations >= stride) {
    // A check over the last `window` iterations (and up to stride - 1 more).
    std::vector<LabelStats> now = model_->TakeSnapshot(kVolumesOnly).labels;
    int covered = 0;
    for (const Segment& w : window_) covered += w.iterations;
    convergence_.window = window;
    convergence_.window_iterations = std::min(covered, window);
    if (covered >= window && WindowConverged(now)) {
      window_.clear();
      window_.push_back({0, {}, std::move(now)});
      if (level_ + 1 < static_cast<int>(levels_.size())) {
        ++level_;
        ApplyLevel();
        SaveLevelStart();
        convergence_ = {};  // A new level: nothing measured yet.
        convergence_.window = WindowAt(c, level_ + 1 < static_cast<int>(levels_.size()));
      } else {
        stop_ = StopReason::kConverged;
        return stop_;
      }
    } else {
      // Keep what the next check needs: `window` iterations once `stride` more are done.
      while (!window_.empty() && covered - window_.front().iterations >= window - stride) {
        covered -= window_.front().iterations;
        window_.pop_front();
      }
      window_.push_back({0, {}, std::move(now)});
    }
  }
  if (model_->iteration() >= c.max_iterations) {
    stop_ = StopReason::kMaxIterations;
  } else if (static_cast<int64_t>(model_->mesh().num_vertices()) > c.max_vertices) {
    stop_ = StopReason::kMaxVertices;
  } else if (seconds_ +
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() >
             c.max_seconds) {
    stop_ = StopReason::kMaxTime;
  }
  return stop_;
}

absl::Status Segmentation::Paint(const SphereSeed& ball, bool as_seed) {
  if (!IsFinite(ball.center) || !BoundsOf(image_.frame).Contains(ball.center)) {
    return absl::InvalidArgumentError("ball.center is outside the volume");
  }
  if (!std::isfinite(ball.radius) || !(ball.radius > 0)) {
    return absl::InvalidArgumentError("ball.radius must be > 0 mm");
  }
  // Sampled at the local edge length, which is no less than the sizing's smallest (sizing
  // regions, adaptive sizing's min_edge).
  DDM_RETURN_IF_ERROR(CheckInitialVertices(
      "ball", 4 * M_PI * std::pow(std::min(ball.radius, BoundsOf(image_.frame).Diagonal()), 2),
      std::min(level_edge_length(), sizing_->MinEdgeLength()),
      options_.convergence.max_vertices - static_cast<int64_t>(model_->mesh().num_vertices())));
  DDM_RETURN_IF_ERROR(model_->PaintBall(ball));
  if (ball.label > 0 && as_seed) {
    options_.examples.seeds.push_back(ball);
    for (int c = 0; c < forces_->num_channels(); ++c) {
      forces_->SetSeedSamples(
          c, ExampleSamples(forces_->channel(c),
                            ExampleOptions{nullptr, options_.examples.seeds, {}}, 1 << 20, 4096));
    }
  }
  forces_->EstimateModels(model_->Rasterize(estimation_grid_), PresentMaterials(model_->mesh()));
  Resume();
  return absl::OkStatus();
}

int32_t Segmentation::LabelAround(const Vec3& center, double radius) const {
  // A Fibonacci lattice of 200 points on the sphere.
  std::map<int32_t, int> votes;
  constexpr int kPoints = 200;
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < kPoints; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / kPoints;
    const double rho = std::sqrt(std::max(0.0, 1.0 - z * z));
    const Vec3 p =
        center + Vec3{rho * std::cos(golden * i), rho * std::sin(golden * i), z} * radius;
    ++votes[model_->LabelAt(BoundsOf(image_.frame).Clamp(p))];
  }
  int32_t best = 0;
  int most = -1;
  for (const auto& [label, n] : votes) {  // Ascending labels: ties go to the smaller.
    if (n > most) {
      best = label;
      most = n;
    }
  }
  return best;
}

void Segmentation::Resume() {
  stop_ = StopReason::kRunning;
  RestartWindow();
  SaveLevelStart();
  convergence_ = {};
  convergence_.window =
      WindowAt(options_.convergence, level_ + 1 < static_cast<int>(levels_.size()));
}

absl::StatusOr<StopReason> Segmentation::Run(
    const std::function<void(const Snapshot&)>& on_iteration) {
  while (true) {
    DDM_ASSIGN_OR_RETURN(StopReason reason, Step());
    if (on_iteration) on_iteration(model_->TakeSnapshot());
    if (reason != StopReason::kRunning) return reason;
  }
}

}  // namespace ddm::engine

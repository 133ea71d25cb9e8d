// Phantom generators: signed distances in physical space, partial-volume intensities, noise.
#include "ddm/volume/phantoms.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <utility>
#include <vector>

namespace ddm::volume {
namespace {

struct Shape {
  std::function<double(const Point3&)> distance;  // Signed distance, mm (< 0 inside).
  int32_t label;
  float intensity;
};

double Smallest(const ImageFrame& f) {
  const auto b = f.PhysicalBounds();
  return std::min({b[1][0] - b[0][0], b[1][1] - b[0][1], b[1][2] - b[0][2]});
}

Point3 Center(const ImageFrame& f) {
  const auto b = f.PhysicalBounds();
  return {0.5 * (b[0][0] + b[1][0]), 0.5 * (b[0][1] + b[1][1]), 0.5 * (b[0][2] + b[1][2])};
}

double Ball(const Point3& p, const Point3& c, double r) {
  return std::sqrt((p[0] - c[0]) * (p[0] - c[0]) + (p[1] - c[1]) * (p[1] - c[1]) +
                   (p[2] - c[2]) * (p[2] - c[2])) -
         r;
}

// Later shapes are painted over earlier ones. Intensities blend linearly across one voxel.
Phantom Paint(const PhantomOptions& o, float background, const std::vector<Shape>& shapes) {
  Phantom ph;
  ph.image.frame = ph.truth.frame = o.frame;
  const size_t n = o.frame.num_voxels();
  ph.image.voxels.assign(n, background);
  ph.truth.voxels.assign(n, 0);
  const double voxel = std::min({o.frame.spacing[0], o.frame.spacing[1], o.frame.spacing[2]});
  std::mt19937_64 rng(o.seed);
  std::normal_distribution<double> noise(0.0, o.noise_sigma);
  for (int k = 0; k < o.frame.size[2]; ++k) {
    for (int j = 0; j < o.frame.size[1]; ++j) {
      for (int i = 0; i < o.frame.size[0]; ++i) {
        const Point3 p = o.frame.IndexToPhysical(i, j, k);
        double value = background;
        int32_t label = 0;
        for (const Shape& s : shapes) {
          const double d = s.distance(p);
          const double w = std::clamp(0.5 - d / voxel, 0.0, 1.0);
          value = (1 - w) * value + w * s.intensity;
          if (d < 0) label = s.label;
        }
        const size_t off = o.frame.Offset(i, j, k);
        ph.image.voxels[off] = static_cast<float>(value + (o.noise_sigma > 0 ? noise(rng) : 0.0));
        ph.truth.voxels[off] = label;
      }
    }
  }
  return ph;
}

}  // namespace

Phantom SpherePhantom(const PhantomOptions& o, double radius_fraction) {
  const Point3 c = Center(o.frame);
  const double r = radius_fraction * Smallest(o.frame);
  return Paint(o, 40, {{[c, r](const Point3& p) { return Ball(p, c, r); }, 1, 180}});
}

Phantom LinkedToriPhantom(const PhantomOptions& o, const ToriShape& shape) {
  const Point3 c = Center(o.frame);
  const double side = Smallest(o.frame);
  const double ring = shape.ring * side, tube = shape.tube * side;
  const Point3 a = {c[0] - 0.5 * ring, c[1], c[2]}, b = {c[0] + 0.5 * ring, c[1], c[2]};
  // Torus A around the z axis through a; torus B around the y axis through b.
  auto torus_a = [a, ring, tube](const Point3& p) {
    const double q = std::hypot(p[0] - a[0], p[1] - a[1]) - ring;
    return std::hypot(q, p[2] - a[2]) - tube;
  };
  auto torus_b = [b, ring, tube](const Point3& p) {
    const double q = std::hypot(p[0] - b[0], p[2] - b[2]) - ring;
    return std::hypot(q, p[1] - b[1]) - tube;
  };
  const auto inside = static_cast<float>(shape.inside);
  return Paint(o, static_cast<float>(shape.outside), {{torus_a, 1, inside}, {torus_b, 1, inside}});
}

Phantom TwoBallsPhantom(const PhantomOptions& o) {
  const Point3 c = Center(o.frame);
  const double side = Smallest(o.frame);
  const double r = 0.15 * side;
  const auto box = o.frame.PhysicalBounds();
  auto at = [&](double f) { return Point3{box[0][0] + f * (box[1][0] - box[0][0]), c[1], c[2]}; };
  const Point3 a = at(0.3), b = at(0.7);
  return Paint(o, 40,
               {{[a, r](const Point3& p) { return Ball(p, a, r); }, 1, 180},
                {[b, r](const Point3& p) { return Ball(p, b, r); }, 1, 180}});
}

Phantom MultiMaterialPhantom(const PhantomOptions& o) {
  const Point3 c = Center(o.frame);
  const double side = Smallest(o.frame);
  const double r1 = 0.28 * side, r2 = 0.12 * side, r3 = 0.14 * side;
  const Point3 c1 = {c[0] - 0.06 * side, c[1], c[2]};
  const Point3 c2 = {c1[0] + r1 - 0.6 * r2, c1[1], c1[2]};        // In 1, its cap out of it.
  const Point3 c3 = {c1[0] - r1 * 0.7, c1[1] + r1 * 0.7, c1[2]};  // Across 1's boundary.
  return Paint(o, 20,
               {{[c1, r1](const Point3& p) { return Ball(p, c1, r1); }, 1, 80},
                {[c3, r3](const Point3& p) { return Ball(p, c3, r3); }, 3, 220},
                {[c2, r2](const Point3& p) { return Ball(p, c2, r2); }, 2, 150}});
}

TwoChannelPhantom MakeTwoChannelPhantom(const PhantomOptions& o) {
  const Point3 c = Center(o.frame);
  const double r = 0.25 * Smallest(o.frame);
  const Shape ball = {[c, r](const Point3& p) { return Ball(p, c, r); }, 1, 200};
  const Shape left = {[c](const Point3& p) { return p[0] - c[0]; }, 0, 200};
  const Shape right = {[c](const Point3& p) { return c[0] - p[0]; }, 0, 200};
  PhantomOptions ob = o;
  ob.seed = o.seed + 1;
  Phantom a = Paint(o, 0, {left, ball}), b = Paint(ob, 0, {right, ball});
  return {std::move(a.image), std::move(b.image), std::move(a.truth)};
}

}  // namespace ddm::volume

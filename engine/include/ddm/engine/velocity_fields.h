// Analytic velocity fields for tests and the standard interface-tracking benchmarks, and
// mean-curvature flow.
#ifndef DDM_ENGINE_VELOCITY_FIELDS_H_
#define DDM_ENGINE_VELOCITY_FIELDS_H_

#include "ddm/engine/velocity.h"

namespace ddm::engine {

// v(x, t) = velocity: a rigid translation (exact flow map).
class TranslationField final : public AnalyticField {
 public:
  explicit TranslationField(const Vec3& velocity) : velocity_(velocity) {}
  Vec3 Velocity(const Vec3& p, double t) const override;
  Vec3 Flow(const Vec3& p, double t, double dt) const override;

 private:
  Vec3 velocity_;  // mm per unit time.
};

// A rigid rotation about the axis through `center` along `axis` (exact flow map).
class RotationField final : public AnalyticField {
 public:
  // `angular_speed` in radians per unit time, counter-clockwise about `axis` (normalised here).
  RotationField(const Vec3& center, const Vec3& axis, double angular_speed);
  Vec3 Velocity(const Vec3& p, double t) const override;
  Vec3 Flow(const Vec3& p, double t, double dt) const override;

 private:
  Vec3 center_;
  Vec3 axis_;
  double omega_;
};

// Enright's 3D deformation test field on the unit cube, periodic in time with period `period`:
//   u = 2 sin²(πx) sin(2πy) sin(2πz) g(t), v = −sin(2πx) sin²(πy) sin(2πz) g(t),
//   w = −sin(2πx) sin(2πy) sin²(πz) g(t), g(t) = cos(πt/T).
// It is divergence-free; at t = T every particle is back where it started.
class EnrightField final : public AnalyticField {
 public:
  explicit EnrightField(double period = 3.0) : period_(period) {}
  Vec3 Velocity(const Vec3& p, double t) const override;

 private:
  double period_;
};

// Mean-curvature flow, v = Δx: the cotangent Laplace–Beltrami operator of the position over the
// interface facets around each vertex, i.e. minus the gradient of the total interface area
// divided by the vertex's barycentric area. Valid at triple-junction (non-manifold) vertices.
// A sphere of radius r0 follows r(t) = sqrt(r0² − 4t). Explicit Euler: accurate and stable
// for dt ≲ 0.05 h² with the default l_min = 0.5 h (at 0.1 h² a sphere lags by ~2% at r = 3h).
class MeanCurvatureFlow final : public VelocityModel {
 public:
  // `weight` scales the velocity (dimensionless).
  explicit MeanCurvatureFlow(double weight = 1.0) : weight_(weight) {}
  absl::Status Displacements(const InterfaceMesh& mesh, double t, double dt,
                             std::vector<Vec3>* displacement) const override;
  // Δx at every vertex of `mesh`: the mean-curvature normal −2Hn, 1/mm.
  static void Laplacian(const InterfaceMesh& mesh, std::vector<Vec3>* laplacian);

 private:
  double weight_;
};

}  // namespace ddm::engine

#endif  // DDM_ENGINE_VELOCITY_FIELDS_H_

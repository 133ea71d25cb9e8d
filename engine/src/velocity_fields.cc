// Analytic fields (RK4 or exact flow maps) and mean-curvature flow (cotangent Laplacian).
#include "ddm/engine/velocity_fields.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace ddm::engine {

Vec3 AnalyticField::Flow(const Vec3& p, double t, double dt) const {
  const Vec3 k1 = Velocity(p, t);
  const Vec3 k2 = Velocity(p + k1 * (dt / 2), t + dt / 2);
  const Vec3 k3 = Velocity(p + k2 * (dt / 2), t + dt / 2);
  const Vec3 k4 = Velocity(p + k3 * dt, t + dt);
  return p + (k1 + k2 * 2 + k3 * 2 + k4) * (dt / 6);
}

absl::Status AnalyticField::Displacements(const InterfaceMesh& mesh, double t, double dt,
                                          std::vector<Vec3>* displacement) const {
  displacement->resize(mesh.num_vertices());
  for (size_t i = 0; i < mesh.num_vertices(); ++i) {
    (*displacement)[i] = Flow(mesh.positions[i], t, dt) - mesh.positions[i];
  }
  return absl::OkStatus();
}

Vec3 TranslationField::Velocity(const Vec3&, double) const { return velocity_; }
Vec3 TranslationField::Flow(const Vec3& p, double, double dt) const { return p + velocity_ * dt; }

RotationField::RotationField(const Vec3& center, const Vec3& axis, double angular_speed)
    : center_(center), axis_(axis * (1.0 / Norm(axis))), omega_(angular_speed) {}

Vec3 RotationField::Velocity(const Vec3& p, double) const {
  return Cross(axis_, p - center_) * omega_;
}

Vec3 RotationField::Flow(const Vec3& p, double, double dt) const {
  // Rodrigues' rotation by the angle omega*dt.
  const double angle = omega_ * dt;
  const double c = std::cos(angle), s = std::sin(angle);
  const Vec3 r = p - center_;
  const Vec3 rotated = r * c + Cross(axis_, r) * s + axis_ * (Dot(axis_, r) * (1 - c));
  return center_ + rotated;
}

Vec3 EnrightField::Velocity(const Vec3& p, double t) const {
  const double g = std::cos(M_PI * t / period_);
  const double sx = std::sin(M_PI * p.x), sy = std::sin(M_PI * p.y), sz = std::sin(M_PI * p.z);
  const double s2x = std::sin(2 * M_PI * p.x), s2y = std::sin(2 * M_PI * p.y),
               s2z = std::sin(2 * M_PI * p.z);
  return {2 * sx * sx * s2y * s2z * g, -s2x * sy * sy * s2z * g, -s2x * s2y * sz * sz * g};
}

void MeanCurvatureFlow::Laplacian(const InterfaceMesh& mesh, std::vector<Vec3>* laplacian) {
  const size_t n = mesh.num_vertices();
  laplacian->assign(n, Vec3{});
  std::vector<double> area(n, 0.0);  // Barycentric area of each vertex, mm².
  for (const auto& tri : mesh.triangles) {
    const Vec3& p0 = mesh.positions[tri[0]];
    const Vec3& p1 = mesh.positions[tri[1]];
    const Vec3& p2 = mesh.positions[tri[2]];
    const double twice_area = Norm(Cross(p1 - p0, p2 - p0));
    if (!(twice_area > 0)) continue;
    // cot of the angle at each corner: (u·v) / |u×v|, with |u×v| = twice the area.
    const double cot0 = Dot(p1 - p0, p2 - p0) / twice_area;
    const double cot1 = Dot(p0 - p1, p2 - p1) / twice_area;
    const double cot2 = Dot(p0 - p2, p1 - p2) / twice_area;
    // Gradient of the triangle's area: ∇_i A = ½ Σ_j cot(opposite angle) (p_i − p_j).
    (*laplacian)[tri[0]] += ((p0 - p1) * cot2 + (p0 - p2) * cot1) * 0.5;
    (*laplacian)[tri[1]] += ((p1 - p0) * cot2 + (p1 - p2) * cot0) * 0.5;
    (*laplacian)[tri[2]] += ((p2 - p0) * cot1 + (p2 - p1) * cot0) * 0.5;
    for (const uint32_t v : tri) area[v] += twice_area / 6.0;
  }
  // Δx = −∇A / A_i (A_i: a third of the incident triangles' areas).
  for (size_t v = 0; v < n; ++v) {
    (*laplacian)[v] = area[v] > 0 ? (*laplacian)[v] * (-1.0 / area[v]) : Vec3{};
  }
}

absl::Status MeanCurvatureFlow::Displacements(const InterfaceMesh& mesh, double, double dt,
                                              std::vector<Vec3>* displacement) const {
  Laplacian(mesh, displacement);
  for (Vec3& d : *displacement) d *= weight_ * dt;
  return absl::OkStatus();
}

}  // namespace ddm::engine

// Plain geometric value types of the engine's public interface (no CGAL here).
// Coordinates are physical, in millimetres, in the volume's own (ITK/LPS) frame.
#ifndef DDM_ENGINE_GEOMETRY_H_
#define DDM_ENGINE_GEOMETRY_H_

#include <cmath>

#include "ddm/volume/image.h"

namespace ddm::engine {

// A point or a vector in 3D.
struct Vec3 {
  double x = 0.0;
  double y = 0.0;
  double z = 0.0;

  Vec3& operator+=(const Vec3& o) {
    x += o.x;
    y += o.y;
    z += o.z;
    return *this;
  }
  Vec3& operator-=(const Vec3& o) {
    x -= o.x;
    y -= o.y;
    z -= o.z;
    return *this;
  }
  Vec3& operator*=(double s) {
    x *= s;
    y *= s;
    z *= s;
    return *this;
  }
};

inline Vec3 operator+(Vec3 a, const Vec3& b) { return a += b; }
inline Vec3 operator-(Vec3 a, const Vec3& b) { return a -= b; }
inline Vec3 operator*(Vec3 a, double s) { return a *= s; }
inline Vec3 operator*(double s, Vec3 a) { return a *= s; }
inline bool operator==(const Vec3& a, const Vec3& b) {
  return a.x == b.x && a.y == b.y && a.z == b.z;
}
inline double Dot(const Vec3& a, const Vec3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline Vec3 Cross(const Vec3& a, const Vec3& b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline double Norm(const Vec3& a) { return std::sqrt(Dot(a, a)); }
inline bool IsFinite(const Vec3& a) {
  return std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(a.z);
}

// An axis-aligned box [lo, hi].
struct Box3 {
  Vec3 lo;
  Vec3 hi;

  bool Contains(const Vec3& p) const {
    return p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y && p.z >= lo.z && p.z <= hi.z;
  }
  Vec3 Clamp(const Vec3& p) const {
    return {std::fmin(std::fmax(p.x, lo.x), hi.x), std::fmin(std::fmax(p.y, lo.y), hi.y),
            std::fmin(std::fmax(p.z, lo.z), hi.z)};
  }
  Vec3 Extent() const { return hi - lo; }
  double Diagonal() const { return Norm(hi - lo); }
};

inline volume::Point3 ToPoint3(const Vec3& v) { return {v.x, v.y, v.z}; }
inline Vec3 ToVec3(const volume::Point3& p) { return {p[0], p[1], p[2]}; }
// The bounding box of an image's voxel centres, mm.
inline Box3 BoundsOf(const volume::ImageFrame& frame) {
  const auto b = frame.PhysicalBounds();
  return {ToVec3(b[0]), ToVec3(b[1])};
}

}  // namespace ddm::engine

#endif  // DDM_ENGINE_GEOMETRY_H_

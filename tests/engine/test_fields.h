// Velocity fields used by the engine tests to drive topology changes.
#ifndef DDM_TESTS_ENGINE_TEST_FIELDS_H_
#define DDM_TESTS_ENGINE_TEST_FIELDS_H_

#include <cmath>

#include "ddm/engine/velocity.h"

namespace ddm::engine::testing {

// Two rigid halves moving towards the plane x = `plane` at `speed` (sweeps them into each other).
class ConvergingField final : public AnalyticField {
 public:
  ConvergingField(double plane, double speed) : plane_(plane), speed_(speed) {}
  Vec3 Velocity(const Vec3& p, double) const override {
    return {p.x < plane_ ? speed_ : -speed_, 0, 0};
  }
  Vec3 Flow(const Vec3& p, double t, double dt) const override { return p + Velocity(p, t) * dt; }

 private:
  double plane_, speed_;
};

// Squeezes the neck around the line y = z = c near x = x0: every point within `width` of the
// plane x = x0 moves towards the axis at `speed` (through it, so cells there invert).
class PinchField final : public AnalyticField {
 public:
  PinchField(double x0, double c, double width, double speed)
      : x0_(x0), c_(c), width_(width), speed_(speed) {}
  Vec3 Velocity(const Vec3& p, double) const override {
    const double u = (p.x - x0_) / width_;
    if (std::fabs(u) >= 1) return {};
    const double bump = 0.5 * (1 + std::cos(M_PI * u));
    const Vec3 r{0, p.y - c_, p.z - c_};
    const double len = Norm(r);
    if (len == 0) return {};
    return r * (-speed_ * bump / len);
  }
  Vec3 Flow(const Vec3& p, double t, double dt) const override { return p + Velocity(p, t) * dt; }

 private:
  double x0_, c_, width_, speed_;
};

// Uniform expansion about `center`: v = rate (p − center) (exact flow map).
class ExpansionField final : public AnalyticField {
 public:
  ExpansionField(const Vec3& center, double rate) : center_(center), rate_(rate) {}
  Vec3 Velocity(const Vec3& p, double) const override { return (p - center_) * rate_; }
  Vec3 Flow(const Vec3& p, double, double dt) const override {
    return center_ + (p - center_) * std::exp(rate_ * dt);
  }

 private:
  Vec3 center_;
  double rate_;
};

}  // namespace ddm::engine::testing

#endif  // DDM_TESTS_ENGINE_TEST_FIELDS_H_

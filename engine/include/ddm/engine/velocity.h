// Velocity models: what moves the interface vertices during one iteration.
// The engine asks a model for the displacement of every vertex over [t, t + dt].
#ifndef DDM_ENGINE_VELOCITY_H_
#define DDM_ENGINE_VELOCITY_H_

#include <vector>

#include "absl/status/status.h"
#include "ddm/engine/geometry.h"
#include "ddm/engine/interface_mesh.h"

namespace ddm::engine {

class VelocityModel {
 public:
  virtual ~VelocityModel() = default;
  // Writes into `displacement` (resized to mesh.num_vertices()) the motion of every vertex of
  // `mesh` over the time step [t, t + dt], mm. One dt for the whole model: never per vertex.
  virtual absl::Status Displacements(const InterfaceMesh& mesh, double t, double dt,
                                     std::vector<Vec3>* displacement) const = 0;
};

// A velocity field given analytically, v(x, t), mm per unit time. Displacements integrate the
// trajectory with classical RK4 unless the field overrides them with its exact flow map.
class AnalyticField : public VelocityModel {
 public:
  virtual Vec3 Velocity(const Vec3& p, double t) const = 0;
  // Position at time t + dt of the particle that is at `p` at time t.
  virtual Vec3 Flow(const Vec3& p, double t, double dt) const;
  absl::Status Displacements(const InterfaceMesh& mesh, double t, double dt,
                             std::vector<Vec3>* displacement) const override;
};

}  // namespace ddm::engine

#endif  // DDM_ENGINE_VELOCITY_H_

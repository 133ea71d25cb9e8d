// Synthetic volumes with known answers (intensity image + ground-truth labels) for tests,
// benchmarks and demos: a sphere, two balls, two linked tori (paper Fig. 5), a multi-material
// phantom, a scene that needs two channels.
#ifndef DDM_VOLUME_PHANTOMS_H_
#define DDM_VOLUME_PHANTOMS_H_

#include <cstdint>

#include "ddm/volume/image.h"

namespace ddm::volume {

struct Phantom {
  Volume image;      // Intensities with partial-volume edges and Gaussian noise.
  LabelImage truth;  // Ground truth on the same grid.
};

struct PhantomOptions {
  ImageFrame frame;         // Grid and physical frame of the phantom.
  double noise_sigma = 15;  // Standard deviation of the additive Gaussian noise.
  uint64_t seed = 1;        // Noise seed (deterministic).
};

// A ball of label 1 (intensity 180) in background 40, centred in the frame's box, radius
// `radius_fraction` of the box's smallest side.
Phantom SpherePhantom(const PhantomOptions& options, double radius_fraction = 0.3);

// The linked tori's shape and contrast: ring and tube radii as fractions of the box's smallest
// side, intensities inside and outside.
struct ToriShape {
  double ring = 0.25;
  double tube = 0.06;
  double inside = 180;
  double outside = 40;
};

// Two linked tori of label 1 (by default intensity 180, background 40, ring radius 0.25 and tube
// radius 0.06 of the box's smallest side); one in the plane z = c, the other in the plane y = c,
// their centres half a ring radius either side of the box centre along x.
Phantom LinkedToriPhantom(const PhantomOptions& options, const ToriShape& shape = {});

// Two separate balls of label 1 (intensity 180, background 40), radius 0.15 of the box's smallest
// side, centred at 0.3 and 0.7 of the box along x (on its mid-planes otherwise): seed one, and
// add the other while the model evolves (EditSession).
Phantom TwoBallsPhantom(const PhantomOptions& options);

// Background 0 (intensity 20) and three materials: 1 (80) a ball; 2 (150) a ball nested in 1
// whose cap pokes out of 1's boundary; 3 (220) a ball overlapping 1's boundary from outside.
// Materials 0, 1, 2 and 0, 1, 3 meet along curves (triple junctions).
Phantom MultiMaterialPhantom(const PhantomOptions& options);

// Two co-registered channels of one scene: a ball of label 1 (radius 0.25 of the box's smallest
// side, centred) that is 200 on both channels, in a background that is (200, 0) left of the
// box's mid-plane x = c and (0, 200) right of it. Each channel alone shows the ball as the same
// tissue as half of the background; only the pair tells it apart. `b`'s noise seed is
// options.seed + 1.
struct TwoChannelPhantom {
  Volume a, b;       // Channels 0 and 1.
  LabelImage truth;  // The ball.
};
TwoChannelPhantom MakeTwoChannelPhantom(const PhantomOptions& options);

}  // namespace ddm::volume

#endif  // DDM_VOLUME_PHANTOMS_H_

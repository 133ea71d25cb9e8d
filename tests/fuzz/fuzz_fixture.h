// The image and options the checkpoint fuzzer restores checkpoints onto; the corpus generator
// writes its seed checkpoints from the same, so that the seeds restore and iterate.
#ifndef DDM_TESTS_FUZZ_FUZZ_FIXTURE_H_
#define DDM_TESTS_FUZZ_FUZZ_FIXTURE_H_

#include "ddm/engine/segmentation.h"
#include "ddm/volume/phantoms.h"

namespace ddm::fuzz {

// A 20³ ball phantom (1 mm voxels).
inline const volume::Volume& FixtureImage() {
  static const volume::Volume image = [] {
    volume::PhantomOptions o;
    o.frame.size = {20, 20, 20};
    o.frame.spacing = {1, 1, 1};
    return volume::SpherePhantom(o).image;
  }();
  return image;
}

// Two levels, so that checkpoints carry a level and a window.
inline engine::SegmentationOptions FixtureOptions() {
  engine::SegmentationOptions options;
  options.coarse_levels = {4.0};
  options.convergence.max_iterations = 50;
  return options;
}

}  // namespace ddm::fuzz

#endif  // DDM_TESTS_FUZZ_FUZZ_FIXTURE_H_

// A seed larger than the whole volume: its interface lies on the faces of the domain box, where
// the cells are flat slivers as long as the box. Iterations and the result stay cheap: once, a
// uniform grid over such slivers took 5 GiB and 10 s per iteration at 96³, the rasterisation 4 s.
#include <sys/resource.h>

#include <cstdint>

#include "ddm/engine/segmentation.h"
#include "ddm/volume/phantoms.h"
#include "gtest/gtest.h"

namespace ddm::engine {
namespace {

int64_t PeakRssMiB() {
  rusage ru;
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss / 1024;
}

TEST(CoveringSeedTest, IterationsAndLabelsStayBoundedOnDomainFaceSlivers) {
  volume::PhantomOptions po;
  const int n = 96;
  po.frame.size = {n, n, n};
  po.frame.spacing = {1, 1, 1};
  const volume::Phantom ph = volume::SpherePhantom(po);
  SegmentationOptions o;
  o.edge_length = 0.6;
  o.automatic_levels = false;  // The slivers at 0.6 mm from the first iteration.
  o.convergence.max_iterations = 10;
  // A ball ten times the volume's size around its centre: everything is label 1 at first.
  auto s = Segmentation::FromSeeds(ph.image, {{{n / 2.0, n / 2.0, n / 2.0}, 10.0 * n, 1}}, o);
  ASSERT_TRUE(s.ok()) << s.status();
  const int64_t before = PeakRssMiB();
  int64_t inverted = 0;
  for (int i = 0; i < 2; ++i) {
    ASSERT_TRUE((*s)->Step().ok());
    inverted += (*s)->model().TakeSnapshot().counters.inverted_cells;
  }
  const volume::LabelImage labels = (*s)->Labels();
  const int64_t grown = PeakRssMiB() - before;
  EXPECT_GT(inverted, 100);  // The face slivers do flip (the case this test is about).
  // The bucket grid this guards against took 5.3 GiB here. Now: 196 MiB (release, sequential
  // triangulation), 235 MiB (release, TBB's concurrent one, whose allocator keeps freed blocks),
  // 420 MiB under ASan with TBB.
  EXPECT_LT(grown, 600) << "MiB of peak memory for two iterations and the labels";
  // Two steps of at most 0.3 edge lengths in from the domain's faces (the outermost voxel
  // centres): every voxel inside the outermost layer is still label 1.
  int64_t inner = 0, inner_ones = 0;
  for (int k = 1; k < n - 1; ++k) {
    for (int j = 1; j < n - 1; ++j) {
      for (int i = 1; i < n - 1; ++i) {
        ++inner;
        inner_ones += labels.At(i, j, k) == 1;
      }
    }
  }
  EXPECT_EQ(inner_ones, inner);
}

}  // namespace
}  // namespace ddm::engine

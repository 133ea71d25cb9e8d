// Seeded region growing on the voxel grid, with the segmentation's own intensity models as the
// criterion (Adams & Bischof's seeded region growing, for N materials): where the deformable
// model starts when its seeds are small and its materials thin sheets it would take hundreds of
// iterations to spread along.
#ifndef DDM_ENGINE_SEED_GROWTH_H_
#define DDM_ENGINE_SEED_GROWTH_H_

#include <cstdint>
#include <optional>
#include <vector>

#include "ddm/engine/image_forces.h"
#include "ddm/engine/interrupt.h"
#include "ddm/engine/seeds.h"
#include "ddm/volume/image.h"

namespace ddm::engine {

// Material seeds (label >= 1) painted over `labels`: the voxels whose centres are inside a ball,
// and the voxel nearest each ball's centre (a ball smaller than a voxel still marks one). Where
// balls overlap the first listed wins; label-0 seeds are painted only with `background`. Each
// ball visits only its box of voxels.
void PaintSeeds(const std::vector<SphereSeed>& seeds, volume::LabelImage* labels,
                bool background = false);

// Competition of all the seeds on the voxel grid, the background's (label 0) among them: each
// voxel goes to the seed of least path cost from it, the cost of a path the sum over its
// face-adjacent steps of Σ_c |I_c(p) − I_c(q)| / σ_c on the raw channels (σ_c: the channel's
// noise level). This is 3D Slicer's "Grow from seeds" (Fast GrowCut: Zhu, Kolesov, Gao, Kikinis
// and Tannenbaum, MICCAI Workshop on Interactive Medical Image Computing, 2014), by Dijkstra's
// algorithm. Unlike the region term it is spatial: a tissue of the object's intensity beyond a
// dark ring (scalp and muscle beyond the skull) goes to the background seed on its side.
// `sources`: on the image's grid, −1 where no seed is, else the seed's label. Every voxel
// reachable from a seed gets a label (ties: the voxel of smaller offset first, so the result
// is the same on every run); the others are 0. Polls `stop` every 2^20 voxels and returns
// nullopt once it returns true. Memory: 8 bytes a voxel (the result and the costs) and the
// queue's 8 per entry (one to two per voxel).
std::optional<volume::LabelImage> CompeteSeeds(const ImageForces& forces,
                                               const volume::LabelImage& sources,
                                               const ShouldStop& stop = {});

// The regions of `start` (on the image's grid; labels >= 1 are where the materials start)
// grown through face-adjacent voxels whose best-fitting label is theirs: of `labels` and the
// background (0), the one of smallest region energy Σ_c −log p_{l,c}(I_c), the models `forces`
// uses now read on the smoothed channels (the region term's own criterion, without its
// saturation). A voxel no material explains better than the background stays background; the
// voxels of `start` keep their labels; a region cannot pass another's voxels. Visits each voxel
// at most 7 times; polls `stop` every 2^20 voxels, and returns nullopt once it returns true.
std::optional<volume::LabelImage> GrowRegions(const ImageForces& forces,
                                              const volume::LabelImage& start,
                                              const std::vector<int32_t>& labels,
                                              const ShouldStop& stop = {});

}  // namespace ddm::engine

#endif  // DDM_ENGINE_SEED_GROWTH_H_

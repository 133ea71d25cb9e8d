// A layered T1- and T2-weighted head phantom for the real-scan path: scalp, fat, skull with marrow,
// CSF, a folded cortex, white matter, deep grey nuclei and ventricles, imaged with the spoiled
// gradient-echo signal equation, partial volume, a smooth bias field and Rician noise.
#ifndef DDM_VOLUME_HEAD_PHANTOM_H_
#define DDM_VOLUME_HEAD_PHANTOM_H_

#include <array>
#include <cstdint>

#include "ddm/volume/image.h"

namespace ddm::volume {

// Tissue labels of the ground truth: BrainWeb's discrete anatomical model's numbering.
enum HeadTissue : int32_t {
  kAir = 0,
  kCsf = 1,
  kGreyMatter = 2,
  kWhiteMatter = 3,
  kFat = 4,  // Subcutaneous fat and the skull's marrow (diploë).
  kMuscle = 5,
  kSkin = 6,
  kSkull = 7,
};

struct HeadPhantomOptions {
  // Voxel size along i, j, k, mm (ADNI's 3D MPRAGE protocol: 1.0 × 1.0 × 1.2 mm).
  std::array<double, 3> spacing = {1.0, 1.0, 1.2};
  // Rotation of the image grid against the head (an oblique prescription), degrees, applied
  // about the patient's x (left), then z (superior) axis. The anatomy stays axis-aligned in
  // physical (LPS) space; the grid's direction matrix is this rotation.
  std::array<double, 2> tilt_degrees = {12.0, 5.0};
  // Rician noise: the σ of each quadrature channel as a percentage of white matter's signal
  // (BrainWeb's definition; its default is 3 %).
  double noise_percent = 3.0;
  // Multiplicative intensity non-uniformity: peak-to-peak percentage over the brain (BrainWeb:
  // 20 % means the field spans 0.90–1.10 there).
  double bias_percent = 20.0;
  // Noise and gyral-pattern seed (deterministic).
  uint64_t seed = 1;
};

struct HeadPhantom {
  Volume image;         // T1-weighted magnitude, white matter ≈ 1000.
  Volume t2;            // T2-weighted (spin echo) on the same grid, CSF ≈ 1000: CSF is bright
                        // and the skull dark, where T1 shows both dark.
  LabelImage tissues;   // HeadTissue per voxel (the tissue covering most of it).
  LabelImage brain;     // 1 inside the brain's outer surface (ventricles, sulci included).
  Point3 brain_center;  // A point deep in the white matter near the ventricles, mm.
  Point3 white_matter;  // A point in the centrum semiovale (white matter), mm.
  Point3 grey_matter;   // A point in the cortex at the vertex, mid-thickness, mm.
  Point3 ventricle;     // A point in the left lateral ventricle's body, mm.
  Point3 csf;           // A point in the CSF over the vertex, mid-layer, mm.
  // Points in the skull's inner table, 4 mm out of the brain's envelope along ±x, ±y, ±z (left,
  // right, behind, in front, above, below), mm: where a user clicks background seeds.
  std::array<Point3, 6> skull;
};

// Field of view 176 × 232 × 200 mm around the head (grid axes), centred at the physical origin.
HeadPhantom MakeHeadPhantom(const HeadPhantomOptions& options);

}  // namespace ddm::volume

#endif  // DDM_VOLUME_HEAD_PHANTOM_H_

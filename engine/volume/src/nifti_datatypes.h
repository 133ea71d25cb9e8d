// NIfTI's scalar datatype codes and their sizes, and a header field read in either byte order:
// shared by the header check (format_check.cc) and the voxel reader (nifti_voxels.cc).
#ifndef DDM_VOLUME_SRC_NIFTI_DATATYPES_H_
#define DDM_VOLUME_SRC_NIFTI_DATATYPES_H_

#include <algorithm>
#include <cstddef>
#include <cstring>

namespace ddm::volume::internal {

// The T at byte `at` of a header (the caller checked that it is there), byte-swapped if `swap`.
template <typename T>
T NiftiField(const char* header, size_t at, bool swap) {
  unsigned char raw[sizeof(T)];
  std::memcpy(raw, header + at, sizeof(T));
  if (swap) std::reverse(raw, raw + sizeof(T));
  T v;
  std::memcpy(&v, raw, sizeof(T));
  return v;
}

// Bytes per voxel of a scalar integer or real datatype; 0 for the others (binary, complex,
// RGB(A), float128: not a scalar ddm can segment).
inline int NiftiBytesPerVoxel(int datatype) {
  switch (datatype) {
    case 2:    // uint8
    case 256:  // int8
      return 1;
    case 4:    // int16
    case 512:  // uint16
      return 2;
    case 8:    // int32
    case 16:   // float32
    case 768:  // uint32
      return 4;
    case 64:    // float64
    case 1024:  // int64
    case 1280:  // uint64
      return 8;
    default:
      return 0;
  }
}

}  // namespace ddm::volume::internal

#endif  // DDM_VOLUME_SRC_NIFTI_DATATYPES_H_

// NIfTI's scalar datatype codes and their sizes, shared by the header check (format_check.cc)
// and the voxel reader (nifti_voxels.cc).
#ifndef DDM_VOLUME_SRC_NIFTI_DATATYPES_H_
#define DDM_VOLUME_SRC_NIFTI_DATATYPES_H_

namespace ddm::volume::internal {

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

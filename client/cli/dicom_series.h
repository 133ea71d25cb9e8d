// A volume written as a DICOM series (one 16-bit MR or CT image file per slice, by DCMTK), and the
// DICOM text formats the series and DICOM SEG writers share. `ddm phantom --dicom` writes its
// phantoms this way, so the DICOM paths (reading a series, --dicom_seg) can be tried end to end.
#ifndef DDM_CLIENT_CLI_DICOM_SERIES_H_
#define DDM_CLIENT_CLI_DICOM_SERIES_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "ddm/volume/image.h"

namespace ddm::client {

struct DicomSeriesOptions {
  std::string modality = "MR";               // "MR" (MR Image Storage) or "CT" (CT Image Storage).
  std::string patient_name = "DDM^PHANTOM";  // Patient's Name (PN).
  std::string patient_id = "DDM-PHANTOM";    // Patient ID.
  std::string series_description = "ddm phantom";  // Series Description (≤ 64 characters).
  // Stored values are round(intensity × scale); 0 picks the scale that maps the largest
  // |intensity| to 4000. CT images carry Rescale Slope 1/scale (readers get the intensities
  // back); MR images have no rescale in their IOD: their values are the scaled ones.
  double scale = 0;
};

// Writes `volume` into `dir` (created if missing; files IM00001.dcm... one per slice k, at
// IndexToPhysical(0, 0, k), rows along j and columns along i, one new study, series and frame
// of reference; the IM?????.dcm files of an earlier series there are removed first). Returns the
// files written, in slice order. InvalidArgument when the volume does not fit (more than 65535
// voxels along i or j, or 99999 slices), Internal on a write error (naming the file).
absl::StatusOr<std::vector<std::string>> WriteDicomSeries(const volume::Volume& volume,
                                                          const std::string& dir,
                                                          const DicomSeriesOptions& options = {});

// A number as a DICOM Decimal String value (at most 16 characters, no exponent unless needed).
std::string DicomDecimal(double value);

}  // namespace ddm::client

#endif  // DDM_CLIENT_CLI_DICOM_SERIES_H_

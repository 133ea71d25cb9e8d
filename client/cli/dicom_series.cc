// A volume as a DICOM series, one image file per slice, written with DCMTK's dcmdata.
#include "dicom_series.h"

#include <dcmtk/config/osconfig.h>  // DCMTK's own configuration first.
#include <dcmtk/dcmdata/dcdeftag.h>
#include <dcmtk/dcmdata/dcfilefo.h>
#include <dcmtk/dcmdata/dcuid.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace ddm::client {
namespace {

std::string NewUid(const char* root) {
  char uid[100];
  dcmGenerateUniqueIdentifier(uid, root);
  return uid;
}

std::string Triple(double a, double b, double c) {
  return absl::StrCat(DicomDecimal(a), "\\", DicomDecimal(b), "\\", DicomDecimal(c));
}

}  // namespace

std::string DicomDecimal(double value) {
  if (std::abs(value) < 1e-9) value = 0;  // -0 and float dust in direction cosines.
  for (int digits = 12; digits > 1; --digits) {
    std::string s = absl::StrFormat("%.*g", digits, value);
    if (s.size() <= 16) return s;
  }
  return absl::StrFormat("%.1e", value);
}

absl::StatusOr<std::vector<std::string>> WriteDicomSeries(const volume::Volume& volume,
                                                          const std::string& dir,
                                                          const DicomSeriesOptions& options) {
  const volume::ImageFrame& f = volume.frame;
  if (options.modality != "MR" && options.modality != "CT") {
    return absl::InvalidArgumentError(
        absl::StrCat("DICOM series: modality must be MR or CT, not \"", options.modality, "\""));
  }
  if (f.size[0] > 65535 || f.size[1] > 65535 || f.size[2] > 99999 || f.num_voxels() == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("DICOM series: a volume of ", f.size[0], "×", f.size[1], "×", f.size[2],
                     " voxels does not fit (at most 65535 rows and columns, 99999 slices)"));
  }
  double scale = options.scale;
  if (!(scale > 0)) {
    float largest = 0;
    for (const float v : volume.voxels) largest = std::max(largest, std::abs(v));
    scale = largest > 0 ? 4000.0 / largest : 1.0;
  }
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return absl::InternalError(absl::StrCat(dir, ": cannot create (", ec.message(), ")"));
  // An earlier series written here goes first (its slices would be a second series).
  std::vector<std::filesystem::path> stale;
  std::filesystem::directory_iterator it(dir, ec), end;
  for (; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.size() == 11 && name.rfind("IM", 0) == 0 && name.substr(7) == ".dcm") {
      stale.push_back(it->path());
    }
  }
  for (const auto& p : stale) std::filesystem::remove(p, ec);

  const bool ct = options.modality == "CT";
  const std::string study = NewUid(SITE_STUDY_UID_ROOT), series = NewUid(SITE_SERIES_UID_ROOT),
                    frame_of_reference = NewUid(SITE_SERIES_UID_ROOT);
  const absl::Time now = absl::Now();
  const std::string date = absl::FormatTime("%Y%m%d", now, absl::UTCTimeZone());
  const std::string time = absl::FormatTime("%H%M%S", now, absl::UTCTimeZone());
  const auto& d = f.direction;  // Columns: the i, j, k axes.
  const std::string orientation =
      absl::StrCat(Triple(d[0], d[3], d[6]), "\\", Triple(d[1], d[4], d[7]));
  const size_t slice_voxels = static_cast<size_t>(f.size[0]) * f.size[1];
  std::vector<Sint16> pixels(slice_voxels);
  std::vector<std::string> files;
  for (int k = 0; k < f.size[2]; ++k) {
    DcmFileFormat file;
    DcmDataset* ds = file.getDataset();
    const auto put = [ds](const DcmTagKey& tag, const std::string& value) {
      ds->putAndInsertString(tag, value.c_str());
    };
    put(DCM_SpecificCharacterSet, "ISO_IR 192");  // UTF-8.
    put(DCM_SOPClassUID, ct ? UID_CTImageStorage : UID_MRImageStorage);
    put(DCM_SOPInstanceUID, NewUid(SITE_INSTANCE_UID_ROOT));
    put(DCM_ImageType, ct ? "DERIVED\\SECONDARY\\AXIAL" : "DERIVED\\SECONDARY\\OTHER");
    put(DCM_StudyDate, date);
    put(DCM_StudyTime, time);
    put(DCM_ContentDate, date);
    put(DCM_ContentTime, time);
    put(DCM_AccessionNumber, "");
    put(DCM_Modality, options.modality);
    put(DCM_Laterality, "");
    put(DCM_PatientPosition, "HFS");  // Head first, supine: what LPS axes on a scanner mean.
    put(DCM_Manufacturer, "ddm");
    put(DCM_ReferringPhysicianName, "");
    put(DCM_SeriesDescription, options.series_description);
    put(DCM_PatientName, options.patient_name);
    put(DCM_PatientID, options.patient_id);
    put(DCM_PatientBirthDate, "");
    put(DCM_PatientSex, "O");
    if (ct) {
      put(DCM_KVP, "");
    } else {  // A 3-D gradient echo, as far as the MR Image module asks.
      put(DCM_ScanningSequence, "GR");
      put(DCM_SequenceVariant, "SP");
      put(DCM_ScanOptions, "");
      put(DCM_MRAcquisitionType, "3D");
      put(DCM_RepetitionTime, "20");
      put(DCM_EchoTime, "5");
      put(DCM_EchoTrainLength, "1");
    }
    put(DCM_SliceThickness, DicomDecimal(f.spacing[2]));
    put(DCM_SpacingBetweenSlices, DicomDecimal(f.spacing[2]));
    put(DCM_StudyInstanceUID, study);
    put(DCM_SeriesInstanceUID, series);
    put(DCM_StudyID, "1");
    put(DCM_SeriesNumber, "1");
    put(DCM_AcquisitionNumber, "1");
    put(DCM_InstanceNumber, std::to_string(k + 1));
    const volume::Point3 p = f.IndexToPhysical(0, 0, k);
    put(DCM_ImagePositionPatient, Triple(p[0], p[1], p[2]));
    put(DCM_ImageOrientationPatient, orientation);
    put(DCM_FrameOfReferenceUID, frame_of_reference);
    put(DCM_PositionReferenceIndicator, "");
    ds->putAndInsertUint16(DCM_SamplesPerPixel, 1);
    put(DCM_PhotometricInterpretation, "MONOCHROME2");
    ds->putAndInsertUint16(DCM_Rows, static_cast<Uint16>(f.size[1]));
    ds->putAndInsertUint16(DCM_Columns, static_cast<Uint16>(f.size[0]));
    put(DCM_PixelSpacing,
        absl::StrCat(DicomDecimal(f.spacing[1]), "\\", DicomDecimal(f.spacing[0])));
    ds->putAndInsertUint16(DCM_BitsAllocated, 16);
    ds->putAndInsertUint16(DCM_BitsStored, 16);
    ds->putAndInsertUint16(DCM_HighBit, 15);
    ds->putAndInsertUint16(DCM_PixelRepresentation, 1);  // Signed.
    if (ct) {
      put(DCM_RescaleIntercept, "0");
      put(DCM_RescaleSlope, DicomDecimal(1.0 / scale));
      put(DCM_RescaleType, "HU");
    }
    const float* slice = volume.voxels.data() + k * slice_voxels;
    for (size_t n = 0; n < slice_voxels; ++n) {
      const double v = std::round(static_cast<double>(slice[n]) * scale);
      pixels[n] = static_cast<Sint16>(std::clamp(v, -32768.0, 32767.0));
    }
    ds->putAndInsertUint16Array(DCM_PixelData, reinterpret_cast<const Uint16*>(pixels.data()),
                                static_cast<unsigned long>(slice_voxels));
    const std::string path = absl::StrFormat("%s/IM%05d.dcm", dir, k + 1);
    const OFCondition st = file.saveFile(path.c_str(), EXS_LittleEndianExplicit);
    if (st.bad()) {
      return absl::InternalError(absl::StrCat(path, ": cannot write (", st.text(), ")"));
    }
    files.push_back(path);
  }
  return files;
}

}  // namespace ddm::client

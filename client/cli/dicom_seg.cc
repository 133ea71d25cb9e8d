// DICOM SEG of a label image: the source series' headers matched to the grid (dcmdata), then a
// binary Segmentation object built and saved with dcmseg.
#include "dicom_seg.h"

#include <dcmtk/config/osconfig.h>  // DCMTK's own configuration first.
#include <dcmtk/dcmdata/dcdeftag.h>
#include <dcmtk/dcmdata/dcfilefo.h>
#include <dcmtk/dcmdata/dcsequen.h>
#include <dcmtk/dcmdata/dcuid.h>
#include <dcmtk/dcmdata/dcvrds.h>
#include <dcmtk/dcmdata/dcvrui.h>
#include <dcmtk/dcmfg/fgderimg.h>
#include <dcmtk/dcmfg/fgfracon.h>
#include <dcmtk/dcmfg/fgpixmsr.h>
#include <dcmtk/dcmfg/fgplanor.h>
#include <dcmtk/dcmfg/fgplanpo.h>
#include <dcmtk/dcmiod/cielabutil.h>
#include <dcmtk/dcmiod/iodreferences.h>
#include <dcmtk/dcmseg/segdoc.h>
#include <dcmtk/dcmseg/segment.h>
#include <dcmtk/oflog/oflog.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "ddm/wire/text.h"
#include "dicom_series.h"

namespace ddm::client {
namespace {

// DCMTK logs its warnings to stderr; its errors come back as conditions, which we report.
void QuietDcmtk() {
  static std::once_flag once;
  std::call_once(once, [] {
    OFLog::configure(getenv("DDM_DCMTK_LOG") ? OFLogger::DEBUG_LOG_LEVEL
                                             : OFLogger::FATAL_LOG_LEVEL);
  });
}

std::string Get(DcmItem* item, const DcmTagKey& tag) {
  OFString v;
  return item->findAndGetOFStringArray(tag, v).good() ? std::string(v.c_str()) : std::string();
}

// A backslash-separated list of `n` numbers, or false.
bool Numbers(const std::string& text, size_t n, double* out) {
  const std::vector<std::string> parts = absl::StrSplit(text, '\\');
  if (parts.size() != n) return false;
  for (size_t a = 0; a < n; ++a) {
    if (!absl::SimpleAtod(parts[a], &out[a]) || !std::isfinite(out[a])) return false;
  }
  return true;
}

// `name` as a Segment Label (LO): a backslash (LO's value separator) becomes '/', control
// characters spaces, at most 64 characters; characters outside ASCII are kept (whole UTF-8
// sequences) when `utf8`, else each becomes '?', as does a byte that starts no UTF-8 sequence.
std::string SegmentLabelText(const std::string& name, bool utf8) {
  std::string out;
  int chars = 0;
  for (size_t i = 0; i < name.size() && chars < 64; ++chars) {
    uint32_t cp = 0;
    const int len = wire::Utf8SequenceAt(name, i, &cp);
    if (len == 0) {
      out += '?';
      ++i;
      continue;
    }
    if (cp == '\\') {
      out += '/';
    } else if (cp < 0x20 || (cp >= 0x7F && cp <= 0x9F)) {
      out += ' ';  // A C0 or C1 control character.
    } else if (cp < 0x80 || utf8) {
      out.append(name, i, len);
    } else {
      out += '?';
    }
    i += len;
  }
  return out;
}

absl::Status Dcmtk(const OFCondition& c, const std::string& what) {
  if (c.good()) return absl::OkStatus();
  return absl::InternalError(absl::StrCat("DICOM SEG: ", what, ": ", c.text()));
}

// One header of the directory, as far as matching needs it.
struct Header {
  std::string file, sop_class, sop_instance, series, study, patient_id;
  std::string lossy, lossy_ratio, lossy_method, character_set, position_text;
  double position[3] = {0, 0, 0}, orientation[6] = {0, 0, 0, 0, 0, 0};
  Uint16 rows = 0, columns = 0;
};

}  // namespace

absl::StatusOr<DicomSource> ReadDicomSource(const std::string& dir,
                                            const volume::ImageFrame& grid) {
  QuietDcmtk();
  if (grid.size[2] < 1) return absl::InvalidArgumentError("DICOM SEG: a grid without slices");
  std::error_code ec;
  std::vector<std::string> files;
  std::filesystem::directory_iterator it(dir, ec), end;
  for (; !ec && it != end; it.increment(ec)) {
    std::error_code entry_error;  // A dangling link is skipped, not an error of the listing.
    if (it->is_regular_file(entry_error)) files.push_back(it->path().string());
  }
  if (ec) {
    return absl::InvalidArgumentError(absl::StrCat(dir, ": cannot list (", ec.message(), ")"));
  }
  std::sort(files.begin(), files.end());
  const auto& d = grid.direction;
  const double row_axis[3] = {d[0], d[3], d[6]}, column_axis[3] = {d[1], d[4], d[7]};
  DicomSource source;
  source.dir = dir;
  source.grid = grid;
  source.slices.resize(grid.size[2]);
  std::vector<const Header*> at(grid.size[2], nullptr);
  std::vector<Header> headers;
  headers.reserve(files.size());
  std::vector<const Header*> misfits;
  for (const std::string& file : files) {
    DcmFileFormat ff;
    // Stops before the pixel data: headers only.
    if (ff.loadFileUntilTag(file.c_str(), EXS_Unknown, EGL_noChange, DCM_MaxReadLength,
                            ERM_autoDetect, DCM_PixelData)
            .bad()) {
      continue;  // Not DICOM (a README, a DICOMDIR's neighbours): ITK skipped it too.
    }
    DcmDataset* ds = ff.getDataset();
    Header h;
    h.file = file;
    h.sop_class = Get(ds, DCM_SOPClassUID);
    h.sop_instance = Get(ds, DCM_SOPInstanceUID);
    h.series = Get(ds, DCM_SeriesInstanceUID);
    h.study = Get(ds, DCM_StudyInstanceUID);
    h.patient_id = Get(ds, DCM_PatientID);
    h.character_set = Get(ds, DCM_SpecificCharacterSet);
    h.position_text = Get(ds, DCM_ImagePositionPatient);
    h.lossy = Get(ds, DCM_LossyImageCompression);
    h.lossy_ratio = Get(ds, DCM_LossyImageCompressionRatio);
    h.lossy_method = Get(ds, DCM_LossyImageCompressionMethod);
    if (h.sop_instance.empty() || h.sop_class.empty() || !Numbers(h.position_text, 3, h.position) ||
        !Numbers(Get(ds, DCM_ImageOrientationPatient), 6, h.orientation) ||
        ds->findAndGetUint16(DCM_Rows, h.rows).bad() ||
        ds->findAndGetUint16(DCM_Columns, h.columns).bad()) {
      continue;  // No image in a patient frame (a report, a DICOMDIR).
    }
    headers.push_back(std::move(h));
  }
  for (const Header& h : headers) {
    bool fits = h.rows == grid.size[1] && h.columns == grid.size[0];
    for (int a = 0; a < 3 && fits; ++a) {
      fits = std::abs(h.orientation[a] - row_axis[a]) <= 1e-3 &&
             std::abs(h.orientation[3 + a] - column_axis[a]) <= 1e-3;
    }
    const volume::Point3 c = grid.PhysicalToIndex({h.position[0], h.position[1], h.position[2]});
    const double k = std::round(c[2]);
    fits = fits && std::abs(c[0]) <= 0.05 && std::abs(c[1]) <= 0.05 && std::abs(c[2] - k) <= 0.05 &&
           k >= 0 && k < grid.size[2];
    if (!fits) {
      misfits.push_back(&h);
      continue;
    }
    const Header*& slot = at[static_cast<int>(k)];
    if (slot != nullptr) {
      return absl::InvalidArgumentError(absl::StrCat(
          dir, ": ", slot->file, " and ", h.file, " are both slice ", static_cast<int>(k) + 1,
          " of the volume (one series per directory for --dicom_seg)"));
    }
    slot = &h;
  }
  for (int k = 0; k < grid.size[2]; ++k) {
    if (at[k] == nullptr) {
      const volume::Point3 p = grid.IndexToPhysical(0, 0, k);
      return absl::InvalidArgumentError(
          absl::StrCat(dir, ": no image of the series is slice ", k + 1, " of the volume (at ",
                       DicomDecimal(p[0]), ", ", DicomDecimal(p[1]), ", ", DicomDecimal(p[2]),
                       " mm): --dicom_seg needs the series the volume was read from"));
    }
    if (at[k]->series != at[0]->series || at[k]->study != at[0]->study) {
      return absl::InvalidArgumentError(
          absl::StrCat(dir, ": ", at[0]->file, " and ", at[k]->file, " are of different series"));
    }
    for (const std::string* uid :
         {&at[k]->sop_class, &at[k]->sop_instance, &at[k]->series, &at[k]->study}) {
      if (DcmUniqueIdentifier::checkStringValue(uid->c_str(), "1").bad()) {
        return absl::InvalidArgumentError(
            absl::StrCat(at[k]->file, ": \"", *uid, "\" is no DICOM UID (a SEG references it)"));
      }
    }
    // The frame's position: the image's as it wrote it (viewers match frames to images by it)
    // when that is a valid DS, else the grid's.
    DicomSourceImage& image = source.slices[k];
    image = {at[k]->file, at[k]->sop_class, at[k]->sop_instance, {}};
    const std::vector<std::string> given = absl::StrSplit(at[k]->position_text, '\\');
    const volume::Point3 p = grid.IndexToPhysical(0, 0, k);
    const bool verbatim =
        DcmDecimalString::checkStringValue(at[k]->position_text.c_str(), "3").good();
    for (int a = 0; a < 3; ++a) image.position[a] = verbatim ? given[a] : DicomDecimal(p[a]);
    if (at[k]->lossy == "01" && !source.lossy) {
      source.lossy = true;
      source.lossy_ratio = at[k]->lossy_ratio;
      source.lossy_method = at[k]->lossy_method;
    }
  }
  for (const Header* h : misfits) {
    if (h->series == at[0]->series) {
      return absl::InvalidArgumentError(absl::StrCat(
          h->file, ": an image of the series that is no slice of the volume read from ", dir,
          " (another size, orientation or position)"));
    }
  }
  source.patient_id = at[0]->patient_id;
  source.character_set = at[0]->character_set;
  source.study_instance_uid = at[0]->study;
  source.series_instance_uid = at[0]->series;
  return source;
}

absl::StatusOr<DicomSegInfo> WriteDicomSeg(const DicomSource& source,
                                           const volume::LabelImage& labels,
                                           const std::vector<DicomSegment>& segments,
                                           const std::string& path,
                                           const DicomSegOptions& options) {
  QuietDcmtk();
  const volume::ImageFrame& f = labels.frame;
  if (labels.voxels.size() != f.num_voxels()) {
    return absl::InvalidArgumentError("DICOM SEG: the label image's voxels do not fill its grid");
  }
  if (auto st = f.MatchesGrid(source.grid, absl::StrCat("DICOM SEG: the labels are not on the "
                                                        "grid of the series in ",
                                                        source.dir));
      !st.ok()) {
    return st;
  }
  if (static_cast<int>(source.slices.size()) != f.size[2]) {
    return absl::InvalidArgumentError(absl::StrCat("DICOM SEG: ", source.dir, " was matched to ",
                                                   source.slices.size(),
                                                   " slices, the labels have ", f.size[2]));
  }
  // Which slices each segment has voxels in: one pass over the labels.
  absl::flat_hash_map<int32_t, size_t> index_of;
  for (size_t s = 0; s < segments.size(); ++s) index_of.emplace(segments[s].label, s);
  const size_t slice_voxels = static_cast<size_t>(f.size[0]) * f.size[1];
  std::vector<std::vector<bool>> present(segments.size(), std::vector<bool>(f.size[2], false));
  for (int k = 0; k < f.size[2]; ++k) {
    const int32_t* slice = labels.voxels.data() + k * slice_voxels;
    int32_t last = 0;
    for (size_t n = 0; n < slice_voxels; ++n) {
      if (slice[n] == 0 || slice[n] == last) continue;
      last = slice[n];
      if (const auto it = index_of.find(last); it != index_of.end()) present[it->second][k] = true;
    }
  }
  std::vector<size_t> kept;
  for (size_t s = 0; s < segments.size(); ++s) {
    if (std::find(present[s].begin(), present[s].end(), true) != present[s].end()) {
      kept.push_back(s);
    }
  }
  if (kept.empty()) {
    return absl::InvalidArgumentError("DICOM SEG: no label has a voxel (a SEG needs a segment)");
  }

  IODGeneralEquipmentModule::EquipmentInfo equipment(
      "ddm", "ddm", "1", options.software_version.empty() ? "unknown" : options.software_version);
  ContentIdentificationMacro content;
  content.setInstanceNumber("1");
  content.setContentLabel("DDM");
  content.setContentDescription("Delaunay deformable model segmentation");
  content.setContentCreatorName("");  // A program, not a person (type 2: empty).
  DcmSegmentation* raw = nullptr;
  if (auto st = Dcmtk(DcmSegmentation::createBinarySegmentation(raw, static_cast<Uint16>(f.size[1]),
                                                                static_cast<Uint16>(f.size[0]),
                                                                equipment, content),
                      "create");
      !st.ok()) {
    return st;
  }
  std::unique_ptr<DcmSegmentation> seg(raw);
  if (auto st = Dcmtk(seg->importFromSourceImage(source.slices[0].file.c_str()),
                      "patient, study and frame of reference of " + source.slices[0].file);
      !st.ok()) {
    return st;
  }
  // Names outside ASCII when the series' text is ASCII or UTF-8: the SEG's is then UTF-8 (a
  // series in another character set keeps it, and the names their ASCII).
  const bool utf8 = source.character_set.empty() || source.character_set == "ISO_IR 6" ||
                    source.character_set == "ISO_IR 192";
  // The Series Description goes into the written dataset (below): dcmseg checks it as ASCII.
  const std::string series_description = SegmentLabelText(options.series_description, utf8);
  seg->getSeries().setSeriesNumber("1001");
  if (source.lossy) {  // A derivative of a lossy image says so, with what is known of it.
    OFCondition c = seg->setLossyImageCompressionFlag(source.lossy_ratio, source.lossy_method);
    if (c.bad())
      c = seg->setLossyImageCompressionFlag(source.lossy_ratio, source.lossy_method, OFFalse);
    if (auto st = Dcmtk(c, "lossy image compression"); !st.ok()) return st;
  }

  const CodeSequenceMacro tissue("85756007", "SCT", "Tissue");
  std::vector<std::pair<Uint16, std::string>> names;  // Segment number, Segment Label.
  std::vector<Uint16> number(segments.size(), 0);
  for (const size_t s : kept) {
    DcmSegment* segment = nullptr;
    const std::string placeholder = absl::StrCat("label ", segments[s].label);
    std::string name = SegmentLabelText(segments[s].name, utf8);
    if (name.find_first_not_of(' ') == std::string::npos) name = placeholder;
    // dcmseg checks a Segment Label as ASCII, on creation and on writing: the segment is made
    // under an ASCII name, and its own goes into the written dataset (below).
    if (auto st = Dcmtk(DcmSegment::create(segment, placeholder.c_str(), tissue, tissue,
                                           DcmSegTypes::SAT_AUTOMATIC, options.algorithm.c_str()),
                        "segment " + placeholder);
        !st.ok()) {
      return st;
    }
    double L = 0, a = 0, b = 0;
    IODCIELabUtil::rgb2DicomLab(L, a, b, segments[s].rgb[0] / 255.0, segments[s].rgb[1] / 255.0,
                                segments[s].rgb[2] / 255.0);
    const auto u16 = [](double v) {
      return static_cast<Uint16>(std::clamp(std::round(v), 0.0, 65535.0));
    };
    segment->setRecommendedDisplayCIELabValue(u16(L), u16(a), u16(b));
    if (auto st = Dcmtk(seg->addSegment(segment, number[s]), "segment " + name); !st.ok()) {
      delete segment;
      return st;
    }
    names.emplace_back(number[s], name);
  }

  // Shared by every frame: the grid's pixel spacing and orientation.
  FGPixelMeasures measures;
  measures.setPixelSpacing(
      absl::StrCat(DicomDecimal(f.spacing[1]), "\\", DicomDecimal(f.spacing[0])).c_str());
  measures.setSliceThickness(DicomDecimal(f.spacing[2]).c_str());
  measures.setSpacingBetweenSlices(DicomDecimal(f.spacing[2]).c_str());
  if (auto st = Dcmtk(seg->addForAllFrames(measures), "pixel measures"); !st.ok()) return st;
  const auto& d = f.direction;
  std::unique_ptr<FGPlaneOrientationPatient> orientation(FGPlaneOrientationPatient::createMinimal(
      DicomDecimal(d[0]).c_str(), DicomDecimal(d[3]).c_str(), DicomDecimal(d[6]).c_str(),
      DicomDecimal(d[1]).c_str(), DicomDecimal(d[4]).c_str(), DicomDecimal(d[7]).c_str()));
  if (orientation == nullptr) return absl::InternalError("DICOM SEG: plane orientation");
  if (auto st = Dcmtk(seg->addForAllFrames(*orientation), "plane orientation"); !st.ok()) {
    return st;
  }
  // Frames are indexed by segment, then by position.
  char uid[100];
  dcmGenerateUniqueIdentifier(uid, SITE_INSTANCE_UID_ROOT);
  IODMultiframeDimensionModule& dims = seg->getDimensions();
  if (auto st = Dcmtk(
          dims.addDimensionIndex(DCM_ReferencedSegmentNumber, uid,
                                 DCM_SegmentIdentificationSequence, "ReferencedSegmentNumber"),
          "dimension");
      !st.ok()) {
    return st;
  }
  if (auto st = Dcmtk(dims.addDimensionIndex(DCM_ImagePositionPatient, uid,
                                             DCM_PlanePositionSequence, "ImagePositionPatient"),
                      "dimension");
      !st.ok()) {
    return st;
  }

  DicomSegInfo info;
  std::vector<Uint8> pixels(slice_voxels);
  for (const size_t s : kept) {
    ++info.segments;
    for (int k = 0; k < f.size[2]; ++k) {
      if (!present[s][k]) continue;
      const int32_t* slice = labels.voxels.data() + k * slice_voxels;
      for (size_t n = 0; n < slice_voxels; ++n) pixels[n] = slice[n] == segments[s].label;
      const std::array<std::string, 3>& at_k = source.slices[k].position;
      std::unique_ptr<FGPlanePosPatient> position(
          FGPlanePosPatient::createMinimal(at_k[0].c_str(), at_k[1].c_str(), at_k[2].c_str()));
      FGFrameContent frame_content;
      frame_content.setDimensionIndexValues(number[s], 0);
      frame_content.setDimensionIndexValues(static_cast<Uint32>(k + 1), 1);
      ImageSOPInstanceReferenceMacro ref;
      ref.setReferencedSOPClassUID(source.slices[k].sop_class_uid.c_str());
      ref.setReferencedSOPInstanceUID(source.slices[k].sop_instance_uid.c_str());
      OFVector<ImageSOPInstanceReferenceMacro> refs;
      refs.push_back(ref);
      std::unique_ptr<FGDerivationImage> derivation(DcmSegmentation::createDerivationImageFG(
          refs, "Segmented by a Delaunay deformable model (ddm)"));
      if (position == nullptr || derivation == nullptr) {
        return absl::InternalError("DICOM SEG: per-frame groups");
      }
      OFVector<FGBase*> groups;
      groups.push_back(position.get());
      groups.push_back(&frame_content);
      groups.push_back(derivation.get());
      if (auto st = Dcmtk(seg->addFrame(pixels.data(), number[s], groups),
                          absl::StrCat("frame of slice ", k + 1));
          !st.ok()) {
        return st;
      }
      ++info.frames;
    }
  }
  // The series the frames come from (Common Instance Reference module).
  IODReferences references;
  for (const DicomSourceImage& image : source.slices) {
    auto* ref = new IODImageReference(source.patient_id.c_str(), source.study_instance_uid.c_str(),
                                      source.series_instance_uid.c_str(),
                                      image.sop_instance_uid.c_str(), image.sop_class_uid.c_str());
    if (!references.add(ref)) {  // Not taken: not valid.
      delete ref;
      return absl::InvalidArgumentError(absl::StrCat(
          image.file, ": its UIDs cannot be referenced (patient ID \"", source.patient_id, "\")"));
    }
  }
  seg->getCommonInstanceReference().addReferences(references, source.study_instance_uid.c_str());

  DcmFileFormat file;
  DcmDataset* ds = file.getDataset();
  if (auto st = Dcmtk(seg->writeDataset(*ds), "writing " + path); !st.ok()) return st;
  // The frames' bits, packed again here: DICOM packs them end to end, least significant bit
  // first, but Debian's dcmseg (3.6.7) starts each frame on a new byte, which shifts every frame
  // after one whose rows × columns is no multiple of 8 (pydicom and dcmseg itself then read
  // other pixels).
  {
    const size_t bits = static_cast<size_t>(info.frames) * slice_voxels;
    std::vector<Uint8> packed((bits + 7) / 8 + ((bits + 7) / 8) % 2, 0);  // Even length.
    size_t bit = 0;
    for (const size_t s : kept) {
      for (int k = 0; k < f.size[2]; ++k) {
        if (!present[s][k]) continue;
        const int32_t* slice = labels.voxels.data() + k * slice_voxels;
        for (size_t n = 0; n < slice_voxels; ++n, ++bit) {
          if (slice[n] == segments[s].label)
            packed[bit >> 3] |= static_cast<Uint8>(1u << (bit & 7));
        }
      }
    }
    if (auto st = Dcmtk(ds->putAndInsertUint8Array(DCM_PixelData, packed.data(),
                                                   static_cast<unsigned long>(packed.size())),
                        "pixel data");
        !st.ok()) {
      return st;
    }
  }
  DcmSequenceOfItems* items = nullptr;
  if (ds->findAndGetSequence(DCM_SegmentSequence, items).good() && items != nullptr) {
    for (unsigned long i = 0; i < items->card(); ++i) {
      DcmItem* item = items->getItem(i);
      Uint16 n = 0;
      if (item == nullptr || item->findAndGetUint16(DCM_SegmentNumber, n).bad()) continue;
      for (const auto& [number_of, label] : names) {
        if (number_of != n) continue;
        if (auto st = Dcmtk(item->putAndInsertString(DCM_SegmentLabel, label.c_str()),
                            "segment label " + label);
            !st.ok()) {
          return st;
        }
      }
    }
  }
  for (const auto& [tag, value] :
       {std::pair<DcmTagKey, std::string>{DCM_SeriesDescription, series_description},
        {DCM_SpecificCharacterSet, utf8 ? "ISO_IR 192" : source.character_set}}) {
    if (value.empty()) continue;
    if (auto st = Dcmtk(ds->putAndInsertString(tag, value.c_str()), "writing " + path); !st.ok()) {
      return st;
    }
  }
  const std::string tmp = path + ".tmp";
  if (auto st = Dcmtk(file.saveFile(tmp.c_str(), EXS_LittleEndianExplicit), "saving " + path);
      !st.ok()) {
    std::remove(tmp.c_str());
    return st;
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return absl::InternalError(absl::StrCat("cannot rename ", tmp, " to ", path));
  }
  return info;
}

}  // namespace ddm::client

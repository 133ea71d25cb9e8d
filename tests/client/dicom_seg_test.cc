// DICOM out of the client: a volume written as a DICOM series reads back (ITK's GDCM) on its own
// oblique, anisotropic grid; a label image on that grid becomes a DICOM SEG that DCMTK and
// pydicom read back with its segments, frames and references, and that dciodvfy finds no
// error in; series that cannot take a SEG are refused naming the file.
#include "dicom_seg.h"

#include <dcmtk/config/osconfig.h>
#include <dcmtk/dcmdata/dcdeftag.h>
#include <dcmtk/dcmdata/dcfilefo.h>
#include <dcmtk/dcmdata/dcsequen.h>
#include <dcmtk/dcmiod/cielabutil.h>
#include <dcmtk/dcmseg/segdoc.h>
#include <dcmtk/dcmseg/segment.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "absl/strings/str_format.h"
#include "ddm/volume/volume_io.h"
#include "dicom_seg_check.h"
#include "dicom_series.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace ddm::client {
namespace {

using ::testing::HasSubstr;
using volume::LabelImage;
using volume::Volume;

// A fresh path of this process (builds run their tests at once in one TempDir).
std::string Temp(const std::string& name) {
  const std::string path =
      (std::filesystem::path(::testing::TempDir()) / (std::to_string(getpid()) + "_" + name))
          .string();
  std::filesystem::remove_all(path);
  return path;
}

// 21×15×9 voxels of 0.8×1.1×2.5 mm, rotated 20° about (1, 2, 2)/3: every axis oblique (and a
// slice of 315 voxels, whose bits do not end on a byte: binary frames are packed across them).
Volume ObliqueVolume() {
  Volume v;
  v.frame.size = {21, 15, 9};
  v.frame.spacing = {0.8, 1.1, 2.5};
  v.frame.origin = {-30.25, 12.5, 40};
  const double t = 20 * M_PI / 180, c = std::cos(t), s = std::sin(t);
  const double x = 1.0 / 3, y = 2.0 / 3, z = 2.0 / 3;  // Rodrigues' rotation matrix.
  v.frame.direction = {c + x * x * (1 - c),     x * y * (1 - c) - z * s, x * z * (1 - c) + y * s,
                       y * x * (1 - c) + z * s, c + y * y * (1 - c),     y * z * (1 - c) - x * s,
                       z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)};
  v.voxels.resize(v.frame.num_voxels());
  for (int k = 0; k < 9; ++k)
    for (int j = 0; j < 15; ++j)
      for (int i = 0; i < 21; ++i) v.At(i, j, k) = -200.0f + 17.0f * i + 5.5f * j - 31.0f * k;
  return v;
}

// Label 1: a slab i < 8 on slices 2..6; label 2: a ball around voxel (14, 8, 4); label 7: one
// voxel (not a segment of the SEG).
LabelImage Labels(const volume::ImageFrame& grid) {
  LabelImage l;
  l.frame = grid;
  l.voxels.assign(grid.num_voxels(), 0);
  for (int k = 0; k < grid.size[2]; ++k)
    for (int j = 0; j < grid.size[1]; ++j)
      for (int i = 0; i < grid.size[0]; ++i) {
        const double di = (i - 14) * 0.8, dj = (j - 8) * 1.1, dk = (k - 4) * 2.5;
        if (i < 8 && k >= 2 && k <= 6) l.At(i, j, k) = 1;
        if (di * di + dj * dj + dk * dk <= 4.6 * 4.6) l.At(i, j, k) = 2;
      }
  l.At(0, 0, 0) = 7;
  return l;
}

long Count(const LabelImage& l, int32_t label, int k) {
  long n = 0;
  for (int j = 0; j < l.frame.size[1]; ++j)
    for (int i = 0; i < l.frame.size[0]; ++i) n += l.At(i, j, k) == label;
  return n;
}

TEST(DicomSegTest, SeriesRoundTripsAndTheSegReadsBackInDcmtkAndPydicom) {
  const Volume original = ObliqueVolume();
  const std::string dir = Temp("dicom_seg_series");
  DicomSeriesOptions so;
  so.modality = "CT";
  so.scale = 10;  // Stored tenths: the intensities come back within 0.05.
  auto files = WriteDicomSeries(original, dir, so);
  ASSERT_TRUE(files.ok()) << files.status();
  ASSERT_EQ(files->size(), 9u);
  // What else lies in series directories: a note, a dangling link (both skipped).
  std::ofstream(dir + "/README.txt") << "not DICOM\n";
  // A link to nothing made ITK's DICOM reader (GDCM's listing) miss the slices after it: refused.
  std::filesystem::create_symlink(dir + "/gone.dcm", dir + "/link.dcm");
  auto with_link = volume::ReadVolume(dir);
  EXPECT_TRUE(absl::IsInvalidArgument(with_link.status()));
  EXPECT_THAT(with_link.status().message(), HasSubstr("link.dcm"));
  std::filesystem::remove(dir + "/link.dcm");
  std::string report;
  EXPECT_THAT(testing_dicom::DciodvfyErrors(files->front(), &report), ::testing::IsEmpty())
      << report;

  // Positions as scanners write them: slice 3's with trailing zeros (the SEG's frames there must
  // say it as written), slice 4's longer than a DS may be (they fall back to the grid's).
  std::string position3;
  for (const int k : {3, 4}) {
    DcmFileFormat f;
    ASSERT_TRUE(f.loadFile((*files)[k].c_str()).good());
    OFString ipp;
    ASSERT_TRUE(f.getDataset()->findAndGetOFStringArray(DCM_ImagePositionPatient, ipp).good());
    double xyz[3];
    ASSERT_EQ(std::sscanf(ipp.c_str(), "%lf\\%lf\\%lf", &xyz[0], &xyz[1], &xyz[2]), 3);
    const std::string text = k == 3
                                 ? absl::StrFormat("%.6f\\%.6f\\%.6f", xyz[0], xyz[1], xyz[2])
                                 : absl::StrFormat("%.15f\\%.15f\\%.15f", xyz[0], xyz[1], xyz[2]);
    if (k == 3) position3 = text;
    ASSERT_TRUE(f.getDataset()->putAndInsertString(DCM_ImagePositionPatient, text.c_str()).good());
    ASSERT_TRUE(f.saveFile((*files)[k].c_str(), EXS_LittleEndianExplicit).good());
  }
  auto read = volume::ReadVolume(dir);
  ASSERT_TRUE(read.ok()) << read.status();
  ASSERT_TRUE(read->frame.MatchesGrid(original.frame, "read").ok())
      << read->frame.MatchesGrid(original.frame, "read");
  float worst = 0;
  for (size_t n = 0; n < original.voxels.size(); ++n) {
    worst = std::max(worst, std::abs(read->voxels[n] - original.voxels[n]));
  }
  EXPECT_LE(worst, 0.051f);

  auto source = ReadDicomSource(dir, read->frame);
  ASSERT_TRUE(source.ok()) << source.status();
  ASSERT_EQ(source->slices.size(), 9u);
  std::set<std::string> uids;
  for (int k = 0; k < 9; ++k) {
    EXPECT_EQ(source->slices[k].file, (*files)[k]);  // Slice k is the k-th file written.
    uids.insert(source->slices[k].sop_instance_uid);
  }
  EXPECT_EQ(uids.size(), 9u);

  const LabelImage labels = Labels(read->frame);
  // A name outside ASCII with a backslash (LO's separator) and a tab in it.
  const std::vector<DicomSegment> segments = {{1, "Läsion\\links\tvorn", {255, 0, 0}},
                                              {2, "Ball", {0, 128, 255}},
                                              {5, "Absent", {0, 255, 0}}};
  const std::string path = Temp("labels.seg.dcm");
  auto info = WriteDicomSeg(*source, labels, segments, path);
  ASSERT_TRUE(info.ok()) << info.status();
  // Expected frames: one per label (1, 2) and slice where it has voxels.
  int expected_frames = 0;
  for (const int32_t label : {1, 2})
    for (int k = 0; k < 9; ++k) expected_frames += Count(labels, label, k) > 0;
  EXPECT_EQ(info->segments, 2);  // Label 5 has no voxel; label 7 is no segment.
  EXPECT_EQ(info->frames, expected_frames);
  EXPECT_EQ(expected_frames, 5 + 3);  // The ball (radius 4.6 mm) spans slices 3..5.

  // DCMTK reads it back: segments, frames, and each frame's pixels.
  DcmSegmentation* loaded = nullptr;
  ASSERT_TRUE(DcmSegmentation::loadFile(path.c_str(), loaded).good());
  std::unique_ptr<DcmSegmentation> seg(loaded);
  EXPECT_EQ(seg->getSegmentationType(), DcmSegTypes::ST_BINARY);
  ASSERT_EQ(seg->getNumberOfSegments(), 2u);
  ASSERT_EQ(seg->getNumberOfFrames(), static_cast<size_t>(expected_frames));
  OFString name;
  seg->getSegment(1)->getSegmentLabel(name);
  EXPECT_EQ(std::string(name.c_str()), "Läsion/links vorn");
  seg->getSegment(2)->getSegmentLabel(name);
  EXPECT_EQ(std::string(name.c_str()), "Ball");
  Uint16 L = 0, a = 0, b = 0;
  seg->getSegment(2)->getRecommendedDisplayCIELabValue(L, a, b);
  double r = 0, g = 0, bl = 0;
  IODCIELabUtil::dicomLab2RGB(r, g, bl, L, a, b);
  EXPECT_NEAR(r * 255, 0, 1.5);
  EXPECT_NEAR(g * 255, 128, 1.5);
  EXPECT_NEAR(bl * 255, 255, 1.5);
  // (Its frames' pixels are not compared here: Debian's dcmseg 3.6.7 reads frames of a size that
  // is no multiple of 8 bits from byte boundaries, not end to end as DICOM packs them. pydicom,
  // below, reads every pixel of every frame.)
  // Slice 3's frames carry its position as its image wrote it.
  {
    DcmFileFormat f;
    ASSERT_TRUE(f.loadFile(path.c_str()).good());
    DcmSequenceOfItems* frames = nullptr;
    ASSERT_TRUE(
        f.getDataset()->findAndGetSequence(DCM_PerFrameFunctionalGroupsSequence, frames).good());
    int verbatim = 0;
    for (unsigned long n = 0; n < frames->card(); ++n) {
      DcmSequenceOfItems* plane = nullptr;
      OFString ipp;
      if (frames->getItem(n)->findAndGetSequence(DCM_PlanePositionSequence, plane).good() &&
          plane->card() == 1 &&
          plane->getItem(0)->findAndGetOFStringArray(DCM_ImagePositionPatient, ipp).good()) {
        verbatim += std::string(ipp.c_str()) == position3;
      }
    }
    EXPECT_EQ(verbatim, 2);  // Labels 1 and 2 both have slice 3.
  }
  // pydicom reads it too: the references, positions and pixel counts, independently.
  const auto py = testing_dicom::ReadWithPydicom(DDM_DICOM_SEG_CHECK, path, dir);
  ASSERT_TRUE(py.ok) << py.output;
  EXPECT_EQ(py.facts.at("sop_class"), "1.2.840.10008.5.1.4.1.1.66.4");
  EXPECT_EQ(py.facts.at("modality"), "SEG");
  EXPECT_EQ(py.facts.at("segmentation_type"), "BINARY");
  EXPECT_EQ(py.facts.at("number_of_frames"), std::to_string(expected_frames));
  // Rows are j, columns i; Pixel Spacing is (between rows, between columns); the orientation
  // the direction's first two columns.
  EXPECT_EQ(py.facts.at("rows"), "15");
  EXPECT_EQ(py.facts.at("columns"), "21");
  EXPECT_EQ(py.facts.at("pixel_spacing"), "1.1 0.8");
  {
    std::istringstream in(py.facts.at("orientation"));
    const auto& d = read->frame.direction;
    const double want[6] = {d[0], d[3], d[6], d[1], d[4], d[7]};
    for (int a = 0; a < 6; ++a) {
      double got = 0;
      in >> got;
      EXPECT_NEAR(got, want[a], 1e-6) << a;
    }
  }
  EXPECT_EQ(py.facts.at("sources_in_series"), "1");
  EXPECT_EQ(py.facts.at("sources_share_study_and_frame"), "1");
  EXPECT_EQ(py.facts.at("positions_match_sources"), "1");
  EXPECT_EQ(py.facts.at("referenced_instances"), "9");
  EXPECT_EQ(py.referenced_series, std::vector<std::string>{source->series_instance_uid});
  ASSERT_EQ(py.segments.size(), 2u);
  EXPECT_EQ(py.segments[0].label, "Läsion/links vorn");  // UTF-8, as the SEG declares.
  EXPECT_EQ(py.segments[1].label, "Ball");
  EXPECT_EQ(py.segments[1].algorithm_type, "AUTOMATIC");
  ASSERT_EQ(py.frames.size(), static_cast<size_t>(expected_frames));
  for (const auto& f : py.frames) {
    // The slice from the frame's position, by the grid, not by the order written.
    const volume::Point3 c =
        read->frame.PhysicalToIndex({f.position[0], f.position[1], f.position[2]});
    const int k = static_cast<int>(std::lround(c[2]));
    ASSERT_NEAR(c[2], k, 1e-3);
    EXPECT_EQ(f.source, source->slices[k].sop_instance_uid);
    const int32_t label = f.segment == 1 ? 1 : 2;
    EXPECT_EQ(f.count, Count(labels, label, k)) << "frame at slice " << k;
    // Every pixel: row j, column i is voxel (i, j, k).
    std::string bytes((15 * 21 + 7) / 8, '\0');
    for (int j = 0; j < 15; ++j)
      for (int i = 0; i < 21; ++i) {
        const int n = j * 21 + i;
        if (labels.At(i, j, k) == label) bytes[n >> 3] |= static_cast<char>(1 << (n & 7));
      }
    std::string hex;
    for (const char c : bytes) hex += absl::StrFormat("%02x", static_cast<unsigned char>(c));
    EXPECT_EQ(f.bits, hex) << "frame at slice " << k;
  }
  EXPECT_THAT(testing_dicom::DciodvfyErrors(path, &report), ::testing::IsEmpty()) << report;
}

TEST(DicomSegTest, ASeriesThatIsNotTheVolumesIsRefusedNamingTheFile) {
  Volume v = ObliqueVolume();
  const std::string dir = Temp("dicom_seg_other");
  auto files = WriteDicomSeries(v, dir);  // MR images this time.
  ASSERT_TRUE(files.ok()) << files.status();
  std::string report;
  EXPECT_THAT(testing_dicom::DciodvfyErrors(files->back(), &report), ::testing::IsEmpty())
      << report;
  // A grid one slice longer: its last slice has no image.
  volume::ImageFrame longer = v.frame;
  longer.size[2] = 10;
  auto source = ReadDicomSource(dir, longer);
  EXPECT_TRUE(absl::IsInvalidArgument(source.status()));
  EXPECT_THAT(source.status().message(), HasSubstr("slice 10"));
  // A grid shifted by half a voxel along i: no image fits.
  volume::ImageFrame shifted = v.frame;
  shifted.origin[0] += 0.4 * v.frame.direction[0];
  shifted.origin[1] += 0.4 * v.frame.direction[3];
  shifted.origin[2] += 0.4 * v.frame.direction[6];
  source = ReadDicomSource(dir, shifted);
  EXPECT_TRUE(absl::IsInvalidArgument(source.status()));
  // Two copies of one image: both named.
  std::filesystem::copy_file((*files)[3], dir + "/copy.dcm");
  source = ReadDicomSource(dir, v.frame);
  EXPECT_TRUE(absl::IsInvalidArgument(source.status()));
  EXPECT_THAT(source.status().message(), HasSubstr("copy.dcm"));
  EXPECT_THAT(source.status().message(), HasSubstr("IM00004.dcm"));
  // A label image without a segment's voxel.
  std::filesystem::remove(dir + "/copy.dcm");
  source = ReadDicomSource(dir, v.frame);
  ASSERT_TRUE(source.ok()) << source.status();
  LabelImage empty;
  empty.frame = v.frame;
  empty.voxels.assign(v.frame.num_voxels(), 0);
  const std::string empty_path = Temp("empty.seg.dcm");
  auto info = WriteDicomSeg(*source, empty, {{1, "x", {1, 2, 3}}}, empty_path);
  EXPECT_TRUE(absl::IsInvalidArgument(info.status()));
  EXPECT_FALSE(std::filesystem::exists(empty_path));
  EXPECT_FALSE(std::filesystem::exists(empty_path + ".tmp"));
}

}  // namespace
}  // namespace ddm::client

// Real ITK readers and writers: round trips through NIfTI, NRRD, MetaImage and a DICOM series
// keep voxels and the physical frame; bad files get errors naming the file and the reason.
#include "ddm/volume/volume_io.h"

#include "absl/strings/str_cat.h"

#include <unistd.h>

#include <itkGDCMImageIO.h>
#include <itkImage.h>
#include <itkImageFileWriter.h>
#include <itkMetaDataObject.h>
#include <itkVectorImage.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "scratch_dir.h"

namespace ddm::volume {
namespace {

using ::testing::HasSubstr;

// The tests write some files with ITK directly.
const bool kRegistered = (RegisterItkImageIo(), true);

std::string TempPath(const std::string& name) {
  return testing::ScratchPath("ddm_volume_io_test", name);
}

Volume Oblique() {
  Volume v;
  v.frame.size = {7, 5, 4};
  v.frame.origin = {-12.5, 30.25, 7};
  v.frame.spacing = {0.8, 1.1, 2.5};
  const double c = std::cos(0.4), s = std::sin(0.4);
  v.frame.direction = {c, 0, s, 0, 1, 0, -s, 0, c};
  v.voxels.resize(v.frame.num_voxels());
  for (size_t i = 0; i < v.voxels.size(); ++i) v.voxels[i] = static_cast<float>(i % 17) - 3.5f;
  return v;
}

void ExpectSameFrame(const ImageFrame& a, const ImageFrame& b) {
  EXPECT_EQ(a.size, b.size);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(a.origin[i], b.origin[i], 1e-4);
    EXPECT_NEAR(a.spacing[i], b.spacing[i], 1e-5);
  }
  for (int i = 0; i < 9; ++i) EXPECT_NEAR(a.direction[i], b.direction[i], 1e-5);
}

class RoundTripTest : public ::testing::TestWithParam<std::string> {};

TEST_P(RoundTripTest, KeepsVoxelsAndFrame) {
  const Volume v = Oblique();
  const std::string path = TempPath("oblique" + GetParam());
  ASSERT_TRUE(WriteVolume(path, v).ok());
  absl::StatusOr<Volume> r = ReadVolume(path);
  ASSERT_TRUE(r.ok()) << r.status();
  ExpectSameFrame(r->frame, v.frame);
  EXPECT_EQ(r->voxels, v.voxels);
  // Physical positions agree voxel for voxel.
  const Point3 a = v.frame.IndexToPhysical(6, 4, 3), b = r->frame.IndexToPhysical(6, 4, 3);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(a[i], b[i], 1e-4);
}

// The header alone gives the frame the whole read gives, bit for bit (a client places its seeds
// with it while the voxels are still being read).
TEST_P(RoundTripTest, TheHeadersFrameIsTheVolumes) {
  const Volume v = Oblique();
  const std::string path = TempPath("frame" + GetParam());
  ASSERT_TRUE(WriteVolume(path, v).ok());
  absl::StatusOr<Volume> r = ReadVolume(path);
  absl::StatusOr<ImageFrame> f = ReadImageFrame(path);
  ASSERT_TRUE(r.ok() && f.ok()) << r.status() << " " << f.status();
  EXPECT_EQ(f->size, r->frame.size);
  EXPECT_EQ(f->origin, r->frame.origin);
  EXPECT_EQ(f->spacing, r->frame.spacing);
  EXPECT_EQ(f->direction, r->frame.direction);
}

INSTANTIATE_TEST_SUITE_P(Formats, RoundTripTest,
                         ::testing::Values(".nii", ".nii.gz", ".nrrd", ".mha", ".mhd"));

TEST(VolumeIoTest, LabelImagesRoundTripThroughNifti) {
  LabelImage labels;
  labels.frame = Oblique().frame;
  labels.voxels.resize(labels.frame.num_voxels());
  for (size_t i = 0; i < labels.voxels.size(); ++i) labels.voxels[i] = static_cast<int>(i % 4);
  const std::string path = TempPath("labels.nii.gz");
  ASSERT_TRUE(WriteLabelImage(path, labels).ok());
  absl::StatusOr<LabelImage> r = ReadLabelImage(path);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->voxels, labels.voxels);
  ExpectSameFrame(r->frame, labels.frame);
  // Intensities are not labels.
  ASSERT_TRUE(WriteVolume(TempPath("float.nii"), Oblique()).ok());
  absl::StatusOr<LabelImage> bad = ReadLabelImage(TempPath("float.nii"));
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(bad.status().message()), HasSubstr("float.nii"));
}

// Label images are stored in the smallest type that holds them (NIfTI datatype 2, 512, 8) and
// read back unchanged.
TEST(VolumeIoTest, LabelImagesTakeTheSmallestTypeThatHoldsThem) {
  for (const auto& [top, datatype] :
       std::vector<std::pair<int32_t, int16_t>>{{255, 2}, {300, 512}, {70000, 8}}) {
    LabelImage labels;
    labels.frame = Oblique().frame;
    labels.voxels.resize(labels.frame.num_voxels());
    for (size_t i = 0; i < labels.voxels.size(); ++i) {
      labels.voxels[i] = static_cast<int32_t>(i % 3 == 0 ? top : i % 3);
    }
    const std::string path = TempPath(absl::StrCat("labels_", top, ".nii"));
    ASSERT_TRUE(WriteLabelImage(path, labels).ok());
    std::ifstream f(path, std::ios::binary);
    f.seekg(70);  // nifti_1_header.datatype.
    int16_t stored = 0;
    f.read(reinterpret_cast<char*>(&stored), sizeof stored);
    EXPECT_EQ(stored, datatype) << top;
    absl::StatusOr<LabelImage> r = ReadLabelImage(path);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->voxels, labels.voxels) << top;
  }
}

TEST(VolumeIoTest, AnyScalarPixelTypeBecomesFloat) {
  using Short = itk::Image<int16_t, 3>;
  auto image = Short::New();
  Short::RegionType region;
  region.SetSize({3, 2, 2});
  image->SetRegions(region);
  image->Allocate();
  for (int i = 0; i < 12; ++i) image->GetBufferPointer()[i] = static_cast<int16_t>(-1000 + 300 * i);
  const std::string path = TempPath("short.nrrd");
  auto writer = itk::ImageFileWriter<Short>::New();
  writer->SetFileName(path);
  writer->SetInput(image);
  writer->Update();
  absl::StatusOr<Volume> r = ReadVolume(path);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->voxels.size(), 12u);
  EXPECT_EQ(r->voxels[11], 2300.0f);
  EXPECT_EQ(r->At(1, 1, 1), -1000.0f + 300 * 10);
}

TEST(VolumeIoTest, DicomSeriesDirectory) {
  // Three CT slices of one series written with ITK's GDCM IO, read back as a directory.
  using Slice = itk::Image<int16_t, 2>;
  const std::string dir = TempPath("dicom_series");
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  for (int k = 0; k < 3; ++k) {
    auto slice = Slice::New();
    Slice::RegionType region;
    region.SetSize({6, 5});
    slice->SetRegions(region);
    Slice::SpacingType spacing;
    spacing.Fill(0.7);
    slice->SetSpacing(spacing);
    Slice::PointType origin;
    origin[0] = -10;
    origin[1] = 20;
    slice->SetOrigin(origin);
    slice->Allocate();
    for (int i = 0; i < 30; ++i) slice->GetBufferPointer()[i] = static_cast<int16_t>(100 * k + i);
    auto io = itk::GDCMImageIO::New();
    itk::MetaDataDictionary dict;
    itk::EncapsulateMetaData<std::string>(dict, "0008|0060", "CT");
    itk::EncapsulateMetaData<std::string>(dict, "0020|000d", "1.2.826.0.1.3680043.2.1125.1");
    itk::EncapsulateMetaData<std::string>(dict, "0020|000e", "1.2.826.0.1.3680043.2.1125.2");
    itk::EncapsulateMetaData<std::string>(dict, "0008|0018",
                                          "1.2.826.0.1.3680043.2.1125.3." + std::to_string(k));
    itk::EncapsulateMetaData<std::string>(dict, "0020|0013", std::to_string(k + 1));
    itk::EncapsulateMetaData<std::string>(dict, "0020|0032",
                                          "-10\\20\\" + std::to_string(5 + 2 * k));
    itk::EncapsulateMetaData<std::string>(dict, "0020|0037", "1\\0\\0\\0\\1\\0");
    itk::EncapsulateMetaData<std::string>(dict, "0028|0030", "0.7\\0.7");
    itk::EncapsulateMetaData<std::string>(dict, "0018|0050", "2");
    io->SetMetaDataDictionary(dict);
    io->KeepOriginalUIDOn();
    auto writer = itk::ImageFileWriter<Slice>::New();
    writer->SetFileName(dir + "/slice" + std::to_string(k) + ".dcm");
    writer->SetInput(slice);
    writer->SetImageIO(io);
    writer->UseInputMetaDataDictionaryOff();
    writer->Update();
  }
  absl::StatusOr<Volume> r = ReadVolume(dir);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->frame.size, (std::array<int, 3>{6, 5, 3}));
  EXPECT_NEAR(r->frame.spacing[0], 0.7, 1e-3);
  EXPECT_NEAR(r->frame.spacing[2], 2.0, 1e-3);
  EXPECT_NEAR(r->frame.origin[0], -10.0, 1e-3);
  EXPECT_NEAR(r->frame.origin[2], 5.0, 1e-3);
  EXPECT_EQ(r->At(4, 3, 2), 100.0f * 2 + 3 * 6 + 4);
}

// A 4-D file with one volume along the 4th axis reads as 3-D (MetaImage, NIfTI; our NRRD check
// refuses it): ITK's reader then takes default directions; the header's frame follows suit.
TEST(VolumeIoTest, TheHeadersFrameOfA4DFileIsTheVolumes) {
  using Image4 = itk::Image<float, 4>;
  auto image = Image4::New();
  Image4::RegionType region;
  region.SetSize({5, 4, 3, 1});
  image->SetRegions(region);
  Image4::SpacingType spacing;
  spacing[0] = 0.8;
  spacing[1] = 1.1;
  spacing[2] = 2.5;
  spacing[3] = 1;
  image->SetSpacing(spacing);
  Image4::DirectionType d;
  d.SetIdentity();
  const double c = std::cos(0.4), s = std::sin(0.4);
  d[0][0] = c;
  d[0][2] = s;
  d[2][0] = -s;
  d[2][2] = c;
  image->SetDirection(d);
  image->Allocate();
  image->FillBuffer(2.0f);
  int read = 0;
  for (const char* ext : {".nrrd", ".mha", ".nii"}) {
    const std::string path = TempPath(std::string("four_d") + ext);
    auto writer = itk::ImageFileWriter<Image4>::New();
    writer->SetFileName(path);
    writer->SetInput(image);
    ASSERT_NO_THROW(writer->Update()) << ext;
    absl::StatusOr<Volume> r = ReadVolume(path);
    absl::StatusOr<ImageFrame> f = ReadImageFrame(path);
    // Both refuse what they refuse (our NRRD check takes 3-D files only), or agree.
    ASSERT_EQ(r.ok(), f.ok()) << ext << " " << r.status() << " " << f.status();
    if (!r.ok()) {
      EXPECT_EQ(r.status().code(), f.status().code()) << ext;
      continue;
    }
    EXPECT_EQ(f->size, r->frame.size) << ext;
    EXPECT_EQ(f->origin, r->frame.origin) << ext;
    EXPECT_EQ(f->spacing, r->frame.spacing) << ext;
    EXPECT_EQ(f->direction, r->frame.direction) << ext;
    std::printf("%s: read as 3-D, direction[0] %.3f\n", ext, f->direction[0]);
    ++read;
  }
  EXPECT_GE(read, 1);
}

TEST(VolumeIoTest, TheFrameAloneOfNothingOrADirectoryOrABadHeaderIsAnError) {
  EXPECT_EQ(ReadImageFrame(TempPath("missing.nii.gz")).status().code(),
            absl::StatusCode::kNotFound);
  const std::string dir = TempPath("a_directory");
  std::filesystem::create_directories(dir);
  EXPECT_EQ(ReadImageFrame(dir).status().code(), absl::StatusCode::kUnimplemented);
  // A NIfTI header whose first dimension is zero.
  const std::string path = TempPath("zero_dim.nii");
  ASSERT_TRUE(WriteVolume(path, Oblique()).ok());
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(42);  // dim[1], int16.
    const int16_t zero = 0;
    f.write(reinterpret_cast<const char*>(&zero), sizeof zero);
  }
  const auto bad = ReadImageFrame(path);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr(path));
}

TEST(VolumeIoTest, ErrorsNameTheFileAndTheReason) {
  absl::StatusOr<Volume> missing = ReadVolume(TempPath("nope.nii.gz"));
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(missing.status().message()), HasSubstr("nope.nii.gz"));

  const std::string garbage = TempPath("garbage.nii");
  std::ofstream(garbage) << "this is not an image";
  absl::StatusOr<Volume> bad = ReadVolume(garbage);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(bad.status().message()), HasSubstr("garbage.nii"));

  const std::string text = TempPath("notes.txt");
  std::ofstream(text) << "hello";
  EXPECT_THAT(std::string(ReadVolume(text).status().message()), HasSubstr("not a readable image"));

  using Vector = itk::VectorImage<float, 3>;
  auto vec = Vector::New();
  Vector::RegionType region;
  region.SetSize({2, 2, 2});
  vec->SetRegions(region);
  vec->SetVectorLength(3);
  vec->Allocate();
  const std::string vpath = TempPath("vector.nrrd");
  auto vw = itk::ImageFileWriter<Vector>::New();
  vw->SetFileName(vpath);
  vw->SetInput(vec);
  vw->Update();
  absl::StatusOr<Volume> v = ReadVolume(vpath);
  EXPECT_EQ(v.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(v.status().message()), HasSubstr("vector images are not supported"));

  using Four = itk::Image<float, 4>;
  auto four = Four::New();
  Four::RegionType r4;
  r4.SetSize({2, 2, 2, 3});
  four->SetRegions(r4);
  four->Allocate();
  const std::string fpath = TempPath("four.nii");
  auto fw = itk::ImageFileWriter<Four>::New();
  fw->SetFileName(fpath);
  fw->SetInput(four);
  fw->Update();
  absl::StatusOr<Volume> f = ReadVolume(fpath);
  EXPECT_EQ(f.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(f.status().message()), HasSubstr("dim[4] = 3"));
}

TEST(ImageTest, TrilinearSamplingInPhysicalSpace) {
  Volume v;
  v.frame = Oblique().frame;
  v.voxels.resize(v.frame.num_voxels());
  // A linear function of the index: trilinear interpolation reproduces it exactly.
  for (int k = 0; k < 4; ++k) {
    for (int j = 0; j < 5; ++j) {
      for (int i = 0; i < 7; ++i) v.At(i, j, k) = static_cast<float>(i + 2 * j - 3 * k);
    }
  }
  const Point3 p = v.frame.IndexToPhysical(2.25, 3.5, 1.75);
  EXPECT_NEAR(SampleTrilinear(v, p), 2.25 + 7 - 5.25, 1e-4);
  EXPECT_EQ(SampleTrilinear(v, v.frame.IndexToPhysical(-1, 0, 0), -7.0f), -7.0f);
  const Point3 back = v.frame.PhysicalToIndex(p);
  EXPECT_NEAR(back[0], 2.25, 1e-12);
  EXPECT_NEAR(back[2], 1.75, 1e-12);
}

// Direction cosines as a file holds them (single precision): PhysicalToIndex inverts the
// matrix, so a far voxel's centre comes back to within 1e-9 (the transpose was 1e-5 off).
TEST(ImageTest, PhysicalToIndexInvertsADirectionRoundedToSinglePrecision) {
  ImageFrame f = Oblique().frame;
  for (double& d : f.direction) d = static_cast<float>(d);
  f.origin = {-120.25, -95.5, 80.125};
  for (const Point3 index : {Point3{250, 3, 190}, Point3{0.5, 240.25, 7}}) {
    const Point3 back = f.PhysicalToIndex(f.IndexToPhysical(index[0], index[1], index[2]));
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(back[a], index[a], 1e-9) << a;
  }
}

}  // namespace
}  // namespace ddm::volume

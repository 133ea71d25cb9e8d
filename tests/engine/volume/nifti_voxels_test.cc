// ddm's own NIfTI voxel reader against ITK's: every scalar datatype, both byte orders, with and
// without scl_slope/scl_inter, plain and gzip (one member and several): the same frame and the
// same float bits as ITK's ImageFileReader. Corrupt, truncated and NaN data are refused naming
// the file and the reason; a stream longer than its voxels goes to ITK and still reads the same.
#include <itkImage.h>
#include <itkImageFileReader.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <tuple>
#include <type_traits>
#include <vector>

#include "absl/strings/str_cat.h"
#include "ddm/volume/volume_io.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "scratch_dir.h"

namespace ddm::volume {
namespace {

using ::testing::HasSubstr;

constexpr int kNx = 5, kNy = 4, kNz = 3;

std::string TempPath(const std::string& name) {
  return testing::ScratchPath("ddm_nifti_voxels_test", name);
}

std::string Gzip(const std::string& bytes) {
  z_stream zs{};
  EXPECT_EQ(deflateInit2(&zs, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY), Z_OK);
  std::string out(deflateBound(&zs, bytes.size()) + 64, '\0');
  zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(bytes.data()));
  zs.avail_in = static_cast<uInt>(bytes.size());
  zs.next_out = reinterpret_cast<Bytef*>(out.data());
  zs.avail_out = static_cast<uInt>(out.size());
  EXPECT_EQ(deflate(&zs, Z_FINISH), Z_STREAM_END);
  out.resize(zs.total_out);
  deflateEnd(&zs);
  return out;
}

template <typename T>
void Put(std::string* b, size_t at, T v, bool big_endian) {
  unsigned char raw[sizeof(T)];
  std::memcpy(raw, &v, sizeof(T));
  if (big_endian) std::reverse(raw, raw + sizeof(T));
  std::memcpy(b->data() + at, raw, sizeof(T));
}

// A NIfTI-1 single file (header, 4 empty extension bytes, voxels) of `datatype` holding
// `values` converted to it, an oblique sform, and the given scaling.
template <typename P>
std::string Nifti(int datatype, const std::vector<long double>& values, float slope, float inter,
                  bool big_endian) {
  std::string b(352 + values.size() * sizeof(P), '\0');
  Put<int32_t>(&b, 0, 348, big_endian);
  Put<int16_t>(&b, 40, 3, big_endian);
  Put<int16_t>(&b, 42, kNx, big_endian);
  Put<int16_t>(&b, 44, kNy, big_endian);
  Put<int16_t>(&b, 46, kNz, big_endian);
  for (int k = 4; k < 8; ++k) Put<int16_t>(&b, 40 + 2 * k, 1, big_endian);
  Put<int16_t>(&b, 70, static_cast<int16_t>(datatype), big_endian);
  Put<int16_t>(&b, 72, static_cast<int16_t>(8 * sizeof(P)), big_endian);
  const float pixdim[4] = {1, 0.8f, 1.2f, 2.5f};
  for (int k = 0; k < 4; ++k) Put<float>(&b, 76 + 4 * k, pixdim[k], big_endian);
  Put<float>(&b, 108, 352, big_endian);
  Put<float>(&b, 112, slope, big_endian);
  Put<float>(&b, 116, inter, big_endian);
  b[123] = 2;                            // xyzt_units: mm.
  Put<int16_t>(&b, 254, 1, big_endian);  // sform_code: scanner.
  const double c = std::cos(0.3), s = std::sin(0.3);
  const float srow[12] = {static_cast<float>(0.8 * c),
                          static_cast<float>(-1.2 * s),
                          0,
                          -3,
                          static_cast<float>(0.8 * s),
                          static_cast<float>(1.2 * c),
                          0,
                          7.5f,
                          0,
                          0,
                          2.5f,
                          2};
  for (int k = 0; k < 12; ++k) Put<float>(&b, 280 + 4 * k, srow[k], big_endian);
  std::memcpy(b.data() + 344, "n+1\0", 4);
  for (size_t i = 0; i < values.size(); ++i) {
    Put<P>(&b, 352 + i * sizeof(P), static_cast<P>(values[i]), big_endian);
  }
  return b;
}

// Values that exercise a type: its extremes, zero, and a ramp in between (as doubles: every
// integer here is exact in long double, and converted to P exactly by Nifti()).
template <typename P>
std::vector<long double> ValuesFor() {
  std::vector<long double> v(kNx * kNy * kNz);
  const long double lo = std::numeric_limits<P>::lowest(), hi = std::numeric_limits<P>::max();
  const bool real = std::is_floating_point_v<P>;
  for (size_t i = 0; i < v.size(); ++i) {
    v[i] = real ? (static_cast<long double>(i) - 20.3L) * 1.7L
                : std::floor(lo + (hi - lo) * static_cast<long double>(i) / (v.size() - 1));
    if (!real) v[i] = std::clamp(v[i], lo, hi);
  }
  if (real) {
    v[0] = 3.0e38L;    // Large but finite in float.
    v[1] = -1.5e-39L;  // Subnormal in float.
  }
  v[2] = 0;
  return v;
}

std::string Write(const std::string& name, const std::string& bytes) {
  const std::string path = TempPath(name);
  std::ofstream(path, std::ios::binary) << bytes;
  return path;
}

struct ItkRead {
  ImageFrame frame;
  std::vector<float> voxels;
};

ItkRead ReadWithItk(const std::string& path) {
  RegisterItkImageIo();
  using Image = itk::Image<float, 3>;
  auto reader = itk::ImageFileReader<Image>::New();
  reader->SetFileName(path);
  reader->Update();
  const Image* image = reader->GetOutput();
  ItkRead out;
  for (int a = 0; a < 3; ++a) {
    out.frame.size[a] = static_cast<int>(image->GetLargestPossibleRegion().GetSize()[a]);
    out.frame.spacing[a] = image->GetSpacing()[a];
    out.frame.origin[a] = image->GetOrigin()[a];
    for (int r = 0; r < 3; ++r) out.frame.direction[3 * r + a] = image->GetDirection()[r][a];
  }
  const float* p = image->GetBufferPointer();
  out.voxels.assign(p, p + out.frame.num_voxels());
  return out;
}

void ExpectSameAsItk(const std::string& path) {
  SCOPED_TRACE(path);
  const ItkRead itk = ReadWithItk(path);
  absl::StatusOr<Volume> ours = ReadVolume(path);
  ASSERT_TRUE(ours.ok()) << ours.status();
  EXPECT_EQ(ours->frame.size, itk.frame.size);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(ours->frame.spacing[k], itk.frame.spacing[k]);
    EXPECT_EQ(ours->frame.origin[k], itk.frame.origin[k]);
  }
  for (int k = 0; k < 9; ++k) EXPECT_EQ(ours->frame.direction[k], itk.frame.direction[k]) << k;
  ASSERT_EQ(ours->voxels.size(), itk.voxels.size());
  for (size_t i = 0; i < itk.voxels.size(); ++i) {
    uint32_t a, b;
    std::memcpy(&a, &ours->voxels[i], 4);
    std::memcpy(&b, &itk.voxels[i], 4);
    EXPECT_EQ(a, b) << "voxel " << i << ": " << ours->voxels[i] << " vs ITK's " << itk.voxels[i];
  }
  // The unchecked read (a client's) gives the same.
  absl::StatusOr<Volume> unchecked = ReadVolumeUnchecked(path);
  ASSERT_TRUE(unchecked.ok()) << unchecked.status();
  EXPECT_EQ(std::memcmp(unchecked->voxels.data(), itk.voxels.data(), 4 * itk.voxels.size()), 0);
}

template <typename P>
void EveryVariant(int datatype, const std::string& name) {
  const std::vector<long double> values = ValuesFor<P>();
  // A zero slope means none (ITK: slope 1, the intercept still applies).
  const std::pair<float, float> scalings[] = {{0, 0},     {0, 5},        {1, 0},
                                              {2.5f, -3}, {0.001f, 100}, {1, 7}};
  int n = 0;
  for (const auto& [slope, inter] : scalings) {
    for (bool big : {false, true}) {
      // Scaled extremes of the widest types overflow float; those are the NaN/Inf test's.
      std::vector<long double> v = values;
      if ((slope > 1 || inter != 0) && std::is_floating_point_v<P>) v[0] = 1e30;
      const std::string bytes = Nifti<P>(datatype, v, slope, inter, big);
      const std::string base = absl::StrCat(name, "_", n++);
      ExpectSameAsItk(Write(base + ".nii", bytes));
      ExpectSameAsItk(Write(base + ".nii.gz", Gzip(bytes)));
    }
  }
}

TEST(NiftiVoxelsTest, EveryDatatypeScalingAndByteOrderReadsAsItkReadsIt) {
  EveryVariant<uint8_t>(2, "u8");
  EveryVariant<int8_t>(256, "i8");
  EveryVariant<int16_t>(4, "i16");
  EveryVariant<uint16_t>(512, "u16");
  EveryVariant<int32_t>(8, "i32");
  EveryVariant<uint32_t>(768, "u32");
  EveryVariant<int64_t>(1024, "i64");
  EveryVariant<uint64_t>(1280, "u64");
  EveryVariant<float>(16, "f32");
  EveryVariant<double>(64, "f64");
}

TEST(NiftiVoxelsTest, SeveralGzipMembersReadAsOne) {
  // bgzip and `cat a.gz b.gz` write several members; the split falls inside the voxels.
  const std::string bytes = Nifti<int16_t>(4, ValuesFor<int16_t>(), 0, 0, false);
  const std::string path =
      Write("members.nii.gz",
            Gzip(bytes.substr(0, 400)) + Gzip(bytes.substr(400, 50)) + Gzip(bytes.substr(450)));
  absl::StatusOr<Volume> v = ReadVolume(path);
  ASSERT_TRUE(v.ok()) << v.status();
  const std::vector<long double> values = ValuesFor<int16_t>();
  ASSERT_EQ(v->voxels.size(), values.size());
  for (size_t i = 0; i < values.size(); ++i) {
    EXPECT_EQ(v->voxels[i], static_cast<float>(static_cast<int16_t>(values[i]))) << i;
  }
}

TEST(NiftiVoxelsTest, ACorruptMemberIsRefusedNamingTheFile) {
  const std::string bytes = Nifti<float>(16, ValuesFor<float>(), 0, 0, false);
  std::string gz = Gzip(bytes);
  gz[gz.size() - 6] ^= 0x5a;  // The CRC-32 in the trailer.
  const std::string path = Write("crc.nii.gz", gz);
  absl::StatusOr<Volume> v = ReadVolume(path);
  ASSERT_EQ(v.status().code(), absl::StatusCode::kInvalidArgument) << v.status();
  EXPECT_THAT(v.status().message(), HasSubstr(path));
  EXPECT_THAT(std::string(v.status().message()), HasSubstr("corrupt"));
}

TEST(NiftiVoxelsTest, TruncatedVoxelsAreRefusedWithTheByteCounts) {
  const std::string bytes = Nifti<float>(16, ValuesFor<float>(), 0, 0, false);
  const std::string cut = bytes.substr(0, bytes.size() - 40);
  for (const auto& [name, file] :
       {std::pair{std::string("cut.nii"), cut}, std::pair{std::string("cut.nii.gz"), Gzip(cut)}}) {
    absl::StatusOr<Volume> v = ReadVolume(Write(name, file));
    ASSERT_EQ(v.status().code(), absl::StatusCode::kInvalidArgument) << name << v.status();
    EXPECT_THAT(v.status().message(), HasSubstr("200 of 240 bytes present (truncated)"));
  }
}

TEST(NiftiVoxelsTest, NonFiniteVoxelsAreRefusedNamingTheVoxelUnlessUnchecked) {
  std::vector<long double> values = ValuesFor<float>();
  // Past the bytes inflated with the header (which the header check scans, checked or not).
  values[55] = std::numeric_limits<long double>::quiet_NaN();
  const std::string nan = Nifti<float>(16, values, 0, 0, true);
  // Finite stored values that the scaling takes past float's range.
  const std::string big = Nifti<int16_t>(4, ValuesFor<int16_t>(), 1e35f, 0, false);
  for (const auto& [name, file, voxel] : {std::tuple{std::string("nan.nii.gz"), Gzip(nan), 55},
                                          std::tuple{std::string("scaled.nii"), big, 0}}) {
    const std::string path = Write(name, file);
    absl::StatusOr<Volume> v = ReadVolume(path);
    ASSERT_EQ(v.status().code(), absl::StatusCode::kInvalidArgument) << name << v.status();
    EXPECT_THAT(v.status().message(),
                HasSubstr(absl::StrCat("voxel ", voxel, " is not finite (NaN or infinite)")));
    EXPECT_TRUE(ReadVolumeUnchecked(path).ok()) << name << ReadVolumeUnchecked(path).status();
  }
}

TEST(NiftiVoxelsTest, AStreamLongerThanItsVoxelsIsReadByItkTheSame) {
  // 100 KiB of zeros after the voxels inside the stream: more than the 64 KiB of padding this
  // reader takes; ITK reads the voxels and ignores the rest.
  const std::string bytes = Nifti<uint16_t>(512, ValuesFor<uint16_t>(), 2, 1, false);
  ExpectSameAsItk(Write("padded.nii.gz", Gzip(bytes + std::string(100 << 10, '\0'))));
  ExpectSameAsItk(Write("padded_a_little.nii.gz", Gzip(bytes + std::string(1000, '\0'))));
}

}  // namespace
}  // namespace ddm::volume

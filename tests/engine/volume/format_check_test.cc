// Header checks before ITK: files written by the real ITK writers pass with the right sizes;
// hostile variants of them (a data file naming another file, NaN geometry, zero or huge dims,
// truncated or corrupt payloads, a small file claiming a huge image) are refused naming the
// field, and ReadVolume returns those errors instead of letting ITK abort or zero-fill.
#include "ddm/volume/format_check.h"

#include <unistd.h>

#include <zlib.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "ddm/volume/volume_io.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "scratch_dir.h"

namespace ddm::volume {
namespace {

using ::testing::HasSubstr;

std::string TempPath(const std::string& name) {
  return testing::ScratchPath("ddm_format_check_test", name);
}

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

std::string Write(const std::string& name, const std::string& bytes) {
  const std::string path = TempPath(name);
  std::ofstream(path, std::ios::binary) << bytes;
  return path;
}

std::string Gzip(const std::string& bytes) {
  const std::string path = TempPath("gzip.tmp");
  gzFile g = gzopen(path.c_str(), "wb");
  gzwrite(g, bytes.data(), static_cast<unsigned>(bytes.size()));
  gzclose(g);
  return Slurp(path);
}

// A 6×5×4 oblique volume written by ITK (through WriteVolume) in the given format.
std::string Written(const std::string& name) {
  Volume v;
  v.frame.size = {6, 5, 4};
  v.frame.origin = {-3, 7.5, 2};
  v.frame.spacing = {0.8, 1.2, 2.5};
  const double c = std::cos(0.3), s = std::sin(0.3);
  v.frame.direction = {c, -s, 0, s, c, 0, 0, 0, 1};
  v.voxels.resize(v.frame.num_voxels());
  for (size_t i = 0; i < v.voxels.size(); ++i) v.voxels[i] = static_cast<float>(i);
  const std::string path = TempPath(name);
  EXPECT_TRUE(WriteVolume(path, v).ok());
  return path;
}

template <typename T>
void Poke(std::string* bytes, size_t at, T value) {
  std::memcpy(bytes->data() + at, &value, sizeof(T));
}

absl::Status Check(const std::string& path, FileFormat f, FormatLimits limits = {}) {
  return CheckImageFile(path, f, limits).status();
}

void ExpectInvalid(const absl::Status& s, const std::string& says) {
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_THAT(std::string(s.message()), HasSubstr(says));
}

// --- What ITK writes passes, with the sizes the header implies. -----------------------------

TEST(FormatCheckTest, FilesWrittenByItkPass) {
  for (const auto& [name, format] :
       {std::pair{"ok.nii", FileFormat::kNifti}, std::pair{"ok.nii.gz", FileFormat::kNifti},
        std::pair{"ok.nrrd", FileFormat::kNrrd}, std::pair{"ok.mha", FileFormat::kMetaImage}}) {
    const std::string path = Written(name);
    auto info = CheckImageFile(path, format);
    ASSERT_TRUE(info.ok()) << name << ": " << info.status();
    EXPECT_EQ(info->size, (std::array<int64_t, 3>{6, 5, 4})) << name;
    EXPECT_EQ(info->bytes_per_voxel, 4) << name;
    EXPECT_EQ(info->data_bytes, 6 * 5 * 4 * 4) << name;
    EXPECT_FALSE(info->external_data);
    auto sniffed = SniffImageFile(path);
    ASSERT_TRUE(sniffed.ok()) << name;
    EXPECT_EQ(*sniffed, format) << name;
  }
}

// --- No file but the uploaded one. -----------------------------------------------------------

std::string NrrdHeader(const std::string& extra, const std::string& encoding = "raw") {
  return absl::StrCat("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 4\nencoding: ", encoding,
                      "\n", extra, "\n");
}

TEST(FormatCheckTest, NrrdNamingAnotherFileIsRefusedInUploadsInEverySpelling) {
  for (const char* field : {"data file: /etc/passwd", "datafile: /etc/passwd",
                            "Data File: /dev/zero", "data  file: LIST", "DATAFILE: x.raw"}) {
    const std::string path = Write("ext.nrrd", NrrdHeader(std::string(field) + "\nbyte skip: 3"));
    ExpectInvalid(Check(path, FileFormat::kNrrd), "'data file' names another file");
  }
  // ReadVolume (the client) reads a header naming its data file, whatever its extension: the
  // user's own files (the client decodes them and uploads the voxels).
  {
    Write("local.raw", std::string(64, '\x07'));
    const std::string path = Write("local.nrrd", NrrdHeader("data file: local.raw"));
    auto v = ReadVolume(path);
    ASSERT_TRUE(v.ok()) << v.status();
    EXPECT_EQ(v->voxels[63], 7.0f);
  }
  // A detached header is allowed where the caller says so (the client, its user's files).
  FormatLimits client;
  client.allow_external_data = true;
  const std::string path = Write("ext.nhdr", NrrdHeader("data file: ext.raw"));
  auto info = CheckImageFile(path, FileFormat::kNrrd, client);
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_TRUE(info->external_data);
}

TEST(FormatCheckTest, MetaImageNamingAnotherFileIsRefusedInUploads) {
  const std::string base =
      "ObjectType = Image\nNDims = 3\nBinaryData = True\nDimSize = 4 4 4\n"
      "ElementType = MET_UCHAR\n";
  for (const char* line : {"ElementDataFile = /etc/passwd\n", "ElementDataFile = LIST\n",
                           "ElementDataFile = img%03d.raw 1 4 1\n"}) {
    const std::string path = Write("ext.mha", base + line + std::string(64, '\0'));
    ExpectInvalid(Check(path, FileFormat::kMetaImage), "names another file");
  }
  // MetaIO's keys are case-sensitive: it reads past "ElementDaTaFile = LOCAL" into the data for
  // its data file key (found by fuzz_upload_metaimage), so a known key in another case is
  // refused.
  for (const char* line : {"elementdatafile = /dev/zero\n",
                           "ElementDaTaFile = LOCAL\nElementDataFile = /etc/passwd\n"}) {
    const std::string path = Write("case.mha", base + line + std::string(64, '\0'));
    ExpectInvalid(Check(path, FileFormat::kMetaImage), "case-sensitive");
  }
  {  // The client reads a .mha naming its data file (its user's own files).
    Write("local_mha.raw", std::string(64, '\x05'));
    const std::string path = Write("local.mha", base + "ElementDataFile = local_mha.raw\n");
    auto v = ReadVolume(path);
    ASSERT_TRUE(v.ok()) << v.status();
    EXPECT_EQ(v->voxels[0], 5.0f);
  }
  const std::string skip = Write(
      "skip.mha", "HeaderSize = 10\n" + base + "ElementDataFile = LOCAL\n" + std::string(64, '\0'));
  ExpectInvalid(Check(skip, FileFormat::kMetaImage), "HeaderSize");
}

// Found by a hostile-tenant test: readers that end a line at a lone '\r' (NRRD) or take ':'
// for '=' (MetaImage) saw a data file where the check saw a comment or nothing.
TEST(FormatCheckTest, LineEndingsAndSeparatorsCannotHideADataFile) {
  const std::string secret = Write("secret.txt", "SECRET-CONTENT\n");
  const std::string nrrd = "NRRD0004\n# c\rdata file: " + secret +
                           "\ntype: uchar\ndimension: 3\nsizes: 1 1 1\nencoding: raw\n"
                           "byte skip: 3\n\n" +
                           std::string(64, '\0');
  const std::string nrrd_path = Write("cr.nrrd", nrrd);
  ExpectInvalid(Check(nrrd_path, FileFormat::kNrrd), "carriage return");
  ExpectInvalid(ReadVolume(nrrd_path).status(), "carriage return");
  const std::string base =
      "ObjectType = Image\nNDims = 3\nDimSize = 1 1 1\n"
      "ElementType = MET_UCHAR\nBinaryData = True\n";
  for (const std::string& line :
       {"ElementDataFile: " + secret + "%.0d 0 = 1\n", std::string("ElementDataFile: LIST =\n"),
        "ElementDataFile: " + secret + "%.0d 0 0 1 =\n"}) {
    const std::string mha_path =
        Write("colon.mha", base + line + "ElementDataFile = LOCAL\n" + std::string(64, '\0'));
    ExpectInvalid(Check(mha_path, FileFormat::kMetaImage), "is not a 'Key = Value' line");
    ExpectInvalid(ReadVolume(mha_path).status(), "is not a 'Key = Value' line");
  }
  // MetaIO keeps a leading vertical tab or form feed in a value that a whitespace strip would
  // drop: "\vLOCAL" named a file next to the upload (found by fuzz_upload_metaimage).
  for (const char* control : {"\v", "\f", "\x01", "\x7f"}) {
    Write(std::string(control) + "LOCAL", std::string(64, '\x09'));
    const std::string mha_path =
        Write("vt.mha", base + "ElementDataFile = " + control + "LOCAL\n" + std::string(64, '\0'));
    ExpectInvalid(Check(mha_path, FileFormat::kMetaImage), "control character");
    ExpectInvalid(ReadVolume(mha_path).status(), "control character");
  }
  const std::string ff_nrrd =
      Write("ff.nrrd", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 1 1 1\nencoding: raw\f\n\n" +
                           std::string(1, '\0'));
  ExpectInvalid(Check(ff_nrrd, FileFormat::kNrrd), "control character 0x0c");
  // Tabs stay fine.
  const std::string tab_mha =
      Write("tab.mha", base + "ElementDataFile =\tLOCAL\t\n" + std::string(1, '\0'));
  EXPECT_TRUE(Check(tab_mha, FileFormat::kMetaImage).ok());
  // CR LF line ends stay fine.
  std::string crlf = Slurp(Written("crlf.nrrd"));
  const size_t end = crlf.find("\n\n");
  std::string header = crlf.substr(0, end);
  std::string fixed;
  for (char c : header) {
    if (c == '\n') fixed += '\r';
    fixed += c;
  }
  crlf = fixed + "\r\n\r\n" + crlf.substr(end + 2);
  EXPECT_TRUE(Check(Write("crlf.nrrd", crlf), FileFormat::kNrrd).ok());
}

TEST(FormatCheckTest, TwoFileNiftiIsRefused) {
  std::string bytes = Slurp(Written("pair.nii"));
  std::memcpy(bytes.data() + 344, "ni1\0", 4);
  ExpectInvalid(Check(Write("pair.nii", bytes), FileFormat::kNifti), "two-file");
}

// --- Geometry and dims. -----------------------------------------------------------------------

TEST(FormatCheckTest, NiftiWithNonFiniteGeometryIsRefusedNamingTheField) {
  const std::string good = Slurp(Written("geo.nii"));
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  struct Case {
    size_t at;
    float value;
    const char* field;
  };
  for (const Case& c :
       {Case{280, nan, "srow_x[0] is not finite"}, Case{300, inf, "srow_y[1] is not finite"},
        Case{80, nan, "pixdim[1] is not finite"}, Case{84, 0.0f, "pixdim[2] is 0"},
        Case{108, 1e9f, "vox_offset"}, Case{108, nan, "vox_offset"},
        Case{112, nan, "scl_slope is not finite"}, Case{256, nan, "quatern_b is not finite"},
        Case{256, 0.9f, "not a rotation"}}) {
    std::string bytes = good;
    Poke<int16_t>(&bytes, 252, 1);  // qform_code
    Poke<int16_t>(&bytes, 254, 1);  // sform_code
    Poke<float>(&bytes, c.at, c.value);
    if (c.at == 256) Poke<float>(&bytes, 260, 0.9f);
    const std::string path = Write("geo_bad.nii", bytes);
    ExpectInvalid(Check(path, FileFormat::kNifti), c.field);
    // The client's reader says the same instead of aborting inside ITK.
    ExpectInvalid(ReadVolume(path).status(), c.field);
    // And compressed.
    const std::string gz = Write("geo_bad.nii.gz", Gzip(bytes));
    ExpectInvalid(Check(gz, FileFormat::kNifti), c.field);
  }
  // A singular sform.
  std::string bytes = good;
  Poke<int16_t>(&bytes, 254, 1);
  for (int k = 0; k < 4; ++k) Poke<float>(&bytes, 296 + 4 * k, 0.0f);  // srow_y = 0
  ExpectInvalid(Check(Write("singular.nii", bytes), FileFormat::kNifti), "singular");
}

TEST(FormatCheckTest, ZeroNegativeAndHugeDimsAreRefused) {
  const std::string good = Slurp(Written("dims.nii"));
  for (int16_t d : {int16_t{0}, int16_t{-5}}) {
    std::string bytes = good;
    Poke<int16_t>(&bytes, 42, d);  // dim[1]
    ExpectInvalid(Check(Write("dims_bad.nii", bytes), FileFormat::kNifti), "size[0]");
  }
  std::string bytes = good;
  Poke<int16_t>(&bytes, 70, 32);  // datatype: complex64
  Poke<int16_t>(&bytes, 72, 64);
  ExpectInvalid(Check(Write("complex.nii", bytes), FileFormat::kNifti), "datatype 32");
  // A MetaImage with a zero dim (it crashed the server).
  const std::string mha =
      "ObjectType = Image\nNDims = 3\nBinaryData = True\nDimSize = 0 16 16\n"
      "ElementType = MET_UCHAR\nElementDataFile = LOCAL\n" +
      std::string(256, '\0');
  ExpectInvalid(Check(Write("zero.mha", mha), FileFormat::kMetaImage), "size[0] = 0");
  // Over the limits: ResourceExhausted before any decompression.
  FormatLimits small;
  small.max_dim = 5;
  EXPECT_EQ(Check(Written("big.nii.gz"), FileFormat::kNifti, small).code(),
            absl::StatusCode::kResourceExhausted);
  small.max_dim = 4096;
  small.max_voxels = 100;
  EXPECT_EQ(Check(Written("big.nrrd"), FileFormat::kNrrd, small).code(),
            absl::StatusCode::kResourceExhausted);
}

// Replaces the line of `text` that starts with `key` by `line`.
std::string WithLine(const std::string& text, const std::string& key, const std::string& line) {
  const size_t at = text.find("\n" + key);
  EXPECT_NE(at, std::string::npos) << key;
  const size_t end = text.find('\n', at + 1);
  return text.substr(0, at + 1) + line + text.substr(end);
}

TEST(FormatCheckTest, NrrdAndMetaImageGeometryIsChecked) {
  const std::string nrrd = Slurp(Written("geo.nrrd"));
  for (const auto& [key, line, says] :
       {std::tuple{"space origin", "space origin: (nan,0,0)", "space origin[0] is not finite"},
        std::tuple{"space directions", "space directions: (1,0,0) (0,inf,0) (0,0,1)",
                   "space directions[1][1] is not finite"},
        std::tuple{"space directions", "space directions: (1,0,0) (2,0,0) (0,0,1)", "degenerate"},
        std::tuple{"sizes", "sizes: 6 0 4", "size[1] = 0"},
        std::tuple{"sizes", "sizes: 6 5", "not 3 integers"},
        std::tuple{"encoding", "encoding: bzip2", "encoding 'bzip2' is not supported"},
        std::tuple{"type", "type: block", "type 'block'"}}) {
    const std::string path = Write("geo_bad.nrrd", WithLine(nrrd, key, line));
    ExpectInvalid(Check(path, FileFormat::kNrrd), says);
    ExpectInvalid(ReadVolume(path).status(), says);
  }
  const std::string mha = Slurp(Written("geo.mha"));
  for (const auto& [key, line, says] :
       {std::tuple{"ElementSpacing", "ElementSpacing = 1 nan 1", "ElementSpacing[1]"},
        std::tuple{"Offset", "Offset = 0 0 inf", "Offset[2] is not finite"},
        std::tuple{"TransformMatrix", "TransformMatrix = 1 0 0 0 0 0 0 0 1", "singular"},
        std::tuple{"DimSize", "DimSize = 6 5 -4", "size[2] = -4"},
        std::tuple{"ElementType", "ElementType = MET_STRING", "MET_STRING"},
        std::tuple{"NDims", "NDims = 4", "NDims must be 3"}}) {
    const std::string path = Write("geo_bad.mha", WithLine(mha, key, line));
    ExpectInvalid(Check(path, FileFormat::kMetaImage), says);
    ExpectInvalid(ReadVolume(path).status(), says);
  }
}

// --- Every voxel byte present, compressed data intact. ---------------------------------------

TEST(FormatCheckTest, TruncatedFilesAreRefusedNotZeroFilled) {
  for (const auto& [name, format] :
       {std::pair{"cut.nii", FileFormat::kNifti}, std::pair{"cut.nii.gz", FileFormat::kNifti},
        std::pair{"cut.nrrd", FileFormat::kNrrd}, std::pair{"cut.mha", FileFormat::kMetaImage}}) {
    std::string bytes = Slurp(Written(name));
    bytes.resize(bytes.size() - 30);
    const std::string path = Write(name, bytes);
    const absl::Status s = Check(path, format);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << name << ": " << s;
    EXPECT_TRUE(absl::StrContains(s.message(), "truncated") ||
                absl::StrContains(s.message(), "corrupt"))
        << name << ": " << s;
    // ReadVolume checks a NIfTI file's voxel bytes while ITK reads them: the check's answer
    // (not ITK's zero-filled volume, nor its own message) is the one returned.
    const absl::Status read = ReadVolume(path).status();
    EXPECT_EQ(read.code(), absl::StatusCode::kInvalidArgument) << name;
    EXPECT_TRUE(absl::StrContains(read.message(), "truncated") ||
                absl::StrContains(read.message(), "corrupt"))
        << name << ": " << read;
    // Without check_data a NIfTI file's data is left to the caller (an uncompressed one's size
    // is still checked); NRRD and MetaImage data are read in full all the same.
    FormatLimits header_only;
    header_only.check_data = false;
    const absl::Status header = Check(path, format, header_only);
    if (std::string(name) == "cut.nii.gz") {
      EXPECT_TRUE(header.ok()) << name << ": " << header;
    } else {
      EXPECT_EQ(header.code(), absl::StatusCode::kInvalidArgument) << name << ": " << header;
    }
  }
  // vox_offset past the end of the data.
  std::string bytes = Slurp(Written("offset.nii"));
  Poke<float>(&bytes, 108, 1024.0f);
  ExpectInvalid(Check(Write("offset.nii", bytes), FileFormat::kNifti), "truncated");
  // A small .nii.gz whose header claims 1024×1024×512: refused at once by a server's limits,
  // and as truncated (after inflating what is there) without them.
  std::string huge = Slurp(Written("huge.nii"));
  Poke<int16_t>(&huge, 42, 1024);
  Poke<int16_t>(&huge, 44, 1024);
  Poke<int16_t>(&huge, 46, 512);
  const std::string path = Write("huge.nii.gz", Gzip(huge));
  FormatLimits server;
  server.max_voxels = 256 * 256 * 256;
  EXPECT_EQ(Check(path, FileFormat::kNifti, server).code(), absl::StatusCode::kResourceExhausted);
  ExpectInvalid(Check(path, FileFormat::kNifti), "truncated");
}

TEST(FormatCheckTest, CorruptCompressedDataIsRefused) {
  // MetaImage (ITK writes it zlib-compressed): flip bytes in the middle of the stream.
  std::string mha = Slurp(Written("corrupt.mha"));
  const size_t data = mha.find("ElementDataFile = LOCAL\n") + 24;
  ASSERT_LT(data + 20, mha.size());
  for (size_t i = data + 8; i < mha.size() - 6; i += 3) mha[i] = static_cast<char>(mha[i] ^ 0x5a);
  ExpectInvalid(Check(Write("corrupt.mha", mha), FileFormat::kMetaImage), "corrupt");
  // NRRD saying gzip over a raw body.
  const std::string raw = NrrdHeader("", "gzip") + std::string(64, '\x11');
  ExpectInvalid(Check(Write("notgz.nrrd", raw), FileFormat::kNrrd), "corrupt");
  // A .nii.gz with a damaged checksum.
  std::string gz = Slurp(Written("crc.nii.gz"));
  gz[gz.size() - 6] = static_cast<char>(gz[gz.size() - 6] ^ 0xff);
  ExpectInvalid(Check(Write("crc.nii.gz", gz), FileFormat::kNifti), "corrupt");
  // ITK reads a .nii.gz while its data is checked (ReadVolume): damaged deflate data, a
  // zeroed block and garbage after a cut, all past the header, end as the sequential check
  // does (with its error), without hanging.
  Volume big;
  big.frame.size = {64, 64, 40};
  big.voxels.resize(big.frame.num_voxels());
  uint32_t random = 12345;  // Noise, so that the deflate stream is long.
  for (float& v : big.voxels) {
    random = random * 1103515245u + 12345u;
    v = static_cast<float>((random >> 8) % 1000);
  }
  const std::string big_path = TempPath("damaged.nii.gz");
  ASSERT_TRUE(WriteVolume(big_path, big).ok());
  const std::string good = Slurp(big_path);
  ASSERT_GT(good.size(), 20000u);
  std::vector<std::string> damaged(3, good);
  for (size_t i = good.size() / 2; i + 8 < good.size(); i += 3) damaged[0][i] ^= 0x5a;
  for (size_t i = good.size() / 3; i < 2 * good.size() / 3; ++i) damaged[1][i] = 0;
  damaged[2].resize(good.size() / 2);
  damaged[2] += std::string(good.size(), '\x7f');
  for (size_t k = 0; k < damaged.size(); ++k) {
    const std::string path = Write("damaged.nii.gz", damaged[k]);
    FormatLimits header_only;
    header_only.check_data = false;
    EXPECT_TRUE(Check(path, FileFormat::kNifti, header_only).ok()) << k;
    SCOPED_TRACE(absl::StrCat("damage ", k));
    const absl::Status checked = Check(path, FileFormat::kNifti);
    const absl::Status read = ReadVolume(path).status();
    EXPECT_EQ(read.code(), checked.code()) << read << " / " << checked;
    // Garbage after a cut may inflate to bytes (the check bounds what follows the voxels, it
    // does not demand the stream's end there): only the first two are refused.
    if (k < 2) ExpectInvalid(read, "corrupt");
  }
}

// The format WriteVolume writes for these extensions.
FileFormat FormatOf(const std::string& ext) {
  return ext == ".nrrd"  ? FileFormat::kNrrd
         : ext == ".mha" ? FileFormat::kMetaImage
                         : FileFormat::kNifti;
}

// NaN and infinite voxels are found in the files' own bytes (ITK turned them into 0: a second
// hostile-tenant run uploaded an all-NaN float NIfTI as an all-zero volume).
TEST(FormatCheckTest, NonFiniteVoxelsAreRefused) {
  for (const std::string ext : {".nii", ".nii.gz", ".nrrd", ".mha"}) {
    Volume v;
    v.frame.size = {5, 4, 3};
    v.voxels.assign(60, 2.5f);
    v.voxels[7] = std::numeric_limits<float>::quiet_NaN();
    v.voxels[9] = std::numeric_limits<float>::infinity();
    const std::string path = TempPath("nan" + ext);
    ASSERT_TRUE(WriteVolume(path, v).ok()) << ext;
    const FileFormat f = FormatOf(ext);
    ExpectInvalid(Check(path, f), "voxel 7 is not finite");
    ExpectInvalid(ReadVolume(path).status(), "voxel 7 is not finite");
    v.voxels[7] = v.voxels[9] = 1.0f;  // And without them, fine.
    ASSERT_TRUE(WriteVolume(path, v).ok());
    EXPECT_TRUE(Check(path, f).ok()) << ext;
  }
}

// Past the first blocks the scan reads (256 KiB, which the header's read need not align with
// the voxels): the voxel is still found, and its index is right.
TEST(FormatCheckTest, NonFiniteVoxelFarInTheDataIsFound) {
  for (const std::string ext : {".nii", ".nii.gz", ".nrrd", ".mha"}) {
    Volume v;
    v.frame.size = {64, 64, 40};
    v.voxels.assign(64 * 64 * 40, 1.5f);
    v.voxels[65537 * 2 + 3] = -std::numeric_limits<float>::infinity();
    const std::string path = TempPath("far_nan" + ext);
    ASSERT_TRUE(WriteVolume(path, v).ok()) << ext;
    const FileFormat f = FormatOf(ext);
    ExpectInvalid(Check(path, f), "voxel 131077 is not finite");
    ExpectInvalid(ReadVolume(path).status(), "voxel 131077 is not finite");
    FormatLimits header_only;
    header_only.check_data = false;
    if (f == FileFormat::kNifti) {
      EXPECT_TRUE(Check(path, f, header_only).ok()) << ext;
    } else {
      ExpectInvalid(Check(path, f, header_only), "voxel 131077 is not finite");
    }
  }
}

TEST(FormatCheckTest, GarbageIsNotAnImage) {
  ExpectInvalid(Check(Write("junk.nii", std::string(400, 'x')), FileFormat::kNifti), "sizeof_hdr");
  ExpectInvalid(Check(Write("junk.nrrd", "NRRD0004\nno colon here\n\n"), FileFormat::kNrrd),
                "not a 'field: value' line");
  ExpectInvalid(Check(Write("dup.nrrd", NrrdHeader("sizes: 4 4 4")), FileFormat::kNrrd),
                "appears twice");
  ExpectInvalid(Check(Write("short.nii", "abc"), FileFormat::kNifti), "less than a NIfTI header");
  EXPECT_EQ(Check(TempPath("missing.nii"), FileFormat::kNifti).code(), absl::StatusCode::kNotFound);
  EXPECT_FALSE(SniffImageFile(Write("junk.bin", std::string(10, 'q'))).ok());
}

}  // namespace
}  // namespace ddm::volume

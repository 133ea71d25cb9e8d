// Header checks of NIfTI, NRRD and MetaImage files, written from the formats' specifications;
// zlib for the compressed payloads (inflated only as far as the header's size implies).
#include "ddm/volume/format_check.h"

#include <zlib.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <optional>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "absl/strings/strip.h"
#include "nifti_datatypes.h"

namespace ddm::volume {
namespace {

// Largest text header read (NRRD, MetaImage), bytes.
constexpr int64_t kMaxTextHeader = 1 << 20;
// Largest NIfTI vox_offset (the header plus its extensions), bytes.
constexpr int64_t kMaxNiftiOffset = 64 << 20;
// Shown of a client's string in an error.
constexpr size_t kEcho = 40;

std::string Echo(absl::string_view s) {
  std::string out;
  for (char c : s.substr(0, kEcho)) out += std::isprint(static_cast<unsigned char>(c)) ? c : '?';
  if (s.size() > kEcho) out += "...";
  return out;
}

absl::Status Invalid(FileFormat f, absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat(FileFormatName(f), " ", what));
}

class File {
 public:
  static absl::StatusOr<std::unique_ptr<File>> Open(const std::string& path) {
    FILE* f = std::fopen(path.c_str(), "rb");
    if (f == nullptr) {
      if (errno == ENOENT) return absl::NotFoundError(absl::StrCat(path, ": no such file"));
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": cannot open (", std::strerror(errno), ")"));
    }
    auto out = std::unique_ptr<File>(new File(f));
    if (std::fseek(f, 0, SEEK_END) != 0) return absl::InvalidArgumentError(path + ": not a file");
    out->size_ = std::ftell(f);
    if (out->size_ < 0 || std::fseek(f, 0, SEEK_SET) != 0) {
      return absl::InvalidArgumentError(path + ": not a regular file");
    }
    return out;
  }
  ~File() { std::fclose(f_); }
  int64_t size() const { return size_; }
  // Up to `n` bytes from `offset`.
  std::string Read(int64_t offset, int64_t n) {
    std::string out;
    if (offset >= size_ || std::fseek(f_, offset, SEEK_SET) != 0) return out;
    out.resize(static_cast<size_t>(std::min(n, size_ - offset)));
    out.resize(std::fread(out.data(), 1, out.size(), f_));
    return out;
  }
  FILE* handle() { return f_; }

 private:
  explicit File(FILE* f) : f_(f) {}
  FILE* f_;
  int64_t size_ = 0;
};

// Scans float voxels as their bytes stream by: ITK turns NaN into 0 on some paths, so
// non-finite values are found in the file's own bytes. No-op for integer types.
class FiniteScan {
 public:
  FiniteScan() = default;
  FiniteScan(int bytes_per_voxel, bool is_float, bool swap)
      : bpv_(is_float ? bytes_per_voxel : 0), swap_(swap) {}
  void Feed(const char* data, size_t n) {
    if (bpv_ == 0 || bad_ >= 0) return;
    // The rest of a voxel split across two blocks first; then whole voxels in place, and the
    // start of the next split one kept (have_ < bpv_ <= 8 bytes always).
    if (have_ > 0) {
      const size_t take = std::min(n, static_cast<size_t>(bpv_ - have_));
      std::memcpy(carry_ + have_, data, take);
      have_ += static_cast<int>(take);
      data += take;
      n -= take;
      if (have_ < bpv_) return;
      have_ = 0;
      if (!Check(carry_)) return;
    }
    const size_t whole = n / static_cast<size_t>(bpv_);
    for (size_t i = 0; i < whole; ++i) {
      if (!Check(data + i * bpv_)) return;
    }
    const size_t rest = n - whole * bpv_;
    std::memcpy(carry_, data + whole * bpv_, rest);
    have_ = static_cast<int>(rest);
  }
  absl::Status Result(FileFormat f) const {
    if (bad_ < 0) return absl::OkStatus();
    return Invalid(f, absl::StrCat("data: voxel ", bad_, " is not finite (NaN or infinite)"));
  }

 private:
  // Whether the voxel at `p` (bpv_ bytes, in the file's byte order) is finite: its exponent
  // bits are not all ones. False (and bad_ set) when not.
  bool Check(const char* p) {
    char v[8];
    std::memcpy(v, p, bpv_);
    if (swap_) std::reverse(v, v + bpv_);
    bool finite;
    if (bpv_ == 4) {
      uint32_t bits;
      std::memcpy(&bits, v, 4);
      finite = (bits & 0x7f800000u) != 0x7f800000u;
    } else {
      uint64_t bits;
      std::memcpy(&bits, v, 8);
      finite = (bits & 0x7ff0000000000000ull) != 0x7ff0000000000000ull;
    }
    if (!finite) {
      bad_ = index_;
      return false;
    }
    ++index_;
    return true;
  }

  int bpv_ = 0;
  bool swap_ = false;
  char carry_[8];
  int have_ = 0;
  int64_t index_ = 0;
  int64_t bad_ = -1;
};

// Feeds `n` bytes of a file from `offset` to the scan.
void ScanFileBytes(File* file, int64_t offset, int64_t n, FiniteScan* scan) {
  constexpr int64_t kBlock = 1 << 20;
  for (int64_t at = 0; at < n; at += kBlock) {
    const std::string block = file->Read(offset + at, std::min(kBlock, n - at));
    scan->Feed(block.data(), block.size());
    if (static_cast<int64_t>(block.size()) < std::min(kBlock, n - at)) break;
  }
}

// The decompressed bytes of a zlib or gzip stream that starts at `offset` in a file.
class Inflater {
 public:
  Inflater(File* file, int64_t offset) : file_(file), offset_(offset) {
    zs_.zalloc = Z_NULL;
    zs_.zfree = Z_NULL;
    zs_.opaque = Z_NULL;
    ok_ = inflateInit2(&zs_, 15 + 32) == Z_OK;  // 32: zlib or gzip, from the stream's header.
  }
  ~Inflater() {
    if (ok_) inflateEnd(&zs_);
  }
  // After the voxels: lets the stream reach its end (a little padding is allowed), so that its
  // checksum is verified: corrupt data that inflates to the right length is still refused.
  absl::Status Finish(FileFormat f) {
    auto more = Read(64 << 10, nullptr, f);
    return more.ok() ? absl::OkStatus() : more.status();
  }
  // Decompresses up to `n` more bytes, appended to `out` (or counted only, when null). Returns
  // how many; fewer than `n` means the stream (or the file) ended.
  absl::StatusOr<int64_t> Read(int64_t n, std::string* out, FileFormat f,
                               FiniteScan* scan = nullptr) {
    if (!ok_) return absl::InternalError("zlib: inflateInit2 failed");
    int64_t done = 0;
    std::vector<unsigned char> buf(256 << 10);
    while (done < n && !ended_) {
      if (zs_.avail_in == 0) {
        if (std::fseek(file_->handle(), offset_, SEEK_SET) != 0) break;
        const size_t got = std::fread(in_.data(), 1, in_.size(), file_->handle());
        if (got == 0) break;  // The file ended inside the stream: truncated.
        offset_ += static_cast<int64_t>(got);
        zs_.next_in = in_.data();
        zs_.avail_in = static_cast<uInt>(got);
      }
      const int64_t want = std::min<int64_t>(n - done, static_cast<int64_t>(buf.size()));
      zs_.next_out = buf.data();
      zs_.avail_out = static_cast<uInt>(want);
      const int rc = inflate(&zs_, Z_NO_FLUSH);
      const int64_t produced = want - zs_.avail_out;
      if (out != nullptr) out->append(reinterpret_cast<const char*>(buf.data()), produced);
      if (scan != nullptr) scan->Feed(reinterpret_cast<const char*>(buf.data()), produced);
      done += produced;
      if (rc == Z_STREAM_END) {
        ended_ = true;
      } else if (rc == Z_NEED_DICT || rc == Z_DATA_ERROR || rc == Z_MEM_ERROR) {
        return Invalid(f, absl::StrCat("compressed data is corrupt (zlib: ",
                                       zs_.msg != nullptr ? zs_.msg : "error", ")"));
      } else if (rc == Z_BUF_ERROR && zs_.avail_in != 0 && produced == 0) {
        return Invalid(f, "compressed data is corrupt (zlib: no progress)");
      }
    }
    return done;
  }

 private:
  File* file_;
  int64_t offset_;
  z_stream zs_{};
  bool ok_ = false;
  bool ended_ = false;
  std::vector<unsigned char> in_ = std::vector<unsigned char>(256 << 10);
};

bool IsGzip(absl::string_view head) {
  return head.size() >= 2 && static_cast<unsigned char>(head[0]) == 0x1f &&
         static_cast<unsigned char>(head[1]) == 0x8b;
}

// `field` is the header field the sizes come from ("dim" names NIfTI's dim[1..3]).
absl::Status CheckSize(FileFormat f, const std::array<int64_t, 3>& size, int bytes_per_voxel,
                       const FormatLimits& limits, absl::string_view field, FormatInfo* info) {
  int64_t n = 1;
  for (int a = 0; a < 3; ++a) {
    const std::string from = field == "dim" ? absl::StrCat("dim[", a + 1, "]") : std::string(field);
    if (size[a] < 1) {
      return Invalid(
          f, absl::StrCat("header: size[", a, "] = ", size[a], " (", from, "; must be >= 1)"));
    }
    if (size[a] > limits.max_dim) {
      return absl::ResourceExhaustedError(
          absl::StrCat(FileFormatName(f), " header: size[", a, "] = ", size[a], " (", from,
                       ") exceeds the limit of ", limits.max_dim, " voxels per axis"));
    }
    n *= size[a];  // <= max_dim^3: no overflow for max_dim < 2^21.
  }
  if (n > limits.max_voxels) {
    return absl::ResourceExhaustedError(absl::StrCat(
        FileFormatName(f), " header: ", n, " voxels exceed the limit of ", limits.max_voxels));
  }
  info->format = f;
  info->size = size;
  info->bytes_per_voxel = bytes_per_voxel;
  info->data_bytes = n * bytes_per_voxel;
  return absl::OkStatus();
}

// The voxels are all there: `available` bytes from the data's start (decompressed).
absl::Status CheckDataBytes(FileFormat f, int64_t available, int64_t needed) {
  if (available < needed) {
    return Invalid(f,
                   absl::StrCat("data: ", available, " of ", needed, " bytes present (truncated)"));
  }
  return absl::OkStatus();
}

// Counts the decompressed bytes from `offset` (at most `needed`).
absl::Status CheckCompressedData(FileFormat f, File* file, int64_t offset, int64_t skip,
                                 int64_t needed, FiniteScan scan) {
  Inflater z(file, offset);
  auto skipped = z.Read(skip, nullptr, f);
  if (!skipped.ok()) return skipped.status();
  if (*skipped < skip) return CheckDataBytes(f, 0, needed);
  auto got = z.Read(needed, nullptr, f, &scan);
  if (!got.ok()) return got.status();
  if (auto s = CheckDataBytes(f, *got, needed); !s.ok()) return s;
  if (auto s = scan.Result(f); !s.ok()) return s;
  return z.Finish(f);
}

// |det| of a 3x3 matrix (rows) against the product of its row norms: 0 = degenerate.
// What ImageFrame::Validate accepts: voxel sizes and distances of the origin from 0, mm.
constexpr double kMinSpacingMm = 1e-6, kMaxSpacingMm = 1e6, kMaxOriginMm = 1e9;

bool NonDegenerate(const double m[9]) {
  const double det = m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) +
                     m[2] * (m[3] * m[7] - m[4] * m[6]);
  double norms = 1;
  for (int r = 0; r < 3; ++r) {
    norms *=
        std::sqrt(m[3 * r] * m[3 * r] + m[3 * r + 1] * m[3 * r + 1] + m[3 * r + 2] * m[3 * r + 2]);
  }
  return std::isfinite(det) && norms > 0 && std::abs(det) > 1e-6 * norms;
}

// ---------------------------------------------------------------------------------------------
// NIfTI-1 and NIfTI-2 (single file, optionally gzip-compressed).

class Fields {
 public:
  Fields(absl::string_view bytes, bool swap) : b_(bytes), swap_(swap) {}
  template <typename T>
  T Get(size_t at) const {
    return internal::NiftiField<T>(b_.data(), at, swap_);
  }

 private:
  absl::string_view b_;
  bool swap_;
};

absl::StatusOr<FormatInfo> CheckNifti(File* file, const FormatLimits& limits) {
  constexpr FileFormat f = FileFormat::kNifti;
  const std::string head = file->Read(0, 2);
  const bool gz = IsGzip(head);
  std::unique_ptr<Inflater> z;
  std::string hdr;
  if (gz) {
    z = std::make_unique<Inflater>(file, 0);
    auto got = z->Read(544, &hdr, f);
    if (!got.ok()) return got.status();
  } else {
    hdr = file->Read(0, 544);
  }
  if (hdr.size() < 348) {
    return Invalid(f, absl::StrCat("header: the file has ", hdr.size(),
                                   " bytes, less than a NIfTI header (348)"));
  }
  int32_t sizeof_hdr;
  std::memcpy(&sizeof_hdr, hdr.data(), 4);
  bool swap = false;
  if (sizeof_hdr != 348 && sizeof_hdr != 540) {
    sizeof_hdr = static_cast<int32_t>(__builtin_bswap32(static_cast<uint32_t>(sizeof_hdr)));
    swap = true;
  }
  if (sizeof_hdr != 348 && sizeof_hdr != 540) {
    return Invalid(f, "header: sizeof_hdr is neither 348 (NIfTI-1) nor 540 (NIfTI-2)");
  }
  const bool v2 = sizeof_hdr == 540;
  if (v2 && hdr.size() < 544) {
    return Invalid(f, absl::StrCat("header: the file has ", hdr.size(),
                                   " bytes, less than a NIfTI-2 header (540)"));
  }
  const Fields h(hdr, swap);
  // Magic: single-file only; a .hdr/.img pair would make the reader open another file.
  const absl::string_view magic =
      v2 ? absl::string_view(hdr).substr(4, 8) : absl::string_view(hdr).substr(344, 4);
  const bool single = v2 ? magic == absl::string_view("n+2\0\r\n\032\n", 8)
                         : magic == absl::string_view("n+1\0", 4);
  const bool pair = v2 ? magic == absl::string_view("ni2\0\r\n\032\n", 8)
                       : magic == absl::string_view("ni1\0", 4);
  FormatInfo info;
  if (pair) {
    if (!limits.allow_external_data) {
      return Invalid(f, "header: magic says a two-file .hdr/.img pair; send one .nii file");
    }
    info.external_data = true;
  } else if (!single) {
    return Invalid(f,
                   absl::StrCat("header: magic is '", Echo(magic), "', not 'n+", v2 ? 2 : 1, "'"));
  }
  auto dim = [&](int k) -> int64_t {
    return v2 ? h.Get<int64_t>(16 + 8 * k) : h.Get<int16_t>(40 + 2 * k);
  };
  auto pixdim = [&](int k) -> double {
    return v2 ? h.Get<double>(104 + 8 * k) : h.Get<float>(76 + 4 * k);
  };
  auto real = [&](size_t v1_at, size_t v2_at) -> double {
    return v2 ? h.Get<double>(v2_at) : h.Get<float>(v1_at);
  };
  const int64_t ndim = dim(0);
  if (ndim < 3 || ndim > 7) {
    return Invalid(f, absl::StrCat("header: dim[0] = ", ndim, " (a 3-D image needs 3 to 7)"));
  }
  for (int k = 4; k <= ndim; ++k) {
    if (dim(k) != 1) {
      return Invalid(f, absl::StrCat("header: dim[", k, "] = ", dim(k),
                                     " (a 3-D scalar image has 1 beyond dim[3]: 4-D and vector "
                                     "images are not supported)"));
    }
  }
  const int datatype = v2 ? h.Get<int16_t>(12) : h.Get<int16_t>(70);
  const int bitpix = v2 ? h.Get<int16_t>(14) : h.Get<int16_t>(72);
  const int bpv = internal::NiftiBytesPerVoxel(datatype);
  if (bpv == 0) {
    return Invalid(
        f, absl::StrCat("header: datatype ", datatype, " is not a scalar integer or real type"));
  }
  if (bitpix != 8 * bpv) {
    return Invalid(f, absl::StrCat("header: bitpix ", bitpix, " does not match datatype ", datatype,
                                   " (", 8 * bpv, ")"));
  }
  if (auto s = CheckSize(f, {dim(1), dim(2), dim(3)}, bpv, limits, "dim", &info); !s.ok()) {
    return s;
  }
  for (int k = 0; k <= 3; ++k) {
    const double p = pixdim(k);
    if (!std::isfinite(p)) return Invalid(f, absl::StrCat("header: pixdim[", k, "] is not finite"));
    if (k > 0 && p == 0) return Invalid(f, absl::StrCat("header: pixdim[", k, "] is 0"));
    // The voxel sizes a volume may have (ImageFrame::Validate); ITK's orientation code gets only
    // sane numbers (an SVD of a header with 1e38 and denormal entries never returned).
    if (k > 0 && !(std::abs(p) >= kMinSpacingMm && std::abs(p) <= kMaxSpacingMm)) {
      return Invalid(f, absl::StrCat("header: pixdim[", k, "] = ", p, " mm is outside [",
                                     kMinSpacingMm, ", ", kMaxSpacingMm, "]"));
    }
  }
  const double vox_offset = v2 ? static_cast<double>(h.Get<int64_t>(168)) : h.Get<float>(108);
  const int64_t min_offset = v2 ? 544 : 352;
  if (!pair) {
    if (!std::isfinite(vox_offset) || vox_offset != std::floor(vox_offset) ||
        vox_offset < min_offset || vox_offset > kMaxNiftiOffset) {
      return Invalid(f, absl::StrCat("header: vox_offset ", vox_offset, " is not an integer in [",
                                     min_offset, ", ", kMaxNiftiOffset, "]"));
    }
  }
  for (const auto& [name, v1_at, v2_at] :
       {std::tuple{"scl_slope", 112, 176}, std::tuple{"scl_inter", 116, 184}}) {
    if (!std::isfinite(real(v1_at, v2_at))) {
      return Invalid(f, absl::StrCat("header: ", name, " is not finite"));
    }
  }
  const int qform = v2 ? h.Get<int32_t>(344) : h.Get<int16_t>(252);
  const int sform = v2 ? h.Get<int32_t>(348) : h.Get<int16_t>(254);
  if (qform < 0 || qform > 4 || sform < 0 || sform > 4) {
    return Invalid(
        f, absl::StrCat("header: qform_code ", qform, " / sform_code ", sform, " (0 to 4)"));
  }
  if (qform > 0) {
    const char* names[] = {"quatern_b", "quatern_c", "quatern_d",
                           "qoffset_x", "qoffset_y", "qoffset_z"};
    double q[6];
    for (int k = 0; k < 6; ++k) {
      q[k] = real(256 + 4 * k, 352 + 8 * k);
      if (!std::isfinite(q[k]))
        return Invalid(f, absl::StrCat("header: ", names[k], " is not finite"));
      if (k >= 3 && std::abs(q[k]) > kMaxOriginMm) {
        return Invalid(
            f, absl::StrCat("header: ", names[k], " = ", q[k], " mm is beyond ±", kMaxOriginMm));
      }
    }
    if (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] > 1.0 + 1e-4) {
      return Invalid(f, "header: quatern_b² + quatern_c² + quatern_d² > 1 (not a rotation)");
    }
  }
  if (sform > 0) {
    const char* rows[] = {"srow_x", "srow_y", "srow_z"};
    double m[9];
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) {
        const double v = real(280 + 16 * r + 4 * c, 400 + 32 * r + 8 * c);
        if (!std::isfinite(v)) {
          return Invalid(f, absl::StrCat("header: ", rows[r], "[", c, "] is not finite"));
        }
        if (c < 3) m[3 * r + c] = v;
        if (c == 3 && std::abs(v) > kMaxOriginMm) {
          return Invalid(
              f, absl::StrCat("header: ", rows[r], "[3] = ", v, " mm is beyond ±", kMaxOriginMm));
        }
      }
    }
    for (int c = 0; c < 3; ++c) {  // The voxel size along each axis.
      const double n = std::sqrt(m[c] * m[c] + m[3 + c] * m[3 + c] + m[6 + c] * m[6 + c]);
      if (!(n >= kMinSpacingMm && n <= kMaxSpacingMm)) {
        return Invalid(f, absl::StrCat("header: sform column ", c, " (srow_x/y/z[", c,
                                       "]) is a voxel size of ", n, " mm, outside [", kMinSpacingMm,
                                       ", ", kMaxSpacingMm, "]"));
      }
    }
    if (!NonDegenerate(m)) return Invalid(f, "header: the sform matrix is singular");
  }
  if (pair) return info;
  const int64_t offset = static_cast<int64_t>(vox_offset);
  // Extensions lie between the header and the voxels; walked only when the header says so.
  const size_t ext_at = v2 ? 540 : 348;
  const bool has_ext = hdr.size() >= ext_at + 4 && hdr[ext_at] != 0;
  std::string region;  // Bytes [0, vox_offset) when there are extensions.
  int64_t available = 0;
  FiniteScan scan(bpv, datatype == 16 || datatype == 64, swap);
  if (gz) {
    info.compressed = true;
    const int64_t have = static_cast<int64_t>(hdr.size());  // Inflated so far.
    if (have <= offset) {
      if (has_ext) region = hdr;
      auto got = z->Read(offset - have, has_ext ? &region : nullptr, f);
      if (!got.ok()) return got.status();
      if (*got < offset - have) return CheckDataBytes(f, 0, info.data_bytes);
      if (limits.check_data) {
        auto data = z->Read(info.data_bytes, nullptr, f, &scan);
        if (!data.ok()) return data.status();
        available = *data;
      }
    } else {
      if (has_ext) region = hdr.substr(0, static_cast<size_t>(offset));
      const int64_t already =
          std::min(have - offset, info.data_bytes);  // Inflated with the header.
      scan.Feed(hdr.data() + offset, static_cast<size_t>(already));
      if (limits.check_data) {
        auto data = z->Read(std::max<int64_t>(0, info.data_bytes - already), nullptr, f, &scan);
        if (!data.ok()) return data.status();
        available = already + *data;
      }
    }
    if (!limits.check_data) available = info.data_bytes;  // Not read: the caller's scan says.
  } else {
    if (has_ext) region = file->Read(0, offset);
    available = file->size() - offset;
    if (limits.check_data) ScanFileBytes(file, offset, std::min(available, info.data_bytes), &scan);
  }
  if (gz && limits.check_data && available >= info.data_bytes) {
    if (auto s = z->Finish(f); !s.ok()) return s;
  }
  if (has_ext) {
    if (static_cast<int64_t>(region.size()) < offset) return CheckDataBytes(f, 0, info.data_bytes);
    int64_t at = static_cast<int64_t>(ext_at) + 4;
    while (offset - at >= 16) {
      const Fields e(absl::string_view(region).substr(static_cast<size_t>(at), 8), swap);
      const int32_t esize = e.Get<int32_t>(0);
      if (esize < 16 || esize % 16 != 0 || esize > offset - at) {
        return Invalid(f, absl::StrCat("header: the extension at byte ", at, " has esize ", esize,
                                       " (a multiple of 16 within vox_offset)"));
      }
      at += esize;
    }
  }
  if (auto s = CheckDataBytes(f, available, info.data_bytes); !s.ok()) return s;
  if (auto s = scan.Result(f); !s.ok()) return s;
  return info;
}

// ---------------------------------------------------------------------------------------------
// Text headers: NRRD ("key: value" to a blank line) and MetaImage ("Key = Value" to
// ElementDataFile).

// Splits a header into lines; `end` gets the offset just past the terminating line.
struct TextHeader {
  std::vector<std::string> lines;
  int64_t data_offset = -1;  // Where the data starts; -1 when the header never ended.
};

std::optional<std::vector<double>> Numbers(absl::string_view s, size_t count) {
  std::vector<double> out;
  for (absl::string_view t : absl::StrSplit(s, absl::ByAnyChar(" \t(),"), absl::SkipWhitespace())) {
    double v;
    if (!absl::SimpleAtod(t, &v)) return std::nullopt;
    out.push_back(v);
  }
  if (out.size() != count) return std::nullopt;
  return out;
}

std::optional<std::vector<int64_t>> Integers(absl::string_view s, size_t count) {
  std::vector<int64_t> out;
  for (absl::string_view t : absl::StrSplit(s, absl::ByAnyChar(" \t"), absl::SkipWhitespace())) {
    int64_t v;
    if (!absl::SimpleAtoi(t, &v)) return std::nullopt;
    out.push_back(v);
  }
  if (out.size() != count) return std::nullopt;
  return out;
}

int NrrdBytesPerVoxel(std::string type) {
  type = absl::AsciiStrToLower(type);
  static const std::map<std::string, int> kTypes = {{"signed char", 1},
                                                    {"int8", 1},
                                                    {"int8_t", 1},
                                                    {"uchar", 1},
                                                    {"unsigned char", 1},
                                                    {"uint8", 1},
                                                    {"uint8_t", 1},
                                                    {"short", 2},
                                                    {"short int", 2},
                                                    {"signed short", 2},
                                                    {"signed short int", 2},
                                                    {"int16", 2},
                                                    {"int16_t", 2},
                                                    {"ushort", 2},
                                                    {"unsigned short", 2},
                                                    {"unsigned short int", 2},
                                                    {"uint16", 2},
                                                    {"uint16_t", 2},
                                                    {"int", 4},
                                                    {"signed int", 4},
                                                    {"int32", 4},
                                                    {"int32_t", 4},
                                                    {"uint", 4},
                                                    {"unsigned int", 4},
                                                    {"uint32", 4},
                                                    {"uint32_t", 4},
                                                    {"longlong", 8},
                                                    {"long long", 8},
                                                    {"long long int", 8},
                                                    {"signed long long", 8},
                                                    {"signed long long int", 8},
                                                    {"int64", 8},
                                                    {"int64_t", 8},
                                                    {"ulonglong", 8},
                                                    {"unsigned long long", 8},
                                                    {"unsigned long long int", 8},
                                                    {"uint64", 8},
                                                    {"uint64_t", 8},
                                                    {"float", 4},
                                                    {"double", 8}};
  auto it = kTypes.find(type);
  return it == kTypes.end() ? 0 : it->second;
}

// A header is text: a control character other than a tab or a line end is refused, and so is a
// carriage return that does not end a line ("\r\n"). Readers that end lines at a lone '\r' would
// see a second line where we see one (a comment hiding a `data file` field), and MetaIO keeps a
// leading '\v' or '\f' in a value we would strip ("ElementDataFile = \vLOCAL" names a file to
// MetaIO; found by fuzz_upload_metaimage, 2026-12-18).
absl::Status CheckHeaderBytes(FileFormat f, absl::string_view header) {
  for (size_t i = 0; i < header.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(header[i]);
    if (c == '\r') {
      if (i + 1 >= header.size() || header[i + 1] != '\n') {
        return Invalid(f, absl::StrCat("header: a carriage return at byte ", i,
                                       " does not end a line (only \"\\r\\n\" is allowed)"));
      }
    } else if ((c < 0x20 && c != '\t' && c != '\n') || c == 0x7f) {
      return Invalid(f,
                     absl::StrCat("header: control character 0x", absl::Hex(c, absl::kZeroPad2),
                                  " at byte ", i, " (a header is text: tabs and line ends only)"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<FormatInfo> CheckNrrd(File* file, const FormatLimits& limits) {
  constexpr FileFormat f = FileFormat::kNrrd;
  const std::string text = file->Read(0, kMaxTextHeader);
  if (text.rfind("NRRD000", 0) != 0 || text.size() < 8 || !std::isdigit(text[7])) {
    return Invalid(f, "header: the file does not start with NRRD000<version>");
  }
  // Lines to the first empty one.
  std::map<std::string, std::string> fields;
  size_t at = 0;
  int64_t data_offset = -1;
  int line_number = 0;
  while (at < text.size()) {
    const size_t nl = text.find('\n', at);
    if (nl == std::string::npos) break;
    absl::string_view line(text.data() + at, nl - at);
    at = nl + 1;
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line_number == 1) continue;  // The magic.
    if (line.empty()) {
      data_offset = static_cast<int64_t>(at);
      break;
    }
    if (line[0] == '#') continue;
    if (line.find(":=") != absl::string_view::npos) continue;  // key/value pairs: comments.
    const size_t colon = line.find(':');
    if (colon == absl::string_view::npos) {
      return Invalid(f, absl::StrCat("header: line ", line_number, " ('", Echo(line),
                                     "') is not a 'field: value' line"));
    }
    // Field names compared without case and spaces ("data file" = "datafile" = "Data File").
    std::string key;
    for (char c : line.substr(0, colon)) {
      if (c != ' ' && c != '\t')
        key += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    }
    const std::string value(absl::StripAsciiWhitespace(line.substr(colon + 1)));
    if (!fields.emplace(key, value).second) {
      return Invalid(f, absl::StrCat("header: field '", Echo(key), "' appears twice"));
    }
  }
  if (auto s = CheckHeaderBytes(
          f, absl::string_view(text).substr(0, data_offset < 0 ? text.size() : data_offset));
      !s.ok()) {
    return s;
  }
  FormatInfo info;
  if (fields.count("datafile")) {
    if (!limits.allow_external_data) {
      return Invalid(f,
                     "header: 'data file' names another file; send an attached-header .nrrd "
                     "(the data after the header, in the same file)");
    }
    info.external_data = true;
  } else if (data_offset < 0) {
    return Invalid(
        f, absl::StrCat("header: no blank line ends the header within ", kMaxTextHeader, " bytes"));
  }
  auto need = [&](const char* key) -> absl::StatusOr<std::string> {
    auto it = fields.find(key);
    if (it == fields.end()) return Invalid(f, absl::StrCat("header: no '", key, "' field"));
    return it->second;
  };
  auto dimension = need("dimension");
  if (!dimension.ok()) return dimension.status();
  if (*dimension != "3") {
    return Invalid(f, absl::StrCat("header: dimension ", Echo(*dimension),
                                   " (a 3-D scalar image has 3: vector images are not supported)"));
  }
  auto type = need("type");
  if (!type.ok()) return type.status();
  const int bpv = NrrdBytesPerVoxel(*type);
  if (bpv == 0)
    return Invalid(f, absl::StrCat("header: type '", Echo(*type), "' is not supported"));
  auto sizes_text = need("sizes");
  if (!sizes_text.ok()) return sizes_text.status();
  const auto sizes = Integers(*sizes_text, 3);
  if (!sizes)
    return Invalid(f, absl::StrCat("header: sizes '", Echo(*sizes_text), "' are not 3 integers"));
  if (auto s = CheckSize(f, {(*sizes)[0], (*sizes)[1], (*sizes)[2]}, bpv, limits, "sizes", &info);
      !s.ok()) {
    return s;
  }
  auto encoding = need("encoding");
  if (!encoding.ok()) return encoding.status();
  const std::string enc = absl::AsciiStrToLower(*encoding);
  if (enc != "raw" && enc != "gzip" && enc != "gz") {
    return Invalid(
        f, absl::StrCat("header: encoding '", Echo(*encoding), "' is not supported (raw or gzip)"));
  }
  if (bpv > 1) {
    auto endian = need("endian");
    if (!endian.ok()) return endian.status();
    if (*endian != "little" && *endian != "big") {
      return Invalid(f, absl::StrCat("header: endian '", Echo(*endian), "' (little or big)"));
    }
  }
  if (auto it = fields.find("spacings"); it != fields.end()) {
    const auto v = Numbers(it->second, 3);
    if (!v) return Invalid(f, "header: spacings are not 3 numbers");
    for (int a = 0; a < 3; ++a) {
      if (!std::isfinite((*v)[a]) || (*v)[a] == 0) {
        return Invalid(f,
                       absl::StrCat("header: spacings[", a, "] is not a finite non-zero number"));
      }
    }
  }
  if (auto it = fields.find("spacedirections"); it != fields.end()) {
    const auto v = Numbers(it->second, 9);
    if (!v) return Invalid(f, "header: space directions are not 3 vectors of 3 numbers");
    for (int k = 0; k < 9; ++k) {
      if (!std::isfinite((*v)[k])) {
        return Invalid(
            f, absl::StrCat("header: space directions[", k / 3, "][", k % 3, "] is not finite"));
      }
    }
    if (!NonDegenerate(v->data())) return Invalid(f, "header: space directions are degenerate");
  }
  if (auto it = fields.find("spaceorigin"); it != fields.end()) {
    const auto v = Numbers(it->second, 3);
    if (!v) return Invalid(f, "header: space origin is not 3 numbers");
    for (int a = 0; a < 3; ++a) {
      if (!std::isfinite((*v)[a])) {
        return Invalid(f, absl::StrCat("header: space origin[", a, "] is not finite"));
      }
    }
  }
  int64_t line_skip = 0, byte_skip = 0;
  if (auto it = fields.find("lineskip"); it != fields.end()) {
    if (!absl::SimpleAtoi(it->second, &line_skip) || line_skip != 0) {
      return Invalid(f, "header: line skip must be 0");
    }
  }
  if (auto it = fields.find("byteskip"); it != fields.end()) {
    if (!absl::SimpleAtoi(it->second, &byte_skip) || byte_skip < -1 || byte_skip > kMaxTextHeader ||
        (byte_skip == -1 && enc != "raw")) {
      return Invalid(f, "header: byte skip must be in [0, 1 MiB] (or -1 with raw encoding)");
    }
  }
  if (info.external_data) return info;
  const std::string lower_type = absl::AsciiStrToLower(*type);
  const auto endian_it = fields.find("endian");
  FiniteScan scan(bpv, lower_type == "float" || lower_type == "double",
                  endian_it != fields.end() && endian_it->second == "big");
  if (enc == "raw") {
    const int64_t available =
        byte_skip == -1 ? file->size() - data_offset : file->size() - data_offset - byte_skip;
    if (auto s = CheckDataBytes(f, available, info.data_bytes); !s.ok()) return s;
    const int64_t start =
        byte_skip == -1 ? file->size() - info.data_bytes : data_offset + byte_skip;
    ScanFileBytes(file, start, info.data_bytes, &scan);
    if (auto s = scan.Result(f); !s.ok()) return s;
    return info;
  }
  info.compressed = true;
  // gzip: the stream starts after the header; byte skip applies to the decompressed bytes.
  if (auto s = CheckCompressedData(f, file, data_offset, byte_skip, info.data_bytes, scan);
      !s.ok()) {
    return s;
  }
  return info;
}

int MetaBytesPerVoxel(const std::string& type) {
  static const std::map<std::string, int> kTypes = {
      {"MET_CHAR", 1},      {"MET_UCHAR", 1},     {"MET_SHORT", 2}, {"MET_USHORT", 2},
      {"MET_INT", 4},       {"MET_UINT", 4},      {"MET_FLOAT", 4}, {"MET_DOUBLE", 8},
      {"MET_LONG_LONG", 8}, {"MET_ULONG_LONG", 8}};
  auto it = kTypes.find(type);
  return it == kTypes.end() ? 0 : it->second;
}

// The MetaImage keys CheckMetaImage reads, spelled as MetaIO spells them.
constexpr const char* kMetaKeys[] = {"ObjectType",      "NDims",
                                     "BinaryData",      "BinaryDataByteOrderMSB",
                                     "CompressedData",  "CompressedDataSize",
                                     "DimSize",         "ElementByteOrderMSB",
                                     "ElementDataFile", "ElementNumberOfChannels",
                                     "ElementType",     "HeaderSize",
                                     "ElementSpacing",  "ElementSize",
                                     "Offset",          "Origin",
                                     "Position",        "CenterOfRotation",
                                     "TransformMatrix", "Rotation",
                                     "Orientation",     "AnatomicalOrientation"};

bool MetaTrue(const std::string& v) {
  return !v.empty() && (v[0] == 'T' || v[0] == 't' || v[0] == '1');
}

absl::StatusOr<FormatInfo> CheckMetaImage(File* file, const FormatLimits& limits) {
  constexpr FileFormat f = FileFormat::kMetaImage;
  const std::string text = file->Read(0, kMaxTextHeader);
  std::map<std::string, std::string> fields;  // Keys as written; duplicates refused.
  std::map<std::string, std::string> lower;   // Lower-case keys, to catch spelling variants.
  size_t at = 0;
  int64_t data_offset = -1;
  int line_number = 0;
  while (at < text.size()) {
    size_t nl = text.find('\n', at);
    if (nl == std::string::npos) nl = text.size();
    absl::string_view line(text.data() + at, nl - at);
    at = nl + 1;
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (absl::StripAsciiWhitespace(line).empty()) continue;
    const size_t eq = line.find('=');
    // MetaIO also takes ':' between a key and its value: a line whose key ends at a ':' is
    // refused, so that every key is read the same way here and there.
    const size_t colon = line.find(':');
    if (eq == absl::string_view::npos || (colon != absl::string_view::npos && colon < eq)) {
      return Invalid(f, absl::StrCat("header: line ", line_number, " ('", Echo(line),
                                     "') is not a 'Key = Value' line"));
    }
    const std::string key(absl::StripAsciiWhitespace(line.substr(0, eq)));
    const std::string value(absl::StripAsciiWhitespace(line.substr(eq + 1)));
    if (!fields.emplace(key, value).second ||
        !lower.emplace(absl::AsciiStrToLower(key), value).second) {
      return Invalid(f, absl::StrCat("header: key '", Echo(key), "' appears twice"));
    }
    // MetaIO matches keys with their case: "ElementDaTaFile" is not its data file key, and it
    // reads on into the data for one (found by fuzz_upload_metaimage). A key that is one of the
    // keys read here in another case is refused.
    for (const char* known : kMetaKeys) {
      if (key != known && absl::EqualsIgnoreCase(key, known)) {
        return Invalid(f, absl::StrCat("header: key '", Echo(key), "' is spelled '", known,
                                       "' (MetaImage keys are case-sensitive)"));
      }
    }
    if (key == "ElementDataFile") {
      data_offset = static_cast<int64_t>(std::min(at, text.size()));
      break;
    }
  }
  if (auto s = CheckHeaderBytes(
          f, absl::string_view(text).substr(0, data_offset < 0 ? text.size() : data_offset));
      !s.ok()) {
    return s;
  }
  FormatInfo info;
  auto lookup = [&](const char* key) -> const std::string* {
    auto it = lower.find(absl::AsciiStrToLower(key));
    return it == lower.end() ? nullptr : &it->second;
  };
  const std::string* data_file = lookup("ElementDataFile");
  if (data_file == nullptr) {
    return Invalid(
        f, absl::StrCat("header: no ElementDataFile line within ", kMaxTextHeader, " bytes"));
  }
  if (*data_file != "LOCAL" && *data_file != "Local" && *data_file != "local") {
    if (!limits.allow_external_data) {
      return Invalid(f, absl::StrCat("header: ElementDataFile = '", Echo(*data_file),
                                     "' names another file; send a .mha with "
                                     "ElementDataFile = LOCAL"));
    }
    info.external_data = true;
  }
  if (const std::string* hs = lookup("HeaderSize"); hs != nullptr && *hs != "0") {
    return Invalid(f, "header: HeaderSize must be 0 (the data follows the header)");
  }
  for (const char* key : {"ObjectType"}) {
    if (const std::string* v = lookup(key); v != nullptr && *v != "Image") {
      return Invalid(f, absl::StrCat("header: ObjectType '", Echo(*v), "' is not Image"));
    }
  }
  const std::string* ndims = lookup("NDims");
  if (ndims == nullptr || *ndims != "3") {
    return Invalid(f, "header: NDims must be 3 (a 3-D image)");
  }
  if (const std::string* c = lookup("ElementNumberOfChannels"); c != nullptr && *c != "1") {
    return Invalid(f, "header: ElementNumberOfChannels must be 1 (a scalar image)");
  }
  const std::string* type = lookup("ElementType");
  if (type == nullptr) return Invalid(f, "header: no ElementType");
  const int bpv = MetaBytesPerVoxel(*type);
  if (bpv == 0)
    return Invalid(f, absl::StrCat("header: ElementType '", Echo(*type), "' is not supported"));
  const std::string* dim_size = lookup("DimSize");
  if (dim_size == nullptr) return Invalid(f, "header: no DimSize");
  const auto sizes = Integers(*dim_size, 3);
  if (!sizes)
    return Invalid(f, absl::StrCat("header: DimSize '", Echo(*dim_size), "' is not 3 integers"));
  if (auto s = CheckSize(f, {(*sizes)[0], (*sizes)[1], (*sizes)[2]}, bpv, limits, "DimSize", &info);
      !s.ok()) {
    return s;
  }
  if (const std::string* b = lookup("BinaryData"); b == nullptr || !MetaTrue(*b)) {
    return Invalid(f, "header: BinaryData must be True (ASCII voxels are not supported)");
  }
  for (const char* key : {"ElementSpacing", "ElementSize"}) {
    if (const std::string* v = lookup(key)) {
      const auto n = Numbers(*v, 3);
      if (!n) return Invalid(f, absl::StrCat("header: ", key, " is not 3 numbers"));
      for (int a = 0; a < 3; ++a) {
        if (!std::isfinite((*n)[a]) || (*n)[a] <= 0) {
          return Invalid(f, absl::StrCat("header: ", key, "[", a, "] is not a finite number > 0"));
        }
      }
    }
  }
  for (const char* key : {"Offset", "Origin", "Position", "CenterOfRotation"}) {
    if (const std::string* v = lookup(key)) {
      const auto n = Numbers(*v, 3);
      if (!n) return Invalid(f, absl::StrCat("header: ", key, " is not 3 numbers"));
      for (int a = 0; a < 3; ++a) {
        if (!std::isfinite((*n)[a])) {
          return Invalid(f, absl::StrCat("header: ", key, "[", a, "] is not finite"));
        }
      }
    }
  }
  for (const char* key : {"TransformMatrix", "Rotation", "Orientation"}) {
    if (const std::string* v = lookup(key)) {
      const auto n = Numbers(*v, 9);
      if (!n) return Invalid(f, absl::StrCat("header: ", key, " is not 9 numbers"));
      for (int k = 0; k < 9; ++k) {
        if (!std::isfinite((*n)[k])) {
          return Invalid(f, absl::StrCat("header: ", key, "[", k, "] is not finite"));
        }
      }
      if (!NonDegenerate(n->data()))
        return Invalid(f, absl::StrCat("header: ", key, " is singular"));
    }
  }
  if (info.external_data) return info;
  const int64_t remaining = file->size() - data_offset;
  const std::string* msb = lookup("ElementByteOrderMSB");
  if (msb == nullptr) msb = lookup("BinaryDataByteOrderMSB");
  FiniteScan scan(bpv, *type == "MET_FLOAT" || *type == "MET_DOUBLE",
                  msb != nullptr && MetaTrue(*msb));
  const std::string* compressed = lookup("CompressedData");
  if (compressed == nullptr || !MetaTrue(*compressed)) {
    if (auto s = CheckDataBytes(f, remaining, info.data_bytes); !s.ok()) return s;
    ScanFileBytes(file, data_offset, info.data_bytes, &scan);
    if (auto s = scan.Result(f); !s.ok()) return s;
    return info;
  }
  info.compressed = true;
  // ITK's MetaIO inflates CompressedDataSize bytes and loops for ever on a stream that does not
  // end there (a fuzzer found it), so the size must be given and be what follows the header.
  const std::string* cds = lookup("CompressedDataSize");
  if (cds == nullptr) {
    return Invalid(f, "header: CompressedData = True needs CompressedDataSize");
  }
  int64_t n;
  if (!absl::SimpleAtoi(*cds, &n) || n <= 0) {
    return Invalid(
        f, absl::StrCat("header: CompressedDataSize '", Echo(*cds), "' is not a positive size"));
  }
  if (n > remaining) {
    return Invalid(f, absl::StrCat("data: CompressedDataSize is ", n, " but ", remaining,
                                   " bytes follow the header (truncated)"));
  }
  if (n < remaining) {
    return Invalid(f, absl::StrCat("data: CompressedDataSize is ", n, " but ", remaining,
                                   " bytes follow the header"));
  }
  if (auto s = CheckCompressedData(f, file, data_offset, 0, info.data_bytes, scan); !s.ok()) {
    return s;
  }
  return info;
}

}  // namespace

const char* FileFormatName(FileFormat format) {
  switch (format) {
    case FileFormat::kNifti:
      return "NIfTI";
    case FileFormat::kNrrd:
      return "NRRD";
    case FileFormat::kMetaImage:
      return "MetaImage";
  }
  return "image";
}

absl::StatusOr<FileFormat> SniffImageFile(const std::string& path) {
  auto file = File::Open(path);
  if (!file.ok()) return file.status();
  const std::string head = (*file)->Read(0, 348);
  if (head.rfind("NRRD000", 0) == 0) return FileFormat::kNrrd;
  if (IsGzip(head) || head.size() >= 4) {
    int32_t s;
    if (head.size() >= 4) std::memcpy(&s, head.data(), 4);
    if (IsGzip(head) || s == 348 || s == 540 || __builtin_bswap32(s) == 348 ||
        __builtin_bswap32(s) == 540) {
      return FileFormat::kNifti;
    }
  }
  for (absl::string_view key : {"ObjectType", "NDims"}) {
    if (head.rfind(std::string(key), 0) == 0) return FileFormat::kMetaImage;
  }
  return absl::InvalidArgumentError(
      absl::StrCat(path, ": neither NIfTI, NRRD nor MetaImage (from its first bytes)"));
}

absl::StatusOr<FormatInfo> CheckImageFile(const std::string& path, FileFormat format,
                                          const FormatLimits& limits) {
  auto file = File::Open(path);
  if (!file.ok()) return file.status();
  switch (format) {
    case FileFormat::kNifti:
      return CheckNifti(file->get(), limits);
    case FileFormat::kNrrd:
      return CheckNrrd(file->get(), limits);
    case FileFormat::kMetaImage:
      return CheckMetaImage(file->get(), limits);
  }
  return absl::InvalidArgumentError("unknown format");
}

}  // namespace ddm::volume

// ReadNiftiVoxels: the header's few fields the voxels need, one libdeflate pass over the gzip
// members, and ITK's conversion to float.
#include "nifti_voxels.h"

#include <fcntl.h>
#include <libdeflate.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <type_traits>

#include "absl/strings/str_cat.h"
#include "nifti_datatypes.h"

namespace ddm::volume::internal {
namespace {

// Inflated bytes past the voxels a stream may hold (padding): as the header check allows.
constexpr size_t kPadding = 64 << 10;

absl::Status Invalid(absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat("NIfTI ", what));
}

// A file descriptor closed on scope exit.
struct Fd {
  int fd = -1;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

// Reads up to `n` bytes at `offset` into `out`; returns how many were there.
absl::StatusOr<size_t> ReadAt(int fd, int64_t offset, size_t n, char* out) {
  size_t done = 0;
  while (done < n) {
    const ssize_t got = ::pread(fd, out + done, n - done, static_cast<off_t>(offset + done));
    if (got < 0) {
      if (errno == EINTR) continue;
      return absl::InternalError(absl::StrCat("read failed: ", std::strerror(errno)));
    }
    if (got == 0) break;
    done += static_cast<size_t>(got);
  }
  return done;
}

// What the voxels need of a header the format check accepted.
struct Header {
  bool swap = false;
  int datatype = 0;
  int bytes_per_voxel = 0;
  size_t voxels = 0;
  int64_t vox_offset = 0;
  double slope = 0, inter = 0;
};

// nullopt: not a single-file NIfTI of a scalar type (ITK's reader decides).
std::optional<Header> ParseHeader(const char* h, size_t n) {
  if (n < 348) return std::nullopt;
  Header out;
  int32_t sizeof_hdr = NiftiField<int32_t>(h, 0, false);
  if (sizeof_hdr != 348 && sizeof_hdr != 540) {
    out.swap = true;
    sizeof_hdr = NiftiField<int32_t>(h, 0, true);
  }
  const bool v2 = sizeof_hdr == 540;
  if (sizeof_hdr != 348 && !(v2 && n >= 544)) return std::nullopt;
  const bool single =
      v2 ? std::memcmp(h + 4, "n+2\0\r\n\032\n", 8) == 0 : std::memcmp(h + 344, "n+1\0", 4) == 0;
  if (!single) return std::nullopt;
  const bool s = out.swap;
  out.datatype = v2 ? NiftiField<int16_t>(h, 12, s) : NiftiField<int16_t>(h, 70, s);
  out.bytes_per_voxel = NiftiBytesPerVoxel(out.datatype);
  if (out.bytes_per_voxel == 0) return std::nullopt;
  const int64_t ndim = v2 ? NiftiField<int64_t>(h, 16, s) : NiftiField<int16_t>(h, 40, s);
  if (ndim < 3 || ndim > 7) return std::nullopt;
  size_t voxels = 1;
  for (int k = 1; k <= ndim; ++k) {
    const int64_t d =
        v2 ? NiftiField<int64_t>(h, 16 + 8 * k, s) : NiftiField<int16_t>(h, 40 + 2 * k, s);
    if (d < 1 || (k > 3 && d != 1) || d > (int64_t{1} << 21)) return std::nullopt;
    voxels *= static_cast<size_t>(d);
    if (voxels > (size_t{1} << 40)) return std::nullopt;  // Far past any limit the check allows.
  }
  out.voxels = voxels;
  const double offset =
      v2 ? static_cast<double>(NiftiField<int64_t>(h, 168, s)) : NiftiField<float>(h, 108, s);
  if (!(offset >= (v2 ? 544 : 352) && offset <= (64 << 20)) || offset != std::floor(offset)) {
    return std::nullopt;
  }
  out.vox_offset = static_cast<int64_t>(offset);
  out.slope = v2 ? NiftiField<double>(h, 176, s) : NiftiField<float>(h, 112, s);
  out.inter = v2 ? NiftiField<double>(h, 184, s) : NiftiField<float>(h, 116, s);
  if (!std::isfinite(out.slope) || !std::isfinite(out.inter)) return std::nullopt;
  return out;
}

// The first bytes of a gzip stream (at most `n`), inflated with zlib (the header only).
std::string InflateHead(const unsigned char* in, size_t in_n, size_t n) {
  std::string out(n, '\0');
  z_stream zs{};
  if (inflateInit2(&zs, 15 + 16) != Z_OK) return {};
  zs.next_in = const_cast<unsigned char*>(in);
  zs.avail_in = static_cast<uInt>(std::min<size_t>(in_n, 1u << 30));
  zs.next_out = reinterpret_cast<unsigned char*>(out.data());
  zs.avail_out = static_cast<uInt>(n);
  while (zs.avail_out > 0) {
    const int rc = inflate(&zs, Z_NO_FLUSH);
    if (rc != Z_OK) break;
  }
  out.resize(n - zs.avail_out);
  inflateEnd(&zs);
  return out;
}

// ITK: NiftiImageIO reads the stored type, casts integers to float when it rescales, rescales
// in double (value · slope + inter, cast back to the buffer's type), and ImageFileReader casts
// the result to float.
template <typename P>
void Convert(const char* src, size_t n, bool swap, bool rescale, double slope, double inter,
             float* out) {
  for (size_t i = 0; i < n; ++i) {
    P v;
    if (swap) {
      unsigned char raw[sizeof(P)];
      std::memcpy(raw, src + i * sizeof(P), sizeof(P));
      std::reverse(raw, raw + sizeof(P));
      std::memcpy(&v, raw, sizeof(P));
    } else {
      std::memcpy(&v, src + i * sizeof(P), sizeof(P));
    }
    if (!rescale) {
      out[i] = static_cast<float>(v);
    } else if constexpr (std::is_same_v<P, double>) {
      out[i] = static_cast<float>(static_cast<double>(v) * slope + inter);
    } else {
      // Integers were promoted to float before the rescale; float stays float.
      const float f = static_cast<float>(v);
      out[i] = static_cast<float>(static_cast<double>(f) * slope + inter);
    }
  }
}

void ConvertAll(const Header& h, bool rescale, double slope, const char* src, float* out) {
  const size_t n = h.voxels;
  switch (h.datatype) {
    case 2:
      return Convert<uint8_t>(src, n, h.swap, rescale, slope, h.inter, out);
    case 256:
      return Convert<int8_t>(src, n, h.swap, rescale, slope, h.inter, out);
    case 4:
      return Convert<int16_t>(src, n, h.swap, rescale, slope, h.inter, out);
    case 512:
      return Convert<uint16_t>(src, n, h.swap, rescale, slope, h.inter, out);
    case 8:
      return Convert<int32_t>(src, n, h.swap, rescale, slope, h.inter, out);
    case 768:
      return Convert<uint32_t>(src, n, h.swap, rescale, slope, h.inter, out);
    case 1024:
      return Convert<int64_t>(src, n, h.swap, rescale, slope, h.inter, out);
    case 1280:
      return Convert<uint64_t>(src, n, h.swap, rescale, slope, h.inter, out);
    case 16:
      return Convert<float>(src, n, h.swap, rescale, slope, h.inter, out);
    case 64:
      return Convert<double>(src, n, h.swap, rescale, slope, h.inter, out);
  }
}

}  // namespace

absl::StatusOr<std::optional<std::vector<float>>> ReadNiftiVoxels(const std::string& path,
                                                                  bool check_finite) {
  Fd file{::open(path.c_str(), O_RDONLY | O_CLOEXEC)};
  if (file.fd < 0) {
    if (errno == ENOENT) return absl::NotFoundError("no such file or directory");
    return absl::InvalidArgumentError(absl::StrCat("cannot open: ", std::strerror(errno)));
  }
  struct stat st;
  if (::fstat(file.fd, &st) != 0 || !S_ISREG(st.st_mode)) return std::nullopt;
  const size_t file_size = static_cast<size_t>(st.st_size);
  char head[544];
  auto got = ReadAt(file.fd, 0, sizeof(head), head);
  if (!got.ok()) return got.status();
  const bool gz = *got >= 2 && static_cast<unsigned char>(head[0]) == 0x1f &&
                  static_cast<unsigned char>(head[1]) == 0x8b;

  // `bytes`: the stream from byte 0 (header, extensions, voxels, maybe padding); `data` into it.
  std::vector<float> block;  // Its storage (float-aligned: the voxels may stay in place).
  const char* data = nullptr;
  std::optional<Header> h;
  if (gz) {
    std::unique_ptr<unsigned char[]> in(new unsigned char[std::max<size_t>(file_size, 1)]);
    auto all = ReadAt(file.fd, 0, file_size, reinterpret_cast<char*>(in.get()));
    if (!all.ok()) return all.status();
    const std::string inflated_head = InflateHead(in.get(), *all, sizeof(head));
    h = ParseHeader(inflated_head.data(), inflated_head.size());
    if (!h) return std::nullopt;
    const size_t needed = static_cast<size_t>(h->vox_offset) + h->voxels * h->bytes_per_voxel;
    const size_t capacity = needed + kPadding;
    block.resize((capacity + sizeof(float) - 1) / sizeof(float));
    unsigned char* out = reinterpret_cast<unsigned char*>(block.data());
    std::unique_ptr<libdeflate_decompressor, void (*)(libdeflate_decompressor*)> d(
        libdeflate_alloc_decompressor(), libdeflate_free_decompressor);
    if (!d) return absl::ResourceExhaustedError("out of memory (libdeflate)");
    size_t in_at = 0, out_at = 0;
    // Member after member (bgzip writes many); bytes after the last that start no member are
    // ignored, as zlib's gzread ignores them.
    while (in_at + 18 <= *all && in[in_at] == 0x1f && in[in_at + 1] == 0x8b) {
      size_t used = 0, produced = 0;
      const libdeflate_result r =
          libdeflate_gzip_decompress_ex(d.get(), in.get() + in_at, *all - in_at, out + out_at,
                                        capacity - out_at, &used, &produced);
      if (r == LIBDEFLATE_INSUFFICIENT_SPACE) return std::nullopt;  // Let ITK read what it reads.
      if (r != LIBDEFLATE_SUCCESS) {
        return Invalid(absl::StrCat("data: compressed data is corrupt (gzip member at byte ", in_at,
                                    ": bad data, CRC or size)"));
      }
      in_at += used;
      out_at += produced;
    }
    in.reset();
    const size_t have = out_at > static_cast<size_t>(h->vox_offset) ? out_at - h->vox_offset : 0;
    if (out_at < needed) {
      return Invalid(absl::StrCat("data: ", have, " of ", needed - h->vox_offset,
                                  " bytes present (truncated)"));
    }
    data = reinterpret_cast<const char*>(out) + h->vox_offset;
  } else {
    h = ParseHeader(head, *got);
    if (!h) return std::nullopt;
    const size_t data_bytes = h->voxels * h->bytes_per_voxel;
    block.resize((data_bytes + sizeof(float) - 1) / sizeof(float));
    auto read = ReadAt(file.fd, h->vox_offset, data_bytes, reinterpret_cast<char*>(block.data()));
    if (!read.ok()) return read.status();
    if (*read < data_bytes) {
      return Invalid(
          absl::StrCat("data: ", *read, " of ", data_bytes, " bytes present (truncated)"));
    }
    data = reinterpret_cast<const char*>(block.data());
  }

  double slope = h->slope;
  if (std::abs(slope) < std::numeric_limits<double>::epsilon()) slope = 1;
  constexpr double kEps = std::numeric_limits<double>::epsilon();
  const bool rescale =
      std::abs(slope) > kEps && (std::abs(slope - 1.0) > kEps || std::abs(h->inter) > kEps);
  std::vector<float> voxels;
  const bool little_endian_host = [] {
    const uint16_t one = 1;
    unsigned char b;
    std::memcpy(&b, &one, 1);
    return b == 1;
  }();
  if (h->datatype == 16 && !h->swap && !rescale && little_endian_host) {
    // Stored as float already: the voxels moved to the block's start, no second buffer.
    std::memmove(block.data(), data, h->voxels * sizeof(float));
    block.resize(h->voxels);
    voxels = std::move(block);
  } else {
    voxels.resize(h->voxels);
    ConvertAll(*h, rescale, slope, data, voxels.data());
    block = {};
  }
  if (check_finite) {
    for (size_t i = 0; i < voxels.size(); ++i) {
      if (!std::isfinite(voxels[i])) {
        return Invalid(absl::StrCat("data: voxel ", i, " is not finite (NaN or infinite)"));
      }
    }
  }
  return std::optional<std::vector<float>>(std::move(voxels));
}

}  // namespace ddm::volume::internal

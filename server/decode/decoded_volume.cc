// Decoded volume files: "DDMVOL1\0", int32 size[3], float64 spacing[3], origin[3],
// direction[9], then float32 voxels (i fastest).
#include "decoded_volume.h"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>

#include "absl/strings/str_cat.h"

namespace ddm::server {
namespace {

constexpr char kMagic[8] = {'D', 'D', 'M', 'V', 'O', 'L', '1', '\0'};
constexpr size_t kHeaderBytes = 8 + 3 * 4 + 15 * 8;  // Magic, size, spacing, origin, direction.

struct Closer {
  void operator()(FILE* f) const { std::fclose(f); }
};

}  // namespace

absl::Status WriteDecodedVolume(const std::string& path, const volume::Volume& v) {
  std::unique_ptr<FILE, Closer> f(std::fopen(path.c_str(), "wb"));
  if (!f) return absl::InternalError(absl::StrCat("cannot create ", path));
  std::string header(kMagic, 8);
  for (int a = 0; a < 3; ++a) {
    const int32_t n = v.frame.size[a];
    header.append(reinterpret_cast<const char*>(&n), 4);
  }
  auto put = [&](double x) { header.append(reinterpret_cast<const char*>(&x), 8); };
  for (double x : v.frame.spacing) put(x);
  for (double x : v.frame.origin) put(x);
  for (double x : v.frame.direction) put(x);
  const size_t bytes = v.voxels.size() * sizeof(float);
  if (std::fwrite(header.data(), 1, header.size(), f.get()) != header.size() ||
      std::fwrite(v.voxels.data(), 1, bytes, f.get()) != bytes || std::fflush(f.get()) != 0) {
    return absl::InternalError(absl::StrCat("cannot write ", path));
  }
  return absl::OkStatus();
}

absl::StatusOr<volume::Volume> ReadDecodedVolume(const std::string& path, int64_t max_voxels) {
  std::unique_ptr<FILE, Closer> f(std::fopen(path.c_str(), "rb"));
  if (!f) return absl::InvalidArgumentError("the decoder wrote no volume");
  char header[kHeaderBytes];
  if (std::fread(header, 1, kHeaderBytes, f.get()) != kHeaderBytes ||
      std::memcmp(header, kMagic, 8) != 0) {
    return absl::InvalidArgumentError("the decoder's output is not a decoded volume");
  }
  volume::Volume v;
  int64_t n = 1;
  for (int a = 0; a < 3; ++a) {
    int32_t s;
    std::memcpy(&s, header + 8 + 4 * a, 4);
    if (s < 1 || s > max_voxels) return absl::InvalidArgumentError("the decoded size is invalid");
    v.frame.size[a] = s;
    n *= s;
    if (n > max_voxels) return absl::InvalidArgumentError("the decoded volume is too large");
  }
  const char* d = header + 20;
  for (int k = 0; k < 3; ++k) std::memcpy(&v.frame.spacing[k], d + 8 * k, 8);
  for (int k = 0; k < 3; ++k) std::memcpy(&v.frame.origin[k], d + 24 + 8 * k, 8);
  for (int k = 0; k < 9; ++k) std::memcpy(&v.frame.direction[k], d + 48 + 8 * k, 8);
  v.voxels.resize(static_cast<size_t>(n));
  const size_t bytes = v.voxels.size() * sizeof(float);
  char extra;
  if (std::fread(v.voxels.data(), 1, bytes, f.get()) != bytes ||
      std::fread(&extra, 1, 1, f.get()) != 0) {
    return absl::InvalidArgumentError("the decoder's output has the wrong size");
  }
  if (auto s = v.frame.Validate("the decoded volume"); !s.ok()) return s;
  // The decoder checked its voxels; the server does not take its word for it.
  for (size_t i = 0; i < v.voxels.size(); ++i) {
    if (!std::isfinite(v.voxels[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat("the decoded volume: voxel ", i, " is not finite (NaN or infinite)"));
    }
  }
  return v;
}

}  // namespace ddm::server

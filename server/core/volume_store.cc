// VolumeStore: upload validation, decoding and atomic storage of volumes.
#include "volume_store.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <future>
#include <limits>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "ddm/engine/status_macros.h"
#include "ddm/volume/volume_io.h"
#include "ddm/wire/grid.h"
#include "ddm/wire/text.h"
#include "decoder.h"
#include "echo.h"
#include "files.h"

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "RAW payloads are read in place");

namespace ddm::server {
namespace fs = std::filesystem;
using ddm::v1::PixelType;

namespace {

int64_t NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

size_t PixelBytes(PixelType t) {
  switch (t) {
    case ddm::v1::PIXEL_TYPE_UINT8:
    case ddm::v1::PIXEL_TYPE_INT8:
      return 1;
    case ddm::v1::PIXEL_TYPE_UINT16:
    case ddm::v1::PIXEL_TYPE_INT16:
      return 2;
    case ddm::v1::PIXEL_TYPE_UINT32:
    case ddm::v1::PIXEL_TYPE_INT32:
    case ddm::v1::PIXEL_TYPE_FLOAT32:
      return 4;
    case ddm::v1::PIXEL_TYPE_FLOAT64:
      return 8;
    default:
      return 0;
  }
}

template <typename T>
void Convert(const char* data, size_t n, std::vector<float>* out) {
  out->resize(n);
  for (size_t i = 0; i < n; ++i) {
    T v;
    std::memcpy(&v, data + i * sizeof(T), sizeof(T));
    (*out)[i] = static_cast<float>(v);
  }
}

absl::Status DecodeRaw(PixelType t, const std::string& bytes, size_t n, std::vector<float>* out) {
  switch (t) {
    case ddm::v1::PIXEL_TYPE_UINT8:
      Convert<uint8_t>(bytes.data(), n, out);
      break;
    case ddm::v1::PIXEL_TYPE_INT8:
      Convert<int8_t>(bytes.data(), n, out);
      break;
    case ddm::v1::PIXEL_TYPE_UINT16:
      Convert<uint16_t>(bytes.data(), n, out);
      break;
    case ddm::v1::PIXEL_TYPE_INT16:
      Convert<int16_t>(bytes.data(), n, out);
      break;
    case ddm::v1::PIXEL_TYPE_UINT32:
      Convert<uint32_t>(bytes.data(), n, out);
      break;
    case ddm::v1::PIXEL_TYPE_INT32:
      Convert<int32_t>(bytes.data(), n, out);
      break;
    case ddm::v1::PIXEL_TYPE_FLOAT32:
      Convert<float>(bytes.data(), n, out);
      break;
    case ddm::v1::PIXEL_TYPE_FLOAT64:
      Convert<double>(bytes.data(), n, out);
      break;
    default:
      return absl::InvalidArgumentError("header.pixel_type is not a known pixel type");
  }
  for (size_t i = 0; i < n; ++i) {
    if (!std::isfinite((*out)[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat("chunk: voxel ", i, " is not finite (NaN or out of float range)"));
    }
  }
  return absl::OkStatus();
}

// Range and finiteness of a RAW payload, read in place (no decoded copy).
template <typename T>
absl::Status Scan(const char* data, size_t n, double* lo, double* hi) {
  float a = std::numeric_limits<float>::infinity(), b = -a;
  for (size_t i = 0; i < n; ++i) {
    T v;
    std::memcpy(&v, data + i * sizeof(T), sizeof(T));
    const float x = static_cast<float>(v);
    if (!std::isfinite(x)) {
      return absl::InvalidArgumentError(
          absl::StrCat("chunk: voxel ", i, " is not finite (NaN or out of float range)"));
    }
    a = std::min(a, x);
    b = std::max(b, x);
  }
  *lo = a;
  *hi = b;
  return absl::OkStatus();
}

absl::Status ScanRaw(PixelType t, const char* data, size_t n, double* lo, double* hi) {
  switch (t) {
    case ddm::v1::PIXEL_TYPE_UINT8:
      return Scan<uint8_t>(data, n, lo, hi);
    case ddm::v1::PIXEL_TYPE_INT8:
      return Scan<int8_t>(data, n, lo, hi);
    case ddm::v1::PIXEL_TYPE_UINT16:
      return Scan<uint16_t>(data, n, lo, hi);
    case ddm::v1::PIXEL_TYPE_INT16:
      return Scan<int16_t>(data, n, lo, hi);
    case ddm::v1::PIXEL_TYPE_UINT32:
      return Scan<uint32_t>(data, n, lo, hi);
    case ddm::v1::PIXEL_TYPE_INT32:
      return Scan<int32_t>(data, n, lo, hi);
    case ddm::v1::PIXEL_TYPE_FLOAT32:
      return Scan<float>(data, n, lo, hi);
    case ddm::v1::PIXEL_TYPE_FLOAT64:
      return Scan<double>(data, n, lo, hi);
    default:
      return absl::InvalidArgumentError("header.pixel_type is not a known pixel type");
  }
}

// Scans a RAW payload file through a read-only mapping.
absl::Status ScanRawFile(const ddm::v1::UploadHeader& header, const std::string& path, size_t n,
                         double* lo, double* hi) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return absl::InternalError(absl::StrCat("cannot open ", path));
  const size_t size = static_cast<size_t>(header.total_bytes());
  void* map = ::mmap(nullptr, size, PROT_READ, MAP_PRIVATE, fd, 0);
  ::close(fd);
  if (map == MAP_FAILED) return absl::InternalError(absl::StrCat("cannot map ", path));
  const absl::Status s = ScanRaw(header.pixel_type(), static_cast<const char*>(map), n, lo, hi);
  ::munmap(map, size);
  return s;
}

absl::Status CheckDims(const volume::ImageFrame& f, const ServerLimits& limits,
                       const std::string& field) {
  for (int a = 0; a < 3; ++a) {
    if (f.size[a] > limits.max_volume_dim) {
      return absl::ResourceExhaustedError(absl::StrCat(field, ".size[", a, "] = ", f.size[a],
                                                       " exceeds the server's max_volume_dim (",
                                                       limits.max_volume_dim, ")"));
    }
  }
  if (static_cast<int64_t>(f.num_voxels()) > limits.max_volume_voxels) {
    return absl::ResourceExhaustedError(absl::StrCat(field, ": ", f.num_voxels(),
                                                     " voxels exceed the server's "
                                                     "max_volume_voxels (",
                                                     limits.max_volume_voxels, ")"));
  }
  return absl::OkStatus();
}

// The payload's file name extension for ITK (which picks its reader by extension).
std::string PayloadExtension(const ddm::v1::UploadHeader& header, const std::string& path) {
  switch (header.format()) {
    case ddm::v1::VOLUME_FORMAT_NIFTI: {
      char magic[2] = {0, 0};
      if (FILE* f = std::fopen(path.c_str(), "rb")) {
        if (std::fread(magic, 1, 2, f) != 2) magic[0] = 0;
        std::fclose(f);
      }
      return (magic[0] == '\x1f' && magic[1] == '\x8b') ? ".nii.gz" : ".nii";
    }
    case ddm::v1::VOLUME_FORMAT_NRRD:
      return ".nrrd";
    case ddm::v1::VOLUME_FORMAT_METAIMAGE:
      return ".mha";
    default:
      return ".raw";
  }
}

// Decodes a payload file (`path` must end with its PayloadExtension).
absl::StatusOr<volume::Volume> Decode(const ddm::v1::UploadHeader& header, const std::string& path,
                                      const ServerLimits& limits, const DecoderOptions& decoder,
                                      const std::string& scratch) {
  volume::Volume image;
  if (header.format() == ddm::v1::VOLUME_FORMAT_RAW) {
    auto frame = wire::FrameFromGrid(header.grid(), "header.grid");
    if (!frame.ok()) return frame.status();
    auto data = ReadFile(path);
    if (!data.ok()) return data.status();
    image.frame = *frame;
    if (auto s = DecodeRaw(header.pixel_type(), *data, image.frame.num_voxels(), &image.voxels);
        !s.ok()) {
      return s;
    }
    return image;
  }
  // Everything that reads the file's bytes (ddm's header checks, then ITK) runs in ddm-decode,
  // a process of its own under limits: a crash or an exhausted limit there is an error for this
  // upload only.
  const volume::FileFormat format =
      header.format() == ddm::v1::VOLUME_FORMAT_NIFTI  ? volume::FileFormat::kNifti
      : header.format() == ddm::v1::VOLUME_FORMAT_NRRD ? volume::FileFormat::kNrrd
                                                       : volume::FileFormat::kMetaImage;
  auto read = DecodeIsolated(decoder, format, path, scratch, limits.max_volume_dim,
                             limits.max_volume_voxels);
  if (!read.ok()) return read.status();
  image = *std::move(read);
  if (auto s = CheckDims(image.frame, limits, "the decoded volume"); !s.ok()) return s;
  if (image.voxels.empty() || image.voxels.size() != image.frame.num_voxels()) {
    return absl::InvalidArgumentError("chunk: the decoded volume has no voxels");
  }
  if (auto s = image.frame.Validate("the decoded volume"); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("chunk: ", s.message()));
  }
  for (size_t i = 0; i < image.voxels.size(); ++i) {
    if (!std::isfinite(image.voxels[i])) {
      return absl::InvalidArgumentError(absl::StrCat("chunk: voxel ", i, " is not finite"));
    }
  }
  return image;
}

}  // namespace

// ---------------------------------------------------------------------------------------------

Upload::Upload(VolumeStore* store, std::string owner, ddm::v1::UploadHeader header,
               std::string path, int fd)
    : store_(store),
      owner_(std::move(owner)),
      header_(std::move(header)),
      path_(std::move(path)),
      fd_(fd) {}

Upload::~Upload() {
  if (reserved_ > 0) store_->Unreserve(owner_, reserved_);
  if (fd_ >= 0) ::close(fd_);
  if (!path_.empty()) ::unlink(path_.c_str());
}

absl::Status Upload::Append(absl::string_view chunk) {
  if (chunk.size() > VolumeStore::kMaxChunkBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat("chunk: ", chunk.size(), " bytes exceed the 1 MiB chunk limit"));
  }
  if (!trailer_.empty()) {
    return absl::InvalidArgumentError("chunk: after the payload's sha256 (the last message)");
  }
  if (bytes_ + chunk.size() > header_.total_bytes()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "chunk: the payload exceeds header.total_bytes (", header_.total_bytes(), ")"));
  }
  size_t done = 0;
  while (done < chunk.size()) {
    const ssize_t n = ::write(fd_, chunk.data() + done, chunk.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return absl::InternalError(absl::StrCat("writing the upload: ", std::strerror(errno)));
    }
    done += static_cast<size_t>(n);
  }
  hash_.Update(chunk);
  bytes_ += chunk.size();
  return absl::OkStatus();
}

absl::Status Upload::SetTrailer(absl::string_view sha256) {
  if (!header_.sha256().empty()) {
    return absl::InvalidArgumentError("sha256: the header gave the payload's SHA-256 already");
  }
  if (!trailer_.empty()) return absl::InvalidArgumentError("sha256: given twice");
  if (sha256.size() != 32) {
    return absl::InvalidArgumentError(
        absl::StrCat("sha256 must be 32 bytes (got ", sha256.size(), ")"));
  }
  if (bytes_ != header_.total_bytes()) {
    return absl::InvalidArgumentError(absl::StrCat("sha256: comes after the whole payload (",
                                                   bytes_, " of ", header_.total_bytes(),
                                                   " bytes received)"));
  }
  trailer_ = std::string(sha256);
  return absl::OkStatus();
}

absl::StatusOr<ddm::v1::Volume> Upload::Commit() {
  if (bytes_ != header_.total_bytes()) {
    return absl::InvalidArgumentError(absl::StrCat("header.total_bytes: received ", bytes_,
                                                   " bytes, the header announced ",
                                                   header_.total_bytes()));
  }
  const bool in_header = !header_.sha256().empty();
  if (!in_header && trailer_.empty()) {
    return absl::InvalidArgumentError(
        "sha256: neither the header nor a last message gave the payload's SHA-256");
  }
  const std::string digest = hash_.Finish();
  if (digest != (in_header ? header_.sha256() : trailer_)) {
    return absl::InvalidArgumentError(
        absl::StrCat(in_header ? "header.sha256" : "sha256", ": the payload's SHA-256 is ",
                     wire::ToHex(digest), ", the ", in_header ? "header" : "last message", " says ",
                     wire::ToHex(in_header ? header_.sha256() : trailer_)));
  }
  // The same bytes stored before: that volume (this upload's temp file and reservation go with
  // it, as for any upload that is not committed).
  if (auto same = store_->FindSame(owner_, header_, digest)) return *same;
  // The payload reaches the disk while it is decoded: both before it is stored.
  const int fd = fd_;
  fd_ = -1;
  auto sync = [fd] {
    const int error = ::fsync(fd) == 0 ? 0 : errno;
    ::close(fd);
    return error;
  };
  std::future<int> synced;
  try {
    synced = std::async(std::launch::async, sync);
  } catch (const std::system_error&) {  // No thread to be had: first, as before.
    std::promise<int> now;
    now.set_value(sync());
    synced = now.get_future();
  }
  auto durable = [&synced]() -> absl::Status {
    const int error = synced.get();
    if (error == 0) return absl::OkStatus();
    return absl::InternalError(absl::StrCat("fsync of the upload: ", std::strerror(error)));
  };
  auto volume = store_->Store(owner_, header_, path_, bytes_, digest, durable);
  path_.clear();                   // Moved into the store, or removed by it.
  if (volume.ok()) reserved_ = 0;  // Now stored bytes.
  return volume;
}

// ---------------------------------------------------------------------------------------------

VolumeStore::VolumeStore(std::string data_dir, std::string replica_id, ServerLimits limits,
                         DecoderOptions decoder)
    : data_dir_(std::move(data_dir)),
      replica_id_(std::move(replica_id)),
      limits_(limits),
      decoder_(std::move(decoder)) {}

std::string VolumeStore::VolumeDir(const std::string& id) const {
  return absl::StrCat(data_dir_, "/volumes/", id);
}

absl::Status VolumeStore::Open() {
  volume::RegisterItkImageIo();
  const std::string tmp = data_dir_ + "/tmp";
  if (auto s = RemoveAll(tmp); !s.ok()) return s;
  if (auto s = MakeDirs(tmp); !s.ok()) return s;
  if (auto s = MakeDirs(data_dir_ + "/volumes"); !s.ok()) return s;
  absl::MutexLock lock(&mu_);
  for (const auto& entry : fs::directory_iterator(data_dir_ + "/volumes")) {
    if (!entry.is_directory()) continue;
    const std::string id = entry.path().filename().string();
    auto bytes = ReadFile(entry.path().string() + "/volume.pb");
    ddm::storage::v1::StoredVolume v;
    if (!bytes.ok() || !v.ParseFromString(*bytes) || v.volume().volume_id() != id) {
      // A directory without its metadata is the remains of an interrupted write.
      RemoveAll(entry.path().string()).IgnoreError();
      continue;
    }
    stored_bytes_ += static_cast<int64_t>(v.volume().uploaded_bytes());
    volumes_[id] = std::move(v);
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<Upload>> VolumeStore::BeginUpload(
    const std::string& owner, const ddm::v1::UploadHeader& header) {
  const auto format = header.format();
  if (format == ddm::v1::VOLUME_FORMAT_UNSPECIFIED || !ddm::v1::VolumeFormat_IsValid(format)) {
    return absl::InvalidArgumentError("header.format must be RAW, NIFTI, NRRD or METAIMAGE");
  }
  if (header.total_bytes() == 0) {
    return absl::InvalidArgumentError("header.total_bytes must be > 0");
  }
  if (!header.sha256().empty() && header.sha256().size() != 32) {
    return absl::InvalidArgumentError(
        absl::StrCat("header.sha256 must be 32 bytes or empty (got ", header.sha256().size(), ")"));
  }
  if (!wire::IsDisplaySafe(header.name())) {
    return absl::InvalidArgumentError(
        "header.name: control characters or bidirectional overrides are not allowed (UTF-8 "
        "only)");
  }
  if (header.name().size() > kMaxNameBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat("header.name: ", header.name().size(), " bytes, at most ", kMaxNameBytes));
  }
  // Compared unsigned: 2^64 - 1 must not pass as -1.
  if (header.total_bytes() > static_cast<uint64_t>(limits_.max_volume_bytes)) {
    return absl::ResourceExhaustedError(absl::StrCat("header.total_bytes (", header.total_bytes(),
                                                     ") exceeds the server's max_volume_bytes (",
                                                     limits_.max_volume_bytes, ")"));
  }
  if (format == ddm::v1::VOLUME_FORMAT_RAW) {
    const size_t pixel = PixelBytes(header.pixel_type());
    if (pixel == 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          "header.pixel_type: ", static_cast<int>(header.pixel_type()),
          " is not a known pixel type (UINT8, INT8, UINT16, INT16, UINT32, INT32, FLOAT32, "
          "FLOAT64)"));
    }
    auto frame = wire::FrameFromGrid(header.grid(), "header.grid");
    if (!frame.ok()) return frame.status();
    if (auto s = CheckDims(*frame, limits_, "header.grid"); !s.ok()) return s;
    const uint64_t expect = frame->num_voxels() * pixel;
    if (header.total_bytes() != expect) {
      return absl::InvalidArgumentError(absl::StrCat("header.total_bytes is ", header.total_bytes(),
                                                     " but header.grid.size and "
                                                     "header.pixel_type need ",
                                                     expect, " bytes"));
    }
  }
  // The announced bytes are reserved while the upload is in progress: uploads in tmp/ count
  // against max_storage_bytes like stored volumes.
  const int64_t need = static_cast<int64_t>(header.total_bytes());
  {
    absl::MutexLock lock(&mu_);
    if (stored_bytes_ + reserved_bytes_ + need > limits_.max_storage_bytes) {
      return absl::ResourceExhaustedError(absl::StrCat(
          "the server's volume storage is full (max_storage_bytes ", limits_.max_storage_bytes,
          ", with uploads in progress); delete volumes first"));
    }
    int64_t mine = reserved_by_owner_[owner];
    for (const auto& [vid, v] : volumes_) {
      if (v.owner() == owner) mine += static_cast<int64_t>(v.volume().uploaded_bytes());
    }
    if (mine + need > limits_.max_storage_bytes_per_owner) {
      if (reserved_by_owner_[owner] == 0) reserved_by_owner_.erase(owner);
      return absl::ResourceExhaustedError(absl::StrCat(
          "this token's volumes and uploads would exceed max_storage_bytes_per_owner (",
          limits_.max_storage_bytes_per_owner, " bytes); delete volumes first"));
    }
    reserved_bytes_ += need;
    reserved_by_owner_[owner] += need;
  }
  const std::string path = absl::StrCat(data_dir_, "/tmp/upload-", RandomHex(8));
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
  if (fd < 0) {
    Unreserve(owner, need);
    return absl::InternalError(absl::StrCat("cannot create ", path, ": ", std::strerror(errno)));
  }
  auto upload = std::unique_ptr<Upload>(new Upload(this, owner, header, path, fd));
  upload->reserved_ = need;
  return upload;
}

void VolumeStore::Unreserve(const std::string& owner, int64_t bytes) {
  absl::MutexLock lock(&mu_);
  reserved_bytes_ -= bytes;
  if ((reserved_by_owner_[owner] -= bytes) <= 0) reserved_by_owner_.erase(owner);
}

absl::StatusOr<ddm::v1::Volume> VolumeStore::Store(const std::string& owner,
                                                   const ddm::v1::UploadHeader& header,
                                                   const std::string& payload_path, uint64_t bytes,
                                                   const std::string& sha256,
                                                   const std::function<absl::Status()>& durable) {
  // Give the payload the extension its format uses, then decode it (validation).
  const std::string ext = PayloadExtension(header, payload_path);
  const std::string named = payload_path + ext;
  if (::rename(payload_path.c_str(), named.c_str()) != 0) {
    return absl::InternalError(absl::StrCat("rename ", named, ": ", std::strerror(errno)));
  }
  struct Unlink {
    std::string path;
    ~Unlink() {
      if (!path.empty()) ::unlink(path.c_str());
    }
  } cleanup{named};
  // RAW payloads are validated in place; file formats are decoded (and the decoded volume kept
  // for the session that usually follows).
  volume::ImageFrame frame;
  double lo = 0, hi = 0;
  std::shared_ptr<const volume::Volume> decoded;
  if (header.format() == ddm::v1::VOLUME_FORMAT_RAW) {
    auto f = wire::FrameFromGrid(header.grid(), "header.grid");
    if (!f.ok()) return f.status();
    frame = *f;
    if (auto st = ScanRawFile(header, named, frame.num_voxels(), &lo, &hi); !st.ok()) return st;
  } else {
    auto image = Decode(header, named, limits_, decoder_, named + ".decoded");
    if (!image.ok()) return image.status();
    frame = image->frame;
    const auto [a, b] = std::minmax_element(image->voxels.begin(), image->voxels.end());
    lo = *a;
    hi = *b;
    decoded = std::make_shared<const volume::Volume>(*std::move(image));
  }
  const int64_t need = static_cast<int64_t>(bytes);  // Reserved by BeginUpload.
  ddm::storage::v1::StoredVolume stored;
  ddm::v1::Volume* v = stored.mutable_volume();
  const std::string id = absl::StrCat(replica_id_, "-v-", RandomHex(8));
  v->set_volume_id(id);
  v->set_name(header.name());
  *v->mutable_grid() = wire::GridFromFrame(frame);
  v->set_source_pixel_type(header.format() == ddm::v1::VOLUME_FORMAT_RAW
                               ? header.pixel_type()
                               : ddm::v1::PIXEL_TYPE_UNSPECIFIED);
  v->set_uploaded_bytes(bytes);
  v->set_sha256(sha256);
  v->set_min_intensity(lo);
  v->set_max_intensity(hi);
  v->set_created_unix_ms(NowMs());
  v->set_replica_id(replica_id_);
  stored.set_owner(owner);
  *stored.mutable_header() = header;
  stored.set_payload_file("payload" + ext);
  // Move the (fsync'd) payload into a temp directory with its metadata, then rename the
  // directory into place.
  if (absl::Status synced = durable(); !synced.ok()) return synced;
  const std::string tmp_dir = absl::StrCat(data_dir_, "/tmp/volume-", id);
  absl::Status s = MakeDirs(tmp_dir);
  if (s.ok()) s = AtomicRename(named, tmp_dir + "/" + stored.payload_file());
  if (s.ok()) cleanup.path.clear();
  if (s.ok()) s = AtomicWriteFile(tmp_dir + "/volume.pb", stored.SerializeAsString());
  if (s.ok()) s = AtomicRename(tmp_dir, VolumeDir(id));
  if (!s.ok()) {
    RemoveAll(tmp_dir).IgnoreError();
    return s;
  }
  absl::MutexLock lock(&mu_);
  reserved_bytes_ -= need;
  if ((reserved_by_owner_[owner] -= need) <= 0) reserved_by_owner_.erase(owner);
  // Two uploads of the same bytes at once: the first stored keeps its id and its copy.
  if (std::optional<ddm::v1::Volume> same = SameLocked(owner, header, sha256)) {
    RemoveAll(VolumeDir(id)).IgnoreError();
    return *same;
  }
  stored_bytes_ += need;
  volumes_[id] = stored;
  if (decoded) {
    loaded_[id] = decoded;
    recent_.emplace_back(id, decoded);
    if (recent_.size() > 2) recent_.pop_front();
  }
  return stored.volume();
}

std::optional<ddm::v1::Volume> VolumeStore::FindSame(const std::string& owner,
                                                     const ddm::v1::UploadHeader& header,
                                                     absl::string_view sha256) const {
  absl::MutexLock lock(&mu_);
  return SameLocked(owner, header, sha256);
}

std::optional<ddm::v1::Volume> VolumeStore::SameLocked(const std::string& owner,
                                                       const ddm::v1::UploadHeader& header,
                                                       absl::string_view sha256) const {
  if (sha256.size() != 32) return std::nullopt;
  for (const auto& [id, v] : volumes_) {
    const ddm::v1::UploadHeader& h = v.header();
    if (v.owner() != owner || v.volume().sha256() != sha256 ||
        v.volume().uploaded_bytes() != header.total_bytes() || h.format() != header.format()) {
      continue;
    }
    if (header.format() == ddm::v1::VOLUME_FORMAT_RAW &&
        (h.pixel_type() != header.pixel_type() ||
         h.grid().SerializeAsString() != header.grid().SerializeAsString())) {
      continue;
    }
    ddm::v1::Volume found = v.volume();
    found.set_already_stored(true);
    return found;
  }
  return std::nullopt;
}

std::vector<ddm::v1::Volume> VolumeStore::List(const std::string& owner) const {
  absl::MutexLock lock(&mu_);
  std::vector<ddm::v1::Volume> out;
  for (const auto& [id, v] : volumes_) {
    if (v.owner() == owner) out.push_back(v.volume());
  }
  std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) {
    return a.created_unix_ms() < b.created_unix_ms();
  });
  return out;
}

absl::StatusOr<VolumeStore::VolumeMap::const_iterator> VolumeStore::FindLocked(
    const std::string& owner, const std::string& id) const {
  if (id.empty()) return absl::InvalidArgumentError("volume_id is required");
  auto it = volumes_.find(id);
  if (it == volumes_.end() || it->second.owner() != owner) {
    return absl::NotFoundError(absl::StrCat("volume ", Echo(id), " not found"));
  }
  return it;
}

absl::StatusOr<ddm::v1::Volume> VolumeStore::Get(const std::string& owner,
                                                 const std::string& id) const {
  absl::MutexLock lock(&mu_);
  DDM_ASSIGN_OR_RETURN(auto it, FindLocked(owner, id));
  return it->second.volume();
}

absl::StatusOr<std::shared_ptr<const volume::Volume>> VolumeStore::Load(const std::string& owner,
                                                                        const std::string& id) {
  ddm::storage::v1::StoredVolume stored;
  {
    absl::MutexLock lock(&mu_);
    DDM_ASSIGN_OR_RETURN(auto it, FindLocked(owner, id));
    if (auto l = loaded_[id].lock()) return l;
    stored = it->second;
  }
  auto image = Decode(stored.header(), VolumeDir(id) + "/" + stored.payload_file(), limits_,
                      decoder_, absl::StrCat(data_dir_, "/tmp/decode-", RandomHex(8)));
  if (!image.ok()) {
    return absl::DataLossError(absl::StrCat("volume ", id, ": ", image.status().message()));
  }
  auto shared = std::make_shared<const volume::Volume>(*std::move(image));
  absl::MutexLock lock(&mu_);
  if (auto l = loaded_[id].lock()) return l;  // Loaded meanwhile by another caller.
  loaded_[id] = shared;
  return shared;
}

VolumePin::~VolumePin() {
  absl::MutexLock lock(&counts_->mu);
  if (--counts_->by_id[id_] == 0) counts_->by_id.erase(id_);
}

absl::StatusOr<std::shared_ptr<const VolumePin>> VolumeStore::Pin(const std::string& owner,
                                                                  const std::string& id) {
  absl::MutexLock lock(&mu_);
  if (auto found = FindLocked(owner, id); !found.ok()) return found.status();
  absl::MutexLock pins(&pins_->mu);
  ++pins_->by_id[id];
  return std::shared_ptr<const VolumePin>(new VolumePin(pins_, id));
}

absl::Status VolumeStore::Delete(const std::string& owner, const std::string& id) {
  int64_t bytes = 0;
  {
    absl::MutexLock lock(&mu_);
    DDM_ASSIGN_OR_RETURN(auto it, FindLocked(owner, id));
    absl::MutexLock pins(&pins_->mu);
    if (pins_->by_id.count(id) != 0) {
      return absl::FailedPreconditionError(
          absl::StrCat("volume ", id, " is used by a session; delete the session first"));
    }
    bytes = static_cast<int64_t>(it->second.volume().uploaded_bytes());
    volumes_.erase(it);
    loaded_.erase(id);
    for (auto r = recent_.begin(); r != recent_.end(); ++r) {
      if (r->first == id) {
        recent_.erase(r);
        break;
      }
    }
    stored_bytes_ -= bytes;
  }
  // Rename first so that a crash never leaves a half-deleted volume that looks whole.
  const std::string doomed = absl::StrCat(data_dir_, "/tmp/deleted-", id);
  if (auto s = AtomicRename(VolumeDir(id), doomed); !s.ok()) return s;
  return RemoveAll(doomed);
}

int64_t VolumeStore::stored_bytes() const {
  absl::MutexLock lock(&mu_);
  return stored_bytes_;
}

}  // namespace ddm::server

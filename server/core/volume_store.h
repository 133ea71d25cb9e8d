// VolumeStore: the uploaded volumes of a replica under <data_dir>/volumes, by owner. Uploads are
// streamed to a temp file, checked (size, SHA-256, grid, limits), decoded (RAW, or NIfTI / NRRD /
// MetaImage with ITK) and committed atomically as uploaded; voxels are decoded on demand and
// shared while in use.
#ifndef DDM_SERVER_CORE_VOLUME_STORE_H_
#define DDM_SERVER_CORE_VOLUME_STORE_H_

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "ddm/storage/v1/storage.pb.h"
#include "ddm/v1/segmentation.pb.h"
#include "ddm/volume/image.h"
#include "ddm/wire/sha256.h"
#include "decoder.h"
#include "server_limits.h"

namespace ddm::server {

class VolumeStore;

// One upload in progress: bytes go to a temp file as they arrive. Destroyed without Commit(),
// it removes its temp file: an aborted upload leaves nothing behind.
class Upload {
 public:
  ~Upload();
  Upload(const Upload&) = delete;
  Upload& operator=(const Upload&) = delete;
  // Appends one chunk (at most 1 MiB). InvalidArgument (naming `chunk`) past total_bytes or
  // after the trailer.
  absl::Status Append(absl::string_view chunk);
  // The payload's SHA-256 sent after it (the header's was empty). InvalidArgument (naming
  // `sha256`) when the header gave one, before the whole payload, twice, or not 32 bytes.
  absl::Status SetTrailer(absl::string_view sha256);
  // Verifies size and digest, decodes, validates and stores the volume. Slow (decoding):
  // call it off the RPC reactor threads.
  absl::StatusOr<ddm::v1::Volume> Commit();

 private:
  friend class VolumeStore;
  Upload(VolumeStore* store, std::string owner, ddm::v1::UploadHeader header, std::string path,
         int fd);
  VolumeStore* store_;
  std::string owner_;
  ddm::v1::UploadHeader header_;
  std::string path_;  // The temp file.
  int fd_ = -1;
  uint64_t bytes_ = 0;
  std::string trailer_;   // The SHA-256 given after the payload.
  int64_t reserved_ = 0;  // Storage reserved for it (released unless committed).
  wire::Sha256 hash_;
};

// A volume in use (by a session, or by a session being created): while any pin of it lives,
// Delete refuses it. Pins are taken under the store's lock, so a volume is never deleted between
// the check and the use.
class VolumePin {
 public:
  ~VolumePin();
  VolumePin(const VolumePin&) = delete;
  VolumePin& operator=(const VolumePin&) = delete;

 private:
  friend class VolumeStore;
  struct Counts {
    absl::Mutex mu;
    std::map<std::string, int> by_id ABSL_GUARDED_BY(mu);  // Volume id → live pins.
  };
  // The counts outlive the store if a pin does (a session held by a late stream).
  VolumePin(std::shared_ptr<Counts> counts, std::string id)
      : counts_(std::move(counts)), id_(std::move(id)) {}
  std::shared_ptr<Counts> counts_;
  std::string id_;
};

class VolumeStore {
 public:
  static constexpr size_t kMaxChunkBytes = size_t{1} << 20;

  VolumeStore(std::string data_dir, std::string replica_id, ServerLimits limits,
              DecoderOptions decoder = {});
  // Loads the metadata of stored volumes and clears the temp directory.
  absl::Status Open();

  // Validates an upload header (InvalidArgument naming header.<field>, RESOURCE_EXHAUSTED over
  // a limit) and opens the upload.
  absl::StatusOr<std::unique_ptr<Upload>> BeginUpload(const std::string& owner,
                                                      const ddm::v1::UploadHeader& header);
  // The owner's stored volume of the same bytes (`sha256`, 32 bytes, and the header's size and
  // format; for RAW the same grid and pixel type), whatever its name: uploads are content-
  // addressed, a second upload of the same file keeps the first one's id and one copy.
  std::optional<ddm::v1::Volume> FindSame(const std::string& owner,
                                          const ddm::v1::UploadHeader& header,
                                          absl::string_view sha256) const;
  // The owner's volumes, oldest first.
  std::vector<ddm::v1::Volume> List(const std::string& owner) const;
  // NOT_FOUND when the id is unknown or belongs to another owner.
  absl::StatusOr<ddm::v1::Volume> Get(const std::string& owner, const std::string& id) const;
  // The decoded voxels (loaded once while someone holds them).
  absl::StatusOr<std::shared_ptr<const volume::Volume>> Load(const std::string& owner,
                                                             const std::string& id);
  // Pins the owner's volume `id` (NOT_FOUND as Get); the store must outlive the pin.
  absl::StatusOr<std::shared_ptr<const VolumePin>> Pin(const std::string& owner,
                                                       const std::string& id);
  // FAILED_PRECONDITION while the volume is pinned.
  absl::Status Delete(const std::string& owner, const std::string& id);
  int64_t stored_bytes() const;

 private:
  friend class Upload;
  void Unreserve(const std::string& owner, int64_t bytes);
  // Validates (decodes) the payload and moves it into the store; `durable` (the payload's fsync,
  // running meanwhile) must succeed before it is.
  absl::StatusOr<ddm::v1::Volume> Store(const std::string& owner,
                                        const ddm::v1::UploadHeader& header,
                                        const std::string& payload_path, uint64_t bytes,
                                        const std::string& sha256,
                                        const std::function<absl::Status()>& durable);
  std::string VolumeDir(const std::string& id) const;
  std::optional<ddm::v1::Volume> SameLocked(const std::string& owner,
                                            const ddm::v1::UploadHeader& header,
                                            absl::string_view sha256) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const std::string data_dir_;
  const std::string replica_id_;
  const ServerLimits limits_;
  const DecoderOptions decoder_;
  mutable absl::Mutex mu_;
  using VolumeMap = std::map<std::string, ddm::storage::v1::StoredVolume>;
  // The owner's volume `id`: INVALID_ARGUMENT when empty, NOT_FOUND when unknown or another's.
  absl::StatusOr<VolumeMap::const_iterator> FindLocked(const std::string& owner,
                                                       const std::string& id) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  VolumeMap volumes_ ABSL_GUARDED_BY(mu_);
  std::map<std::string, std::weak_ptr<const volume::Volume>> loaded_ ABSL_GUARDED_BY(mu_);
  const std::shared_ptr<VolumePin::Counts> pins_ = std::make_shared<VolumePin::Counts>();
  // The last decoded uploads, kept for the CreateSession that usually follows.
  std::deque<std::pair<std::string, std::shared_ptr<const volume::Volume>>> recent_
      ABSL_GUARDED_BY(mu_);
  int64_t stored_bytes_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t reserved_bytes_ ABSL_GUARDED_BY(mu_) = 0;  // Uploads in progress.
  std::map<std::string, int64_t> reserved_by_owner_ ABSL_GUARDED_BY(mu_);
};

}  // namespace ddm::server

#endif  // DDM_SERVER_CORE_VOLUME_STORE_H_

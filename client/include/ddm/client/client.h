// ddm::client: a small library over the generated SegmentationService stub — uploads (file bytes
// for single-file formats, RAW for the rest), sessions, snapshot streams and results, with
// deadlines on unary calls, keepalive on streams, TLS and bearer tokens. absl::Status out.
#ifndef DDM_CLIENT_CLIENT_H_
#define DDM_CLIENT_CLIENT_H_

#include <grpcpp/channel.h>
#include <grpcpp/client_context.h>

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "ddm/v1/segmentation.grpc.pb.h"
#include "ddm/volume/image.h"

namespace ddm::client {

struct ClientOptions {
  // host:port of the server (or of the gateway in front of it).
  std::string target = "127.0.0.1:50051";
  // Use TLS; with `tls_root_certs_file` empty, the system's root certificates.
  bool tls = false;
  // PEM file of the root certificates to trust (implies TLS).
  std::string tls_root_certs_file;
  // Bearer token sent as `authorization: Bearer <token>` (needs TLS, as gRPC requires; on an
  // insecure channel it is sent as plain metadata, for loopback use).
  std::string token;
  // Deadline of unary calls (and of each upload), s.
  double unary_timeout_seconds = 120;
  // Keepalive ping interval on the channel, s (quiet streams stay open through proxies).
  double keepalive_seconds = 30;
  // Largest message received, MiB; must match the server's --max_message_mib.
  int max_message_mib = 256;
  // Route of calls that name no id (ListSessions, ListVolumes) behind a gateway: a replica id,
  // or "" for any replica.
  std::string replica;
};

// A session's result: the final (or current) snapshot and the label image on the volume's grid.
struct Result {
  ddm::v1::Snapshot snapshot;
  volume::LabelImage labels;
};

// The replica prefix of a volume or session id ("r1" of "r1-s-0123…"), or "" when it has none.
std::string RouteOf(const std::string& id);

class Client {
 public:
  // A channel to options.target. InvalidArgument for unreadable TLS files.
  static absl::StatusOr<std::unique_ptr<Client>> Connect(const ClientOptions& options);
  // Over any stub (tests inject one).
  Client(std::unique_ptr<ddm::v1::SegmentationService::StubInterface> stub,
         std::shared_ptr<grpc::Channel> channel, ClientOptions options);

  // Uploads a volume file: .nii, .nii.gz, .nrrd and .mha travel as file bytes (decoded on the
  // server); anything else ITK reads (DICOM series directories, .mhd, .nhdr) is decoded here
  // and sent as RAW float32. NotFound / InvalidArgument name the file. Uploads are
  // content-addressed: a file uploaded before, unchanged (DigestCache), goes with its digest
  // first, and a server that still holds it answers with its volume without the bytes.
  // `route`: the replica to upload to behind a gateway ("" = any; a second volume for the same
  // session must go to the first one's replica).
  // `progress` (optional) sees the bytes sent so far and the file's size after every chunk.
  absl::StatusOr<ddm::v1::Volume> UploadFile(
      const std::string& path, const std::string& route = "",
      const std::function<void(uint64_t sent, uint64_t total)>& progress = {});
  // Uploads decoded voxels as RAW float32 on their grid.
  absl::StatusOr<ddm::v1::Volume> UploadVolume(const volume::Volume& image, const std::string& name,
                                               const std::string& route = "");
  // Uploads a payload as it is (header.sha256 and total_bytes are filled in).
  absl::StatusOr<ddm::v1::Volume> UploadBytes(ddm::v1::UploadHeader header,
                                              const std::string& payload,
                                              const std::string& route = "");

  absl::StatusOr<ddm::v1::Session> CreateSession(const ddm::v1::CreateSessionRequest& request);
  absl::StatusOr<ddm::v1::Session> GetSession(const std::string& session_id);
  absl::StatusOr<std::vector<ddm::v1::Session>> ListSessions();
  absl::StatusOr<ddm::v1::Session> CancelSession(const std::string& session_id);
  absl::Status DeleteSession(const std::string& session_id);
  // EditSession: `request.session_id` names the session; the answer carries the new revision.
  absl::StatusOr<ddm::v1::EditSessionResponse> EditSession(
      const ddm::v1::EditSessionRequest& request);
  absl::StatusOr<std::vector<ddm::v1::Volume>> ListVolumes();
  absl::Status DeleteVolume(const std::string& volume_id);

  // Streams snapshots to `on_snapshot` until the final one (OK), an error, or StopStream().
  // Evolve starts the session; Watch only attaches (from `from_iteration`).
  using SnapshotFn = std::function<void(const ddm::v1::Snapshot&)>;
  absl::Status Evolve(const std::string& session_id, const ddm::v1::SnapshotOptions& options,
                      const SnapshotFn& on_snapshot);
  absl::Status Watch(const std::string& session_id, int64_t from_iteration,
                     const ddm::v1::SnapshotOptions& options, const SnapshotFn& on_snapshot);
  // Ends the current stream from another thread (e.g. a signal watcher): it returns CANCELLED.
  // Also ends a CancelSession in flight (the one that waits for the session's iteration).
  void StopStream();
  // Ends the current stream only (it returns CANCELLED); later streams run as usual.
  void EndStream();

  // The session's mesh and label image (checked against the header's SHA-256).
  absl::StatusOr<Result> GetResult(const std::string& session_id);
  // Whether the server's health service answers SERVING (within the unary deadline).
  absl::StatusOr<bool> Healthy();
  // Waits for a server that is not up yet: retries the health check with a growing pause
  // (0.25 s to 4 s) while it is UNAVAILABLE or answers NOT_SERVING (starting: recovering its
  // sessions), for up to `budget_seconds`; `say` (optional) hears each retry. OK once it answers
  // SERVING, or answers at all when the time is up (the calls then report what is wrong); the
  // last UNAVAILABLE if it never answered.
  absl::Status WaitForServer(double budget_seconds,
                             const std::function<void(const std::string&)>& say = {});

 private:
  // Deadline (unary), token metadata, and the x-ddm-route `route` (empty: options.replica;
  // callers pass RouteOf(the id the call names)).
  void Prepare(grpc::ClientContext* context, bool unary, const std::string& route = "") const;
  template <typename Reader>
  absl::Status Drain(grpc::ClientContext* context, Reader& reader, const SnapshotFn& fn);
  // One UploadVolume stream: `header`, the chunks `next` fills in turn (false: none left; an
  // error cancels the upload), then, when the header has no digest, the chunks' SHA-256 (also
  // into `*digest` when given). A server that holds the header's digest answers at once: the
  // rest is not sent.
  absl::StatusOr<ddm::v1::Volume> StreamUpload(
      const ddm::v1::UploadHeader& header, const std::string& route,
      const std::function<absl::StatusOr<bool>(std::string*)>& next, std::string* digest = nullptr);

  std::unique_ptr<ddm::v1::SegmentationService::StubInterface> stub_;
  std::shared_ptr<grpc::Channel> channel_;
  const ClientOptions options_;
  absl::Mutex mu_;
  grpc::ClientContext* stream_ ABSL_GUARDED_BY(mu_) = nullptr;
  grpc::ClientContext* cancel_ ABSL_GUARDED_BY(mu_) = nullptr;  // A CancelSession in flight.
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
};

}  // namespace ddm::client

#endif  // DDM_CLIENT_CLIENT_H_

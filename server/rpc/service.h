// The gRPC service (callback API), kept thin: it authenticates, validates and converts requests
// (proto_convert), calls the session manager and maps statuses. Streams pull the latest snapshot
// from the session's buffer; slow work runs on an executor, never on reactor threads.
#ifndef DDM_SERVER_RPC_SERVICE_H_
#define DDM_SERVER_RPC_SERVICE_H_

#include <atomic>
#include <functional>
#include <memory>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "auth.h"
#include "call_limits.h"
#include "ddm/v1/segmentation.grpc.pb.h"
#include "executor.h"
#include "session_manager.h"

namespace ddm::server {

class SegmentationServiceImpl final : public ddm::v1::SegmentationService::CallbackService {
 public:
  explicit SegmentationServiceImpl(TokenTable tokens, int executor_threads = 4,
                                   CallLimitOptions call_limits = {});
  ~SegmentationServiceImpl() override;

  // Calls answer UNAVAILABLE until a manager is set (the server recovers it after listening).
  void set_manager(SessionManager* manager) { manager_.store(manager); }
  // Replaces the token table (SIGHUP); open uploads and streams of owners it no longer has are
  // cancelled (returns how many); sessions are untouched.
  int SetTokens(TokenTable tokens);

  grpc::ServerReadReactor<ddm::v1::UploadVolumeRequest>* UploadVolume(
      grpc::CallbackServerContext* context, ddm::v1::Volume* response) override;
  grpc::ServerUnaryReactor* ListVolumes(grpc::CallbackServerContext* context,
                                        const ddm::v1::ListVolumesRequest* request,
                                        ddm::v1::ListVolumesResponse* response) override;
  grpc::ServerUnaryReactor* DeleteVolume(grpc::CallbackServerContext* context,
                                         const ddm::v1::DeleteVolumeRequest* request,
                                         ddm::v1::DeleteVolumeResponse* response) override;
  grpc::ServerUnaryReactor* CreateSession(grpc::CallbackServerContext* context,
                                          const ddm::v1::CreateSessionRequest* request,
                                          ddm::v1::Session* response) override;
  grpc::ServerWriteReactor<ddm::v1::Snapshot>* Evolve(
      grpc::CallbackServerContext* context, const ddm::v1::EvolveRequest* request) override;
  grpc::ServerWriteReactor<ddm::v1::Snapshot>* WatchSession(
      grpc::CallbackServerContext* context, const ddm::v1::WatchSessionRequest* request) override;
  grpc::ServerUnaryReactor* GetSession(grpc::CallbackServerContext* context,
                                       const ddm::v1::GetSessionRequest* request,
                                       ddm::v1::Session* response) override;
  grpc::ServerUnaryReactor* ListSessions(grpc::CallbackServerContext* context,
                                         const ddm::v1::ListSessionsRequest* request,
                                         ddm::v1::ListSessionsResponse* response) override;
  grpc::ServerUnaryReactor* CancelSession(grpc::CallbackServerContext* context,
                                          const ddm::v1::CancelSessionRequest* request,
                                          ddm::v1::Session* response) override;
  grpc::ServerUnaryReactor* DeleteSession(grpc::CallbackServerContext* context,
                                          const ddm::v1::DeleteSessionRequest* request,
                                          ddm::v1::DeleteSessionResponse* response) override;
  grpc::ServerWriteReactor<ddm::v1::ResultChunk>* GetResult(
      grpc::CallbackServerContext* context, const ddm::v1::GetResultRequest* request) override;
  grpc::ServerUnaryReactor* EditSession(grpc::CallbackServerContext* context,
                                        const ddm::v1::EditSessionRequest* request,
                                        ddm::v1::EditSessionResponse* response) override;

 private:
  // The manager and the caller's owner name, or the status to answer.
  absl::StatusOr<std::string> Owner(grpc::CallbackServerContext* context) const;
  // A unary call: authenticates, then runs `work` on the reactor thread (quick calls) or on the
  // executor (`slow`), and finishes with its status.
  grpc::ServerUnaryReactor* Unary(
      grpc::CallbackServerContext* context, bool slow,
      std::function<absl::Status(SessionManager&, const std::string&)> work,
      Executor* executor = nullptr);
  grpc::ServerWriteReactor<ddm::v1::Snapshot>* Stream(grpc::CallbackServerContext* context,
                                                      const std::string& session_id, bool start,
                                                      int64_t from_iteration,
                                                      const ddm::v1::SnapshotOptions& options);

  mutable absl::Mutex tokens_mu_;
  std::shared_ptr<const TokenTable> tokens_ ABSL_GUARDED_BY(tokens_mu_);
  std::atomic<SessionManager*> manager_{nullptr};
  Executor executor_;
  // EditSession's calls, which wait for their session's iteration: on threads of their own, so
  // that they cannot hold up uploads, creations and cancels.
  Executor edit_executor_{2};
  CallLimits call_limits_;
};

}  // namespace ddm::server

#endif  // DDM_SERVER_RPC_SERVICE_H_

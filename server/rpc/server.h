// DdmServer: the gRPC server around the service — listening port, TLS or plaintext, bearer
// tokens, health (NOT_SERVING until sessions are recovered and while draining), reflection,
// message limits, and the drain on shutdown (streams end with UNAVAILABLE, sessions checkpoint).
#ifndef DDM_SERVER_RPC_SERVER_H_
#define DDM_SERVER_RPC_SERVER_H_

#include <grpcpp/server.h>

#include <memory>
#include <string>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

#include "absl/status/statusor.h"
#include "service.h"
#include "session_manager.h"

namespace ddm::server {

class PlainHealthService;

struct ServerOptions {
  // host:port to listen on; port 0 picks a free one (see DdmServer::port()).
  std::string listen = "127.0.0.1:50051";
  // Sessions, workers, limits, data directory.
  ManagerOptions manager;
  // PEM certificate chain and private key for TLS; both empty: plaintext.
  std::string tls_cert_file;
  std::string tls_key_file;
  // Tokens file ("<token> <owner-id> [name]" per line); empty: no authentication.
  std::string tokens_file;
  // Without tokens the server refuses non-loopback addresses unless this is set.
  bool allow_unauthenticated_remote = false;
  // Largest message sent or received, MiB (snapshots of big meshes are single messages).
  int max_message_mib = 256;
  // Threads for slow RPC work (decoding uploads, building models, results).
  int rpc_threads = 4;
  // Longest wait for in-flight calls at shutdown, s.
  double drain_seconds = 5;
  // How often health re-checks that sessions can checkpoint, s.
  double health_period_seconds = 1;
  // Caps on concurrent uploads and snapshot streams, and the idle-upload timeout.
  CallLimitOptions calls;
  // Optional second host:port serving only grpc.health.v1, plaintext and without tokens (for
  // kubelet gRPC probes, which send no token and do not verify TLS); empty: none.
  std::string health_listen;
};

class DdmServer {
 public:
  // Listens (health NOT_SERVING), recovers the data directory, then serves.
  static absl::StatusOr<std::unique_ptr<DdmServer>> Start(const ServerOptions& options);
  ~DdmServer();

  int port() const { return port_; }
  int health_port() const { return health_port_; }
  SessionManager& manager() { return *manager_; }
  // Health NOT_SERVING, sessions checkpointed, streams ended with UNAVAILABLE, then the gRPC
  // server shut down. Idempotent.
  void Shutdown();
  // Reads --tokens_file again (SIGHUP) and returns how many tokens it has; on any error the
  // old tokens stay in force. Sessions and streams are untouched.
  absl::StatusOr<int> ReloadTokens();

 private:
  DdmServer() = default;
  ServerOptions options_;
  std::unique_ptr<SegmentationServiceImpl> service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<PlainHealthService> plain_health_;  // What --health_listen serves.
  std::unique_ptr<grpc::Server> health_server_;       // --health_listen.
  int health_port_ = 0;
  std::unique_ptr<SessionManager> manager_;
  int port_ = 0;
  bool shut_down_ = false;
  void SetServing(bool serving);
  void WatchDurability();
  absl::Mutex watch_mu_;
  bool stop_watch_ ABSL_GUARDED_BY(watch_mu_) = false;
  std::thread watch_;
};

// Whether `listen` (host:port) names a loopback address.
bool IsLoopback(const std::string& listen);

}  // namespace ddm::server

#endif  // DDM_SERVER_RPC_SERVER_H_

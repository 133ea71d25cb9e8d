// DdmServer: builder settings, startup and drain.
#include "server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/impl/server_builder_option.h>
#include <grpcpp/impl/server_builder_plugin.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/server_builder.h>

#include <atomic>
#include <chrono>
#include <cstdio>

#include "absl/strings/str_cat.h"
#include "ddm/v1/segmentation.grpc.pb.h"
#include "files.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace ddm::server {

bool IsLoopback(const std::string& listen) {
  const size_t colon = listen.rfind(':');
  std::string host = colon == std::string::npos ? listen : listen.substr(0, colon);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  return host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

namespace {

// Drops the builder plugins that every ServerBuilder gets (server reflection).
class NoPlugins : public grpc::ServerBuilderOption {
 public:
  void UpdateArguments(grpc::ChannelArguments*) override {}
  void UpdatePlugins(std::vector<std::unique_ptr<grpc::ServerBuilderPlugin>>* plugins) override {
    plugins->clear();
  }
};

}  // namespace

// grpc.health.v1 Check alone, for the plaintext health port: the server's status for "" and
// for the service's name, NOT_FOUND for other names; Watch is not served.
class PlainHealthService final : public grpc::health::v1::Health::CallbackService {
 public:
  void Set(bool serving) { serving_ = serving; }
  grpc::ServerUnaryReactor* Check(grpc::CallbackServerContext* context,
                                  const grpc::health::v1::HealthCheckRequest* request,
                                  grpc::health::v1::HealthCheckResponse* response) override {
    auto* reactor = context->DefaultReactor();
    if (!request->service().empty() &&
        request->service() != ddm::v1::SegmentationService::service_full_name()) {
      reactor->Finish(grpc::Status(grpc::StatusCode::NOT_FOUND, "unknown service"));
      return reactor;
    }
    response->set_status(serving_ ? grpc::health::v1::HealthCheckResponse::SERVING
                                  : grpc::health::v1::HealthCheckResponse::NOT_SERVING);
    reactor->Finish(grpc::Status::OK);
    return reactor;
  }

 private:
  std::atomic<bool> serving_{false};
};

namespace {}  // namespace

absl::StatusOr<std::unique_ptr<DdmServer>> DdmServer::Start(const ServerOptions& options) {
  TokenTable tokens;
  if (!options.tokens_file.empty()) {
    auto t = TokenTable::Load(options.tokens_file);
    if (!t.ok()) return t.status();
    tokens = *std::move(t);
  } else if (!IsLoopback(options.listen) && !options.allow_unauthenticated_remote) {
    return absl::InvalidArgumentError(
        absl::StrCat("--listen ", options.listen,
                     " is not a loopback address and there is no "
                     "--tokens_file: give one, or --allow_unauthenticated_remote"));
  }
  std::shared_ptr<grpc::ServerCredentials> credentials;
  if (options.tls_cert_file.empty() != options.tls_key_file.empty()) {
    return absl::InvalidArgumentError("--tls_cert and --tls_key go together");
  }
  if (!options.tls_cert_file.empty()) {
    auto cert = ReadFile(options.tls_cert_file);
    if (!cert.ok())
      return absl::InvalidArgumentError(absl::StrCat("--tls_cert: ", cert.status().message()));
    auto key = ReadFile(options.tls_key_file);
    if (!key.ok())
      return absl::InvalidArgumentError(absl::StrCat("--tls_key: ", key.status().message()));
    grpc::SslServerCredentialsOptions ssl;
    ssl.pem_key_cert_pairs.push_back({*key, *cert});
    credentials = grpc::SslServerCredentials(ssl);
  } else {
    credentials = grpc::InsecureServerCredentials();
  }
  if (options.max_message_mib < 4 || options.max_message_mib > 2047) {
    return absl::InvalidArgumentError("--max_message_mib must be in [4, 2047]");
  }

  std::unique_ptr<DdmServer> s(new DdmServer());
  s->options_ = options;
  s->service_ = std::make_unique<SegmentationServiceImpl>(std::move(tokens), options.rpc_threads,
                                                          options.calls);
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options.listen, credentials, &s->port_);
  builder.RegisterService(s->service_.get());
  const int max_bytes = options.max_message_mib * 1024 * 1024;
  builder.SetMaxReceiveMessageSize(max_bytes);
  builder.SetMaxSendMessageSize(max_bytes);
  // Clients keep quiet streams alive with pings; allow them.
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 10000);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PING_STRIKES, 0);
  s->server_ = builder.BuildAndStart();
  if (s->server_ == nullptr || s->port_ == 0) {
    return absl::UnavailableError(absl::StrCat("cannot listen on ", options.listen));
  }
  if (!options.health_listen.empty()) {
    grpc::ServerBuilder health;
    health.SetOption(std::make_unique<NoPlugins>());  // No reflection here: health alone.
    s->plain_health_ = std::make_unique<PlainHealthService>();
    health.RegisterService(s->plain_health_.get());
    health.AddListeningPort(options.health_listen, grpc::InsecureServerCredentials(),
                            &s->health_port_);
    // Our Check alone (the default health service is a process-wide switch: off for this
    // builder only).
    grpc::EnableDefaultHealthCheckService(false);
    s->health_server_ = health.BuildAndStart();
    grpc::EnableDefaultHealthCheckService(true);
    if (s->health_server_ == nullptr || s->health_port_ == 0) {
      s->server_->Shutdown();
      return absl::UnavailableError(
          absl::StrCat("--health_listen: cannot listen on ", options.health_listen));
    }
  }
  s->SetServing(false);
  auto manager = SessionManager::Open(options.manager);
  if (!manager.ok()) {
    s->server_->Shutdown();
    if (s->health_server_) s->health_server_->Shutdown();
    return manager.status();
  }
  s->manager_ = *std::move(manager);
  s->service_->set_manager(s->manager_.get());
  s->SetServing(true);
  // Health follows durability: NOT_SERVING while any session cannot checkpoint.
  s->watch_ = std::thread([server = s.get()] { server->WatchDurability(); });
  return s;
}

void DdmServer::SetServing(bool serving) {
  server_->GetHealthCheckService()->SetServingStatus(serving);
  if (plain_health_) plain_health_->Set(serving);
}

absl::StatusOr<int> DdmServer::ReloadTokens() {
  if (options_.tokens_file.empty()) {
    return absl::FailedPreconditionError("no --tokens_file to reload");
  }
  auto t = TokenTable::Load(options_.tokens_file);
  if (!t.ok()) return t.status();
  const int n = t->size();
  const int cancelled = service_->SetTokens(*std::move(t));
  if (cancelled > 0) {
    std::fprintf(stderr, "ddm-server: tokens reloaded: %d open calls of revoked tokens cancelled\n",
                 cancelled);
  }
  return n;
}

void DdmServer::WatchDurability() {
  bool durable = true;
  absl::MutexLock lock(&watch_mu_);
  while (true) {
    auto stop = [this]() ABSL_SHARED_LOCKS_REQUIRED(watch_mu_) { return stop_watch_; };
    if (watch_mu_.AwaitWithTimeout(absl::Condition(&stop),
                                   absl::Seconds(options_.health_period_seconds))) {
      return;
    }
    const int failing = manager_->FailingCheckpoints();
    if ((failing == 0) != durable) {
      durable = failing == 0;
      std::fprintf(stderr, "ddm-server: health %s: %d sessions cannot checkpoint\n",
                   durable ? "SERVING again" : "NOT_SERVING", failing);
      SetServing(durable);
    }
  }
}

void DdmServer::Shutdown() {
  if (shut_down_) return;
  shut_down_ = true;
  {
    absl::MutexLock lock(&watch_mu_);
    stop_watch_ = true;
  }
  if (watch_.joinable()) watch_.join();
  SetServing(false);
  // Workers stop after their iteration and checkpoint; buffers close, so every snapshot stream
  // ends with UNAVAILABLE before the server itself shuts down.
  manager_->Shutdown();
  server_->Shutdown(std::chrono::system_clock::now() +
                    std::chrono::milliseconds(static_cast<int64_t>(options_.drain_seconds * 1000)));
  server_->Wait();
  if (health_server_) {
    health_server_->Shutdown(std::chrono::system_clock::now());
    health_server_->Wait();
  }
}

DdmServer::~DdmServer() {
  Shutdown();
  service_.reset();  // Joins the RPC threads before the manager goes.
  manager_.reset();
}

}  // namespace ddm::server

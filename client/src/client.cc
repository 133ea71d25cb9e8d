// Client: channel setup, uploads, unary calls, snapshot streams, results, health.
#include "ddm/client/client.h"

#include "digest_cache.h"

#include <fcntl.h>
#include <unistd.h>

#include <grpcpp/create_channel.h>
#include <grpcpp/security/credentials.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "ddm/volume/format_check.h"
#include "ddm/volume/volume_io.h"
#include "ddm/wire/grid.h"
#include "ddm/wire/label_runs.h"
#include "ddm/wire/sha256.h"
#include "ddm/wire/status.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace ddm::client {
namespace {

constexpr size_t kChunk = size_t{1} << 20;
// The largest result grid taken from a server, voxels (a server's own cap on volumes).
constexpr double kMaxResultVoxels = 2147483648.0;

// Whether a single-file header names a separate data file (a .mha whose ElementDataFile is not
// LOCAL, a .nrrd with a "data file" field, as the upload check reads them): its bytes alone are
// not the volume, so it is decoded here (with the file it names) and sent as RAW.
bool NamesADataFile(const std::string& path, volume::FileFormat format) {
  volume::FormatLimits limits;
  limits.allow_external_data = true;
  limits.check_data = false;
  limits.max_dim = int64_t{1} << 30;
  limits.max_voxels = int64_t{1} << 62;
  auto info = volume::CheckImageFile(path, format, limits);
  return info.ok() && info->external_data;
}

// The upload format of a file, or UNSPECIFIED when it must be decoded here.
ddm::v1::VolumeFormat FormatOf(const std::string& path) {
  if (absl::EndsWith(path, ".nii") || absl::EndsWith(path, ".nii.gz")) {
    return ddm::v1::VOLUME_FORMAT_NIFTI;
  }
  if (absl::EndsWith(path, ".nrrd")) {
    return NamesADataFile(path, volume::FileFormat::kNrrd) ? ddm::v1::VOLUME_FORMAT_UNSPECIFIED
                                                           : ddm::v1::VOLUME_FORMAT_NRRD;
  }
  if (absl::EndsWith(path, ".mha")) {
    return NamesADataFile(path, volume::FileFormat::kMetaImage) ? ddm::v1::VOLUME_FORMAT_UNSPECIFIED
                                                                : ddm::v1::VOLUME_FORMAT_METAIMAGE;
  }
  return ddm::v1::VOLUME_FORMAT_UNSPECIFIED;
}

}  // namespace

std::string RouteOf(const std::string& id) {
  for (const char* kind : {"-v-", "-s-"}) {
    const size_t at = id.find(kind);
    if (at != std::string::npos && at > 0) return id.substr(0, at);
  }
  return "";
}

absl::StatusOr<std::unique_ptr<Client>> Client::Connect(const ClientOptions& options) {
  std::shared_ptr<grpc::ChannelCredentials> creds;
  if (options.tls || !options.tls_root_certs_file.empty()) {
    grpc::SslCredentialsOptions ssl;
    if (!options.tls_root_certs_file.empty()) {
      std::ifstream in(options.tls_root_certs_file);
      if (!in) {
        return absl::InvalidArgumentError(
            absl::StrCat("--tls_ca ", options.tls_root_certs_file, ": cannot read it"));
      }
      std::stringstream pem;
      pem << in.rdbuf();
      ssl.pem_root_certs = pem.str();
    }
    creds = grpc::SslCredentials(ssl);
    if (!options.token.empty()) {
      creds = grpc::CompositeChannelCredentials(creds, grpc::AccessTokenCredentials(options.token));
    }
  } else {
    creds = grpc::InsecureChannelCredentials();
  }
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options.max_message_mib * 1024 * 1024);
  args.SetMaxSendMessageSize(options.max_message_mib * 1024 * 1024);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, static_cast<int>(options.keepalive_seconds * 1000));
  args.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 20000);
  args.SetInt(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  // Reconnect quickly to a server that is starting or coming back (gRPC's default backoff grows
  // to 26 s and more, and a call made in between fails without a new attempt).
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 250);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 250);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 4000);
  auto channel = grpc::CreateCustomChannel(options.target, creds, args);
  return std::make_unique<Client>(ddm::v1::SegmentationService::NewStub(channel), channel, options);
}

Client::Client(std::unique_ptr<ddm::v1::SegmentationService::StubInterface> stub,
               std::shared_ptr<grpc::Channel> channel, ClientOptions options)
    : stub_(std::move(stub)), channel_(std::move(channel)), options_(std::move(options)) {}

void Client::Prepare(grpc::ClientContext* context, bool unary, const std::string& route) const {
  const std::string& r = route.empty() ? options_.replica : route;
  if (!r.empty()) context->AddMetadata("x-ddm-route", r);
  if (unary) {
    context->set_deadline(
        std::chrono::system_clock::now() +
        std::chrono::milliseconds(static_cast<int64_t>(options_.unary_timeout_seconds * 1000)));
  }
  // On an insecure channel the token travels as plain metadata (call credentials refuse it).
  const bool tls = options_.tls || !options_.tls_root_certs_file.empty();
  if (!tls && !options_.token.empty()) {
    context->AddMetadata("authorization", "Bearer " + options_.token);
  }
}

absl::StatusOr<ddm::v1::Volume> Client::StreamUpload(
    const ddm::v1::UploadHeader& header, const std::string& route,
    const std::function<absl::StatusOr<bool>(std::string*)>& next, std::string* digest) {
  grpc::ClientContext ctx;
  Prepare(&ctx, true, route);
  ddm::v1::Volume volume;
  auto writer = stub_->UploadVolume(&ctx, &volume);
  ddm::v1::UploadVolumeRequest req;
  *req.mutable_header() = header;
  bool ok = writer->Write(req);
  const bool trailer = header.sha256().empty();
  wire::Sha256 hash;
  std::string chunk;
  while (ok) {
    absl::StatusOr<bool> more = next(&chunk);
    if (!more.ok()) {
      ctx.TryCancel();
      (void)writer->Finish();
      return more.status();
    }
    if (!*more) break;
    if (trailer) hash.Update(chunk);
    req.set_chunk(chunk);
    ok = writer->Write(req);
  }
  if (ok && trailer) {
    req.set_sha256(hash.Finish());
    if (digest != nullptr) *digest = req.sha256();
    writer->Write(req);
  }
  writer->WritesDone();
  if (auto s = wire::FromGrpcStatus(writer->Finish()); !s.ok()) return s;
  return volume;
}

absl::StatusOr<ddm::v1::Volume> Client::UploadBytes(ddm::v1::UploadHeader header,
                                                    const std::string& payload,
                                                    const std::string& route) {
  header.set_total_bytes(payload.size());
  header.set_sha256(wire::Sha256::Of(payload));
  size_t at = 0;
  return StreamUpload(header, route, [&](std::string* chunk) -> absl::StatusOr<bool> {
    if (at >= payload.size()) return false;
    chunk->assign(payload, at, kChunk);
    at += chunk->size();
    return true;
  });
}

absl::StatusOr<ddm::v1::Volume> Client::UploadVolume(const volume::Volume& image,
                                                     const std::string& name,
                                                     const std::string& route) {
  ddm::v1::UploadHeader h;
  h.set_format(ddm::v1::VOLUME_FORMAT_RAW);
  *h.mutable_grid() = wire::GridFromFrame(image.frame);
  h.set_pixel_type(ddm::v1::PIXEL_TYPE_FLOAT32);
  h.set_name(name);
  std::string payload(image.voxels.size() * sizeof(float), '\0');
  std::memcpy(payload.data(), image.voxels.data(), payload.size());  // Little-endian host.
  return UploadBytes(std::move(h), payload, route);
}

absl::StatusOr<ddm::v1::Volume> Client::UploadFile(
    const std::string& path, const std::string& route,
    const std::function<void(uint64_t sent, uint64_t total)>& progress) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return absl::NotFoundError(absl::StrCat(path, ": no such file or directory"));
  }
  const std::string name = std::filesystem::path(path).filename().string();
  const ddm::v1::VolumeFormat format = FormatOf(path);
  if (format == ddm::v1::VOLUME_FORMAT_UNSPECIFIED) {
    auto image = volume::ReadVolume(path);
    if (!image.ok()) return image.status();
    return UploadVolume(*image, name, route);
  }
  // Streamed as it is read, hashed as it goes: the SHA-256 follows the payload (no pass over
  // the file before the first byte is sent: 0.1 s for 59 MB). One descriptor throughout: the
  // digest cache's key is that of the bytes read (a rename of the path meanwhile changes
  // nothing).
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot read it (", std::strerror(errno), ")"));
  }
  struct Close {
    int fd;
    ~Close() { ::close(fd); }
  } close_fd{fd};
  const std::optional<internal::FileKey> key = internal::KeyOf(fd, path);
  if (!key) return absl::InvalidArgumentError(absl::StrCat(path, ": not a regular file"));
  const uint64_t size = key->size;
  ddm::v1::UploadHeader h;
  h.set_format(format);
  h.set_name(name);
  h.set_total_bytes(size);
  // The server's complaints about the file name it.
  auto named = [&path](absl::StatusOr<ddm::v1::Volume> v) -> absl::StatusOr<ddm::v1::Volume> {
    if (v.ok() || v.status().code() != absl::StatusCode::kInvalidArgument ||
        absl::StartsWith(v.status().message(), path)) {
      return v;
    }
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", v.status().message()));
  };
  uint64_t sent = 0;
  auto rewind = [&] {
    sent = 0;
    return ::lseek(fd, 0, SEEK_SET) == 0;
  };
  auto read_chunk = [&](std::string* chunk) -> absl::StatusOr<bool> {
    if (sent >= size) return false;
    chunk->resize(std::min<uint64_t>(kChunk, size - sent));
    size_t got = 0;
    while (got < chunk->size()) {
      const ssize_t n = ::read(fd, chunk->data() + got, chunk->size() - got);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": cannot read it (changed while it was sent?)"));
      }
      got += static_cast<size_t>(n);
    }
    sent += chunk->size();
    if (progress) progress(sent, size);
    return true;
  };
  // The file unchanged while it was read: its key after the read is the key before.
  auto unchanged = [&] {
    const std::optional<internal::FileKey> after = internal::KeyOf(fd, path);
    return after && after->size == key->size && after->mtime_ns == key->mtime_ns &&
           after->ctime_ns == key->ctime_ns;
  };
  // An unchanged file uploaded before: its digest first (the server may answer at once).
  const internal::DigestCache cache = internal::DigestCache::Default();
  if (std::optional<std::string> known = cache.Find(*key)) {
    ddm::v1::UploadHeader with = h;
    with.set_sha256(*known);
    absl::StatusOr<ddm::v1::Volume> v = StreamUpload(with, route, read_chunk);
    if (v.ok() || !absl::StrContains(v.status().message(), "header.sha256")) {
      return named(std::move(v));
    }
    // The cache was wrong (or the server predates digests in the header): forget it, and send
    // the file again with its digest after it.
    cache.Erase(*key);
    if (!rewind()) return absl::InvalidArgumentError(absl::StrCat(path, ": cannot read it"));
  }
  std::string digest;
  absl::StatusOr<ddm::v1::Volume> v = StreamUpload(h, route, read_chunk, &digest);
  const int64_t now_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                             std::chrono::system_clock::now().time_since_epoch())
                             .count();
  if (v.ok() && unchanged() && internal::SettledAt(*key, now_ns)) cache.Put(*key, digest);
  if (!v.ok() && v.status().code() == absl::StatusCode::kInvalidArgument &&
      absl::StrContains(v.status().message(), "header.sha256 must be 32 bytes")) {
    // A server from before the digest could follow the payload: hashed first, sent again.
    if (!rewind()) return absl::InvalidArgumentError(absl::StrCat(path, ": cannot read it"));
    std::string bytes, chunk;
    bytes.reserve(size);
    for (absl::StatusOr<bool> more = read_chunk(&chunk); more.ok() && *more;
         more = read_chunk(&chunk)) {
      bytes += chunk;
    }
    if (bytes.size() != size)
      return absl::InvalidArgumentError(absl::StrCat(path, ": cannot read it"));
    return named(UploadBytes(std::move(h), bytes, route));
  }
  return named(std::move(v));
}

absl::StatusOr<ddm::v1::Session> Client::CreateSession(
    const ddm::v1::CreateSessionRequest& request) {
  grpc::ClientContext ctx;
  Prepare(&ctx, true, RouteOf(request.volume_id()));
  ddm::v1::Session s;
  if (auto st = wire::FromGrpcStatus(stub_->CreateSession(&ctx, request, &s)); !st.ok()) return st;
  return s;
}

absl::StatusOr<ddm::v1::Session> Client::GetSession(const std::string& session_id) {
  grpc::ClientContext ctx;
  Prepare(&ctx, true, RouteOf(session_id));
  ddm::v1::GetSessionRequest req;
  req.set_session_id(session_id);
  ddm::v1::Session s;
  if (auto st = wire::FromGrpcStatus(stub_->GetSession(&ctx, req, &s)); !st.ok()) return st;
  return s;
}

absl::StatusOr<std::vector<ddm::v1::Session>> Client::ListSessions() {
  grpc::ClientContext ctx;
  Prepare(&ctx, true);
  ddm::v1::ListSessionsResponse resp;
  if (auto st = wire::FromGrpcStatus(stub_->ListSessions(&ctx, {}, &resp)); !st.ok()) return st;
  return std::vector<ddm::v1::Session>(resp.sessions().begin(), resp.sessions().end());
}

absl::StatusOr<ddm::v1::EditSessionResponse> Client::EditSession(
    const ddm::v1::EditSessionRequest& request) {
  grpc::ClientContext ctx;
  Prepare(&ctx, true, RouteOf(request.session_id()));
  ddm::v1::EditSessionResponse r;
  if (auto st = wire::FromGrpcStatus(stub_->EditSession(&ctx, request, &r)); !st.ok()) return st;
  return r;
}

absl::StatusOr<ddm::v1::Session> Client::CancelSession(const std::string& session_id) {
  grpc::ClientContext ctx;
  Prepare(&ctx, true, RouteOf(session_id));
  ddm::v1::CancelSessionRequest req;
  req.set_session_id(session_id);
  ddm::v1::Session s;
  {
    absl::MutexLock lock(&mu_);
    if (stop_) return absl::CancelledError("stopped");
    cancel_ = &ctx;  // StopStream() ends it too: the caller stopped waiting.
  }
  const grpc::Status status = stub_->CancelSession(&ctx, req, &s);
  {
    absl::MutexLock lock(&mu_);
    cancel_ = nullptr;
  }
  if (auto st = wire::FromGrpcStatus(status); !st.ok()) return st;
  return s;
}

absl::Status Client::DeleteSession(const std::string& session_id) {
  grpc::ClientContext ctx;
  Prepare(&ctx, true, RouteOf(session_id));
  ddm::v1::DeleteSessionRequest req;
  req.set_session_id(session_id);
  ddm::v1::DeleteSessionResponse resp;
  return wire::FromGrpcStatus(stub_->DeleteSession(&ctx, req, &resp));
}

absl::StatusOr<std::vector<ddm::v1::Volume>> Client::ListVolumes() {
  grpc::ClientContext ctx;
  Prepare(&ctx, true);
  ddm::v1::ListVolumesResponse resp;
  if (auto st = wire::FromGrpcStatus(stub_->ListVolumes(&ctx, {}, &resp)); !st.ok()) return st;
  return std::vector<ddm::v1::Volume>(resp.volumes().begin(), resp.volumes().end());
}

absl::Status Client::DeleteVolume(const std::string& volume_id) {
  grpc::ClientContext ctx;
  Prepare(&ctx, true, RouteOf(volume_id));
  ddm::v1::DeleteVolumeRequest req;
  req.set_volume_id(volume_id);
  ddm::v1::DeleteVolumeResponse resp;
  return wire::FromGrpcStatus(stub_->DeleteVolume(&ctx, req, &resp));
}

template <typename Reader>
absl::Status Client::Drain(grpc::ClientContext* context, Reader& reader, const SnapshotFn& fn) {
  {
    absl::MutexLock lock(&mu_);
    stream_ = context;
    if (stop_) context->TryCancel();
  }
  ddm::v1::Snapshot s;
  while (reader->Read(&s)) fn(s);
  const grpc::Status status = reader->Finish();
  absl::MutexLock lock(&mu_);
  stream_ = nullptr;
  return wire::FromGrpcStatus(status);
}

absl::Status Client::Evolve(const std::string& session_id, const ddm::v1::SnapshotOptions& options,
                            const SnapshotFn& on_snapshot) {
  grpc::ClientContext ctx;
  Prepare(&ctx, false, RouteOf(session_id));
  ddm::v1::EvolveRequest req;
  req.set_session_id(session_id);
  *req.mutable_snapshots() = options;
  auto reader = stub_->Evolve(&ctx, req);
  return Drain(&ctx, reader, on_snapshot);
}

absl::Status Client::Watch(const std::string& session_id, int64_t from_iteration,
                           const ddm::v1::SnapshotOptions& options, const SnapshotFn& on_snapshot) {
  grpc::ClientContext ctx;
  Prepare(&ctx, false, RouteOf(session_id));
  ddm::v1::WatchSessionRequest req;
  req.set_session_id(session_id);
  req.set_from_iteration(from_iteration);
  *req.mutable_snapshots() = options;
  auto reader = stub_->WatchSession(&ctx, req);
  return Drain(&ctx, reader, on_snapshot);
}

void Client::StopStream() {
  absl::MutexLock lock(&mu_);
  stop_ = true;
  if (stream_ != nullptr) stream_->TryCancel();
  if (cancel_ != nullptr) cancel_->TryCancel();
}

void Client::EndStream() {
  absl::MutexLock lock(&mu_);
  if (stream_ != nullptr) stream_->TryCancel();
}

absl::StatusOr<Result> Client::GetResult(const std::string& session_id) {
  grpc::ClientContext ctx;
  Prepare(&ctx, true, RouteOf(session_id));
  ddm::v1::GetResultRequest req;
  req.set_session_id(session_id);
  req.set_accept_runs(true);
  auto reader = stub_->GetResult(&ctx, req);
  Result r;
  ddm::v1::LabelImageHeader header;
  std::string payload;
  ddm::v1::ResultChunk chunk;
  while (reader->Read(&chunk)) {
    if (chunk.has_snapshot()) r.snapshot = std::move(*chunk.mutable_snapshot());
    if (chunk.has_labels_header()) header = chunk.labels_header();
    if (chunk.part_case() == ddm::v1::ResultChunk::kLabelsChunk) payload += chunk.labels_chunk();
  }
  if (auto st = wire::FromGrpcStatus(reader->Finish()); !st.ok()) return st;
  if (payload.size() != header.total_bytes() || wire::Sha256::Of(payload) != header.sha256()) {
    return absl::DataLossError("the result's label image does not match its size or SHA-256");
  }
  auto frame = wire::FrameFromGrid(header.grid(), "labels_header.grid");
  if (!frame.ok()) {
    return absl::DataLossError(
        absl::StrCat("the server sent a bad grid: ", frame.status().message()));
  }
  const size_t bytes = header.pixel_type() == ddm::v1::PIXEL_TYPE_UINT8    ? 1
                       : header.pixel_type() == ddm::v1::PIXEL_TYPE_UINT16 ? 2
                       : header.pixel_type() == ddm::v1::PIXEL_TYPE_INT32  ? 4
                                                                           : 0;
  if (bytes == 0) {
    return absl::DataLossError("the result's label image has an unexpected pixel type");
  }
  // No grid larger than a server may make (2^31 voxels), whatever its runs claim.
  const std::array<int, 3>& n = frame->size;
  if (static_cast<double>(n[0]) * n[1] * n[2] > kMaxResultVoxels) {
    return absl::DataLossError("the result's label image has a grid of more than 2^31 voxels");
  }
  r.labels.frame = *frame;
  if (header.encoding() == ddm::v1::LABEL_ENCODING_RUNS) {
    if (auto st = wire::DecodeLabelRuns(payload, static_cast<int>(bytes), frame->num_voxels(),
                                        &r.labels.voxels);
        !st.ok()) {
      return absl::DataLossError(absl::StrCat("the result's label image: ", st.message()));
    }
    return r;
  }
  if (header.encoding() != ddm::v1::LABEL_ENCODING_RAW ||
      payload.size() != frame->num_voxels() * bytes) {
    return absl::DataLossError("the result's label image has an unexpected encoding or size");
  }
  r.labels.voxels.resize(frame->num_voxels());
  for (size_t i = 0; i < r.labels.voxels.size(); ++i) {
    uint32_t v = 0;
    std::memcpy(&v, payload.data() + i * bytes, bytes);
    r.labels.voxels[i] = static_cast<int32_t>(v);
  }
  return r;
}

absl::StatusOr<bool> Client::Healthy() {
  if (channel_ == nullptr) return absl::FailedPreconditionError("no channel");
  auto health = grpc::health::v1::Health::NewStub(channel_);
  grpc::ClientContext ctx;
  Prepare(&ctx, true);
  grpc::health::v1::HealthCheckResponse resp;
  if (auto st = wire::FromGrpcStatus(health->Check(&ctx, {}, &resp)); !st.ok()) return st;
  return resp.status() == grpc::health::v1::HealthCheckResponse::SERVING;
}

absl::Status Client::WaitForServer(double budget_seconds,
                                   const std::function<void(const std::string&)>& say) {
  if (!std::isfinite(budget_seconds) || budget_seconds < 0) budget_seconds = 0;
  const auto t0 = std::chrono::steady_clock::now();
  double pause = 0.25;
  for (int attempt = 1;; ++attempt) {
    auto healthy = Healthy();
    if (healthy.ok() && *healthy) return absl::OkStatus();
    if (!healthy.ok() && !absl::IsUnavailable(healthy.status())) return absl::OkStatus();
    const double waited =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    // NOT_SERVING: starting (recovering sessions), or a session cannot checkpoint. Past the
    // budget the call goes ahead and says which.
    if (waited + pause > budget_seconds) return healthy.ok() ? absl::OkStatus() : healthy.status();
    if (say) {
      const std::string why = healthy.ok()
                                  ? "not serving yet: starting, or a session cannot checkpoint"
                                  : std::string(healthy.status().message());
      say(absl::StrFormat("ddm: waiting for the server at %s (%s); attempt %d, %.0f s of %.0f s",
                          options_.target, why, attempt, waited, budget_seconds));
    }
    absl::SleepFor(absl::Seconds(pause));
    pause = std::min(pause * 2, 4.0);
  }
}

}  // namespace ddm::client

// The gRPC service: reactors for uploads, snapshot streams and results; unary calls.
#include "service.h"

#include <cstring>
#include <limits>
#include <vector>

#include "absl/strings/str_cat.h"
#include "ddm/wire/grid.h"
#include "ddm/wire/label_runs.h"
#include "ddm/wire/sha256.h"
#include "ddm/wire/status.h"
#include "proto_convert.h"

namespace ddm::server {
namespace {

using ddm::v1::Snapshot;

// A stream that fails before it starts.
template <typename T>
class FailedWriter final : public grpc::ServerWriteReactor<T> {
 public:
  explicit FailedWriter(const absl::Status& status) { this->Finish(wire::ToGrpcStatus(status)); }
  void OnDone() override { delete this; }
};

// ---------------------------------------------------------------------------------------------
// UploadVolume: header, then chunks to a temp file; commit (decode, store) on the executor.

// A chunk at least this large counts as upload activity for the idle watchdog, bytes.
constexpr size_t kMinActiveChunkBytes = 64 << 10;

class UploadReactor final : public grpc::ServerReadReactor<ddm::v1::UploadVolumeRequest> {
 public:
  UploadReactor(grpc::CallbackServerContext* context, SessionManager* manager, std::string owner,
                Executor* executor, ddm::v1::Volume* response,
                std::unique_ptr<CallLimits::Slot> slot)
      : context_(context),
        manager_(manager),
        owner_(std::move(owner)),
        executor_(executor),
        response_(response),
        slot_(std::move(slot)) {
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    // Activity is the header or a real chunk: empty or tiny chunks trickled in would otherwise
    // hold an upload slot and its storage reservation for ever. (Only the last chunk of an
    // upload may be small, and the end of the stream follows it.)
    if (ok && (request_.part_case() != ddm::v1::UploadVolumeRequest::kChunk ||
               request_.chunk().size() >= kMinActiveChunkBytes)) {
      slot_->Touch();
    }
    if (!ok) {
      if (context_->IsCancelled()) return FinishOnce(absl::CancelledError("upload cancelled"));
      if (upload_ == nullptr) {
        return FinishOnce(absl::InvalidArgumentError("header: the upload stream was empty"));
      }
      slot_->StopIdleWatch();
      executor_->Submit([this] {
        auto volume = upload_->Commit();
        if (volume.ok()) *response_ = *volume;
        FinishOnce(volume.status());
      });
      return;
    }
    absl::Status status;
    if (upload_ == nullptr) {
      if (request_.part_case() != ddm::v1::UploadVolumeRequest::kHeader) {
        status = absl::InvalidArgumentError("header: the first message must be the header");
      } else {
        // Bytes the owner stored before (the header's digest): answered now, the rest of the
        // stream unread, no storage reserved (an owner at the cap may upload them again).
        if (auto same = manager_->volumes().FindSame(owner_, request_.header(),
                                                     request_.header().sha256())) {
          *response_ = *same;
          return FinishOnce(absl::OkStatus());
        }
        auto up = manager_->volumes().BeginUpload(owner_, request_.header());
        if (up.ok()) {
          upload_ = *std::move(up);
        } else {
          status = up.status();
        }
      }
    } else if (request_.part_case() == ddm::v1::UploadVolumeRequest::kChunk) {
      status = upload_->Append(request_.chunk());
    } else if (request_.part_case() == ddm::v1::UploadVolumeRequest::kSha256) {
      status = upload_->SetTrailer(request_.sha256());
    } else {
      status = absl::InvalidArgumentError("chunk: only the first message may be a header");
    }
    if (!status.ok()) return FinishOnce(status);
    StartRead(&request_);
  }

  void OnDone() override {
    upload_.reset();  // Removes the temp file unless it was committed.
    slot_.reset();    // Before the context goes: the idle watchdog may cancel it until then.
    delete this;
  }

 private:
  void FinishOnce(const absl::Status& status) {
    {
      absl::MutexLock lock(&mu_);
      if (finished_) return;
      finished_ = true;
    }
    // A failed upload's temp file, and the upload's place under the caps, go before the client
    // hears of the end (a client's next upload must find the place free).
    if (!status.ok()) upload_.reset();
    slot_.reset();
    Finish(wire::ToGrpcStatus(status));
  }

  grpc::CallbackServerContext* context_;
  SessionManager* manager_;
  const std::string owner_;
  Executor* executor_;
  ddm::v1::Volume* response_;
  ddm::v1::UploadVolumeRequest request_;
  std::unique_ptr<Upload> upload_;
  std::unique_ptr<CallLimits::Slot> slot_;
  absl::Mutex mu_;
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
};

// ---------------------------------------------------------------------------------------------
// Evolve / WatchSession: pulls the session's latest snapshot whenever it can write; at most one
// write in flight, so a slow client only ever makes it skip iterations.
class SnapshotStream final : public grpc::ServerWriteReactor<Snapshot> {
 public:
  static SnapshotStream* Start(std::shared_ptr<Session> session, int64_t from,
                               ddm::v1::SnapshotOptions options,
                               std::unique_ptr<CallLimits::Slot> slot) {
    auto stream = std::shared_ptr<SnapshotStream>(
        new SnapshotStream(std::move(session), from, std::move(options), std::move(slot)));
    stream->self_ = stream;
    std::weak_ptr<SnapshotStream> weak = stream;
    const uint64_t handle = stream->session_->buffer().Subscribe(
        [weak](const std::shared_ptr<const SnapshotEntry>& latest, bool closed) {
          if (auto s = weak.lock()) s->OnWake(latest, closed);
        },
        stream->options_.topology());
    bool done;
    {
      absl::MutexLock lock(&stream->mu_);
      stream->handle_ = handle;
      done = stream->done_;
    }
    if (done) stream->session_->buffer().Unsubscribe(handle);
    return stream.get();
  }

  void OnWriteDone(bool ok) override {
    Action a;
    {
      absl::MutexLock lock(&mu_);
      writing_ = false;
      if (!ok || cancelled_) {
        a = FinishLocked(absl::CancelledError("the client went away"));
      } else if (sent_final_) {
        a = FinishLocked(absl::OkStatus());
      } else {
        a = NextLocked();
      }
    }
    Run(a);
  }

  void OnCancel() override {
    Action a;
    {
      absl::MutexLock lock(&mu_);
      cancelled_ = true;
      if (!writing_) a = FinishLocked(absl::CancelledError("cancelled by the client"));
    }
    Run(a);
  }

  void OnDone() override {
    uint64_t handle;
    std::shared_ptr<SnapshotStream> keep;
    {
      absl::MutexLock lock(&mu_);
      done_ = true;
      handle = handle_;
      keep = std::move(self_);
    }
    if (handle != 0) session_->buffer().Unsubscribe(handle);
    // `keep` may hold the last reference: the reactor goes with it, after OnDone.
  }

 private:
  struct Action {
    enum Kind { kNone, kWrite, kFinish } kind = kNone;
    grpc::Status status;
    std::unique_ptr<CallLimits::Slot> slot;  // Released just before Finish.
  };

  SnapshotStream(std::shared_ptr<Session> session, int64_t from, ddm::v1::SnapshotOptions options,
                 std::unique_ptr<CallLimits::Slot> slot)
      : session_(std::move(session)),
        from_(from),
        options_(std::move(options)),
        slot_(std::move(slot)) {}

  void OnWake(const std::shared_ptr<const SnapshotEntry>& latest, bool closed) {
    Action a;
    {
      absl::MutexLock lock(&mu_);
      if (latest) pending_ = latest;
      closed_ |= closed;
      if (!writing_) a = NextLocked();
    }
    Run(a);
  }

  Action FinishLocked(const absl::Status& status) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (finished_) return {};
    finished_ = true;
    return {Action::kFinish, wire::ToGrpcStatus(status), std::move(slot_)};
  }

  // What to do next when no write is in flight.
  Action NextLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (finished_ || cancelled_) return {};
    const std::shared_ptr<const SnapshotEntry> e = pending_;
    if (e && e->final && !sent_final_) return WriteLocked(*e);
    if (closed_) {
      // Deleted: there is nothing to re-attach to. Otherwise the server is going down.
      if (session_->deleted()) {
        return FinishLocked(
            absl::NotFoundError(absl::StrCat("session ", session_->id(), " was deleted")));
      }
      return FinishLocked(absl::UnavailableError(
          "the server is shutting down; re-attach with WatchSession when it is back"));
    }
    if (!e || e->final) return {};
    const int64_t it = e->iteration();
    // An edit (a new revision), a pause and the end of one show at once, between two
    // iterations.
    const bool paused_or_not =
        e->state != last_state_ &&
        (e->state == ddm::v1::SESSION_STATE_PAUSED || last_state_ == ddm::v1::SESSION_STATE_PAUSED);
    const bool news = last_sent_ >= 0 && (e->revision != last_revision_ || paused_or_not);
    if (!news && (it <= last_sent_ || it < from_)) return {};
    if (!news && options_.every() > 1 && it % options_.every() != 0) return {};
    return WriteLocked(*e);
  }

  Action WriteLocked(const SnapshotEntry& e) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    const int64_t skipped =
        last_sent_ < 0 ? 0 : std::max<int64_t>(0, e.iteration() - last_sent_ - 1);
    SnapshotEntryToProto(e, session_->id(), session_->replica_id(), options_, skipped, &message_);
    last_sent_ = e.iteration();
    last_revision_ = e.revision;
    last_state_ = e.state;
    sent_final_ = e.final;
    writing_ = true;
    return {Action::kWrite, {}};
  }

  void Run(Action& a) {
    if (a.kind == Action::kWrite) StartWrite(&message_);
    if (a.kind == Action::kFinish) {
      a.slot.reset();  // The stream's place under the caps is free before the client hears.
      Finish(a.status);
    }
  }

  const std::shared_ptr<Session> session_;
  const int64_t from_;
  const ddm::v1::SnapshotOptions options_;
  std::unique_ptr<CallLimits::Slot> slot_ ABSL_GUARDED_BY(mu_);  // Released at Finish.
  absl::Mutex mu_;
  std::shared_ptr<SnapshotStream> self_ ABSL_GUARDED_BY(mu_);
  uint64_t handle_ ABSL_GUARDED_BY(mu_) = 0;
  std::shared_ptr<const SnapshotEntry> pending_ ABSL_GUARDED_BY(mu_);
  Snapshot message_;  // The message in flight (written only when no write is).
  int64_t last_sent_ ABSL_GUARDED_BY(mu_) = -1;
  int64_t last_revision_ ABSL_GUARDED_BY(mu_) = 0;  // Of the snapshot last sent.
  ddm::v1::SessionState last_state_ ABSL_GUARDED_BY(mu_) = ddm::v1::SESSION_STATE_UNSPECIFIED;
  bool writing_ ABSL_GUARDED_BY(mu_) = false;
  bool sent_final_ ABSL_GUARDED_BY(mu_) = false;
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  bool cancelled_ ABSL_GUARDED_BY(mu_) = false;
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
  bool done_ ABSL_GUARDED_BY(mu_) = false;
};

// ---------------------------------------------------------------------------------------------
// GetResult: messages prepared on the executor, then written one after the other.
class ResultStream final : public grpc::ServerWriteReactor<ddm::v1::ResultChunk> {
 public:
  ResultStream(SessionManager* manager, Executor* executor, std::string owner,
               ddm::v1::GetResultRequest request) {
    executor->Submit([this, manager, owner = std::move(owner), request = std::move(request)] {
      absl::Status status = Prepare(manager, owner, request);
      if (!status.ok()) return Finish(wire::ToGrpcStatus(status));
      Next();
    });
  }
  void OnWriteDone(bool ok) override {
    if (!ok) return Finish(grpc::Status(grpc::StatusCode::CANCELLED, "the client went away"));
    Next();
  }
  void OnDone() override { delete this; }

 private:
  absl::Status Prepare(SessionManager* manager, const std::string& owner,
                       const ddm::v1::GetResultRequest& request) {
    auto result = manager->Result(owner, request.session_id(), !request.skip_labels());
    if (!result.ok()) return result.status();
    if (!request.skip_mesh() && result->snapshot) {
      SnapshotEntryToProto(*result->snapshot, request.session_id(), manager->options().replica_id,
                           {}, 0, chunks_.emplace_back().mutable_snapshot());
    }
    if (!request.skip_labels()) {
      const volume::LabelImage& l = result->labels;
      int32_t max_label = 0;
      for (const int32_t v : l.voxels) max_label = std::max(max_label, v);
      const size_t bytes = max_label < 256 ? 1 : max_label < 65536 ? 2 : 4;
      // Runs when the client takes them and they are smaller (nearly always: a hundredth).
      std::optional<std::string> runs;
      if (request.accept_runs()) {
        runs = wire::EncodeLabelRuns(l.voxels, static_cast<int>(bytes), l.voxels.size() * bytes);
      }
      std::string payload;
      const bool as_runs = runs.has_value();
      if (as_runs) {
        payload = *std::move(runs);
      } else {
        payload.assign(l.voxels.size() * bytes, '\0');
        for (size_t i = 0; i < l.voxels.size(); ++i) {
          const uint32_t v = static_cast<uint32_t>(l.voxels[i]);
          std::memcpy(&payload[i * bytes], &v, bytes);  // Little-endian: the low bytes.
        }
      }
      ddm::v1::LabelImageHeader* h = chunks_.emplace_back().mutable_labels_header();
      h->set_encoding(as_runs ? ddm::v1::LABEL_ENCODING_RUNS : ddm::v1::LABEL_ENCODING_RAW);
      *h->mutable_grid() = wire::GridFromFrame(l.frame);
      h->set_pixel_type(bytes == 1   ? ddm::v1::PIXEL_TYPE_UINT8
                        : bytes == 2 ? ddm::v1::PIXEL_TYPE_UINT16
                                     : ddm::v1::PIXEL_TYPE_INT32);
      h->set_total_bytes(payload.size());
      h->set_sha256(wire::Sha256::Of(payload));
      for (size_t at = 0; at < payload.size(); at += VolumeStore::kMaxChunkBytes) {
        chunks_.emplace_back().set_labels_chunk(payload.substr(at, VolumeStore::kMaxChunkBytes));
      }
    }
    return absl::OkStatus();
  }
  void Next() {
    if (next_ == chunks_.size()) return Finish(grpc::Status::OK);
    StartWrite(&chunks_[next_++]);
  }

  std::vector<ddm::v1::ResultChunk> chunks_;
  size_t next_ = 0;
};

}  // namespace

SegmentationServiceImpl::SegmentationServiceImpl(TokenTable tokens, int executor_threads,
                                                 CallLimitOptions call_limits)
    : tokens_(std::make_shared<const TokenTable>(std::move(tokens))),
      executor_(executor_threads),
      call_limits_(call_limits) {}

int SegmentationServiceImpl::SetTokens(TokenTable tokens) {
  auto table = std::make_shared<const TokenTable>(std::move(tokens));
  {
    absl::MutexLock lock(&tokens_mu_);
    tokens_ = table;
  }
  if (!table->enabled()) return 0;
  // Calls already open for an owner the new table no longer has are cancelled: a revoked token
  // must not finish its upload or keep watching.
  return call_limits_.CancelOwners(
      [&](const std::string& owner) { return table->HasOwner(owner); });
}

SegmentationServiceImpl::~SegmentationServiceImpl() = default;

absl::StatusOr<std::string> SegmentationServiceImpl::Owner(
    grpc::CallbackServerContext* context) const {
  if (manager_.load() == nullptr) {
    return absl::UnavailableError("the server is starting (recovering sessions); retry");
  }
  std::shared_ptr<const TokenTable> tokens;
  {
    absl::MutexLock lock(&tokens_mu_);
    tokens = tokens_;
  }
  return tokens->Authenticate(*context);
}

grpc::ServerReadReactor<ddm::v1::UploadVolumeRequest>* SegmentationServiceImpl::UploadVolume(
    grpc::CallbackServerContext* context, ddm::v1::Volume* response) {
  class Failed final : public grpc::ServerReadReactor<ddm::v1::UploadVolumeRequest> {
   public:
    explicit Failed(const absl::Status& s) { Finish(wire::ToGrpcStatus(s)); }
    void OnDone() override { delete this; }
  };
  auto owner = Owner(context);
  if (!owner.ok()) return new Failed(owner.status());
  auto slot = call_limits_.AcquireUpload(*owner, context);
  if (!slot.ok()) return new Failed(slot.status());
  return new UploadReactor(context, manager_.load(), *owner, &executor_, response,
                           *std::move(slot));
}

grpc::ServerUnaryReactor* SegmentationServiceImpl::Unary(
    grpc::CallbackServerContext* context, bool slow,
    std::function<absl::Status(SessionManager&, const std::string&)> work, Executor* executor) {
  auto* reactor = context->DefaultReactor();
  auto owner = Owner(context);
  if (!owner.ok()) {
    reactor->Finish(wire::ToGrpcStatus(owner.status()));
    return reactor;
  }
  SessionManager* m = manager_.load();
  if (!slow) {
    reactor->Finish(wire::ToGrpcStatus(work(*m, *owner)));
  } else {
    (executor != nullptr ? executor : &executor_)
        ->Submit([reactor, m, owner = *owner, work = std::move(work)] {
          reactor->Finish(wire::ToGrpcStatus(work(*m, owner)));
        });
  }
  return reactor;
}

grpc::ServerUnaryReactor* SegmentationServiceImpl::ListVolumes(
    grpc::CallbackServerContext* context, const ddm::v1::ListVolumesRequest*,
    ddm::v1::ListVolumesResponse* response) {
  return Unary(context, false, [response](SessionManager& m, const std::string& owner) {
    for (auto& v : m.volumes().List(owner)) *response->add_volumes() = std::move(v);
    response->set_replica_id(m.options().replica_id);
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* SegmentationServiceImpl::DeleteVolume(
    grpc::CallbackServerContext* context, const ddm::v1::DeleteVolumeRequest* request,
    ddm::v1::DeleteVolumeResponse*) {
  return Unary(context, true,
               [id = request->volume_id()](SessionManager& m, const std::string& owner) {
                 return m.DeleteVolume(owner, id);
               });
}

grpc::ServerUnaryReactor* SegmentationServiceImpl::CreateSession(
    grpc::CallbackServerContext* context, const ddm::v1::CreateSessionRequest* request,
    ddm::v1::Session* response) {
  // Building the model (smoothing, seeding, the first triangulation) is slow; it stops when the
  // call ends first (the client cancelled, its deadline passed, the server drains).
  return Unary(
      context, true, [context, request, response](SessionManager& m, const std::string& owner) {
        auto spec = SpecFromRequest(*request, m.options().limits);
        if (!spec.ok()) return spec.status();
        auto session =
            m.Create(owner, *std::move(spec), [context] { return context->IsCancelled(); });
        if (session.ok()) *response = *std::move(session);
        return session.status();
      });
}

grpc::ServerWriteReactor<Snapshot>* SegmentationServiceImpl::Stream(
    grpc::CallbackServerContext* context, const std::string& session_id, bool start,
    int64_t from_iteration, const ddm::v1::SnapshotOptions& options) {
  auto owner = Owner(context);
  if (!owner.ok()) return new FailedWriter<Snapshot>(owner.status());
  if (!std::isfinite(options.decimation_cell()) || options.decimation_cell() < 0) {
    return new FailedWriter<Snapshot>(
        absl::InvalidArgumentError("snapshots.decimation_cell must be >= 0 mm"));
  }
  SessionManager* m = manager_.load();
  if (start) {
    auto started = m->Start(*owner, session_id);
    if (!started.ok()) return new FailedWriter<Snapshot>(started.status());
  }
  auto session = m->Find(*owner, session_id);
  if (!session.ok()) return new FailedWriter<Snapshot>(session.status());
  auto slot = call_limits_.AcquireStream(*owner, session_id, context);
  if (!slot.ok()) return new FailedWriter<Snapshot>(slot.status());
  return SnapshotStream::Start(*std::move(session), from_iteration, options, *std::move(slot));
}

grpc::ServerWriteReactor<Snapshot>* SegmentationServiceImpl::Evolve(
    grpc::CallbackServerContext* context, const ddm::v1::EvolveRequest* request) {
  return Stream(context, request->session_id(), true, 0, request->snapshots());
}

grpc::ServerWriteReactor<Snapshot>* SegmentationServiceImpl::WatchSession(
    grpc::CallbackServerContext* context, const ddm::v1::WatchSessionRequest* request) {
  return Stream(context, request->session_id(), false, request->from_iteration(),
                request->snapshots());
}

grpc::ServerUnaryReactor* SegmentationServiceImpl::GetSession(
    grpc::CallbackServerContext* context, const ddm::v1::GetSessionRequest* request,
    ddm::v1::Session* response) {
  return Unary(context, false, [request, response](SessionManager& m, const std::string& owner) {
    auto session = m.Find(owner, request->session_id());
    if (session.ok()) *response = (*session)->Info();
    return session.status();
  });
}

grpc::ServerUnaryReactor* SegmentationServiceImpl::ListSessions(
    grpc::CallbackServerContext* context, const ddm::v1::ListSessionsRequest*,
    ddm::v1::ListSessionsResponse* response) {
  return Unary(context, false, [response](SessionManager& m, const std::string& owner) {
    for (auto& s : m.List(owner)) *response->add_sessions() = std::move(s);
    response->set_replica_id(m.options().replica_id);
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* SegmentationServiceImpl::CancelSession(
    grpc::CallbackServerContext* context, const ddm::v1::CancelSessionRequest* request,
    ddm::v1::Session* response) {
  // Waits for the session's current iteration to end.
  return Unary(context, true, [request, response](SessionManager& m, const std::string& owner) {
    auto session = m.Cancel(owner, request->session_id());
    if (session.ok()) *response = *std::move(session);
    return session.status();
  });
}

grpc::ServerUnaryReactor* SegmentationServiceImpl::DeleteSession(
    grpc::CallbackServerContext* context, const ddm::v1::DeleteSessionRequest* request,
    ddm::v1::DeleteSessionResponse*) {
  return Unary(context, true,
               [id = request->session_id()](SessionManager& m, const std::string& owner) {
                 return m.Delete(owner, id);
               });
}

grpc::ServerUnaryReactor* SegmentationServiceImpl::EditSession(
    grpc::CallbackServerContext* context, const ddm::v1::EditSessionRequest* request,
    ddm::v1::EditSessionResponse* response) {
  // Waits for the session's current iteration to end, and may rebuild its model; nothing is
  // applied once the call has ended (cancelled, past its deadline).
  return Unary(
      context, true,
      [context, request, response](SessionManager& m, const std::string& owner) {
        auto r = m.Edit(owner, *request, [context] { return context->IsCancelled(); });
        if (r.ok()) *response = *std::move(r);
        return r.status();
      },
      &edit_executor_);
}

grpc::ServerWriteReactor<ddm::v1::ResultChunk>* SegmentationServiceImpl::GetResult(
    grpc::CallbackServerContext* context, const ddm::v1::GetResultRequest* request) {
  auto owner = Owner(context);
  if (!owner.ok()) return new FailedWriter<ddm::v1::ResultChunk>(owner.status());
  return new ResultStream(manager_.load(), &executor_, *owner, *request);
}

}  // namespace ddm::server

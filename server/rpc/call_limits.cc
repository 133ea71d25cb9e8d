// Call caps and the idle-upload watchdog.
#include "call_limits.h"

#include <algorithm>

#include "absl/strings/str_cat.h"

namespace ddm::server {
namespace {
constexpr int kUpload = 0, kStream = 1;
}  // namespace

CallLimits::Slot::Slot(CallLimits* limits, int kind, std::string owner, std::string session,
                       grpc::CallbackServerContext* context)
    : limits_(limits),
      kind_(kind),
      owner_(std::move(owner)),
      session_(std::move(session)),
      context_(context) {}

CallLimits::Slot::~Slot() { limits_->Release(*this); }

void CallLimits::Slot::Touch() {
  absl::MutexLock lock(&limits_->mu_);
  auto it = limits_->active_uploads_.find(this);
  if (it != limits_->active_uploads_.end()) it->second = absl::Now();
}

void CallLimits::Slot::StopIdleWatch() {
  absl::MutexLock lock(&limits_->mu_);
  auto it = limits_->active_uploads_.find(this);
  if (it != limits_->active_uploads_.end()) it->second = absl::InfiniteFuture();
}

CallLimits::CallLimits(CallLimitOptions options) : options_(options) {
  watchdog_ = std::thread([this] { WatchdogLoop(); });
}

CallLimits::~CallLimits() {
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
  }
  watchdog_.join();
}

absl::StatusOr<std::unique_ptr<CallLimits::Slot>> CallLimits::AcquireUpload(
    const std::string& owner, grpc::CallbackServerContext* context) {
  absl::MutexLock lock(&mu_);
  if (uploads_ >= options_.max_uploads) {
    return absl::ResourceExhaustedError(absl::StrCat("the server has its maximum of ",
                                                     options_.max_uploads,
                                                     " uploads in progress (max_uploads)"));
  }
  int& mine = uploads_by_owner_[owner];
  if (mine >= options_.max_uploads_per_owner) {
    return absl::ResourceExhaustedError(
        absl::StrCat("this token has its maximum of ", options_.max_uploads_per_owner,
                     " uploads in progress (max_uploads_per_owner)"));
  }
  ++uploads_;
  ++mine;
  auto slot = std::unique_ptr<Slot>(new Slot(this, kUpload, owner, "", context));
  active_uploads_[slot.get()] = absl::Now();
  return slot;
}

absl::StatusOr<std::unique_ptr<CallLimits::Slot>> CallLimits::AcquireStream(
    const std::string& owner, const std::string& session_id, grpc::CallbackServerContext* context) {
  absl::MutexLock lock(&mu_);
  if (streams_ >= options_.max_streams) {
    return absl::ResourceExhaustedError(absl::StrCat("the server has its maximum of ",
                                                     options_.max_streams,
                                                     " open snapshot streams (max_streams)"));
  }
  int& mine = streams_by_owner_[owner];
  if (mine >= options_.max_streams_per_owner) {
    return absl::ResourceExhaustedError(
        absl::StrCat("this token has its maximum of ", options_.max_streams_per_owner,
                     " open snapshot streams (max_streams_per_owner)"));
  }
  int& of_session = streams_by_session_[session_id];
  if (of_session >= options_.max_streams_per_session) {
    return absl::ResourceExhaustedError(
        absl::StrCat("the session has its maximum of ", options_.max_streams_per_session,
                     " open snapshot streams (max_streams_per_session)"));
  }
  ++streams_;
  ++mine;
  ++of_session;
  auto slot = std::unique_ptr<Slot>(new Slot(this, kStream, owner, session_id, context));
  active_streams_[slot.get()] = true;
  return slot;
}

int CallLimits::CancelOwners(const std::function<bool(const std::string& owner)>& keep) {
  absl::MutexLock lock(&mu_);
  int n = 0;
  // A slot is released (under mu_) before its call's reactor goes: each context is alive here.
  for (const auto* calls : {&active_uploads_}) {
    for (const auto& [slot, last] : *calls) {
      if (slot->context_ != nullptr && !keep(slot->owner_)) {
        slot->context_->TryCancel();
        ++n;
      }
    }
  }
  for (const auto& [slot, unused] : active_streams_) {
    if (slot->context_ != nullptr && !keep(slot->owner_)) {
      slot->context_->TryCancel();
      ++n;
    }
  }
  return n;
}

void CallLimits::Release(const Slot& slot) {
  absl::MutexLock lock(&mu_);
  auto drop = [](std::map<std::string, int>& m, const std::string& key) {
    if (--m[key] <= 0) m.erase(key);
  };
  if (slot.kind_ == kUpload) {
    --uploads_;
    drop(uploads_by_owner_, slot.owner_);
    active_uploads_.erase(&slot);
  } else {
    --streams_;
    drop(streams_by_owner_, slot.owner_);
    drop(streams_by_session_, slot.session_);
    active_streams_.erase(&slot);
  }
}

void CallLimits::WatchdogLoop() {
  const absl::Duration idle = absl::Seconds(options_.upload_idle_seconds);
  const absl::Duration period = std::clamp(idle / 4, absl::Milliseconds(50), absl::Seconds(5));
  absl::MutexLock lock(&mu_);
  while (true) {
    auto stop = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) { return stopping_; };
    if (mu_.AwaitWithTimeout(absl::Condition(&stop), period)) return;
    const absl::Time now = absl::Now();
    for (auto& [slot, last] : active_uploads_) {
      // Cancelling is thread-safe and quick; the upload's reactor then cleans up (its slot is
      // released before the reactor goes, under mu_, so `slot` is alive here).
      if (now - last > idle && slot->context_ != nullptr) {
        slot->context_->TryCancel();
        last = absl::InfiniteFuture();  // Once.
      }
    }
  }
}

}  // namespace ddm::server

// Caps on concurrent calls that hold server resources while they last: uploads (a temp file,
// a reservation) and snapshot streams (a subscription, conversions), in all and per owner (and
// streams per session); and a watchdog that cancels uploads that stopped sending.
#ifndef DDM_SERVER_RPC_CALL_LIMITS_H_
#define DDM_SERVER_RPC_CALL_LIMITS_H_

#include <grpcpp/server_context.h>

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"

namespace ddm::server {

struct CallLimitOptions {
  // Uploads in progress, in all and per owner.
  int max_uploads = 16;
  int max_uploads_per_owner = 4;
  // Open snapshot streams (Evolve, WatchSession), in all, per owner and per session.
  int max_streams = 256;
  int max_streams_per_owner = 32;
  int max_streams_per_session = 8;
  // An upload that receives nothing for this long is cancelled, s.
  double upload_idle_seconds = 60;
};

class CallLimits {
 public:
  // A held place; releases it when destroyed.
  class Slot {
   public:
    ~Slot();
    Slot(const Slot&) = delete;
    Slot& operator=(const Slot&) = delete;
    // Uploads: marks activity (the idle watchdog counts from the last one) ...
    void Touch();
    // ... until every byte is in: the commit (decoding) is not idleness.
    void StopIdleWatch();

   private:
    friend class CallLimits;
    Slot(CallLimits* limits, int kind, std::string owner, std::string session,
         grpc::CallbackServerContext* context);
    CallLimits* limits_;
    const int kind_;
    const std::string owner_, session_;
    grpc::CallbackServerContext* const context_;
  };

  explicit CallLimits(CallLimitOptions options);
  ~CallLimits();

  // RESOURCE_EXHAUSTED naming the cap when it is reached. The context of an upload is
  // cancelled by the watchdog when the upload stays idle; the slot must be released (destroyed)
  // before the call's reactor goes.
  absl::StatusOr<std::unique_ptr<Slot>> AcquireUpload(const std::string& owner,
                                                      grpc::CallbackServerContext* context);
  absl::StatusOr<std::unique_ptr<Slot>> AcquireStream(const std::string& owner,
                                                      const std::string& session_id,
                                                      grpc::CallbackServerContext* context);
  // Cancels the open uploads and streams of every owner for which `keep` is false (a tokens
  // reload that revoked them). Returns how many calls were cancelled.
  int CancelOwners(const std::function<bool(const std::string& owner)>& keep);

 private:
  void Release(const Slot& slot);
  void WatchdogLoop();

  const CallLimitOptions options_;
  absl::Mutex mu_;
  int uploads_ ABSL_GUARDED_BY(mu_) = 0;
  int streams_ ABSL_GUARDED_BY(mu_) = 0;
  std::map<std::string, int> uploads_by_owner_ ABSL_GUARDED_BY(mu_);
  std::map<std::string, int> streams_by_owner_ ABSL_GUARDED_BY(mu_);
  std::map<std::string, int> streams_by_session_ ABSL_GUARDED_BY(mu_);
  std::map<const Slot*, absl::Time> active_uploads_ ABSL_GUARDED_BY(mu_);  // Last activity.
  std::map<const Slot*, bool> active_streams_ ABSL_GUARDED_BY(mu_);
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::thread watchdog_;
};

}  // namespace ddm::server

#endif  // DDM_SERVER_RPC_CALL_LIMITS_H_

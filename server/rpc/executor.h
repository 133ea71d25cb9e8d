// A small thread pool for RPC work too slow for the gRPC reactor threads (decoding uploads,
// building models, rasterising results).
#ifndef DDM_SERVER_RPC_EXECUTOR_H_
#define DDM_SERVER_RPC_EXECUTOR_H_

#include <deque>
#include <functional>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

namespace ddm::server {

class Executor {
 public:
  explicit Executor(int threads);
  // Runs the queued tasks, then joins.
  ~Executor();
  void Submit(std::function<void()> task);

 private:
  void Loop();
  absl::Mutex mu_;
  std::deque<std::function<void()>> tasks_ ABSL_GUARDED_BY(mu_);
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<std::thread> threads_;
};

}  // namespace ddm::server

#endif  // DDM_SERVER_RPC_EXECUTOR_H_

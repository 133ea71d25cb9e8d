// How a caller stops long engine work from outside (a client that went away, a server that
// shuts down): a predicate the work polls between its stages and every few thousand points or
// cells. Work that sees it return true ends early with absl::CancelledError.
#ifndef DDM_ENGINE_INTERRUPT_H_
#define DDM_ENGINE_INTERRUPT_H_

#include <functional>

#include "absl/status/status.h"

namespace ddm::engine {

// Empty: never stop. Called from the working thread only; it must be cheap (an atomic load).
using ShouldStop = std::function<bool()>;

inline bool StopNow(const ShouldStop& stop) { return stop && stop(); }

// What stopped work returns.
inline absl::Status ConstructionStopped() {
  return absl::CancelledError("model construction stopped");
}

}  // namespace ddm::engine

#endif  // DDM_ENGINE_INTERRUPT_H_

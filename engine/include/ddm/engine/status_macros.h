// Status-propagation macros shared by every ddm module.
// Abseil 20220623 (Debian 12) ships no status macros, so they are written once here.
#ifndef DDM_ENGINE_STATUS_MACROS_H_
#define DDM_ENGINE_STATUS_MACROS_H_

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define DDM_STATUS_CONCAT_INNER_(a, b) a##b
#define DDM_STATUS_CONCAT_(a, b) DDM_STATUS_CONCAT_INNER_(a, b)

// Returns from the current function with the status of `expr` when it is not OK.
#define DDM_RETURN_IF_ERROR(expr)              \
  do {                                         \
    ::absl::Status ddm_status_ = (expr);       \
    if (!ddm_status_.ok()) return ddm_status_; \
  } while (false)

// `DDM_ASSIGN_OR_RETURN(auto x, F());` assigns the value of a StatusOr or returns its error.
#define DDM_ASSIGN_OR_RETURN(lhs, expr) \
  DDM_ASSIGN_OR_RETURN_IMPL_(DDM_STATUS_CONCAT_(ddm_statusor_, __LINE__), lhs, expr)
#define DDM_ASSIGN_OR_RETURN_IMPL_(statusor, lhs, expr) \
  auto statusor = (expr);                               \
  if (!statusor.ok()) return statusor.status();         \
  lhs = std::move(statusor).value()

#endif  // DDM_ENGINE_STATUS_MACROS_H_

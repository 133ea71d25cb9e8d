// Words for the wire's enums and a JSON string literal, as the client's outputs print them
// (summary.json, the live viewer's events): one place, so that both say the same.
#ifndef DDM_CLIENT_NAMES_H_
#define DDM_CLIENT_NAMES_H_

#include <string>

#include "ddm/v1/segmentation.pb.h"

namespace ddm::client {

// "created", "queued", "running", "paused", "finished", "cancelled", "failed" ("unknown").
const char* SessionStateWord(ddm::v1::SessionState s);
// "running", "converged", "max_iterations", "max_vertices", "max_time" ("unknown").
const char* StopReasonWord(ddm::v1::StopReason r);
// `s` as a JSON string literal, by protobuf's JSON printer (every escape JSON needs: quotes,
// backslashes, control characters); bytes that are not UTF-8 (which it refuses) are escaped as
// code points U+0080..U+00FF.
std::string JsonString(const std::string& s);

}  // namespace ddm::client

#endif  // DDM_CLIENT_NAMES_H_

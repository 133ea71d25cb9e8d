// Words for the wire's enums and JSON string literals (names.h).
#include "ddm/client/names.h"

#include <google/protobuf/struct.pb.h>
#include <google/protobuf/util/json_util.h>

#include "absl/strings/str_format.h"

namespace ddm::client {

std::string JsonString(const std::string& s) {
  google::protobuf::Value v;
  v.set_string_value(s);
  std::string out;
  if (google::protobuf::util::MessageToJsonString(v, &out).ok()) return out;
  out = "\"";
  for (const char c : s) {
    const auto u = static_cast<unsigned char>(c);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (u < 0x20 || u >= 0x80) {
      out += absl::StrFormat("\\u%04x", u);
    } else {
      out += c;
    }
  }
  return out + "\"";
}

const char* SessionStateWord(ddm::v1::SessionState s) {
  switch (s) {
    case ddm::v1::SESSION_STATE_CREATED:
      return "created";
    case ddm::v1::SESSION_STATE_QUEUED:
      return "queued";
    case ddm::v1::SESSION_STATE_RUNNING:
      return "running";
    case ddm::v1::SESSION_STATE_PAUSED:
      return "paused";
    case ddm::v1::SESSION_STATE_FINISHED:
      return "finished";
    case ddm::v1::SESSION_STATE_CANCELLED:
      return "cancelled";
    case ddm::v1::SESSION_STATE_FAILED:
      return "failed";
    default:
      return "unknown";
  }
}

const char* StopReasonWord(ddm::v1::StopReason r) {
  switch (r) {
    case ddm::v1::STOP_REASON_RUNNING:
      return "running";
    case ddm::v1::STOP_REASON_CONVERGED:
      return "converged";
    case ddm::v1::STOP_REASON_MAX_ITERATIONS:
      return "max_iterations";
    case ddm::v1::STOP_REASON_MAX_VERTICES:
      return "max_vertices";
    case ddm::v1::STOP_REASON_MAX_TIME:
      return "max_time";
    default:
      return "unknown";
  }
}

}  // namespace ddm::client

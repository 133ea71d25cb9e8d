// Client-side helpers for the service tests: channels with raised message limits, uploads in
// chunks, stream draining, and TLS material made by the test itself (openssl).
#ifndef DDM_TESTS_SERVER_GRPC_TEST_UTIL_H_
#define DDM_TESTS_SERVER_GRPC_TEST_UTIL_H_

#include <grpcpp/grpcpp.h>

#include <cstdlib>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "ddm/v1/segmentation.grpc.pb.h"
#include "files.h"
#include "server_test_util.h"

namespace ddm::server::testing {

inline constexpr int kMaxMessageBytes = 256 * 1024 * 1024;

inline grpc::ChannelArguments ChannelArgs() {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(kMaxMessageBytes);
  args.SetMaxSendMessageSize(kMaxMessageBytes);
  return args;
}

inline std::unique_ptr<ddm::v1::SegmentationService::Stub> InsecureStub(int port) {
  auto channel = grpc::CreateCustomChannel(absl::StrCat("127.0.0.1:", port),
                                           grpc::InsecureChannelCredentials(), ChannelArgs());
  return ddm::v1::SegmentationService::NewStub(channel);
}

struct UploadResult {
  grpc::Status status;
  ddm::v1::Volume volume;
};

// Streams the header and the payload in chunks of `chunk` bytes; `prepare` (optional) sets the
// call's deadline or metadata.
inline UploadResult UploadPayload(ddm::v1::SegmentationService::StubInterface& stub,
                                  const ddm::v1::UploadHeader& header, const std::string& payload,
                                  size_t chunk = size_t{1} << 20,
                                  const std::function<void(grpc::ClientContext*)>& prepare = {}) {
  grpc::ClientContext ctx;
  if (prepare) prepare(&ctx);
  UploadResult r;
  auto writer = stub.UploadVolume(&ctx, &r.volume);
  ddm::v1::UploadVolumeRequest req;
  *req.mutable_header() = header;
  bool ok = writer->Write(req);
  for (size_t at = 0; ok && at < payload.size(); at += chunk) {
    req.set_chunk(payload.substr(at, chunk));
    ok = writer->Write(req);
  }
  writer->WritesDone();
  r.status = writer->Finish();
  return r;
}

inline UploadResult UploadRaw(ddm::v1::SegmentationService::StubInterface& stub,
                              const volume::Volume& v) {
  const std::string payload = Int16Payload(v);
  return UploadPayload(stub, RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, payload), payload);
}

// Reads a snapshot stream to its end.
struct StreamResult {
  grpc::Status status;
  std::vector<ddm::v1::Snapshot> snapshots;
};

template <typename Reader>
StreamResult Drain(Reader& reader) {
  StreamResult r;
  ddm::v1::Snapshot s;
  while (reader->Read(&s)) r.snapshots.push_back(s);
  r.status = reader->Finish();
  return r;
}

// A session's GetResult read to its end: its snapshot (unless skip_mesh), the label image's
// header and voxel bytes.
struct ResultParts {
  grpc::Status status;
  ddm::v1::Snapshot snapshot;
  ddm::v1::LabelImageHeader header;
  std::string labels;
};
inline ResultParts FetchResult(ddm::v1::SegmentationService::StubInterface& stub,
                               const std::string& session_id, bool skip_mesh = false,
                               bool accept_runs = false) {
  grpc::ClientContext ctx;
  ddm::v1::GetResultRequest req;
  req.set_session_id(session_id);
  req.set_skip_mesh(skip_mesh);
  req.set_accept_runs(accept_runs);
  auto reader = stub.GetResult(&ctx, req);
  ResultParts r;
  ddm::v1::ResultChunk chunk;
  while (reader->Read(&chunk)) {
    if (chunk.has_snapshot()) r.snapshot = chunk.snapshot();
    if (chunk.has_labels_header()) r.header = chunk.labels_header();
    if (chunk.part_case() == ddm::v1::ResultChunk::kLabelsChunk) r.labels += chunk.labels_chunk();
  }
  r.status = reader->Finish();
  return r;
}

// A self-signed certificate for 127.0.0.1/localhost, made with the openssl command.
struct TestCertificate {
  std::string cert_file, key_file, cert_pem;
};

inline TestCertificate MakeCertificate(const std::string& dir) {
  TestCertificate c;
  c.cert_file = dir + "/cert.pem";
  c.key_file = dir + "/key.pem";
  const std::string cmd = absl::StrCat(
      "openssl req -x509 -newkey rsa:2048 -nodes -days 2 -subj /CN=localhost "
      "-addext subjectAltName=DNS:localhost,IP:127.0.0.1 -keyout ",
      c.key_file, " -out ", c.cert_file, " >/dev/null 2>&1");
  if (std::system(cmd.c_str()) == 0) {
    auto pem = ReadFile(c.cert_file);
    if (pem.ok()) c.cert_pem = *pem;
  }
  return c;
}

}  // namespace ddm::server::testing

#endif  // DDM_TESTS_SERVER_GRPC_TEST_UTIL_H_

// ddm::client over an injected stub (gMock): deadlines on unary calls, results checked against
// their SHA-256, statuses passed through.
#include "ddm/client/client.h"

#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/test/mock_stream.h>

#include <cstdio>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"

#include "ddm/v1/segmentation_mock.grpc.pb.h"
#include "ddm/wire/sha256.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace ddm::client {
namespace {

using ::testing::_;
using ::testing::DoAll;
using ::testing::Return;
using ::testing::SetArgPointee;

std::vector<ddm::v1::ResultChunk> LabelChunks(
    const std::string& payload, const std::string& sha,
    ddm::v1::LabelEncoding encoding = ddm::v1::LABEL_ENCODING_RAW) {
  ddm::v1::ResultChunk header;
  auto* h = header.mutable_labels_header();
  for (int a = 0; a < 3; ++a) {
    h->mutable_grid()->add_size(2);
    h->mutable_grid()->add_spacing(1);
    h->mutable_grid()->add_origin(0);
  }
  for (double d : {1, 0, 0, 0, 1, 0, 0, 0, 1}) h->mutable_grid()->add_direction(d);
  h->set_pixel_type(ddm::v1::PIXEL_TYPE_UINT8);
  h->set_total_bytes(payload.size());
  h->set_sha256(sha);
  h->set_encoding(encoding);
  ddm::v1::ResultChunk data;
  data.set_labels_chunk(payload);
  return {header, data};
}

// A GetResult reader that yields `chunks` and then `status`.
grpc::testing::MockClientReader<ddm::v1::ResultChunk>* Reader(
    const std::vector<ddm::v1::ResultChunk>& chunks, grpc::Status status) {
  auto* reader = new grpc::testing::MockClientReader<ddm::v1::ResultChunk>();
  auto& reads = EXPECT_CALL(*reader, Read(_));
  for (const auto& c : chunks) reads.WillOnce(DoAll(SetArgPointee<0>(c), Return(true)));
  reads.WillOnce(Return(false));
  EXPECT_CALL(*reader, Finish()).WillOnce(Return(status));
  return reader;
}

// A file is streamed with its digest last; a server from before that (it wants the digest in
// the header) gets the upload again, hashed first.
TEST(ClientTest, AnOlderServerGetsTheDigestInTheHeader) {
  const std::string path = ::testing::TempDir() + "/ddm_client_test_upload.nii";
  const std::string bytes(3 << 19, 'v');  // 1.5 MiB: two chunks.
  {
    FILE* f = std::fopen(path.c_str(), "wb");
    ASSERT_NE(f, nullptr);
    ASSERT_EQ(std::fwrite(bytes.data(), 1, bytes.size(), f), bytes.size());
    std::fclose(f);
  }
  std::vector<ddm::v1::UploadVolumeRequest> first, second;
  auto writer = [](std::vector<ddm::v1::UploadVolumeRequest>* seen, grpc::Status status) {
    auto* w = new grpc::testing::MockClientWriter<ddm::v1::UploadVolumeRequest>();
    EXPECT_CALL(*w, Write(_, _))
        .WillRepeatedly([seen](const ddm::v1::UploadVolumeRequest& r, grpc::WriteOptions) {
          seen->push_back(r);
          return true;
        });
    EXPECT_CALL(*w, WritesDone()).WillOnce(Return(true));
    EXPECT_CALL(*w, Finish()).WillOnce(Return(status));
    return w;
  };
  auto stub = std::make_unique<ddm::v1::MockSegmentationServiceStub>();
  EXPECT_CALL(*stub, UploadVolumeRaw(_, _))
      .WillOnce(Return(writer(&first, grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                                   "header.sha256 must be 32 bytes (got 0)"))))
      .WillOnce(Return(writer(&second, grpc::Status::OK)));
  Client client(std::move(stub), nullptr, {});
  auto v = client.UploadFile(path);
  ASSERT_TRUE(v.ok()) << v.status();
  const std::string digest = wire::Sha256::Of(bytes);
  // First: the header without a digest, two chunks, the digest last.
  ASSERT_EQ(first.size(), 4u);
  EXPECT_TRUE(first[0].header().sha256().empty());
  EXPECT_EQ(first[0].header().total_bytes(), bytes.size());
  EXPECT_EQ(first[1].chunk().size() + first[2].chunk().size(), bytes.size());
  EXPECT_EQ(first[3].sha256(), digest);
  // Again: the digest in the header, no trailer.
  ASSERT_EQ(second.size(), 3u);
  EXPECT_EQ(second[0].header().sha256(), digest);
  EXPECT_EQ(second[2].part_case(), ddm::v1::UploadVolumeRequest::kChunk);
  std::remove(path.c_str());
}

TEST(ClientTest, ResultLabelsAreCheckedAgainstTheirDigest) {
  const std::string payload = {0, 1, 1, 0, 2, 0, 0, 1};
  {
    auto stub = std::make_unique<ddm::v1::MockSegmentationServiceStub>();
    EXPECT_CALL(*stub, GetResultRaw(_, _))
        .WillOnce(
            Return(Reader(LabelChunks(payload, wire::Sha256::Of(payload)), grpc::Status::OK)));
    Client client(std::move(stub), nullptr, {});
    auto r = client.GetResult("s");
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->labels.frame.size, (std::array<int, 3>{2, 2, 2}));
    EXPECT_EQ(r->labels.voxels, (std::vector<int32_t>{0, 1, 1, 0, 2, 0, 0, 1}));
  }
  // Run-length encoded (the client asks for runs): the same voxels; runs that do not add up
  // to the grid are refused like a bad digest.
  for (const auto& [runs, ok] :
       {std::pair{std::string("\x01\0\0\0\0\x02\0\0\0\x01\x01\0\0\0\0\x01\0\0\0\x02"
                              "\x02\0\0\0\0\x01\0\0\0\x01",
                              30),
                  true},
        std::pair{std::string("\x09\0\0\0\0", 5), false}}) {
    auto stub = std::make_unique<ddm::v1::MockSegmentationServiceStub>();
    EXPECT_CALL(*stub, GetResultRaw(_, _))
        .WillOnce(
            Return(Reader(LabelChunks(runs, wire::Sha256::Of(runs), ddm::v1::LABEL_ENCODING_RUNS),
                          grpc::Status::OK)));
    Client client(std::move(stub), nullptr, {});
    auto r = client.GetResult("s");
    if (ok) {
      ASSERT_TRUE(r.ok()) << r.status();
      EXPECT_EQ(r->labels.voxels, (std::vector<int32_t>{0, 1, 1, 0, 2, 0, 0, 1}));
    } else {
      EXPECT_EQ(r.status().code(), absl::StatusCode::kDataLoss) << r.status();
    }
  }
  {
    // A grid past any server's (2^31 voxels) with a few bytes of runs: refused, nothing allocated.
    auto chunks = LabelChunks(std::string("\xff\xff\xff\xff\x01", 5),
                              wire::Sha256::Of(std::string("\xff\xff\xff\xff\x01", 5)),
                              ddm::v1::LABEL_ENCODING_RUNS);
    auto* grid = chunks[0].mutable_labels_header()->mutable_grid();
    for (int a = 0; a < 3; ++a) grid->set_size(a, 1 << 14);
    auto stub = std::make_unique<ddm::v1::MockSegmentationServiceStub>();
    EXPECT_CALL(*stub, GetResultRaw(_, _)).WillOnce(Return(Reader(chunks, grpc::Status::OK)));
    Client client(std::move(stub), nullptr, {});
    auto r = client.GetResult("s");
    EXPECT_EQ(r.status().code(), absl::StatusCode::kDataLoss);
    EXPECT_THAT(std::string(r.status().message()), ::testing::HasSubstr("2^31 voxels"));
  }
  {
    auto stub = std::make_unique<ddm::v1::MockSegmentationServiceStub>();
    EXPECT_CALL(*stub, GetResultRaw(_, _))
        .WillOnce(
            Return(Reader(LabelChunks(payload, wire::Sha256::Of("other")), grpc::Status::OK)));
    Client client(std::move(stub), nullptr, {});
    EXPECT_EQ(client.GetResult("s").status().code(), absl::StatusCode::kDataLoss);
  }
  {
    auto stub = std::make_unique<ddm::v1::MockSegmentationServiceStub>();
    EXPECT_CALL(*stub, GetResultRaw(_, _))
        .WillOnce(
            Return(Reader({}, grpc::Status(grpc::StatusCode::NOT_FOUND, "session s not found"))));
    Client client(std::move(stub), nullptr, {});
    const absl::Status st = client.GetResult("s").status();
    EXPECT_EQ(st.code(), absl::StatusCode::kNotFound);
    EXPECT_EQ(st.message(), "session s not found");
  }
}

TEST(ClientTest, UnaryCallsHaveTheConfiguredDeadline) {
  auto stub = std::make_unique<ddm::v1::MockSegmentationServiceStub>();
  std::chrono::system_clock::time_point deadline;
  EXPECT_CALL(*stub, GetSession(_, _, _))
      .WillOnce([&](grpc::ClientContext* ctx, const ddm::v1::GetSessionRequest& req,
                    ddm::v1::Session* out) {
        deadline = ctx->deadline();
        out->set_session_id(req.session_id());
        return grpc::Status::OK;
      });
  ClientOptions o;
  o.unary_timeout_seconds = 7;
  Client client(std::move(stub), nullptr, o);
  const auto before = std::chrono::system_clock::now();
  auto s = client.GetSession("abc");
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->session_id(), "abc");
  const double seconds = std::chrono::duration<double>(deadline - before).count();
  EXPECT_GT(seconds, 6.5);
  EXPECT_LT(seconds, 7.5);
}

// A real gRPC server whose health answers NOT_SERVING (as ddm-server's does while it recovers
// its sessions) for a second, then SERVING: WaitForServer waits for SERVING, and with a budget
// shorter than the start it gives up with OK (the calls then say what is wrong).
TEST(ClientTest, WaitForServerWaitsWhileTheServerIsStarting) {
  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  ddm::v1::SegmentationService::CallbackService unimplemented;  // Health needs a service.
  builder.RegisterService(&unimplemented);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  ASSERT_NE(server, nullptr);
  ASSERT_GT(port, 0);
  server->GetHealthCheckService()->SetServingStatus(false);
  ClientOptions o;
  o.target = absl::StrCat("127.0.0.1:", port);
  auto client = Client::Connect(o);
  ASSERT_TRUE(client.ok()) << client.status();
  auto healthy = (*client)->Healthy();
  ASSERT_TRUE(healthy.ok()) << healthy.status();
  EXPECT_FALSE(*healthy);
  // A budget shorter than the start: OK after about the budget, still not serving.
  int heard = 0;
  const absl::Time t0 = absl::Now();
  EXPECT_TRUE((*client)->WaitForServer(0.6, [&](const std::string&) { ++heard; }).ok());
  EXPECT_GE(absl::Now() - t0, absl::Seconds(0.25));
  EXPECT_GE(heard, 1);
  std::thread start([&server] {
    absl::SleepFor(absl::Seconds(1));
    server->GetHealthCheckService()->SetServingStatus(true);
  });
  std::string last;
  EXPECT_TRUE((*client)->WaitForServer(60, [&](const std::string& s) { last = s; }).ok());
  start.join();
  healthy = (*client)->Healthy();
  ASSERT_TRUE(healthy.ok());
  EXPECT_TRUE(*healthy);
  EXPECT_NE(last.find("not serving yet"), std::string::npos) << last;
  server->Shutdown();
}

}  // namespace
}  // namespace ddm::client

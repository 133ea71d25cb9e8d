// ddm::client over an injected stub (gMock): deadlines on unary calls, results checked against
// their SHA-256, statuses passed through.
#include "ddm/client/client.h"

#include <grpcpp/test/mock_stream.h>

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

std::vector<ddm::v1::ResultChunk> LabelChunks(const std::string& payload, const std::string& sha) {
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

}  // namespace
}  // namespace ddm::client

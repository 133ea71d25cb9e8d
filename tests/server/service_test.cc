// The gRPC service against a real server on a real port (in-process DdmServer on port 0, real
// channels): uploads, errors by status code, streaming, slow and vanished clients, cancel,
// results, limits, concurrency, big snapshots, TLS with bearer tokens.
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <thread>

#include "ddm/engine/metrics.h"
#include "ddm/volume/volume_io.h"
#include "ddm/wire/grid.h"
#include "ddm/wire/label_runs.h"
#include "gmock/gmock.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpc_test_util.h"
#include "gtest/gtest.h"
#include "server.h"

namespace ddm::server {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
using namespace ::ddm::server::testing;  // NOLINT

class ServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::ddm::server::testing::FreshTestDir("ddm_service_");
    options_.listen = "127.0.0.1:0";
    options_.manager.data_dir = (dir_ / "data").string();
    options_.manager.workers = 2;
    options_.manager.decoder.binary = DDM_DECODE_BINARY;
  }
  void TearDown() override {
    server_.reset();
    std::filesystem::remove_all(dir_);
  }
  void StartServer() {
    auto s = DdmServer::Start(options_);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    stub_ = InsecureStub(server_->port());
  }
  // Creates a session on a fresh sphere phantom of size n; returns its id.
  std::string NewSession(int n, ddm::v1::CreateSessionRequest* request_out = nullptr,
                         const std::function<void(ddm::v1::CreateSessionRequest*)>& edit = {}) {
    auto up = UploadRaw(*stub_, SpherePhantom(n).image);
    EXPECT_TRUE(up.status.ok()) << up.status.error_message();
    auto req = SeedRequest(up.volume.volume_id(), n / 2 + 1, n / 2 - 2, n / 2, n / 10.0);
    if (edit) edit(&req);
    if (request_out) *request_out = req;
    grpc::ClientContext ctx;
    ddm::v1::Session s;
    const grpc::Status st = stub_->CreateSession(&ctx, req, &s);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return s.session_id();
  }
  ddm::v1::Session Get(const std::string& id, ddm::v1::SegmentationService::Stub* stub = nullptr) {
    grpc::ClientContext ctx;
    ddm::v1::GetSessionRequest req;
    req.set_session_id(id);
    ddm::v1::Session s;
    const grpc::Status st = (stub != nullptr ? stub : stub_.get())->GetSession(&ctx, req, &s);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return s;
  }
  StreamResult Evolve(const std::string& id, uint32_t every = 0) {
    grpc::ClientContext ctx;
    ddm::v1::EvolveRequest req;
    req.set_session_id(id);
    req.mutable_snapshots()->set_every(every);
    auto reader = stub_->Evolve(&ctx, req);
    return Drain(reader);
  }

  std::filesystem::path dir_;
  ServerOptions options_;
  std::unique_ptr<DdmServer> server_;
  // Starts the server with TLS (a fresh self-signed certificate) and `tokens` as its tokens
  // file; TlsStub(token) then talks to it with that bearer token (none when empty).
  void StartWithTlsAndTokens(const std::string& tokens) {
    cert_ = MakeCertificate(dir_.string());
    ASSERT_FALSE(cert_.cert_pem.empty()) << "openssl could not make a test certificate";
    tokens_file_ = (dir_ / "tokens").string();
    ASSERT_TRUE(AtomicWriteFile(tokens_file_, tokens).ok());
    options_.tls_cert_file = cert_.cert_file;
    options_.tls_key_file = cert_.key_file;
    options_.tokens_file = tokens_file_;
    StartServer();
  }
  std::unique_ptr<ddm::v1::SegmentationService::Stub> TlsStub(const std::string& token) {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = cert_.cert_pem;
    auto creds = grpc::SslCredentials(ssl);
    if (!token.empty()) {
      creds = grpc::CompositeChannelCredentials(creds, grpc::AccessTokenCredentials(token));
    }
    return ddm::v1::SegmentationService::NewStub(grpc::CreateCustomChannel(
        absl::StrCat("localhost:", server_->port()), creds, ChannelArgs()));
  }
  // An upload that has sent its header and holds its place (under a per-owner cap of 1): until
  // the server has it, other uploads of the same token succeed (counted in `extra`); then the
  // next one is refused, with `refused` its status. On a loaded machine one of those uploads
  // can reach the server first and take the place, and the held call is refused itself: then,
  // after a while with no refusal, the held call is finished and opened again.
  struct OpenUpload {
    grpc::ClientContext ctx;
    ddm::v1::Volume volume;
    std::unique_ptr<grpc::ClientWriter<ddm::v1::UploadVolumeRequest>> writer;
    ddm::v1::UploadVolumeRequest header;
    int extra = 0;
    grpc::Status refused;
  };
  std::unique_ptr<OpenUpload> OpenAndHoldUpload(ddm::v1::SegmentationService::Stub& stub,
                                                const volume::Volume& v) {
    const std::string payload = Int16Payload(v);
    int extra = 0;
    const absl::Time end = absl::Now() + absl::Seconds(60);
    while (true) {
      auto u = std::make_unique<OpenUpload>();
      u->writer = stub.UploadVolume(&u->ctx, &u->volume);
      *u->header.mutable_header() = RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, payload);
      EXPECT_TRUE(u->writer->Write(u->header));
      for (int i = 0; i < 50 && absl::Now() < end; ++i) {
        // Other bytes each time: the same ones would be answered from the store (uploads are
        // content-addressed), without a place.
        volume::Volume probe = v;
        probe.voxels[0] = static_cast<float>(1000 + extra + i);
        u->refused = UploadRaw(stub, probe).status;
        if (!u->refused.ok()) break;
        ++extra;
        absl::SleepFor(absl::Milliseconds(20));
      }
      u->extra = extra;
      if (!u->refused.ok() || absl::Now() >= end) return u;
      u->writer->WritesDone();
      u->writer->Finish().IgnoreError();  // Refused, or a header without its payload.
    }
  }
  TestCertificate cert_;
  std::string tokens_file_;
  // The server's health as a client sees it.
  grpc::health::v1::HealthCheckResponse::ServingStatus Health() {
    auto health = grpc::health::v1::Health::NewStub(grpc::CreateChannel(
        absl::StrCat("127.0.0.1:", server_->port()), grpc::InsecureChannelCredentials()));
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    grpc::health::v1::HealthCheckResponse resp;
    if (!health->Check(&ctx, {}, &resp).ok()) return grpc::health::v1::HealthCheckResponse::UNKNOWN;
    return resp.status();
  }
  std::unique_ptr<ddm::v1::SegmentationService::Stub> stub_;
};

// Slow to converge: zero tolerances, a cap.
void NeverConverges(ddm::v1::CreateSessionRequest* r, int max_iterations) {
  auto* c = r->mutable_parameters()->mutable_convergence();
  c->set_displacement_tolerance(0);
  c->set_volume_tolerance(0);
  c->set_max_iterations(max_iterations);
}

TEST_F(ServiceTest, HealthIsServing) {
  StartServer();
  auto channel = grpc::CreateChannel(absl::StrCat("127.0.0.1:", server_->port()),
                                     grpc::InsecureChannelCredentials());
  auto health = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext ctx;
  grpc::health::v1::HealthCheckRequest req;
  grpc::health::v1::HealthCheckResponse resp;
  ASSERT_TRUE(health->Check(&ctx, req, &resp).ok());
  EXPECT_EQ(resp.status(), grpc::health::v1::HealthCheckResponse::SERVING);
}

TEST_F(ServiceTest, PlaintextHealthPortAnswersWithoutTokensAndServesNothingElse) {
  const std::string tokens = (dir_ / "tokens").string();
  ASSERT_TRUE(AtomicWriteFile(tokens, "secret-token-0123456789 alice\n").ok());
  options_.tokens_file = tokens;
  options_.health_listen = "127.0.0.1:0";
  StartServer();
  ASSERT_GT(server_->health_port(), 0);
  auto channel = grpc::CreateChannel(absl::StrCat("127.0.0.1:", server_->health_port()),
                                     grpc::InsecureChannelCredentials());
  grpc::ClientContext ctx;
  grpc::health::v1::HealthCheckResponse r;
  ASSERT_TRUE(grpc::health::v1::Health::NewStub(channel)->Check(&ctx, {}, &r).ok());
  EXPECT_EQ(r.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  grpc::ClientContext ctx2;
  ddm::v1::ListSessionsResponse list;
  EXPECT_EQ(
      ddm::v1::SegmentationService::NewStub(channel)->ListSessions(&ctx2, {}, &list).error_code(),
      grpc::StatusCode::UNIMPLEMENTED);
  // The main port still wants a token.
  grpc::ClientContext ctx3;
  EXPECT_EQ(stub_->ListSessions(&ctx3, {}, &list).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  // Server reflection is on the main port only: the health port lists nothing.
  auto reflection = [](const std::shared_ptr<grpc::Channel>& ch) {
    grpc::GenericStub generic(ch);
    grpc::ClientContext c;
    c.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    grpc::CompletionQueue cq;
    auto call = generic.PrepareCall(
        &c, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", &cq);
    call->StartCall(reinterpret_cast<void*>(1));
    void* tag;
    bool ok;
    cq.Next(&tag, &ok);
    call->WritesDone(reinterpret_cast<void*>(2));
    cq.Next(&tag, &ok);
    grpc::Status st;
    call->Finish(&st, reinterpret_cast<void*>(3));
    while (cq.Next(&tag, &ok) && tag != reinterpret_cast<void*>(3)) {
    }
    return st.error_code();
  };
  EXPECT_EQ(reflection(channel), grpc::StatusCode::UNIMPLEMENTED);
  EXPECT_NE(reflection(grpc::CreateChannel(absl::StrCat("127.0.0.1:", server_->port()),
                                           grpc::InsecureChannelCredentials())),
            grpc::StatusCode::UNIMPLEMENTED);
}

TEST_F(ServiceTest, HealthTurnsNotServingWhileDraining) {
  options_.drain_seconds = 0.5;  // The open Watch stream is ended by the drain deadline.
  StartServer();
  auto health = grpc::health::v1::Health::NewStub(grpc::CreateChannel(
      absl::StrCat("127.0.0.1:", server_->port()), grpc::InsecureChannelCredentials()));
  grpc::ClientContext ctx;
  auto watch = health->Watch(&ctx, {});
  grpc::health::v1::HealthCheckResponse r;
  ASSERT_TRUE(watch->Read(&r));
  EXPECT_EQ(r.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  std::thread stop([&] { server_->Shutdown(); });
  std::vector<int> seen;
  while (watch->Read(&r)) seen.push_back(r.status());
  stop.join();
  EXPECT_THAT(seen, ::testing::Contains(grpc::health::v1::HealthCheckResponse::NOT_SERVING));
}

TEST_F(ServiceTest, UploadsRawAndNiftiLargerThanFourMiB) {
  StartServer();
  // RAW int16, 168³ (9.5 MB), sent in 1 MiB chunks.
  volume::PhantomOptions o;
  o.frame.size = {168, 160, 176};
  o.frame.spacing = {0.8, 0.9, 1.1};
  const volume::Phantom big = volume::SpherePhantom(o);
  const std::string payload = Int16Payload(big.image);
  ASSERT_GT(payload.size(), 4u << 20);
  auto raw = UploadPayload(*stub_, RawHeader(big.image.frame, ddm::v1::PIXEL_TYPE_INT16, payload),
                           payload);
  ASSERT_TRUE(raw.status.ok()) << raw.status.error_message();
  EXPECT_EQ(raw.volume.grid().size(2), 176);
  EXPECT_DOUBLE_EQ(raw.volume.grid().spacing(1), 0.9);
  EXPECT_EQ(raw.volume.uploaded_bytes(), payload.size());
  EXPECT_NEAR(raw.volume.max_intensity(), 180 + 4 * 15, 60);  // Ball 180 plus noise.

  // NIfTI (.nii.gz) of an oblique, anisotropic volume: the frame survives.
  volume::PhantomOptions p;
  p.frame.size = {120, 110, 100};
  p.frame.spacing = {1.0, 1.0, 2.5};
  p.frame.origin = {-40, 12.5, 7};
  const double c = std::cos(0.4), s = std::sin(0.4);
  p.frame.direction = {c, 0, s, 0, 1, 0, -s, 0, c};
  const volume::Phantom oblique = volume::SpherePhantom(p);
  const std::string file = (dir_ / "oblique.nii").string();  // Uncompressed: > 4 MiB.
  ASSERT_TRUE(volume::WriteVolume(file, oblique.image).ok());
  auto bytes = ReadFile(file);
  ASSERT_TRUE(bytes.ok());
  ASSERT_GT(bytes->size(), 4u << 20);
  ddm::v1::UploadHeader h;
  h.set_format(ddm::v1::VOLUME_FORMAT_NIFTI);
  h.set_total_bytes(bytes->size());
  h.set_sha256(wire::Sha256::Of(*bytes));
  auto nii = UploadPayload(*stub_, h, *bytes);
  ASSERT_TRUE(nii.status.ok()) << nii.status.error_message();
  auto frame = ::ddm::wire::FrameFromGrid(nii.volume.grid(), "grid");
  ASSERT_TRUE(frame.ok());
  EXPECT_EQ(frame->size, p.frame.size);
  for (int a = 0; a < 3; ++a) {
    EXPECT_NEAR(frame->spacing[a], p.frame.spacing[a], 1e-5);
    EXPECT_NEAR(frame->origin[a], p.frame.origin[a], 1e-4);
  }
  for (int a = 0; a < 9; ++a) EXPECT_NEAR(frame->direction[a], p.frame.direction[a], 1e-5);
  // NRRD and MetaImage (.mha) files of the same volume decode to the same grid.
  for (const auto& [ext, format] : {std::pair{".nrrd", ddm::v1::VOLUME_FORMAT_NRRD},
                                    {".mha", ddm::v1::VOLUME_FORMAT_METAIMAGE}}) {
    const std::string path = (dir_ / (std::string("oblique") + ext)).string();
    ASSERT_TRUE(volume::WriteVolume(path, oblique.image).ok());
    auto file = ReadFile(path);
    ASSERT_TRUE(file.ok());
    ddm::v1::UploadHeader fh;
    fh.set_format(format);
    fh.set_total_bytes(file->size());
    fh.set_sha256(wire::Sha256::Of(*file));
    auto r = UploadPayload(*stub_, fh, *file);
    ASSERT_TRUE(r.status.ok()) << ext << ": " << r.status.error_message();
    auto g = ::ddm::wire::FrameFromGrid(r.volume.grid(), "grid");
    ASSERT_TRUE(g.ok());
    EXPECT_EQ(g->size, p.frame.size) << ext;
    EXPECT_NEAR(g->spacing[2], 2.5, 1e-5) << ext;
    EXPECT_NEAR(g->direction[2], p.frame.direction[2], 1e-5) << ext;
  }
  // All four are listed.
  grpc::ClientContext ctx;
  ddm::v1::ListVolumesResponse list;
  ASSERT_TRUE(stub_->ListVolumes(&ctx, {}, &list).ok());
  EXPECT_EQ(list.volumes_size(), 4);
  EXPECT_EQ(list.replica_id(), "r0");
}

TEST_F(ServiceTest, BadUploadsAreInvalidArgumentNamingTheField) {
  options_.manager.limits.max_volume_bytes = 1 << 20;
  StartServer();
  const volume::Volume v = SpherePhantom(32).image;
  const std::string payload = Int16Payload(v);
  const auto good = RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, payload);
  auto expect = [&](const ddm::v1::UploadHeader& h, const std::string& body, grpc::StatusCode code,
                    const std::string& field, size_t chunk = size_t{1} << 20) {
    auto r = UploadPayload(*stub_, h, body, chunk);
    EXPECT_EQ(r.status.error_code(), code) << field << ": " << r.status.error_message();
    EXPECT_THAT(r.status.error_message(), HasSubstr(field));
  };
  auto h = good;
  h.set_total_bytes(payload.size() + 2);
  expect(h, payload, grpc::StatusCode::INVALID_ARGUMENT, "header.total_bytes");
  expect(good, payload.substr(0, payload.size() - 2), grpc::StatusCode::INVALID_ARGUMENT,
         "header.total_bytes");
  h = good;
  h.set_sha256(wire::Sha256::Of("something else"));
  expect(h, payload, grpc::StatusCode::INVALID_ARGUMENT, "header.sha256");
  h = good;
  h.mutable_grid()->set_spacing(1, 1e-300);  // Accepted before; then "needs about -nan vertices".
  expect(h, payload, grpc::StatusCode::INVALID_ARGUMENT, "spacing[1]");
  h = good;
  h.mutable_grid()->set_size(0, -3);
  expect(h, payload, grpc::StatusCode::INVALID_ARGUMENT, "header.grid.size[0]");
  h = good;
  h.mutable_grid()->clear_size();
  expect(h, payload, grpc::StatusCode::INVALID_ARGUMENT, "header.grid.size");
  h = good;
  h.set_pixel_type(static_cast<ddm::v1::PixelType>(99));
  expect(h, payload, grpc::StatusCode::INVALID_ARGUMENT, "header.pixel_type");
  h = good;
  h.set_format(ddm::v1::VOLUME_FORMAT_UNSPECIFIED);
  expect(h, payload, grpc::StatusCode::INVALID_ARGUMENT, "header.format");
  // Not a NIfTI file.
  h = ddm::v1::UploadHeader();
  h.set_format(ddm::v1::VOLUME_FORMAT_NIFTI);
  h.set_total_bytes(payload.size());
  h.set_sha256(wire::Sha256::Of(payload));
  expect(h, payload, grpc::StatusCode::INVALID_ARGUMENT, "NIfTI header: sizeof_hdr");
  // Over the server's max_volume_bytes (1 MiB): 64³ int16 is 512 KiB, 96³ is 1.7 MiB.
  const volume::Volume large = SpherePhantom(96).image;
  const std::string large_payload = Int16Payload(large);
  expect(RawHeader(large.frame, ddm::v1::PIXEL_TYPE_INT16, large_payload), large_payload,
         grpc::StatusCode::RESOURCE_EXHAUSTED, "max_volume_bytes");
  // Chunks over 1 MiB are refused.
  const volume::Volume f = SpherePhantom(80).image;  // float32: 2 MB > 1 MiB chunk.
  std::string fpayload(f.voxels.size() * 4, '\0');
  std::memcpy(fpayload.data(), f.voxels.data(), fpayload.size());
  options_.manager.limits.max_volume_bytes = 1 << 30;
  server_.reset();
  StartServer();
  expect(RawHeader(f.frame, ddm::v1::PIXEL_TYPE_FLOAT32, fpayload), fpayload,
         grpc::StatusCode::INVALID_ARGUMENT, "1 MiB chunk limit", size_t{2} << 20);
  // Nothing of the failed uploads stayed on disk.
  EXPECT_TRUE(std::filesystem::is_empty(dir_ / "data" / "volumes"));
  EXPECT_TRUE(std::filesystem::is_empty(dir_ / "data" / "tmp"));
}

// A client that hashes as it sends leaves the header's SHA-256 empty and sends it last; every
// other place or form of it is INVALID_ARGUMENT naming `sha256`, and nothing stays on disk.
TEST_F(ServiceTest, TheDigestMayFollowThePayload) {
  StartServer();
  const volume::Volume v = SpherePhantom(32).image;
  const std::string payload = Int16Payload(v);
  auto header = RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, payload);
  const std::string digest = header.sha256();
  header.clear_sha256();
  // The messages after the header: "c:<from>:<to>" a chunk of the payload, "s:<digest>".
  auto upload = [&](const ddm::v1::UploadHeader& h, const std::vector<std::string>& parts) {
    grpc::ClientContext ctx;
    UploadResult r;
    auto writer = stub_->UploadVolume(&ctx, &r.volume);
    ddm::v1::UploadVolumeRequest req;
    *req.mutable_header() = h;
    bool ok = writer->Write(req);
    for (const std::string& p : parts) {
      if (!ok) break;
      if (p[0] == 'c') {
        const size_t from = std::stoul(p.substr(2)), to = std::stoul(p.substr(p.find(':', 2) + 1));
        req.set_chunk(payload.substr(from, to - from));
      } else {
        req.set_sha256(p.substr(2));
      }
      ok = writer->Write(req);
    }
    writer->WritesDone();
    r.status = writer->Finish();
    return r;
  };
  const std::string all = absl::StrCat("c:0:", payload.size());
  const std::string half = absl::StrCat("c:0:", payload.size() / 2);
  const std::string rest = absl::StrCat("c:", payload.size() / 2, ":", payload.size());
  auto with_sha = header;
  with_sha.set_sha256(digest);
  auto short_sha = header;
  short_sha.set_sha256("12345");
  const struct {
    ddm::v1::UploadHeader h;
    std::vector<std::string> parts;
    const char* says;
  } bad[] = {
      {header, {all, "s:" + wire::Sha256::Of("other")}, "sha256: the payload's SHA-256 is"},
      {header, {all}, "neither the header nor a last message"},
      {header, {half, "s:" + digest, rest}, "sha256: comes after the whole payload"},
      {header, {all, "s:" + digest, "c:0:1"}, "chunk: after the payload's sha256"},
      {with_sha, {all, "s:" + digest}, "the header gave the payload's SHA-256 already"},
      {header, {all, "s:" + digest, "s:" + digest}, "sha256: given twice"},
      {header, {all, "s:" + digest.substr(1)}, "sha256 must be 32 bytes (got 31)"},
      {short_sha, {all}, "header.sha256 must be 32 bytes or empty"},
  };
  for (const auto& b : bad) {
    const UploadResult r = upload(b.h, b.parts);
    EXPECT_EQ(r.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << b.says;
    EXPECT_THAT(r.status.error_message(), HasSubstr(b.says));
  }
  // (After the bad ones: once the bytes are stored, a header with their digest is answered
  // from the store.)
  {
    const UploadResult r = upload(header, {half, rest, "s:" + digest});
    ASSERT_TRUE(r.status.ok()) << r.status.error_message();
    EXPECT_EQ(r.volume.sha256(), digest);
    EXPECT_EQ(r.volume.uploaded_bytes(), payload.size());
  }
  EXPECT_TRUE(std::filesystem::is_empty(dir_ / "data" / "tmp"));
}

// Uploads are content-addressed per token: the same bytes again keep the first upload's id and
// one copy on disk, whether the digest comes after the payload (checked, then dropped) or in
// the header (answered at once: half the payload is enough), and even for an owner at its
// storage cap; another token's same bytes are its own volume; another grid for the same RAW
// bytes is another volume; after a delete the bytes are a new volume.
TEST_F(ServiceTest, UploadsAreContentAddressedPerToken) {
  StartWithTlsAndTokens("alice-token-0123456789 alice\nbob-token-0123456789ab bob\n");
  auto alice = TlsStub("alice-token-0123456789"), bob = TlsStub("bob-token-0123456789ab");
  const volume::Volume v = SpherePhantom(24).image;
  const std::string payload = Int16Payload(v);
  const ddm::v1::UploadHeader header = RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, payload);
  auto upload = [&](ddm::v1::SegmentationService::Stub& stub, const ddm::v1::UploadHeader& h,
                    bool trailer, size_t bytes) {
    grpc::ClientContext ctx;
    UploadResult r;
    auto writer = stub.UploadVolume(&ctx, &r.volume);
    ddm::v1::UploadVolumeRequest req;
    *req.mutable_header() = h;
    if (trailer) req.mutable_header()->clear_sha256();
    bool ok = writer->Write(req);
    for (size_t at = 0; ok && at < bytes; at += 4096) {
      req.set_chunk(payload.substr(at, std::min<size_t>(4096, bytes - at)));
      ok = writer->Write(req);
    }
    if (ok && trailer) {
      req.set_sha256(h.sha256());
      writer->Write(req);
    }
    writer->WritesDone();
    r.status = writer->Finish();
    return r;
  };
  auto count_dirs = [&] {
    int n = 0;
    for (const auto& e : std::filesystem::directory_iterator(dir_ / "data" / "volumes")) {
      n += e.is_directory();
    }
    return n;
  };
  const UploadResult first = upload(*alice, header, /*trailer=*/true, payload.size());
  ASSERT_TRUE(first.status.ok()) << first.status.error_message();
  const UploadResult again = upload(*alice, header, /*trailer=*/true, payload.size());
  ASSERT_TRUE(again.status.ok()) << again.status.error_message();
  EXPECT_EQ(again.volume.volume_id(), first.volume.volume_id());
  EXPECT_FALSE(first.volume.already_stored());
  EXPECT_TRUE(again.volume.already_stored());
  const UploadResult early = upload(*alice, header, /*trailer=*/false, payload.size() / 2);
  ASSERT_TRUE(early.status.ok()) << early.status.error_message();
  EXPECT_EQ(early.volume.volume_id(), first.volume.volume_id());
  EXPECT_EQ(count_dirs(), 1);
  // Bob's same bytes: his own volume; half of them with the header's digest are not enough.
  const UploadResult bobs_half = upload(*bob, header, /*trailer=*/false, payload.size() / 2);
  EXPECT_EQ(bobs_half.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  const UploadResult bobs = upload(*bob, header, /*trailer=*/false, payload.size());
  ASSERT_TRUE(bobs.status.ok()) << bobs.status.error_message();
  EXPECT_NE(bobs.volume.volume_id(), first.volume.volume_id());
  EXPECT_EQ(count_dirs(), 2);
  // The same RAW bytes on another grid: another volume.
  ddm::v1::UploadHeader moved = header;
  moved.mutable_grid()->set_origin(0, moved.grid().origin(0) + 1);
  const UploadResult other = upload(*alice, moved, /*trailer=*/false, payload.size());
  ASSERT_TRUE(other.status.ok()) << other.status.error_message();
  EXPECT_NE(other.volume.volume_id(), first.volume.volume_id());
  // Deleted, then uploaded again: a new id.
  {
    grpc::ClientContext ctx;
    ddm::v1::DeleteVolumeRequest req;
    req.set_volume_id(first.volume.volume_id());
    ddm::v1::DeleteVolumeResponse resp;
    ASSERT_TRUE(alice->DeleteVolume(&ctx, req, &resp).ok());
  }
  const UploadResult fresh = upload(*alice, header, /*trailer=*/false, payload.size());
  ASSERT_TRUE(fresh.status.ok()) << fresh.status.error_message();
  EXPECT_NE(fresh.volume.volume_id(), first.volume.volume_id());
  EXPECT_EQ(count_dirs(), 3);
  EXPECT_TRUE(std::filesystem::is_empty(dir_ / "data" / "tmp"));
}

// Label names and colours travel with the session (Session.request) for every client; bad ones
// are INVALID_ARGUMENT naming label_descriptions[i].<field>, and no session is made.
TEST_F(ServiceTest, LabelDescriptionsAreStoredWithTheSession) {
  StartServer();
  ddm::v1::CreateSessionRequest req;
  const std::string ok_id = NewSession(20, &req, [](ddm::v1::CreateSessionRequest* r) {
    auto* d = r->add_label_descriptions();
    d->set_label(1);
    d->set_name("liver (Leber) \u00e9");
    d->set_rgb(0xff8000);
    d = r->add_label_descriptions();
    d->set_label(0);
    d->set_name("background");
  });
  ASSERT_FALSE(ok_id.empty());
  const ddm::v1::Session s = Get(ok_id);
  ASSERT_EQ(s.request().label_descriptions_size(), 2);
  EXPECT_EQ(s.request().label_descriptions(0).name(), "liver (Leber) \u00e9");
  EXPECT_EQ(s.request().label_descriptions(0).rgb(), 0xff8000u);
  EXPECT_FALSE(s.request().label_descriptions(1).has_rgb());
  const struct {
    std::function<void(ddm::v1::CreateSessionRequest*)> edit;
    const char* says;
  } bad[] = {
      {[](auto* r) { r->add_label_descriptions()->set_label(1); },
       "label_descriptions[0].name must be 1 to 256 bytes"},
      {[](auto* r) {
         auto* d = r->add_label_descriptions();
         d->set_label(1);
         d->set_name("liver\tleft");
       },
       "label_descriptions[0].name must be UTF-8 without control characters"},
      {[](auto* r) {
         auto* d = r->add_label_descriptions();
         d->set_label(1);
         d->set_name("liver \u202e\u2066txt.exe");  // A right-to-left override.
       },
       "or bidirectional overrides"},
      {[](auto* r) {
         auto* d = r->add_label_descriptions();
         d->set_label(1);
         d->set_name("csi \u009b31m");  // A C1 control (CSI).
       },
       "label_descriptions[0].name must be UTF-8 without control characters"},
      {[](auto* r) {
         auto* d = r->add_label_descriptions();
         d->set_label(70000);
         d->set_name("x");
       },
       "label_descriptions[0].label must be in 0..65535"},
      {[](auto* r) {
         for (int i = 0; i < 2; ++i) {
           auto* d = r->add_label_descriptions();
           d->set_label(3);
           d->set_name("x");
         }
       },
       "label_descriptions[1].label 3 repeats label_descriptions[0]"},
      {[](auto* r) {
         auto* d = r->add_label_descriptions();
         d->set_label(2);
         d->set_name("x");
         d->set_rgb(0x1000000);
       },
       "label_descriptions[0].rgb must be at most 0xFFFFFF"},
      {[](auto* r) {
         auto* d = r->add_label_descriptions();
         d->set_label(2);
         d->set_name(std::string(300, 'x'));
       },
       "label_descriptions[0].name must be 1 to 256 bytes (got 300)"},
      {[](auto* r) {
         for (int i = 0; i < 257; ++i) {
           auto* d = r->add_label_descriptions();
           d->set_label(i);
           d->set_name("x");
         }
       },
       "label_descriptions: 257 entries, at most 256"},
  };
  auto up = UploadRaw(*stub_, SpherePhantom(20).image);
  ASSERT_TRUE(up.status.ok());
  for (const auto& b : bad) {
    auto r = SeedRequest(up.volume.volume_id(), 11, 8, 10, 2.0);
    b.edit(&r);
    grpc::ClientContext ctx;
    ddm::v1::Session out;
    const grpc::Status st = stub_->CreateSession(&ctx, r, &out);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << b.says;
    EXPECT_THAT(st.error_message(), HasSubstr(b.says));
  }
  grpc::ClientContext ctx;
  ddm::v1::ListSessionsResponse list;
  ASSERT_TRUE(stub_->ListSessions(&ctx, {}, &list).ok());
  EXPECT_EQ(list.sessions_size(), 1);
}

// A volume of one slice uploads (an examples image may be one) but makes no session: the
// refusal says why, not "options.domain: lo must be < hi".
TEST_F(ServiceTest, AVolumeOfOneSliceIsRefusedSayingSo) {
  StartServer();
  volume::Volume flat;
  flat.frame.size = {16, 16, 1};
  flat.voxels.assign(16 * 16, 100.0f);
  auto up = UploadRaw(*stub_, flat);
  ASSERT_TRUE(up.status.ok()) << up.status.error_message();
  auto r = SeedRequest(up.volume.volume_id(), 8, 8, 0, 3.0);
  grpc::ClientContext ctx;
  ddm::v1::Session out;
  const grpc::Status st = stub_->CreateSession(&ctx, r, &out);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(st.error_message(), HasSubstr("16×16×1 voxels, one slice along axis k"));
}

// Files that name other files, NaN geometry, a zero dim, truncated or corrupt data: each is
// INVALID_ARGUMENT naming the problem, nothing of the server's own files is read, the server
// stays up, and nothing is left on disk.
TEST_F(ServiceTest, HostileFileUploadsAreRefusedAndTheServerLives) {
  StartServer();
  const volume::Volume v = SpherePhantom(16).image;
  auto file_of = [&](const std::string& name) {
    const std::string path = (dir_ / name).string();
    EXPECT_TRUE(volume::WriteVolume(path, v).ok());
    return *ReadFile(path);
  };
  auto upload = [&](ddm::v1::VolumeFormat format, const std::string& body) {
    ddm::v1::UploadHeader h;
    h.set_format(format);
    h.set_total_bytes(body.size());
    h.set_sha256(wire::Sha256::Of(body));
    return UploadPayload(*stub_, h, body);
  };
  struct Case {
    const char* what;
    ddm::v1::VolumeFormat format;
    std::string body;
    const char* says;
  };
  std::vector<Case> cases;
  const std::string tokens = (dir_ / "secret").string();
  std::ofstream(tokens) << "0123456789abcdef0123 alice\n";
  cases.push_back({"NRRD data file", ddm::v1::VOLUME_FORMAT_NRRD,
                   absl::StrCat("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\n"
                                "encoding: raw\ndata file: ",
                                tokens, "\nbyte skip: 3\n\n"),
                   "'data file' names another file"});
  cases.push_back({"MetaImage ElementDataFile", ddm::v1::VOLUME_FORMAT_METAIMAGE,
                   absl::StrCat("ObjectType = Image\nNDims = 3\nBinaryData = True\n"
                                "DimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = ",
                                tokens, "\n"),
                   "names another file"});
  cases.push_back({"MetaImage /dev/zero", ddm::v1::VOLUME_FORMAT_METAIMAGE,
                   "ObjectType = Image\nNDims = 3\nBinaryData = True\nDimSize = 2 2 2\n"
                   "ElementType = MET_UCHAR\nElementDataFile = /dev/zero\n",
                   "names another file"});
  cases.push_back({"MetaImage DimSize 0", ddm::v1::VOLUME_FORMAT_METAIMAGE,
                   "ObjectType = Image\nNDims = 3\nBinaryData = True\nDimSize = 0 16 16\n"
                   "ElementType = MET_UCHAR\nElementDataFile = LOCAL\n" +
                       std::string(256, 'a'),
                   "size[0] = 0"});
  std::string nan_sform = file_of("nan.nii");
  const int16_t one = 1;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(nan_sform.data() + 254, &one, 2);
  std::memcpy(nan_sform.data() + 280, &nan, 4);
  cases.push_back(
      {"NIfTI NaN srow", ddm::v1::VOLUME_FORMAT_NIFTI, nan_sform, "srow_x[0] is not finite"});
  std::string cut = file_of("cut.nii");
  cut.resize(cut.size() - 100);
  cases.push_back({"NIfTI truncated", ddm::v1::VOLUME_FORMAT_NIFTI, cut, "truncated"});
  std::string mha = file_of("corrupt.mha");
  for (size_t i = mha.find("ElementDataFile") + 40; i + 8 < mha.size(); i += 5) mha[i] ^= 0x33;
  cases.push_back({"MetaImage corrupt zlib", ddm::v1::VOLUME_FORMAT_METAIMAGE, mha, "corrupt"});
  for (const Case& c : cases) {
    auto r = upload(c.format, c.body);
    EXPECT_EQ(r.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << c.what << ": " << r.status.error_message();
    EXPECT_THAT(r.status.error_message(), HasSubstr(c.says)) << c.what;
    EXPECT_THAT(r.status.error_message(), Not(HasSubstr("alice"))) << c.what;
    EXPECT_EQ(Health(), grpc::health::v1::HealthCheckResponse::SERVING) << c.what;
  }
  EXPECT_TRUE(std::filesystem::is_empty(dir_ / "data" / "volumes"));
  EXPECT_TRUE(std::filesystem::is_empty(dir_ / "data" / "tmp"));
}

// Whatever the decoder does — abort, segfault, run out of memory, spin, hang, open too many
// files, write without end — the upload gets INVALID_ARGUMENT saying so, the server stays up
// and serves the next upload, and nothing is left on disk. (A decoder that misbehaves on
// purpose stands in for ddm-decode; the limits are small to keep the test quick.)
TEST_F(ServiceTest, ADecoderThatCrashesOrExhaustsItsLimitsFailsOnlyItsUpload) {
  options_.manager.decoder.binary = DDM_MISBEHAVING_DECODER;
  options_.manager.decoder.memory_mib = 256;
  options_.manager.decoder.cpu_seconds = 1;
  options_.manager.decoder.max_open_files = 16;
  options_.manager.decoder.wall_seconds = 8;  // Above the CPU limit even on a loaded machine.
  options_.manager.limits.max_volume_voxels = 1 << 20;  // Output limit: 4 MiB + 1 MiB.
  StartServer();
  struct Case {
    const char* mode;
    const char* says;
  };
  for (const Case& c :
       {Case{"abort", "crashed on this file (signal 6 SIGABRT"},
        Case{"segv", "crashed on this file (signal 11 SIGSEGV"},
        Case{"memory", "ran out of memory (limit 256 MiB)"},
        Case{"cpu", "exceeded its CPU limit of 1 s"}, Case{"hang", "took longer than 8 s"},
        Case{"files", "Too many open files"}, Case{"output", "exceeded its output size limit"}}) {
    const std::string body = absl::StrCat(c.mode, "\n", std::string(400, 'x'));
    ddm::v1::UploadHeader h;
    h.set_format(ddm::v1::VOLUME_FORMAT_NIFTI);
    h.set_total_bytes(body.size());
    h.set_sha256(wire::Sha256::Of(body));
    auto r = UploadPayload(*stub_, h, body);
    EXPECT_EQ(r.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << c.mode << ": " << r.status.error_message();
    EXPECT_THAT(r.status.error_message(), HasSubstr("chunk: the NIfTI decoder")) << c.mode;
    EXPECT_THAT(r.status.error_message(), HasSubstr(c.says)) << c.mode;
    EXPECT_EQ(Health(), grpc::health::v1::HealthCheckResponse::SERVING) << c.mode;
    // A RAW upload (no decoder) still works.
    EXPECT_TRUE(UploadRaw(*stub_, SpherePhantom(12).image).status.ok()) << c.mode;
  }
  EXPECT_TRUE(std::filesystem::is_empty(dir_ / "data" / "tmp"));
}

// Calls that hold resources are capped: a second concurrent upload of one token, a third stream
// of one session, are RESOURCE_EXHAUSTED naming the cap; an upload that stops sending is
// cancelled by the server (its temp file and reservation go with it).
TEST_F(ServiceTest, ConcurrentUploadsStreamsAndIdleUploadsAreCapped) {
  options_.calls.max_uploads_per_owner = 1;
  options_.calls.max_streams_per_session = 2;
  options_.calls.upload_idle_seconds = 2;
  StartServer();
  const volume::Volume v = SpherePhantom(16).image;
  // An upload that sends its header, then nothing: once the server has it, another is refused.
  auto idle = OpenAndHoldUpload(*stub_, v);
  const grpc::Status& second = idle->refused;
  const ddm::v1::UploadVolumeRequest& header = idle->header;
  EXPECT_EQ(second.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << second.error_message();
  EXPECT_THAT(second.error_message(), HasSubstr("max_uploads_per_owner"));
  // The idle one is cancelled within a few watchdog periods; then uploads work again.
  const grpc::Status idle_status = idle->writer->Finish();
  EXPECT_EQ(idle_status.error_code(), grpc::StatusCode::CANCELLED) << idle_status.error_message();
  grpc::Status again;
  for (int i = 0; i < 100; ++i) {  // The server releases the slot right after the cancel.
    again = UploadRaw(*stub_, v).status;
    if (again.ok()) break;
    absl::SleepFor(absl::Milliseconds(50));
  }
  EXPECT_TRUE(again.ok()) << again.error_message();
  {  // Trickling empty or 1-byte chunks is not activity (it held a slot for ever). (Bytes not
     // stored yet: stored ones would be answered at once.)
    grpc::ClientContext ctx;
    ddm::v1::Volume unused;
    auto trickle = stub_->UploadVolume(&ctx, &unused);
    volume::Volume unseen = v;
    unseen.voxels[0] = -12345;
    const std::string unseen_payload = Int16Payload(unseen);
    ddm::v1::UploadVolumeRequest unseen_header;
    *unseen_header.mutable_header() =
        RawHeader(unseen.frame, ddm::v1::PIXEL_TYPE_INT16, unseen_payload);
    ASSERT_TRUE(trickle->Write(unseen_header));
    ddm::v1::UploadVolumeRequest tiny;
    int writes = 0;
    for (; writes < 40; ++writes) {  // 40 × 0.25 s: five times the idle limit.
      tiny.set_chunk(writes % 2 ? std::string(1, 'x') : std::string());
      if (!trickle->Write(tiny)) break;
      absl::SleepFor(absl::Milliseconds(250));
    }
    EXPECT_LT(writes, 40) << "the trickling upload was never cancelled";
    EXPECT_EQ(trickle->Finish().error_code(), grpc::StatusCode::CANCELLED);
  }
  // Streams per session.
  const std::string id = NewSession(24, nullptr, [](auto* r) { NeverConverges(r, 5000); });
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<grpc::ClientReader<ddm::v1::Snapshot>>> readers;
  for (int i = 0; i < 2; ++i) {
    contexts.push_back(std::make_unique<grpc::ClientContext>());
    ddm::v1::WatchSessionRequest w;
    w.set_session_id(id);
    readers.push_back(stub_->WatchSession(contexts.back().get(), w));
    ddm::v1::Snapshot first;
    ASSERT_TRUE(readers.back()->Read(&first));  // Open on the server.
  }
  {
    grpc::ClientContext ctx;
    ddm::v1::WatchSessionRequest w;
    w.set_session_id(id);
    auto third = stub_->WatchSession(&ctx, w);
    const StreamResult r = Drain(third);
    EXPECT_EQ(r.status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_THAT(r.status.error_message(), HasSubstr("max_streams_per_session"));
  }
  for (size_t i = 0; i < readers.size(); ++i) {
    contexts[i]->TryCancel();
    ddm::v1::Snapshot s;
    while (readers[i]->Read(&s)) {
    }
    readers[i]->Finish().IgnoreError();
  }
  grpc::ClientContext cancel_ctx;
  ddm::v1::CancelSessionRequest c;
  c.set_session_id(id);
  ddm::v1::Session s;
  EXPECT_TRUE(stub_->CancelSession(&cancel_ctx, c, &s).ok());
  EXPECT_TRUE(std::filesystem::is_empty(dir_ / "data" / "tmp"));
}

// A checkpoint that cannot be written is counted and shown on the session, said on stderr,
// retried every iteration, and turns health NOT_SERVING until checkpoints work again (they
// once stopped silently at the fd limit, and a kill -9 then lost 1285 iterations).
TEST_F(ServiceTest, CheckpointFailuresAreShownAndTurnHealthNotServing) {
  options_.manager.checkpoint_every = 2;
  options_.health_period_seconds = 0.05;
  StartServer();
  const std::string id = NewSession(32, nullptr, [](auto* r) { NeverConverges(r, 5000); });
  grpc::ClientContext ctx;
  ddm::v1::EvolveRequest e;
  e.set_session_id(id);
  auto stream = stub_->Evolve(&ctx, e);
  ddm::v1::Snapshot snap;
  auto until = [&](const std::function<bool()>& done) {
    for (int i = 0; i < 600 && !done(); ++i) {
      ASSERT_TRUE(stream->Read(&snap));  // Keeps the stream drained while waiting.
    }
  };
  until([&] { return Get(id).checkpoint_iteration() >= 2; });
  // The session's directory becomes a file: writes into it fail (ENOTDIR), even as root.
  const auto dir = dir_ / "data" / "sessions" / id;
  const auto saved = dir_ / "saved";
  std::filesystem::rename(dir, saved);
  std::ofstream(dir.string()) << "not a directory";
  until([&] { return Get(id).checkpoint_failures() >= 2; });
  ddm::v1::Session s = Get(id);
  EXPECT_FALSE(s.checkpoint_error().empty());
  EXPECT_EQ(s.state(), ddm::v1::SESSION_STATE_RUNNING);
  until([&] { return Health() == grpc::health::v1::HealthCheckResponse::NOT_SERVING; });
  EXPECT_EQ(Health(), grpc::health::v1::HealthCheckResponse::NOT_SERVING);
  // Fixed: the next iteration's retry succeeds, the error clears, health comes back.
  const int64_t stuck_at = Get(id).checkpoint_iteration();
  std::filesystem::remove(dir);
  std::filesystem::rename(saved, dir);
  until([&] { return Get(id).checkpoint_error().empty(); });
  until([&] { return Health() == grpc::health::v1::HealthCheckResponse::SERVING; });
  s = Get(id);
  EXPECT_TRUE(s.checkpoint_error().empty());
  EXPECT_GT(s.checkpoint_iteration(), stuck_at);
  EXPECT_GE(s.checkpoint_failures(), 2);
  EXPECT_EQ(Health(), grpc::health::v1::HealthCheckResponse::SERVING);
  ctx.TryCancel();
  while (stream->Read(&snap)) {
  }
  stream->Finish().IgnoreError();
}

TEST_F(ServiceTest, UnknownIdsAreNotFound) {
  StartServer();
  const std::string id = "r0-s-0123456789abcdef";
  grpc::ClientContext c1;
  ddm::v1::GetSessionRequest g;
  g.set_session_id(id);
  ddm::v1::Session s;
  EXPECT_EQ(stub_->GetSession(&c1, g, &s).error_code(), grpc::StatusCode::NOT_FOUND);
  grpc::ClientContext c2;
  ddm::v1::CancelSessionRequest c;
  c.set_session_id(id);
  EXPECT_EQ(stub_->CancelSession(&c2, c, &s).error_code(), grpc::StatusCode::NOT_FOUND);
  grpc::ClientContext c3;
  ddm::v1::DeleteSessionRequest d;
  d.set_session_id(id);
  ddm::v1::DeleteSessionResponse dr;
  EXPECT_EQ(stub_->DeleteSession(&c3, d, &dr).error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(Evolve(id).status.error_code(), grpc::StatusCode::NOT_FOUND);
  {
    grpc::ClientContext ctx;
    ddm::v1::WatchSessionRequest w;
    w.set_session_id(id);
    auto reader = stub_->WatchSession(&ctx, w);
    EXPECT_EQ(Drain(reader).status.error_code(), grpc::StatusCode::NOT_FOUND);
  }
  {
    grpc::ClientContext ctx;
    ddm::v1::GetResultRequest r;
    r.set_session_id(id);
    auto reader = stub_->GetResult(&ctx, r);
    ddm::v1::ResultChunk chunk;
    while (reader->Read(&chunk)) {
    }
    EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::NOT_FOUND);
  }
  grpc::ClientContext c4;
  ddm::v1::DeleteVolumeRequest dv;
  dv.set_volume_id("r0-v-00");
  ddm::v1::DeleteVolumeResponse dvr;
  EXPECT_EQ(stub_->DeleteVolume(&c4, dv, &dvr).error_code(), grpc::StatusCode::NOT_FOUND);
  grpc::ClientContext c5;
  auto req = SeedRequest("r0-v-00", 1, 1, 1, 1);
  const grpc::Status st = stub_->CreateSession(&c5, req, &s);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(st.error_message(), HasSubstr("volume_id"));
  // A 16 KiB id is NOT_FOUND with a short message (it was echoed whole, and the client then saw
  // RESOURCE_EXHAUSTED for the oversized trailer); an empty id is INVALID_ARGUMENT.
  const std::string huge(16 << 10, 'x');
  for (const std::string& bad : {huge, std::string("../../../etc/passwd")}) {
    grpc::ClientContext ctx;
    ddm::v1::GetSessionRequest big;
    big.set_session_id(bad);
    const grpc::Status g = stub_->GetSession(&ctx, big, &s);
    EXPECT_EQ(g.error_code(), grpc::StatusCode::NOT_FOUND);
    EXPECT_LT(g.error_message().size(), 100u);
    grpc::ClientContext ctx2;
    ddm::v1::DeleteVolumeRequest bv;
    bv.set_volume_id(bad);
    const grpc::Status v = stub_->DeleteVolume(&ctx2, bv, &dvr);
    EXPECT_EQ(v.error_code(), grpc::StatusCode::NOT_FOUND);
    EXPECT_LT(v.error_message().size(), 100u);
  }
  grpc::ClientContext c6;
  ddm::v1::DeleteVolumeRequest empty;
  const grpc::Status e = stub_->DeleteVolume(&c6, empty, &dvr);
  EXPECT_EQ(e.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(e.error_message(), HasSubstr("volume_id is required"));
  grpc::ClientContext c7;
  ddm::v1::GetSessionRequest no_id;
  EXPECT_EQ(stub_->GetSession(&c7, no_id, &s).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
}

TEST_F(ServiceTest, BadSessionParametersNameTheField) {
  StartServer();
  auto up = UploadRaw(*stub_, SpherePhantom(24).image);
  ASSERT_TRUE(up.status.ok());
  auto create = [&](const std::function<void(ddm::v1::CreateSessionRequest*)>& edit) {
    auto req = SeedRequest(up.volume.volume_id(), 12, 12, 12, 3);
    edit(&req);
    grpc::ClientContext ctx;
    ddm::v1::Session s;
    return stub_->CreateSession(&ctx, req, &s);
  };
  auto st = create([](auto* r) { r->mutable_seeds(0)->set_radius(-1); });
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(st.error_message(), HasSubstr("seeds[0].radius"));
  st = create([](auto* r) { r->mutable_seeds(0)->mutable_center()->set_x(500); });
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(st.error_message(), HasSubstr("seeds[0].center"));
  st = create([](auto* r) { r->mutable_parameters()->mutable_convergence()->set_window(0); });
  EXPECT_THAT(st.error_message(), HasSubstr("parameters.convergence.window"));
  st = create([](auto* r) { r->mutable_parameters()->set_step(3); });
  EXPECT_THAT(st.error_message(), HasSubstr("parameters.step"));
  st = create([](auto* r) { r->clear_seeds(); });
  EXPECT_THAT(st.error_message(), HasSubstr("seeds"));
  st = create(
      [](auto* r) { r->mutable_parameters()->mutable_convergence()->set_max_iterations(1 << 30); });
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(st.error_message(), HasSubstr("parameters.convergence.max_iterations"));
  // Label values beyond the documented maximum (they crashed the server: length_error and
  // bad_alloc from arrays sized by the label's value); the maximum itself works.
  for (const int64_t label : {int64_t{2147483647}, int64_t{2147483646}, int64_t{1} << 28,
                              int64_t{engine::kMaxLabel} + 1}) {
    st = create([&](auto* r) { r->mutable_seeds(0)->set_label(static_cast<int32_t>(label)); });
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << label;
    EXPECT_THAT(st.error_message(), HasSubstr("seeds[0].label")) << label;
  }
  for (const int64_t label : {int64_t{2147483647}, int64_t{-3}}) {
    st = create([&](auto* r) {
      auto* m = r->mutable_parameters()->mutable_forces()->add_intensity_models();
      m->set_label(static_cast<int32_t>(label));
      m->set_mean(1);
      m->set_sigma(1);
    });
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << label;
    EXPECT_THAT(st.error_message(), HasSubstr("intensity_models[0].label")) << label;
    st = create([&](auto* r) {
      auto* b = r->mutable_parameters()->mutable_forces()->add_balloon();
      b->set_label(static_cast<int32_t>(label));
      b->set_speed(1);
    });
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << label;
    EXPECT_THAT(st.error_message(), HasSubstr("balloon[0].label")) << label;
  }
  st = create([](auto* r) { r->mutable_seeds(0)->set_label(engine::kMaxLabel); });
  EXPECT_TRUE(st.ok()) << st.error_message();
  // Costs bounded before work starts: a tiny edge length on a seed (it built for minutes at
  // 1.4 GiB) is refused at once; a seed of radius 1e6 mm (it kept a thread busy past every
  // deadline) labels what one covering the volume labels, and is quick.
  auto timed = [&](const std::function<void(ddm::v1::CreateSessionRequest*)>& edit) {
    const absl::Time t0 = absl::Now();
    const grpc::Status r = create(edit);
    return std::pair{r, absl::ToDoubleSeconds(absl::Now() - t0)};
  };
  st = create([](auto* r) { r->mutable_parameters()->set_edge_length(0.002); });
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
  EXPECT_THAT(st.error_message(), HasSubstr("edge_length"));
  auto [tiny, tiny_s] = timed([](auto* r) {
    r->mutable_parameters()->set_edge_length(0.2);  // 3 mm seed: about 3300 vertices.
    r->mutable_parameters()->mutable_convergence()->set_max_vertices(1000);
  });
  EXPECT_EQ(tiny.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << tiny.error_message();
  EXPECT_THAT(tiny.error_message(), HasSubstr("convergence.max_vertices"));
  EXPECT_LT(tiny_s, 5.0);
  auto [huge, huge_s] = timed([](auto* r) { r->mutable_seeds(0)->set_radius(1e6); });
  EXPECT_TRUE(huge.ok()) << huge.error_message();
  EXPECT_LT(huge_s, 5.0);
  // Adaptive sizing down to 1e-6 mm (it filled 14 GB in one iteration): no edge under 1/10 of
  // a voxel.
  st = create([](auto* r) {
    r->mutable_parameters()->mutable_adaptive()->set_min_edge(1e-6);
    r->mutable_parameters()->mutable_adaptive()->set_max_edge(1e-6);
  });
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
  EXPECT_THAT(st.error_message(), HasSubstr("adaptive.min_edge"));
  EXPECT_EQ(Health(), grpc::health::v1::HealthCheckResponse::SERVING);
}

TEST_F(ServiceTest, StreamIsIncreasingAndItsLastSnapshotIsTheResult) {
  StartServer();
  const volume::Phantom ph = SpherePhantom(48);
  const std::string id = NewSession(48);
  const StreamResult r = Evolve(id);
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  ASSERT_GE(r.snapshots.size(), 3u);
  for (size_t i = 1; i < r.snapshots.size(); ++i) {
    EXPECT_GT(r.snapshots[i].iteration(), r.snapshots[i - 1].iteration());
    EXPECT_FALSE(r.snapshots[i - 1].final());
  }
  const ddm::v1::Snapshot& last = r.snapshots.back();
  EXPECT_TRUE(last.final());
  EXPECT_EQ(last.state(), ddm::v1::SESSION_STATE_FINISHED);
  EXPECT_EQ(last.stop_reason(), ddm::v1::STOP_REASON_CONVERGED);
  EXPECT_EQ(last.mesh().ids_size(), last.num_vertices());
  EXPECT_EQ(last.mesh().positions_size(), 3 * last.num_vertices());
  ASSERT_EQ(last.labels_size(), 1);
  EXPECT_EQ(last.labels(0).euler_characteristic(), 2);
  // GetResult: the same mesh, and the label image on the volume's grid.
  const ResultParts fetched = FetchResult(*stub_, id);
  ASSERT_TRUE(fetched.status.ok());
  const ddm::v1::Snapshot& result = fetched.snapshot;
  const ddm::v1::LabelImageHeader& header = fetched.header;
  const std::string& labels = fetched.labels;
  EXPECT_EQ(result.iteration(), last.iteration());
  EXPECT_TRUE(result.final());
  EXPECT_EQ(result.mesh().SerializeAsString(), last.mesh().SerializeAsString());
  ASSERT_EQ(header.pixel_type(), ddm::v1::PIXEL_TYPE_UINT8);
  EXPECT_EQ(labels.size(), header.total_bytes());
  EXPECT_EQ(wire::Sha256::Of(labels), header.sha256());
  auto frame = ::ddm::wire::FrameFromGrid(header.grid(), "grid");
  ASSERT_TRUE(frame.ok());
  EXPECT_TRUE(frame->SameGrid(ph.truth.frame));
  volume::LabelImage image;
  image.frame = *frame;
  image.voxels.assign(labels.begin(), labels.end());
  auto dice = engine::DiceScores(image, ph.truth);
  ASSERT_TRUE(dice.ok() && dice->size() == 1);
  EXPECT_GT((*dice)[0].dice, 0.95);
  EXPECT_EQ(header.encoding(), ddm::v1::LABEL_ENCODING_RAW);  // Runs only when asked for.
  // A client that takes runs gets the same voxels in far fewer bytes, checked the same way.
  const ResultParts runs = FetchResult(*stub_, id, /*skip_mesh=*/true, /*accept_runs=*/true);
  ASSERT_TRUE(runs.status.ok());
  EXPECT_EQ(runs.header.encoding(), ddm::v1::LABEL_ENCODING_RUNS);
  EXPECT_EQ(runs.labels.size(), runs.header.total_bytes());
  EXPECT_EQ(wire::Sha256::Of(runs.labels), runs.header.sha256());
  EXPECT_LT(runs.labels.size() * 10, labels.size());
  std::vector<int32_t> decoded;
  ASSERT_TRUE(wire::DecodeLabelRuns(runs.labels, 1, frame->num_voxels(), &decoded).ok());
  EXPECT_EQ(decoded, image.voxels);
  // Evolve on a finished session sends the final snapshot and ends.
  const StreamResult again = Evolve(id);
  ASSERT_TRUE(again.status.ok());
  ASSERT_EQ(again.snapshots.size(), 1u);
  EXPECT_TRUE(again.snapshots[0].final());
  EXPECT_EQ(again.snapshots[0].iteration(), last.iteration());
}

TEST_F(ServiceTest, ChannelsAreCheckedAndASessionReadsThemAll) {
  StartServer();
  constexpr int kN = 32;
  volume::PhantomOptions o;
  o.frame.size = {kN, kN, kN};
  o.noise_sigma = 20;
  const volume::TwoChannelPhantom p = volume::MakeTwoChannelPhantom(o);
  auto a = UploadRaw(*stub_, p.a);
  auto b = UploadRaw(*stub_, p.b);
  ASSERT_TRUE(a.status.ok() && b.status.ok());
  volume::Volume smaller = p.b, moved = p.b, turned = p.b;
  smaller.frame.size[2] -= 1;
  smaller.voxels.resize(smaller.frame.num_voxels());
  moved.frame.origin[1] = 0.5;
  turned.frame.direction = {0, -1, 0, 1, 0, 0, 0, 0, 1};
  auto up_smaller = UploadRaw(*stub_, smaller), up_moved = UploadRaw(*stub_, moved),
       up_turned = UploadRaw(*stub_, turned);
  ASSERT_TRUE(up_smaller.status.ok() && up_moved.status.ok() && up_turned.status.ok());
  const double c = 0.5 * (kN - 1);
  auto request = [&](const std::vector<std::string>& channels) {
    auto req = SeedRequest(a.volume.volume_id(), c, c, c, 3);
    for (const std::string& id : channels) req.add_channel_volume_ids(id);
    return req;
  };
  auto create = [&](const ddm::v1::CreateSessionRequest& req, ddm::v1::Session* s) {
    grpc::ClientContext ctx;
    return stub_->CreateSession(&ctx, req, s);
  };
  ddm::v1::Session s;
  const std::string bid = b.volume.volume_id();
  grpc::Status st = create(request({bid, bid, bid, bid}), &s);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(st.error_message(), HasSubstr("channel_volume_ids: 4 further channels, at most 3"));
  st = create(request({bid, bid}), &s);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(st.error_message(), HasSubstr("channel_volume_ids[1] repeats channel_volume_ids[0]"));
  st = create(request({a.volume.volume_id()}), &s);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(st.error_message(), HasSubstr("channel_volume_ids[0] is volume_id itself"));
  st = create(request({bid, ""}), &s);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(st.error_message(), HasSubstr("channel_volume_ids[1] is empty"));
  st = create(request({bid, "r0-v-0123456789abcdef"}), &s);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(st.error_message(), HasSubstr("channel_volume_ids[1]"));
  for (const auto& [id, what] : {std::pair{up_smaller.volume.volume_id(), "its size"},
                                 std::pair{up_moved.volume.volume_id(), "its origin"},
                                 std::pair{up_turned.volume.volume_id(), "its direction"}}) {
    st = create(request({bid, id}), &s);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << what;
    EXPECT_THAT(
        st.error_message(),
        HasSubstr(std::string("channel_volume_ids[1] is not on volume_id's grid: ") + what));
  }
  auto on_channel_two = request({bid});
  auto* m = on_channel_two.mutable_parameters()->mutable_forces()->add_intensity_models();
  m->set_label(1);
  m->set_mean(200);
  m->set_sigma(20);
  m->set_channel(2);
  st = create(on_channel_two, &s);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(st.error_message(), HasSubstr("parameters.forces.intensity_models[0].channel"));
  // The same request on one channel and on both: only both find the ball.
  auto dice_of = [&](const std::string& id) {
    const StreamResult r = Evolve(id);
    EXPECT_TRUE(r.status.ok()) << r.status.error_message();
    const ResultParts fetched = FetchResult(*stub_, id, /*skip_mesh=*/true);
    EXPECT_TRUE(fetched.status.ok()) << fetched.status.error_message();
    volume::LabelImage image;
    image.frame = p.truth.frame;
    image.voxels.assign(fetched.labels.begin(), fetched.labels.end());
    auto dice = engine::DiceScores(image, p.truth);
    return dice.ok() && dice->size() == 1 ? (*dice)[0].dice : 0.0;
  };
  ASSERT_TRUE(create(request({}), &s).ok());
  const double one = dice_of(s.session_id());
  ddm::v1::Session both;
  ASSERT_TRUE(create(request({bid}), &both).ok());
  const double two = dice_of(both.session_id());
  EXPECT_LT(one, 0.8) << one;
  EXPECT_GT(two, 0.9) << two;
  EXPECT_EQ(Get(both.session_id()).stop_reason(), ddm::v1::STOP_REASON_CONVERGED);
  // A channel in use cannot be deleted; a restart resumes the session with its channels.
  {
    grpc::ClientContext ctx;
    ddm::v1::DeleteVolumeRequest del;
    del.set_volume_id(bid);
    ddm::v1::DeleteVolumeResponse out;
    st = stub_->DeleteVolume(&ctx, del, &out);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  }
  server_.reset();
  StartServer();
  const ddm::v1::Session resumed = Get(both.session_id());
  EXPECT_EQ(resumed.state(), ddm::v1::SESSION_STATE_FINISHED);
  EXPECT_EQ(resumed.request().channel_volume_ids_size(), 1);
  EXPECT_NEAR(dice_of(both.session_id()), two, 1e-12);
}

TEST_F(ServiceTest, SubscriberThatNeverReadsDoesNotHoldTheEvolutionBack) {
  StartServer();
  // A bigger mesh (fine edges) so that the unread snapshots fill the transport's windows.
  const std::string id = NewSession(48, nullptr, [](auto* r) {
    r->mutable_parameters()->set_edge_length(1.0);
    NeverConverges(r, 60);
  });
  // A client with a plain 64 KiB stream window (no BDP growth), like a slow consumer's.
  grpc::ChannelArguments args = ChannelArgs();
  args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  args.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, 64 * 1024);
  auto slow = ddm::v1::SegmentationService::NewStub(grpc::CreateCustomChannel(
      absl::StrCat("127.0.0.1:", server_->port()), grpc::InsecureChannelCredentials(), args));
  grpc::ClientContext ctx;
  ddm::v1::EvolveRequest req;
  req.set_session_id(id);
  auto reader = slow->Evolve(&ctx, req);
  // Nobody reads; the session still finishes.
  ddm::v1::Session s;
  for (int i = 0; i < 600; ++i) {
    s = Get(id);
    if (s.state() == ddm::v1::SESSION_STATE_FINISHED) break;
    absl::SleepFor(absl::Milliseconds(100));
  }
  ASSERT_EQ(s.state(), ddm::v1::SESSION_STATE_FINISHED);
  EXPECT_EQ(s.iteration(), 60);
  // Reading now: what the transport held, then straight to the final snapshot.
  const StreamResult r = Drain(reader);
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  ASSERT_FALSE(r.snapshots.empty());
  EXPECT_TRUE(r.snapshots.back().final());
  EXPECT_EQ(r.snapshots.back().iteration(), 60);
  int64_t skipped = 0;
  for (const auto& snap : r.snapshots) skipped += snap.skipped();
  EXPECT_GT(skipped, 0);
  EXPECT_LT(r.snapshots.size(), 61u);
  EXPECT_EQ(r.snapshots.size() + skipped, 61u - r.snapshots.front().iteration());
}

TEST_F(ServiceTest, EveryKthIterationAndStatsOnly) {
  StartServer();
  const std::string id = NewSession(40, nullptr, [](auto* r) { NeverConverges(r, 20); });
  grpc::ClientContext ctx;
  ddm::v1::EvolveRequest req;
  req.set_session_id(id);
  req.mutable_snapshots()->set_every(5);
  req.mutable_snapshots()->set_stats_only(true);
  auto reader = stub_->Evolve(&ctx, req);
  const StreamResult r = Drain(reader);
  ASSERT_TRUE(r.status.ok());
  ASSERT_FALSE(r.snapshots.empty());
  for (const auto& s : r.snapshots) {
    EXPECT_TRUE(s.iteration() % 5 == 0 || s.final()) << s.iteration();
    EXPECT_EQ(s.mesh().ids_size(), 0);
    EXPECT_GT(s.num_vertices(), 0);
  }
  EXPECT_EQ(r.snapshots.back().iteration(), 20);
}

TEST_F(ServiceTest, TopologyIsMeasuredWhenAStreamAsksForItAndAlwaysAtTheEnd) {
  StartServer();
  // Nobody asks: running snapshots carry volumes and areas only, the final one everything.
  {
    const std::string id = NewSession(40, nullptr, [](auto* r) { NeverConverges(r, 6); });
    const StreamResult r = Evolve(id);
    ASSERT_TRUE(r.status.ok()) << r.status.error_message();
    ASSERT_GE(r.snapshots.size(), 2u);
    for (const auto& s : r.snapshots) {
      ASSERT_EQ(s.labels_size(), 1) << s.iteration();
      EXPECT_GT(s.labels(0).volume(), 0);
      EXPECT_GT(s.labels(0).area(), 0);
      EXPECT_EQ(s.labels(0).has_components(), s.final()) << s.iteration();
      EXPECT_EQ(s.labels(0).has_euler_characteristic(), s.final()) << s.iteration();
    }
    const ddm::v1::LabelStats& last = r.snapshots.back().labels(0);
    EXPECT_EQ(last.components(), 1);
    EXPECT_EQ(last.euler_characteristic(), 2);
    EXPECT_EQ(last.non_manifold_edges(), 0);
  }
  // A watcher asks (subscribed before the evolution starts): every snapshot after the first
  // has it, while the stats-only Evolve stream beside it costs nothing more.
  {
    const std::string id = NewSession(40, nullptr, [](auto* r) { NeverConverges(r, 6); });
    grpc::ClientContext wctx;
    ddm::v1::WatchSessionRequest wreq;
    wreq.set_session_id(id);
    wreq.mutable_snapshots()->set_stats_only(true);
    wreq.mutable_snapshots()->set_topology(true);
    auto watch = stub_->WatchSession(&wctx, wreq);
    ddm::v1::Snapshot first;
    ASSERT_TRUE(watch->Read(&first));  // Delivered on subscription: the watcher is in.
    EXPECT_EQ(first.iteration(), 0);
    StreamResult watched;
    std::thread reader([&] { watched = Drain(watch); });
    grpc::ClientContext ctx;
    ddm::v1::EvolveRequest req;
    req.set_session_id(id);
    req.mutable_snapshots()->set_stats_only(true);
    auto evolve = stub_->Evolve(&ctx, req);
    const StreamResult evolved = Drain(evolve);
    reader.join();
    ASSERT_TRUE(evolved.status.ok()) << evolved.status.error_message();
    ASSERT_TRUE(watched.status.ok()) << watched.status.error_message();
    ASSERT_FALSE(watched.snapshots.empty());
    EXPECT_TRUE(watched.snapshots.back().final());
    for (const auto& s : watched.snapshots) {
      ASSERT_EQ(s.labels_size(), 1);
      EXPECT_TRUE(s.labels(0).has_components()) << s.iteration();
      EXPECT_EQ(s.labels(0).components(), 1) << s.iteration();
      EXPECT_EQ(s.labels(0).euler_characteristic(), 2) << s.iteration();
    }
  }
  // GetResult in the middle of a run measures what the latest snapshot left out.
  {
    const std::string id = NewSession(40, nullptr, [](auto* r) { NeverConverges(r, 5000); });
    grpc::ClientContext ctx;
    ddm::v1::EvolveRequest req;
    req.set_session_id(id);
    req.mutable_snapshots()->set_stats_only(true);
    auto reader = stub_->Evolve(&ctx, req);
    ddm::v1::Snapshot snap;
    for (int i = 0; i < 3; ++i) ASSERT_TRUE(reader->Read(&snap));
    EXPECT_FALSE(snap.labels(0).has_components());
    const ResultParts fetched = FetchResult(*stub_, id);
    ASSERT_TRUE(fetched.status.ok()) << fetched.status.error_message();
    EXPECT_FALSE(fetched.snapshot.final());
    EXPECT_GE(fetched.snapshot.iteration(), snap.iteration());
    ASSERT_EQ(fetched.snapshot.labels_size(), 1);
    EXPECT_EQ(fetched.snapshot.labels(0).components(), 1);
    EXPECT_EQ(fetched.snapshot.labels(0).euler_characteristic(), 2);
    EXPECT_GT(fetched.snapshot.mesh().ids_size(), 0);
    grpc::ClientContext cctx;
    ddm::v1::CancelSessionRequest c;
    c.set_session_id(id);
    ddm::v1::Session cancelled;
    ASSERT_TRUE(stub_->CancelSession(&cctx, c, &cancelled).ok());
    EXPECT_TRUE(Drain(reader).status.ok());
  }
}

TEST_F(ServiceTest, CancelMidRunEndsTheStreamWithACancelledFinalSnapshot) {
  StartServer();
  const std::string id = NewSession(40, nullptr, [](auto* r) { NeverConverges(r, 5000); });
  grpc::ClientContext ctx;
  ddm::v1::EvolveRequest req;
  req.set_session_id(id);
  auto reader = stub_->Evolve(&ctx, req);
  ddm::v1::Snapshot snap;
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(reader->Read(&snap));
  grpc::ClientContext cctx;
  ddm::v1::CancelSessionRequest c;
  c.set_session_id(id);
  ddm::v1::Session cancelled;
  ASSERT_TRUE(stub_->CancelSession(&cctx, c, &cancelled).ok());
  EXPECT_EQ(cancelled.state(), ddm::v1::SESSION_STATE_CANCELLED);
  const StreamResult rest = Drain(reader);
  ASSERT_TRUE(rest.status.ok());
  ASSERT_FALSE(rest.snapshots.empty());
  EXPECT_TRUE(rest.snapshots.back().final());
  EXPECT_EQ(rest.snapshots.back().state(), ddm::v1::SESSION_STATE_CANCELLED);
  EXPECT_LT(rest.snapshots.back().iteration(), 5000);
}

TEST_F(ServiceTest, ClientDisconnectKeepsTheSession) {
  StartServer();
  const std::string id = NewSession(40, nullptr, [](auto* r) { NeverConverges(r, 40); });
  {
    grpc::ClientContext ctx;
    ddm::v1::EvolveRequest req;
    req.set_session_id(id);
    auto reader = stub_->Evolve(&ctx, req);
    ddm::v1::Snapshot snap;
    ASSERT_TRUE(reader->Read(&snap));
    ctx.TryCancel();
    while (reader->Read(&snap)) {
    }
    EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::CANCELLED);
  }
  // Re-attach from iteration 10: the first snapshot is at or after it, the last is the final.
  grpc::ClientContext ctx;
  ddm::v1::WatchSessionRequest w;
  w.set_session_id(id);
  w.set_from_iteration(10);
  auto reader = stub_->WatchSession(&ctx, w);
  const StreamResult r = Drain(reader);
  ASSERT_TRUE(r.status.ok());
  ASSERT_FALSE(r.snapshots.empty());
  EXPECT_GE(r.snapshots.front().iteration(), 10);
  EXPECT_TRUE(r.snapshots.back().final());
  EXPECT_EQ(r.snapshots.back().iteration(), 40);
  EXPECT_EQ(Get(id).state(), ddm::v1::SESSION_STATE_FINISHED);
}

// A stream whose session is deleted ends with NOT_FOUND (not UNAVAILABLE, which tells clients
// to re-attach — to nothing).
TEST_F(ServiceTest, DeletingASessionEndsItsStreamsWithNotFound) {
  StartServer();
  const std::string id = NewSession(32, nullptr, [](auto* r) { NeverConverges(r, 5000); });
  grpc::ClientContext ctx;
  ddm::v1::EvolveRequest e;
  e.set_session_id(id);
  auto stream = stub_->Evolve(&ctx, e);
  ddm::v1::Snapshot snap;
  ASSERT_TRUE(stream->Read(&snap));
  grpc::ClientContext dctx;
  ddm::v1::DeleteSessionRequest d;
  d.set_session_id(id);
  ddm::v1::DeleteSessionResponse dr;
  ASSERT_TRUE(stub_->DeleteSession(&dctx, d, &dr).ok());
  while (stream->Read(&snap)) {
  }
  const grpc::Status st = stream->Finish();
  EXPECT_EQ(st.error_code(), grpc::StatusCode::NOT_FOUND) << st.error_message();
  EXPECT_THAT(st.error_message(), HasSubstr("was deleted"));
}

TEST_F(ServiceTest, EightConcurrentSessionsOnTwoWorkersAllFinish) {
  options_.manager.slice_seconds = 0.2;
  StartServer();
  std::vector<std::string> ids;
  for (int i = 0; i < 8; ++i)
    ids.push_back(NewSession(32, nullptr, [](auto* r) { NeverConverges(r, 25); }));
  std::vector<StreamResult> results(8);
  std::vector<std::thread> threads;
  for (int i = 0; i < 8; ++i) threads.emplace_back([&, i] { results[i] = Evolve(ids[i]); });
  for (auto& t : threads) t.join();
  for (int i = 0; i < 8; ++i) {
    ASSERT_TRUE(results[i].status.ok()) << i << ": " << results[i].status.error_message();
    ASSERT_FALSE(results[i].snapshots.empty());
    EXPECT_TRUE(results[i].snapshots.back().final());
    EXPECT_EQ(results[i].snapshots.back().iteration(), 25);
    EXPECT_EQ(results[i].snapshots.back().state(), ddm::v1::SESSION_STATE_FINISHED);
  }
  grpc::ClientContext ctx;
  ddm::v1::ListSessionsResponse list;
  ASSERT_TRUE(stub_->ListSessions(&ctx, {}, &list).ok());
  EXPECT_EQ(list.sessions_size(), 8);
}

TEST_F(ServiceTest, SessionLimitIsResourceExhausted) {
  options_.manager.limits.max_sessions = 1;
  StartServer();
  auto up = UploadRaw(*stub_, SpherePhantom(24).image);
  ASSERT_TRUE(up.status.ok());
  auto req = SeedRequest(up.volume.volume_id(), 12, 12, 12, 3);
  ddm::v1::Session s;
  grpc::ClientContext c1, c2;
  ASSERT_TRUE(stub_->CreateSession(&c1, req, &s).ok());
  const grpc::Status st = stub_->CreateSession(&c2, req, &s);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(st.error_message(), HasSubstr("max_sessions"));
}

TEST_F(ServiceTest, AModelBuildOutlivedByItsCallStopsAndFreesItsThread) {
  options_.rpc_threads = 1;  // One thread for slow work: a build that ran on would hold it.
  StartServer();
  auto up = UploadRaw(*stub_, SpherePhantom(48).image);
  ASSERT_TRUE(up.status.ok());
  // About 400 000 interface points (seconds to build, a minute under ASan), within max_vertices.
  auto heavy = SeedRequest(up.volume.volume_id(), 24, 24, 24, 16);
  heavy.mutable_parameters()->set_edge_length(0.1);
  heavy.mutable_parameters()->set_automatic_levels(false);
  {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(300));
    ddm::v1::Session s;
    const grpc::Status st = stub_->CreateSession(&ctx, heavy, &s);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << st.error_message();
  }
  // The build sees its call end and stops (not after the whole model).
  for (int i = 0; i < 600 && server_->manager().builds_stopped() == 0; ++i) {
    absl::SleepFor(absl::Milliseconds(100));
  }
  EXPECT_EQ(server_->manager().builds_stopped(), 1);
  // The thread is free again, and no session was left behind.
  grpc::ClientContext ctx;
  ddm::v1::Session s;
  const grpc::Status st =
      stub_->CreateSession(&ctx, SeedRequest(up.volume.volume_id(), 24, 24, 24, 6), &s);
  EXPECT_TRUE(st.ok()) << st.error_message();
  grpc::ClientContext lc;
  ddm::v1::ListSessionsResponse list;
  ASSERT_TRUE(stub_->ListSessions(&lc, {}, &list).ok());
  EXPECT_EQ(list.sessions_size(), 1);
}

TEST_F(ServiceTest, SnapshotOfTwoHundredThousandVerticesIsDelivered) {
  StartServer();
  // A 28 mm ball sampled at 0.21 mm: ~250k interface vertices, a ~15 MB snapshot.
  const std::string id = NewSession(64, nullptr, [](auto* r) {
    r->mutable_seeds(0)->set_radius(28);
    r->mutable_seeds(0)->mutable_center()->set_x(32);
    r->mutable_seeds(0)->mutable_center()->set_y(32);
    r->mutable_seeds(0)->mutable_center()->set_z(32);
    r->mutable_parameters()->set_edge_length(0.21);
    r->mutable_parameters()->set_automatic_levels(false);
    r->mutable_parameters()->mutable_convergence()->set_max_iterations(1);
  });
  const StreamResult r = Evolve(id);
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  ASSERT_FALSE(r.snapshots.empty());
  const ddm::v1::Snapshot& last = r.snapshots.back();
  EXPECT_GE(last.num_vertices(), 200000);
  EXPECT_LT(last.num_vertices(), 400000);
  EXPECT_EQ(last.mesh().ids_size(), last.num_vertices());
  EXPECT_GT(last.ByteSizeLong(), 4u << 20);
  // A decimated view of the same session is much smaller.
  grpc::ClientContext ctx;
  ddm::v1::WatchSessionRequest w;
  w.set_session_id(id);
  w.mutable_snapshots()->set_decimation_cell(1.0);
  auto reader = stub_->WatchSession(&ctx, w);
  const StreamResult d = Drain(reader);
  ASSERT_TRUE(d.status.ok());
  ASSERT_EQ(d.snapshots.size(), 1u);
  EXPECT_TRUE(d.snapshots[0].decimated());
  EXPECT_LT(d.snapshots[0].mesh().ids_size(), last.num_vertices() / 10);
  EXPECT_GT(d.snapshots[0].mesh().triangles_size(), 0);
}

// TLS with bearer tokens: each token sees only its own volumes and sessions.
TEST_F(ServiceTest, TokensIsolateOwnersOverTls) {
  StartWithTlsAndTokens(
      "# test tokens\nalice-token-0123456789 alice\nbob-token-0123456789abc bob\n");
  auto stub_for = [&](const std::string& token) { return TlsStub(token); };
  auto alice = stub_for("alice-token-0123456789");
  auto bob = stub_for("bob-token-0123456789abc");
  auto up = UploadRaw(*alice, SpherePhantom(24).image);
  ASSERT_TRUE(up.status.ok()) << up.status.error_message();
  auto req = SeedRequest(up.volume.volume_id(), 12, 12, 12, 3);
  ddm::v1::Session s;
  {
    grpc::ClientContext ctx;
    ASSERT_TRUE(alice->CreateSession(&ctx, req, &s).ok());
  }
  const std::string id = s.session_id();
  {  // Bob cannot use Alice's volume...
    grpc::ClientContext ctx;
    EXPECT_EQ(bob->CreateSession(&ctx, req, &s).error_code(), grpc::StatusCode::NOT_FOUND);
  }
  {  // ... nor see, watch, cancel or delete her session.
    grpc::ClientContext ctx;
    ddm::v1::GetSessionRequest g;
    g.set_session_id(id);
    EXPECT_EQ(bob->GetSession(&ctx, g, &s).error_code(), grpc::StatusCode::NOT_FOUND);
  }
  {
    grpc::ClientContext ctx;
    ddm::v1::WatchSessionRequest w;
    w.set_session_id(id);
    auto reader = bob->WatchSession(&ctx, w);
    EXPECT_EQ(Drain(reader).status.error_code(), grpc::StatusCode::NOT_FOUND);
  }
  {
    grpc::ClientContext ctx;
    ddm::v1::CancelSessionRequest c;
    c.set_session_id(id);
    EXPECT_EQ(bob->CancelSession(&ctx, c, &s).error_code(), grpc::StatusCode::NOT_FOUND);
  }
  {
    grpc::ClientContext ctx;
    ddm::v1::DeleteSessionRequest d;
    d.set_session_id(id);
    ddm::v1::DeleteSessionResponse r;
    EXPECT_EQ(bob->DeleteSession(&ctx, d, &r).error_code(), grpc::StatusCode::NOT_FOUND);
  }
  {
    grpc::ClientContext ctx;
    ddm::v1::ListSessionsResponse list;
    ASSERT_TRUE(bob->ListSessions(&ctx, {}, &list).ok());
    EXPECT_EQ(list.sessions_size(), 0);
  }
  {
    grpc::ClientContext ctx;
    ddm::v1::ListSessionsResponse list;
    ASSERT_TRUE(alice->ListSessions(&ctx, {}, &list).ok());
    EXPECT_EQ(list.sessions_size(), 1);
  }
  {  // No token, or an unknown one: UNAUTHENTICATED.
    auto anonymous = stub_for("");
    grpc::ClientContext ctx;
    ddm::v1::ListSessionsResponse list;
    EXPECT_EQ(anonymous->ListSessions(&ctx, {}, &list).error_code(),
              grpc::StatusCode::UNAUTHENTICATED);
    auto stranger = stub_for("not-a-token-at-all-xyz");
    grpc::ClientContext ctx2;
    EXPECT_EQ(stranger->ListSessions(&ctx2, {}, &list).error_code(),
              grpc::StatusCode::UNAUTHENTICATED);
  }
  // Alice's session runs to its end through TLS.
  grpc::ClientContext ctx;
  ddm::v1::EvolveRequest e;
  e.set_session_id(id);
  auto reader = alice->Evolve(&ctx, e);
  const StreamResult r = Drain(reader);
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  EXPECT_TRUE(r.snapshots.back().final());
}

// Ownership is the entry's owner id, not its line or its token: revoking a line (and reloading,
// as SIGHUP does) locks that token out without handing its data to anyone; a new token for the
// same owner id gets it back; running sessions are untouched.
TEST_F(ServiceTest, RevokingATokenNeverMovesItsDataAndReloadKeepsSessions) {
  options_.calls.max_uploads_per_owner = 1;
  StartWithTlsAndTokens("alice-token-0123456789 alice Alice A.\nbob-token-0123456789abc bob\n");
  const std::string& tokens = tokens_file_;
  auto stub_for = [&](const std::string& token) { return TlsStub(token); };
  auto count = [](ddm::v1::SegmentationService::Stub& stub, int* volumes, int* sessions) {
    grpc::ClientContext c1, c2;
    ddm::v1::ListVolumesResponse v;
    ddm::v1::ListSessionsResponse l;
    const grpc::Status a = stub.ListVolumes(&c1, {}, &v);
    const grpc::Status b = stub.ListSessions(&c2, {}, &l);
    *volumes = v.volumes_size();
    *sessions = l.sessions_size();
    return a.ok() && b.ok() ? grpc::Status::OK : (a.ok() ? b : a);
  };
  auto alice = stub_for("alice-token-0123456789");
  auto up = UploadRaw(*alice, SpherePhantom(24).image);
  ASSERT_TRUE(up.status.ok()) << up.status.error_message();
  auto req = SeedRequest(up.volume.volume_id(), 12, 12, 12, 3);
  NeverConverges(&req, 5000);
  ddm::v1::Session s;
  {
    grpc::ClientContext ctx;
    ASSERT_TRUE(alice->CreateSession(&ctx, req, &s).ok());
  }
  const std::string id = s.session_id();
  grpc::ClientContext evolve_ctx;
  ddm::v1::EvolveRequest e;
  e.set_session_id(id);
  auto stream = alice->Evolve(&evolve_ctx, e);
  ddm::v1::Snapshot first;
  ASSERT_TRUE(stream->Read(&first));
  // An upload of Alice's in progress (header sent, more to come).
  const volume::Volume small = SpherePhantom(16).image;
  const std::string small_payload = Int16Payload(small);
  auto held = OpenAndHoldUpload(*alice, small);
  auto& open_upload = held->writer;
  const int extra_volumes = held->extra;
  ASSERT_FALSE(held->refused.ok());
  // Alice's line is revoked; a new line takes its place (the old tokens-by-line-number scheme
  // gave the newcomer Alice's data).
  ASSERT_TRUE(AtomicWriteFile(tokens,
                              "carol-token-0123456789 carol\n"
                              "bob-token-0123456789abc bob\n")
                  .ok());
  auto n = server_->ReloadTokens();
  ASSERT_TRUE(n.ok()) << n.status();
  EXPECT_EQ(*n, 2);
  ddm::v1::UploadVolumeRequest rest;
  rest.set_chunk(small_payload);
  open_upload->Write(rest);  // Too late: the call is cancelled.
  open_upload->WritesDone();
  int volumes = -1, sessions = -1;
  EXPECT_EQ(count(*alice, &volumes, &sessions).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  for (const char* other : {"carol-token-0123456789", "bob-token-0123456789abc"}) {
    auto stub = stub_for(other);
    ASSERT_TRUE(count(*stub, &volumes, &sessions).ok()) << other;
    EXPECT_EQ(volumes, 0) << other;
    EXPECT_EQ(sessions, 0) << other;
  }
  // Calls that were open for the revoked token are cancelled: its stream ends, its upload in
  // progress cannot be finished (a second hostile-tenant run completed one after revocation).
  ddm::v1::Snapshot later;
  while (stream->Read(&later)) {
  }
  EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::CANCELLED);
  const grpc::Status revoked_upload = open_upload->Finish();
  EXPECT_NE(revoked_upload.error_code(), grpc::StatusCode::OK) << "stored after revocation";
  // A bad file keeps the tokens in force.
  ASSERT_TRUE(AtomicWriteFile(tokens, "short alice\n").ok());
  EXPECT_EQ(server_->ReloadTokens().status().code(), absl::StatusCode::kInvalidArgument);
  auto carol = stub_for("carol-token-0123456789");
  EXPECT_TRUE(count(*carol, &volumes, &sessions).ok());
  // A new token for the owner id alice: her volume and session, still running.
  ASSERT_TRUE(AtomicWriteFile(tokens, "alice-new-token-0123456 alice\n").ok());
  ASSERT_TRUE(server_->ReloadTokens().ok());
  auto alice2 = stub_for("alice-new-token-0123456");
  ASSERT_TRUE(count(*alice2, &volumes, &sessions).ok());
  EXPECT_EQ(volumes, 1 + extra_volumes);
  EXPECT_EQ(sessions, 1);
  EXPECT_EQ(Get(id, alice2.get()).state(), ddm::v1::SESSION_STATE_RUNNING);
}

TEST(TokenTableTest, EntriesNeedUniqueOwnerIds) {
  const auto dir = ::ddm::server::testing::FreshTestDir("ddm_tokens_");
  const std::string path = (dir / "tokens").string();
  auto load = [&](const std::string& text) {
    EXPECT_TRUE(AtomicWriteFile(path, text).ok());
    return TokenTable::Load(path);
  };
  auto ok = load("# comment\n\n0123456789abcdef0 alice Alice Liddell\n0123456789abcdef1 bob\n");
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(ok->size(), 2);
  for (const auto& [text, says] :
       {std::pair{"0123456789abcdef0\n", ":1: no owner id"},
        std::pair{"0123456789abcdef0 alice\n0123456789abcdef1 alice\n",
                  ":2: owner id 'alice' is already on line 1"},
        std::pair{"0123456789abcdef0 a/b\n", ":1: owner ids are"},
        std::pair{"short alice\n", ":1: tokens must have at least 16 characters"},
        std::pair{"0123456789abcdef0 a\n0123456789abcdef0 b\n", ":2: duplicate token"},
        std::pair{"# only a comment\n", "no tokens"}}) {
    auto t = load(text);
    EXPECT_EQ(t.status().code(), absl::StatusCode::kInvalidArgument) << text;
    EXPECT_THAT(t.status().message(), HasSubstr(says)) << text;
  }
  std::filesystem::remove_all(dir);
}

TEST_F(ServiceTest, RemoteListenWithoutTokensIsRefused) {
  options_.listen = "0.0.0.0:0";
  auto s = DdmServer::Start(options_);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.status().message(), HasSubstr("--tokens_file"));
}

}  // namespace
}  // namespace ddm::server

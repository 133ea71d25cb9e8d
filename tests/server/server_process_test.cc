// ddm-server as a real process: SIGKILL mid-run and a restart recover every session, which then
// finishes; SIGTERM drains (streams end UNAVAILABLE, exit status 0) and the session resumes from
// the checkpoint written on the way down.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <thread>

#include "gmock/gmock.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpc_test_util.h"
#include "gtest/gtest.h"

namespace ddm::server {
namespace {

using namespace ::ddm::server::testing;  // NOLINT

class ServerProcess {
 public:
  ServerProcess(const std::string& data_dir, const std::string& port_file,
                const std::string& extra = "--workers=2")
      : port_file_(port_file) {
    std::filesystem::remove(port_file);
    pid_ = fork();
    if (pid_ == 0) {
      const std::string data = "--data_dir=" + data_dir, port = "--port_file=" + port_file;
      execl(DDM_SERVER_BINARY, DDM_SERVER_BINARY, "--listen=127.0.0.1:0", data.c_str(),
            port.c_str(), "--checkpoint_every=5", extra.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    for (int i = 0; i < 600 && port_ == 0; ++i) {
      std::ifstream in(port_file);
      if (!(in >> port_)) port_ = 0;
      if (port_ == 0) absl::SleepFor(absl::Milliseconds(50));
    }
  }
  ~ServerProcess() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }
  int port() const { return port_; }
  void Signal(int sig) { kill(pid_, sig); }
  // Sends `sig` and returns the exit status (or -signal).
  int Stop(int sig) {
    kill(pid_, sig);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
  }

 private:
  std::string port_file_;
  pid_t pid_ = -1;
  int port_ = 0;
};

class ServerProcessTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = ::ddm::server::testing::FreshTestDir("ddm_process_"); }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::unique_ptr<ServerProcess> Launch() {
    auto p = std::make_unique<ServerProcess>((dir_ / "data").string(), (dir_ / "port").string());
    EXPECT_GT(p->port(), 0) << "ddm-server did not start";
    return p;
  }
  static std::string NewSession(ddm::v1::SegmentationService::Stub& stub, int max_iterations) {
    auto up = UploadRaw(stub, SpherePhantom(40).image);
    EXPECT_TRUE(up.status.ok()) << up.status.error_message();
    auto req = SeedRequest(up.volume.volume_id(), 21, 18, 20, 4);
    auto* c = req.mutable_parameters()->mutable_convergence();
    c->set_displacement_tolerance(0);
    c->set_volume_tolerance(0);
    c->set_max_iterations(max_iterations);
    grpc::ClientContext ctx;
    ddm::v1::Session s;
    EXPECT_TRUE(stub.CreateSession(&ctx, req, &s).ok());
    return s.session_id();
  }
  static ddm::v1::Session Get(ddm::v1::SegmentationService::Stub& stub, const std::string& id) {
    grpc::ClientContext ctx;
    ddm::v1::GetSessionRequest req;
    req.set_session_id(id);
    ddm::v1::Session s;
    stub.GetSession(&ctx, req, &s);
    return s;
  }
  static void WaitForIteration(ddm::v1::SegmentationService::Stub& stub, const std::string& id,
                               int64_t iteration) {
    for (int i = 0; i < 1200 && Get(stub, id).iteration() < iteration; ++i) {
      absl::SleepFor(absl::Milliseconds(25));
    }
  }
  static StreamResult Watch(ddm::v1::SegmentationService::Stub& stub, const std::string& id) {
    grpc::ClientContext ctx;
    ddm::v1::WatchSessionRequest w;
    w.set_session_id(id);
    auto reader = stub.WatchSession(&ctx, w);
    return Drain(reader);
  }
  std::filesystem::path dir_;
};

TEST_F(ServerProcessTest, SigkillAndRestartRecoverEverySession) {
  constexpr int kIterations = 400;
  std::vector<std::string> ids;
  std::vector<std::thread> readers;
  std::vector<grpc::Status> ends(3);
  {
    auto server = Launch();
    auto stub = InsecureStub(server->port());
    for (int i = 0; i < 3; ++i) ids.push_back(NewSession(*stub, kIterations));
    for (int i = 0; i < 3; ++i) {
      readers.emplace_back([&, i] {
        grpc::ClientContext ctx;
        ddm::v1::EvolveRequest req;
        req.set_session_id(ids[i]);
        auto reader = stub->Evolve(&ctx, req);
        ends[i] = Drain(reader).status;
      });
    }
    for (const auto& id : ids) WaitForIteration(*stub, id, 12);
    EXPECT_EQ(server->Stop(SIGKILL), -SIGKILL);
    for (auto& t : readers) t.join();
  }
  for (const grpc::Status& s : ends) EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
  auto server = Launch();
  auto stub = InsecureStub(server->port());
  grpc::ClientContext ctx;
  ddm::v1::ListSessionsResponse list;
  ASSERT_TRUE(stub->ListSessions(&ctx, {}, &list).ok());
  ASSERT_EQ(list.sessions_size(), 3);
  for (const auto& s : list.sessions()) {
    EXPECT_THAT(ids, ::testing::Contains(s.session_id()));
    EXPECT_GE(s.checkpoint_iteration(), 10);  // Checkpoints every 5 iterations.
  }
  for (const auto& id : ids) {
    const StreamResult r = Watch(*stub, id);
    ASSERT_TRUE(r.status.ok()) << r.status.error_message();
    ASSERT_FALSE(r.snapshots.empty());
    EXPECT_TRUE(r.snapshots.back().final());
    EXPECT_EQ(r.snapshots.back().state(), ddm::v1::SESSION_STATE_FINISHED);
    EXPECT_EQ(r.snapshots.back().iteration(), kIterations);
  }
  // The health service answers SERVING once recovered.
  auto health = grpc::health::v1::Health::NewStub(grpc::CreateChannel(
      absl::StrCat("127.0.0.1:", server->port()), grpc::InsecureChannelCredentials()));
  grpc::ClientContext hctx;
  grpc::health::v1::HealthCheckResponse hr;
  ASSERT_TRUE(health->Check(&hctx, {}, &hr).ok());
  EXPECT_EQ(hr.status(), grpc::health::v1::HealthCheckResponse::SERVING);
}

TEST_F(ServerProcessTest, SigtermDrainsAndTheSessionResumes) {
  std::string id;
  grpc::Status end;
  int64_t last_seen = 0;
  {
    auto server = Launch();
    auto stub = InsecureStub(server->port());
    id = NewSession(*stub, 120);
    std::thread reader([&] {
      grpc::ClientContext ctx;
      ddm::v1::EvolveRequest req;
      req.set_session_id(id);
      auto r = stub->Evolve(&ctx, req);
      StreamResult result = Drain(r);
      end = result.status;
      if (!result.snapshots.empty()) last_seen = result.snapshots.back().iteration();
    });
    WaitForIteration(*stub, id, 8);
    EXPECT_EQ(server->Stop(SIGTERM), 0);
    reader.join();
  }
  EXPECT_EQ(end.error_code(), grpc::StatusCode::UNAVAILABLE) << end.error_message();
  EXPECT_GE(last_seen, 8);
  auto server = Launch();
  auto stub = InsecureStub(server->port());
  const ddm::v1::Session s = Get(*stub, id);
  EXPECT_GE(s.checkpoint_iteration(), last_seen);  // Checkpointed on the way down.
  const StreamResult r = Watch(*stub, id);
  ASSERT_TRUE(r.status.ok());
  EXPECT_EQ(r.snapshots.back().iteration(), 120);
  EXPECT_EQ(r.snapshots.back().state(), ddm::v1::SESSION_STATE_FINISHED);
}

// Edits are in the checkpoint before EditSession answers: after kill -9 the session comes back
// paused, at its revision, with the seed it was given and the surface it had.
TEST_F(ServerProcessTest, EditsSurviveSigkill) {
  std::string id;
  ddm::v1::Snapshot before;
  {
    auto server = Launch();
    auto stub = InsecureStub(server->port());
    id = NewSession(*stub, 200);
    auto edit = [&](const std::function<void(ddm::v1::Edit*)>& make) {
      grpc::ClientContext ctx;
      ddm::v1::EditSessionRequest req;
      req.set_session_id(id);
      make(req.add_edits());
      ddm::v1::EditSessionResponse r;
      const grpc::Status st = stub->EditSession(&ctx, req, &r);
      EXPECT_TRUE(st.ok()) << st.error_message();
      return r;
    };
    edit([](ddm::v1::Edit* e) { e->mutable_step()->set_iterations(4); });
    for (int i = 0; i < 1200 && Get(*stub, id).state() != ddm::v1::SESSION_STATE_PAUSED; ++i) {
      absl::SleepFor(absl::Milliseconds(25));
    }
    ASSERT_EQ(Get(*stub, id).state(), ddm::v1::SESSION_STATE_PAUSED);
    const auto r = edit([](ddm::v1::Edit* e) {
      auto* s = e->mutable_add_seed();
      s->mutable_center()->set_x(8);
      s->mutable_center()->set_y(8);
      s->mutable_center()->set_z(8);
      s->set_radius(3);
      s->set_label(2);
    });
    EXPECT_EQ(r.revision(), 2);
    before = FetchResult(*stub, id).snapshot;
    EXPECT_EQ(server->Stop(SIGKILL), -SIGKILL);
  }
  auto server = Launch();
  auto stub = InsecureStub(server->port());
  const ddm::v1::Session s = Get(*stub, id);
  EXPECT_EQ(s.state(), ddm::v1::SESSION_STATE_PAUSED);
  EXPECT_EQ(s.revision(), 2);
  EXPECT_EQ(s.iteration(), 4);
  ASSERT_EQ(s.request().seeds_size(), 2);
  EXPECT_EQ(s.request().seeds(1).label(), 2);
  const ddm::v1::Snapshot after = FetchResult(*stub, id).snapshot;
  EXPECT_EQ(after.mesh().ids_size(), before.mesh().ids_size());
  EXPECT_TRUE(std::equal(after.mesh().ids().begin(), after.mesh().ids().end(),
                         before.mesh().ids().begin()));
  EXPECT_TRUE(std::equal(after.mesh().positions().begin(), after.mesh().positions().end(),
                         before.mesh().positions().begin()));
  ASSERT_EQ(after.labels_size(), 2);
  EXPECT_EQ(after.labels(1).label(), 2);
}

// SIGHUP reloads the tokens file: the revoked token is refused, the new one accepted, the
// process keeps serving; a broken file keeps the tokens that were in force.
TEST_F(ServerProcessTest, SighupReloadsTheTokensFile) {
  const std::string tokens = (dir_ / "tokens").string();
  std::ofstream(tokens) << "alice-token-0123456789 alice\n";
  ServerProcess p((dir_ / "data").string(), (dir_ / "port").string(), "--tokens_file=" + tokens);
  ASSERT_GT(p.port(), 0);
  auto stub = InsecureStub(p.port());
  auto list = [&](const std::string& token) {
    grpc::ClientContext ctx;
    ctx.AddMetadata("authorization", "Bearer " + token);
    ddm::v1::ListSessionsResponse r;
    return stub->ListSessions(&ctx, {}, &r).error_code();
  };
  auto until = [&](const std::string& token, grpc::StatusCode code) {
    for (int i = 0; i < 400 && list(token) != code; ++i) absl::SleepFor(absl::Milliseconds(25));
    return list(token);
  };
  EXPECT_EQ(list("alice-token-0123456789"), grpc::StatusCode::OK);
  EXPECT_EQ(list("bob-token-0123456789abc"), grpc::StatusCode::UNAUTHENTICATED);
  std::ofstream(tokens) << "bob-token-0123456789abc bob\n";
  p.Signal(SIGHUP);
  EXPECT_EQ(until("bob-token-0123456789abc", grpc::StatusCode::OK), grpc::StatusCode::OK);
  EXPECT_EQ(list("alice-token-0123456789"), grpc::StatusCode::UNAUTHENTICATED);
  std::ofstream(tokens) << "bob-token-0123456789abc bob\nbroken-line-without-owner-id-0123\n";
  p.Signal(SIGHUP);
  absl::SleepFor(absl::Milliseconds(300));
  EXPECT_EQ(list("bob-token-0123456789abc"), grpc::StatusCode::OK);
  EXPECT_EQ(p.Stop(SIGTERM), 0);
}

}  // namespace
}  // namespace ddm::server

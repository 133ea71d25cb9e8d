// The live viewer's web server against a real ddm-server process, through a real HTTP client
// (cpp-httplib): the key guards every API call, events carry the latest snapshot, the mesh and
// slices parse, edits go to this page's session only, and bad requests are refused clearly.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <httplib.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "ddm/client/client.h"
#include "ddm/volume/phantoms.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "view_server.h"

namespace ddm::client {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

class ViewServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(::testing::TempDir()) /
           ("ddm_view_" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) + "_" +
            std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "web");
    std::ofstream(dir_ / "web" / "index.html") << "<!doctype html><title>t</title>";
    const fs::path port_file = dir_ / "port";
    server_ = fork();
    if (server_ == 0) {
      const std::string data = "--data_dir=" + (dir_ / "data").string();
      const std::string port = "--port_file=" + port_file.string();
      execl(DDM_SERVER_BINARY, DDM_SERVER_BINARY, "--listen=127.0.0.1:0", data.c_str(),
            port.c_str(), "--workers=2", static_cast<char*>(nullptr));
      _exit(127);
    }
    int p = 0;
    for (int i = 0; i < 600 && p == 0; ++i) {
      std::ifstream in(port_file);
      if (!(in >> p)) p = 0;
      if (p == 0) absl::SleepFor(absl::Milliseconds(50));
    }
    ASSERT_GT(p, 0) << "ddm-server did not start";
    ClientOptions o;
    o.target = absl::StrCat("127.0.0.1:", p);
    auto c = Client::Connect(o);
    ASSERT_TRUE(c.ok()) << c.status();
    client_ = *std::move(c);
    volume::PhantomOptions po;
    po.frame.size = {32, 32, 32};
    image_ = std::make_shared<const volume::Volume>(volume::TwoBallsPhantom(po).image);
    auto up = client_->UploadVolume(*image_, "balls");
    ASSERT_TRUE(up.ok()) << up.status();
    ddm::v1::CreateSessionRequest req;
    req.set_volume_id(up->volume_id());
    auto* seed = req.add_seeds();
    seed->mutable_center()->set_x(9.3);
    seed->mutable_center()->set_y(15.5);
    seed->mutable_center()->set_z(15.5);
    seed->set_radius(2.5);
    seed->set_label(1);
    auto* c2 = req.mutable_parameters()->mutable_convergence();
    c2->set_displacement_tolerance(0);
    c2->set_volume_tolerance(0);
    c2->set_max_iterations(60);
    auto s = client_->CreateSession(req);
    ASSERT_TRUE(s.ok()) << s.status();
    session_ = s->session_id();
  }
  void TearDown() override {
    viewer_.reset();
    client_.reset();
    if (server_ > 0) {
      kill(server_, SIGKILL);
      waitpid(server_, nullptr, 0);
    }
    fs::remove_all(dir_);
  }
  void StartViewer(std::shared_ptr<const volume::Volume> volume) {
    ViewOptions vo;
    vo.listen = "127.0.0.1:0";
    vo.session_id = session_;
    vo.web_dir = (dir_ / "web").string();
    vo.volume = std::move(volume);
    auto v = ViewServer::Start(client_.get(), vo);
    ASSERT_TRUE(v.ok()) << v.status();
    viewer_ = *std::move(v);
    const std::string url = viewer_->url();
    key_ = url.substr(url.find("key=") + 4);
    http_ = std::make_unique<httplib::Client>("127.0.0.1", viewer_->port());
    http_->set_read_timeout(30, 0);
  }
  httplib::Headers Keyed() const { return {{"X-DDM-Key", key_}}; }

  fs::path dir_;
  pid_t server_ = -1;
  std::unique_ptr<Client> client_;
  std::shared_ptr<const volume::Volume> image_;
  std::string session_, key_;
  std::unique_ptr<ViewServer> viewer_;
  std::unique_ptr<httplib::Client> http_;
};

TEST_F(ViewServerTest, ThePageKeyGuardsEveryApiCallAndThePageIsServed) {
  StartViewer(image_);
  auto page = http_->Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_THAT(page->body, HasSubstr("<title>t</title>"));
  for (const char* path :
       {"/api/meta", "/api/mesh", "/api/info", "/api/history", "/api/slice?view=axial&at=1,1,1"}) {
    auto r = http_->Get(path);
    ASSERT_TRUE(r) << path;
    EXPECT_EQ(r->status, 403) << path;
    auto wrong = http_->Get(path, {{"X-DDM-Key", "0123"}});
    ASSERT_TRUE(wrong);
    EXPECT_EQ(wrong->status, 403) << path;
    auto keyed = http_->Get(path, Keyed());
    ASSERT_TRUE(keyed);
    EXPECT_EQ(keyed->status, 200) << path;
  }
  // A second viewer on the same port is refused (it would otherwise share it and answer half
  // of the page's calls with its own key).
  ViewOptions again;
  again.listen = absl::StrCat("127.0.0.1:", viewer_->port());
  again.session_id = session_;
  again.web_dir = (dir_ / "web").string();
  auto second = ViewServer::Start(client_.get(), again);
  EXPECT_EQ(second.status().code(), absl::StatusCode::kUnavailable) << second.status();
  auto post = http_->Post("/api/edit", R"({"edits": [{"pause": {}}]})", "application/json");
  ASSERT_TRUE(post);
  EXPECT_EQ(post->status, 403);
  EXPECT_EQ(client_->GetSession(session_)->revision(), 0);  // The unkeyed edit did nothing.
}

TEST_F(ViewServerTest, EventsMeshAndSlicesFollowTheSession) {
  StartViewer(image_);
  // Started by an edit; the events are read until the final snapshot's.
  ddm::v1::EditSessionRequest start;
  start.set_session_id(session_);
  start.add_edits()->mutable_resume();
  ASSERT_TRUE(client_->EditSession(start).ok());
  int events = 0;
  std::string last;
  httplib::Headers h = Keyed();
  auto r = http_->Get("/api/events", h, [&](const char* data, size_t n) {
    last.append(data, n);
    for (size_t at; (at = last.find("\n\n")) != std::string::npos;) {
      const std::string message = last.substr(0, at);
      last.erase(0, at + 2);
      if (message.rfind("data: ", 0) != 0) continue;
      ++events;
      if (message.find("\"final\": true") != std::string::npos) return false;  // Done.
    }
    return true;
  });
  EXPECT_GE(events, 2);
  // The latest snapshot: the final one, its mesh and the label's measurements.
  auto meta = http_->Get("/api/meta", Keyed());
  ASSERT_TRUE(meta);
  EXPECT_THAT(meta->body, HasSubstr("\"iteration\": 60"));
  EXPECT_THAT(meta->body, HasSubstr("\"state\": \"finished\""));
  EXPECT_THAT(meta->body, HasSubstr("\"components\": 1"));
  auto mesh = http_->Get("/api/mesh", Keyed());
  ASSERT_TRUE(mesh);
  ASSERT_GE(mesh->body.size(), 28u);
  EXPECT_EQ(mesh->body.substr(0, 4), "DDMM");
  uint32_t nv, nt;
  int64_t iteration;
  std::memcpy(&nv, mesh->body.data() + 4, 4);
  std::memcpy(&nt, mesh->body.data() + 8, 4);
  std::memcpy(&iteration, mesh->body.data() + 12, 8);
  EXPECT_GT(nv, 50u);
  EXPECT_GT(nt, 100u);
  EXPECT_EQ(iteration, 60);
  EXPECT_EQ(mesh->body.size(), 28u + 12u * nv + 12u * nt + 8u * nt);
  // A reslice: its geometry, then width × height grey bytes, brighter in the ball.
  auto slice = http_->Get("/api/slice?view=axial&at=9.3,15.5,15.5", Keyed());
  ASSERT_TRUE(slice);
  ASSERT_EQ(slice->status, 200);
  uint32_t n;
  std::memcpy(&n, slice->body.data(), 4);
  const std::string json = slice->body.substr(4, n);
  std::smatch m;
  ASSERT_TRUE(std::regex_search(json, m, std::regex("\"width\": (\\d+), \"height\": (\\d+)")));
  const int w = std::stoi(m[1]), hh = std::stoi(m[2]);
  EXPECT_EQ(w, 32);
  EXPECT_EQ(hh, 32);
  ASSERT_EQ(slice->body.size(), 4 + n + static_cast<size_t>(w) * hh);
  const auto grey = [&](int c, int r) {
    return static_cast<uint8_t>(slice->body[4 + n + static_cast<size_t>(r) * w + c]);
  };
  EXPECT_GT(grey(9, 15), grey(2, 2) + 100);  // In the ball vs the background.
  // Bad slice requests name what is wrong.
  for (const char* bad : {"/api/slice?view=oblique&at=1,1,1", "/api/slice?view=axial&at=1,1",
                          "/api/slice?view=axial&at=nan,1,1", "/api/slice?view=axial"}) {
    auto b = http_->Get(bad, Keyed());
    ASSERT_TRUE(b) << bad;
    EXPECT_EQ(b->status, 400) << bad;
    EXPECT_THAT(b->body, HasSubstr("view=axial|coronal|sagittal")) << bad;
  }
}

TEST_F(ViewServerTest, EditsGoToThisSessionAndBadOnesAreRefused) {
  StartViewer(nullptr);  // No volume: no slices, edits still work.
  auto slice = http_->Get("/api/slice?view=axial&at=1,1,1", Keyed());
  ASSERT_TRUE(slice);
  EXPECT_EQ(slice->status, 404);
  EXPECT_THAT(slice->body, HasSubstr("--volume"));
  // A session id in the body is ignored: the page edits its own session.
  auto r = http_->Post("/api/edit", Keyed(),
                       R"({"sessionId": "r0-s-ffffffffffffffff", "edits": [{"pause": {}}]})",
                       "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  EXPECT_THAT(r->body, HasSubstr("{\"revision\":\"1\","));
  EXPECT_EQ(client_->GetSession(session_)->state(), ddm::v1::SESSION_STATE_PAUSED);
  // A click's seed, as the page sends it.
  r = http_->Post("/api/edit", Keyed(),
                  R"({"edits": [{"addSeed": {"center": {"x": 22.7, "y": 15.5, "z": 15.5},
                      "radius": 2.5, "label": 1}}]})",
                  "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(client_->GetSession(session_)->request().seeds_size(), 2);
  struct Bad {
    std::string body;
    int status;
    std::string says;
  };
  for (const Bad& b : std::vector<Bad>{
           {"not json", 400, "not an EditSessionRequest"},
           {R"({"edits": [{"teleport": {}}]})", 400, "not an EditSessionRequest"},
           {R"({"edits": [{"addSeed": {"center": {"x": 999, "y": 1, "z": 1}, "radius": 2,
               "label": 1}}]})",
            400, "edits[0].add_seed.center"},
           {R"({"edits": [{"rewind": {"iteration": "100000"}}]})", 400, "is not kept"},
           {R"({"edits": []})", 400, "no edit given"}}) {
    auto res = http_->Post("/api/edit", Keyed(), b.body, "application/json");
    ASSERT_TRUE(res) << b.body;
    EXPECT_EQ(res->status, b.status) << b.body << " → " << res->body;
    EXPECT_THAT(res->body, HasSubstr(b.says)) << b.body;
  }
  // A body over the limit is refused by the server before it is read.
  auto big = http_->Post("/api/edit", Keyed(), std::string(2 << 20, ' '), "application/json");
  ASSERT_TRUE(big);
  EXPECT_EQ(big->status, 413);
  EXPECT_EQ(client_->GetSession(session_)->revision(), 2);  // Only the two good edits.
}

}  // namespace
}  // namespace ddm::client

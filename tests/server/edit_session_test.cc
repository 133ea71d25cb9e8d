// EditSession against a real server on a real port: seeds painted in place (the vertices away
// from them keep their ids), parameters that turn the front round, pause/step/resume, exact
// rewinds, edits surviving a restart, concurrent editors, finished sessions evolving again, and
// bad edits that change nothing.
#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <random>
#include <set>
#include <thread>

#include "edits.h"
#include "gmock/gmock.h"
#include "grpc_test_util.h"
#include "gtest/gtest.h"
#include "server.h"

namespace ddm::server {
namespace {

using ::testing::HasSubstr;
using namespace ::ddm::server::testing;  // NOLINT

// Two bright balls of radius 8 mm in a noisy 48³ volume of 1 mm voxels, centred 20 mm apart
// on x at y = z = 24.
volume::Volume TwoBalls() {
  volume::Volume v;
  v.frame.size = {48, 48, 48};
  v.frame.spacing = {1, 1, 1};
  v.voxels.resize(v.frame.num_voxels());
  std::mt19937 rng(7);
  std::normal_distribution<float> noise(0.0f, 8.0f);
  for (int k = 0; k < 48; ++k) {
    for (int j = 0; j < 48; ++j) {
      for (int i = 0; i < 48; ++i) {
        const bool in = std::hypot(i - 14.0, j - 24.0, k - 24.0) < 8 ||
                        std::hypot(i - 34.0, j - 24.0, k - 24.0) < 8;
        v.voxels[v.frame.Offset(i, j, k)] = (in ? 100.0f : 0.0f) + noise(rng);
      }
    }
  }
  return v;
}

ddm::v1::Vec3 At(double x, double y, double z) {
  ddm::v1::Vec3 v;
  v.set_x(x);
  v.set_y(y);
  v.set_z(z);
  return v;
}

ddm::v1::Edit AddSeed(double x, double y, double z, double r, int label) {
  ddm::v1::Edit e;
  *e.mutable_add_seed()->mutable_center() = At(x, y, z);
  e.mutable_add_seed()->set_radius(r);
  e.mutable_add_seed()->set_label(label);
  return e;
}
ddm::v1::Edit Pause() {
  ddm::v1::Edit e;
  e.mutable_pause();
  return e;
}
ddm::v1::Edit Resume() {
  ddm::v1::Edit e;
  e.mutable_resume();
  return e;
}
ddm::v1::Edit Step(int n) {
  ddm::v1::Edit e;
  e.mutable_step()->set_iterations(n);
  return e;
}
ddm::v1::Edit RewindTo(int64_t iteration) {
  ddm::v1::Edit e;
  e.mutable_rewind()->set_iteration(iteration);
  return e;
}

// Vertex positions by id.
std::map<uint64_t, std::array<float, 3>> ById(const ddm::v1::Mesh& m) {
  std::map<uint64_t, std::array<float, 3>> out;
  for (int i = 0; i < m.ids_size(); ++i) {
    out[m.ids(i)] = {m.positions(3 * i), m.positions(3 * i + 1), m.positions(3 * i + 2)};
  }
  return out;
}

const ddm::v1::LabelStats* Label(const ddm::v1::Snapshot& s, int label) {
  for (const auto& l : s.labels()) {
    if (l.label() == label) return &l;
  }
  return nullptr;
}

class EditSessionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = FreshTestDir("ddm_edit_");
    options_.listen = "127.0.0.1:0";
    options_.manager.data_dir = (dir_ / "data").string();
    options_.manager.workers = 2;
    options_.manager.decoder.binary = DDM_DECODE_BINARY;
    StartServer();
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
  // A session on TwoBalls() seeded in the first ball only; `edit` (optional) adjusts the request.
  std::string NewSession(const std::function<void(ddm::v1::CreateSessionRequest*)>& edit = {}) {
    if (volume_id_.empty()) {
      auto up = UploadRaw(*stub_, TwoBalls());
      EXPECT_TRUE(up.status.ok()) << up.status.error_message();
      volume_id_ = up.volume.volume_id();
    }
    auto req = SeedRequest(volume_id_, 14, 24, 24, 4);
    req.mutable_parameters()->mutable_convergence()->set_max_iterations(300);
    if (edit) edit(&req);
    grpc::ClientContext ctx;
    ddm::v1::Session s;
    const grpc::Status st = stub_->CreateSession(&ctx, req, &s);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return s.session_id();
  }
  struct EditResult {
    grpc::Status status;
    ddm::v1::EditSessionResponse response;
  };
  EditResult Edit(const std::string& id, const std::vector<ddm::v1::Edit>& edits,
                  ddm::v1::SegmentationService::Stub* stub = nullptr,
                  std::optional<int64_t> expected_revision = std::nullopt) {
    grpc::ClientContext ctx;
    ddm::v1::EditSessionRequest req;
    req.set_session_id(id);
    for (const auto& e : edits) *req.add_edits() = e;
    if (expected_revision) req.set_expected_revision(*expected_revision);
    EditResult r;
    r.status = (stub ? stub : stub_.get())->EditSession(&ctx, req, &r.response);
    return r;
  }
  ddm::v1::Session Get(const std::string& id) {
    grpc::ClientContext ctx;
    ddm::v1::GetSessionRequest req;
    req.set_session_id(id);
    ddm::v1::Session s;
    const grpc::Status st = stub_->GetSession(&ctx, req, &s);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return s;
  }
  // Waits (up to 60 s) until the session is in `state`.
  ddm::v1::Session WaitFor(const std::string& id, ddm::v1::SessionState state) {
    ddm::v1::Session s = Get(id);
    for (int i = 0; i < 2400 && s.state() != state; ++i) {
      absl::SleepFor(absl::Milliseconds(25));
      s = Get(id);
    }
    EXPECT_EQ(s.state(), state) << s.DebugString().substr(0, 400);
    return s;
  }
  // The session's current mesh and measurements (topology included).
  ddm::v1::Snapshot Current(const std::string& id) {
    const ResultParts r = FetchResult(*stub_, id, false);
    EXPECT_TRUE(r.status.ok()) << r.status.error_message();
    return r.snapshot;
  }

  std::filesystem::path dir_;
  ServerOptions options_;
  std::unique_ptr<DdmServer> server_;
  std::unique_ptr<ddm::v1::SegmentationService::Stub> stub_;
  std::string volume_id_;
};

// A seed added to a paused session is painted in place (one more component; every vertex of
// the first ball's surface keeps its id and position), shows in the next snapshot with the new
// revision, and the resumed evolution segments both balls.
TEST_F(EditSessionTest, ASeedAddedBetweenIterationsIsOneMoreComponentInPlace) {
  const std::string id = NewSession();
  auto r = Edit(id, {Step(6)});
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  EXPECT_EQ(r.response.revision(), 1);
  ddm::v1::Session s = WaitFor(id, ddm::v1::SESSION_STATE_PAUSED);
  EXPECT_EQ(s.iteration(), 6);
  const ddm::v1::Snapshot before = Current(id);
  ASSERT_NE(Label(before, 1), nullptr);
  EXPECT_EQ(Label(before, 1)->components(), 1);
  // A stream open on the session sees the edit's snapshot.
  grpc::ClientContext wctx;
  ddm::v1::WatchSessionRequest w;
  w.set_session_id(id);
  w.mutable_snapshots()->set_topology(true);
  auto reader = stub_->WatchSession(&wctx, w);
  ddm::v1::Snapshot first;
  ASSERT_TRUE(reader->Read(&first));  // The latest one (revision 1, paused).
  EXPECT_EQ(first.revision(), 1);

  r = Edit(id, {AddSeed(34, 24, 24, 4, 1)});
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  EXPECT_EQ(r.response.revision(), 2);
  EXPECT_EQ(r.response.session().state(), ddm::v1::SESSION_STATE_PAUSED);  // Still paused.
  EXPECT_EQ(r.response.session().request().seeds_size(), 2);
  ddm::v1::Snapshot shown;
  ASSERT_TRUE(reader->Read(&shown));
  EXPECT_EQ(shown.revision(), 2);
  EXPECT_EQ(shown.iteration(), 6);  // Between iterations: none ran.
  ASSERT_NE(Label(shown, 1), nullptr);
  EXPECT_EQ(Label(shown, 1)->components(), 2);
  // In place: the first ball's vertices (all > 12 mm from the new seed) kept ids and positions.
  const auto old = ById(before.mesh()), now = ById(shown.mesh());
  int kept = 0;
  for (const auto& [vid, p] : old) {
    auto it = now.find(vid);
    ASSERT_NE(it, now.end()) << "vertex " << vid << " is gone";
    EXPECT_EQ(it->second, p);
    ++kept;
  }
  EXPECT_GT(kept, 100);
  wctx.TryCancel();
  reader->Finish().IgnoreError();

  r = Edit(id, {Resume()});
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  s = WaitFor(id, ddm::v1::SESSION_STATE_FINISHED);
  EXPECT_EQ(s.stop_reason(), ddm::v1::STOP_REASON_CONVERGED);
  const ddm::v1::Snapshot end = Current(id);
  ASSERT_NE(Label(end, 1), nullptr);
  EXPECT_EQ(Label(end, 1)->components(), 2);
  const double ball = 4.0 / 3.0 * M_PI * 512;
  EXPECT_NEAR(Label(end, 1)->volume(), 2 * ball, 0.2 * 2 * ball);
}

// A balloon that inflates, then (an edit) deflates: the front turns round.
TEST_F(EditSessionTest, AParameterChangeTurnsTheFrontRound) {
  const std::string id = NewSession([](ddm::v1::CreateSessionRequest* req) {
    auto* f = req->mutable_parameters()->mutable_forces();
    f->set_region_weight(0);
    auto* b = f->add_balloon();
    b->set_label(1);
    b->set_speed(1.0);
    req->mutable_parameters()->set_grow_seeds(false);
    req->mutable_parameters()->set_automatic_levels(false);
  });
  auto volume = [&] { return Label(Current(id), 1)->volume(); };
  ASSERT_TRUE(Edit(id, {Step(4)}).status.ok());
  WaitFor(id, ddm::v1::SESSION_STATE_PAUSED);
  const double v4 = volume();
  ASSERT_TRUE(Edit(id, {Step(4)}).status.ok());
  WaitFor(id, ddm::v1::SESSION_STATE_PAUSED);
  const double v8 = volume();
  EXPECT_GT(v8, v4 * 1.05);  // Inflating.
  ddm::v1::Edit e;
  auto* b = e.mutable_set_parameters()->mutable_parameters()->mutable_forces()->add_balloon();
  b->set_label(1);
  b->set_speed(-1.0);
  auto r = Edit(id, {e, Step(4)});
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  ASSERT_EQ(r.response.session().request().parameters().forces().balloon_size(), 1);
  EXPECT_EQ(r.response.session().request().parameters().forces().balloon(0).speed(), -1.0);
  WaitFor(id, ddm::v1::SESSION_STATE_PAUSED);
  EXPECT_LT(volume(), v8 * 0.95);  // Deflating.
  EXPECT_EQ(Get(id).iteration(), 12);
}

// A rewind returns exactly the surface of the earlier iteration (ids and positions).
TEST_F(EditSessionTest, ARewindReturnsTheExactEarlierSurface) {
  const std::string id = NewSession();
  ASSERT_TRUE(Edit(id, {Step(5)}).status.ok());
  WaitFor(id, ddm::v1::SESSION_STATE_PAUSED);
  const ddm::v1::Snapshot at5 = Current(id);
  ASSERT_EQ(at5.iteration(), 5);
  ASSERT_TRUE(Edit(id, {Step(7)}).status.ok());
  ddm::v1::Session s = WaitFor(id, ddm::v1::SESSION_STATE_PAUSED);
  ASSERT_EQ(s.iteration(), 12);
  EXPECT_LE(s.rewind_from_iteration(), 5);
  EXPECT_NE(ById(Current(id).mesh()), ById(at5.mesh()));
  auto r = Edit(id, {RewindTo(5)});
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  const ddm::v1::Snapshot back = Current(id);
  EXPECT_EQ(ById(back.mesh()), ById(at5.mesh()));
  EXPECT_EQ(back.iteration(), 12);  // Iterations count on.
  EXPECT_EQ(back.revision(), r.response.revision());
  // And on from there, the same iterations as the first time (the parameters did not change).
  // Outside the ring: refused, nothing changes.
  for (int64_t bad : {-1, 1000}) {
    auto b = Edit(id, {RewindTo(bad)});
    EXPECT_EQ(b.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(b.status.error_message(), HasSubstr("edits[0].rewind.iteration"));
  }
  EXPECT_EQ(Get(id).revision(), r.response.revision());
}

// Bad edits are INVALID_ARGUMENT naming the field, and change nothing (a valid edit before a bad
// one in the same call included).
TEST_F(EditSessionTest, BadEditsNameTheFieldAndChangeNothing) {
  const std::string id = NewSession();
  ASSERT_TRUE(Edit(id, {Pause()}).status.ok());
  const ddm::v1::Snapshot before = Current(id);
  const int64_t revision = Get(id).revision();
  ddm::v1::Edit no_center;
  no_center.mutable_add_seed()->set_radius(2);
  no_center.mutable_add_seed()->set_label(1);
  ddm::v1::Edit bad_erase;
  *bad_erase.mutable_erase()->mutable_center() = At(20, 20, 20);
  bad_erase.mutable_erase()->set_radius(-1);
  ddm::v1::Edit fixed;
  fixed.mutable_set_parameters()->mutable_parameters()->set_edge_length(3);
  ddm::v1::Edit bad_clear;
  bad_clear.mutable_set_parameters()->add_clear("forces.no_such_field");
  ddm::v1::Edit bad_window;
  bad_window.mutable_set_parameters()->mutable_parameters()->mutable_convergence()->set_window(0);
  ddm::v1::Edit too_many_steps = Step(kMaxStepIterations + 1);
  ddm::v1::Edit none;
  struct Case {
    std::vector<ddm::v1::Edit> edits;
    std::string field;
  };
  const std::vector<Case> cases = {
      {{AddSeed(100, 24, 24, 4, 1)}, "edits[0].add_seed.center"},
      {{AddSeed(20, 24, 24, 4, 1), AddSeed(20, 24, 24, 0, 1)}, "edits[1].add_seed.radius"},
      {{AddSeed(20, 24, 24, 4, 0)}, "edits[0].add_seed.label"},
      {{AddSeed(20, 24, 24, 4, 1), no_center}, "edits[1].add_seed.center"},
      {{AddSeed(20, 24, 24, 4, 1), bad_erase}, "edits[1].erase.radius"},
      {{fixed}, "edits[0].set_parameters.parameters.edge_length"},
      {{bad_clear}, "edits[0].set_parameters.clear[0]"},
      {{bad_window}, "edits[0]: parameters.convergence.window"},
      {{too_many_steps}, "edits[0].step.iterations"},
      {{none}, "edits[0]: no edit set"},
      {{}, "edits: no edit given"},
  };
  for (const Case& c : cases) {
    auto r = Edit(id, c.edits);
    EXPECT_EQ(r.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << c.field << ": " << r.status.error_message();
    EXPECT_THAT(r.status.error_message(), HasSubstr(c.field));
  }
  // Another revision than the caller's: ABORTED.
  auto r = Edit(id, {AddSeed(34, 24, 24, 4, 1)}, nullptr, revision + 5);
  EXPECT_EQ(r.status.error_code(), grpc::StatusCode::ABORTED);
  // Unknown session.
  EXPECT_EQ(Edit("r0-s-0123456789abcdef", {Pause()}).status.error_code(),
            grpc::StatusCode::NOT_FOUND);
  const ddm::v1::Session s = Get(id);
  EXPECT_EQ(s.revision(), revision);
  EXPECT_EQ(s.request().seeds_size(), 1);
  EXPECT_EQ(ById(Current(id).mesh()), ById(before.mesh()));
}

// Two clients editing at once get distinct revisions, each client's in increasing order, while
// the session evolves: the worker, which takes the session's lock again right after each
// iteration, lets waiting edits in first (they once waited until the session ended).
TEST_F(EditSessionTest, ConcurrentEditorsGetDistinctOrderedRevisions) {
  const std::string id = NewSession([](ddm::v1::CreateSessionRequest* req) {
    auto* c = req->mutable_parameters()->mutable_convergence();
    c->set_displacement_tolerance(0);  // Never converges: it runs until the cap.
    c->set_volume_tolerance(0);
    c->set_max_iterations(2000);
  });
  ASSERT_TRUE(Edit(id, {Resume()}).status.ok());  // Evolving while they edit.
  constexpr int kEach = 8;
  std::vector<int64_t> seen[2];
  std::vector<std::thread> editors;
  for (int c = 0; c < 2; ++c) {
    editors.emplace_back([&, c] {
      auto stub = InsecureStub(server_->port());
      for (int i = 0; i < kEach; ++i) {
        ddm::v1::Edit e;
        e.mutable_set_parameters()->mutable_parameters()->mutable_forces()->set_curvature_weight(
            0.2 + 0.01 * (c * kEach + i));
        auto r = Edit(id, {e}, stub.get());
        ASSERT_TRUE(r.status.ok()) << r.status.error_message();
        EXPECT_NE(r.response.session().state(), ddm::v1::SESSION_STATE_FINISHED);
        seen[c].push_back(r.response.revision());
      }
    });
  }
  for (auto& t : editors) t.join();
  std::set<int64_t> all;
  for (int c = 0; c < 2; ++c) {
    ASSERT_EQ(seen[c].size(), static_cast<size_t>(kEach));
    EXPECT_TRUE(std::is_sorted(seen[c].begin(), seen[c].end()));
    all.insert(seen[c].begin(), seen[c].end());
  }
  EXPECT_EQ(all.size(), 2u * kEach);
  EXPECT_EQ(*all.begin(), 2);  // After the resume's revision 1.
  EXPECT_EQ(*all.rbegin(), 1 + 2 * kEach);
  const ddm::v1::Session s = Get(id);
  EXPECT_EQ(s.revision(), 1 + 2 * kEach);
  EXPECT_LT(s.iteration(), 2000);  // All of them while it ran.
}

// A cancel right after a pause ends the session (the worker, still on it, ends a cancelled
// session before it parks a paused one); a pause of a finished session keeps its snapshot final,
// so a new stream gets it and ends.
TEST_F(EditSessionTest, ACancelAfterAPauseEndsTheSessionAndAPausedEndStaysFinal) {
  const std::string id = NewSession([](ddm::v1::CreateSessionRequest* req) {
    auto* c = req->mutable_parameters()->mutable_convergence();
    c->set_displacement_tolerance(0);
    c->set_volume_tolerance(0);
    c->set_max_iterations(2000);
  });
  ASSERT_TRUE(Edit(id, {Resume()}).status.ok());
  absl::SleepFor(absl::Milliseconds(200));  // Running.
  ASSERT_TRUE(Edit(id, {Pause()}).status.ok());
  {
    grpc::ClientContext ctx;
    ddm::v1::CancelSessionRequest c;
    c.set_session_id(id);
    ddm::v1::Session out;
    ASSERT_TRUE(stub_->CancelSession(&ctx, c, &out).ok());
    EXPECT_EQ(out.state(), ddm::v1::SESSION_STATE_CANCELLED);
  }
  EXPECT_EQ(Get(id).state(), ddm::v1::SESSION_STATE_CANCELLED);
  auto r = Edit(id, {Pause()});  // Ended, paused: it stays ended, at a new revision.
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  EXPECT_EQ(r.response.session().state(), ddm::v1::SESSION_STATE_CANCELLED);
  grpc::ClientContext wctx;
  wctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  ddm::v1::WatchSessionRequest w;
  w.set_session_id(id);
  auto reader = stub_->WatchSession(&wctx, w);
  const StreamResult watched = Drain(reader);
  ASSERT_TRUE(watched.status.ok()) << watched.status.error_message();
  ASSERT_FALSE(watched.snapshots.empty());
  EXPECT_TRUE(watched.snapshots.back().final());
  EXPECT_EQ(watched.snapshots.back().revision(), r.response.revision());
}

// A server that keeps no states refuses rewinds, naming the flag.
TEST_F(EditSessionTest, NoRewindsWithoutTheRing) {
  server_.reset();
  options_.manager.rewind_depth = 0;
  StartServer();
  volume_id_.clear();
  const std::string id = NewSession();
  auto r = Edit(id, {RewindTo(0)});
  EXPECT_EQ(r.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(r.status.error_message(), HasSubstr("--rewind_depth 0"));
  EXPECT_EQ(Get(id).rewind_from_iteration(), -1);
}

// A finished session that is edited evolves again; a restart keeps the edits and the pause.
TEST_F(EditSessionTest, AFinishedSessionEditedEvolvesAgainAndARestartKeepsTheEdits) {
  const std::string id = NewSession();
  ASSERT_TRUE(Edit(id, {Resume()}).status.ok());
  WaitFor(id, ddm::v1::SESSION_STATE_FINISHED);
  EXPECT_EQ(Label(Current(id), 1)->components(), 1);
  auto r = Edit(id, {AddSeed(34, 24, 24, 4, 2)});  // A second material.
  ASSERT_TRUE(r.status.ok()) << r.status.error_message();
  EXPECT_NE(r.response.session().state(), ddm::v1::SESSION_STATE_FINISHED);
  ddm::v1::Session s = WaitFor(id, ddm::v1::SESSION_STATE_FINISHED);
  const ddm::v1::Snapshot end = Current(id);
  ASSERT_NE(Label(end, 2), nullptr);
  const double ball = 4.0 / 3.0 * M_PI * 512;
  EXPECT_NEAR(Label(end, 2)->volume(), ball, 0.2 * ball);
  // Paused with an edit applied, then the server restarts: both are still there.
  ASSERT_TRUE(Edit(id, {Pause(), AddSeed(24, 40, 24, 3, 3)}).status.ok());
  const ddm::v1::Snapshot paused = Current(id);
  const int64_t revision = Get(id).revision();
  server_.reset();
  StartServer();
  s = Get(id);
  EXPECT_EQ(s.state(), ddm::v1::SESSION_STATE_PAUSED);
  EXPECT_EQ(s.revision(), revision);
  EXPECT_EQ(s.request().seeds_size(), 3);
  const ddm::v1::Snapshot after = Current(id);
  EXPECT_EQ(ById(after.mesh()), ById(paused.mesh()));
  EXPECT_NE(Label(after, 3), nullptr);
}

}  // namespace
}  // namespace ddm::server

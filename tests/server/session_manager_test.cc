// The session manager without gRPC: uploads, sessions on workers, slow subscribers, cancel,
// limits, ownership, idle eviction, and exact resumption after a restart.
#include "session_manager.h"

#include <filesystem>
#include <thread>

#include "ddm/engine/metrics.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "proto_convert.h"
#include "server_test_util.h"

namespace ddm::server {
namespace {

using ::testing::HasSubstr;
using testing::Int16Payload;
using testing::RawHeader;
using testing::SeedRequest;
using testing::SpherePhantom;

class SessionManagerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::ddm::server::testing::FreshTestDir("ddm_manager_");
    options_.data_dir = dir_.string();
    options_.workers = 2;
    options_.decoder.binary = DDM_DECODE_BINARY;
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::unique_ptr<SessionManager> OpenManager() {
    auto m = SessionManager::Open(options_);
    EXPECT_TRUE(m.ok()) << m.status();
    return m.ok() ? *std::move(m) : nullptr;
  }

  std::string Upload(SessionManager& m, const volume::Volume& v, const std::string& owner = "") {
    const std::string payload = Int16Payload(v);
    auto up =
        m.volumes().BeginUpload(owner, RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, payload));
    EXPECT_TRUE(up.ok()) << up.status();
    for (size_t at = 0; at < payload.size(); at += VolumeStore::kMaxChunkBytes) {
      EXPECT_TRUE(
          (*up)->Append(absl::string_view(payload).substr(at, VolumeStore::kMaxChunkBytes)).ok());
    }
    auto vol = (*up)->Commit();
    EXPECT_TRUE(vol.ok()) << vol.status();
    return vol.ok() ? vol->volume_id() : "";
  }

  std::string CreateSession(SessionManager& m, const std::string& volume_id,
                            const std::string& owner = "", int max_iterations = 0) {
    auto req = SeedRequest(volume_id, 21, 18, 20, 4);
    if (max_iterations > 0)
      req.mutable_parameters()->mutable_convergence()->set_max_iterations(max_iterations);
    auto spec = SpecFromRequest(req, options_.limits);
    EXPECT_TRUE(spec.ok()) << spec.status();
    auto s = m.Create(owner, *spec);
    EXPECT_TRUE(s.ok()) << s.status();
    return s.ok() ? s->session_id() : "";
  }

  std::filesystem::path dir_;
  ManagerOptions options_;
};

TEST_F(SessionManagerTest, SessionEvolvesToTheRightAnswer) {
  auto m = OpenManager();
  const volume::Phantom ph = SpherePhantom(40);
  const std::string vid = Upload(*m, ph.image);
  EXPECT_EQ(vid.rfind("r0-v-", 0), 0u);
  const std::string sid = CreateSession(*m, vid);
  EXPECT_EQ(sid.rfind("r0-s-", 0), 0u);
  auto session = m->Find("", sid);
  ASSERT_TRUE(session.ok());
  EXPECT_EQ((*session)->state(), ddm::v1::SESSION_STATE_CREATED);
  ASSERT_TRUE(m->Start("", sid).ok());
  auto last = (*session)->buffer().WaitFor(1 << 30, absl::Seconds(120));
  ASSERT_NE(last, nullptr);
  EXPECT_TRUE(last->final);
  EXPECT_EQ(last->state, ddm::v1::SESSION_STATE_FINISHED);
  EXPECT_EQ(last->stop_reason, ddm::v1::STOP_REASON_CONVERGED);
  auto result = m->Result("", sid, true);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_TRUE(result->labels.frame.SameGrid(ph.truth.frame));
  auto dice = engine::DiceScores(result->labels, ph.truth);
  ASSERT_TRUE(dice.ok() && dice->size() == 1);
  EXPECT_GT((*dice)[0].dice, 0.95);
  const ddm::v1::Session info = (*session)->Info();
  EXPECT_EQ(info.iteration(), last->iteration());
  EXPECT_EQ(info.checkpoint_iteration(), last->iteration());  // Checkpointed at the end.
}

TEST_F(SessionManagerTest, SlowSubscriberNeverHoldsTheEvolutionBack) {
  auto m = OpenManager();
  const std::string vid = Upload(*m, SpherePhantom(40).image);
  const std::string sid = CreateSession(*m, vid);
  auto session = m->Find("", sid);
  ASSERT_TRUE(session.ok());
  // A subscriber that is woken up but never reads.
  std::atomic<int> wakes{0};
  const uint64_t h = (*session)->buffer().Subscribe([&](const auto&, bool) { ++wakes; });
  ASSERT_TRUE(m->Start("", sid).ok());
  auto last = (*session)->buffer().WaitFor(1 << 30, absl::Seconds(120));
  ASSERT_NE(last, nullptr);
  EXPECT_TRUE(last->final);
  // Every iteration woke it; the buffer holds one snapshot: reading now skips to the final one.
  EXPECT_GE(wakes.load(), last->iteration());
  EXPECT_GT(last->iteration(), 5);
  EXPECT_EQ((*session)->buffer().Latest(), last);
  (*session)->buffer().Unsubscribe(h);
}

// The end of a session is seen the same way from every side: a subscriber that receives the
// final snapshot finds the session ended, and a poller that finds it ended finds the final
// snapshot (the state is not changed before the final snapshot is published, nor after).
TEST_F(SessionManagerTest, EndedStateAndFinalSnapshotAreSeenTogether) {
  auto m = OpenManager();
  const std::string vid = Upload(*m, SpherePhantom(32).image);
  for (int round = 0; round < 3; ++round) {
    const std::string sid = CreateSession(*m, vid, "", 15 + round);
    auto session = m->Find("", sid);
    ASSERT_TRUE(session.ok());
    std::atomic<int> final_seen_while_active{0}, finals{0};
    const uint64_t h = (*session)->buffer().Subscribe([&](const auto& latest, bool) {
      if (latest && latest->final) {
        ++finals;
        if (!(*session)->ended()) ++final_seen_while_active;
      }
    });
    ASSERT_TRUE(m->Start("", sid).ok());
    int ended_without_final = 0, polls = 0;
    while (true) {
      const ddm::v1::Session info = (*session)->Info();
      ++polls;
      if (info.state() == ddm::v1::SESSION_STATE_FINISHED) {
        const auto latest = (*session)->buffer().Latest();
        if (!latest || !latest->final || info.iteration() != 15 + round) ++ended_without_final;
        break;
      }
      ASSERT_LT(polls, 10'000'000);
    }
    // The subscribers are woken after the state and the final snapshot change together (outside
    // the session's lock), so the poller can get here first: wait for the wake-up (10 s at most).
    for (int i = 0; i < 10'000 && finals.load() == 0; ++i) absl::SleepFor(absl::Milliseconds(1));
    (*session)->buffer().Unsubscribe(h);
    EXPECT_EQ(ended_without_final, 0);
    EXPECT_EQ(final_seen_while_active.load(), 0);
    EXPECT_EQ(finals.load(), 1);
  }
}

TEST_F(SessionManagerTest, CancelStopsARunningSession) {
  auto m = OpenManager();
  const std::string vid = Upload(*m, SpherePhantom(40).image);
  auto req = SeedRequest(vid, 21, 18, 20, 4);
  // Converges never: tolerances zero, many iterations.
  auto* c = req.mutable_parameters()->mutable_convergence();
  c->set_displacement_tolerance(0);
  c->set_volume_tolerance(0);
  c->set_max_iterations(5000);
  auto spec = SpecFromRequest(req, options_.limits);
  ASSERT_TRUE(spec.ok());
  auto created = m->Create("", *spec);
  ASSERT_TRUE(created.ok());
  const std::string sid = created->session_id();
  ASSERT_TRUE(m->Start("", sid).ok());
  auto session = *m->Find("", sid);
  ASSERT_NE(session->buffer().WaitFor(3, absl::Seconds(60)), nullptr);
  auto cancelled = m->Cancel("", sid);
  ASSERT_TRUE(cancelled.ok());
  EXPECT_EQ(cancelled->state(), ddm::v1::SESSION_STATE_CANCELLED);
  EXPECT_LT(cancelled->iteration(), 5000);
  auto last = session->buffer().Latest();
  EXPECT_TRUE(last->final);
  for (int i = 0; i < 100 && m->active_sessions() > 0; ++i) absl::SleepFor(absl::Milliseconds(10));
  EXPECT_EQ(m->active_sessions(), 0);
  // The model stays available.
  EXPECT_TRUE(m->Result("", sid, true).ok());
}

TEST_F(SessionManagerTest, OtherOwnersSeeNothing) {
  auto m = OpenManager();
  const std::string vid = Upload(*m, SpherePhantom(24).image, "alice");
  auto req = SeedRequest(vid, 12, 12, 12, 3);
  auto spec = SpecFromRequest(req, options_.limits);
  ASSERT_TRUE(spec.ok());
  // Bob cannot build on Alice's volume, nor see her session.
  EXPECT_EQ(m->Create("bob", *spec).status().code(), absl::StatusCode::kNotFound);
  auto s = m->Create("alice", *spec);
  ASSERT_TRUE(s.ok()) << s.status();
  const std::string sid = s->session_id();
  EXPECT_EQ(m->Find("bob", sid).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(m->Start("bob", sid).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(m->Cancel("bob", sid).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(m->Delete("bob", sid).code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(m->Result("bob", sid, false).status().code(), absl::StatusCode::kNotFound);
  EXPECT_TRUE(m->List("bob").empty());
  EXPECT_TRUE(m->volumes().List("bob").empty());
  EXPECT_EQ(m->List("alice").size(), 1u);
  EXPECT_EQ(m->DeleteVolume("bob", vid).code(), absl::StatusCode::kNotFound);
  // Alice's volume is in use until her session goes.
  EXPECT_EQ(m->DeleteVolume("alice", vid).code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_TRUE(m->Delete("alice", sid).ok());
  EXPECT_TRUE(m->DeleteVolume("alice", vid).ok());
  EXPECT_FALSE(std::filesystem::exists(dir_ / "volumes" / vid));
  EXPECT_FALSE(std::filesystem::exists(dir_ / "sessions" / sid));
}

// CreateSession(V) racing DeleteVolume(V): never both succeed (an acknowledged session whose
// volume is gone was FAILED after a restart); once the session is deleted, so can the volume be.
TEST_F(SessionManagerTest, AVolumeInUseCannotBeDeleted) {
  auto m = OpenManager();
  const volume::Volume image = SpherePhantom(32).image;
  int created = 0, deleted = 0;
  for (int round = 0; round < 12; ++round) {
    const std::string vid = Upload(*m, image);
    auto spec = SpecFromRequest(SeedRequest(vid, 16, 16, 16, 4), options_.limits);
    ASSERT_TRUE(spec.ok());
    absl::StatusOr<ddm::v1::Session> session;
    std::thread create([&] { session = m->Create("", *spec); });
    absl::Status del;
    // Delete at some point during the creation (the later rounds wait longer).
    absl::SleepFor(absl::Milliseconds(round * 3));
    del = m->DeleteVolume("", vid);
    create.join();
    EXPECT_FALSE(session.ok() && del.ok()) << "round " << round;
    if (session.ok()) {
      ++created;
      EXPECT_EQ(del.code(), absl::StatusCode::kFailedPrecondition) << del;
      EXPECT_TRUE(m->volumes().Get("", vid).ok());
      ASSERT_TRUE(m->Delete("", session->session_id()).ok());
      EXPECT_TRUE(m->DeleteVolume("", vid).ok());
    } else {
      ++deleted;
      EXPECT_TRUE(del.ok()) << del;
      EXPECT_EQ(session.status().code(), absl::StatusCode::kNotFound) << session.status();
    }
  }
  EXPECT_GT(created, 0);
}

TEST_F(SessionManagerTest, UploadErrorsNameTheFieldAndLeaveNothing) {
  options_.limits.max_volume_dim = 64;
  options_.limits.max_storage_bytes = 24 * 24 * 24 * 2 + 100;  // Room for one 24³ int16 volume.
  auto m = OpenManager();
  const volume::Volume v = SpherePhantom(24).image;
  const std::string payload = Int16Payload(v);
  auto header = RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, payload);
  auto begin = [&](const ddm::v1::UploadHeader& h) { return m->volumes().BeginUpload("", h); };
  {  // Wrong size for the grid.
    auto h = header;
    h.set_total_bytes(payload.size() - 2);
    auto up = begin(h);
    EXPECT_EQ(up.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(up.status().message(), HasSubstr("header.total_bytes"));
  }
  {  // Bad dims.
    auto h = header;
    h.mutable_grid()->set_size(1, 0);
    EXPECT_THAT(begin(h).status().message(), HasSubstr("header.grid.size[1]"));
    h.mutable_grid()->set_size(1, 100);
    EXPECT_EQ(begin(h).status().code(), absl::StatusCode::kResourceExhausted);
  }
  {  // Unknown pixel type.
    auto h = header;
    h.set_pixel_type(static_cast<ddm::v1::PixelType>(42));
    EXPECT_THAT(begin(h).status().message(), HasSubstr("header.pixel_type"));
  }
  {  // Bad checksum: detected at the end, nothing stored.
    auto h = header;
    std::string digest = h.sha256();
    digest[0] ^= 1;
    h.set_sha256(digest);
    auto up = begin(h);
    ASSERT_TRUE(up.ok());
    ASSERT_TRUE((*up)->Append(payload).ok());
    auto r = (*up)->Commit();
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(r.status().message(), HasSubstr("header.sha256"));
  }
  {  // More bytes than announced.
    auto up = begin(header);
    ASSERT_TRUE(up.ok());
    ASSERT_TRUE((*up)->Append(payload).ok());
    EXPECT_THAT((*up)->Append("xx").message(), HasSubstr("chunk"));
  }
  {  // Aborted half-way: the temp file goes with it.
    auto up = begin(header);
    ASSERT_TRUE(up.ok());
    ASSERT_TRUE((*up)->Append(payload.substr(0, 1000)).ok());
  }
  EXPECT_TRUE(std::filesystem::is_empty(dir_ / "tmp"));
  EXPECT_TRUE(std::filesystem::is_empty(dir_ / "volumes"));
  // Uploads in progress count against the storage limit: a second concurrent one is refused
  // (they reached 2.4× the limit in tmp/); the first, finished, fits; an abandoned one frees
  // its share.
  {
    auto first = begin(header);
    ASSERT_TRUE(first.ok());
    auto second = begin(header);
    EXPECT_EQ(second.status().code(), absl::StatusCode::kResourceExhausted);
    EXPECT_THAT(second.status().message(), HasSubstr("uploads in progress"));
  }
  {  // A file-format upload announcing 2^64 - 1 bytes is over max_volume_bytes, not -1 bytes.
    ddm::v1::UploadHeader h;
    h.set_format(ddm::v1::VOLUME_FORMAT_NIFTI);
    h.set_total_bytes(~uint64_t{0});
    h.set_sha256(std::string(32, 'x'));
    auto up = begin(h);
    EXPECT_EQ(up.status().code(), absl::StatusCode::kResourceExhausted);
    EXPECT_THAT(up.status().message(), HasSubstr("max_volume_bytes"));
  }
  {  // Names have a size limit.
    auto h = header;
    h.set_name(std::string(kMaxNameBytes + 1, 'n'));
    EXPECT_THAT(begin(h).status().message(), HasSubstr("header.name"));
    auto req = SeedRequest("r0-v-00", 1, 1, 1, 1);
    req.set_name(std::string(50 << 20, 'n'));
    auto spec = SpecFromRequest(req, options_.limits);
    EXPECT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(spec.status().message(), HasSubstr("name"));
    req.set_name(std::string("\x1b[31m../etc\n", 12));
    EXPECT_THAT(SpecFromRequest(req, options_.limits).status().message(),
                HasSubstr("control characters"));
    h.set_name("ok\r\nforged log line");
    EXPECT_THAT(begin(h).status().message(), HasSubstr("control characters"));
    // C1 controls (CSI) and bidirectional overrides too; other UTF-8 is a name like any.
    for (const char* bad : {"csi \u009b31m", "head\u202egpj.exe", "\xff\xfe"}) {
      h.set_name(bad);
      EXPECT_THAT(begin(h).status().message(), HasSubstr("bidirectional overrides")) << bad;
      req.set_name(bad);
      EXPECT_THAT(SpecFromRequest(req, options_.limits).status().message(),
                  HasSubstr("bidirectional overrides"))
          << bad;
    }
    h.set_name("Kopf Müller \u0645\u062e");  // Arabic letters are right-to-left, not overrides.
    auto named = begin(h);
    EXPECT_TRUE(named.ok()) << named.status();
  }
  // One volume fits; the second exceeds the storage limit.
  EXPECT_FALSE(Upload(*m, v).empty());
  auto up = begin(header);
  EXPECT_EQ(up.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_TRUE(std::filesystem::is_empty(dir_ / "tmp"));
}

// Per-owner quotas beside the global caps: one token at its quota does not lock others out.
TEST_F(SessionManagerTest, PerOwnerQuotasLeaveRoomForOthers) {
  options_.limits.max_sessions_per_owner = 2;
  options_.limits.max_storage_bytes_per_owner = 2 * 24 * 24 * 24 * 2 + 100;  // Two 24³ int16.
  auto m = OpenManager();
  const volume::Volume v = SpherePhantom(24).image;
  const std::string a1 = Upload(*m, v, "alice");
  volume::Volume other = v;  // Other bytes (the same ones would be the same volume).
  other.voxels[0] += 7;
  ASSERT_FALSE(Upload(*m, other, "alice").empty());
  const std::string payload = Int16Payload(v);
  auto third =
      m->volumes().BeginUpload("alice", RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, payload));
  EXPECT_EQ(third.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(third.status().message(), HasSubstr("max_storage_bytes_per_owner"));
  const std::string b1 = Upload(*m, v, "bob");
  EXPECT_FALSE(b1.empty());
  for (int i = 0; i < 2; ++i) EXPECT_FALSE(CreateSession(*m, a1, "alice").empty());
  auto spec = SpecFromRequest(SeedRequest(a1, 12, 12, 12, 3), options_.limits);
  ASSERT_TRUE(spec.ok());
  auto over = m->Create("alice", *spec);
  EXPECT_EQ(over.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(over.status().message(), HasSubstr("max_sessions_per_owner"));
  EXPECT_FALSE(CreateSession(*m, b1, "bob").empty());
}

TEST_F(SessionManagerTest, SessionLimitAndIdleEviction) {
  options_.limits.max_sessions = 2;
  options_.idle_ttl_seconds = 0.3;
  auto m = OpenManager();
  const std::string vid = Upload(*m, SpherePhantom(24).image);
  auto spec = SpecFromRequest(SeedRequest(vid, 12, 12, 12, 3), options_.limits);
  ASSERT_TRUE(spec.ok());
  ASSERT_TRUE(m->Create("", *spec).ok());
  ASSERT_TRUE(m->Create("", *spec).ok());
  auto third = m->Create("", *spec);
  EXPECT_EQ(third.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(third.status().message(), HasSubstr("max_sessions"));
  // Caps above the server's limits are refused at creation.
  auto req = SeedRequest(vid, 12, 12, 12, 3);
  req.mutable_parameters()->mutable_convergence()->set_max_vertices(options_.limits.max_vertices +
                                                                    1);
  auto over = SpecFromRequest(req, options_.limits);
  EXPECT_EQ(over.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(over.status().message(), HasSubstr("parameters.convergence.max_vertices"));
  // Unused sessions go after the TTL.
  for (int i = 0; i < 100 && !m->List("").empty(); ++i) absl::SleepFor(absl::Milliseconds(50));
  EXPECT_TRUE(m->List("").empty());
  EXPECT_TRUE(m->Create("", *spec).ok());
}

TEST_F(SessionManagerTest, RestartResumesExactlyFromTheCheckpoint) {
  options_.checkpoint_every = 4;
  const volume::Phantom ph = SpherePhantom(40);
  // The uninterrupted run.
  ddm::v1::Session reference;
  std::shared_ptr<const SnapshotEntry> reference_last;
  std::string vid;
  {
    auto m = OpenManager();
    vid = Upload(*m, ph.image);
    const std::string sid = CreateSession(*m, vid);
    ASSERT_TRUE(m->Start("", sid).ok());
    auto s = *m->Find("", sid);
    reference_last = s->buffer().WaitFor(1 << 30, absl::Seconds(120));
    ASSERT_NE(reference_last, nullptr);
    reference = s->Info();
    ASSERT_TRUE(m->Delete("", sid).ok());
  }
  // The same session interrupted by a shutdown mid-run, then resumed by a new manager.
  std::string sid;
  int64_t at_shutdown = 0;
  {
    auto m = OpenManager();
    sid = CreateSession(*m, vid);
    ASSERT_TRUE(m->Start("", sid).ok());
    auto s = *m->Find("", sid);
    ASSERT_NE(s->buffer().WaitFor(7, absl::Seconds(60)), nullptr);
    m->Shutdown();
    at_shutdown = s->Info().checkpoint_iteration();
    EXPECT_GE(at_shutdown, 7);
    EXPECT_LT(at_shutdown, reference.iteration());
  }
  auto m = OpenManager();
  auto listed = m->List("");
  ASSERT_EQ(listed.size(), 1u);
  EXPECT_EQ(listed[0].session_id(), sid);
  EXPECT_GE(listed[0].iteration(), at_shutdown);  // It resumed at once.
  auto s = *m->Find("", sid);
  auto last = s->buffer().WaitFor(1 << 30, absl::Seconds(120));
  ASSERT_NE(last, nullptr);
  EXPECT_EQ(last->state, ddm::v1::SESSION_STATE_FINISHED);
  EXPECT_EQ(last->iteration(), reference_last->iteration());
  EXPECT_EQ(last->snapshot->mesh.ids, reference_last->snapshot->mesh.ids);
  ASSERT_EQ(last->snapshot->labels.size(), 1u);
  EXPECT_NEAR(last->snapshot->labels[0].volume, reference_last->snapshot->labels[0].volume, 1e-9);
}

TEST_F(SessionManagerTest, SessionThatCannotBeRecoveredIsListedAsFailed) {
  std::string sid, vid;
  {
    auto m = OpenManager();
    vid = Upload(*m, SpherePhantom(24).image);
    auto spec = SpecFromRequest(SeedRequest(vid, 12, 12, 12, 3), options_.limits);
    ASSERT_TRUE(spec.ok());
    auto s = m->Create("", *spec);
    ASSERT_TRUE(s.ok());
    sid = s->session_id();
    ASSERT_TRUE(m->Start("", sid).ok());
  }
  // The volume's payload is lost while the server is down.
  for (const auto& f : std::filesystem::directory_iterator(dir_ / "volumes" / vid)) {
    if (f.path().filename().string().rfind("payload", 0) == 0) std::filesystem::remove(f.path());
  }
  auto m = OpenManager();
  auto s = m->Find("", sid);
  ASSERT_TRUE(s.ok());
  const ddm::v1::Session info = (*s)->Info();
  EXPECT_EQ(info.state(), ddm::v1::SESSION_STATE_FAILED);
  EXPECT_THAT(info.error(), HasSubstr("recovery after restart failed"));
  // Watchers are not left waiting, results say why there are none, deleting works.
  auto last = (*s)->buffer().WaitFor(0, absl::Seconds(5));
  ASSERT_NE(last, nullptr);
  EXPECT_TRUE(last->final);
  EXPECT_EQ(m->Result("", sid, true).status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_TRUE(m->Delete("", sid).ok());
}

}  // namespace
}  // namespace ddm::server

namespace ddm::server {
namespace {

TEST(CheckpointProtoTest, ALevelStartRoundTripsAndBadOnesAreDataLoss) {
  const volume::Phantom ph = SpherePhantom(40);
  engine::SegmentationOptions o;
  o.coarse_levels = {4};
  o.edge_length = 2;
  auto seg = engine::Segmentation::FromSeeds(ph.image, {{{20, 20, 20}, 8, 1}}, o);
  ASSERT_TRUE(seg.ok()) << seg.status();
  const engine::SegmentationState state = (*seg)->ExportState();
  ASSERT_TRUE(state.level_start.has_value());
  ddm::storage::v1::SegmentationState p;
  SegmentationStateToProto(state, &p);
  auto back = SegmentationStateFromProto(p);
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_TRUE(back->level_start.has_value());
  EXPECT_EQ(back->level_start->materials, state.level_start->materials);
  EXPECT_EQ(back->level_start->model.ids, state.level_start->model.ids);
  EXPECT_EQ(back->level_start->model.cells, state.level_start->model.cells);
  ASSERT_EQ(back->level_start->models.size(), state.level_start->models.size());
  for (size_t m = 0; m < state.level_start->models.size(); ++m) {
    EXPECT_EQ(back->level_start->models[m].mean, state.level_start->models[m].mean);
    EXPECT_EQ(back->level_start->models[m].energy, state.level_start->models[m].energy);
  }
  // It resumes: the engine rebuilds the level start too.
  EXPECT_TRUE(engine::Segmentation::FromState(ph.image, o, *back).ok());
  // Nested, or materials that are not ascending labels: refused.
  ddm::storage::v1::SegmentationState nested = p;
  *nested.mutable_level_start()->mutable_level_start() = p.level_start();
  EXPECT_EQ(SegmentationStateFromProto(nested).status().code(), absl::StatusCode::kDataLoss);
  for (const std::vector<int32_t>& bad : std::vector<std::vector<int32_t>>{{0}, {2, 1}, {1, 1}}) {
    ddm::storage::v1::SegmentationState q = p;
    q.clear_level_start_materials();
    for (const int32_t m : bad) q.add_level_start_materials(m);
    EXPECT_EQ(SegmentationStateFromProto(q).status().code(), absl::StatusCode::kDataLoss);
  }
  // A level start whose cells do not fit its vertices: refused when resumed.
  ddm::storage::v1::SegmentationState broken = p;
  broken.mutable_level_start()->set_cells(0, 1u << 30);
  auto parsed = SegmentationStateFromProto(broken);
  if (parsed.ok()) {
    EXPECT_FALSE(engine::Segmentation::FromState(ph.image, o, *parsed).ok());
  }
}

TEST(CheckpointProtoTest, TheWindowsSegmentsRoundTripAndBadOnesAreDataLoss) {
  const volume::Phantom ph = SpherePhantom(40);
  engine::SegmentationOptions o;
  o.edge_length = 2;
  o.automatic_levels = false;
  o.grow_seeds = false;
  auto seg = engine::Segmentation::FromSeeds(ph.image, {{{20, 20, 20}, 8, 1}}, o);
  ASSERT_TRUE(seg.ok()) << seg.status();
  for (int i = 0; i < 5; ++i) ASSERT_TRUE((*seg)->Step().ok());
  const engine::SegmentationState state = (*seg)->ExportState();
  ASSERT_EQ(state.window.size(), 6u);  // One per iteration, and the one filling.
  ddm::storage::v1::SegmentationState p;
  SegmentationStateToProto(state, &p);
  EXPECT_EQ(p.moved_ids_size(), 0);  // The older fields are no longer written.
  auto back = SegmentationStateFromProto(p);
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->window.size(), state.window.size());
  for (size_t i = 0; i < state.window.size(); ++i) {
    const engine::WindowSegment &a = state.window[i], &b = back->window[i];
    EXPECT_EQ(b.iterations, a.iterations);
    ASSERT_EQ(b.moved.size(), a.moved.size());
    for (size_t j = 0; j < a.moved.size(); ++j) {
      EXPECT_EQ(b.moved[j].first, a.moved[j].first);
      EXPECT_EQ(b.moved[j].second.x, a.moved[j].second.x);  // Floats: exact.
      EXPECT_EQ(b.moved[j].second.z, a.moved[j].second.z);
    }
    ASSERT_EQ(b.start.size(), a.start.size());
    for (size_t j = 0; j < a.start.size(); ++j) EXPECT_EQ(b.start[j].volume, a.start[j].volume);
  }
  // The resumed run and the live one end alike.
  auto copy = engine::Segmentation::FromState(ph.image, o, *back);
  ASSERT_TRUE(copy.ok()) << copy.status();
  auto ra = (*seg)->Run();
  auto rb = (*copy)->Run();
  ASSERT_TRUE(ra.ok() && rb.ok());
  EXPECT_EQ((*seg)->model().iteration(), (*copy)->model().iteration());
  const auto &pa = (*seg)->model().mesh().positions, &pb = (*copy)->model().mesh().positions;
  ASSERT_EQ(pa.size(), pb.size());
  for (size_t i = 0; i < pa.size(); ++i) {
    ASSERT_EQ(pa[i].x, pb[i].x) << i;
    ASSERT_EQ(pa[i].y, pb[i].y) << i;
    ASSERT_EQ(pa[i].z, pb[i].z) << i;
  }
  // Sums without their ids: refused.
  ddm::storage::v1::SegmentationState q = p;
  q.mutable_window(0)->add_moved(1.0f);
  EXPECT_EQ(SegmentationStateFromProto(q).status().code(), absl::StatusCode::kDataLoss);
}

}  // namespace
}  // namespace ddm::server

// ddm_service_bench: the service over loopback — a real ddm-server (in-process, port 0) and real
// gRPC channels. Prints Markdown tables (and JSON with --json=FILE):
//   upload      throughput of a 256³ int16 RAW upload (SHA-256, decoding, atomic storage)
//   first       time to the first snapshot: CreateSession (model build) and Evolve's first message
//   stream      a ~20k-vertex session: snapshots delivered per iteration produced while it
//               evolves, and the transport's capacity (full 20k-vertex snapshots per second)
//   concurrent  N identical sessions on the server's 2 workers: total throughput vs N = 1
//   edits       a running ~20k-vertex session steered with EditSession: the call's time, and from
//               its answer to the first snapshot that shows it, against one iteration
#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "ddm/engine/segmentation.h"
#include "ddm/v1/segmentation.grpc.pb.h"
#include "ddm/volume/phantoms.h"
#include "ddm/wire/grid.h"
#include "ddm/wire/sha256.h"
#include "server.h"
#include "volume_store.h"

ABSL_FLAG(std::string, json, "", "also write the results as JSON to this file");
ABSL_FLAG(int, upload_size, 256, "upload: the volume is N³ int16");
ABSL_FLAG(int, repeats, 3, "upload, first: runs (median reported)");
ABSL_FLAG(std::string, sessions, "1,2,4,8", "concurrent: numbers of concurrent sessions");
ABSL_FLAG(int, workers, 2, "server worker threads");
ABSL_FLAG(std::string, data_dir, "/tmp/ddm_service_bench", "server data directory (wiped)");
ABSL_FLAG(int, rewind_depth, 32, "server: iterations each session keeps for rewinds (0: none)");
ABSL_FLAG(int, edits, 8, "edits: edits of each kind");
ABSL_FLAG(std::string, only, "",
          "run only these sections (comma-separated: upload, first, "
          "stream, concurrent, edits); empty: all");

namespace {

using Clock = std::chrono::steady_clock;
using Stub = ddm::v1::SegmentationService::Stub;

double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}
double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

std::string Int16Payload(const ddm::volume::Volume& v) {
  std::string out(v.voxels.size() * 2, '\0');
  for (size_t i = 0; i < v.voxels.size(); ++i) {
    const int16_t x = static_cast<int16_t>(std::lround(v.voxels[i]));
    std::memcpy(&out[2 * i], &x, 2);
  }
  return out;
}

ddm::volume::Volume Sphere(int n) {
  ddm::volume::PhantomOptions o;
  o.frame.size = {n, n, n};
  return ddm::volume::SpherePhantom(o).image;
}

double g_stream_seconds = 0;  // Of the last upload: until every chunk was written.

std::string Upload(Stub& stub, const ddm::volume::Volume& v) {
  const std::string payload = Int16Payload(v);
  ddm::v1::UploadHeader h;
  h.set_format(ddm::v1::VOLUME_FORMAT_RAW);
  *h.mutable_grid() = ::ddm::wire::GridFromFrame(v.frame);
  h.set_pixel_type(ddm::v1::PIXEL_TYPE_INT16);
  h.set_total_bytes(payload.size());
  h.set_sha256(ddm::wire::Sha256::Of(payload));
  grpc::ClientContext ctx;
  ddm::v1::Volume out;
  auto w = stub.UploadVolume(&ctx, &out);
  ddm::v1::UploadVolumeRequest req;
  *req.mutable_header() = h;
  const auto t0 = Clock::now();
  w->Write(req);
  for (size_t at = 0; at < payload.size(); at += 1 << 20) {
    req.set_chunk(payload.substr(at, 1 << 20));
    w->Write(req);
  }
  w->WritesDone();
  g_stream_seconds = Since(t0);
  const grpc::Status s = w->Finish();
  if (!s.ok()) std::fprintf(stderr, "upload: %s\n", s.error_message().c_str());
  return out.volume_id();
}

std::string Create(Stub& stub, const std::string& volume, double c, double r, double edge,
                   int max_iterations) {
  ddm::v1::CreateSessionRequest req;
  req.set_volume_id(volume);
  auto* s = req.add_seeds();
  s->mutable_center()->set_x(c + 1);
  s->mutable_center()->set_y(c - 2);
  s->mutable_center()->set_z(c);
  s->set_radius(r);
  s->set_label(1);
  if (edge > 0) req.mutable_parameters()->set_edge_length(edge);
  if (max_iterations > 0) {
    auto* cv = req.mutable_parameters()->mutable_convergence();
    cv->set_displacement_tolerance(0);
    cv->set_volume_tolerance(0);
    cv->set_max_iterations(max_iterations);
  }
  grpc::ClientContext ctx;
  ddm::v1::Session out;
  const grpc::Status st = stub.CreateSession(&ctx, req, &out);
  if (!st.ok()) std::fprintf(stderr, "create: %s\n", st.error_message().c_str());
  return out.session_id();
}

struct Evolved {
  int received = 0;
  int64_t iterations = 0;
  int64_t vertices = 0;
  double first = 0, first_iterated = 0, total = 0;  // s from the Evolve call.
  double bytes = 0;
};

Evolved Evolve(Stub& stub, const std::string& id, bool stats_only = false) {
  Evolved e;
  grpc::ClientContext ctx;
  ddm::v1::EvolveRequest req;
  req.set_session_id(id);
  req.mutable_snapshots()->set_stats_only(stats_only);
  const auto t0 = Clock::now();
  auto reader = stub.Evolve(&ctx, req);
  ddm::v1::Snapshot s;
  while (reader->Read(&s)) {
    if (e.received++ == 0) e.first = Since(t0);
    if (s.iteration() >= 1 && e.first_iterated == 0) e.first_iterated = Since(t0);
    e.iterations = s.iteration();
    e.vertices = s.num_vertices();
    e.bytes += static_cast<double>(s.ByteSizeLong());
  }
  e.total = Since(t0);
  reader->Finish();
  return e;
}

}  // namespace

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  const std::string dir = absl::GetFlag(FLAGS_data_dir);
  std::filesystem::remove_all(dir);
  ddm::server::ServerOptions options;
  options.listen = "127.0.0.1:0";
  options.manager.data_dir = dir;
  options.manager.workers = absl::GetFlag(FLAGS_workers);
  options.manager.limits.max_sessions = 1000;
  options.manager.rewind_depth = absl::GetFlag(FLAGS_rewind_depth);
  auto server = ddm::server::DdmServer::Start(options);
  if (!server.ok()) {
    std::fprintf(stderr, "%s\n", std::string(server.status().message()).c_str());
    return 1;
  }
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(256 << 20);
  args.SetMaxSendMessageSize(256 << 20);
  auto stub = ddm::v1::SegmentationService::NewStub(grpc::CreateCustomChannel(
      absl::StrCat("127.0.0.1:", (*server)->port()), grpc::InsecureChannelCredentials(), args));
  std::string json = "{";
  const std::string only = absl::GetFlag(FLAGS_only);
  auto run = [&](const char* section) {
    if (only.empty()) return true;
    for (absl::string_view w : absl::StrSplit(only, ',')) {
      if (w == section) return true;
    }
    return false;
  };
  bool first_json = true;
  auto key = [&](const char* name) {
    const std::string k = absl::StrCat(first_json ? "" : ", ", "\"", name, "\": ");
    first_json = false;
    return k;
  };

  // Upload.
  if (run("upload")) {
    const int n = absl::GetFlag(FLAGS_upload_size);
    const ddm::volume::Volume v = Sphere(n);
    const double mb = 2.0 * v.voxels.size() / 1e6;
    std::vector<double> times, streams;
    for (int r = 0; r < absl::GetFlag(FLAGS_repeats); ++r) {
      const auto t0 = Clock::now();
      const std::string id = Upload(*stub, v);
      times.push_back(Since(t0));
      streams.push_back(g_stream_seconds);
      grpc::ClientContext ctx;
      ddm::v1::DeleteVolumeRequest d;
      d.set_volume_id(id);
      ddm::v1::DeleteVolumeResponse resp;
      stub->DeleteVolume(&ctx, d, &resp);
    }
    const double t = Median(times);
    std::printf("## Upload (RAW int16, 1 MiB chunks, loopback)\n\n");
    std::printf(
        "| volume | payload (MB) | client done writing (s) | + server finishing: last chunks, "
        "SHA-256, scan, fsync, store (s) | total (s) | MB/s |\n");
    std::printf("|---|---:|---:|---:|---:|---:|\n");
    std::printf("| %d³ int16 | %.1f | %.3f | %.3f | %.3f | %.0f |\n\n", n, mb, Median(streams),
                t - Median(streams), t, mb / t);
    absl::StrAppendFormat(&json, "%s{\"n\": %d, \"mb\": %.2f, \"seconds\": %.4f}", key("upload"), n,
                          mb, t);
  }
  std::fflush(stdout);

  // Time to first snapshot.
  if (run("first")) {
    const ddm::volume::Volume v = Sphere(128);
    const std::string vid = Upload(*stub, v);
    std::vector<double> create, first, first_iterated;
    int64_t vertices = 0;
    for (int r = 0; r < absl::GetFlag(FLAGS_repeats); ++r) {
      const auto t0 = Clock::now();
      const std::string id = Create(*stub, vid, 63.5, 10, 0, 1);
      create.push_back(Since(t0));
      const Evolved e = Evolve(*stub, id);
      first.push_back(e.first);
      first_iterated.push_back(e.first_iterated);
      vertices = e.vertices;
    }
    std::printf("## Time to first snapshot (128³ volume, one seed of 10 mm, h = 2 mm)\n\n");
    std::printf(
        "| CreateSession (s) | Evolve → first snapshot, iteration 0 (s) | Evolve → "
        "iteration 1 (s) | create + iteration 1 (s) | vertices |\n");
    std::printf("|---:|---:|---:|---:|---:|\n");
    std::printf("| %.3f | %.3f | %.3f | %.3f | %ld |\n\n", Median(create), Median(first),
                Median(first_iterated), Median(create) + Median(first_iterated),
                static_cast<long>(vertices));
    absl::StrAppendFormat(&json, "%s{\"create\": %.4f, \"first\": %.4f}", key("first"),
                          Median(create), Median(first));
  }
  std::fflush(stdout);

  // Streaming at ~20k vertices.
  if (run("stream")) {
    const ddm::volume::Volume v = Sphere(96);
    const std::string vid = Upload(*stub, v);
    // The ball of radius 28.8 mm sampled at 0.78 mm: about 20k vertices.
    const std::string id = Create(*stub, vid, 47.5, 27, 0.78, 30);
    const Evolved e = Evolve(*stub, id);
    // The same session streamed without meshes: what streaming full meshes costs the evolution.
    const std::string quiet_id = Create(*stub, vid, 47.5, 27, 0.78, 30);
    const Evolved quiet = Evolve(*stub, quiet_id, true);
    // The same evolution run by the engine directly in this process: the server's overhead
    // (snapshots, buffers, checkpoints every 10 iterations, the stream) is the ratio.
    double engine_rate = 0;
    {
      ddm::engine::SegmentationOptions o;
      o.edge_length = 0.78;
      o.convergence.displacement_tolerance = 0;
      o.convergence.volume_tolerance = 0;
      o.convergence.max_iterations = 30;
      auto seg = ddm::engine::Segmentation::FromSeeds(v, {{{48.5, 45.5, 47.5}, 27, 1}}, o);
      if (seg.ok()) {
        const auto t0 = Clock::now();
        int64_t n = 0;
        while (true) {
          auto r = (*seg)->Step();
          ++n;
          if (!r.ok() || *r != ddm::engine::StopReason::kRunning) break;
        }
        engine_rate = n / Since(t0);
      }
    }
    // Transport capacity: the full final snapshot fetched again and again.
    const int fetches = 20;
    double bytes = 0;
    const auto t0 = Clock::now();
    for (int i = 0; i < fetches; ++i) {
      grpc::ClientContext ctx;
      ddm::v1::GetResultRequest req;
      req.set_session_id(id);
      req.set_skip_labels(true);
      auto reader = stub->GetResult(&ctx, req);
      ddm::v1::ResultChunk c;
      while (reader->Read(&c)) bytes += static_cast<double>(c.ByteSizeLong());
      reader->Finish();
    }
    const double fetch = Since(t0);
    std::printf("## Streaming at ~20k vertices (96³ volume, h = 0.78 mm, 30 iterations)\n\n");
    const double full_rate = e.iterations / e.total, quiet_rate = quiet.iterations / quiet.total;
    std::printf(
        "| vertices | iterations | snapshots received | received/produced | iterations/s, full "
        "meshes | iterations/s, stats only | ratio | engine alone, in process (it/s) | server "
        "full / engine | MB/snapshot | snapshot fetches/s (GetResult) | MB/s |\n");
    std::printf("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    std::printf(
        "| %ld | %ld | %d | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f | %.1f | %.0f |\n\n",
        static_cast<long>(e.vertices), static_cast<long>(e.iterations), e.received,
        static_cast<double>(e.received) / (e.iterations + 1), full_rate, quiet_rate,
        full_rate / quiet_rate, engine_rate, full_rate / engine_rate, e.bytes / e.received / 1e6,
        fetches / fetch, bytes / fetch / 1e6);
    absl::StrAppendFormat(&json,
                          "%s{\"vertices\": %ld, \"iterations\": %ld, \"received\": "
                          "%d, \"seconds\": %.4f, \"stats_only_seconds\": %.4f, "
                          "\"engine_iterations_per_s\": %.3f, \"fetches_per_s\": %.3f, "
                          "\"mb_per_s\": %.2f}",
                          key("stream"), static_cast<long>(e.vertices),
                          static_cast<long>(e.iterations), e.received, e.total, quiet.total,
                          engine_rate, fetches / fetch, bytes / fetch / 1e6);
  }
  std::fflush(stdout);

  // Concurrent sessions.
  if (run("concurrent")) {
    const ddm::volume::Volume v = Sphere(64);
    const std::string vid = Upload(*stub, v);
    std::printf("## Concurrent sessions (64³ sphere, 60 iterations each, %d workers)\n\n",
                absl::GetFlag(FLAGS_workers));
    std::printf(
        "| sessions | wall (s) | iterations/s (all) | vs 1 session | "
        "slowest session (s) |\n|---:|---:|---:|---:|---:|\n");
    absl::StrAppend(&json, key("concurrent"), "[");
    double base = 0;
    bool firstrow = true;
    for (absl::string_view ns : absl::StrSplit(absl::GetFlag(FLAGS_sessions), ',')) {
      int n = 0;
      if (!absl::SimpleAtoi(ns, &n) || n < 1) continue;
      std::vector<std::string> ids;
      for (int i = 0; i < n; ++i) ids.push_back(Create(*stub, vid, 31.5, 6, 0, 60));
      std::vector<Evolved> results(n);
      const auto t0 = Clock::now();
      std::vector<std::thread> threads;
      for (int i = 0; i < n; ++i) {
        threads.emplace_back([&, i] { results[i] = Evolve(*stub, ids[i], true); });
      }
      for (auto& t : threads) t.join();
      const double wall = Since(t0);
      int64_t its = 0;
      double slowest = 0;
      for (const auto& r : results) {
        its += r.iterations;
        slowest = std::max(slowest, r.total);
      }
      const double rate = its / wall;
      if (base == 0) base = rate;
      std::printf("| %d | %.2f | %.1f | %.2f× | %.2f |\n", n, wall, rate, rate / base, slowest);
      absl::StrAppendFormat(&json, "%s{\"sessions\": %d, \"wall\": %.4f, \"iterations\": %ld}",
                            firstrow ? "" : ", ", n, wall, static_cast<long>(its));
      firstrow = false;
      for (const auto& id : ids) {
        grpc::ClientContext ctx;
        ddm::v1::DeleteSessionRequest d;
        d.set_session_id(id);
        ddm::v1::DeleteSessionResponse resp;
        stub->DeleteSession(&ctx, d, &resp);
      }
    }
    std::printf("\n");
    absl::StrAppend(&json, "]");
  }
  // Edits of a running session: the call (it waits for the current iteration to end, then
  // applies the edit, publishes the snapshot that shows it and checkpoints) and the time from its
  // answer to that snapshot's arrival on a stream open all along, against one iteration.
  if (run("edits")) {
    const ddm::volume::Volume v = Sphere(96);
    const std::string vid = Upload(*stub, v);
    const std::string id = Create(*stub, vid, 47.5, 27, 0.78, 20000);  // Until cancelled.
    struct Arrival {
      double t;
      int64_t iteration, revision;
    };
    std::mutex mu;
    std::vector<Arrival> arrivals;
    const auto t0 = Clock::now();
    grpc::ClientContext wctx;
    std::thread watcher([&] {
      ddm::v1::EvolveRequest req;
      req.set_session_id(id);
      auto reader = stub->Evolve(&wctx, req);
      ddm::v1::Snapshot s;
      while (reader->Read(&s)) {
        std::lock_guard<std::mutex> lock(mu);
        arrivals.push_back({Since(t0), s.iteration(), s.revision()});
      }
      reader->Finish();
    });
    std::this_thread::sleep_for(std::chrono::seconds(2));  // Running at full size.
    struct Kind {
      const char* name;
      std::vector<double> call, shown;
    };
    std::vector<Kind> kinds = {{"add_seed (a 2 mm ball by the surface, in place)", {}, {}},
                               {"set_parameters (curvature_weight: the model rebuilt)", {}, {}},
                               {"pause, then resume", {}, {}}};
    const int per_kind = absl::GetFlag(FLAGS_edits);
    for (int k = 0; k < per_kind; ++k) {
      for (size_t kind = 0; kind < kinds.size(); ++kind) {
        ddm::v1::EditSessionRequest req;
        req.set_session_id(id);
        if (kind == 0) {
          // Just outside the ball (radius 28.8 mm about 47.5), all round it: more of label 1.
          const double a = 0.7 * k;
          auto* seed = req.add_edits()->mutable_add_seed();
          seed->mutable_center()->set_x(47.5 + 30.5 * std::cos(a));
          seed->mutable_center()->set_y(47.5 + 30.5 * std::sin(a));
          seed->mutable_center()->set_z(47.5);
          seed->set_radius(2);
          seed->set_label(1);
        } else if (kind == 1) {
          req.add_edits()
              ->mutable_set_parameters()
              ->mutable_parameters()
              ->mutable_forces()
              ->set_curvature_weight(k % 2 ? 0.2 : 0.25);
        } else {
          req.add_edits()->mutable_pause();
        }
        for (int twice = 0; twice < (kind == 2 ? 2 : 1); ++twice) {
          if (twice == 1) {
            req.clear_edits();
            req.add_edits()->mutable_resume();
          }
          grpc::ClientContext ctx;
          ddm::v1::EditSessionResponse r;
          const double sent = Since(t0);
          const grpc::Status st = stub->EditSession(&ctx, req, &r);
          const double acked = Since(t0);
          if (!st.ok()) {
            std::fprintf(stderr, "edit: %s\n", st.error_message().c_str());
            continue;
          }
          double shown = -1;
          for (int wait = 0; wait < 20000 && shown < 0; ++wait) {
            {
              std::lock_guard<std::mutex> lock(mu);
              for (const Arrival& a : arrivals) {
                if (a.revision >= r.revision()) {
                  shown = a.t;
                  break;
                }
              }
            }
            if (shown < 0) std::this_thread::sleep_for(std::chrono::microseconds(500));
          }
          kinds[kind].call.push_back(acked - sent);
          kinds[kind].shown.push_back(std::max(0.0, shown - acked));
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(300));
      }
    }
    {
      grpc::ClientContext ctx;
      ddm::v1::CancelSessionRequest c;
      c.set_session_id(id);
      ddm::v1::Session out;
      stub->CancelSession(&ctx, c, &out);
    }
    watcher.join();
    // One iteration: the median gap between consecutive iterations' snapshots.
    std::vector<double> gaps;
    for (size_t i = 1; i < arrivals.size(); ++i) {
      if (arrivals[i].iteration == arrivals[i - 1].iteration + 1) {
        gaps.push_back(arrivals[i].t - arrivals[i - 1].t);
      }
    }
    const double iteration = Median(gaps);
    std::printf(
        "## Edits of a running session (96³ sphere, h = 0.78 mm, ~17k vertices, %d of "
        "each)\n\n",
        per_kind);
    std::printf("One iteration: %.0f ms (median gap between consecutive snapshots).\n\n",
                1e3 * iteration);
    std::printf(
        "| edit | call, median (ms) | call, max (ms) | answer → snapshot that shows it, "
        "median (ms) | max (ms) | max ≤ 1 iteration + 50 ms |\n|---|---:|---:|---:|---:|"
        "---|\n");
    absl::StrAppend(&json, key("edits"), "[");
    for (size_t kind = 0; kind < kinds.size(); ++kind) {
      const Kind& k = kinds[kind];
      const double call_max = k.call.empty() ? 0 : *std::max_element(k.call.begin(), k.call.end());
      const double shown_max =
          k.shown.empty() ? 0 : *std::max_element(k.shown.begin(), k.shown.end());
      std::printf("| %s | %.1f | %.1f | %.1f | %.1f | %s |\n", k.name, 1e3 * Median(k.call),
                  1e3 * call_max, 1e3 * Median(k.shown), 1e3 * shown_max,
                  shown_max <= iteration + 0.05 ? "yes" : "**no**");
      absl::StrAppendFormat(&json,
                            "%s{\"edit\": \"%s\", \"call\": %.4f, \"shown\": %.4f, "
                            "\"shown_max\": %.4f, \"iteration\": %.4f}",
                            kind ? ", " : "", k.name, Median(k.call), Median(k.shown), shown_max,
                            iteration);
    }
    absl::StrAppend(&json, "]");
    std::printf("\n");
  }
  json += "}\n";
  if (const std::string path = absl::GetFlag(FLAGS_json); !path.empty()) {
    std::ofstream(path) << json;
  }
  (*server)->Shutdown();
  std::filesystem::remove_all(dir);
  return 0;
}

// ddm-server: hosts segmentation sessions behind gRPC. Flags: --listen, --data_dir, --workers,
// limits, TLS, tokens. SIGTERM or SIGINT drains (checkpoints, streams end UNAVAILABLE), exit 0;
// SIGHUP reloads the tokens file.
#include <signal.h>
#include <sys/resource.h>

#include <cstdio>
#include <string>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "files.h"
#include "sandbox.h"
#include "server.h"

ABSL_FLAG(std::string, listen, "127.0.0.1:50051", "host:port to listen on (port 0: any free)");
ABSL_FLAG(std::string, data_dir, "./ddm-data", "Directory of volumes, sessions and checkpoints");
ABSL_FLAG(std::string, replica_id, "r0", "This replica's id (prefix of its volume/session ids)");
ABSL_FLAG(int, workers, 2, "Worker threads running evolutions (a lone session uses them all)");
ABSL_FLAG(int, rpc_threads, 4, "Threads for slow RPC work (decoding, model building, results)");
ABSL_FLAG(int, max_uploads, 16, "Uploads in progress, all tokens together");
ABSL_FLAG(int, max_uploads_per_owner, 4, "Uploads in progress per token entry");
ABSL_FLAG(int, max_streams, 256, "Open snapshot streams, all tokens together");
ABSL_FLAG(int, max_streams_per_owner, 32, "Open snapshot streams per token entry");
ABSL_FLAG(int, max_streams_per_session, 8, "Open snapshot streams per session");
ABSL_FLAG(double, upload_idle_seconds, 60,
          "An upload that sends nothing this long is cancelled, s");
ABSL_FLAG(int, max_sessions_per_owner, 16, "Sessions held per token entry");
ABSL_FLAG(int64_t, max_storage_bytes_per_owner, int64_t{4} << 30,
          "Stored and uploading volume bytes per token entry");
ABSL_FLAG(int, checkpoint_every, 10, "Iterations between checkpoints of a running session");
ABSL_FLAG(int, rewind_depth, 32,
          "Iterations whose exact model states each session keeps in memory for EditSession's "
          "rewind (0: no rewinds)");
ABSL_FLAG(double, rewind_mib, 128,
          "Memory one session's rewind states may take, MiB (the latest is always kept; a "
          "17k-vertex state is about 3 MiB)");
ABSL_FLAG(double, idle_ttl, 7 * 24 * 3600, "Unused sessions are deleted after this long, s");
ABSL_FLAG(int64_t, max_volume_bytes, int64_t{2} << 30, "Largest upload payload, bytes");
ABSL_FLAG(int, max_volume_dim, 2048, "Largest volume size along one axis, voxels");
ABSL_FLAG(int64_t, max_volume_voxels, int64_t{512} * 512 * 512, "Largest volume, voxels");
ABSL_FLAG(int64_t, max_storage_bytes, int64_t{16} << 30,
          "All stored volumes (payloads as uploaded), bytes");
ABSL_FLAG(int, max_sessions, 64, "Sessions held by this replica");
ABSL_FLAG(int, max_iterations, 20000, "Per-session iteration cap");
ABSL_FLAG(int64_t, max_vertices, 2'000'000, "Per-session interface vertex cap");
ABSL_FLAG(double, max_session_seconds, 4 * 3600, "Per-session evolution wall-time cap, s");
ABSL_FLAG(std::string, decoder, "",
          "The upload decoder executable (default: ddm-decode beside ddm-server)");
ABSL_FLAG(int64_t, decode_memory_mib, 4096, "Address-space limit of one upload's decoder, MiB");
ABSL_FLAG(int, decode_cpu_seconds, 120, "CPU-time limit of one upload's decoder, s");
ABSL_FLAG(double, decode_wall_seconds, 300, "Wall-time limit of one upload's decoder, s");
ABSL_FLAG(int, max_message_mib, 256, "Largest gRPC message sent or received, MiB");
ABSL_FLAG(std::string, tls_cert, "", "PEM certificate chain (TLS); with --tls_key");
ABSL_FLAG(std::string, tls_key, "", "PEM private key (TLS)");
ABSL_FLAG(std::string, tokens_file, "",
          "Bearer tokens, '<token> <owner-id> [name]' per line (SIGHUP reloads it)");
ABSL_FLAG(bool, allow_unauthenticated_remote, false,
          "Listen on a non-loopback address without --tokens_file");
ABSL_FLAG(std::string, port_file, "", "Write the port listened on to this file once serving");
ABSL_FLAG(std::string, health_listen, "",
          "Also serve grpc.health.v1 alone on this host:port, plaintext, no tokens (probes)");

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("ddm-server: Delaunay deformable model segmentation over gRPC");
  absl::ParseCommandLine(argc, argv);
  // Signals are taken by sigwait below: block them before any thread starts.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  ddm::server::ServerOptions o;
  o.listen = absl::GetFlag(FLAGS_listen);
  o.manager.data_dir = absl::GetFlag(FLAGS_data_dir);
  o.manager.replica_id = absl::GetFlag(FLAGS_replica_id);
  o.manager.workers = absl::GetFlag(FLAGS_workers);
  o.manager.checkpoint_every = absl::GetFlag(FLAGS_checkpoint_every);
  o.manager.rewind_depth = absl::GetFlag(FLAGS_rewind_depth);
  o.manager.rewind_mib = absl::GetFlag(FLAGS_rewind_mib);
  if (o.manager.rewind_depth < 0 || o.manager.rewind_depth > 4096 || !(o.manager.rewind_mib >= 0)) {
    std::fprintf(stderr, "ddm-server: --rewind_depth must be in 0..4096 and --rewind_mib >= 0\n");
    return 2;
  }
  o.manager.idle_ttl_seconds = absl::GetFlag(FLAGS_idle_ttl);
  ddm::server::ServerLimits& l = o.manager.limits;
  l.max_volume_bytes = absl::GetFlag(FLAGS_max_volume_bytes);
  l.max_volume_dim = absl::GetFlag(FLAGS_max_volume_dim);
  l.max_volume_voxels = absl::GetFlag(FLAGS_max_volume_voxels);
  l.max_storage_bytes = absl::GetFlag(FLAGS_max_storage_bytes);
  l.max_sessions = absl::GetFlag(FLAGS_max_sessions);
  l.max_iterations = absl::GetFlag(FLAGS_max_iterations);
  l.max_vertices = absl::GetFlag(FLAGS_max_vertices);
  l.max_session_seconds = absl::GetFlag(FLAGS_max_session_seconds);
  o.manager.decoder.binary = absl::GetFlag(FLAGS_decoder);
  o.manager.decoder.memory_mib = absl::GetFlag(FLAGS_decode_memory_mib);
  o.manager.decoder.cpu_seconds = absl::GetFlag(FLAGS_decode_cpu_seconds);
  o.manager.decoder.wall_seconds = absl::GetFlag(FLAGS_decode_wall_seconds);
  // Sockets, checkpoints and uploads all take descriptors: use the hard limit, not the soft
  // 1024 (at which checkpoints failed and connections were refused).
  struct rlimit nofile;
  if (getrlimit(RLIMIT_NOFILE, &nofile) == 0 && nofile.rlim_cur < nofile.rlim_max) {
    nofile.rlim_cur = nofile.rlim_max;
    setrlimit(RLIMIT_NOFILE, &nofile);
  }
  o.max_message_mib = absl::GetFlag(FLAGS_max_message_mib);
  o.tls_cert_file = absl::GetFlag(FLAGS_tls_cert);
  o.tls_key_file = absl::GetFlag(FLAGS_tls_key);
  o.tokens_file = absl::GetFlag(FLAGS_tokens_file);
  o.allow_unauthenticated_remote = absl::GetFlag(FLAGS_allow_unauthenticated_remote);
  o.rpc_threads = absl::GetFlag(FLAGS_rpc_threads);
  o.calls.max_uploads = absl::GetFlag(FLAGS_max_uploads);
  o.calls.max_uploads_per_owner = absl::GetFlag(FLAGS_max_uploads_per_owner);
  o.calls.max_streams = absl::GetFlag(FLAGS_max_streams);
  o.calls.max_streams_per_owner = absl::GetFlag(FLAGS_max_streams_per_owner);
  o.calls.max_streams_per_session = absl::GetFlag(FLAGS_max_streams_per_session);
  o.calls.upload_idle_seconds = absl::GetFlag(FLAGS_upload_idle_seconds);
  l.max_sessions_per_owner = absl::GetFlag(FLAGS_max_sessions_per_owner);
  l.max_storage_bytes_per_owner = absl::GetFlag(FLAGS_max_storage_bytes_per_owner);
  o.health_listen = absl::GetFlag(FLAGS_health_listen);

  auto server = ddm::server::DdmServer::Start(o);
  if (!server.ok()) {
    std::fprintf(stderr, "ddm-server: %s\n", std::string(server.status().message()).c_str());
    return 1;
  }
  const int port = (*server)->port();
  const auto sessions = (*server)->manager().active_sessions();
  // ddm-decode confines itself with Landlock where the kernel has it; say which it is.
  if (auto abi = ddm::server::LandlockAbi(); abi.ok()) {
    std::fprintf(stderr,
                 "ddm-server: upload decoders are confined to their files (Landlock ABI %d)\n",
                 *abi);
  } else {
    std::fprintf(stderr,
                 "ddm-server: WARNING: %s: upload decoders run under rlimits only, without "
                 "filesystem isolation\n",
                 std::string(abi.status().message()).c_str());
  }
  std::fprintf(stderr,
               "ddm-server: serving on port %d (replica %s, %d workers, %s, %s, data in %s); "
               "%d sessions resumed\n",
               port, o.manager.replica_id.c_str(), o.manager.workers,
               o.tls_cert_file.empty() ? "plaintext" : "TLS",
               o.tokens_file.empty() ? "no tokens" : "bearer tokens", o.manager.data_dir.c_str(),
               sessions);
  if (const std::string pf = absl::GetFlag(FLAGS_port_file); !pf.empty()) {
    if (auto s = ddm::server::AtomicWriteFile(pf, absl::StrCat(port, "\n")); !s.ok()) {
      std::fprintf(stderr, "ddm-server: --port_file: %s\n", std::string(s.message()).c_str());
      return 1;
    }
  }
  int sig = 0;
  // SIGHUP reloads the tokens file (a bad file keeps the old tokens); SIGTERM/SIGINT drain.
  while (sigwait(&signals, &sig) == 0 && sig == SIGHUP) {
    const auto n = (*server)->ReloadTokens();
    if (n.ok()) {
      std::fprintf(stderr, "ddm-server: SIGHUP: %d tokens loaded from %s\n", *n,
                   o.tokens_file.c_str());
    } else {
      std::fprintf(stderr, "ddm-server: SIGHUP: %s; the previous tokens stay in force\n",
                   std::string(n.status().message()).c_str());
    }
  }
  std::fprintf(stderr, "ddm-server: %s: draining (checkpointing sessions)\n",
               sig == SIGTERM ? "SIGTERM" : "SIGINT");
  (*server)->Shutdown();
  std::fprintf(stderr, "ddm-server: stopped\n");
  return 0;
}

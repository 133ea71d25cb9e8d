// The live viewer's web server: httplib (Debian's cpp-httplib) serving the page, its events, the
// latest mesh, reslices of the volume and edits, and the bridge thread that follows the session.
#include "view_server.h"

#include <httplib.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <random>
#include <thread>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "ddm/client/names.h"
#include "ddm/volume/overlay.h"
#include "ddm/wire/grid.h"
#include "google/protobuf/util/json_util.h"

namespace ddm::client {
namespace {

constexpr size_t kMaxEditBody = 1 << 20;  // Bytes of one edit request from the page.
constexpr size_t kMaxHistory = 20000;     // Iterations of per-label volumes kept for the plot.
constexpr int kHttpThreads = 32;          // Page connections served at once (events included).
constexpr int kMaxEventStreams = 8;       // Open event streams (browser tabs) at most.

std::string RandomKey() {
  std::random_device rd;
  std::string key;
  for (int i = 0; i < 4; ++i) absl::StrAppend(&key, absl::Hex(rd(), absl::kZeroPad8));
  return key;
}

template <typename T>
void Append(std::string* out, const T& v) {
  out->append(reinterpret_cast<const char*>(&v), sizeof(T));
}

// The snapshot's mesh for the page: "DDMM", then uint32 vertices, uint32 triangles, int64
// iteration, int64 revision, float32 x y z per vertex, uint32 × 3 per triangle, int32 × 2 labels
// per triangle (front, back); little-endian.
std::string MeshBinary(const ddm::v1::Snapshot& s) {
  const ddm::v1::Mesh& m = s.mesh();
  std::string out = "DDMM";
  Append(&out, static_cast<uint32_t>(m.ids_size()));
  Append(&out, static_cast<uint32_t>(m.triangles_size() / 3));
  Append(&out, static_cast<int64_t>(s.iteration()));
  Append(&out, static_cast<int64_t>(s.revision()));
  out.append(reinterpret_cast<const char*>(m.positions().data()), m.positions_size() * 4);
  out.append(reinterpret_cast<const char*>(m.triangles().data()), m.triangles_size() * 4);
  out.append(reinterpret_cast<const char*>(m.triangle_labels().data()),
             m.triangle_labels_size() * 4);
  return out;
}

bool Ended(ddm::v1::SessionState s) {
  return s == ddm::v1::SESSION_STATE_FINISHED || s == ddm::v1::SESSION_STATE_CANCELLED ||
         s == ddm::v1::SESSION_STATE_FAILED;
}

// A number for JSON: null when not finite (JSON has no NaN or infinity).
std::string Num(double v) { return std::isfinite(v) ? absl::StrFormat("%.6g", v) : "null"; }

// Compares without stopping at the first difference.
bool SameKey(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

std::string ErrorJson(const absl::Status& s) {
  return absl::StrCat("{\"code\": \"", absl::StatusCodeToString(s.code()),
                      "\", \"message\": ", JsonString(std::string(s.message())), "}");
}

int HttpStatusOf(absl::StatusCode c) {
  switch (c) {
    case absl::StatusCode::kInvalidArgument:
    case absl::StatusCode::kOutOfRange:
      return 400;
    case absl::StatusCode::kNotFound:
      return 404;
    case absl::StatusCode::kAborted:
    case absl::StatusCode::kFailedPrecondition:
      return 409;
    case absl::StatusCode::kPermissionDenied:
    case absl::StatusCode::kUnauthenticated:
      return 403;
    case absl::StatusCode::kUnavailable:
      return 503;
    default:
      return 500;
  }
}

// "x,y,z" as three finite numbers.
bool ParsePoint(const std::string& text, volume::Point3* p) {
  const std::vector<std::string> parts = absl::StrSplit(text, ',');
  if (parts.size() != 3) return false;
  for (int a = 0; a < 3; ++a) {
    if (!absl::SimpleAtod(parts[a], &(*p)[a]) || !std::isfinite((*p)[a])) return false;
  }
  return true;
}

}  // namespace

struct ViewServer::Impl {
  Client* client = nullptr;
  ViewOptions options;
  httplib::Server http;
  std::thread http_thread, bridge_thread;
  int port = 0;
  std::array<float, 2> window = {0, 1};  // The slices' grey window.

  mutable absl::Mutex mu;
  bool stopping ABSL_GUARDED_BY(mu) = false;
  int64_t seq ABSL_GUARDED_BY(mu) = 0;                  // Snapshots (and bridge news) published.
  std::string meta ABSL_GUARDED_BY(mu) = "{}";          // The latest one's JSON.
  std::string mesh ABSL_GUARDED_BY(mu);                 // The latest one's MeshBinary.
  std::deque<std::string> history ABSL_GUARDED_BY(mu);  // Per-iteration volume JSON entries.
  int64_t last_history_iteration ABSL_GUARDED_BY(mu) = -1;
  int64_t last_revision ABSL_GUARDED_BY(mu) = -1;
  ddm::v1::SessionState last_state ABSL_GUARDED_BY(mu) = ddm::v1::SESSION_STATE_UNSPECIFIED;
  std::string bridge_error ABSL_GUARDED_BY(mu);  // The stream's last failure ("" while fine).
  std::deque<std::pair<double, int64_t>> rate ABSL_GUARDED_BY(mu);  // (s, iteration) recent.
  double decimation ABSL_GUARDED_BY(mu) = 0;                        // In force, mm.
  std::atomic<int64_t> snapshots{0};

  bool Authorized(const httplib::Request& req) const {
    return SameKey(req.get_header_value("X-DDM-Key"), options.key) ||
           SameKey(req.get_param_value("key"), options.key);
  }
  std::atomic<int> event_streams{0};

  void OnSnapshot(const ddm::v1::Snapshot& s) {
    ++snapshots;
    const double now =
        std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
    std::string labels;
    std::string volumes;
    for (const auto& l : s.labels()) {
      if (!labels.empty()) labels += ", ";
      absl::StrAppendFormat(&labels, "{\"label\": %d, \"volume\": %s, \"area\": %s", l.label(),
                            Num(l.volume()), Num(l.area()));
      if (l.has_components()) {
        absl::StrAppendFormat(&labels, ", \"components\": %d, \"euler\": %d", l.components(),
                              l.euler_characteristic());
      }
      labels += "}";
      if (!volumes.empty()) volumes += ", ";
      absl::StrAppendFormat(&volumes, "\"%d\": %s", l.label(), Num(l.volume()));
    }
    std::string bin = MeshBinary(s);
    bool restart = false;
    absl::MutexLock lock(&mu);
    rate.emplace_back(now, s.iteration());
    while (rate.size() > 2 && now - rate.front().first > 5) rate.pop_front();
    double per_second = 0;
    if (rate.size() >= 2 && rate.back().first > rate.front().first &&
        rate.back().second >= rate.front().second) {
      per_second =
          (rate.back().second - rate.front().second) / (rate.back().first - rate.front().first);
    }
    ++seq;
    meta = absl::StrFormat(
        "{\"seq\": %d, \"iteration\": %d, \"revision\": %d, \"state\": \"%s\", "
        "\"stop_reason\": \"%s\", \"final\": %s, \"vertices\": %d, \"mesh_vertices\": %d, "
        "\"decimated\": %s, \"level\": %d, \"levels\": %d, \"edge_length\": %s, "
        "\"elapsed\": %s, \"per_second\": %s, \"displacement_ratio\": %s, "
        "\"volume_ratio\": %s, \"labels\": [%s], \"error\": %s}",
        seq, s.iteration(), s.revision(), SessionStateWord(s.state()),
        StopReasonWord(s.stop_reason()), s.final() ? "true" : "false", s.num_vertices(),
        s.mesh().ids_size(), s.decimated() ? "true" : "false", s.level(), s.convergence().levels(),
        Num(s.level_edge_length()), Num(s.elapsed_seconds()), Num(per_second),
        Num(s.convergence().displacement_ratio()), Num(s.convergence().volume_ratio()), labels,
        JsonString(bridge_error));
    mesh = std::move(bin);
    last_revision = s.revision();
    last_state = s.state();
    if (s.iteration() != last_history_iteration || s.revision() != 0) {
      history.push_back(absl::StrFormat("{\"iteration\": %d, \"revision\": %d, \"volumes\": {%s}}",
                                        s.iteration(), s.revision(), volumes));
      last_history_iteration = s.iteration();
      while (history.size() > kMaxHistory) history.pop_front();
    }
    // A mesh too large for the page: decimated from the next stream on.
    if (options.decimation_cell == 0 && decimation == 0 && s.num_vertices() > kMaxViewVertices) {
      decimation = 2 * s.level_edge_length();
      restart = true;
    }
    if (restart) client->EndStream();
  }

  // Follows the session: a stream from its latest snapshot; after its end (the session ended),
  // waits for it to evolve again (an edit) and follows it again; after a failure, retries.
  void Bridge() {
    double backoff = 0.25;
    while (true) {
      ddm::v1::SnapshotOptions so;
      so.set_topology(true);
      {
        absl::MutexLock lock(&mu);
        if (stopping) return;
        so.set_decimation_cell(options.decimation_cell > 0 ? options.decimation_cell : decimation);
      }
      const absl::Status st = client->Watch(options.session_id, 0, so,
                                            [this](const ddm::v1::Snapshot& s) { OnSnapshot(s); });
      {
        absl::MutexLock lock(&mu);
        if (stopping) return;
        if (st.ok() || absl::IsCancelled(st)) {
          bridge_error.clear();
          backoff = 0.25;
        } else {
          bridge_error = absl::StrCat("stream: ", st.ToString());
          ++seq;  // The page hears of it.
        }
      }
      if (st.ok()) {
        // Ended: until an edit makes it evolve again.
        while (true) {
          {
            absl::MutexLock lock(&mu);
            auto stop = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu) { return stopping; };
            if (mu.AwaitWithTimeout(absl::Condition(&stop), absl::Milliseconds(300))) return;
          }
          auto s = client->GetSession(options.session_id);
          if (!s.ok()) continue;
          absl::MutexLock lock(&mu);
          if (s->revision() != last_revision || !Ended(s->state())) break;
        }
      } else if (!absl::IsCancelled(st)) {
        absl::MutexLock lock(&mu);
        auto stop = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu) { return stopping; };
        if (mu.AwaitWithTimeout(absl::Condition(&stop), absl::Seconds(backoff))) return;
        backoff = std::min(4.0, 2 * backoff);
      }
    }
  }

  // Server-sent events: the latest snapshot's JSON whenever there is a newer one (a client
  // that reads slowly gets the latest, never a queue), a comment every 15 s to keep it open.
  void Events(const httplib::Request&, httplib::Response& res) {
    // Each open stream holds one of the server's threads.
    if (++event_streams > kMaxEventStreams) {
      --event_streams;
      res.status = 503;
      res.set_content(ErrorJson(absl::ResourceExhaustedError(absl::StrCat(
                          "at most ", kMaxEventStreams, " pages may follow the session at once"))),
                      "application/json");
      return;
    }
    auto last = std::make_shared<int64_t>(-1);
    res.set_header("Cache-Control", "no-store");
    res.set_chunked_content_provider(
        "text/event-stream",
        [this, last](size_t, httplib::DataSink& sink) {
          std::string message;
          {
            absl::MutexLock lock(&mu);
            auto ready = [&]() ABSL_SHARED_LOCKS_REQUIRED(mu) { return stopping || seq != *last; };
            const bool news = mu.AwaitWithTimeout(absl::Condition(&ready), absl::Seconds(15));
            if (stopping) return false;
            if (news) {
              *last = seq;
              message = absl::StrCat("data: ", meta, "\n\n");
            } else {
              message = ": keepalive\n\n";
            }
          }
          return sink.write(message.data(), message.size());
        },
        [this](bool) { --event_streams; });
  }

  void Slice(const httplib::Request& req, httplib::Response& res) {
    if (options.volume == nullptr) {
      res.status = 404;
      res.set_content(ErrorJson(absl::NotFoundError("no volume: start the viewer with --volume")),
                      "application/json");
      return;
    }
    const std::string view = req.get_param_value("view");
    volume::Point3 at;
    if ((view != "axial" && view != "coronal" && view != "sagittal") ||
        !ParsePoint(req.get_param_value("at"), &at)) {
      res.status = 400;
      res.set_content(ErrorJson(absl::InvalidArgumentError(
                          "slice: view=axial|coronal|sagittal and at=x,y,z (LPS mm) expected")),
                      "application/json");
      return;
    }
    const volume::PatientView v = view == "axial"     ? volume::PatientView::kAxial
                                  : view == "coronal" ? volume::PatientView::kCoronal
                                                      : volume::PatientView::kSagittal;
    const volume::GreySlice g = volume::RenderGreySlice(*options.volume, v, at, window);
    const auto& d = g.grid;
    const std::string json = absl::StrFormat(
        "{\"width\": %d, \"height\": %d, \"spacing\": %.9g, \"origin\": [%.9g, %.9g, %.9g], "
        "\"col\": [%g, %g, %g], \"row\": [%g, %g, %g]}",
        d.width, d.height, d.spacing, d.origin[0], d.origin[1], d.origin[2], d.col[0], d.col[1],
        d.col[2], d.row[0], d.row[1], d.row[2]);
    std::string body;
    Append(&body, static_cast<uint32_t>(json.size()));
    body += json;
    body.append(reinterpret_cast<const char*>(g.grey.data()), g.grey.size());
    res.set_content(body, "application/octet-stream");
  }

  void Info(httplib::Response& res) {
    auto s = client->GetSession(options.session_id);
    if (!s.ok()) {
      res.status = HttpStatusOf(s.status().code());
      res.set_content(ErrorJson(s.status()), "application/json");
      return;
    }
    std::string labels;
    for (const auto& d : s->request().label_descriptions()) {
      if (!labels.empty()) labels += ", ";
      absl::StrAppendFormat(&labels, "{\"label\": %d, \"name\": %s%s}", d.label(),
                            JsonString(d.name()),
                            d.has_rgb() ? absl::StrFormat(", \"rgb\": %d", d.rgb()) : "");
    }
    std::string box = "null", spacing = "1";
    if (options.volume) {
      const auto b = options.volume->frame.PhysicalBounds();
      box = absl::StrFormat("[[%.9g, %.9g, %.9g], [%.9g, %.9g, %.9g]]", b[0][0], b[0][1], b[0][2],
                            b[1][0], b[1][1], b[1][2]);
      const auto& sp = options.volume->frame.spacing;
      spacing = absl::StrFormat("%.9g", std::min({sp[0], sp[1], sp[2]}));
    }
    res.set_content(
        absl::StrFormat("{\"session_id\": %s, \"name\": %s, \"box\": %s, \"spacing\": %s, "
                        "\"labels\": [%s], \"seeds\": %d}",
                        JsonString(s->session_id()), JsonString(s->name()), box, spacing, labels,
                        s->request().seeds_size()),
        "application/json");
  }

  void Edit(const httplib::Request& req, httplib::Response& res) {
    ddm::v1::EditSessionRequest edit;
    google::protobuf::util::JsonParseOptions jo;
    const auto parsed = google::protobuf::util::JsonStringToMessage(req.body, &edit, jo);
    if (!parsed.ok()) {
      res.status = 400;
      res.set_content(ErrorJson(absl::InvalidArgumentError(
                          absl::StrCat("edit: not an EditSessionRequest: ", parsed.ToString()))),
                      "application/json");
      return;
    }
    edit.set_session_id(options.session_id);  // This page's session only.
    auto r = client->EditSession(edit);
    if (!r.ok()) {
      res.status = HttpStatusOf(r.status().code());
      res.set_content(ErrorJson(r.status()), "application/json");
      return;
    }
    std::string json;
    google::protobuf::util::JsonPrintOptions po;
    po.always_print_primitive_fields = true;
    if (!google::protobuf::util::MessageToJsonString(*r, &json, po).ok()) json = "{}";
    res.set_content(json, "application/json");
  }

  void Routes() {
    http.new_task_queue = [] { return new httplib::ThreadPool(kHttpThreads); };
    // Not SO_REUSEPORT (httplib's default): a second viewer on the same port must fail to
    // listen, not share the port and answer half of the page's calls with its own key.
    http.set_socket_options([](socket_t sock) {
      int yes = 1;
      setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
    });
    http.set_keep_alive_timeout(2);
    http.set_payload_max_length(kMaxEditBody);
    http.set_read_timeout(10, 0);
    http.set_write_timeout(10, 0);
    http.set_mount_point("/", options.web_dir);
    http.set_file_extension_and_mimetype_mapping("js", "text/javascript");
    http.set_file_extension_and_mimetype_mapping("mjs", "text/javascript");
    // Every API call carries the key: another local page cannot read or drive the session.
    http.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
      if (req.path.rfind("/api/", 0) == 0 && !Authorized(req)) {
        res.status = 403;
        res.set_content(ErrorJson(absl::PermissionDeniedError(
                            "the page's key is missing or wrong (open the address ddm printed)")),
                        "application/json");
        return httplib::Server::HandlerResponse::Handled;
      }
      return httplib::Server::HandlerResponse::Unhandled;
    });
    http.Get("/api/events",
             [this](const httplib::Request& q, httplib::Response& r) { Events(q, r); });
    http.Get("/api/meta", [this](const httplib::Request&, httplib::Response& r) {
      absl::MutexLock lock(&mu);
      r.set_content(meta, "application/json");
    });
    http.Get("/api/mesh", [this](const httplib::Request&, httplib::Response& r) {
      std::string body;
      {
        absl::MutexLock lock(&mu);
        body = mesh;
      }
      r.set_header("Cache-Control", "no-store");
      r.set_content(body, "application/octet-stream");
    });
    http.Get("/api/history", [this](const httplib::Request&, httplib::Response& r) {
      absl::MutexLock lock(&mu);
      r.set_content(absl::StrCat("[", absl::StrJoin(history, ", "), "]"), "application/json");
    });
    http.Get("/api/slice",
             [this](const httplib::Request& q, httplib::Response& r) { Slice(q, r); });
    http.Get("/api/info", [this](const httplib::Request&, httplib::Response& r) { Info(r); });
    http.Post("/api/edit", [this](const httplib::Request& q, httplib::Response& r) { Edit(q, r); });
  }
};

ViewServer::ViewServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
ViewServer::~ViewServer() { Stop(); }

absl::StatusOr<std::unique_ptr<ViewServer>> ViewServer::Start(Client* client, ViewOptions options) {
  const size_t colon = options.listen.rfind(':');
  int port = -1;
  if (colon == std::string::npos || !absl::SimpleAtoi(options.listen.substr(colon + 1), &port) ||
      port < 0 || port > 65535) {
    return absl::InvalidArgumentError(
        absl::StrCat("--listen ", options.listen, ": expected HOST:PORT (e.g. 127.0.0.1:8080)"));
  }
  const std::string host = options.listen.substr(0, colon);
  if (!std::filesystem::exists(std::filesystem::path(options.web_dir) / "index.html")) {
    return absl::InvalidArgumentError(
        absl::StrCat("the viewer's page is not in ", options.web_dir));
  }
  if (options.key.empty()) options.key = RandomKey();
  auto impl = std::make_unique<Impl>();
  impl->client = client;
  impl->options = std::move(options);
  if (impl->options.volume) impl->window = volume::DisplayWindow(*impl->options.volume);
  impl->Routes();
  impl->port = port == 0 ? impl->http.bind_to_any_port(host)
                         : (impl->http.bind_to_port(host, port) ? port : -1);
  if (impl->port < 0) {
    return absl::UnavailableError(
        absl::StrCat("--listen ", impl->options.listen, ": cannot listen there (taken?)"));
  }
  Impl* p = impl.get();
  impl->http_thread = std::thread([p] { p->http.listen_after_bind(); });
  impl->bridge_thread = std::thread([p] { p->Bridge(); });
  return std::unique_ptr<ViewServer>(new ViewServer(std::move(impl)));
}

int ViewServer::port() const { return impl_->port; }

std::string ViewServer::url() const {
  std::string host = impl_->options.listen.substr(0, impl_->options.listen.rfind(':'));
  if (host.empty() || host == "0.0.0.0") host = "127.0.0.1";
  return absl::StrCat("http://", host, ":", impl_->port, "/?key=", impl_->options.key);
}

int64_t ViewServer::snapshots() const { return impl_->snapshots.load(); }

void ViewServer::Stop() {
  if (!impl_) return;
  {
    absl::MutexLock lock(&impl_->mu);
    if (impl_->stopping) return;
    impl_->stopping = true;
  }
  impl_->client->EndStream();
  impl_->http.stop();
  if (impl_->http_thread.joinable()) impl_->http_thread.join();
  if (impl_->bridge_thread.joinable()) impl_->bridge_thread.join();
}

absl::StatusOr<std::string> ViewerDir() {
  std::string dir;
  if (const char* env = std::getenv("DDM_VIEWER_DIR"); env != nullptr && *env != '\0') {
    dir = env;
  } else {
    std::error_code ec;
    const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
    if (ec) return absl::NotFoundError("cannot find the running executable (/proc/self/exe)");
    // Beside it in a build tree; in share/ddm/viewer once installed (the container image).
    dir = (exe.parent_path() / "viewer").string();
    const auto installed = exe.parent_path().parent_path() / "share" / "ddm" / "viewer";
    if (!std::filesystem::exists(std::filesystem::path(dir) / "index.html", ec) &&
        std::filesystem::exists(installed / "index.html", ec)) {
      dir = installed.string();
    }
  }
  for (const char* f : {"index.html", "viewer.js", "three.module.js", "OrbitControls.js"}) {
    if (!std::filesystem::exists(std::filesystem::path(dir) / f)) {
      return absl::NotFoundError(absl::StrCat(
          "the viewer's ", f, " is not in ", dir,
          " (run deploy/install-deps.sh, which installs three.js from npm, then build again)"));
    }
  }
  return dir;
}

}  // namespace ddm::client

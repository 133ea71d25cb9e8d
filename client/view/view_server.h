// The live viewer's local web server (`ddm view`, `ddm segment --view`): serves the page, bridges
// the session's snapshot stream to it (server-sent events, latest snapshot only: a slow browser
// skips iterations, it never gets a backlog), reslices the volume for its three patient planes
// and forwards its edits (EditSession). Binds to loopback by default; every API call needs the
// page's key, so that other local pages and hosts cannot drive it.
#ifndef DDM_CLIENT_VIEW_VIEW_SERVER_H_
#define DDM_CLIENT_VIEW_VIEW_SERVER_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "ddm/client/client.h"
#include "ddm/volume/image.h"

namespace ddm::client {

struct ViewOptions {
  // host:port the page is served on (port 0: a free one).
  std::string listen = "127.0.0.1:8080";
  // The session to show.
  std::string session_id;
  // The page's files (index.html, viewer.js, three.module.js, OrbitControls.js).
  std::string web_dir;
  // The session's intensity volume, for the slices (null: the page shows no slices). Must
  // outlive the server.
  std::shared_ptr<const volume::Volume> volume;
  // Mesh decimation for the page, mm (0: none while the mesh has at most kMaxViewVertices
  // vertices, then a cell of two edge lengths).
  double decimation_cell = 0;
  // The page's key (empty: a random one).
  std::string key;
};

// Vertices the page gets without decimation (ViewOptions.decimation_cell = 0).
inline constexpr int64_t kMaxViewVertices = 100000;

class ViewServer {
 public:
  // Listens and starts the bridge; `client` (not owned, must outlive the server) is used by the
  // bridge's stream and the page's calls. InvalidArgument for a bad listen address or web_dir,
  // Unavailable when the address is taken.
  static absl::StatusOr<std::unique_ptr<ViewServer>> Start(Client* client, ViewOptions options);
  ~ViewServer();
  ViewServer(const ViewServer&) = delete;
  ViewServer& operator=(const ViewServer&) = delete;

  // The port it listens on, and the page's address with its key.
  int port() const;
  std::string url() const;
  // Snapshots the bridge has received so far.
  int64_t snapshots() const;
  // Stops serving and the bridge (idempotent).
  void Stop();

 private:
  struct Impl;
  explicit ViewServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// The viewer's files beside the running executable (<dir of /proc/self/exe>/viewer, else
// <that dir>/../share/ddm/viewer), or $DDM_VIEWER_DIR when set. NotFound, saying how to install
// them, when index.html or three.js is missing.
absl::StatusOr<std::string> ViewerDir();

}  // namespace ddm::client

#endif  // DDM_CLIENT_VIEW_VIEW_SERVER_H_

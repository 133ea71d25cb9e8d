// Progress display of a running session: one updating line on a terminal (iteration, vertices,
// per-label volume, iterations/s, elapsed), plain lines otherwise, nothing with --quiet.
#ifndef DDM_CLIENT_CLI_PROGRESS_H_
#define DDM_CLIENT_CLI_PROGRESS_H_

#include <chrono>
#include <cstdint>
#include <string>

#include "ddm/v1/segmentation.pb.h"

namespace ddm::client {

class Progress {
 public:
  // Writes to stderr; `tty`: rewrite one line in place.
  Progress(bool quiet, bool tty);
  void Update(const ddm::v1::Snapshot& s);
  // A message on its own line.
  void Say(const std::string& line);
  // Ends the updating line.
  void Done();

 private:
  const bool quiet_, tty_;
  const std::chrono::steady_clock::time_point start_;
  bool open_ = false;  // A TTY line is being updated.
  int64_t first_iteration_ = -1;
};

}  // namespace ddm::client

#endif  // DDM_CLIENT_CLI_PROGRESS_H_

// Progress display of a running session: one updating line on a terminal (iteration, level,
// vertices, per-label volume, the convergence window against its tolerances, iterations/s,
// elapsed, a lower bound of the time left at the final level), plain lines otherwise, nothing
// with --quiet; uploads as bytes, share and rate; the stop reason in words.
#ifndef DDM_CLIENT_CLI_PROGRESS_H_
#define DDM_CLIENT_CLI_PROGRESS_H_

#include <chrono>
#include <cstdint>
#include <string>

#include "ddm/v1/segmentation.pb.h"

namespace ddm::client {

class Progress {
 public:
  // Writes to stderr; `tty`: rewrite one line in place. `every`: the stream's --every (the
  // iterations it skips on purpose are not reported as skipped).
  Progress(bool quiet, bool tty, int every = 1);
  void Update(const ddm::v1::Snapshot& s);
  // `done` of `total` bytes of `what` sent: on a terminal an updating line (at most ten a
  // second), else nothing until it is done.
  void Transfer(const std::string& what, uint64_t done, uint64_t total);
  // A message on its own line.
  void Say(const std::string& line);
  // What is going on now, on a terminal only (an updating line the next output replaces):
  // errors stay one line in logs.
  void Status(const std::string& line);
  // Ends the updating line.
  void Done();

  // The progress line of a snapshot after `elapsed` seconds at `rate` iterations/s.
  static std::string Line(const ddm::v1::Snapshot& s, double rate, double elapsed, int every);

 private:
  void Show(const std::string& line);
  const bool quiet_, tty_;
  const int every_;
  const std::chrono::steady_clock::time_point start_;
  bool open_ = false;  // A TTY line is being updated.
  int64_t first_iteration_ = -1;
  std::chrono::steady_clock::time_point transfer_start_, transfer_shown_;
  uint64_t transfer_first_ = 0;
};

// Why a session stopped, in words, from its final snapshot and the parameters it ran with
// (e.g. "converged at the final level (1.5 mm): over the last 8 iterations ...").
std::string ExplainStop(const ddm::v1::Snapshot& s, const ddm::v1::ConvergenceParameters& c);

}  // namespace ddm::client

#endif  // DDM_CLIENT_CLI_PROGRESS_H_

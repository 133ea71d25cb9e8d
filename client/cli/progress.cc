// Progress: formatting of the per-snapshot line.
#include "progress.h"

#include <cstdio>

#include "absl/strings/str_format.h"

namespace ddm::client {

Progress::Progress(bool quiet, bool tty)
    : quiet_(quiet), tty_(tty), start_(std::chrono::steady_clock::now()) {}

void Progress::Update(const ddm::v1::Snapshot& s) {
  if (quiet_) return;
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  if (first_iteration_ < 0) first_iteration_ = s.iteration();
  const double rate = elapsed > 0 ? (s.iteration() - first_iteration_) / elapsed : 0;
  std::string line =
      absl::StrFormat("iteration %4d  %7d vertices", s.iteration(), s.num_vertices());
  for (const auto& l : s.labels()) {
    absl::StrAppendFormat(&line, "  label %d: %.6g mm³", l.label(), l.volume());
  }
  absl::StrAppendFormat(&line, "  %.1f it/s  %.1f s", rate, elapsed);
  if (s.skipped() > 0) absl::StrAppendFormat(&line, "  (%d skipped)", s.skipped());
  if (s.final()) line += "  done";
  if (tty_) {
    std::fprintf(stderr, "\r\033[K%s", line.c_str());
    open_ = true;
  } else {
    std::fprintf(stderr, "%s\n", line.c_str());
  }
  std::fflush(stderr);
}

void Progress::Say(const std::string& line) {
  if (quiet_) return;
  Done();
  std::fprintf(stderr, "%s\n", line.c_str());
}

void Progress::Done() {
  if (open_) std::fprintf(stderr, "\n");
  open_ = false;
}

}  // namespace ddm::client

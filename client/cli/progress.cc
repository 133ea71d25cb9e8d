// Progress: formatting of the per-snapshot line, transfers, the stop reason.
#include "progress.h"

#include <algorithm>
#include <cstdio>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace ddm::client {
namespace {

std::string Ratio(double r) {
  if (r >= 1e8) return "∞";
  return r < 10 ? absl::StrFormat("%.2f", r) : absl::StrFormat("%.0f", r);
}

std::string Megabytes(uint64_t b) { return absl::StrFormat("%.1f MB", b / 1e6); }

}  // namespace

Progress::Progress(bool quiet, bool tty, int every)
    : quiet_(quiet),
      tty_(tty),
      every_(std::max(1, every)),
      start_(std::chrono::steady_clock::now()) {}

std::string Progress::Line(const ddm::v1::Snapshot& s, double rate, double elapsed, int every) {
  const ddm::v1::ConvergenceProgress& c = s.convergence();
  std::string line = absl::StrFormat("iteration %4d", s.iteration());
  if (c.levels() > 0) {
    absl::StrAppendFormat(&line, "  level %d/%d (%.3g mm)", s.level() + 1, c.levels(),
                          s.level_edge_length());
  }
  absl::StrAppendFormat(&line, "  %7d vertices", s.num_vertices());
  for (const auto& l : s.labels()) {
    absl::StrAppendFormat(&line, "  label %d: %.6g mm³", l.label(), l.volume());
  }
  if (c.window() > 0) {
    absl::StrAppendFormat(&line, "  window %d/%d", c.window_iterations(), c.window());
    if (c.measured()) {
      absl::StrAppend(&line, ": moves ", Ratio(c.displacement_ratio()), "×, volume ",
                      Ratio(c.volume_ratio()), "× tolerance");
    }
  }
  absl::StrAppendFormat(&line, "  %.1f it/s  %.1f s", rate, elapsed);
  // At the final level: at least the window's missing iterations (or the next check) remain.
  if (c.levels() > 0 && s.level() + 1 == c.levels() && c.window() > 0 && rate > 0 && !s.final()) {
    const int left = std::max(1, c.window() - c.window_iterations());
    absl::StrAppendFormat(&line, "  final level: ≥ %d it (≥ %.1f s) left", left, left / rate);
  }
  // Iterations the stream skipped beyond those --every skips on purpose (the client was slow).
  const int64_t expected = s.final() ? s.skipped() : every - 1;
  if (s.skipped() > expected) absl::StrAppendFormat(&line, "  (%d skipped)", s.skipped());
  if (s.final()) line += "  done";
  return line;
}

void Progress::Update(const ddm::v1::Snapshot& s) {
  if (quiet_) return;
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  if (first_iteration_ < 0) first_iteration_ = s.iteration();
  const double rate = elapsed > 0 ? (s.iteration() - first_iteration_) / elapsed : 0;
  Show(Line(s, rate, elapsed, every_));
}

void Progress::Transfer(const std::string& what, uint64_t done, uint64_t total) {
  if (quiet_ || !tty_) return;
  const auto now = std::chrono::steady_clock::now();
  if (transfer_start_ == std::chrono::steady_clock::time_point() || done < transfer_first_) {
    transfer_start_ = now;
    transfer_first_ = done;
  }
  if (done < total && now - transfer_shown_ < std::chrono::milliseconds(100)) return;
  transfer_shown_ = now;
  const double seconds = std::chrono::duration<double>(now - transfer_start_).count();
  const double rate = seconds > 0 ? (done - transfer_first_) / seconds : 0;
  Show(absl::StrFormat("%s: %3.0f %% (%s of %s, %.0f MB/s)", what,
                       total > 0 ? 100.0 * done / total : 100.0, Megabytes(done), Megabytes(total),
                       rate / 1e6));
}

void Progress::Show(const std::string& line) {
  if (tty_) {
    std::fprintf(stderr, "\r\033[K%s", line.c_str());
    open_ = true;
  } else {
    std::fprintf(stderr, "%s\n", line.c_str());
  }
  std::fflush(stderr);
}

void Progress::Status(const std::string& line) {
  if (quiet_ || !tty_) return;
  Show(line);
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

std::string ExplainStop(const ddm::v1::Snapshot& s, const ddm::v1::ConvergenceParameters& p) {
  const ddm::v1::ConvergenceProgress& c = s.convergence();
  const std::string level =
      c.levels() > 0 ? absl::StrFormat("level %d of %d (%.3g mm)", s.level() + 1, c.levels(),
                                       s.level_edge_length())
                     : absl::StrFormat("level %d (%.3g mm)", s.level() + 1, s.level_edge_length());
  const std::string where =
      c.measured() ? absl::StrCat("; its last window of ", c.window(), " iterations moved ",
                                  Ratio(c.displacement_ratio()), "× and changed the volumes ",
                                  Ratio(c.volume_ratio()), "× their tolerances")
                   : "";
  switch (s.stop_reason()) {
    case ddm::v1::STOP_REASON_CONVERGED:
      return absl::StrCat(
          "converged at the final ", level, ": over its last ", c.window() > 0 ? c.window() : 8,
          " iterations no vertex moved more than its tolerance (--displacement_tolerance ",
          p.has_displacement_tolerance() ? absl::StrCat(p.displacement_tolerance()) : "2.5",
          " steps) and no label's volume changed by more than --volume_tolerance (",
          p.has_volume_tolerance() ? absl::StrCat(p.volume_tolerance()) : "0.002", ")");
    case ddm::v1::STOP_REASON_MAX_ITERATIONS:
      return absl::StrCat("stopped at the iteration cap (--max_iterations ", s.iteration(),
                          ") before converging, at ", level, where);
    case ddm::v1::STOP_REASON_MAX_VERTICES:
      return absl::StrCat("stopped: the interface outgrew --max_vertices (", s.num_vertices(),
                          " vertices; a leak into the background?) at ", level);
    case ddm::v1::STOP_REASON_MAX_TIME:
      return absl::StrCat("stopped: the evolution ran for --max_seconds (",
                          absl::StrFormat("%.0f", s.elapsed_seconds()),
                          " s) before converging, at ", level, where);
    default:
      break;
  }
  if (s.state() == ddm::v1::SESSION_STATE_CANCELLED) return "cancelled";
  if (s.state() == ddm::v1::SESSION_STATE_FAILED) return "failed";
  return "";
}

}  // namespace ddm::client

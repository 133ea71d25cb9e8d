// ddm_bench: the engine's benchmarks, printed as tables (and as JSON with --json=FILE).
//
//   ddm_bench iteration   one iteration vs interface vertex count, per step, and its ratio to a
//                         bare CGAL Delaunay build of the same points measured in the same run
//   ddm_bench enright     Enright's deformation test: volume change at T/2 and T per edge length
//   ddm_bench sizing      the iteration with curvature-adaptive sizing vs uniform sizing, same
//                         balls, same run
#include <CGAL/Delaunay_triangulation_3.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "ddm/engine/deformable_model.h"
#include "ddm/engine/sizing_field.h"
#include "ddm/engine/velocity_fields.h"

ABSL_FLAG(std::string, json, "", "also write the results as JSON to this file");
ABSL_FLAG(int, repeats, 7, "iteration: iterations measured per size (median reported)");
ABSL_FLAG(std::string, vertices, "5000,20000,80000", "iteration: target interface vertex counts");
ABSL_FLAG(std::string, threads, "1,2", "iteration: threads per step, one table row each");
ABSL_FLAG(std::string, edge_lengths, "0.02,0.01,0.005", "enright: edge lengths (unit cube)");
ABSL_FLAG(double, period, 3.0, "enright: period T of the field");
ABSL_FLAG(double, cfl, 0.25, "enright: largest displacement per step, in units of h");

namespace {

using ddm::engine::CurvatureSizing;
using ddm::engine::DeformableModel;
using ddm::engine::ModelOptions;
using ddm::engine::Snapshot;
using ddm::engine::Vec3;
using Clock = std::chrono::steady_clock;
using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using BareDelaunay = CGAL::Delaunay_triangulation_3<Kernel>;

// The process's peak resident set so far, MB (rows run in increasing size: each row's peak).
double PeakRssMb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss / 1024.0;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

std::vector<double> ParseList(const std::string& s) {
  std::vector<double> out;
  for (absl::string_view part : absl::StrSplit(s, ',', absl::SkipEmpty())) {
    double v;
    if (absl::SimpleAtod(part, &v)) out.push_back(v);
  }
  return out;
}

// Seconds to build the Delaunay triangulation of the model's points and its frame, plain CGAL.
double BareBuild(const std::vector<Vec3>& positions, const std::vector<Vec3>& frame) {
  std::vector<Kernel::Point_3> points;
  points.reserve(positions.size() + frame.size());
  for (const Vec3& p : frame) points.emplace_back(p.x, p.y, p.z);
  for (const Vec3& p : positions) points.emplace_back(p.x, p.y, p.z);
  const auto t0 = Clock::now();
  BareDelaunay dt(points.begin(), points.end());
  const double s = Since(t0);
  if (dt.number_of_vertices() < positions.size()) std::fprintf(stderr, "duplicates?\n");
  return s;
}

// Four balls of radius 0.15 in the unit cube (labels 1, 2, 3, 1), and the edge length that gives
// them about `vertices` interface vertices: area 4·4π r², (√3/2) h² per vertex.
const std::vector<ddm::engine::SphereSeed> kFourBalls = {{{0.3, 0.3, 0.5}, 0.15, 1},
                                                         {{0.7, 0.3, 0.5}, 0.15, 2},
                                                         {{0.3, 0.7, 0.5}, 0.15, 3},
                                                         {{0.7, 0.7, 0.5}, 0.15, 1}};
double FourBallsEdgeLength(double vertices) {
  const double area = 4 * 4 * M_PI * 0.15 * 0.15;
  return std::sqrt(area / (vertices * std::sqrt(3.0) / 2));
}

std::string RunIteration() {
  std::string json = "\"iteration\": [";
  std::printf("## One iteration vs interface vertex count (rotation, median of %d)\n\n",
              absl::GetFlag(FLAGS_repeats));
  std::printf(
      "| vertices | threads | cells | velocity | advect | resample | omega | delaunay | labelling "
      "| cleanup | interface | total (s) | bare CGAL build (s) | ratio | walk steps/cell "
      "| snapshot (s) | volumes only (s) | peak RSS (MB) |\n");
  std::printf(
      "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
      "\n");
  bool first = true;
  // Warm-up, untimed: the first triangulations of a process pay for the heap's growth (page
  // faults; the first row's bare builds took 25-40 % longer than the same builds a row later).
  {
    const std::vector<double> targets = ParseList(absl::GetFlag(FLAGS_vertices));
    ModelOptions options;
    options.domain = {{0, 0, 0}, {1, 1, 1}};
    options.edge_length = FourBallsEdgeLength(*std::max_element(targets.begin(), targets.end()));
    auto model = DeformableModel::FromSpheres(options, kFourBalls);
    const ddm::engine::RotationField field({0.5, 0.5, 0.5}, {0.3, 0.4, 1.0}, 1.0);
    for (int r = 0; r < 2 && model.ok(); ++r) {
      if (!(*model)->Step(field, 0.25 * options.edge_length / 0.3).ok()) break;
      BareBuild((*model)->TakeSnapshot().mesh.positions, (*model)->FramePoints());
    }
  }
  for (const double target : ParseList(absl::GetFlag(FLAGS_vertices))) {
    for (const double threads : ParseList(absl::GetFlag(FLAGS_threads))) {
      ModelOptions options;
      options.domain = {{0, 0, 0}, {1, 1, 1}};
      options.edge_length = FourBallsEdgeLength(target);
      options.threads = static_cast<int>(threads);
      auto model = DeformableModel::FromSpheres(options, kFourBalls);
      if (!model.ok()) {
        std::fprintf(stderr, "%s\n", model.status().ToString().c_str());
        continue;
      }
      // A rotation about the domain's centre moving the vertices by about h/4 per iteration.
      const ddm::engine::RotationField field({0.5, 0.5, 0.5}, {0.3, 0.4, 1.0}, 1.0);
      const double dt = 0.25 * options.edge_length / 0.3;
      std::vector<double> steps[9], bare, ratio, walk, snapshot, volumes_only;
      Snapshot s;
      for (int r = 0; r < absl::GetFlag(FLAGS_repeats); ++r) {
        if (!(*model)->Step(field, dt).ok()) break;
        const auto t0 = Clock::now();
        s = (*model)->TakeSnapshot();
        snapshot.push_back(Since(t0));
        // What a convergence test or a stats-only stream asks for: no mesh copy, no topology.
        const auto t1 = Clock::now();
        const Snapshot light = (*model)->TakeSnapshot({/*mesh=*/false, /*topology=*/false});
        volumes_only.push_back(Since(t1));
        if (light.labels.size() != s.labels.size()) std::abort();
        const auto& t = s.timings;
        const double values[9] = {t.velocity,  t.advect,  t.resample,  t.omega, t.delaunay,
                                  t.labelling, t.cleanup, t.interface, t.total};
        for (int k = 0; k < 9; ++k) steps[k].push_back(values[k]);
        // The faster of two builds: the machine's noise only ever slows one down.
        const double b = std::min(BareBuild(s.mesh.positions, (*model)->FramePoints()),
                                  BareBuild(s.mesh.positions, (*model)->FramePoints()));
        bare.push_back(b);
        ratio.push_back(t.total / b);
        walk.push_back(static_cast<double>(s.counters.walk_steps) / s.num_cells);
      }
      std::printf("| %lld | %d | %lld |", static_cast<long long>(s.num_vertices), options.threads,
                  static_cast<long long>(s.num_cells));
      for (int k = 0; k < 8; ++k) std::printf(" %.4f |", Median(steps[k]));
      std::printf(" %.4f | %.4f | %.2f | %.2f | %.4f | %.4f | %.0f |\n", Median(steps[8]),
                  Median(bare), Median(ratio), Median(walk), Median(snapshot), Median(volumes_only),
                  PeakRssMb());
      std::fflush(stdout);
      absl::StrAppend(
          &json, first ? "" : ",",
          absl::StrFormat("{\"vertices\": %d, \"threads\": %d, \"cells\": %d, "
                          "\"total_s\": %.6f, \"delaunay_s\": %.6f, "
                          "\"labelling_s\": %.6f, \"bare_build_s\": %.6f, "
                          "\"ratio\": %.4f}",
                          s.num_vertices, options.threads, s.num_cells, Median(steps[8]),
                          Median(steps[4]), Median(steps[5]), Median(bare), Median(ratio)));
      first = false;
    }
  }
  std::printf("\n");
  return json + "]";
}

// The four rotating balls of RunIteration, twice from the same start: one model with uniform
// sizing, one with curvature sizing (h_min = h/2, h_max = 4h, accuracy set so that the balls'
// curvature asks for h: the same vertex count), updated every iteration as the segmentation does.
// The iterations alternate between the two models, so the noise hits both alike.
std::string RunSizing() {
  std::string json = "\"sizing\": [";
  std::printf("## Curvature-adaptive vs uniform sizing (rotation, median of %d)\n\n",
              absl::GetFlag(FLAGS_repeats));
  std::printf(
      "| vertices (uniform) | vertices (adaptive) | uniform iteration (s) | adaptive iteration "
      "(s) | of which Update (s) | EdgeLength (µs/call) | ratio |\n");
  std::printf("|---:|---:|---:|---:|---:|---:|---:|\n");
  bool first = true;
  for (const double target : ParseList(absl::GetFlag(FLAGS_vertices))) {
    ModelOptions options;
    options.domain = {{0, 0, 0}, {1, 1, 1}};
    const double h = FourBallsEdgeLength(target);
    options.edge_length = h;
    auto uniform = DeformableModel::FromSpheres(options, kFourBalls);
    auto adaptive = DeformableModel::FromSpheres(options, kFourBalls);
    if (!uniform.ok() || !adaptive.ok()) {
      std::fprintf(stderr, "%s\n", (uniform.ok() ? adaptive : uniform).status().ToString().c_str());
      continue;
    }
    // κ = 1/r on a ball of radius r, and h_v = accuracy/κ.
    auto sizing = std::make_shared<CurvatureSizing>(h / 2, 4 * h, h / 0.15);
    sizing->Update((*adaptive)->mesh());
    if (!(*adaptive)->SetSizing(sizing).ok()) continue;
    const ddm::engine::RotationField field({0.5, 0.5, 0.5}, {0.3, 0.4, 1.0}, 1.0);
    const double dt = 0.25 * h / 0.3;
    std::vector<double> uniform_s, adaptive_s, update_s, query_us, ratio;
    for (int r = 0; r < absl::GetFlag(FLAGS_repeats); ++r) {
      auto t0 = Clock::now();
      if (!(*uniform)->Step(field, dt).ok()) break;
      const double u = Since(t0);
      t0 = Clock::now();
      sizing->Update((*adaptive)->mesh());
      const double up = Since(t0);
      if (!(*adaptive)->Step(field, dt).ok()) break;
      const double a = Since(t0);
      // EdgeLength at every edge's midpoint (what resampling asks), timed alone.
      const auto& mesh = (*adaptive)->mesh();
      t0 = Clock::now();
      double sum = 0;
      for (const auto& t : mesh.triangles) {
        for (int k = 0; k < 3; ++k) {
          sum += sizing->EdgeLength((mesh.positions[t[k]] + mesh.positions[t[(k + 1) % 3]]) * 0.5);
        }
      }
      const double calls = 3.0 * mesh.triangles.size();
      query_us.push_back(Since(t0) / calls * 1e6 + (sum < 0 ? 1 : 0));
      uniform_s.push_back(u);
      adaptive_s.push_back(a);
      update_s.push_back(up);
      ratio.push_back(a / u);
    }
    const size_t nu = (*uniform)->mesh().num_vertices(), na = (*adaptive)->mesh().num_vertices();
    std::printf("| %zu | %zu | %.4f | %.4f | %.4f | %.3f | %.2f |\n", nu, na, Median(uniform_s),
                Median(adaptive_s), Median(update_s), Median(query_us), Median(ratio));
    std::fflush(stdout);
    absl::StrAppend(&json, first ? "" : ",",
                    absl::StrFormat("{\"vertices_uniform\": %d, \"vertices_adaptive\": %d, "
                                    "\"uniform_s\": %.6f, \"adaptive_s\": %.6f, "
                                    "\"update_s\": %.6f, \"edge_length_us\": %.4f, "
                                    "\"ratio\": %.4f}",
                                    nu, na, Median(uniform_s), Median(adaptive_s), Median(update_s),
                                    Median(query_us), Median(ratio)));
    first = false;
  }
  std::printf("\n");
  return json + "]";
}

std::string RunEnright() {
  const double period = absl::GetFlag(FLAGS_period);
  const double cfl = absl::GetFlag(FLAGS_cfl);
  std::string json = absl::StrFormat("\"enright\": {\"period\": %g, \"runs\": [", period);
  std::printf("## Enright deformation test (T = %g, sphere r = 0.15 at (0.35, 0.35, 0.35))\n\n",
              period);
  std::printf(
      "| h | steps | vertices t=0 | max vertices | volume change t=T/2 | "
      "volume change t=T | max dist to sphere t=T | wall (s) | s/step |\n");
  std::printf("|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
  bool first = true;
  for (const double h : ParseList(absl::GetFlag(FLAGS_edge_lengths))) {
    ModelOptions options;
    options.domain = {{0, 0, 0}, {1, 1, 1}};
    options.edge_length = h;
    const Vec3 c{0.35, 0.35, 0.35};
    auto model = DeformableModel::FromSpheres(options, {{c, 0.15, 1}});
    if (!model.ok()) continue;
    const ddm::engine::EnrightField field(period);
    // |v| <= 2 (at most √(4+1+1) ≈ 2.45): at most cfl·h per step.
    const int steps = 2 * static_cast<int>(std::ceil(period * 2.45 / (cfl * h) / 2));
    const double dt = period / steps;
    const double v0 = (*model)->TakeSnapshot().labels[0].volume;
    const int64_t n0 = (*model)->TakeSnapshot().num_vertices;
    double v_half = 0, v_end = 0;
    int64_t n_max = 0;
    const auto t0 = Clock::now();
    bool ok = true;
    for (int i = 1; i <= steps && ok; ++i) {
      ok = (*model)->Step(field, dt).ok();
      const Snapshot s = (*model)->TakeSnapshot();
      const double v = s.labels.empty() ? 0.0 : s.labels[0].volume;
      n_max = std::max(n_max, s.num_vertices);
      if (i == steps / 2) v_half = v;
      if (i == steps) v_end = v;
      if (i % 100 == 0) {
        std::fprintf(stderr, "  h=%g step %d/%d t=%.3f vertices %lld volume %.3f%%\n", h, i, steps,
                     s.time, static_cast<long long>(s.num_vertices), 100 * v / v0);
      }
    }
    const double wall = Since(t0);
    double max_dist = 0;
    for (const Vec3& p : (*model)->mesh().positions) {
      max_dist = std::max(max_dist, std::fabs(Norm(p - c) - 0.15));
    }
    std::printf("| 1/%.0f | %d | %lld | %lld | %+.3f%% | %+.3f%% | %.4f (%.2f h) | %.1f | %.3f |\n",
                1 / h, steps, static_cast<long long>(n0), static_cast<long long>(n_max),
                100 * (v_half / v0 - 1), 100 * (v_end / v0 - 1), max_dist, max_dist / h, wall,
                wall / steps);
    std::fflush(stdout);
    absl::StrAppend(
        &json, first ? "" : ",",
        absl::StrFormat("{\"h\": %g, \"steps\": %d, \"vertices_start\": %d, "
                        "\"vertices_max\": %d, \"volume_change_half\": %.6f, "
                        "\"volume_change_end\": %.6f, \"max_distance\": %.6f, "
                        "\"wall_s\": %.3f}",
                        h, steps, n0, n_max, v_half / v0 - 1, v_end / v0 - 1, max_dist, wall));
    first = false;
  }
  std::printf("\n");
  return json + "]}";
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<char*> args = absl::ParseCommandLine(argc, argv);
  std::vector<std::string> what(args.begin() + 1, args.end());
  if (what.empty()) what = {"iteration", "enright"};
  std::string json = "{";
  for (size_t i = 0; i < what.size(); ++i) {
    if (i > 0) json += ", ";
    if (what[i] == "iteration") {
      json += RunIteration();
    } else if (what[i] == "enright") {
      json += RunEnright();
    } else if (what[i] == "sizing") {
      json += RunSizing();
    } else {
      std::fprintf(stderr, "ddm_bench: unknown benchmark %s (iteration, enright, sizing)\n",
                   what[i].c_str());
      return 2;
    }
  }
  json += "}\n";
  if (!absl::GetFlag(FLAGS_json).empty()) {
    std::ofstream(absl::GetFlag(FLAGS_json)) << json;
  }
  return 0;
}

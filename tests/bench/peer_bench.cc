// ddm_peer_bench: the linked-tori phantom (paper Fig. 5) segmented from the same sphere by ddm
// and by ITK's own level sets (ThresholdSegmentationLevelSetImageFilter and
// GeodesicActiveContourLevelSetImageFilter), each in its own child process (for its peak
// memory), in the same run. Reports time to the first Dice >= --dice (Dice checks not timed),
// iterations, final Dice, components and Euler characteristic (ddm), peak RSS.
//
//   ddm_peer_bench --sizes=128,256 [--dice=0.99] [--json=FILE]
//
// With --cases (tori128, head): each method run to its own stop from one seed, as a user would
// run it — ddm with its default options; ITK's threshold level set with thresholds from the
// seed ball's statistics (mean ± 3σ); ITK's geodesic active contour on a sigmoid of the
// gradient magnitude whose α, β follow ITK's guide from the image (K1: the 99th percentile of
// the gradient magnitude, K2: its median in the seed ball) — iterations, stop, time, Dice.
//
//   ddm_peer_bench --cases=tori128,head [--json=FILE]
#include <itkBinaryThresholdImageFilter.h>
#include <itkCommand.h>
#include <itkGeodesicActiveContourLevelSetImageFilter.h>
#include <itkGradientMagnitudeRecursiveGaussianImageFilter.h>
#include <itkImage.h>
#include <itkImportImageFilter.h>
#include <itkSigmoidImageFilter.h>
#include <itkThresholdSegmentationLevelSetImageFilter.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <set>
#include <string>
#include <type_traits>
#include <unordered_map>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "ddm/engine/metrics.h"
#include "ddm/engine/segmentation.h"
#include "ddm/volume/head_phantom.h"
#include "ddm/volume/phantoms.h"

ABSL_FLAG(std::string, sizes, "128,256", "phantom sizes (voxels per side)");
ABSL_FLAG(double, dice, 0.99, "Dice to reach");
ABSL_FLAG(int, max_iterations, 2000, "iteration cap of every method");
ABSL_FLAG(std::string, methods, "ddm,itk_threshold,itk_gac", "methods to run");
ABSL_FLAG(std::string, json, "", "also write the results as JSON to this file");
ABSL_FLAG(
    double, ddm_edge, 1.5,
    "ddm's final edge length in voxels at 128³ (scaled with the size unless --ddm_fixed_edge)");
ABSL_FLAG(bool, ddm_fixed_edge, false, "keep ddm's edge length in voxels at every size");
ABSL_FLAG(std::string, ddm_levels, "3", "ddm's coarse levels as multiples of h, coarsest first");
ABSL_FLAG(double, ddm_coarse_step, 0.8, "ddm's step at the coarse levels (fraction of h)");
ABSL_FLAG(bool, verbose, false, "print ddm's progress to stderr");
ABSL_FLAG(int, ddm_check_every, 0,
          "--cases: iterations between ddm's convergence checks (0: the default)");
ABSL_FLAG(int, ddm_window, 0, "--cases: ddm's final-level convergence window (0: the default)");
ABSL_FLAG(double, ddm_tolerance, 0,
          "--cases: ddm's final-level displacement tolerance, steps (0: the default)");
ABSL_FLAG(double, ddm_step, 0, "--cases: ddm's final-level step, fraction of h (0: the default)");
ABSL_FLAG(int, ddm_threads, 2, "threads of ddm's iterations (ITK's filters use every core)");
ABSL_FLAG(double, itk_curvature, 0.2, "curvature scaling of ITK's level sets");
ABSL_FLAG(double, itk_propagation, 1.0, "propagation scaling of ITK's level sets");
ABSL_FLAG(std::string, cases, "",
          "instead of the time-to-Dice table: these cases (tori<N>: tori128, tori256; head), each "
          "method to its own stop with what a user would give it");

namespace {

using Clock = std::chrono::steady_clock;
using ddm::volume::LabelImage;
using ddm::volume::Phantom;
using ItkImage = itk::Image<float, 3>;

struct Result {
  double seconds_to_dice = -1;  // Time to the first Dice >= target; -1: never.
  int iterations_to_dice = -1;
  double seconds_total = 0;
  int iterations = 0;
  double final_dice = 0;
  double best_dice = 0;
  int components = -1;
  int euler = 0;
  int64_t vertices = 0;
  double peak_mb = 0;
};

// Wall time that can be paused while Dice is measured.
class Stopwatch {
 public:
  void Start() { t_ = Clock::now(); }
  void Pause() { total_ += std::chrono::duration<double>(Clock::now() - t_).count(); }
  double seconds() const { return total_; }

 private:
  Clock::time_point t_;
  double total_ = 0;
};

double Dice(const LabelImage& result, const LabelImage& truth) {
  auto d = ddm::engine::DiceScores(result, truth);
  return d.ok() && !d->empty() ? (*d)[0].dice : 0.0;
}

struct Setup {
  ddm::volume::Point3 center;
  double radius;
};

Setup SphereFor(int n) {
  const double c = 0.5 * (n - 1), ring = 0.25 * (n - 1);
  return {{c, c, c}, 0.6 * ring};
}

Result RunDdm(const Phantom& ph, int n, double target) {
  Result r;
  const Setup s = SphereFor(n);
  ddm::engine::SegmentationOptions options;
  // The same surface sampling at every size by default (h = 1.5 voxels at 128³, 3 at 256³),
  // after a coarse level at 2h.
  const double h =
      absl::GetFlag(FLAGS_ddm_edge) * (absl::GetFlag(FLAGS_ddm_fixed_edge) ? 1.0 : n / 128.0);
  options.edge_length = h;
  for (absl::string_view m :
       absl::StrSplit(absl::GetFlag(FLAGS_ddm_levels), ',', absl::SkipEmpty())) {
    double f;
    if (absl::SimpleAtod(m, &f)) options.coarse_levels.push_back(f * h);
  }
  options.coarse_step = absl::GetFlag(FLAGS_ddm_coarse_step);
  options.step = 0.3;
  options.convergence.max_iterations = absl::GetFlag(FLAGS_max_iterations);
  Stopwatch watch;
  watch.Start();
  auto seg = ddm::engine::Segmentation::FromSeeds(
      ph.image, {{{s.center[0], s.center[1], s.center[2]}, s.radius, 1}}, options);
  if (!seg.ok()) {
    std::fprintf(stderr, "ddm: %s\n", seg.status().ToString().c_str());
    return r;
  }
  (*seg)->SetThreads(absl::GetFlag(FLAGS_ddm_threads));
  while (true) {
    absl::StatusOr<ddm::engine::StopReason> reason = (*seg)->Step();
    watch.Pause();
    if (!reason.ok()) break;
    ++r.iterations;
    if (absl::GetFlag(FLAGS_verbose)) {
      const ddm::engine::Snapshot snap = (*seg)->model().TakeSnapshot();
      const ddm::engine::StepCounters& k = snap.counters;
      std::fprintf(
          stderr,
          "ddm it %d level %d vertices %lld cells %lld volume %.0f step %.3f s "
          "(delaunay %.3f, labelling %.3f) inverted %lld ambiguous %lld walk/cell %.2f "
          "fallbacks %lld removed %lld splits %lld merges %lld\n",
          r.iterations, (*seg)->level(), static_cast<long long>(snap.num_vertices),
          static_cast<long long>(snap.num_cells), snap.labels.empty() ? 0.0 : snap.labels[0].volume,
          snap.timings.total, snap.timings.delaunay, snap.timings.labelling,
          static_cast<long long>(k.inverted_cells), static_cast<long long>(k.ambiguous_queries),
          snap.num_cells > 0 ? static_cast<double>(k.walk_steps) / snap.num_cells : 0.0,
          static_cast<long long>(k.walk_fallbacks), static_cast<long long>(k.removed_vertices),
          static_cast<long long>(k.splits), static_cast<long long>(k.merges));
    }
    // Dice at every level: the coarse ones count too when they reach the target.
    if (r.seconds_to_dice < 0) {
      const double d = Dice((*seg)->Labels(), ph.truth);
      r.best_dice = std::max(r.best_dice, d);
      if (d >= target) {
        r.seconds_to_dice = watch.seconds();
        r.iterations_to_dice = r.iterations;
        break;
      }
    }
    if (*reason != ddm::engine::StopReason::kRunning) break;
    watch.Start();
  }
  r.seconds_total = watch.seconds();
  r.final_dice = Dice((*seg)->Labels(), ph.truth);
  const ddm::engine::Snapshot snap = (*seg)->model().TakeSnapshot();
  if (!snap.labels.empty()) {
    r.components = snap.labels[0].components;
    r.euler = snap.labels[0].euler_characteristic;
  }
  r.vertices = snap.num_vertices;
  return r;
}

ItkImage::Pointer ToItk(const ddm::volume::Volume& v) {
  auto image = ItkImage::New();
  ItkImage::RegionType region;
  for (int a = 0; a < 3; ++a) region.SetSize(a, v.frame.size[a]);
  image->SetRegions(region);
  ItkImage::SpacingType spacing;
  ItkImage::PointType origin;
  for (int a = 0; a < 3; ++a) {
    spacing[a] = v.frame.spacing[a];
    origin[a] = v.frame.origin[a];
  }
  image->SetSpacing(spacing);
  image->SetOrigin(origin);
  image->Allocate();
  std::copy(v.voxels.begin(), v.voxels.end(), image->GetBufferPointer());
  return image;
}

// Signed distance to a sphere (negative inside), ITK's level-set convention, on `frame`.
ItkImage::Pointer SphereLevelSet(const ddm::volume::ImageFrame& frame, const Setup& s) {
  ddm::volume::Volume phi;
  phi.frame = frame;
  phi.voxels.resize(phi.frame.num_voxels());
  for (int k = 0; k < frame.size[2]; ++k) {
    for (int j = 0; j < frame.size[1]; ++j) {
      for (int i = 0; i < frame.size[0]; ++i) {
        const auto p = phi.frame.IndexToPhysical(i, j, k);
        phi.At(i, j, k) =
            static_cast<float>(std::sqrt((p[0] - s.center[0]) * (p[0] - s.center[0]) +
                                         (p[1] - s.center[1]) * (p[1] - s.center[1]) +
                                         (p[2] - s.center[2]) * (p[2] - s.center[2])) -
                               s.radius);
      }
    }
  }
  return ToItk(phi);
}

ItkImage::Pointer InitialLevelSet(const Phantom& ph, int n) {
  return SphereLevelSet(ph.image.frame, SphereFor(n));
}

LabelImage Inside(const ItkImage* phi, const ddm::volume::ImageFrame& frame) {
  LabelImage out;
  out.frame = frame;
  out.voxels.resize(frame.num_voxels());
  const float* p = phi->GetBufferPointer();
  for (size_t i = 0; i < out.voxels.size(); ++i) out.voxels[i] = p[i] <= 0 ? 1 : 0;
  return out;
}

// Runs a sparse-field level-set filter, measuring Dice every 10 iterations from an observer.
template <typename Filter>
Result RunLevelSet(typename Filter::Pointer filter, const Phantom& ph, double target,
                   Stopwatch* watch) {
  Result r;
  auto observer = itk::CStyleCommand::New();
  struct Context {
    Filter* filter;
    const Phantom* ph;
    double target;
    Stopwatch* watch;
    Result* r;
  } ctx{filter.GetPointer(), &ph, target, watch, &r};
  observer->SetClientData(&ctx);
  observer->SetCallback([](itk::Object*, const itk::EventObject&, void* data) {
    auto* c = static_cast<Context*>(data);
    c->watch->Pause();
    c->r->iterations = static_cast<int>(c->filter->GetElapsedIterations());
    if (c->r->seconds_to_dice < 0 && c->r->iterations % 10 == 0) {
      const double d = Dice(Inside(c->filter->GetOutput(), c->ph->truth.frame), c->ph->truth);
      c->r->best_dice = std::max(c->r->best_dice, d);
      if (d >= c->target) {
        c->r->seconds_to_dice = c->watch->seconds();
        c->r->iterations_to_dice = c->r->iterations;
        c->filter->SetNumberOfIterations(c->filter->GetElapsedIterations());  // Stop.
      }
    }
    c->watch->Start();
  });
  filter->AddObserver(itk::IterationEvent(), observer);
  filter->SetNumberOfIterations(absl::GetFlag(FLAGS_max_iterations));
  filter->SetMaximumRMSError(0.002);
  filter->SetNumberOfWorkUnits(1);
  watch->Start();
  filter->Update();
  watch->Pause();
  r.seconds_total = watch->seconds();
  r.final_dice = Dice(Inside(filter->GetOutput(), ph.truth.frame), ph.truth);
  return r;
}

Result RunItkThreshold(const Phantom& ph, int n, double target) {
  Stopwatch watch;
  watch.Start();
  using Filter = itk::ThresholdSegmentationLevelSetImageFilter<ItkImage, ItkImage>;
  auto filter = Filter::New();
  filter->SetInput(InitialLevelSet(ph, n));
  filter->SetFeatureImage(ToItk(ph.image));
  // Inside 180, background 40: thresholds symmetric about the object's intensity.
  filter->SetLowerThreshold(110);
  filter->SetUpperThreshold(250);
  filter->SetPropagationScaling(absl::GetFlag(FLAGS_itk_propagation));
  filter->SetCurvatureScaling(absl::GetFlag(FLAGS_itk_curvature));
  filter->SetIsoSurfaceValue(0.0);
  watch.Pause();
  return RunLevelSet<Filter>(filter, ph, target, &watch);
}

Result RunItkGac(const Phantom& ph, int n, double target) {
  Stopwatch watch;
  watch.Start();
  auto gradient = itk::GradientMagnitudeRecursiveGaussianImageFilter<ItkImage, ItkImage>::New();
  gradient->SetInput(ToItk(ph.image));
  gradient->SetSigma(1.0);
  auto sigmoid = itk::SigmoidImageFilter<ItkImage, ItkImage>::New();
  sigmoid->SetInput(gradient->GetOutput());
  sigmoid->SetOutputMinimum(0.0);
  sigmoid->SetOutputMaximum(1.0);
  sigmoid->SetAlpha(-8.0);  // Edges here have |∇I| ≈ 50–70, noise ≈ 10.
  sigmoid->SetBeta(35.0);
  sigmoid->Update();
  using Filter = itk::GeodesicActiveContourLevelSetImageFilter<ItkImage, ItkImage>;
  auto filter = Filter::New();
  filter->SetInput(InitialLevelSet(ph, n));
  filter->SetFeatureImage(sigmoid->GetOutput());
  filter->SetPropagationScaling(absl::GetFlag(FLAGS_itk_propagation));
  filter->SetCurvatureScaling(absl::GetFlag(FLAGS_itk_curvature));
  filter->SetAdvectionScaling(1.0);
  watch.Pause();
  return RunLevelSet<Filter>(filter, ph, target, &watch);
}

// Runs `f` in a child process; the result (trivially copyable, with a `peak_mb` field) comes
// back through a pipe, the peak RSS from wait4.
template <typename T>
T InChild(const std::function<T()>& f) {
  static_assert(std::is_trivially_copyable_v<T>, "the result crosses a pipe as bytes");
  int fds[2];
  if (pipe(fds) != 0) return {};
  const pid_t pid = fork();
  if (pid == 0) {
    close(fds[0]);
    const T r = f();
    if (write(fds[1], &r, sizeof r) != static_cast<ssize_t>(sizeof r)) _exit(1);
    _exit(0);
  }
  close(fds[1]);
  T r;
  const bool got = read(fds[0], &r, sizeof r) == static_cast<ssize_t>(sizeof r);
  close(fds[0]);
  int status = 0;
  struct rusage usage {};
  wait4(pid, &status, 0, &usage);
  if (!got) return {};
  r.peak_mb = usage.ru_maxrss / 1024.0;
  return r;
}

// --cases: one seed, each method to its own stop.
struct Case {
  std::string name;
  Phantom ph;
  Setup seed;
};

// Trivially copyable (it comes back from a child process): texts in fixed buffers.
struct CaseResult {
  char flags[160] = "";
  char stop[64] = "";
  int iterations = 0;
  double seconds = 0;
  double dice = 0;
  double peak_mb = 0;
};

// The image's values inside the seed ball.
std::vector<float> BallValues(const ddm::volume::Volume& v, const Setup& s) {
  std::vector<float> out;
  const auto& f = v.frame;
  for (int k = 0; k < f.size[2]; ++k) {
    for (int j = 0; j < f.size[1]; ++j) {
      for (int i = 0; i < f.size[0]; ++i) {
        const auto p = f.IndexToPhysical(i, j, k);
        const double d = std::hypot(p[0] - s.center[0], p[1] - s.center[1], p[2] - s.center[2]);
        if (d < s.radius) out.push_back(v.At(i, j, k));
      }
    }
  }
  return out;
}

template <size_t N>
void Set(char (&to)[N], const std::string& text) {
  std::snprintf(to, N, "%s", text.c_str());
}

// Runs `filter` to its RMS stop or the iteration cap.
template <typename Filter>
CaseResult RunToStop(typename Filter::Pointer filter, const Case& c, Clock::time_point t0) {
  CaseResult r;
  const int cap = absl::GetFlag(FLAGS_max_iterations);
  filter->SetNumberOfIterations(cap);
  filter->SetMaximumRMSError(0.002);
  filter->SetNumberOfWorkUnits(1);
  filter->Update();
  r.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  r.iterations = static_cast<int>(filter->GetElapsedIterations());
  Set(r.stop, r.iterations < cap ? "RMS change < 0.002" : "max_iterations");
  r.dice = Dice(Inside(filter->GetOutput(), c.ph.truth.frame), c.ph.truth);
  return r;
}

CaseResult CaseDdm(const Case& c) {
  CaseResult r;
  std::string flags = "defaults";
  const auto t0 = Clock::now();
  ddm::engine::SegmentationOptions options;  // The defaults.
  options.convergence.max_iterations = absl::GetFlag(FLAGS_max_iterations);
  if (absl::GetFlag(FLAGS_ddm_window) > 0) {
    options.convergence.window = absl::GetFlag(FLAGS_ddm_window);
    absl::StrAppend(&flags, ", window ", options.convergence.window);
  }
  if (absl::GetFlag(FLAGS_ddm_tolerance) > 0) {
    options.convergence.displacement_tolerance = absl::GetFlag(FLAGS_ddm_tolerance);
    absl::StrAppend(&flags, ", tolerance ", options.convergence.displacement_tolerance);
  }
  if (absl::GetFlag(FLAGS_ddm_step) > 0) {
    options.step = absl::GetFlag(FLAGS_ddm_step);
    absl::StrAppend(&flags, ", step ", options.step);
  }
  if (absl::GetFlag(FLAGS_ddm_check_every) > 0) {
    options.convergence.check_every = absl::GetFlag(FLAGS_ddm_check_every);
    absl::StrAppend(&flags, ", check_every ", options.convergence.check_every);
  }
  Set(r.flags, flags);
  auto seg = ddm::engine::Segmentation::FromSeeds(
      c.ph.image, {{{c.seed.center[0], c.seed.center[1], c.seed.center[2]}, c.seed.radius, 1}},
      options);
  if (!seg.ok()) {
    Set(r.stop, std::string(seg.status().message()));
    return r;
  }
  (*seg)->SetThreads(absl::GetFlag(FLAGS_ddm_threads));
  const double setup = std::chrono::duration<double>(Clock::now() - t0).count();
  // Per level: iterations, wall time of Step(), the model's phases, the last vertex count.
  struct Level {
    int iterations = 0;
    double step = 0;
    ddm::engine::StepTimings t;
    int64_t vertices = 0;
  };
  std::vector<Level> levels((*seg)->levels().size());
  double last_elapsed = 0;
  // --verbose: how much of the interface an iteration changes (vertices that moved less than a
  // tenth of the level's edge length, interface triangles kept by vertex ids).
  std::unordered_map<uint64_t, ddm::engine::Vec3> last_positions;
  std::set<std::array<uint64_t, 3>> last_triangles;
  auto reason = (*seg)->Run([&](const ddm::engine::Snapshot& s) {
    if (absl::GetFlag(FLAGS_verbose)) {
      const ddm::engine::InterfaceMesh& m = s.mesh;
      const double h = (*seg)->level_edge_length();
      size_t both = 0, still = 0, kept = 0;
      double max_move = 0;
      std::unordered_map<uint64_t, ddm::engine::Vec3> positions;
      for (size_t i = 0; i < m.num_vertices(); ++i) {
        positions[m.ids[i]] = m.positions[i];
        auto it = last_positions.find(m.ids[i]);
        if (it == last_positions.end()) continue;
        ++both;
        const ddm::engine::Vec3 d = m.positions[i] - it->second;
        const double move = std::sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
        still += move < 0.1 * h;
        max_move = std::max(max_move, move / h);
      }
      std::set<std::array<uint64_t, 3>> triangles;
      for (const auto& t : m.triangles) {
        std::array<uint64_t, 3> k = {m.ids[t[0]], m.ids[t[1]], m.ids[t[2]]};
        std::sort(k.begin(), k.end());
        kept += last_triangles.count(k);
        triangles.insert(k);
      }
      std::fprintf(stderr,
                   "churn it %lld level %d: %zu vertices, %.1f %% of those also before moved < "
                   "h/10 (the most %.3f h), %.1f %% of %zu triangles kept\n",
                   static_cast<long long>(s.iteration), (*seg)->level(), m.num_vertices(),
                   both ? 100.0 * still / both : 0.0, max_move,
                   m.num_triangles() ? 100.0 * kept / m.num_triangles() : 0.0, m.num_triangles());
      last_positions = std::move(positions);
      last_triangles = std::move(triangles);
    }
    Level& l = levels[(*seg)->level()];
    ++l.iterations;
    l.step += (*seg)->elapsed_seconds() - last_elapsed;
    last_elapsed = (*seg)->elapsed_seconds();
    const ddm::engine::StepTimings& t = s.timings;
    l.t.velocity += t.velocity;
    l.t.advect += t.advect;
    l.t.resample += t.resample;
    l.t.omega += t.omega;
    l.t.delaunay += t.delaunay;
    l.t.labelling += t.labelling;
    l.t.cleanup += t.cleanup;
    l.t.interface += t.interface;
    l.t.total += t.total;
    l.vertices = s.num_vertices;
  });
  r.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  if (absl::GetFlag(FLAGS_verbose)) {
    std::fprintf(stderr, "ddm on %s: setup %.3f s (smoothing, models, seeds, model)\n",
                 c.name.c_str(), setup);
    std::fprintf(stderr,
                 "| level | h (mm) | iterations | vertices | Step (s) | model (s) | velocity | "
                 "advect | resample | omega | delaunay | labelling | cleanup | interface | "
                 "outside model (s) |\n");
    for (size_t i = 0; i < levels.size(); ++i) {
      const Level& l = levels[i];
      std::fprintf(stderr,
                   "| %zu | %.2f | %d | %lld | %.3f | %.3f | %.3f | %.3f | %.3f | %.3f | %.3f | "
                   "%.3f | %.3f | %.3f | %.3f |\n",
                   i, (*seg)->levels()[i], l.iterations, static_cast<long long>(l.vertices), l.step,
                   l.t.total, l.t.velocity, l.t.advect, l.t.resample, l.t.omega, l.t.delaunay,
                   l.t.labelling, l.t.cleanup, l.t.interface, l.step - l.t.total);
    }
  }
  Set(r.stop, reason.ok() ? ddm::engine::StopReasonName(*reason) : "error");
  r.iterations = static_cast<int>((*seg)->model().iteration());
  const auto t_labels = Clock::now();
  const LabelImage labels = (*seg)->Labels();
  if (absl::GetFlag(FLAGS_verbose)) {
    std::fprintf(stderr, "ddm on %s: the label image (%d×%d×%d) in %.3f s\n", c.name.c_str(),
                 labels.frame.size[0], labels.frame.size[1], labels.frame.size[2],
                 std::chrono::duration<double>(Clock::now() - t_labels).count());
  }
  r.dice = Dice(labels, c.ph.truth);
  return r;
}

CaseResult CaseItkThreshold(const Case& c) {
  const auto t0 = Clock::now();
  std::vector<float> v = BallValues(c.ph.image, c.seed);
  double sum = 0, sum2 = 0;
  for (const float x : v) {
    sum += x;
    sum2 += static_cast<double>(x) * x;
  }
  const double mean = sum / std::max<size_t>(1, v.size());
  const double sd = std::sqrt(std::max(0.0, sum2 / std::max<size_t>(1, v.size()) - mean * mean));
  using Filter = itk::ThresholdSegmentationLevelSetImageFilter<ItkImage, ItkImage>;
  auto filter = Filter::New();
  filter->SetInput(SphereLevelSet(c.ph.image.frame, c.seed));
  filter->SetFeatureImage(ToItk(c.ph.image));
  filter->SetLowerThreshold(mean - 3 * sd);
  filter->SetUpperThreshold(mean + 3 * sd);
  filter->SetPropagationScaling(absl::GetFlag(FLAGS_itk_propagation));
  filter->SetCurvatureScaling(absl::GetFlag(FLAGS_itk_curvature));
  filter->SetIsoSurfaceValue(0.0);
  CaseResult r = RunToStop<Filter>(filter, c, t0);
  Set(r.flags, absl::StrFormat("[%.0f, %.0f] (seed mean ± 3σ)", mean - 3 * sd, mean + 3 * sd));
  return r;
}

CaseResult CaseItkGac(const Case& c) {
  const auto t0 = Clock::now();
  auto gradient = itk::GradientMagnitudeRecursiveGaussianImageFilter<ItkImage, ItkImage>::New();
  gradient->SetInput(ToItk(c.ph.image));
  gradient->SetSigma(1.0);
  gradient->Update();
  ddm::volume::Volume g;
  g.frame = c.ph.image.frame;
  const float* gp = gradient->GetOutput()->GetBufferPointer();
  g.voxels.assign(gp, gp + g.frame.num_voxels());
  std::vector<float> all = g.voxels;
  std::nth_element(all.begin(), all.begin() + all.size() * 99 / 100, all.end());
  const double k1 = all[all.size() * 99 / 100];
  std::vector<float> inside = BallValues(g, c.seed);
  std::nth_element(inside.begin(), inside.begin() + inside.size() / 2, inside.end());
  const double k2 = inside.empty() ? 0 : inside[inside.size() / 2];
  auto sigmoid = itk::SigmoidImageFilter<ItkImage, ItkImage>::New();
  sigmoid->SetInput(gradient->GetOutput());
  sigmoid->SetOutputMinimum(0.0);
  sigmoid->SetOutputMaximum(1.0);
  sigmoid->SetAlpha(-(k1 - k2) / 6);
  sigmoid->SetBeta((k1 + k2) / 2);
  sigmoid->Update();
  using Filter = itk::GeodesicActiveContourLevelSetImageFilter<ItkImage, ItkImage>;
  auto filter = Filter::New();
  filter->SetInput(SphereLevelSet(c.ph.image.frame, c.seed));
  filter->SetFeatureImage(sigmoid->GetOutput());
  filter->SetPropagationScaling(absl::GetFlag(FLAGS_itk_propagation));
  filter->SetCurvatureScaling(absl::GetFlag(FLAGS_itk_curvature));
  filter->SetAdvectionScaling(1.0);
  CaseResult r = RunToStop<Filter>(filter, c, t0);
  Set(r.flags, absl::StrFormat("σ 1, α %.1f, β %.1f (K1 %.0f, K2 %.0f)", -(k1 - k2) / 6,
                               (k1 + k2) / 2, k1, k2));
  return r;
}

int RunCases() {
  const std::vector<std::string> methods = absl::StrSplit(absl::GetFlag(FLAGS_methods), ',');
  std::printf(
      "## One seed, each method to its own stop (ddm defaults; peers set from the seed)\n\n");
  std::printf("| case | method | flags | iterations | stop | time (s) | Dice | peak RSS (MB) |\n");
  std::printf("|---|---|---|---:|---|---:|---:|---:|\n");
  std::string json = "{\"cases\": [";
  bool first = true;
  for (absl::string_view name : absl::StrSplit(absl::GetFlag(FLAGS_cases), ',')) {
    Case c;
    c.name = std::string(name);
    int n = 0;
    // tori<N>[:ring=F][:tube=F][:inside=F][:outside=F][:noise=F][:seed=K]: a varied phantom.
    std::vector<std::string> fields = absl::StrSplit(name, ':');
    absl::string_view size = fields[0];
    ddm::volume::PhantomOptions o;
    o.noise_sigma = 15;
    ddm::volume::ToriShape shape;
    bool fields_ok = true;
    for (size_t f = 1; f < fields.size(); ++f) {
      const std::vector<std::string> kv = absl::StrSplit(fields[f], '=');
      double v = 0;
      if (kv.size() != 2 || !absl::SimpleAtod(kv[1], &v)) {
        fields_ok = false;
      } else if (kv[0] == "ring") {
        shape.ring = v;
      } else if (kv[0] == "tube") {
        shape.tube = v;
      } else if (kv[0] == "inside") {
        shape.inside = v;
      } else if (kv[0] == "outside") {
        shape.outside = v;
      } else if (kv[0] == "noise") {
        o.noise_sigma = v;
      } else if (kv[0] == "seed") {
        o.seed = static_cast<uint64_t>(v);
      } else {
        fields_ok = false;
      }
    }
    if (fields_ok && absl::ConsumePrefix(&size, "tori") && absl::SimpleAtoi(size, &n) && n >= 16) {
      o.frame.size = {n, n, n};
      c.ph = ddm::volume::LinkedToriPhantom(o, shape);
      c.seed = SphereFor(n);
    } else if (name == "head") {
      ddm::volume::HeadPhantom head = ddm::volume::MakeHeadPhantom({});
      c.ph.image = std::move(head.image);
      c.ph.truth = std::move(head.brain);
      c.seed = {head.brain_center, 15};
    } else {
      std::fprintf(stderr, "--cases: unknown case %s\n", std::string(name).c_str());
      return 2;
    }
    for (const std::string& m : methods) {
      std::function<CaseResult()> run;
      if (m == "ddm") run = [&] { return CaseDdm(c); };
      if (m == "itk_threshold") run = [&] { return CaseItkThreshold(c); };
      if (m == "itk_gac") run = [&] { return CaseItkGac(c); };
      if (!run) continue;
      const CaseResult r = InChild(run);
      std::printf("| %s | %s | %s | %d | %s | %.1f | %.4f | %.0f |\n", c.name.c_str(), m.c_str(),
                  r.flags, r.iterations, r.stop, r.seconds, r.dice, r.peak_mb);
      std::fflush(stdout);
      json += absl::StrFormat(
          "%s{\"case\": \"%s\", \"method\": \"%s\", \"flags\": \"%s\", \"iterations\": %d, "
          "\"stop\": \"%s\", \"seconds\": %.3f, \"dice\": %.5f, \"peak_mb\": %.1f}",
          first ? "" : ", ", c.name, m, r.flags, r.iterations, r.stop, r.seconds, r.dice,
          r.peak_mb);
      first = false;
    }
  }
  json += "]}\n";
  if (!absl::GetFlag(FLAGS_json).empty()) std::ofstream(absl::GetFlag(FLAGS_json)) << json;
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  if (!absl::GetFlag(FLAGS_cases).empty()) return RunCases();
  const double target = absl::GetFlag(FLAGS_dice);
  const std::vector<std::string> methods = absl::StrSplit(absl::GetFlag(FLAGS_methods), ',');
  std::printf("## Linked tori from one sphere: ddm vs ITK level sets (time to Dice >= %.2f)\n\n",
              target);
  std::printf(
      "| size | method | time to Dice (s) | iterations to Dice | total (s) | iterations | "
      "best Dice | final Dice | components | χ | vertices | peak RSS (MB) |\n");
  std::printf("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
  std::string json = "{\"peer\": [";
  bool first = true;
  for (absl::string_view size : absl::StrSplit(absl::GetFlag(FLAGS_sizes), ',')) {
    int n = 0;
    if (!absl::SimpleAtoi(size, &n) || n < 16) continue;
    ddm::volume::PhantomOptions o;
    o.frame.size = {n, n, n};
    o.noise_sigma = 15;
    // Each child builds its own copy of the phantom (the parent's is shared copy-on-write).
    const Phantom ph = ddm::volume::LinkedToriPhantom(o);
    for (const std::string& m : methods) {
      std::function<Result()> run;
      if (m == "ddm") run = [&] { return RunDdm(ph, n, target); };
      if (m == "itk_threshold") run = [&] { return RunItkThreshold(ph, n, target); };
      if (m == "itk_gac") run = [&] { return RunItkGac(ph, n, target); };
      if (!run) continue;
      const Result r = InChild(run);
      std::printf(
          "| %d³ | %s | %s | %s | %.2f | %d | %.4f | %.4f | %s | %s | %s | %.0f |\n", n, m.c_str(),
          r.seconds_to_dice >= 0 ? absl::StrFormat("%.2f", r.seconds_to_dice).c_str() : "never",
          r.iterations_to_dice >= 0 ? std::to_string(r.iterations_to_dice).c_str() : "—",
          r.seconds_total, r.iterations, r.best_dice, r.final_dice,
          r.components >= 0 ? std::to_string(r.components).c_str() : "—",
          r.components >= 0 ? std::to_string(r.euler).c_str() : "—",
          r.vertices > 0 ? std::to_string(r.vertices).c_str() : "—", r.peak_mb);
      std::fflush(stdout);
      json += absl::StrFormat(
          "%s{\"size\": %d, \"method\": \"%s\", \"seconds_to_dice\": %.4f, "
          "\"iterations_to_dice\": %d, \"seconds_total\": %.4f, \"iterations\": %d, "
          "\"best_dice\": %.5f, \"final_dice\": %.5f, \"peak_mb\": %.1f}",
          first ? "" : ", ", n, m, r.seconds_to_dice, r.iterations_to_dice, r.seconds_total,
          r.iterations, r.best_dice, r.final_dice, r.peak_mb);
      first = false;
    }
  }
  json += "]}\n";
  if (!absl::GetFlag(FLAGS_json).empty()) std::ofstream(absl::GetFlag(FLAGS_json)) << json;
  return 0;
}

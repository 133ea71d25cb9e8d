// ddm_engine_demo: evolves a sample deformable model under an analytic field and writes the
// interface of every k-th iteration as VTK XML PolyData with a ParaView .pvd time series.
//
//   ddm_engine_demo --scene=tori --out=demo_out       # segment the linked-tori phantom
//   ddm_engine_demo --scene=merge --out=demo_out      # two spheres driven into each other
//   ddm_engine_demo --scene=enright --out=enright     # Enright's deformation test, T = 3
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "ddm/engine/deformable_model.h"
#include "ddm/engine/metrics.h"
#include "ddm/engine/segmentation.h"
#include "ddm/engine/velocity_fields.h"
#include "ddm/mesh_io/mesh_writers.h"
#include "ddm/volume/phantoms.h"
#include "ddm/volume/volume_io.h"

ABSL_FLAG(std::string, scene, "tori",
          "tori (segment the linked-tori phantom from one sphere), merge (two spheres collide) or "
          "enright");
ABSL_FLAG(std::string, out, "ddm_demo", "output directory (created)");
ABSL_FLAG(int, every, 2, "write every k-th iteration");
ABSL_FLAG(double, edge_length, 0.0, "target edge length h in domain units (0: scene default)");
ABSL_FLAG(int, steps, 0, "iterations (0: scene default)");

namespace {

using ddm::engine::Vec3;

// Two rigid halves moving towards the plane x = 0.5 at `speed`.
class ConvergingField final : public ddm::engine::AnalyticField {
 public:
  explicit ConvergingField(double speed) : speed_(speed) {}
  Vec3 Velocity(const Vec3& p, double) const override {
    return {p.x < 0.5 ? speed_ : -speed_, 0, 0};
  }
  Vec3 Flow(const Vec3& p, double t, double dt) const override { return p + Velocity(p, t) * dt; }

 private:
  double speed_;
};

// Segments the linked-tori phantom (paper Fig. 5) from one sphere; writes the phantom, its
// ground truth, the mesh series and the label image.
int RunTori(const std::filesystem::path& out, int every) {
  ddm::volume::PhantomOptions o;
  o.frame.size = {96, 96, 96};
  std::printf("phantom: linked tori, 96^3 voxels of 1 mm, noise sigma 15\n");
  const ddm::volume::Phantom ph = ddm::volume::LinkedToriPhantom(o);
  for (const auto& [name, st] :
       {std::pair<const char*, absl::Status>{
            "phantom.nii.gz",
            ddm::volume::WriteVolume((out / "phantom.nii.gz").string(), ph.image)},
        {"truth.nii.gz",
         ddm::volume::WriteLabelImage((out / "truth.nii.gz").string(), ph.truth)}}) {
    if (!st.ok()) {
      std::fprintf(stderr, "ddm_engine_demo: %s: %s\n", name, st.ToString().c_str());
      return 1;
    }
  }
  ddm::engine::SegmentationOptions options;
  options.edge_length = 1.5;
  options.coarse_levels = {4.5};
  options.coarse_step = 0.8;
  const double c = 47.5;
  auto seg = ddm::engine::Segmentation::FromSeeds(ph.image, {{{c, c, c}, 0.15 * 95, 1}}, options);
  if (!seg.ok()) {
    std::fprintf(stderr, "ddm_engine_demo: %s\n", seg.status().ToString().c_str());
    return 1;
  }
  std::vector<ddm::mesh_io::PvdEntry> series;
  auto write = [&](const ddm::engine::InterfaceMesh& mesh, int64_t iteration) {
    const std::string name = absl::StrFormat("mesh/iter_%05d.vtp", iteration);
    if (!ddm::mesh_io::WriteVtp((out / name).string(), mesh).ok()) return false;
    series.push_back({static_cast<double>(iteration), name});
    return ddm::mesh_io::WritePvd((out / "evolution.pvd").string(), series).ok();
  };
  if (!write((*seg)->model().mesh(), 0)) return 1;
  absl::StatusOr<ddm::engine::StopReason> reason = (*seg)->Run([&](const ddm::engine::Snapshot& s) {
    const ddm::engine::LabelStats* l = s.Find(1);
    std::printf(
        "iter %4lld  level %d  vertices %6lld  components %d  chi %d  volume %.0f mm3  "
        "%.3f s\n",
        static_cast<long long>(s.iteration), (*seg)->level(),
        static_cast<long long>(s.num_vertices), l ? l->components : 0,
        l ? l->euler_characteristic : 0, l ? l->volume : 0.0, s.timings.total);
    std::fflush(stdout);
    if (s.iteration % every == 0) write(s.mesh, s.iteration);
  });
  if (!reason.ok()) {
    std::fprintf(stderr, "ddm_engine_demo: %s\n", reason.status().ToString().c_str());
    return 1;
  }
  write((*seg)->model().mesh(), (*seg)->model().iteration());
  const ddm::volume::LabelImage labels = (*seg)->Labels();
  if (!ddm::volume::WriteLabelImage((out / "labels.nii.gz").string(), labels).ok()) return 1;
  auto dice = ddm::engine::DiceScores(labels, ph.truth);
  std::printf("stopped: %s after %lld iterations; Dice against the ground truth %.4f\n",
              ddm::engine::StopReasonName(*reason),
              static_cast<long long>((*seg)->model().iteration()),
              dice.ok() && !dice->empty() ? (*dice)[0].dice : 0.0);
  std::printf(
      "wrote %s (open in ParaView) and labels.nii.gz, phantom.nii.gz, truth.nii.gz "
      "(3D Slicer, ITK-SNAP)\n",
      (out / "evolution.pvd").c_str());
  return 0;
}

int Run() {
  const std::string scene = absl::GetFlag(FLAGS_scene);
  const std::filesystem::path out = absl::GetFlag(FLAGS_out);
  const int every = std::max(1, absl::GetFlag(FLAGS_every));
  ddm::engine::ModelOptions options;
  options.domain = {{0, 0, 0}, {1, 1, 1}};
  std::vector<ddm::engine::SphereSeed> seeds;
  std::unique_ptr<ddm::engine::VelocityModel> field;
  int steps = absl::GetFlag(FLAGS_steps);
  double dt = 0;
  if (scene != "tori" && scene != "merge" && scene != "enright") {
    std::fprintf(stderr, "ddm_engine_demo: unknown --scene=%s (tori, merge or enright)\n",
                 scene.c_str());
    return 2;
  }
  std::error_code ec;
  std::filesystem::create_directories(out / "mesh", ec);
  if (ec) {
    std::fprintf(stderr, "ddm_engine_demo: cannot create %s: %s\n", out.c_str(),
                 ec.message().c_str());
    return 1;
  }
  if (scene == "tori") return RunTori(out, every);
  if (scene == "merge") {
    options.edge_length = 0.02;
    seeds = {{{0.3, 0.5, 0.5}, 0.15, 1}, {{0.7, 0.5, 0.5}, 0.15, 1}};
    field = std::make_unique<ConvergingField>(0.1);
    if (steps == 0) steps = 16;
    dt = 0.1;  // 0.01 per step: the gap of 0.1 closes at step 5, the contact grows after.
  } else {     // enright
    options.edge_length = 0.01;
    seeds = {{{0.35, 0.35, 0.35}, 0.15, 1}};
    field = std::make_unique<ddm::engine::EnrightField>(3.0);
    if (steps == 0) steps = 300;
    dt = 3.0 / steps;
  }
  if (absl::GetFlag(FLAGS_edge_length) > 0) options.edge_length = absl::GetFlag(FLAGS_edge_length);

  auto model = ddm::engine::DeformableModel::FromSpheres(options, seeds);
  if (!model.ok()) {
    std::fprintf(stderr, "ddm_engine_demo: %s\n", model.status().ToString().c_str());
    return 1;
  }
  std::vector<ddm::mesh_io::PvdEntry> series;
  auto write = [&](const ddm::engine::DeformableModel& m) -> bool {
    const std::string name = absl::StrFormat("mesh/iter_%05d.vtp", m.iteration());
    const absl::Status st = ddm::mesh_io::WriteVtp((out / name).string(), m.mesh());
    if (!st.ok()) {
      std::fprintf(stderr, "ddm_engine_demo: %s\n", st.ToString().c_str());
      return false;
    }
    series.push_back({m.time(), name});
    std::printf("wrote %s: %zu points, %zu triangles\n", name.c_str(), m.mesh().num_vertices(),
                m.mesh().num_triangles());
    return ddm::mesh_io::WritePvd((out / "evolution.pvd").string(), series).ok();
  };
  if (!write(**model)) return 1;
  for (int i = 1; i <= steps; ++i) {
    const absl::Status st = (*model)->Step(*field, dt);
    if (!st.ok()) {
      std::fprintf(stderr, "ddm_engine_demo: %s\n", st.ToString().c_str());
      return 1;
    }
    const ddm::engine::Snapshot s = (*model)->TakeSnapshot();
    double volume = 0;
    int components = 0;
    for (const auto& l : s.labels) {
      volume += l.volume;
      components += l.components;
    }
    std::printf("iter %4d  t=%.3f  vertices %6lld  components %d  volume %.6f  %.3f s\n", i, s.time,
                static_cast<long long>(s.num_vertices), components, volume, s.timings.total);
    std::fflush(stdout);
    if ((i % every == 0 || i == steps) && !write(**model)) return 1;
  }
  std::printf("wrote %zu meshes and %s (open it in ParaView)\n", series.size(),
              (out / "evolution.pvd").c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  return Run();
}

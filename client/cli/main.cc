// ddm: the command-line client of ddm-server.
//   ddm segment --server HOST:PORT --volume FILE --seed x,y,z,r,label [...] --out DIR
//   ddm watch SESSION --out DIR | ddm result SESSION --out DIR
//   ddm sessions list|show|cancel|delete [SESSION] | ddm volumes list|delete [VOLUME]
//   ddm health | ddm phantom sphere|tori|multi|head --size N --out FILE.nii.gz
// Errors: one line on stderr naming the problem, exit status 1 (2 for usage errors).
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <future>
#include <limits>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/flags/flag.h"
#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "ddm/client/client.h"
#include "ddm/volume/head_phantom.h"
#include "ddm/volume/overlay.h"
#include "ddm/volume/phantoms.h"
#include "ddm/volume/volume_io.h"
#include "ddm/wire/grid.h"
#include "dicom_seg.h"
#include "dicom_series.h"
#include "edit_commands.h"
#include "flags.h"
#include "label_files.h"
#include "outputs.h"
#include "progress.h"
#include "seeds.h"
#include "view_server.h"

// The flags, by group (flags.h: the help lists them from here, and each command takes its
// groups only). Units in every help text; defaults are the engine's.
// Connection.
DDM_FLAG(kConnection, "HOST:PORT", std::string, server, "127.0.0.1:50051", "ddm-server address");
DDM_FLAG(kConnection, "", bool, tls, false,
         "Use TLS (the system's root certificates unless --tls_ca)");
DDM_FLAG(kConnection, "FILE", std::string, tls_ca, "",
         "PEM root certificates to trust (implies --tls)");
DDM_FLAG(kConnection, "TOKEN", std::string, token, "",
         "Bearer token (else the DDM_TOKEN environment variable)");
DDM_FLAG(kConnection, "FILE", std::string, token_file, "", "File holding the bearer token");
DDM_FLAG(kConnection, "S", double, timeout, 120, "Deadline of each unary call and upload, s");
DDM_FLAG(kConnection, "NAME", std::string, replica, "",
         "Behind a gateway: the replica that list commands ask (default: any)");
DDM_FLAG(kConnection, "S", double, wait_seconds, 30,
         "At start, wait this long for a server that is not up yet (starting, restarting), s "
         "(0: fail at once)");
// Input.
ddm::client::RepeatedFlag g_volume_flag(
    "volume", ddm::client::FlagGroup::kInput, "FILE",
    "The image: .nii, .nii.gz, .nrrd, .nhdr, .mha, .mhd or a DICOM directory. A second, third "
    "and fourth --volume are further channels on the first one's grid (e.g. T1 and T2)");
DDM_FLAG(kInput, "FILE", std::string, init_labels, "",
         "Start from this label image instead of seed balls (any grid; integer labels >= 0; a 3D "
         "Slicer .seg.nrrd gives its segments' names, and --label NAME:N renumbers the segment "
         "named NAME)");
DDM_FLAG(kInput, "FILE", std::string, examples, "",
         "A label image (any grid) whose voxels train their label's intensity model without "
         "painting it; 0 = background, negative = unknown (see --examples_labels)");
DDM_FLAG(kInput, "V=L,...", std::string, examples_labels, "",
         "Relabel --examples: FILEVALUE=LABEL,... (e.g. 1=1,2=0 for a scribble whose value 2 "
         "marks background); values not listed are unknown");
DDM_FLAG(kInput, "FILE", std::string, truth, "",
         "Ground-truth label image on the volume's grid: report Dice per label (checked before "
         "the upload)");
// Seeds and labels.
ddm::client::RepeatedFlag g_seed_flag(
    "seed", ddm::client::FlagGroup::kSeeds, "x,y,z,r[,label]",
    "A seed ball: centre and radius in --seed_space's coordinates, mm (voxels with "
    "--seed_space voxel); label 1 when omitted, 0 marks background (it trains the background's "
    "intensity model and competes)");
DDM_FLAG(kSeeds, "FILE", std::string, seeds, "",
         "Seeds file: CSV (x,y,z,r[,label] per line), JSON ([{\"center\": [x, y, z], "
         "\"radius\": r, \"label\": l}, ...]) or 3D Slicer markups (.mrk.json: fiducials in their "
         "own coordinate system; see --seed_radius, --seed_label)");
DDM_FLAG(kSeeds, "lps|ras|voxel", std::string, seed_space, "lps",
         "Coordinates of --seed and of CSV/JSON seeds: lps (patient x = right to left, y = "
         "anterior to posterior, z = inferior to superior, mm: DICOM's, ITK's and ITK-SNAP's), "
         "ras (x, y negated, mm: what 3D Slicer shows), or voxel (indices i,j,k of the first "
         "--volume from 0, radius in voxels of its smallest spacing)");
DDM_FLAG(kHidden, "mm|voxel", std::string, seed_units, "",
         "Deprecated: --seed_units voxel is --seed_space voxel, mm is lps");
DDM_FLAG(kSeeds, "MM", double, seed_radius, 5,
         "Radius of the seeds of a markups file whose points give none, mm");
DDM_FLAG(kSeeds, "LABEL", int, seed_label, -1,
         "Label of a markups file's points whose names name no label (-1: such a point is an "
         "error). A point named with an integer, a --label name or \"background\" takes that");
DDM_FLAG(kSeeds, "FILE", std::string, label_descriptions, "",
         "Label names and colours from an ITK-SNAP label description file or a 3D Slicer colour "
         "table (.ctbl); --label wins where both name a label");
ddm::client::RepeatedFlag g_label_flag(
    "label", ddm::client::FlagGroup::kSeeds, "NAME:label[:#rrggbb]",
    "Names a label (and its colour) in the outputs' colour tables and summary, and in markups "
    "files' point names");
// Output.
DDM_FLAG(kOutput, "DIR", std::string, out, "",
         "Output directory (phantom: the volume's file); checked to be writable before the upload");
DDM_FLAG(kOutput, "LIST", std::vector<std::string>, mesh_format, {},
         "Further formats of the final mesh: stl, ply, obj");
DDM_FLAG(kOutput, "K", int, series_every, 10,
         "Keep meshes in the series (mesh/, evolution.pvd) at least k iterations apart, from "
         "the first, and the last one always (1: every streamed snapshot)");
DDM_FLAG(kOutput, "lps|ras", std::string, mesh_space, "lps",
         "Coordinates of the written meshes: lps (the images' physical space, which ParaView, "
         "ITK-SNAP and 3D Slicer's model reader assume) or ras; each file says which");
DDM_FLAG(kOutput, "", bool, paraview_volume, false,
         "Also write the input volume as volume.vti (exact; ParaView reads no NIfTI), for "
         "scene.pvsm to show its slices under the labels and meshes: as large as the input "
         "(a noisy float volume does not compress), so not by default");
DDM_FLAG(kOutput, "", bool, dicom_seg, false,
         "With a DICOM series directory as --volume: also labels.seg.dcm, a binary DICOM "
         "Segmentation (one segment per label, its name and colour) referencing the series' "
         "images, for PACS viewers, OHIF and 3D Slicer; the series is checked before the upload");
DDM_FLAG(kOutput, "", bool, quiet, false, "No progress output");
// Session and streaming.
DDM_FLAG(kSession, "NAME", std::string, name, "", "Session name (default: the volume's file name)");
// The live viewer.
DDM_FLAG(kSession, "", bool, view, false,
         "Also serve a live view of the session on a local web page (see ddm view --help); it "
         "stays up after the run, for edits, until Ctrl-C");
DDM_FLAG(kView, "HOST:PORT", std::string, listen, "127.0.0.1:8080",
         "Where the viewer's page is served (port 0: a free one); the address printed carries "
         "the page's key");
DDM_FLAG(kView, "MM", double, view_decimation, 0,
         "Decimate the page's mesh on a grid of this cell, mm (0: only meshes of more than 100000 "
         "vertices, on a cell of two edge lengths)");
DDM_FLAG(kSession, "", bool, detach, false,
         "Ctrl-C leaves the session running on the server (else it cancels the session)");
DDM_FLAG(kSession, "S", double, reconnect_seconds, 300,
         "When the server goes away mid-run, keep re-attaching for this long, s (0: never)");
DDM_FLAG(kWatch, "N", int64_t, from, 0, "The first iteration wanted (0: from the session's start)");
DDM_FLAG(kSession, "K", int, every, 1, "Stream every k-th iteration (the final one always)");
DDM_FLAG(kSession, "", bool, no_series, false,
         "Do not stream meshes nor write the per-iteration series (statistics only)");
DDM_FLAG(kSession, "MM", double, decimate, 0,
         "Decimate streamed meshes on a grid of this cell size, mm (0: full meshes)");
// Sizing.
DDM_FLAG(kSizing, "MM", double, edge_length, 0,
         "Final target edge length, mm (0: 1.5 voxels, at most the smallest seed's radius)");
DDM_FLAG(kSizing, "MM,...", std::vector<std::string>, coarse_levels, {},
         "Coarse edge lengths run first, mm, coarsest first; 'none': one level (default: chosen "
         "from the seeds' radii and the volume's extent)");
DDM_FLAG(kSizing, "", bool, grow_seeds, true,
         "Seeds too small for coarse levels: grow their regions on the voxels first; with "
         "background seeds (label 0): all seeds compete on the voxels first (Slicer's Grow "
         "from seeds)");
DDM_FLAG(kSizing, "MIN:MAX[:A]", std::string, adaptive, "",
         "Curvature-adaptive sizing at the final level: edge lengths from MIN to MAX mm, A = "
         "target edge length × curvature (default 0.5)");
DDM_FLAG(kSizing, "SPEC,...", std::vector<std::string>, sizing_region, {},
         "Regions with their own edge length, mm: box:x0:y0:z0:x1:y1:z1:h or "
         "half:nx:ny:nz:offset:h (LPS mm)");
// Steps and convergence.
DDM_FLAG(kConvergence, "F", double, step, 0.3,
         "Largest step per iteration, fraction of the edge length");
DDM_FLAG(kConvergence, "F", double, coarse_step, 0.6, "Step at coarse levels (0: --step)");
DDM_FLAG(kConvergence, "N", int, reestimate_every, 5,
         "Iterations between re-estimations of the intensity models");
DDM_FLAG(kConvergence, "N", int, window, 8, "Iterations per convergence window");
DDM_FLAG(kConvergence, "N", int, check_every, 1,
         "Iterations between checks of the convergence window (over its last --window)");
DDM_FLAG(kConvergence, "N", int, coarse_window, 12,
         "Iterations per convergence window at coarse levels (0: --window)");
DDM_FLAG(kConvergence, "STEPS", double, displacement_tolerance, 2.5,
         "Converged when no vertex moved more than this over a window, in steps");
DDM_FLAG(kConvergence, "F", double, volume_tolerance, 0.002,
         "... and no label's volume changed by more than this fraction over the window");
DDM_FLAG(kConvergence, "F", double, outlier_fraction, 0.001,
         "Fraction of vertices allowed up to twice the displacement tolerance");
DDM_FLAG(kConvergence, "STEPS", double, coarse_displacement_tolerance, 4,
         "--displacement_tolerance at coarse levels");
DDM_FLAG(kConvergence, "F", double, coarse_volume_tolerance, 0.01,
         "--volume_tolerance at coarse levels");
DDM_FLAG(kConvergence, "N", int, max_iterations, 1000, "Iteration cap");
DDM_FLAG(kConvergence, "N", int64_t, max_vertices, 2000000, "Interface vertex cap");
DDM_FLAG(kConvergence, "S", double, max_seconds, 3600, "Evolution wall-time cap, s");
// Forces and intensity models.
DDM_FLAG(kForces, "W", double, region_weight, 1, "Weight of region competition (intensity models)");
DDM_FLAG(kForces, "E", double, region_saturation, 0,
         "Energy difference at which region speed saturates (0: 8 for gaussian models, 4.6 "
         "for mixtures)");
DDM_FLAG(kForces, "MM", double, region_sigma, 1,
         "Smoothing of the image read by the region term, mm (at most a quarter of the "
         "smallest seed radius)");
DDM_FLAG(kForces, "W", double, curvature_weight, 0.2, "Weight of mean-curvature smoothing");
DDM_FLAG(kForces, "W", double, edge_weight, 0, "Weight of geodesic-active-contour edge attraction");
DDM_FLAG(kForces, "MM", double, edge_sigma, 1, "Smoothing before the gradient, mm");
DDM_FLAG(kForces, "I", double, edge_contrast, 0,
         "Edge-stopping contrast, intensity units (0: the 90th gradient percentile)");
DDM_FLAG(kForces, "L:V,...", std::vector<std::string>, balloon, {},
         "Balloon speeds, label:speed,... (speed in edge lengths per unit time)");
DDM_FLAG(kForces, "L:M:S[:C],...", std::vector<std::string>, intensity, {},
         "Fixed intensity models, label:mean:sigma[:channel],... in the image's intensity units "
         "(channel: 0 the first --volume)");
DDM_FLAG(kForces, "KIND", std::string, intensity_model, "",
         "How re-estimated intensity models are fitted: auto (the default: gaussian for a "
         "region of one tissue class, else mixture), mixture (the image's tissue classes, "
         "reweighted per region), parzen (smoothed histograms) or gaussian");
// Phantoms.
DDM_FLAG(kPhantom, "N", int, size, 96, "Voxels per side (sphere, tori, multi)");
DDM_FLAG(kPhantom, "", bool, dicom, false,
         "Also write the image as a DICOM series (MR, 16-bit, one file per slice) in the "
         "directory named like --out without its extension, plus _dicom");
DDM_FLAG(kPhantom, "I", double, noise, 15, "Noise standard deviation, intensity units");
DDM_FLAG(kPhantom, "SX,SY,SZ", std::vector<std::string>, spacing, {}, "Voxel spacing, mm");
DDM_FLAG(kPhantom, "P", double, noise_percent, 3, "head: Rician noise, % of white matter's signal");
DDM_FLAG(kPhantom, "P", double, bias_percent, 20,
         "head: intensity non-uniformity over the brain, %");

namespace ddm::client {
namespace {

constexpr int kUsage = 2;

// The repeatable --seed, --label and --volume.
const std::vector<std::string>& g_seed_texts = g_seed_flag.values();
const std::vector<std::string>& g_label_texts = g_label_flag.values();
const std::vector<std::string>& g_volume_texts = g_volume_flag.values();
// The parsed command line (the flags it set).
CommandLine g_command_line;
// Channels a session reads at most (the server refuses more: CreateSessionRequest's
// channel_volume_ids).
constexpr int kMaxChannels = 4;
// The first --volume, or "".
std::string FirstVolume() { return g_volume_texts.empty() ? "" : g_volume_texts[0]; }

int Fail(const absl::Status& s) {
  // On a terminal a status line may be open (Progress::Status): the error replaces it.
  if (isatty(STDERR_FILENO)) std::fputs("\r\033[K", stderr);
  std::fprintf(stderr, "ddm: %s\n", std::string(s.message()).c_str());
  return 1;
}

int Usage(const std::string& what);

int Usage(const std::string& what) {
  const std::string& c = g_command_line.command;
  std::fprintf(stderr, "ddm: %s (see ddm %s%s--help)\n", what.c_str(), c.c_str(),
               c.empty() ? "" : " ");
  return kUsage;
}

// Whether a flag was given on the command line (unset parameters: the server's defaults).
bool Given(const char* flag) { return g_command_line.given.contains(flag); }

// Names the server for connection failures.
absl::Status Explain(const absl::Status& s) {
  if (s.code() == absl::StatusCode::kUnavailable) {
    return absl::UnavailableError(absl::StrCat(
        "cannot reach ddm-server at ", absl::GetFlag(FLAGS_server), " (", s.message(), ")"));
  }
  if (s.code() == absl::StatusCode::kUnauthenticated) {
    return absl::UnauthenticatedError(
        absl::StrCat("the server refused the credentials: ", s.message()));
  }
  if (s.code() == absl::StatusCode::kDeadlineExceeded) {
    return absl::DeadlineExceededError(absl::StrCat("no answer from ", absl::GetFlag(FLAGS_server),
                                                    " within --timeout (", s.message(), ")"));
  }
  return s;
}

// A client of --server; unless `wait` is false, it first waits (--wait_seconds) for a server that
// does not answer yet.
absl::StatusOr<std::unique_ptr<Client>> ConnectFromFlags(bool wait = true) {
  ClientOptions o;
  o.target = absl::GetFlag(FLAGS_server);
  o.tls = absl::GetFlag(FLAGS_tls);
  o.tls_root_certs_file = absl::GetFlag(FLAGS_tls_ca);
  o.unary_timeout_seconds = absl::GetFlag(FLAGS_timeout);
  o.replica = absl::GetFlag(FLAGS_replica);
  o.token = absl::GetFlag(FLAGS_token);
  if (const std::string f = absl::GetFlag(FLAGS_token_file); !f.empty()) {
    FILE* in = std::fopen(f.c_str(), "r");
    if (in == nullptr)
      return absl::InvalidArgumentError(absl::StrCat("--token_file ", f, ": cannot read it"));
    char buf[4096] = {};
    const size_t n = std::fread(buf, 1, sizeof(buf) - 1, in);
    std::fclose(in);
    o.token = std::string(buf, n);
    while (!o.token.empty() && std::isspace(static_cast<unsigned char>(o.token.back())))
      o.token.pop_back();
  }
  if (o.token.empty()) {
    if (const char* env = std::getenv("DDM_TOKEN")) o.token = env;
  }
  auto client = Client::Connect(o);
  if (!client.ok() || !wait) return client;
  const bool quiet = absl::GetFlag(FLAGS_quiet);
  if (auto st = (*client)->WaitForServer(absl::GetFlag(FLAGS_wait_seconds),
                                         [quiet](const std::string& line) {
                                           if (!quiet) std::fprintf(stderr, "%s\n", line.c_str());
                                         });
      !st.ok()) {
    return Explain(st);
  }
  return client;
}

absl::StatusOr<std::vector<double>> Numbers(const std::vector<std::string>& parts,
                                            const std::string& flag) {
  std::vector<double> out;
  for (const std::string& p : parts) {
    double v;
    if (!absl::SimpleAtod(p, &v)) {
      return absl::InvalidArgumentError(absl::StrCat("--", flag, ": '", p, "' is not a number"));
    }
    out.push_back(v);
  }
  return out;
}

// A label or channel number of a flag's value: an integer in [0, 2^31 − 1] (a fraction or a huge
// value is an error here, not a silent cast).
absl::StatusOr<int32_t> IndexOf(double v, const std::string& flag, const char* what) {
  if (!(v >= 0 && v <= 2147483647.0) || v != std::floor(v)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--", flag, ": the ", what, " must be a whole number >= 0 (got ", v, ")"));
  }
  return static_cast<int32_t>(v);
}

// The volume of `path` with its whole values that `map` lists renumbered, and the others
// `unlisted` (nullopt: left as they are).
absl::StatusOr<volume::Volume> ReadRelabelled(const std::string& path,
                                              const absl::flat_hash_map<int64_t, int32_t>& map,
                                              std::optional<float> unlisted = std::nullopt) {
  auto read = volume::ReadVolume(path);
  if (!read.ok()) return read.status();
  for (float& v : read->voxels) {
    const auto it =
        v == std::floor(v) && std::fabs(v) < 9e18f ? map.find(static_cast<int64_t>(v)) : map.end();
    if (it != map.end()) {
      v = static_cast<float>(it->second);
    } else if (unlisted) {
      v = *unlisted;
    }
  }
  return read;
}

// The evolution parameters given on the command line.
absl::StatusOr<ddm::v1::SegmentationParameters> ParametersFromFlags() {
  ddm::v1::SegmentationParameters p;
  ddm::v1::ForceParameters* f = p.mutable_forces();
  if (Given("region_weight")) f->set_region_weight(absl::GetFlag(FLAGS_region_weight));
  if (Given("region_saturation")) f->set_region_saturation(absl::GetFlag(FLAGS_region_saturation));
  if (Given("region_sigma")) f->set_region_sigma(absl::GetFlag(FLAGS_region_sigma));
  if (Given("curvature_weight")) f->set_curvature_weight(absl::GetFlag(FLAGS_curvature_weight));
  if (Given("edge_weight")) f->set_edge_weight(absl::GetFlag(FLAGS_edge_weight));
  if (Given("edge_sigma")) f->set_edge_sigma(absl::GetFlag(FLAGS_edge_sigma));
  if (Given("edge_contrast")) f->set_edge_contrast(absl::GetFlag(FLAGS_edge_contrast));
  for (const std::string& b : absl::GetFlag(FLAGS_balloon)) {
    auto v = Numbers(absl::StrSplit(b, ':'), "balloon");
    if (!v.ok()) return v.status();
    if (v->size() != 2) return absl::InvalidArgumentError("--balloon: expected label:speed");
    auto label = IndexOf((*v)[0], "balloon", "label");
    if (!label.ok()) return label.status();
    auto* x = f->add_balloon();
    x->set_label(*label);
    x->set_speed((*v)[1]);
  }
  for (const std::string& m : absl::GetFlag(FLAGS_intensity)) {
    auto v = Numbers(absl::StrSplit(m, ':'), "intensity");
    if (!v.ok()) return v.status();
    if (v->size() != 3 && v->size() != 4) {
      return absl::InvalidArgumentError("--intensity: expected label:mean:sigma[:channel]");
    }
    auto label = IndexOf((*v)[0], "intensity", "label");
    if (!label.ok()) return label.status();
    auto* x = f->add_intensity_models();
    x->set_label(*label);
    x->set_mean((*v)[1]);
    x->set_sigma((*v)[2]);
    if (v->size() == 4) {
      auto channel = IndexOf((*v)[3], "intensity", "channel");
      if (!channel.ok()) return channel.status();
      x->set_channel(*channel);
    }
  }
  if (const std::string kind = absl::GetFlag(FLAGS_intensity_model); kind.empty()) {
    // The server's default.
  } else if (kind == "auto") {
    f->set_intensity_model(ddm::v1::INTENSITY_MODEL_KIND_AUTO);
  } else if (kind == "mixture") {
    f->set_intensity_model(ddm::v1::INTENSITY_MODEL_KIND_MIXTURE);
  } else if (kind == "gaussian") {
    f->set_intensity_model(ddm::v1::INTENSITY_MODEL_KIND_GAUSSIAN);
  } else if (kind == "parzen") {
    f->set_intensity_model(ddm::v1::INTENSITY_MODEL_KIND_PARZEN);
  } else {
    return absl::InvalidArgumentError(absl::StrCat(
        "--intensity_model: expected auto, mixture, parzen or gaussian, got \"", kind, "\""));
  }
  if (Given("edge_length")) p.set_edge_length(absl::GetFlag(FLAGS_edge_length));
  const std::vector<std::string> level_flags = absl::GetFlag(FLAGS_coarse_levels);
  if (level_flags.size() == 1 && level_flags[0] == "none") {
    p.set_automatic_levels(false);
  } else {
    auto levels = Numbers(level_flags, "coarse_levels");
    if (!levels.ok()) return levels.status();
    for (const double l : *levels) p.add_coarse_levels(l);
  }
  if (Given("grow_seeds")) p.set_grow_seeds(absl::GetFlag(FLAGS_grow_seeds));
  for (const std::string& r : absl::GetFlag(FLAGS_sizing_region)) {
    std::vector<std::string> parts = absl::StrSplit(r, ':');
    const std::string kind = parts.empty() ? "" : parts[0];
    if (!parts.empty()) parts.erase(parts.begin());
    auto v = Numbers(parts, "sizing_region");
    if (!v.ok()) return v.status();
    auto* x = p.add_sizing_regions();
    auto vec = [](ddm::v1::Vec3* out, const double* a) {
      out->set_x(a[0]);
      out->set_y(a[1]);
      out->set_z(a[2]);
    };
    if (kind == "box" && v->size() == 7) {
      vec(x->mutable_box()->mutable_lo(), v->data());
      vec(x->mutable_box()->mutable_hi(), v->data() + 3);
      x->set_edge_length((*v)[6]);
    } else if (kind == "half" && v->size() == 5) {
      vec(x->mutable_half_space()->mutable_normal(), v->data());
      x->mutable_half_space()->set_offset((*v)[3]);
      x->set_edge_length((*v)[4]);
    } else {
      return absl::InvalidArgumentError(absl::StrCat(
          "--sizing_region ", r, ": expected box:x0:y0:z0:x1:y1:z1:h or half:nx:ny:nz:offset:h"));
    }
  }
  if (const std::string a = absl::GetFlag(FLAGS_adaptive); !a.empty()) {
    auto v = Numbers(absl::StrSplit(a, ':'), "adaptive");
    if (!v.ok()) return v.status();
    if (v->size() < 2 || v->size() > 3) {
      return absl::InvalidArgumentError("--adaptive: expected min_edge:max_edge[:accuracy]");
    }
    p.mutable_adaptive()->set_min_edge((*v)[0]);
    p.mutable_adaptive()->set_max_edge((*v)[1]);
    if (v->size() == 3) p.mutable_adaptive()->set_accuracy((*v)[2]);
  }
  if (Given("step")) p.set_step(absl::GetFlag(FLAGS_step));
  if (Given("coarse_step")) p.set_coarse_step(absl::GetFlag(FLAGS_coarse_step));
  if (Given("reestimate_every")) p.set_reestimate_every(absl::GetFlag(FLAGS_reestimate_every));
  ddm::v1::ConvergenceParameters* c = p.mutable_convergence();
  if (Given("window")) c->set_window(absl::GetFlag(FLAGS_window));
  if (Given("check_every")) c->set_check_every(absl::GetFlag(FLAGS_check_every));
  if (Given("coarse_window")) c->set_coarse_window(absl::GetFlag(FLAGS_coarse_window));
  if (Given("displacement_tolerance")) {
    c->set_displacement_tolerance(absl::GetFlag(FLAGS_displacement_tolerance));
  }
  if (Given("volume_tolerance")) c->set_volume_tolerance(absl::GetFlag(FLAGS_volume_tolerance));
  if (Given("outlier_fraction")) c->set_outlier_fraction(absl::GetFlag(FLAGS_outlier_fraction));
  if (Given("coarse_displacement_tolerance")) {
    c->set_coarse_displacement_tolerance(absl::GetFlag(FLAGS_coarse_displacement_tolerance));
  }
  if (Given("coarse_volume_tolerance")) {
    c->set_coarse_volume_tolerance(absl::GetFlag(FLAGS_coarse_volume_tolerance));
  }
  if (Given("max_iterations")) c->set_max_iterations(absl::GetFlag(FLAGS_max_iterations));
  if (Given("max_vertices")) c->set_max_vertices(absl::GetFlag(FLAGS_max_vertices));
  if (Given("max_seconds")) c->set_max_seconds(absl::GetFlag(FLAGS_max_seconds));
  return p;
}

ddm::v1::SnapshotOptions SnapshotOptionsFromFlags() {
  ddm::v1::SnapshotOptions o;
  o.set_every(static_cast<uint32_t>(std::max(1, absl::GetFlag(FLAGS_every))));
  o.set_stats_only(absl::GetFlag(FLAGS_no_series));
  o.set_decimation_cell(absl::GetFlag(FLAGS_decimate));
  return o;
}

absl::StatusOr<std::vector<LabelInfo>> LabelsFromFlags() {
  std::vector<LabelInfo> out;
  for (const std::string& t : g_label_texts) {
    auto l = ParseLabel(t);
    if (!l.ok()) return l.status();
    out.push_back(*l);
  }
  return out;
}

// --out, its formats, the series, the meshes' space and the labels' names and colours.
absl::StatusOr<OutputOptions> OutputOptionsFromFlags() {
  OutputOptions oo;
  oo.dir = absl::GetFlag(FLAGS_out);
  oo.mesh_formats = absl::GetFlag(FLAGS_mesh_format);
  auto labels = LabelsFromFlags();
  if (!labels.ok()) return labels.status();
  oo.labels = *labels;
  oo.series = !absl::GetFlag(FLAGS_no_series);
  oo.series_every = absl::GetFlag(FLAGS_series_every);
  if (oo.series_every < 1) return absl::InvalidArgumentError("--series_every must be >= 1");
  const std::string space = absl::GetFlag(FLAGS_mesh_space);
  if (space != "lps" && space != "ras") {
    return absl::InvalidArgumentError(
        absl::StrCat("--mesh_space must be lps or ras (got \"", space, "\")"));
  }
  oo.space = space == "ras" ? mesh_io::MeshSpace::kRas : mesh_io::MeshSpace::kLps;
  oo.volume_copy_max_voxels =
      absl::GetFlag(FLAGS_paraview_volume) ? std::numeric_limits<int64_t>::max() : 0;
  return oo;
}

std::string DicomSegNeedsASeries(const std::string& volume_path) {
  return absl::StrCat("--dicom_seg needs a DICOM series directory as --volume (", volume_path,
                      " is none): a DICOM SEG references the images it segments");
}

// --dicom_seg's source series: none without the flag. InvalidArgument when `volume_path` is not
// a DICOM series directory or its images are not `grid`'s slices.
absl::StatusOr<std::optional<DicomSource>> DicomSourceFromFlags(const std::string& volume_path,
                                                                const volume::ImageFrame& grid) {
  if (!absl::GetFlag(FLAGS_dicom_seg)) return std::nullopt;
  std::error_code ec;
  if (!std::filesystem::is_directory(volume_path, ec)) {
    return absl::InvalidArgumentError(DicomSegNeedsASeries(volume_path));
  }
  auto source = ReadDicomSource(volume_path, grid);
  if (!source.ok()) {
    return absl::Status(source.status().code(),
                        absl::StrCat("--dicom_seg: ", source.status().message()));
  }
  return std::optional<DicomSource>(*std::move(source));
}

// OutputOptionsFromFlags(), checked as CheckOutputs() does (nothing is created).
absl::Status CheckOutputFlags() {
  auto oo = OutputOptionsFromFlags();
  if (!oo.ok()) return oo.status();
  return CheckOutputs(*oo);
}

// The names and colours stored with a session (none when it cannot be read: the defaults).
std::vector<LabelInfo> LabelsOfSession(Client& client, const std::string& session_id) {
  std::vector<LabelInfo> out;
  auto s = client.GetSession(session_id);
  if (!s.ok()) return out;
  for (const ddm::v1::LabelDescription& d : s->request().label_descriptions()) {
    LabelInfo l;
    l.label = d.label();
    l.name = d.name();
    if (d.has_rgb()) {
      l.rgb = {static_cast<uint8_t>(d.rgb() >> 16), static_cast<uint8_t>(d.rgb() >> 8),
               static_cast<uint8_t>(d.rgb())};
      l.has_colour = true;
    }
    out.push_back(l);
  }
  return out;
}

// Ctrl-C and SIGTERM. Blocked in every thread from the start of main (gRPC's threads included)
// and taken by one thread: before a session streams they end the process (exit 130); while it
// streams the session is cancelled (or, with --detach, left running) and the stream ends; a
// second one ends the stream at once.
class Interrupts {
 public:
  static Interrupts& Get() {
    static Interrupts* i = new Interrupts();
    return *i;
  }
  // Call first thing in main, before any thread exists.
  void Install() {
    sigemptyset(&set_);
    sigaddset(&set_, SIGINT);
    sigaddset(&set_, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &set_, nullptr);
    std::thread([this] {
      int sig = 0;
      while (sigwait(&set_, &sig) == 0) Handle();
    }).detach();
  }
  void Follow(Client* client, const std::string& session, bool detach) {
    absl::MutexLock lock(&mu_);
    client_ = client;
    session_ = session;
    detach_ = detach;
  }
  // After this, a signal ends the process. Waits for a cancel call in flight: it uses the
  // client, which the caller may destroy next (a detached thread once raced with that: the call
  // ran on a freed channel). The call's deadline bounds the wait; a second Ctrl-C ends it.
  void Unfollow() {
    std::thread cancel;
    {
      absl::MutexLock lock(&mu_);
      client_ = nullptr;
      cancel = std::move(cancel_);
    }
    if (cancel.joinable()) cancel.join();
  }
  bool interrupted() const { return interrupted_; }

 private:
  void Handle() {
    absl::MutexLock lock(&mu_);
    interrupted_ = true;
    if (client_ == nullptr) {
      std::fprintf(stderr, "\nddm: interrupted\n");
      std::_Exit(130);
    }
    if (detach_ || ++count_ > 1) {
      client_->StopStream();
    } else {
      std::fprintf(stderr, "\nddm: cancelling session %s (Ctrl-C again to stop waiting)\n",
                   session_.c_str());
      // Off this thread: the cancel call waits for the session's current iteration.
      if (!cancel_.joinable()) {
        cancel_ = std::thread([c = client_, id = session_] { c->CancelSession(id).IgnoreError(); });
      }
    }
  }
  sigset_t set_;
  absl::Mutex mu_;
  Client* client_ ABSL_GUARDED_BY(mu_) = nullptr;
  std::string session_ ABSL_GUARDED_BY(mu_);
  bool detach_ ABSL_GUARDED_BY(mu_) = false;
  int count_ ABSL_GUARDED_BY(mu_) = 0;
  std::thread cancel_ ABSL_GUARDED_BY(mu_);  // The cancel call, joined by Unfollow().
  std::atomic<bool> interrupted_{false};
};

// `ddm segment`'s phases so far (summary.json's phases_seconds): name and end.
std::vector<std::pair<std::string, std::chrono::steady_clock::time_point>> g_phases;
void PhaseEnds(const char* name) { g_phases.emplace_back(name, std::chrono::steady_clock::now()); }

// Streams a session into `out` (Evolve when `start`, else Watch) and writes the results.
// `input`: the volume for the overlays (or nullptr), asked for when they are written. `truth`
// (optional): --truth's label image, asked for at the end (else Follow reads the file then); a
// truth that cannot be read leaves the outputs written without Dice, and the command fails.
// `started`: when the command started (summary.json's wall time runs from it to the summary's
// writing).
// `checks` (segment): called with the progress display at each snapshot until it returns true
// (the checks of the voxels and of --truth, once they are read). `seeded`: the labels >= 1 that
// seeds asked for; one missing from the result fails the command (its outputs written).
struct FollowChecks {
  // True when done (`wait`: waits for what it checks to be read); an error stops the stream,
  // deletes the session and fails the command.
  std::function<absl::StatusOr<bool>(Progress&, OutputWriter&, bool wait)> early;
  std::function<void()> discard;  // After such an error: removes the session's uploads.
  std::vector<int32_t> seeded;
  std::vector<volume::SeedMark> seeds;      // Drawn on the overlays.
  std::optional<DicomSource> dicom_source;  // --dicom_seg's series (OutputOptions').
};

int Follow(Client& client, const std::string& session_id, bool start, int64_t from,
           const std::string& volume_path, const std::function<const volume::Volume*()>& input,
           std::chrono::steady_clock::time_point started,
           const std::function<absl::StatusOr<volume::LabelImage>()>& truth = {},
           FollowChecks checks = {}) {
  auto output_options = OutputOptionsFromFlags();
  if (!output_options.ok()) return Fail(output_options.status());
  // Names the flags do not give come from the session (a description file, a segmentation's
  // segments, or another client's --label).
  for (const LabelInfo& l : LabelsOfSession(client, session_id)) {
    if (std::none_of(output_options->labels.begin(), output_options->labels.end(),
                     [&](const LabelInfo& x) { return x.label == l.label; })) {
      output_options->labels.push_back(l);
    }
  }
  output_options->seeds = checks.seeds;
  output_options->dicom_source = std::move(checks.dicom_source);
  const OutputOptions& oo = *output_options;
  auto writer = OutputWriter::Create(oo);
  if (!writer.ok()) return Fail(writer.status());
  const bool detach = absl::GetFlag(FLAGS_detach);
  Progress progress(absl::GetFlag(FLAGS_quiet), isatty(STDERR_FILENO) != 0,
                    absl::GetFlag(FLAGS_every));
  Interrupts& interrupts = Interrupts::Get();
  interrupts.Follow(&client, session_id, detach);
  absl::Status write_error, abort;
  ddm::v1::Snapshot last;
  bool first_snapshot = true;
  auto on_snapshot = [&](const ddm::v1::Snapshot& s) {
    if (first_snapshot && start) PhaseEnds("first_snapshot");
    first_snapshot = false;
    if (checks.early && abort.ok()) {
      absl::StatusOr<bool> done = checks.early(progress, **writer, /*wait=*/false);
      if (!done.ok()) {
        abort = done.status();
        client.StopStream();
      } else if (*done) {
        checks.early = nullptr;
      }
    }
    progress.Update(s);
    if (write_error.ok()) write_error = (*writer)->AddSnapshot(s);
    last = s;
  };
  const ddm::v1::SnapshotOptions so = SnapshotOptionsFromFlags();
  absl::Status st = start ? client.Evolve(session_id, so, on_snapshot)
                          : client.Watch(session_id, from, so, on_snapshot);
  // The server went away (killed, restarting, draining): its sessions survive on disk, so keep
  // re-attaching, with a growing pause, until it answers again or the time is up.
  auto reconnect = [&](absl::Status& status, const std::function<absl::Status()>& again) {
    const double budget = absl::GetFlag(FLAGS_reconnect_seconds);
    const auto t_lost = std::chrono::steady_clock::now();
    double pause = 0.25;
    for (int attempt = 1; absl::IsUnavailable(status) && !interrupts.interrupted(); ++attempt) {
      const double lost =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t_lost).count();
      if (lost + pause > budget) break;
      progress.Say(
          absl::StrFormat("ddm: the server is unavailable (%s); re-attaching in %.1f s "
                          "(attempt %d, %.0f s of %.0f s)",
                          status.message(), pause, attempt, lost, budget));
      for (double waited = 0; waited < pause && !interrupts.interrupted(); waited += 0.05) {
        absl::SleepFor(absl::Milliseconds(50));
      }
      if (interrupts.interrupted()) break;
      status = again();
      pause = std::min(pause * 2, 8.0);
    }
  };
  reconnect(st, [&] {
    return client.Watch(session_id, last.iteration() > 0 ? last.iteration() + 1 : from, so,
                        on_snapshot);
  });
  interrupts.Unfollow();
  if (checks.early && abort.ok() && st.ok() && !interrupts.interrupted()) {
    // A session faster than the reads: the checks before the results.
    if (absl::StatusOr<bool> done = checks.early(progress, **writer, /*wait=*/true); !done.ok()) {
      abort = done.status();
    }
  }
  progress.Done();
  if (!abort.ok()) {
    client.CancelSession(session_id).IgnoreError();
    client.DeleteSession(session_id).IgnoreError();
    if (checks.discard) checks.discard();
    (*writer)->Discard();
    return Fail(abort);
  }
  if (!write_error.ok()) return Fail(write_error);
  if (interrupts.interrupted() && detach) {
    std::fprintf(stderr,
                 "ddm: detached; session %s keeps running. Re-attach with:\n  ddm watch %s "
                 "--server %s --out %s\n",
                 session_id.c_str(), session_id.c_str(), absl::GetFlag(FLAGS_server).c_str(),
                 oo.dir.c_str());
    return 0;
  }
  if (!st.ok()) return Fail(Explain(st));
  if (start) PhaseEnds("evolution_stream");
  auto result = client.GetResult(session_id);
  absl::Status result_status = result.status();
  reconnect(result_status, [&] {
    result = client.GetResult(session_id);
    return result.status();
  });
  if (!result.ok()) return Fail(Explain(result.status()));
  if (start) PhaseEnds("result");
  RunInfo info;
  info.server = absl::GetFlag(FLAGS_server);
  info.session_id = session_id;
  info.volume = volume_path;
  info.started = started;
  if (start) info.phases = g_phases;
  absl::StatusOr<volume::LabelImage> read_truth = absl::NotFoundError("");
  if (const std::string t = absl::GetFlag(FLAGS_truth); !t.empty()) {
    read_truth = truth ? truth() : volume::ReadLabelImage(t);
    if (read_truth.ok()) info.truth = &*read_truth;
  }
  auto files = (*writer)->Finish(*result, input ? input() : nullptr, info);
  if (!files.ok()) return Fail(files.status());
  const ddm::v1::Snapshot& s = result->snapshot;
  progress.Say(absl::StrCat(
      "ddm: session ", session_id, " ", ddm::v1::SessionState_Name(s.state()).substr(14), " (",
      ddm::v1::StopReason_Name(s.stop_reason()).substr(12), ") after ", s.iteration(),
      " iterations; wrote ", oo.dir, "/{", absl::StrJoin(*files, ","), "}"));
  {
    // The stop in words, against the parameters the session ran with.
    auto session = client.GetSession(session_id);
    const std::string why =
        ExplainStop(s, session.ok() ? session->request().parameters().convergence()
                                    : ddm::v1::ConvergenceParameters());
    if (!why.empty()) progress.Say(absl::StrCat("ddm: ", why));
  }
  if (info.truth != nullptr) {
    std::string dice;
    for (const auto& [l, d] : (*writer)->dice()) {
      absl::StrAppend(&dice, " label ", l, ": ", absl::StrFormat("%.4f", d));
    }
    progress.Say(absl::StrCat("ddm: Dice against ", absl::GetFlag(FLAGS_truth), ":", dice));
  }
  if (!absl::GetFlag(FLAGS_truth).empty() && !read_truth.ok()) {
    return Fail(absl::Status(read_truth.status().code(), absl::StrCat(read_truth.status().message(),
                                                                      " (no Dice; the outputs "
                                                                      "are written)")));
  }
  progress.Say(absl::StrCat(
      "ddm: in ParaView: File > Load State ", oo.dir,
      "/scene.pvsm (or open evolution.pvd, final.vtp); in 3D Slicer or ITK-SNAP: labels.nii.gz "
      "on the input (names and colours in labels.ctbl, labels_itksnap.txt); meshes in ",
      oo.space == mesh_io::MeshSpace::kRas ? "RAS" : "LPS", " mm"));
  if (s.state() == ddm::v1::SESSION_STATE_FAILED) {
    return Fail(absl::InternalError(absl::StrCat(
        "session ", session_id, " failed on the server (ddm sessions show ", session_id, ")")));
  }
  if (interrupts.interrupted()) return 130;
  for (const int32_t l : checks.seeded) {
    const auto it = std::find_if(s.labels().begin(), s.labels().end(),
                                 [l](const ddm::v1::LabelStats& x) { return x.label() == l; });
    if (it == s.labels().end() || !(it->volume() > 0)) {
      return Fail(absl::FailedPreconditionError(
          absl::StrCat("label ", l,
                       " is empty in the result: its seeds grew nothing (in air? see "
                       "--seed_space); the outputs are written")));
    }
  }
  return 0;
}

int Segment() {
  const auto t0 = std::chrono::steady_clock::now();
  if (g_volume_texts.empty() || g_volume_texts[0].empty()) {
    return Usage("segment needs --volume FILE");
  }
  const std::string path = g_volume_texts[0];
  const std::vector<std::string> channel_paths(g_volume_texts.begin() + 1, g_volume_texts.end());
  if (static_cast<int>(g_volume_texts.size()) > kMaxChannels) {
    return Usage(absl::StrCat("segment takes at most ", kMaxChannels, " --volume channels (got ",
                              g_volume_texts.size(), ")"));
  }
  if (absl::GetFlag(FLAGS_out).empty()) return Usage("segment needs --out DIR");
  if (auto st = CheckOutputFlags(); !st.ok()) return Fail(st);
  absl::StatusOr<std::string> viewer_dir = std::string();
  if (absl::GetFlag(FLAGS_view)) {
    viewer_dir = ViewerDir();  // Before anything is uploaded.
    if (!viewer_dir.ok()) return Fail(viewer_dir.status());
  }
  if (std::error_code ec;
      absl::GetFlag(FLAGS_dicom_seg) && !std::filesystem::is_directory(path, ec)) {
    return Usage(DicomSegNeedsASeries(path));
  }
  std::vector<SeedSpec> seeds;
  for (const std::string& t : g_seed_texts) {
    auto s = ParseSeed(t);
    if (!s.ok()) return Fail(s.status());
    seeds.push_back(*s);
  }
  auto label_infos = LabelsFromFlags();
  if (!label_infos.ok()) return Fail(label_infos.status());
  if (const std::string f = absl::GetFlag(FLAGS_seeds); !f.empty()) {
    MarkupsOptions mo;
    mo.labels = *label_infos;
    mo.default_radius = absl::GetFlag(FLAGS_seed_radius);
    mo.default_label = absl::GetFlag(FLAGS_seed_label);
    if (!(mo.default_radius > 0) || !std::isfinite(mo.default_radius)) {
      return Usage("--seed_radius must be > 0");
    }
    if (mo.default_label < -1) return Usage("--seed_label must be a label >= 0, or -1");
    auto s = ReadSeedsFile(f, mo);
    if (!s.ok()) return Fail(s.status());
    seeds.insert(seeds.end(), s->begin(), s->end());
  }
  const std::string init = absl::GetFlag(FLAGS_init_labels);
  if (seeds.empty() && init.empty()) {
    return Usage("segment needs --seed x,y,z,r,label, --seeds FILE or --init_labels FILE");
  }
  // Names from files: a description file, and the segments of Slicer segmentations given as
  // --init_labels or --examples (a --label of the same name renumbers the segment).
  std::vector<LabelInfo> all_labels = *label_infos;
  auto add_names = [&all_labels](const LabelInfo& l) {
    for (const LabelInfo& x : all_labels) {
      if (x.label == l.label) return;
    }
    all_labels.push_back(l);
  };
  // A description file may name hundreds of labels (FreeSurfer's table: 1300): the ones this
  // run uses are kept (added at the end).
  std::vector<LabelInfo> described_labels;
  if (const std::string d = absl::GetFlag(FLAGS_label_descriptions); !d.empty()) {
    auto described = ReadLabelDescriptions(d);
    if (!described.ok()) return Fail(described.status());
    described_labels = *std::move(described);
  }
  // A Slicer segmentation's names, and its voxels renumbered as --label says when it renumbers
  // a segment (nullopt: the file is sent as it is).
  auto slicer_relabel = [&](const std::string& path,
                            const char* flag) -> absl::StatusOr<std::optional<volume::Volume>> {
    absl::flat_hash_map<int64_t, int32_t> map;  // File value → label.
    auto segments = ReadSlicerSegments(path);
    if (!segments.ok()) {
      return absl::Status(segments.status().code(),
                          absl::StrCat(flag, " ", segments.status().message()));
    }
    absl::flat_hash_map<int32_t, std::string> taken;  // Target label → its segment's name.
    for (const SlicerSegment& seg : *segments) {
      LabelInfo target = seg.info;
      for (const LabelInfo& l : *label_infos) {
        if (absl::AsciiStrToLower(l.name) == absl::AsciiStrToLower(seg.info.name)) {
          target.label = l.label;
        }
      }
      if (auto [it, fresh] = taken.emplace(target.label, seg.info.name); !fresh) {
        return absl::InvalidArgumentError(absl::StrCat(
            flag, " ", path, ": segments '", it->second, "' and '", seg.info.name,
            "' would both be label ", target.label, " (give each its own --label NAME:N)"));
      }
      map[seg.info.label] = target.label;
      add_names(target);
    }
    if (std::all_of(map.begin(), map.end(), [](const auto& m) { return m.first == m.second; })) {
      return std::nullopt;
    }
    auto read = ReadRelabelled(path, map);
    if (!read.ok()) return read.status();
    return std::optional<volume::Volume>(*std::move(read));
  };
  std::optional<volume::Volume> init_volume;  // A renumbered --init_labels, sent as voxels.
  if (!init.empty() && IsSlicerSegmentation(init) && std::filesystem::exists(init)) {
    auto renumbered = slicer_relabel(init, "--init_labels");
    if (!renumbered.ok()) return Fail(renumbered.status());
    init_volume = *std::move(renumbered);
  }
  std::string space = absl::GetFlag(FLAGS_seed_space);
  if (Given("seed_units")) {  // The deprecated spelling.
    const std::string units = absl::GetFlag(FLAGS_seed_units);
    if (units != "mm" && units != "voxel") return Usage("--seed_units must be mm or voxel");
    if (Given("seed_space") && space != (units == "mm" ? "lps" : "voxel")) {
      return Usage("--seed_units and --seed_space disagree (use --seed_space)");
    }
    space = units == "mm" ? "lps" : "voxel";
  }
  if (space != "lps" && space != "ras" && space != "voxel") {
    return Usage(absl::StrCat("--seed_space must be lps, ras or voxel (got \"", space, "\")"));
  }
  auto params = ParametersFromFlags();
  if (!params.ok()) return Fail(params.status());
  if (!init.empty() && !std::filesystem::exists(init)) {
    return Fail(absl::NotFoundError(absl::StrCat("--init_labels ", init, ": no such file")));
  }
  // Examples: read and relabelled here when asked, else sent as the file.
  const std::string examples_path = absl::GetFlag(FLAGS_examples);
  std::optional<volume::Volume> examples;
  if (!examples_path.empty()) {
    if (!std::filesystem::exists(examples_path)) {
      return Fail(
          absl::NotFoundError(absl::StrCat("--examples ", examples_path, ": no such file")));
    }
    if (absl::GetFlag(FLAGS_examples_labels).empty() && IsSlicerSegmentation(examples_path)) {
      auto renumbered = slicer_relabel(examples_path, "--examples");
      if (!renumbered.ok()) return Fail(renumbered.status());
      examples = *std::move(renumbered);
    }
    if (const std::string map = absl::GetFlag(FLAGS_examples_labels); !map.empty()) {
      absl::flat_hash_map<int64_t, int32_t> relabel;
      for (const absl::string_view pair : absl::StrSplit(map, ',')) {
        const std::vector<std::string> kv = absl::StrSplit(pair, '=');
        int64_t from = 0;
        int32_t to = 0;
        if (kv.size() != 2 || !absl::SimpleAtoi(kv[0], &from) || !absl::SimpleAtoi(kv[1], &to) ||
            to < 0) {
          return Usage(
              absl::StrCat("--examples_labels: expected FILEVALUE=LABEL,... with labels "
                           ">= 0, got \"",
                           pair, "\""));
        }
        relabel[from] = to;
      }
      auto read = ReadRelabelled(examples_path, relabel, /*unlisted=*/-1.0f);  // Unknown.
      if (!read.ok()) return Fail(read.status());
      examples = *std::move(read);
    }
  } else if (!absl::GetFlag(FLAGS_examples_labels).empty()) {
    return Usage("--examples_labels needs --examples FILE");
  }
  // The volume is read here too: its header now (voxel-unit seeds and their checks need the
  // grid). Its voxels (the overlays, at the end) once it has uploaded, while the server builds
  // the session on one core, and unchecked: the server checked the bytes it decoded (one
  // inflate here, not two). An upload that fails is read here in full, checked, and a local
  // error reported first.
  std::future<absl::StatusOr<volume::Volume>> input_read;
  std::optional<absl::StatusOr<volume::Volume>> input;
  absl::StatusOr<volume::ImageFrame> header = volume::ReadImageFrame(path);
  if (absl::IsUnimplemented(header.status())) {  // A DICOM directory: read it all now.
    input = volume::ReadVolume(path);
    header = input->ok() ? absl::StatusOr<volume::ImageFrame>((*input)->frame) : input->status();
  }
  if (!header.ok()) return Fail(header.status());
  auto dicom_source = DicomSourceFromFlags(path, *header);  // Its headers, before the upload.
  if (!dicom_source.ok()) return Fail(dicom_source.status());
  for (int a = 0; a < 3; ++a) {
    if (header->size[a] < 2) {
      return Fail(absl::InvalidArgumentError(
          absl::StrCat(path, ": ", header->size[0], "×", header->size[1], "×", header->size[2],
                       " voxels, one slice along axis ", std::string(1, "ijk"[a]),
                       ": ddm segments 3D volumes (at least 2 voxels along every axis)")));
    }
  }
  // The voxels, once read (nullptr: they could not be; the error is said then).
  auto join_input = [&]() -> const volume::Volume* {
    if (!input) input = input_read.valid() ? input_read.get() : volume::ReadVolumeUnchecked(path);
    absl::Status st = input->status();
    const volume::ImageFrame* read = input->ok() ? &(*input)->frame : nullptr;
    if (read != nullptr &&
        !(read->size == header->size && read->origin == header->origin &&
          read->spacing == header->spacing && read->direction == header->direction)) {
      st = absl::InternalError(absl::StrCat(path, ": its header and its data disagree"));
    }
    if (!st.ok()) {
      std::fprintf(stderr, "ddm: no overlays: %s\n", std::string(st.message()).c_str());
      return nullptr;
    }
    return &**input;
  };
  PhaseEnds("read");
  // Further channels: read once here for a clear error (which file, what differs) before
  // anything is uploaded.
  for (size_t i = 0; i < g_volume_texts.size(); ++i) {
    for (size_t j = 0; j < i; ++j) {
      std::error_code ec;
      if (g_volume_texts[i] == g_volume_texts[j] ||
          std::filesystem::equivalent(g_volume_texts[i], g_volume_texts[j], ec)) {
        return Usage(absl::StrCat("--volume ", g_volume_texts[i], " is given twice"));
      }
    }
  }
  for (const std::string& c : channel_paths) {
    auto channel = volume::ReadVolume(c);
    if (!channel.ok()) return Fail(channel.status());
    if (auto st = channel->frame.MatchesGrid(
            *header, absl::StrCat("--volume ", c, " is not on ", path, "'s grid"));
        !st.ok()) {
      return Fail(st);
    }
  }
  auto client = ConnectFromFlags();
  if (!client.ok()) return Fail(client.status());
  Progress progress(absl::GetFlag(FLAGS_quiet), isatty(STDERR_FILENO) != 0);
  ddm::v1::CreateSessionRequest req;
  req.set_name(absl::GetFlag(FLAGS_name).empty() ? std::filesystem::path(path).filename().string()
                                                 : absl::GetFlag(FLAGS_name));
  FollowChecks checks;
  std::vector<volume::SeedMark> seed_marks;  // The overlays draw them.
  const volume::ImageFrame& f = *header;
  for (const SeedSpec& s : seeds) {
    auto* x = req.add_seeds();
    volume::Point3 c = {s.center[0], s.center[1], s.center[2]};
    double r = s.radius;
    const std::string seed_space = s.lps ? "lps" : space;
    if (!SeedToLps(f, seed_space, &c, &r)) {
      const auto box = f.PhysicalBounds();
      return Fail(absl::InvalidArgumentError(
          absl::StrCat("seed (", s.center[0], ", ", s.center[1], ", ", s.center[2], ") ",
                       seed_space == "voxel" ? "voxel" : absl::AsciiStrToUpper(seed_space) + " mm",
                       " is outside the volume ", path, " (its box spans (", box[0][0], ", ",
                       box[0][1], ", ", box[0][2], ") to (", box[1][0], ", ", box[1][1], ", ",
                       box[1][2], ") LPS mm; see --seed_space)")));
    }
    x->mutable_center()->set_x(c[0]);
    x->mutable_center()->set_y(c[1]);
    x->mutable_center()->set_z(c[2]);
    x->set_radius(r);
    x->set_label(s.label);
    seed_marks.push_back({c, r, s.label});
    if (s.label >= 1 &&
        std::find(checks.seeded.begin(), checks.seeded.end(), s.label) == checks.seeded.end()) {
      checks.seeded.push_back(s.label);
    }
  }
  *req.mutable_parameters() = *params;
  {
    // Names from the description file for the labels of this run: seeds' and an initial
    // image's (all its values are labels, unknown here: all described ones then).
    absl::flat_hash_set<int32_t> used;
    for (const SeedSpec& seed : seeds) used.insert(seed.label);
    for (const LabelInfo& l : all_labels) used.insert(l.label);
    for (const LabelInfo& l : described_labels) {
      if (!init.empty() || used.contains(l.label)) add_names(l);
    }
    if (all_labels.size() > 256) {
      return Fail(absl::InvalidArgumentError(
          absl::StrCat("--label_descriptions ", absl::GetFlag(FLAGS_label_descriptions), ": ",
                       all_labels.size(), " labels named; a session keeps at most 256")));
    }
  }
  // The labels' names and colours go with the session: `ddm result` and `ddm watch` (and any
  // client) find them there.
  for (const LabelInfo& l : all_labels) {
    ddm::v1::LabelDescription* d = req.add_label_descriptions();
    d->set_label(l.label);
    d->set_name(l.name);
    if (l.has_colour) d->set_rgb(uint32_t{l.rgb[0]} << 16 | uint32_t{l.rgb[1]} << 8 | l.rgb[2]);
  }
  // --truth: its grid checked now (from its header; nothing is uploaded for a wrong one), its
  // labels read once the volume has uploaded, beside the session's building, and needed at the
  // end only.
  std::future<absl::StatusOr<volume::LabelImage>> truth_read;
  const std::string truth_path = absl::GetFlag(FLAGS_truth);
  if (!truth_path.empty()) {
    absl::StatusOr<volume::ImageFrame> t = volume::ReadImageFrame(truth_path);
    absl::Status st = t.status();
    if (absl::IsUnimplemented(st)) {  // A DICOM directory: its frame from the whole read.
      auto whole = volume::ReadLabelImage(truth_path);
      st = whole.status();
      if (whole.ok()) t = whole->frame;
    }
    if (st.ok()) {  // Dice compares voxel by voxel.
      st = t->MatchesGrid(*header,
                          absl::StrCat("--truth ", truth_path, " is not on ", path, "'s grid"));
    }
    if (!st.ok()) return Fail(st);
  }
  std::error_code size_error;
  const uint64_t file_bytes = std::filesystem::is_regular_file(path, size_error)
                                  ? std::filesystem::file_size(path, size_error)
                                  : 0;
  progress.Status(
      absl::StrCat("ddm: uploading ", path,
                   file_bytes > 0 ? absl::StrFormat(" (%.1f MB)", file_bytes / 1e6) : "", " to ",
                   absl::GetFlag(FLAGS_server)));
  auto volume = (*client)->UploadFile(path, "", [&](uint64_t sent, uint64_t total) {
    progress.Transfer(
        absl::StrCat("ddm: uploading ", std::filesystem::path(path).filename().string()), sent,
        total);
  });
  if (!volume.ok()) {
    if (absl::Status local = volume::ReadVolume(path).status(); !local.ok()) return Fail(local);
    return Fail(Explain(volume.status()));
  }
  // The server's volume is the file read here (a copy it already had is checked too).
  if (auto grid = wire::FrameFromGrid(volume->grid(), "grid"); grid.ok()) {
    if (absl::Status same = grid->MatchesGrid(
            *header, absl::StrCat("the server's volume for ", path, " is not the file's grid"));
        !same.ok()) {
      return Fail(same);
    }
  }
  req.set_volume_id(volume->volume_id());
  try {
    if (!input) {
      input_read =
          std::async(std::launch::async, [path] { return volume::ReadVolumeUnchecked(path); });
    }
    if (!truth_path.empty()) {
      truth_read = std::async(std::launch::async,
                              [truth_path] { return volume::ReadLabelImage(truth_path); });
    }
  } catch (const std::system_error&) {  // No thread: each is read when it is needed.
  }
  // What this run stored (not the volumes the server already had: content addressing may hand
  // back an earlier upload, which is not this run's to delete).
  std::vector<std::string> stored_here;
  if (!volume->already_stored()) stored_here.push_back(volume->volume_id());
  auto note = [&stored_here](const ddm::v1::Volume& v) {
    if (!v.already_stored()) stored_here.push_back(v.volume_id());
  };
  // This run's uploads are removed again when creation fails (or the run stops before its
  // results: a deleted session's worker may hold its volumes for the rest of its iteration, so
  // a refusal for that is retried for a few seconds).
  auto discard = [&] {
    for (const std::string& id : stored_here) {
      for (int attempt = 0; attempt < 50; ++attempt) {
        if (!absl::IsFailedPrecondition((*client)->DeleteVolume(id))) break;
        absl::SleepFor(absl::Milliseconds(100));
      }
    }
  };
  for (const std::string& c : channel_paths) {
    auto uploaded = (*client)->UploadFile(c, RouteOf(volume->volume_id()));
    if (!uploaded.ok()) {
      discard();
      return Fail(Explain(uploaded.status()));
    }
    note(*uploaded);
    req.add_channel_volume_ids(uploaded->volume_id());
  }
  if (!init.empty()) {
    auto labels = init_volume ? (*client)->UploadVolume(
                                    *init_volume, std::filesystem::path(init).filename().string(),
                                    RouteOf(volume->volume_id()))
                              : (*client)->UploadFile(init, RouteOf(volume->volume_id()));
    if (!labels.ok()) {
      discard();
      return Fail(Explain(labels.status()));
    }
    note(*labels);
    req.set_initial_labels_volume_id(labels->volume_id());
  }
  if (!examples_path.empty()) {
    auto uploaded =
        examples ? (*client)->UploadVolume(*examples,
                                           std::filesystem::path(examples_path).filename().string(),
                                           RouteOf(volume->volume_id()))
                 : (*client)->UploadFile(examples_path, RouteOf(volume->volume_id()));
    if (!uploaded.ok()) {
      discard();
      return Fail(Explain(uploaded.status()));
    }
    note(*uploaded);
    req.set_examples_volume_id(uploaded->volume_id());
  }
  PhaseEnds("upload");  // With the channels, labels and examples.
  progress.Status("ddm: creating the session (smoothing, intensity models, the model)");
  auto session = (*client)->CreateSession(req);
  if (!session.ok()) {
    discard();
    return Fail(Explain(session.status()));
  }
  PhaseEnds("create");
  const bool had_it = volume->already_stored();  // Content addressing: nothing was stored.
  progress.Say(absl::StrCat("ddm: ", had_it ? "the server already had " : "uploaded ", path, " (",
                            volume->grid().size(0), "×", volume->grid().size(1), "×",
                            volume->grid().size(2), " voxels", had_it ? ", not sent again" : "",
                            ") ", had_it ? "on " : "to ", absl::GetFlag(FLAGS_server), "; session ",
                            session->session_id(), " created with ", seeds.size(), " seeds; ",
                            absl::GetFlag(FLAGS_detach) ? "Ctrl-C detaches" : "Ctrl-C cancels"));
  // --truth's labels, once read: a file whose header was good but whose voxels are not stops the
  // run at once (not after the evolution).
  std::optional<absl::StatusOr<volume::LabelImage>> truth_labels;
  std::function<absl::StatusOr<volume::LabelImage>()> truth;
  if (truth_read.valid()) {
    // Its grid checked again from the labels read (the header's was checked before the upload).
    truth = [&truth_read, &truth_labels, &header, &truth_path,
             &path]() -> absl::StatusOr<volume::LabelImage> {
      if (truth_labels) return *std::move(truth_labels);
      absl::StatusOr<volume::LabelImage> t = truth_read.get();
      if (!t.ok()) return t;
      if (absl::Status st = t->frame.MatchesGrid(
              *header, absl::StrCat("--truth ", truth_path, " is not on ", path, "'s grid"));
          !st.ok()) {
        return st;
      }
      return t;
    };
  }
  // Once the voxels are read: a warning for each seed of a label >= 1 in an empty region (a
  // label-0 seed in air is a background example, as meant).
  bool seeds_checked = false;
  checks.early = [&](Progress& say, OutputWriter& writer, bool wait) -> absl::StatusOr<bool> {
    const auto ready = [wait](auto& future) {
      return future.valid() &&
             (wait || future.wait_for(std::chrono::seconds(0)) == std::future_status::ready);
    };
    if (!truth_labels && ready(truth_read)) {
      truth_labels = truth_read.get();
      if (truth_labels->ok()) {
        if (absl::Status st =
                (*truth_labels)
                    ->frame.MatchesGrid(*header, absl::StrCat("--truth ", truth_path, " is not on ",
                                                              path, "'s grid"));
            !st.ok()) {
          *truth_labels = st;
        }
      }
      if (!truth_labels->ok()) {
        return absl::Status(
            truth_labels->status().code(),
            absl::StrCat(truth_labels->status().message(), " (the session is deleted)"));
      }
    }
    const bool truth_done = truth_path.empty() || truth_labels.has_value() || !truth_read.valid();
    if (seeds_checked) return truth_done;
    if (!input && input_read.valid() && !ready(input_read)) return false;
    seeds_checked = true;
    if (!input && !input_read.valid()) return truth_done;  // Read at the end only.
    const volume::Volume* v = join_input();
    if (v == nullptr) return truth_done;
    writer.StartVolumeCopy(v);  // volume.vti while the model evolves.
    for (const auto& seed : req.seeds()) {
      if (seed.label() < 1) continue;
      const double share =
          EmptyShare(*v, {seed.center().x(), seed.center().y(), seed.center().z()}, seed.radius());
      if (share >= 0.9) {
        say.Say(absl::StrFormat(
            "ddm: warning: the seed of label %d at (%.1f, %.1f, %.1f) LPS mm is in an empty "
            "region (%.0f %% of its voxels at the volume's lowest intensities: air?); its "
            "coordinates were read as --seed_space %s",
            seed.label(), seed.center().x(), seed.center().y(), seed.center().z(), 100 * share,
            space));
      }
    }
    return truth_done;
  };
  checks.discard = discard;
  checks.seeds = seed_marks;
  checks.dicom_source = *std::move(dicom_source);
  // --view: the page follows the session on a client of its own (this one streams).
  std::unique_ptr<Client> view_client;
  std::unique_ptr<ViewServer> viewer;
  if (absl::GetFlag(FLAGS_view)) {
    auto c = ConnectFromFlags(/*wait=*/false);
    if (!c.ok()) return Fail(c.status());
    view_client = *std::move(c);
    ViewOptions vo;
    vo.listen = absl::GetFlag(FLAGS_listen);
    vo.session_id = session->session_id();
    vo.web_dir = *viewer_dir;
    vo.decimation_cell = absl::GetFlag(FLAGS_view_decimation);
    if (const volume::Volume* v = join_input(); v != nullptr) {
      vo.volume = std::shared_ptr<const volume::Volume>(v, [](const volume::Volume*) {});
    }
    auto started = ViewServer::Start(view_client.get(), vo);
    if (!started.ok()) return Fail(started.status());
    viewer = *std::move(started);
    // Said even with --quiet: it is the way in.
    std::fprintf(stderr, "ddm: live view at %s\n", viewer->url().c_str());
  }
  const int rc = Follow(**client, session->session_id(), true, 0, path, join_input, t0, truth,
                        std::move(checks));
  if (viewer) {
    std::fprintf(stderr,
                 "ddm: the run is over; the live view stays at %s (edits there evolve the session "
                 "again; `ddm result %s --out DIR` writes the new result). Ctrl-C stops it.\n",
                 viewer->url().c_str(), session->session_id().c_str());
    while (true) absl::SleepFor(absl::Hours(1));  // Until Ctrl-C.
  }
  return rc;
}

absl::StatusOr<volume::ImageFrame> SessionFrame(Client& client, const ddm::v1::Session& s);

// ddm view SESSION [--volume FILE] [--listen HOST:PORT]
int View(const std::vector<char*>& args) {
  if (args.size() < 3) return Usage("view needs a SESSION id");
  const std::string id = args[2];
  auto dir = ViewerDir();
  if (!dir.ok()) return Fail(dir.status());
  auto client = ConnectFromFlags();
  if (!client.ok()) return Fail(client.status());
  auto session = (*client)->GetSession(id);
  if (!session.ok()) return Fail(Explain(session.status()));
  ViewOptions vo;
  vo.listen = absl::GetFlag(FLAGS_listen);
  vo.session_id = id;
  vo.web_dir = *dir;
  vo.decimation_cell = absl::GetFlag(FLAGS_view_decimation);
  if (!FirstVolume().empty()) {
    auto image = volume::ReadVolume(FirstVolume());
    if (!image.ok()) return Fail(image.status());
    auto frame = SessionFrame(**client, *session);
    if (!frame.ok()) return Fail(frame.status());
    if (auto st = image->frame.MatchesGrid(
            *frame, absl::StrCat("--volume ", FirstVolume(), " is not the session's volume"));
        !st.ok()) {
      return Fail(st);
    }
    vo.volume = std::make_shared<const volume::Volume>(*std::move(image));
  }
  auto viewer = ViewServer::Start(client->get(), vo);
  if (!viewer.ok()) return Fail(viewer.status());
  std::fprintf(stderr, "ddm: live view of session %s%s; Ctrl-C stops it\n", id.c_str(),
               vo.volume ? "" : " (no slices: give --volume FILE, the session's volume)");
  std::printf("%s\n", (*viewer)->url().c_str());
  std::fflush(stdout);
  while (true) absl::SleepFor(absl::Hours(1));  // Until Ctrl-C.
}

int WatchOrResult(const std::vector<char*>& args, bool watch) {
  if (args.size() < 3) return Usage(absl::StrCat(args[1], " needs a SESSION id"));
  if (absl::GetFlag(FLAGS_out).empty()) return Usage(absl::StrCat(args[1], " needs --out DIR"));
  if (auto st = CheckOutputFlags(); !st.ok()) return Fail(st);
  const std::string id = args[2];
  auto client = ConnectFromFlags();
  if (!client.ok()) return Fail(client.status());
  // Overlays when the caller names the input volume.
  absl::StatusOr<volume::Volume> input = absl::NotFoundError("");
  if (!FirstVolume().empty()) {
    if (std::error_code ec;
        absl::GetFlag(FLAGS_dicom_seg) && !std::filesystem::is_directory(FirstVolume(), ec)) {
      return Usage(DicomSegNeedsASeries(FirstVolume()));
    }
    input = volume::ReadVolume(FirstVolume());
    if (!input.ok()) return Fail(input.status());
  } else if (absl::GetFlag(FLAGS_dicom_seg)) {
    return Usage(absl::StrCat("--dicom_seg needs --volume: the DICOM series the session segments"));
  }
  absl::StatusOr<std::optional<DicomSource>> dicom_source = std::optional<DicomSource>();
  if (input.ok()) dicom_source = DicomSourceFromFlags(FirstVolume(), input->frame);
  if (!dicom_source.ok()) return Fail(dicom_source.status());
  if (watch) {
    FollowChecks checks;
    checks.dicom_source = *std::move(dicom_source);
    return Follow(
        **client, id, false, absl::GetFlag(FLAGS_from), FirstVolume(),
        [&]() -> const volume::Volume* { return input.ok() ? &*input : nullptr; },
        std::chrono::steady_clock::now(), {}, std::move(checks));
  }
  absl::StatusOr<volume::LabelImage> truth = absl::NotFoundError("");
  if (const std::string t = absl::GetFlag(FLAGS_truth); !t.empty()) {
    truth = volume::ReadLabelImage(t);
    if (!truth.ok()) return Fail(truth.status());
  }
  auto result = (*client)->GetResult(id);
  if (!result.ok()) return Fail(Explain(result.status()));
  auto output_options = OutputOptionsFromFlags();
  if (!output_options.ok()) return Fail(output_options.status());
  OutputOptions oo = *output_options;
  oo.series = false;  // A result has no series.
  oo.dicom_source = *std::move(dicom_source);
  if (oo.labels.empty()) oo.labels = LabelsOfSession(**client, id);
  auto writer = OutputWriter::Create(oo);
  if (!writer.ok()) return Fail(writer.status());
  RunInfo info;
  info.server = absl::GetFlag(FLAGS_server);
  info.session_id = id;
  info.volume = FirstVolume();
  if (truth.ok()) info.truth = &*truth;
  auto files = (*writer)->Finish(*result, input.ok() ? &*input : nullptr, info);
  if (!files.ok()) return Fail(files.status());
  std::printf("%s: %s\n", oo.dir.c_str(), absl::StrJoin(*files, " ").c_str());
  return 0;
}

void PrintSession(const ddm::v1::Session& s) {
  std::string labels;
  for (const auto& l : s.labels()) {
    absl::StrAppend(&labels, " label ", l.label(), ": ", l.volume(), " mm³");
    if (l.has_components()) {  // Measured in the session's final snapshot (or when streamed).
      absl::StrAppend(&labels, " (", l.components(), " components, χ ", l.euler_characteristic(),
                      ")");
    }
  }
  std::printf("%s  %-9s %-14s iteration %ld  %ld vertices  %.1f s%s%s%s\n", s.session_id().c_str(),
              ddm::v1::SessionState_Name(s.state()).substr(14).c_str(),
              ddm::v1::StopReason_Name(s.stop_reason()).substr(12).c_str(),
              static_cast<long>(s.iteration()), static_cast<long>(s.num_vertices()),
              s.elapsed_seconds(), labels.c_str(), s.name().empty() ? "" : "  ", s.name().c_str());
  if (s.revision() > 0 || s.steps_left() > 0) {
    std::printf("  revision %ld%s", static_cast<long>(s.revision()),
                s.steps_left() > 0
                    ? absl::StrCat(", ", s.steps_left(), " iterations left of a step").c_str()
                    : "");
    std::printf("\n");
  }
  if (s.rewind_from_iteration() >= 0) {
    std::printf("  rewind from iteration %ld to %ld\n",
                static_cast<long>(s.rewind_from_iteration()), static_cast<long>(s.iteration()));
  }
  if (!s.error().empty()) std::printf("  error: %s\n", s.error().c_str());
}

int Sessions(const std::vector<char*>& args) {
  const std::string verb = args.size() > 2 ? args[2] : "list";
  auto client = ConnectFromFlags();
  if (!client.ok()) return Fail(client.status());
  if (verb == "list") {
    auto list = (*client)->ListSessions();
    if (!list.ok()) return Fail(Explain(list.status()));
    for (const auto& s : *list) PrintSession(s);
    if (list->empty()) std::printf("no sessions\n");
    return 0;
  }
  if (args.size() < 4) return Usage(absl::StrCat("sessions ", verb, " needs a SESSION id"));
  const std::string id = args[3];
  if (verb == "show") {
    auto s = (*client)->GetSession(id);
    if (!s.ok()) return Fail(Explain(s.status()));
    PrintSession(*s);
    return 0;
  }
  if (verb == "cancel") {
    auto s = (*client)->CancelSession(id);
    if (!s.ok()) return Fail(Explain(s.status()));
    PrintSession(*s);
    return 0;
  }
  if (verb == "delete") {
    if (auto st = (*client)->DeleteSession(id); !st.ok()) return Fail(Explain(st));
    std::printf("deleted %s\n", id.c_str());
    return 0;
  }
  return Usage(absl::StrCat("sessions ", verb, ": expected list, show, cancel or delete"));
}

// The session's volume's frame (for seeds in voxel or RAS coordinates and the bounds check).
absl::StatusOr<volume::ImageFrame> SessionFrame(Client& client, const ddm::v1::Session& s) {
  auto volumes = client.ListVolumes();
  if (!volumes.ok()) return volumes.status();
  for (const auto& v : *volumes) {
    if (v.volume_id() == s.volume_id()) return wire::FrameFromGrid(v.grid(), "volume grid");
  }
  return absl::NotFoundError(
      absl::StrCat("the volume ", s.volume_id(), " of session ", s.session_id(), " is gone"));
}

// Sends `edits` to the session and prints the answer.
int SendEdits(Client& client, const std::string& id, const std::vector<ddm::v1::Edit>& edits) {
  ddm::v1::EditSessionRequest req;
  req.set_session_id(id);
  for (const auto& e : edits) *req.add_edits() = e;
  auto r = client.EditSession(req);
  if (!r.ok()) return Fail(Explain(r.status()));
  std::printf("revision %ld\n", static_cast<long>(r->revision()));
  PrintSession(r->session());
  return 0;
}

// ddm edit SESSION --add_seed ... --erase ... --add_example ... --set ... --clear ...
int EditCommand(const std::vector<char*>& args) {
  if (args.size() < 3) return Usage("edit needs a SESSION id");
  const std::string id = args[2];
  const std::string space = absl::GetFlag(FLAGS_seed_space);
  if (space != "lps" && space != "ras" && space != "voxel") {
    return Usage(absl::StrCat("--seed_space must be lps, ras or voxel (got \"", space, "\")"));
  }
  auto client = ConnectFromFlags();
  if (!client.ok()) return Fail(client.status());
  auto session = (*client)->GetSession(id);
  if (!session.ok()) return Fail(Explain(session.status()));
  auto frame = SessionFrame(**client, *session);
  if (!frame.ok()) return Fail(frame.status());
  auto edits = EditsFromFlags(*frame, space);
  if (!edits.ok()) return Usage(std::string(edits.status().message()));
  if (edits->empty()) {
    return Usage("edit: give at least one of --add_seed, --erase, --add_example, --set, --clear");
  }
  return SendEdits(**client, id, *edits);
}

// ddm pause|resume|step|rewind SESSION [N]
int ControlCommand(const std::vector<char*>& args) {
  const std::string verb = args[1];
  if (args.size() < 3) return Usage(absl::StrCat(verb, " needs a SESSION id"));
  std::vector<std::string> rest(args.begin() + 3, args.end());
  auto edit = ControlEdit(verb, rest);
  if (!edit.ok()) return Usage(std::string(edit.status().message()));
  auto client = ConnectFromFlags();
  if (!client.ok()) return Fail(client.status());
  return SendEdits(**client, args[2], {*edit});
}

int Volumes(const std::vector<char*>& args) {
  const std::string verb = args.size() > 2 ? args[2] : "list";
  auto client = ConnectFromFlags();
  if (!client.ok()) return Fail(client.status());
  if (verb == "list") {
    auto list = (*client)->ListVolumes();
    if (!list.ok()) return Fail(Explain(list.status()));
    for (const auto& v : *list) {
      std::printf("%s  %d×%d×%d  %lu bytes  %s\n", v.volume_id().c_str(), v.grid().size(0),
                  v.grid().size(1), v.grid().size(2),
                  static_cast<unsigned long>(v.uploaded_bytes()), v.name().c_str());
    }
    return 0;
  }
  if (verb == "delete" && args.size() >= 4) {
    if (auto st = (*client)->DeleteVolume(args[3]); !st.ok()) return Fail(Explain(st));
    std::printf("deleted %s\n", args[3]);
    return 0;
  }
  return Usage("volumes: expected list or delete VOLUME");
}

int Health() {
  auto client = ConnectFromFlags(/*wait=*/false);
  if (!client.ok()) return Fail(client.status());
  auto ok = (*client)->Healthy();
  if (!ok.ok()) return Fail(Explain(ok.status()));
  std::printf("%s: %s\n", absl::GetFlag(FLAGS_server).c_str(), *ok ? "SERVING" : "NOT_SERVING");
  return *ok ? 0 : 1;
}

// `out` with `suffix` before its extension ("" when it has none of ours).
std::string Sibling(const std::string& out, const std::string& suffix) {
  for (const std::string ext : {".nii.gz", ".nii", ".nrrd", ".mha"}) {
    if (out.size() > ext.size() && out.compare(out.size() - ext.size(), ext.size(), ext) == 0) {
      return out.substr(0, out.size() - ext.size()) + suffix + ext;
    }
  }
  return "";
}

// With --dicom: `image` as a DICOM series beside `out` (OUT_dicom/), said on stdout. 0 or 1.
int PhantomDicom(const std::string& out, const volume::Volume& image,
                 const std::string& description) {
  if (!absl::GetFlag(FLAGS_dicom)) return 0;
  const std::string stem = Sibling(out, "@");
  const std::string dir = stem.substr(0, stem.rfind('@')) + "_dicom";
  DicomSeriesOptions o;
  o.series_description = description;
  auto files = WriteDicomSeries(image, dir, o);
  if (!files.ok()) return Fail(files.status());
  std::printf("%s/ (the image as a DICOM series: %zu MR slices; --volume %s --dicom_seg)\n",
              dir.c_str(), files->size(), dir.c_str());
  return 0;
}

int HeadPhantom(const std::string& out) {
  volume::HeadPhantomOptions o;
  const auto spacing = absl::GetFlag(FLAGS_spacing);
  if (!spacing.empty()) {
    auto v = Numbers(spacing, "spacing");
    if (!v.ok()) return Fail(v.status());
    if (v->size() != 3) return Usage("--spacing: expected sx,sy,sz");
    for (int a = 0; a < 3; ++a) {
      if (!((*v)[a] >= 0.5 && (*v)[a] <= 8)) return Usage("--spacing: each in [0.5, 8] mm");
      o.spacing[a] = (*v)[a];
    }
  }
  o.noise_percent = absl::GetFlag(FLAGS_noise_percent);
  o.bias_percent = absl::GetFlag(FLAGS_bias_percent);
  if (!(o.noise_percent >= 0 && o.noise_percent <= 50)) {
    return Usage("--noise_percent must be in [0, 50]");
  }
  if (!(o.bias_percent >= 0 && o.bias_percent <= 100)) {
    return Usage("--bias_percent must be in [0, 100]");
  }
  const std::string tissues = Sibling(out, "_truth"), brain = Sibling(out, "_brain"),
                    t2 = Sibling(out, "_t2");
  if (tissues.empty()) return Usage("phantom --out must end in .nii.gz, .nii, .nrrd or .mha");
  const volume::HeadPhantom p = volume::MakeHeadPhantom(o);
  if (auto st = volume::WriteVolume(out, p.image); !st.ok()) return Fail(st);
  if (auto st = volume::WriteVolume(t2, p.t2); !st.ok()) return Fail(st);
  if (auto st = volume::WriteLabelImage(tissues, p.tissues); !st.ok()) return Fail(st);
  if (auto st = volume::WriteLabelImage(brain, p.brain); !st.ok()) return Fail(st);
  // A quick look: the tissues' boundaries on the three middle slices.
  const std::string stem = Sibling(out, "@");
  const std::string prefix = stem.substr(0, stem.rfind('@'));
  const volume::ImageFrame& hf = p.image.frame;
  const volume::Point3 centre =
      hf.IndexToPhysical(0.5 * (hf.size[0] - 1), 0.5 * (hf.size[1] - 1), 0.5 * (hf.size[2] - 1));
  for (const volume::PatientView view :
       {volume::PatientView::kSagittal, volume::PatientView::kCoronal,
        volume::PatientView::kAxial}) {
    const std::string name = absl::StrCat(prefix, "_", volume::PatientViewName(view), ".png");
    if (auto st = volume::WriteOverlayPng(name, p.image, p.tissues, view, centre); !st.ok()) {
      return Fail(st);
    }
  }
  const auto& s = p.image.frame.size;
  std::printf(
      "%s (T1-weighted, %d×%d×%d voxels), %s (T2-weighted, the same grid: a second\n"
      "--volume), its tissues %s (BrainWeb labels: 1 CSF, 2 grey, 3 white, 4 fat,\n"
      "5 muscle, 6 skin, 7 skull), its brain mask %s, and slices %s_*.png\n",
      out.c_str(), s[0], s[1], s[2], t2.c_str(), tissues.c_str(), brain.c_str(), prefix.c_str());
  std::printf("Seed points (LPS mm, the default --seed_space):\n");
  const auto seed = [](const char* what, const volume::Point3& c) {
    std::printf("  %-14s --seed %.1f,%.1f,%.1f,R,LABEL\n", what, c[0], c[1], c[2]);
  };
  seed("brain centre", p.brain_center);
  seed("white matter", p.white_matter);
  seed("grey matter", p.grey_matter);
  seed("ventricle", p.ventricle);
  seed("CSF", p.csf);
  for (const volume::Point3& q : p.skull) seed("skull", q);  // Background clicks (label 0).
  return PhantomDicom(out, p.image, "ddm phantom head T1");
}

int Phantom(const std::vector<char*>& args) {
  const std::string kind = args.size() > 2 ? args[2] : "";
  const std::string out = absl::GetFlag(FLAGS_out);
  if (kind != "sphere" && kind != "balls" && kind != "tori" && kind != "multi" && kind != "head") {
    return Usage("phantom: expected sphere, balls, tori, multi or head");
  }
  if (out.empty()) return Usage("phantom needs --out FILE.nii.gz");
  if (kind == "head") return HeadPhantom(out);
  volume::PhantomOptions o;
  const int n = absl::GetFlag(FLAGS_size);
  if (n < 8 || n > 1024) return Usage("--size must be in [8, 1024]");
  o.frame.size = {n, n, n};
  o.noise_sigma = absl::GetFlag(FLAGS_noise);
  const auto spacing = absl::GetFlag(FLAGS_spacing);
  if (!spacing.empty()) {
    auto v = Numbers(spacing, "spacing");
    if (!v.ok()) return Fail(v.status());
    if (v->size() != 3) return Usage("--spacing: expected sx,sy,sz");
    o.frame.spacing = {(*v)[0], (*v)[1], (*v)[2]};
  }
  const volume::Phantom p = kind == "sphere"  ? volume::SpherePhantom(o)
                            : kind == "balls" ? volume::TwoBallsPhantom(o)
                            : kind == "tori"  ? volume::LinkedToriPhantom(o)
                                              : volume::MultiMaterialPhantom(o);
  const std::string truth = Sibling(out, "_truth");
  if (truth.empty()) return Usage("phantom --out must end in .nii.gz, .nii, .nrrd or .mha");
  if (auto st = volume::WriteVolume(out, p.image); !st.ok()) return Fail(st);
  if (auto st = volume::WriteLabelImage(truth, p.truth); !st.ok()) return Fail(st);
  std::printf("%s (%d³ voxels) and its ground truth %s\n", out.c_str(), n, truth.c_str());
  if (kind == "balls") {
    // Where the balls are (LPS mm): one to seed, the other to add while it runs.
    const auto box = p.image.frame.PhysicalBounds();
    const double r =
        0.15 * std::min({box[1][0] - box[0][0], box[1][1] - box[0][1], box[1][2] - box[0][2]});
    for (const double f : {0.3, 0.7}) {
      std::printf("  ball at --seed %.1f,%.1f,%.1f,%.1f (LPS mm, radius %.1f)\n",
                  box[0][0] + f * (box[1][0] - box[0][0]), 0.5 * (box[0][1] + box[1][1]),
                  0.5 * (box[0][2] + box[1][2]), 0.4 * r, r);
    }
  }
  return PhantomDicom(out, p.image, "ddm phantom " + kind);
}

}  // namespace
}  // namespace ddm::client

int main(int argc, char** argv) {
  ddm::client::Interrupts::Get().Install();
  auto parsed = ddm::client::ParseCommandLine(argc, argv);
  if (!parsed.ok()) return ddm::client::Usage(std::string(parsed.status().message()));
  ddm::client::g_command_line = *std::move(parsed);
  const ddm::client::CommandLine& cl = ddm::client::g_command_line;
  if (cl.version) {
    std::fputs(ddm::client::VersionText().c_str(), stdout);
    return 0;
  }
  if (cl.help) {
    auto help = ddm::client::HelpText(cl.command);
    if (!help.ok()) return ddm::client::Usage(std::string(help.status().message()));
    std::fputs(help->c_str(), stdout);
    return 0;
  }
  // The commands' own words after the command (ParseCommandLine took the flags out).
  std::vector<char*> args = {argv[0], const_cast<char*>(cl.command.c_str())};
  for (const std::string& a : cl.args) args.push_back(const_cast<char*>(a.c_str()));
  const std::string& command = cl.command;
  if (command == "segment") return ddm::client::Segment();
  if (command == "watch") return ddm::client::WatchOrResult(args, true);
  if (command == "result") return ddm::client::WatchOrResult(args, false);
  if (command == "sessions") return ddm::client::Sessions(args);
  if (command == "edit") return ddm::client::EditCommand(args);
  if (command == "view") return ddm::client::View(args);
  if (command == "pause" || command == "resume" || command == "step" || command == "rewind") {
    return ddm::client::ControlCommand(args);
  }
  if (command == "volumes") return ddm::client::Volumes(args);
  if (command == "health") return ddm::client::Health();
  if (command == "phantom") return ddm::client::Phantom(args);
  return ddm::client::Usage(absl::StrCat("unknown command ", command));
}

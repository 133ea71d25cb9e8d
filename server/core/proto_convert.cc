// Conversions between protos and engine types, with request validation.
#include "proto_convert.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "ddm/engine/mesh_decimation.h"
#include "ddm/engine/status_macros.h"
#include "ddm/wire/text.h"
#include "echo.h"

namespace ddm::server {
namespace {

using absl::InvalidArgumentError;
using absl::StrCat;

engine::Vec3 FromProto(const ddm::v1::Vec3& v) { return {v.x(), v.y(), v.z()}; }

bool Finite(const ddm::v1::Vec3& v) {
  return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z());
}

absl::Status CheckFinite(double v, const std::string& field) {
  if (!std::isfinite(v)) return InvalidArgumentError(StrCat(field, " must be finite"));
  return absl::OkStatus();
}

absl::Status ForcesFromProto(const ddm::v1::ForceParameters& p, engine::ImageForceOptions* o) {
  const std::string f = "parameters.forces.";
  if (p.has_region_weight()) o->region_weight = p.region_weight();
  if (p.has_region_saturation()) o->region_saturation = p.region_saturation();
  if (p.has_region_sigma()) o->region_sigma = p.region_sigma();
  if (p.has_curvature_weight()) o->curvature_weight = p.curvature_weight();
  if (p.has_edge_weight()) o->edge_weight = p.edge_weight();
  if (p.has_edge_sigma()) o->edge_sigma = p.edge_sigma();
  if (p.has_edge_contrast()) o->edge_contrast = p.edge_contrast();
  const std::pair<double, const char*> values[] = {
      {o->region_weight, "region_weight"}, {o->region_saturation, "region_saturation"},
      {o->region_sigma, "region_sigma"},   {o->curvature_weight, "curvature_weight"},
      {o->edge_weight, "edge_weight"},     {o->edge_sigma, "edge_sigma"},
      {o->edge_contrast, "edge_contrast"}};
  for (const auto& [v, name] : values) {
    if (auto s = CheckFinite(v, f + name); !s.ok()) return s;
  }
  if (o->region_saturation < 0) {
    return InvalidArgumentError(f + "region_saturation must be >= 0 (0: by the model kind)");
  }
  if (o->region_sigma < 0) return InvalidArgumentError(f + "region_sigma must be >= 0");
  if (o->edge_sigma <= 0) return InvalidArgumentError(f + "edge_sigma must be > 0");
  if (o->edge_contrast < 0) return InvalidArgumentError(f + "edge_contrast must be >= 0");
  for (int i = 0; i < p.balloon_size(); ++i) {
    const auto& b = p.balloon(i);
    if (b.label() < 0 || b.label() > engine::kMaxLabel) {
      return InvalidArgumentError(
          StrCat(f, "balloon[", i, "].label must be in 0..", engine::kMaxLabel));
    }
    if (!std::isfinite(b.speed())) {
      return InvalidArgumentError(StrCat(f, "balloon[", i, "].speed must be finite"));
    }
    o->balloon.push_back({b.label(), b.speed()});
  }
  for (int i = 0; i < p.intensity_models_size(); ++i) {
    const auto& m = p.intensity_models(i);
    if (m.label() < 0 || m.label() > engine::kMaxLabel) {
      return InvalidArgumentError(
          StrCat(f, "intensity_models[", i, "].label must be in 0..", engine::kMaxLabel));
    }
    if (!std::isfinite(m.mean())) {
      return InvalidArgumentError(StrCat(f, "intensity_models[", i, "].mean must be finite"));
    }
    if (!std::isfinite(m.sigma()) || m.sigma() <= 0) {
      return InvalidArgumentError(StrCat(f, "intensity_models[", i, "].sigma must be > 0"));
    }
    engine::IntensityModel model;
    model.label = m.label();
    model.mean = m.mean();
    model.sigma = m.sigma();
    model.channel = m.channel();
    o->intensity_models.push_back(std::move(model));
  }
  switch (p.intensity_model()) {
    case ddm::v1::INTENSITY_MODEL_KIND_UNSPECIFIED:  // The engine's default.
      break;
    case ddm::v1::INTENSITY_MODEL_KIND_MIXTURE:
      o->intensity_model = engine::IntensityModelKind::kMixture;
      break;
    case ddm::v1::INTENSITY_MODEL_KIND_AUTO:
      o->intensity_model = engine::IntensityModelKind::kAuto;
      break;
    case ddm::v1::INTENSITY_MODEL_KIND_PARZEN:
      o->intensity_model = engine::IntensityModelKind::kParzen;
      break;
    case ddm::v1::INTENSITY_MODEL_KIND_GAUSSIAN:
      o->intensity_model = engine::IntensityModelKind::kGaussian;
      break;
    default:
      return InvalidArgumentError(
          StrCat(f, "intensity_model: unknown kind ", static_cast<int>(p.intensity_model())));
  }
  return absl::OkStatus();
}

absl::Status ConvergenceFromProto(const ddm::v1::ConvergenceParameters& p,
                                  const ServerLimits& limits, engine::ConvergenceOptions* c) {
  const std::string f = "parameters.convergence.";
  if (p.has_window()) c->window = p.window();
  if (p.has_displacement_tolerance()) c->displacement_tolerance = p.displacement_tolerance();
  if (p.has_volume_tolerance()) c->volume_tolerance = p.volume_tolerance();
  if (p.has_coarse_displacement_tolerance()) {
    c->coarse_displacement_tolerance = p.coarse_displacement_tolerance();
  }
  if (p.has_coarse_volume_tolerance()) c->coarse_volume_tolerance = p.coarse_volume_tolerance();
  if (p.has_outlier_fraction()) c->outlier_fraction = p.outlier_fraction();
  if (p.has_check_every()) c->check_every = p.check_every();
  if (p.has_coarse_window()) c->coarse_window = p.coarse_window();
  if (c->window < 1 || c->window > 64) return InvalidArgumentError(f + "window must be in [1, 64]");
  if (c->check_every < 1) return InvalidArgumentError(f + "check_every must be >= 1");
  if (c->coarse_window < 0 || c->coarse_window > 64) {
    return InvalidArgumentError(f + "coarse_window must be in [0, 64] (0: window)");
  }
  if (!(c->outlier_fraction >= 0 && c->outlier_fraction < 1)) {
    return InvalidArgumentError(f + "outlier_fraction must be in [0, 1)");
  }
  const std::pair<double, const char*> tolerances[] = {
      {c->displacement_tolerance, "displacement_tolerance"},
      {c->volume_tolerance, "volume_tolerance"},
      {c->coarse_displacement_tolerance, "coarse_displacement_tolerance"},
      {c->coarse_volume_tolerance, "coarse_volume_tolerance"}};
  for (const auto& [v, name] : tolerances) {
    if (!std::isfinite(v) || v < 0) return InvalidArgumentError(StrCat(f, name, " must be >= 0"));
  }
  // Caps: unset takes the smaller of the engine default and the server limit.
  if (p.has_max_iterations()) {
    if (p.max_iterations() < 1) return InvalidArgumentError(f + "max_iterations must be >= 1");
    if (p.max_iterations() > limits.max_iterations) {
      return absl::ResourceExhaustedError(StrCat(f, "max_iterations (", p.max_iterations(),
                                                 ") exceeds the server's limit (",
                                                 limits.max_iterations, ")"));
    }
    c->max_iterations = p.max_iterations();
  } else {
    c->max_iterations = std::min(c->max_iterations, limits.max_iterations);
  }
  if (p.has_max_vertices()) {
    if (p.max_vertices() < 1) return InvalidArgumentError(f + "max_vertices must be >= 1");
    if (p.max_vertices() > limits.max_vertices) {
      return absl::ResourceExhaustedError(StrCat(f, "max_vertices (", p.max_vertices(),
                                                 ") exceeds the server's limit (",
                                                 limits.max_vertices, ")"));
    }
    c->max_vertices = p.max_vertices();
  } else {
    c->max_vertices = std::min(c->max_vertices, limits.max_vertices);
  }
  if (p.has_max_seconds()) {
    if (!(p.max_seconds() > 0)) return InvalidArgumentError(f + "max_seconds must be > 0");
    if (p.max_seconds() > limits.max_session_seconds) {
      return absl::ResourceExhaustedError(StrCat(f, "max_seconds (", p.max_seconds(),
                                                 ") exceeds the server's limit (",
                                                 limits.max_session_seconds, ")"));
    }
    c->max_seconds = p.max_seconds();
  } else {
    c->max_seconds = std::min(c->max_seconds, limits.max_session_seconds);
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<SessionSpec> SpecFromRequest(const ddm::v1::CreateSessionRequest& request,
                                            const ServerLimits& limits) {
  SessionSpec spec;
  spec.request = request;
  if (!wire::IsDisplaySafe(request.name())) {
    return InvalidArgumentError(
        "name: control characters or bidirectional overrides are not allowed (UTF-8 only)");
  }
  if (request.name().size() > kMaxNameBytes) {
    return InvalidArgumentError(
        StrCat("name: ", request.name().size(), " bytes, at most ", kMaxNameBytes));
  }
  if (request.seeds_size() > kMaxSeeds) {
    return InvalidArgumentError(
        StrCat("seeds: ", request.seeds_size(), " seeds, at most ", kMaxSeeds));
  }
  if (request.label_descriptions_size() > kMaxLabelDescriptions) {
    return InvalidArgumentError(StrCat("label_descriptions: ", request.label_descriptions_size(),
                                       " entries, at most ", kMaxLabelDescriptions));
  }
  for (int i = 0; i < request.label_descriptions_size(); ++i) {
    const ddm::v1::LabelDescription& d = request.label_descriptions(i);
    const std::string at = StrCat("label_descriptions[", i, "]");
    if (d.label() < 0 || d.label() > engine::kMaxLabel) {
      return InvalidArgumentError(
          StrCat(at, ".label must be in 0..", engine::kMaxLabel, " (got ", d.label(), ")"));
    }
    for (int j = 0; j < i; ++j) {
      if (request.label_descriptions(j).label() == d.label()) {
        return InvalidArgumentError(
            StrCat(at, ".label ", d.label(), " repeats label_descriptions[", j, "]"));
      }
    }
    if (d.name().empty() || d.name().size() > kMaxNameBytes) {
      return InvalidArgumentError(
          StrCat(at, ".name must be 1 to ", kMaxNameBytes, " bytes (got ", d.name().size(), ")"));
    }
    if (!wire::IsDisplaySafe(d.name())) {
      return InvalidArgumentError(
          StrCat(at, ".name must be UTF-8 without control characters or bidirectional overrides"));
    }
    if (d.has_rgb() && d.rgb() > 0xFFFFFFu) {
      return InvalidArgumentError(StrCat(at, ".rgb must be at most 0xFFFFFF (got ", d.rgb(), ")"));
    }
  }
  const auto& params = request.parameters();
  struct Listed {
    const char* field;
    int entries;
    int most;
  };
  for (const Listed& l :
       {Listed{"parameters.sizing_regions", params.sizing_regions_size(), kMaxListedParameters},
        Listed{"parameters.forces.intensity_models", params.forces().intensity_models_size(),
               kMaxListedParameters},
        Listed{"parameters.forces.balloon", params.forces().balloon_size(), kMaxListedParameters},
        Listed{"parameters.coarse_levels", params.coarse_levels_size(), kMaxCoarseLevels}}) {
    if (l.entries > l.most) {
      return InvalidArgumentError(StrCat(l.field, ": ", l.entries, " entries, at most ", l.most));
    }
  }
  spec.name = request.name();
  spec.volume_id = request.volume_id();
  spec.labels_volume_id = request.initial_labels_volume_id();
  spec.examples_volume_id = request.examples_volume_id();
  if (spec.volume_id.empty()) return InvalidArgumentError("volume_id is required");
  if (request.channel_volume_ids_size() > engine::kMaxChannels - 1) {
    return InvalidArgumentError(StrCat("channel_volume_ids: ", request.channel_volume_ids_size(),
                                       " further channels, at most ", engine::kMaxChannels - 1,
                                       " (", engine::kMaxChannels, " channels in all)"));
  }
  for (int i = 0; i < request.channel_volume_ids_size(); ++i) {
    if (request.channel_volume_ids(i).empty()) {
      return InvalidArgumentError(StrCat("channel_volume_ids[", i, "] is empty"));
    }
    // A repeated volume adds nothing but its cost (each channel is loaded and filtered).
    if (request.channel_volume_ids(i) == request.volume_id()) {
      return InvalidArgumentError(StrCat("channel_volume_ids[", i, "] is volume_id itself"));
    }
    for (int j = 0; j < i; ++j) {
      if (request.channel_volume_ids(j) == request.channel_volume_ids(i)) {
        return InvalidArgumentError(
            StrCat("channel_volume_ids[", i, "] repeats channel_volume_ids[", j, "]"));
      }
    }
    spec.channel_volume_ids.push_back(request.channel_volume_ids(i));
  }
  for (int i = 0; i < request.seeds_size(); ++i) {
    const auto& s = request.seeds(i);
    if (!s.has_center() || !Finite(s.center())) {
      return InvalidArgumentError(StrCat("seeds[", i, "].center must be set and finite"));
    }
    if (!std::isfinite(s.radius()) || s.radius() <= 0) {
      return InvalidArgumentError(
          StrCat("seeds[", i, "].radius must be > 0 mm (got ", s.radius(), ")"));
    }
    if (s.label() < 0 || s.label() > engine::kMaxLabel) {
      return InvalidArgumentError(StrCat("seeds[", i, "].label must be in 0..", engine::kMaxLabel,
                                         " (got ", s.label(), "; 0: a background example)"));
    }
    spec.seeds.push_back({FromProto(s.center()), s.radius(), s.label()});
  }
  if (request.example_balls_size() > kMaxSeeds) {
    return InvalidArgumentError(
        StrCat("example_balls: ", request.example_balls_size(), " balls, at most ", kMaxSeeds));
  }
  for (int i = 0; i < request.example_balls_size(); ++i) {
    const auto& s = request.example_balls(i);
    if (!s.has_center() || !Finite(s.center())) {
      return InvalidArgumentError(StrCat("example_balls[", i, "].center must be set and finite"));
    }
    if (!std::isfinite(s.radius()) || s.radius() <= 0) {
      return InvalidArgumentError(
          StrCat("example_balls[", i, "].radius must be > 0 mm (got ", s.radius(), ")"));
    }
    if (s.label() < 0 || s.label() > engine::kMaxLabel) {
      return InvalidArgumentError(StrCat("example_balls[", i, "].label must be in 0..",
                                         engine::kMaxLabel, " (got ", s.label(), ")"));
    }
    spec.example_balls.push_back({FromProto(s.center()), s.radius(), s.label()});
  }
  const bool material = std::any_of(spec.seeds.begin(), spec.seeds.end(),
                                    [](const engine::SphereSeed& s) { return s.label > 0; });
  if (!material && spec.labels_volume_id.empty()) {
    return InvalidArgumentError(
        "seeds: give at least one seed of a material (label >= 1) or initial_labels_volume_id "
        "(label-0 seeds only train the background)");
  }
  const ddm::v1::SegmentationParameters& p = request.parameters();
  engine::SegmentationOptions& o = spec.options;
  if (auto s = ForcesFromProto(p.forces(), &o.forces); !s.ok()) return s;
  for (int i = 0; i < p.forces().intensity_models_size(); ++i) {
    const int32_t c = p.forces().intensity_models(i).channel();
    if (c < 0 || c > request.channel_volume_ids_size()) {
      return InvalidArgumentError(StrCat("parameters.forces.intensity_models[", i,
                                         "].channel must be in 0..",
                                         request.channel_volume_ids_size(), " (got ", c,
                                         "; 0: volume_id, i: channel_volume_ids[i - 1])"));
    }
  }
  if (p.has_edge_length()) o.edge_length = p.edge_length();
  if (!std::isfinite(o.edge_length) || o.edge_length < 0) {
    return InvalidArgumentError("parameters.edge_length must be >= 0 mm");
  }
  for (int i = 0; i < p.coarse_levels_size(); ++i) {
    if (!std::isfinite(p.coarse_levels(i)) || p.coarse_levels(i) <= 0) {
      return InvalidArgumentError(StrCat("parameters.coarse_levels[", i, "] must be > 0 mm"));
    }
    o.coarse_levels.push_back(p.coarse_levels(i));
  }
  if (p.has_automatic_levels()) o.automatic_levels = p.automatic_levels();
  if (p.has_grow_seeds()) o.grow_seeds = p.grow_seeds();
  // A smoothing the client chose is not capped by the seeds.
  if (p.forces().has_region_sigma()) o.region_sigma_per_seed_radius = 0;
  for (int i = 0; i < p.sizing_regions_size(); ++i) {
    const auto& r = p.sizing_regions(i);
    const std::string f = StrCat("parameters.sizing_regions[", i, "]");
    engine::SizingRegion region;
    if (r.has_box()) {
      region.kind = engine::SizingRegion::Kind::kBox;
      if (!Finite(r.box().lo()) || !Finite(r.box().hi())) {
        return InvalidArgumentError(f + ".box must be finite");
      }
      region.box = {FromProto(r.box().lo()), FromProto(r.box().hi())};
    } else if (r.has_half_space()) {
      region.kind = engine::SizingRegion::Kind::kHalfSpace;
      const engine::Vec3 n = FromProto(r.half_space().normal());
      const double len = engine::Norm(n);
      if (!Finite(r.half_space().normal()) || !(len > 0)) {
        return InvalidArgumentError(f + ".half_space.normal must be finite and non-zero");
      }
      region.normal = n * (1 / len);
      region.offset = r.half_space().offset();
      if (auto s = CheckFinite(region.offset, f + ".half_space.offset"); !s.ok()) return s;
    } else {
      return InvalidArgumentError(f + ": set box or half_space");
    }
    region.edge_length = r.edge_length();
    if (!std::isfinite(region.edge_length) || region.edge_length <= 0) {
      return InvalidArgumentError(f + ".edge_length must be > 0 mm");
    }
    o.sizing_regions.push_back(region);
  }
  if (p.has_adaptive()) {
    const auto& a = p.adaptive();
    o.adaptive.enabled = true;
    o.adaptive.min_edge = a.min_edge();
    o.adaptive.max_edge = a.max_edge();
    if (a.accuracy() != 0) o.adaptive.accuracy = a.accuracy();
    if (!(a.min_edge() > 0) || !(a.max_edge() >= a.min_edge()) || !std::isfinite(a.max_edge())) {
      return InvalidArgumentError("parameters.adaptive: need 0 < min_edge <= max_edge (mm)");
    }
    if (!std::isfinite(o.adaptive.accuracy) || o.adaptive.accuracy <= 0) {
      return InvalidArgumentError("parameters.adaptive.accuracy must be > 0");
    }
  }
  if (p.has_step()) o.step = p.step();
  if (!std::isfinite(o.step) || o.step <= 0 || o.step > 2) {
    return InvalidArgumentError(StrCat("parameters.step must be in (0, 2] (got ", o.step, ")"));
  }
  if (p.has_coarse_step()) o.coarse_step = p.coarse_step();
  if (!std::isfinite(o.coarse_step) || o.coarse_step < 0 || o.coarse_step > 2) {
    return InvalidArgumentError("parameters.coarse_step must be in [0, 2]");
  }
  if (p.has_reestimate_every()) o.reestimate_every = p.reestimate_every();
  if (o.reestimate_every < 0) {
    return InvalidArgumentError("parameters.reestimate_every must be >= 0");
  }
  if (auto s = ConvergenceFromProto(p.convergence(), limits, &o.convergence); !s.ok()) return s;
  return spec;
}

ddm::v1::StopReason StopReasonToProto(engine::StopReason r) {
  switch (r) {
    case engine::StopReason::kRunning:
      return ddm::v1::STOP_REASON_RUNNING;
    case engine::StopReason::kConverged:
      return ddm::v1::STOP_REASON_CONVERGED;
    case engine::StopReason::kMaxIterations:
      return ddm::v1::STOP_REASON_MAX_ITERATIONS;
    case engine::StopReason::kMaxVertices:
      return ddm::v1::STOP_REASON_MAX_VERTICES;
    case engine::StopReason::kMaxTime:
      return ddm::v1::STOP_REASON_MAX_TIME;
  }
  return ddm::v1::STOP_REASON_UNSPECIFIED;
}

engine::StopReason StopReasonFromProto(ddm::v1::StopReason r) {
  switch (r) {
    case ddm::v1::STOP_REASON_CONVERGED:
      return engine::StopReason::kConverged;
    case ddm::v1::STOP_REASON_MAX_ITERATIONS:
      return engine::StopReason::kMaxIterations;
    case ddm::v1::STOP_REASON_MAX_VERTICES:
      return engine::StopReason::kMaxVertices;
    case ddm::v1::STOP_REASON_MAX_TIME:
      return engine::StopReason::kMaxTime;
    default:
      return engine::StopReason::kRunning;
  }
}

void LabelStatsToProto(const engine::LabelStats& s, bool topology, ddm::v1::LabelStats* out) {
  out->set_label(s.label);
  out->set_volume(s.volume);
  out->set_area(s.area);
  out->set_boundary_facets(s.boundary_facets);
  if (!topology) return;
  out->set_components(s.components);
  out->set_euler_characteristic(s.euler_characteristic);
  out->set_non_manifold_edges(s.non_manifold_edges);
  out->set_non_manifold_vertices(s.non_manifold_vertices);
}

engine::LabelStats LabelStatsFromProto(const ddm::v1::LabelStats& s) {
  engine::LabelStats out;
  out.label = s.label();
  out.volume = s.volume();
  out.area = s.area();
  out.components = s.components();
  out.euler_characteristic = s.euler_characteristic();
  out.boundary_facets = s.boundary_facets();
  out.non_manifold_edges = s.non_manifold_edges();
  out.non_manifold_vertices = s.non_manifold_vertices();
  return out;
}

void SnapshotToProto(const engine::Snapshot& s, const ddm::v1::SnapshotOptions& options,
                     ddm::v1::Snapshot* out) {
  out->set_iteration(s.iteration);
  out->set_time(s.time);
  out->set_num_vertices(s.num_vertices);
  out->set_num_cells(s.num_cells);
  for (const engine::LabelStats& l : s.labels) {
    LabelStatsToProto(l, s.has_topology, out->add_labels());
  }
  ddm::v1::StepTimings* t = out->mutable_timings();
  t->set_velocity(s.timings.velocity);
  t->set_advect(s.timings.advect);
  t->set_resample(s.timings.resample);
  t->set_omega(s.timings.omega);
  t->set_delaunay(s.timings.delaunay);
  t->set_labelling(s.timings.labelling);
  t->set_cleanup(s.timings.cleanup);
  t->set_interface(s.timings.interface);
  t->set_total(s.timings.total);
  if (options.stats_only()) return;
  engine::InterfaceMesh decimated;
  const engine::InterfaceMesh* m = &s.mesh;
  if (options.decimation_cell() > 0 && std::isfinite(options.decimation_cell())) {
    decimated = engine::DecimateByClustering(s.mesh, options.decimation_cell());
    m = &decimated;
    out->set_decimated(true);
  }
  ddm::v1::Mesh* mesh = out->mutable_mesh();
  mesh->mutable_ids()->Reserve(static_cast<int>(m->num_vertices()));
  mesh->mutable_positions()->Reserve(static_cast<int>(3 * m->num_vertices()));
  for (size_t i = 0; i < m->num_vertices(); ++i) {
    mesh->add_ids(m->ids[i]);
    mesh->add_positions(static_cast<float>(m->positions[i].x));
    mesh->add_positions(static_cast<float>(m->positions[i].y));
    mesh->add_positions(static_cast<float>(m->positions[i].z));
  }
  mesh->mutable_triangles()->Reserve(static_cast<int>(3 * m->num_triangles()));
  mesh->mutable_triangle_labels()->Reserve(static_cast<int>(2 * m->num_triangles()));
  for (size_t i = 0; i < m->num_triangles(); ++i) {
    for (const uint32_t v : m->triangles[i]) mesh->add_triangles(v);
    mesh->add_triangle_labels(m->triangle_labels[i][0]);
    mesh->add_triangle_labels(m->triangle_labels[i][1]);
  }
}

void SnapshotEntryToProto(const SnapshotEntry& e, const std::string& session_id,
                          const std::string& replica_id, const ddm::v1::SnapshotOptions& options,
                          int64_t skipped, ddm::v1::Snapshot* out) {
  out->Clear();
  if (e.snapshot) SnapshotToProto(*e.snapshot, options, out);
  out->set_session_id(session_id);
  out->set_replica_id(replica_id);
  out->set_state(e.state);
  out->set_stop_reason(e.stop_reason);
  out->set_final(e.final);
  out->set_level(e.level);
  out->set_level_edge_length(e.level_edge_length);
  out->set_elapsed_seconds(e.elapsed_seconds);
  out->set_skipped(skipped);
  out->set_revision(e.revision);
  ddm::v1::ConvergenceProgress* c = out->mutable_convergence();
  c->set_levels(e.levels);
  c->set_window_iterations(e.convergence.window_iterations);
  c->set_window(e.convergence.window);
  c->set_measured(e.convergence.measured);
  // Infinite ratios (a label appeared or vanished in the window) travel as a large number.
  c->set_displacement_ratio(std::min(e.convergence.displacement_ratio, 1e9));
  c->set_volume_ratio(std::min(e.convergence.volume_ratio, 1e9));
}

void SegmentationStateToProto(const engine::SegmentationState& s,
                              ddm::storage::v1::SegmentationState* out) {
  const engine::ModelState& m = s.model;
  out->mutable_ids()->Add(m.ids.begin(), m.ids.end());
  out->mutable_positions()->Reserve(static_cast<int>(3 * m.positions.size()));
  for (const engine::Vec3& p : m.positions) {
    out->add_positions(p.x);
    out->add_positions(p.y);
    out->add_positions(p.z);
  }
  out->mutable_attributes()->Add(m.attributes.begin(), m.attributes.end());
  out->mutable_cells()->Reserve(static_cast<int>(4 * m.cells.size()));
  for (const auto& c : m.cells) {
    for (const uint32_t v : c) out->add_cells(v);
  }
  out->mutable_cell_labels()->Add(m.cell_labels.begin(), m.cell_labels.end());
  out->set_next_id(m.next_id);
  out->set_iteration(m.iteration);
  out->set_time(m.time);
  out->set_level(s.level);
  out->mutable_levels()->Add(s.levels.begin(), s.levels.end());
  for (const engine::WindowSegment& w : s.window) {
    ddm::storage::v1::WindowSegment* pw = out->add_window();
    pw->set_iterations(w.iterations);
    pw->mutable_moved_ids()->Reserve(static_cast<int>(w.moved.size()));
    pw->mutable_moved()->Reserve(static_cast<int>(3 * w.moved.size()));
    for (const auto& [id, d] : w.moved) {
      pw->add_moved_ids(id);
      pw->add_moved(d.x);
      pw->add_moved(d.y);
      pw->add_moved(d.z);
    }
    for (const engine::LabelStats& l : w.start) {
      LabelStatsToProto(l, /*topology=*/false, pw->add_start());  // Volumes only.
    }
  }
  for (const engine::IntensityModel& im : s.models) {
    ddm::v1::IntensityModel* p = out->add_models();
    p->set_label(im.label);
    p->set_channel(im.channel);
    p->set_mean(im.mean);
    p->set_sigma(im.sigma);
    ddm::storage::v1::IntensityDensity* d = out->add_densities();
    if (im.energy.empty()) continue;
    d->set_lo(im.lo);
    d->set_hi(im.hi);
    d->mutable_energy()->Add(im.energy.begin(), im.energy.end());
  }
  out->set_stop(StopReasonToProto(s.stop));
  out->set_seconds(s.seconds);
  if (s.level_start) {
    engine::SegmentationState start;
    start.model = s.level_start->model;
    start.models = s.level_start->models;
    SegmentationStateToProto(start, out->mutable_level_start());
    out->mutable_level_start_materials()->Add(s.level_start->materials.begin(),
                                              s.level_start->materials.end());
  }
}

absl::StatusOr<engine::SegmentationState> SegmentationStateFromProto(
    const ddm::storage::v1::SegmentationState& p) {
  engine::SegmentationState s;
  engine::ModelState& m = s.model;
  if (p.positions_size() != 3 * p.ids_size() || p.cells_size() != 4 * p.cell_labels_size() ||
      p.moved_size() != 3 * p.moved_ids_size()) {
    return absl::DataLossError("checkpoint: array sizes do not match");
  }
  m.ids.assign(p.ids().begin(), p.ids().end());
  m.positions.resize(p.ids_size());
  for (int i = 0; i < p.ids_size(); ++i) {
    m.positions[i] = {p.positions(3 * i), p.positions(3 * i + 1), p.positions(3 * i + 2)};
  }
  m.attributes.assign(p.attributes().begin(), p.attributes().end());
  m.cells.resize(p.cell_labels_size());
  for (int c = 0; c < p.cell_labels_size(); ++c) {
    for (int k = 0; k < 4; ++k) m.cells[c][k] = p.cells(4 * c + k);
  }
  m.cell_labels.assign(p.cell_labels().begin(), p.cell_labels().end());
  m.next_id = p.next_id();
  m.iteration = p.iteration();
  m.time = p.time();
  s.level = p.level();
  s.levels.assign(p.levels().begin(), p.levels().end());
  s.in_window = p.in_window();
  for (int i = 0; i < p.moved_ids_size(); ++i) {
    s.moved.push_back({p.moved_ids(i), {p.moved(3 * i), p.moved(3 * i + 1), p.moved(3 * i + 2)}});
  }
  for (const auto& l : p.window_start()) s.window_start.push_back(LabelStatsFromProto(l));
  for (const ddm::storage::v1::WindowSegment& pw : p.window()) {
    if (pw.moved_size() != 3 * pw.moved_ids_size()) {
      return absl::DataLossError("checkpoint: a window segment's array sizes do not match");
    }
    engine::WindowSegment& w = s.window.emplace_back();
    w.iterations = pw.iterations();
    w.moved.reserve(pw.moved_ids_size());
    for (int i = 0; i < pw.moved_ids_size(); ++i) {
      const engine::Vec3 d = {pw.moved(3 * i), pw.moved(3 * i + 1), pw.moved(3 * i + 2)};
      if (!std::isfinite(d.x) || !std::isfinite(d.y) || !std::isfinite(d.z)) {
        return absl::DataLossError("checkpoint: a window segment's sum is not finite");
      }
      w.moved.push_back({pw.moved_ids(i), d});
    }
    for (const auto& l : pw.start()) w.start.push_back(LabelStatsFromProto(l));
  }
  if (p.densities_size() != 0 && p.densities_size() != p.models_size()) {
    return absl::DataLossError("checkpoint: densities do not match the models");
  }
  for (int i = 0; i < p.models_size(); ++i) {
    const auto& im = p.models(i);
    engine::IntensityModel model;
    model.label = im.label();
    model.channel = im.channel();
    model.mean = im.mean();
    model.sigma = im.sigma();
    if (!std::isfinite(model.mean) || !(model.sigma > 0) || !std::isfinite(model.sigma)) {
      return absl::DataLossError(absl::StrCat("checkpoint: models[", i, "] is not a model"));
    }
    if (i < p.densities_size() && p.densities(i).energy_size() > 0) {
      const auto& d = p.densities(i);
      model.lo = d.lo();
      model.hi = d.hi();
      model.energy.assign(d.energy().begin(), d.energy().end());
      bool finite = std::isfinite(model.lo) && std::isfinite(model.hi) && model.lo < model.hi &&
                    d.energy_size() >= 2 && d.energy_size() <= 65536;
      for (const float e : model.energy) finite = finite && std::isfinite(e);
      if (!finite) {
        return absl::DataLossError(absl::StrCat("checkpoint: densities[", i, "] is not a density"));
      }
    }
    s.models.push_back(std::move(model));
  }
  s.stop = StopReasonFromProto(p.stop());
  s.seconds = p.seconds();
  if (p.has_level_start()) {
    if (p.level_start().has_level_start()) {
      return absl::DataLossError("checkpoint: level_start is nested");
    }
    DDM_ASSIGN_OR_RETURN(engine::SegmentationState start,
                         SegmentationStateFromProto(p.level_start()));
    engine::LevelStart ls;
    ls.model = std::move(start.model);
    ls.models = std::move(start.models);
    for (const int32_t m : p.level_start_materials()) {
      if (m <= 0 || m > engine::kMaxLabel || (!ls.materials.empty() && m <= ls.materials.back())) {
        return absl::DataLossError("checkpoint: level_start_materials are not ascending materials");
      }
      ls.materials.push_back(m);
    }
    s.level_start = std::move(ls);
  }
  return s;
}

}  // namespace ddm::server

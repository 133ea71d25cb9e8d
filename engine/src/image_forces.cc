// Region competition, edge attraction, balloon and curvature velocities.
#include "ddm/engine/image_forces.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <set>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "ddm/engine/seeds.h"
#include "ddm/engine/status_macros.h"
#include "ddm/engine/velocity_fields.h"
#include "ddm/volume/filters.h"
#include "parallel.h"

namespace ddm::engine {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

bool Finite(double v) { return std::isfinite(v); }

}  // namespace

ImageForces::ImageForces(const volume::Volume& image, const ImageForceOptions& options)
    : image_(image), options_(options) {}

absl::StatusOr<std::unique_ptr<ImageForces>> ImageForces::Create(const volume::Volume& image,
                                                                 const ImageForceOptions& o,
                                                                 const ShouldStop& stop) {
  if (absl::Status s = image.frame.Validate("volume"); !s.ok()) return s;
  if (image.voxels.size() != image.frame.num_voxels()) {
    return absl::InvalidArgumentError("volume: voxel count does not match its size");
  }
  auto check = [](double v, const char* name, bool positive) -> absl::Status {
    if (!Finite(v) || v < 0 || (positive && v == 0)) {
      return absl::InvalidArgumentError(absl::StrCat("forces.", name, " must be finite and ",
                                                     positive ? "> 0" : ">= 0", " (got ", v, ")"));
    }
    return absl::OkStatus();
  };
  for (const auto& [v, name, positive] :
       {std::tuple<double, const char*, bool>{o.region_weight, "region_weight", false},
        {o.curvature_weight, "curvature_weight", false},
        {o.edge_weight, "edge_weight", false},
        {o.region_sigma, "region_sigma", false},
        {o.region_saturation, "region_saturation", false},
        {o.edge_sigma, "edge_sigma", true},
        {o.edge_contrast, "edge_contrast", false}}) {
    if (absl::Status s = check(v, name, positive); !s.ok()) return s;
  }
  for (size_t i = 0; i < o.balloon.size(); ++i) {
    if (o.balloon[i].first < 0 || o.balloon[i].first > kMaxLabel || !Finite(o.balloon[i].second)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "forces.balloon[", i, "]: label must be in 0..", kMaxLabel, " and speed finite"));
    }
  }
  for (size_t i = 0; i < o.intensity_models.size(); ++i) {
    const IntensityModel& m = o.intensity_models[i];
    if (m.label < 0 || m.label > kMaxLabel) {
      return absl::InvalidArgumentError(
          absl::StrCat("forces.intensity_models[", i, "].label must be in 0..", kMaxLabel));
    }
    if (!Finite(m.mean)) {
      return absl::InvalidArgumentError(
          absl::StrCat("forces.intensity_models[", i, "].mean must be finite"));
    }
    if (!Finite(m.sigma) || m.sigma <= 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("forces.intensity_models[", i, "].sigma must be > 0"));
    }
    if (m.channel < 0 || m.channel > static_cast<int64_t>(o.channels.size())) {
      return absl::InvalidArgumentError(
          absl::StrCat("forces.intensity_models[", i, "].channel must be in 0..", o.channels.size(),
                       " (the image and its ", o.channels.size(), " further channels)"));
    }
  }
  if (o.channels.size() > kMaxChannels - 1) {
    return absl::InvalidArgumentError(absl::StrCat("forces.channels: at most ", kMaxChannels - 1,
                                                   " further channels (got ", o.channels.size(),
                                                   ")"));
  }
  for (size_t c = 0; c < o.channels.size(); ++c) {
    const std::string what = absl::StrCat("forces.channels[", c, "]");
    if (!o.channels[c]) return absl::InvalidArgumentError(absl::StrCat(what, " is null"));
    DDM_RETURN_IF_ERROR(o.channels[c]->frame.MatchesGrid(image.frame, what));
    if (o.channels[c]->voxels.size() != image.frame.num_voxels()) {
      return absl::InvalidArgumentError(
          absl::StrCat(what, ": voxel count does not match its size"));
    }
  }
  std::unique_ptr<ImageForces> f(new ImageForces(image, o));
  for (const IntensityModel& m : o.intensity_models) {
    f->models_.push_back(m);
    f->given_.push_back(1);
  }
  f->SortModels();
  f->channels_.resize(1 + o.channels.size());
  for (size_t c = 0; c < f->channels_.size(); ++c) {
    Channel& ch = f->channels_[c];
    ch.image = c == 0 ? &image : o.channels[c - 1].get();
    if (o.region_sigma > 0) {
      absl::StatusOr<volume::Volume> smooth =
          volume::GaussianSmooth(*ch.image, o.region_sigma, stop);
      if (!smooth.ok()) return smooth.status();
      ch.smoothed = std::move(*smooth);
    }
    if (o.intensity_model != IntensityModelKind::kGaussian) {
      ch.noise = NoiseSigma(o.intensity_model == IntensityModelKind::kParzen ? ch.region_image()
                                                                             : *ch.image);
    }
  }
  // Gaussian energies span tens of units across a boundary; a mixture's or a density's
  // log-likelihood ratios are bounded by about ln(1/kMinClassWeight).
  f->saturation_ = o.region_saturation > 0 ? o.region_saturation
                   : o.intensity_model == IntensityModelKind::kGaussian ||
                           o.intensity_model == IntensityModelKind::kAuto
                       ? 8.0
                       : std::log(1.0 / kMinClassWeight);
  f->table_saturation_ = o.region_saturation > 0 ? o.region_saturation
                         : o.intensity_model == IntensityModelKind::kGaussian
                             ? 8.0
                             : std::log(1.0 / kMinClassWeight);
  if (o.edge_weight > 0) {
    // g = 1/(1 + Σ_c (|∇G_σ∗I_c| / K_c)²), accumulated in g_ as the sum, then inverted.
    for (size_t c = 0; c < f->channels_.size(); ++c) {
      absl::StatusOr<volume::Volume> grad =
          volume::GradientMagnitude(*f->channels_[c].image, o.edge_sigma, stop);
      if (!grad.ok()) return grad.status();
      double k = c == 0 ? o.edge_contrast : 0.0;
      if (k == 0) {
        std::vector<float> sorted = grad->voxels;
        std::nth_element(sorted.begin(), sorted.begin() + sorted.size() * 9 / 10, sorted.end());
        k = std::max(1e-12, static_cast<double>(sorted[sorted.size() * 9 / 10]));
      }
      if (c == 0) {
        f->g_ = std::move(*grad);
        for (float& v : f->g_.voxels) v = static_cast<float>((v / k) * (v / k));
      } else {
        for (size_t i = 0; i < grad->voxels.size(); ++i) {
          const double v = grad->voxels[i] / k;
          f->g_.voxels[i] += static_cast<float>(v * v);
        }
      }
    }
    for (float& v : f->g_.voxels) v = static_cast<float>(1.0 / (1.0 + v));
  }
  return f;
}

const IntensityModel* ImageForces::Model(int32_t label, int channel) const {
  for (const IntensityModel& m : models_) {
    if (m.label == label && m.channel == channel) return &m;
  }
  return nullptr;
}

double ImageForces::Balloon(int32_t label) const {
  for (const auto& [l, speed] : options_.balloon) {
    if (l == label) return speed;
  }
  return 0.0;
}

void ImageForces::EstimateModels(const volume::LabelImage& regions,
                                 const std::set<int32_t>& present) {
  const bool mixture = options_.intensity_model == IntensityModelKind::kMixture ||
                       options_.intensity_model == IntensityModelKind::kAuto;
  std::vector<uint8_t> foreign;
  if (num_channels() > 1 && mixture && regions.voxels.size() == regions.frame.num_voxels()) {
    // The channels' tissue classes first (each channel's EstimateChannel fits them once).
    for (int c = 0; c < num_channels(); ++c) {
      if (channels_[c].classes.empty()) EstimateChannel(c, regions, {}, present);
    }
    foreign = ForeignVoxels(regions, present);
  }
  for (int c = 0; c < num_channels(); ++c) EstimateChannel(c, regions, foreign, present);
  SortModels();
}

template <typename Intensity>
uint16_t ImageForces::JointClass(const Intensity& intensity) const {
  // Per channel, the class of the largest weighted likelihood (classes < 8 per channel).
  uint16_t joint = 0;
  for (int c = num_channels() - 1; c >= 0; --c) {
    const auto& classes = channels_[c].classes;
    const double x = intensity(c);
    size_t best = 0;
    double best_ll = -kInf;
    for (size_t q = 0; q < classes.size(); ++q) {
      const double z = (x - classes[q].mean) / classes[q].sigma;
      const double ll = std::log(classes[q].weight / classes[q].sigma) - 0.5 * z * z;
      if (ll > best_ll) {
        best_ll = ll;
        best = q;
      }
    }
    joint = static_cast<uint16_t>(joint * 8 + std::min<size_t>(best, 7));
  }
  return joint;
}

std::vector<uint8_t> ImageForces::ForeignVoxels(const volume::LabelImage& regions,
                                                const std::set<int32_t>& present) const {
  // Each voxel's joint class: per channel, the class of the largest weighted likelihood at its
  // intensity, as one code (classes < 8 per channel).
  const volume::ImageFrame& f = regions.frame;
  const bool same = f.SameGrid(image_.frame);
  std::vector<uint16_t> code(f.num_voxels(), 0);
  std::vector<uint8_t> valid(f.num_voxels(), 0);
  std::map<int32_t, std::map<uint16_t, size_t>> counts;  // Per label: joint classes' voxels.
  for (int k = 0; k < f.size[2]; ++k) {
    for (int j = 0; j < f.size[1]; ++j) {
      for (int i = 0; i < f.size[0]; ++i) {
        const size_t o = f.Offset(i, j, k);
        size_t at = o;
        if (!same) {
          const volume::Point3 c = image_.frame.PhysicalToIndex(f.IndexToPhysical(i, j, k));
          const long a = std::lround(c[0]), b = std::lround(c[1]), d = std::lround(c[2]);
          if (a < 0 || b < 0 || d < 0 || a >= image_.frame.size[0] || b >= image_.frame.size[1] ||
              d >= image_.frame.size[2]) {
            continue;
          }
          at = image_.frame.Offset(static_cast<int>(a), static_cast<int>(b), static_cast<int>(d));
        }
        const uint16_t joint = JointClass([&](int c) { return channels_[c].image->voxels[at]; });
        code[o] = joint;
        valid[o] = 1;
        ++counts[regions.voxels[o]][joint];
      }
    }
  }
  // A material present but hardly sampled (a thin seed): its seeds' voxels (the same voxels on
  // every channel, in the same order) stand for its region.
  for (const auto& [label, x] : channels_[0].seed_samples) {
    if (label <= 0 || present.count(label) == 0) continue;
    size_t have = 0;
    if (const auto it = counts.find(label); it != counts.end()) {
      for (const auto& [joint, n] : it->second) have += n;
    }
    if (have >= kMinRegionSamples) continue;
    bool aligned = true;
    for (int c = 1; c < num_channels(); ++c) {
      const auto it = channels_[c].seed_samples.find(label);
      aligned &= it != channels_[c].seed_samples.end() && it->second.size() == x.size();
    }
    if (!aligned) continue;
    const std::vector<float>* samples[kMaxChannels] = {};
    for (int c = 0; c < num_channels(); ++c) samples[c] = &channels_[c].seed_samples.at(label);
    auto& of_label = counts[label];
    for (size_t i = 0; i < x.size(); ++i) {
      ++of_label[JointClass(
          [&samples, i](int c) { return static_cast<double>((*samples[c])[i]); })];
    }
  }
  // A label's joint class: the most frequent among its voxels, for labels with enough of them
  // to tell (a seed the grid hardly samples is a few partial-volume voxels).
  std::map<int32_t, uint16_t> dominant;
  for (const auto& [label, per_code] : counts) {
    size_t most = 0, all = 0;
    for (const auto& [joint, n] : per_code) {
      all += n;
      if (n > most) {
        most = n;
        dominant[label] = joint;
      }
    }
    if (all < kMinRegionSamples) dominant.erase(label);
  }
  // A material's joint class is not the other labels' — but a label made of it too (two
  // materials of one tissue, or the background's own class) keeps it.
  std::vector<uint8_t> foreign(f.num_voxels(), 0);
  for (size_t o = 0; o < foreign.size(); ++o) {
    if (!valid[o]) continue;
    const int32_t own = regions.voxels[o];
    if (const auto d = dominant.find(own); d != dominant.end() && d->second == code[o]) continue;
    for (const auto& [label, joint] : dominant) {
      if (label > 0 && label != own && joint == code[o]) foreign[o] = 1;
    }
  }
  return foreign;
}

void ImageForces::EstimateChannel(int channel, const volume::LabelImage& regions,
                                  const std::vector<uint8_t>& foreign,
                                  const std::set<int32_t>& present) {
  Channel& ch = channels_[channel];
  const volume::Volume& image = *ch.image;
  // Robust statistics (median, 1.4826·MAD): partial-volume voxels at the regions' edges and a
  // region that overshoots its boundary a little do not drag the model towards the neighbour.
  // `regions` is on the image's grid or on a sub-grid of it (the statistics do not need every
  // voxel); each of its voxels reads the image voxel at its centre.
  // Parzen densities are fitted to the image the region term reads (smoothed); mixtures and
  // Gaussians to the raw image (their spreads then cover the noise the smoothing removes).
  const bool density = options_.intensity_model != IntensityModelKind::kGaussian;
  const volume::Volume& source =
      options_.intensity_model == IntensityModelKind::kParzen ? ch.region_image() : image;
  const volume::ImageFrame& f = regions.frame;
  std::map<int32_t, std::vector<float>> values;
  float lo = std::numeric_limits<float>::infinity(), hi = -lo;
  if (regions.voxels.size() != f.num_voxels()) return;
  const bool same = f.SameGrid(image.frame);
  // The estimation grid is a sub-grid of the image's (every stride-th voxel along each axis, the
  // same origin and axes): its voxel (i, j, k) is the image's (i, j, k)·stride, without the
  // physical round trip.
  int stride[3] = {0, 0, 0};
  bool sub_grid = !same && f.origin == image.frame.origin && f.direction == image.frame.direction;
  for (int a = 0; a < 3 && sub_grid; ++a) {
    const double ratio = f.spacing[a] / image.frame.spacing[a];
    stride[a] = static_cast<int>(std::lround(ratio));
    sub_grid = stride[a] >= 1 && std::fabs(ratio - stride[a]) < 1e-9 &&
               static_cast<int64_t>(f.size[a] - 1) * stride[a] < image.frame.size[a];
  }
  // Multi-modal models learn from the regions' interiors only: the band along the interface
  // would otherwise become a component of whichever label holds it, and that label would then
  // take the band and beyond. For a Parzen density (of the smoothed image) the band is the
  // smoothing's and the partial volume's, 2·region_sigma plus a voxel; the mixtures' classes
  // are fixed (raw image), so their band is the partial volume's, a voxel: a thin layer (a
  // 2.5 mm cortex) must still count in its region. Per axis, in sub-grid steps rounded (0 when
  // the sub-grid is coarser than the band), at most kMaxReach (a huge region_sigma must not make
  // each voxel's test scan the grid).
  const auto& sp = image.frame.spacing;
  const double voxel = std::max({sp[0], sp[1], sp[2]});
  const double band = options_.intensity_model == IntensityModelKind::kParzen
                          ? 2 * options_.region_sigma + voxel
                          : voxel;
  constexpr int kMaxReach = 8;
  int reach[3] = {0, 0, 0};
  for (int a = 0; a < 3 && density; ++a) {
    reach[a] = static_cast<int>(std::clamp(std::round(band / f.spacing[a]), 0.0, 1.0 * kMaxReach));
  }
  auto interior = [&](int i, int j, int k) {
    const int32_t l = regions.At(i, j, k);
    for (int d = 1; d <= reach[0]; ++d) {
      if ((i >= d && regions.At(i - d, j, k) != l) ||
          (i + d < f.size[0] && regions.At(i + d, j, k) != l)) {
        return false;
      }
    }
    for (int d = 1; d <= reach[1]; ++d) {
      if ((j >= d && regions.At(i, j - d, k) != l) ||
          (j + d < f.size[1] && regions.At(i, j + d, k) != l)) {
        return false;
      }
    }
    for (int d = 1; d <= reach[2]; ++d) {
      if ((k >= d && regions.At(i, j, k - d) != l) ||
          (k + d < f.size[2] && regions.At(i, j, k + d) != l)) {
        return false;
      }
    }
    return true;
  };
  std::map<int32_t, std::vector<float>> band_values;  // Used for labels with no interior.
  // For the tissue classes (fitted once): each sample with its gradient magnitude, so that the
  // classes come from homogeneous voxels (edge voxels blend two classes into false ones).
  const bool mixture = options_.intensity_model == IntensityModelKind::kMixture ||
                       options_.intensity_model == IntensityModelKind::kAuto;
  const bool fit_classes = mixture && ch.classes.empty();
  std::vector<std::pair<float, float>> graded;  // (|∇I|, I)
  auto gradient = [&source](int a, int b, int d) {
    const auto& sf = source.frame;
    const int at[3] = {a, b, d};
    double g2 = 0;
    for (int axis = 0; axis < 3; ++axis) {
      int lo[3] = {a, b, d}, hi[3] = {a, b, d};
      lo[axis] = std::max(0, at[axis] - 1);
      hi[axis] = std::min(sf.size[axis] - 1, at[axis] + 1);
      if (hi[axis] == lo[axis]) continue;
      const double diff = source.At(hi[0], hi[1], hi[2]) - source.At(lo[0], lo[1], lo[2]);
      const double dx = (hi[axis] - lo[axis]) * sf.spacing[axis];
      g2 += (diff / dx) * (diff / dx);
    }
    return static_cast<float>(std::sqrt(g2));
  };
  for (int k = 0; k < f.size[2]; ++k) {
    for (int j = 0; j < f.size[1]; ++j) {
      for (int i = 0; i < f.size[0]; ++i) {
        const size_t o = f.Offset(i, j, k);
        float v;
        int a = i, b = j, d = k;
        if (same) {
          v = source.voxels[o];
        } else if (sub_grid) {
          a = i * stride[0];
          b = j * stride[1];
          d = k * stride[2];
          v = source.At(a, b, d);
        } else {
          const volume::Point3 c = image.frame.PhysicalToIndex(f.IndexToPhysical(i, j, k));
          a = static_cast<int>(std::lround(c[0]));
          b = static_cast<int>(std::lround(c[1]));
          d = static_cast<int>(std::lround(c[2]));
          if (a < 0 || b < 0 || d < 0 || a >= image.frame.size[0] || b >= image.frame.size[1] ||
              d >= image.frame.size[2]) {
            continue;
          }
          v = source.At(a, b, d);
        }
        if (!foreign.empty() && foreign[o]) continue;
        (!density || interior(i, j, k) ? values : band_values)[regions.voxels[o]].push_back(v);
        if (fit_classes) graded.push_back({gradient(a, b, d), v});
        lo = std::min(lo, v);
        hi = std::max(hi, v);
      }
    }
  }
  const bool automatic = options_.intensity_model == IntensityModelKind::kAuto;
  std::map<int32_t, std::vector<float>> all_values;  // kAuto's Gaussians: interior and band.
  if (automatic) {
    for (const auto& [label, v] : values) all_values[label] = v;
    for (const auto& [label, v] : band_values) {
      auto& a = all_values[label];
      a.insert(a.end(), v.begin(), v.end());
    }
  }
  for (auto& [label, v] : band_values) {
    auto& in = values[label];
    if (in.size() < kMinRegionSamples) in.insert(in.end(), v.begin(), v.end());
  }
  // Labels with region samples: only those own a class (a seed-only label, a region the grid
  // missed or one that vanished, keeps a model but claims nothing from the others).
  std::set<int32_t> sampled;
  for (const auto& [label, v] : values) {
    if (!v.empty()) sampled.insert(label);
  }
  for (const auto& [label, x] : ch.seed_samples) {
    // Not the Parzen densities' (of the smoothed image): raw voxels would widen them.
    if (density && options_.intensity_model == IntensityModelKind::kParzen) continue;
    auto& in = values[label];
    if (in.size() >= kMinRegionSamples) continue;
    in.insert(in.end(), x.begin(), x.end());
    if (automatic) {
      auto& a = all_values[label];
      a.insert(a.end(), x.begin(), x.end());
    }
  }
  // Examples (raw intensities) join the Gaussians' samples, of labels that have a region. (Not
  // the Parzen densities': those describe the smoothed image.)
  for (const auto& [label, x] : ch.examples) {
    if (auto it = values.find(label); it != values.end() && !density) {
      it->second.insert(it->second.end(), x.begin(), x.end());
    }
    if (auto it = all_values.find(label); it != all_values.end()) {
      it->second.insert(it->second.end(), x.begin(), x.end());
    }
  }
  const double gaussian_floor = std::max(1e-6, 1e-3 * (static_cast<double>(hi) - lo));
  double floor = gaussian_floor;
  if (density) {
    // No density narrower than the noise, nor than 1 % of the robust intensity range: a region
    // of air (constant but for noise) must not make every other intensity infinitely unlikely.
    std::vector<float> all;
    for (const auto& [label, v] : values) all.insert(all.end(), v.begin(), v.end());
    for (const auto& [label, v] : band_values) all.insert(all.end(), v.begin(), v.end());
    const auto at = [&all](double q) {
      const size_t k = static_cast<size_t>(q * (all.size() - 1));
      std::nth_element(all.begin(), all.begin() + k, all.end());
      return static_cast<double>(all[k]);
    };
    const double range = all.empty() ? 0.0 : at(0.995) - at(0.005);
    floor = std::max({floor, ch.noise, 0.01 * range});
    // The tissue classes, once: the sub-grid samples the same image every time.
    if (fit_classes && hi > lo && !graded.empty()) {
      // The flatter half of the samples.
      const size_t keep = std::max<size_t>(1, graded.size() / 2);
      std::nth_element(graded.begin(), graded.begin() + (keep - 1), graded.end());
      std::vector<float> flat;
      for (size_t s = 0; s < keep; ++s) flat.push_back(graded[s].second);
      ch.classes = FitGaussianMixture(flat, lo, hi, floor, kMaxClasses);
    }
  }
  // Mixtures: each region's class weights first. A class that a material (label > 0) is made
  // of — its dominant class — is that material's, not another label's: the others keep only
  // their floor weight of it (the background keeps it if it is its own dominant class too;
  // any label keeps what its examples show). Otherwise a small seed in a large object meets a
  // background that models the object's tissue too (the object is still mostly background) and
  // hardly grows — a robust Gaussian background ignores that minority in the same way — and a
  // material growing over partial-volume voxels gains a neighbouring material's class, then
  // takes that material (a region's mixture weights are proportions: a small region holding 5 %
  // of a class outbids a large one holding 2 % of it).
  std::map<int32_t, std::vector<GaussianComponent>> weights;
  if (density && hi > lo && options_.intensity_model != IntensityModelKind::kParzen) {
    const size_t nc = ch.classes.size();
    std::map<int32_t, std::vector<uint8_t>> shown;  // Per label: classes its examples show.
    std::map<int32_t, size_t> dominant;
    for (auto& [label, v] : values) {
      weights[label] = ReweightClasses(ch.classes, v, kMinClassWeight);
      auto& w = weights[label];
      shown[label].assign(nc, 0);
      if (auto x = ch.examples.find(label);
          x != ch.examples.end() && nc > 0 && !x->second.empty()) {
        // Half from the region, half from the examples.
        const auto from_examples = ReweightClasses(ch.classes, x->second, kMinClassWeight);
        for (size_t c = 0; c < w.size(); ++c) {
          w[c].weight = 0.5 * (w[c].weight + from_examples[c].weight);
          if (from_examples[c].weight >= kSecondClassWeight) shown[label][c] = 1;
        }
      }
      if (nc == 0) continue;
      size_t best = 0;
      for (size_t c = 1; c < w.size(); ++c) best = w[c].weight > w[best].weight ? c : best;
      // A thin material present on the mesh but missed by the grid: its seeds' class.
      const auto seeds = ch.seed_samples.find(label);
      const bool thin =
          present.count(label) != 0 && seeds != ch.seed_samples.end() && !seeds->second.empty();
      if (sampled.count(label) != 0 || label == 0 || thin) dominant[label] = best;
    }
    std::vector<uint8_t> bg_owned(nc, 0);  // Classes floored in the background.
    for (auto& [label, w] : weights) {
      // Several channels: the voxels of other materials' joint classes are already left out
      // (ForeignVoxels); a class of one channel is no material's alone.
      if (nc == 0 || !foreign.empty()) continue;
      std::vector<uint8_t> owned(nc, 0);
      for (const auto& [other, c] : dominant) owned[c] |= other > 0 && other != label;
      if (auto d = dominant.find(label); d != dominant.end()) owned[d->second] = 0;
      bool changed = false;
      for (size_t c = 0; c < nc; ++c) {
        if (owned[c] && !shown[label][c] && w[c].weight > kMinClassWeight) {
          w[c].weight = kMinClassWeight;
          changed = true;
        }
      }
      if (!changed) continue;
      double total = 0;
      for (const GaussianComponent& c : w) total += c.weight;
      for (GaussianComponent& c : w) c.weight /= total;
      if (label == 0) {
        for (size_t c = 0; c < nc; ++c) bg_owned[c] = owned[c] && !shown[0][c];
      }
    }
    // The background's Gaussian (kAuto) then learns from its own classes' voxels only.
    if (automatic && std::find(bg_owned.begin(), bg_owned.end(), 1) != bg_owned.end()) {
      std::vector<float> kept;
      std::vector<double> constant(nc);  // Each class's log(w / σ), once.
      for (size_t c = 0; c < nc; ++c) {
        constant[c] = std::log(ch.classes[c].weight / ch.classes[c].sigma);
      }
      for (const float x : all_values[0]) {
        size_t best = 0;
        double best_log = -std::numeric_limits<double>::infinity();
        for (size_t c = 0; c < nc; ++c) {
          const double z = (x - ch.classes[c].mean) / ch.classes[c].sigma;
          const double l = constant[c] - 0.5 * z * z;
          if (c == 0 || l > best_log) {
            best = c;
            best_log = l;
          }
        }
        if (!bg_owned[best]) kept.push_back(x);
      }
      if (!kept.empty()) all_values[0] = std::move(kept);
    }
  }
  for (auto& [label, v] : values) {
    IntensityModel fitted;
    if (!density || !(hi > lo)) {
      fitted = FitGaussian(label, &v, floor);
    } else if (options_.intensity_model == IntensityModelKind::kParzen) {
      fitted = FitDensity(label, &v, lo, hi, floor);
    } else {
      const std::vector<GaussianComponent>& w = weights[label];
      double first = 0, second = 0;
      for (const GaussianComponent& c : w) {
        second = std::max(second, std::min(first, c.weight));
        first = std::max(first, c.weight);
      }
      // kAuto: a region made of one class (every other class at most about its floor: noise
      // and a little partial volume) is described by its robust Gaussian, which also learns
      // the region's own spread; a region holding a second class by its mixture.
      fitted = automatic && second < kSecondClassWeight
                   ? FitGaussian(label, &all_values[label], gaussian_floor)
                   : TabulateMixture(label, w, lo, hi);
    }
    fitted.channel = channel;
    bool found = false;
    for (size_t m = 0; m < models_.size(); ++m) {
      if (models_[m].label != label || models_[m].channel != channel) continue;
      found = true;
      if (!given_[m]) models_[m] = fitted;
    }
    if (!found) {
      models_.push_back(fitted);
      given_.push_back(0);
    }
  }
}

void ImageForces::RestoreModels(const std::vector<IntensityModel>& models) {
  for (const IntensityModel& in : models) {
    if (in.channel < 0 || in.channel >= num_channels()) continue;
    bool found = false;
    for (size_t m = 0; m < models_.size(); ++m) {
      if (models_[m].label != in.label || models_[m].channel != in.channel) continue;
      found = true;
      if (!given_[m]) models_[m] = in;
    }
    if (!found) {
      models_.push_back(in);
      given_.push_back(0);
    }
  }
  SortModels();
}

void ImageForces::SortModels() {
  // Keep models_ and given_ sorted by label, then channel, together.
  std::vector<size_t> order(models_.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  // Stable: of two given models of one label and channel, the first listed is the one used.
  std::stable_sort(order.begin(), order.end(), [this](size_t a, size_t b) {
    return std::pair(models_[a].label, models_[a].channel) <
           std::pair(models_[b].label, models_[b].channel);
  });
  std::vector<IntensityModel> m2;
  std::vector<uint8_t> g2;
  for (size_t i : order) {
    m2.push_back(models_[i]);
    g2.push_back(given_[i]);
  }
  models_ = std::move(m2);
  given_ = std::move(g2);
}

absl::Status ImageForces::Displacements(const InterfaceMesh& mesh, double, double dt,
                                        std::vector<Vec3>* displacement) const {
  const size_t n = mesh.num_vertices();
  displacement->assign(n, Vec3{});
  last_max_displacement_ = 0;
  if (n == 0) return absl::OkStatus();
  const bool edges = options_.edge_weight > 0;
  const int nc = num_channels();
  std::vector<double> h(n), intensity(n * nc), g(n, 1.0);  // intensity: nc per vertex.
  std::vector<Vec3> grad_g(n);
  const double delta =
      0.5 * std::min({image_.frame.spacing[0], image_.frame.spacing[1], image_.frame.spacing[2]});
  internal::ForEachChunk(n, threads_, [&](int, size_t begin, size_t end) {
    for (size_t i = begin; i < end; ++i) {
      const Vec3& p = mesh.positions[i];
      h[i] = sizing_ ? sizing_->EdgeLength(p) : 1.0;
      for (int c = 0; c < nc; ++c) {
        intensity[i * nc + c] = volume::SampleTrilinear(channels_[c].region_image(), ToPoint3(p));
      }
      if (edges) {
        g[i] = volume::SampleTrilinear(g_, ToPoint3(p), 1.0f);
        auto at = [&](const Vec3& q) { return volume::SampleTrilinear(g_, ToPoint3(q), 1.0f); };
        grad_g[i] = Vec3{at(p + Vec3{delta, 0, 0}) - at(p - Vec3{delta, 0, 0}),
                         at(p + Vec3{0, delta, 0}) - at(p - Vec3{0, delta, 0}),
                         at(p + Vec3{0, 0, delta}) - at(p - Vec3{0, 0, delta})} *
                    (0.5 / delta);
      }
    }
  });
  // Data speed per vertex: the area-weighted sum of facet forces along the facet normals.
  std::vector<Vec3> speed(n);
  std::vector<double> area(n, 0.0);
  std::vector<Vec3> normal(n);
  for (size_t t = 0; t < mesh.num_triangles(); ++t) {
    const auto& tri = mesh.triangles[t];
    const int32_t front = mesh.triangle_labels[t][0], back = mesh.triangle_labels[t][1];
    const Vec3 nrm = Cross(mesh.positions[tri[1]] - mesh.positions[tri[0]],
                           mesh.positions[tri[2]] - mesh.positions[tri[0]]);  // Into front.
    const double a = Norm(nrm);
    if (!(a > 0)) continue;
    const double balloon = Balloon(back) - Balloon(front);
    const IntensityModel* mf[kMaxChannels];
    const IntensityModel* mb[kMaxChannels];
    bool any = false, table = false;
    for (int c = 0; c < nc; ++c) {
      mf[c] = Model(front, c);
      mb[c] = Model(back, c);
      any |= mf[c] || mb[c];
      table |= (mf[c] && !mf[c]->energy.empty()) || (mb[c] && !mb[c]->energy.empty());
    }
    // Two Gaussians' energies span tens of units across a boundary; a mixture's or a
    // density's log-likelihood ratio is bounded (by about ln(1/kMinClassWeight)).
    const double s = table ? table_saturation_ : saturation_;
    for (const uint32_t v : tri) {
      double f = 0;
      if (options_.region_weight > 0 && any) {
        // > 0: the back label fits better, the facet moves to the front. A label without a
        // model fits nothing. The channels' energies add (independent channels).
        double diff = 0;
        for (int c = 0; c < nc; ++c) {
          if (!mf[c] && !mb[c]) continue;
          const double x = intensity[v * nc + c];
          diff += (mf[c] ? mf[c]->Energy(x) : kInf) - (mb[c] ? mb[c]->Energy(x) : kInf);
        }
        if (std::isnan(diff)) diff = 0;  // Each side lacks a model on some channel.
        f += options_.region_weight * std::tanh(std::clamp(diff / s, -20.0, 20.0));
      }
      f += balloon * g[v];
      speed[v] += nrm * f;
      normal[v] += nrm;
      area[v] += a;
    }
  }
  double max_speed = 0;
  for (size_t i = 0; i < n; ++i) {
    if (area[i] > 0) speed[i] *= 1.0 / area[i];
    if (edges && area[i] > 0) {
      const double len = Norm(normal[i]);
      if (len > 0) {
        const Vec3 u = normal[i] * (1.0 / len);
        speed[i] -= u * (options_.edge_weight * h[i] * Dot(grad_g[i], u));
      }
    }
    max_speed = std::max(max_speed, Norm(speed[i]));
  }
  // One step for the whole model: the fastest vertex moves dt·h (speeds are normalised by the
  // largest one when it exceeds 1).
  const double scale = dt / std::max(1.0, max_speed);
  for (size_t i = 0; i < n; ++i) (*displacement)[i] = speed[i] * (scale * h[i]);
  // Curvature smoothing in stable explicit substeps on the displaced mesh.
  if (options_.curvature_weight > 0 && dt > 0) {
    const double total = options_.curvature_weight * dt;  // In units of h².
    const int substeps = std::max(1, static_cast<int>(std::ceil(total / 0.05)));
    InterfaceMesh moved = mesh;
    for (size_t i = 0; i < n; ++i) moved.positions[i] += (*displacement)[i];
    std::vector<Vec3> lap;
    for (int s = 0; s < substeps; ++s) {
      MeanCurvatureFlow::Laplacian(moved, &lap);
      for (size_t i = 0; i < n; ++i) {
        const double w = (total / substeps) * h[i] * h[i] * (edges ? g[i] : 1.0);
        moved.positions[i] += lap[i] * w;
      }
    }
    for (size_t i = 0; i < n; ++i) (*displacement)[i] = moved.positions[i] - mesh.positions[i];
  }
  for (size_t i = 0; i < n; ++i) {
    last_max_displacement_ = std::max(last_max_displacement_, Norm((*displacement)[i]));
  }
  return absl::OkStatus();
}

}  // namespace ddm::engine

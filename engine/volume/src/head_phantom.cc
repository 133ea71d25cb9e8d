// The head phantom: tissues as nested shells around an ellipsoidal brain envelope, sampled 2×2×2
// per voxel for partial volume, imaged with BrainWeb's T1 and T2 protocols.
//
// Sources of the numbers (nothing here is chosen to make segmentation easy):
// - Tissue T1, T2, T2*, PD at 1.5 T and the T1 protocol (spoiled FLASH, TR 18 ms, TE 10 ms, flip
//   30°; the T2 protocol below): BrainWeb's simulator, R. K.-S. Kwan, A. C. Evans, G. B. Pike, "MRI
//   simulation-based evaluation of image-processing and classification methods", IEEE TMI
//   18(11):1085–1097, 1999; anatomy classes after D. L. Collins et al., IEEE TMI 17(3):463–468,
//   1998. Signal: the spoiled gradient-echo equation S = PD·sin α·(1 − E1)/(1 − cos
//   α·E1)·exp(−TE/T2*), E1 = exp(−TR/T1). This gives WM : GM : CSF : fat : muscle ≈ 1 : 0.74 : 0.30
//   : 1.69 : 0.67.
// - Noise 3 % of white matter, Rician; bias 20 % (0.90–1.10 over the brain): BrainWeb's defaults.
// - Cortical thickness 2.5 mm (range 1–4.5: B. Fischl, A. M. Dale, PNAS 97:11050, 2000); sulci
//   7–12 mm deep, gyral wavelength ≈ 25 mm; skull 6–7 mm with a marrow layer; scalp 5–7 mm;
//   brain envelope 1.3 L (132 × 164 × 116 mm), lateral ventricles ≈ 9 mL together.
// - Voxels 1.0 × 1.0 × 1.2 mm (ADNI MPRAGE, C. R. Jack et al., JMRI 27:685, 2008); a 12° / 5°
//   oblique prescription.
#include "ddm/volume/head_phantom.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace ddm::volume {
namespace {

constexpr double kPi = 3.14159265358979323846;

struct TissueParameters {
  double t1_ms, t2star_ms, pd, t2_ms;
};

// Kwan et al. 1999 (BrainWeb), 1.5 T; bone and air give no signal.
TissueParameters Parameters(int32_t tissue) {
  switch (tissue) {
    case kCsf:
      return {2569, 58, 1.0, 329};
    case kGreyMatter:
      return {833, 69, 0.86, 83};
    case kWhiteMatter:
      return {500, 61, 0.77, 70};
    case kFat:
      return {350, 58, 1.0, 70};
    case kMuscle:
      return {900, 30, 1.0, 47};
    case kSkin:
      return {2569, 58, 1.0, 329};
    default:
      return {1, 1, 0.0, 1};
  }
}

double SpoiledGradientEcho(const TissueParameters& t) {
  constexpr double kTr = 18, kTe = 10, kFlip = 30 * kPi / 180;
  if (t.pd == 0) return 0;
  const double e1 = std::exp(-kTr / t.t1_ms);
  return t.pd * std::sin(kFlip) * (1 - e1) / (1 - std::cos(kFlip) * e1) *
         std::exp(-kTe / t.t2star_ms);
}

// BrainWeb's T2-weighted protocol: spin echo, TR 3300 ms, TE 120 ms, 90°: S = PD·(1 − E1)·
// exp(−TE/T2). This gives CSF : GM : WM : fat : muscle ≈ 1 : 0.40 : 0.28 : 0.36 : 0.15.
double SpinEcho(const TissueParameters& t) {
  constexpr double kTr = 3300, kTe = 120;
  if (t.pd == 0) return 0;
  return t.pd * (1 - std::exp(-kTr / t.t1_ms)) * std::exp(-kTe / t.t2_ms);
}

// Approximate signed distance to an axis-aligned ellipsoid (exact on its surface, first order
// near it), mm.
double Ellipsoid(const Point3& q, const Point3& c, const Point3& r) {
  const double x = (q[0] - c[0]) / r[0], y = (q[1] - c[1]) / r[1], z = (q[2] - c[2]) / r[2];
  const double k0 = std::sqrt(x * x + y * y + z * z);
  const double x2 = x / r[0], y2 = y / r[1], z2 = z / r[2];
  const double k1 = std::sqrt(x2 * x2 + y2 * y2 + z2 * z2);
  return k1 > 0 ? k0 * (k0 - 1) / k1 : -std::min({r[0], r[1], r[2]});
}

class Head {
 public:
  explicit Head(uint64_t seed) {
    std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + 7);
    std::normal_distribution<double> gauss(0, 1);
    std::uniform_real_distribution<double> phase(0, 2 * kPi);
    for (Wave& w : waves_) {
      double d[3] = {gauss(rng), gauss(rng), gauss(rng)};
      const double n = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
      w = {{d[0] / n, d[1] / n, d[2] / n}, phase(rng)};
    }
    double e[3] = {gauss(rng), gauss(rng), gauss(rng)};
    const double n = std::sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
    depth_wave_ = {{e[0] / n, e[1] / n, e[2] / n}, phase(rng)};
  }

  // Brain envelope (the pial hull): centre and semi-axes, mm (LPS: x left, y posterior, z up).
  static constexpr Point3 kBrainCenter = {0, 8, 18};
  static constexpr Point3 kBrainRadii = {66, 82, 58};

  double BrainDistance(const Point3& q) const { return Ellipsoid(q, kBrainCenter, kBrainRadii); }

  // Gyral pattern on the envelope's direction u (unit ellipsoid coordinates): a random field of
  // unit variance whose zero set is the sulcal network.
  double Gyri(const Point3& u) const {
    double g = 0;
    for (const Wave& w : waves_) {
      g += std::cos(kOmega * (u[0] * w.d[0] + u[1] * w.d[1] + u[2] * w.d[2]) + w.phase);
    }
    return g * std::sqrt(2.0 / kWaves);
  }
  double SulcusDepth(const Point3& u) const {
    const Wave& w = depth_wave_;
    return 7 + 5 * (0.5 +
                    0.5 * std::cos(3 * (u[0] * w.d[0] + u[1] * w.d[1] + u[2] * w.d[2]) + w.phase));
  }

  int32_t Tissue(const Point3& q) const {
    const double d = BrainDistance(q);
    if (d < 0) return BrainTissue(q, -d);
    // Shells outward from the envelope: CSF, inner table, diploë, outer table; then the scalp:
    // muscle (thick over the temporal fossae), fat, skin.
    if (d < 3) return kCsf;
    if (d < 5) return kSkull;
    if (d < 8) return kFat;
    if (d < 10) return kSkull;
    const double side = (q[0] - kBrainCenter[0]) / kBrainRadii[0];
    const double below = std::max(0.0, (kBrainCenter[2] - q[2]) / kBrainRadii[2]);
    const double muscle = 1.5 + 7 * side * side * (1 - below);
    if (d < 10 + muscle) return kMuscle;
    if (d < 14 + muscle) return kFat;
    if (d < 16 + muscle) return kSkin;
    // The neck below the skull base: an elliptic cylinder of muscle in fat in skin.
    if (q[2] < kBrainCenter[2] - 30) {
      const double nd = Ellipsoid({q[0], q[1], 0}, {0, 18, 0}, {52, 58, 1e9});
      if (nd < -7) return kMuscle;
      if (nd < -2) return kFat;
      if (nd < 0) return kSkin;
    }
    return kAir;
  }

  // Inside the envelope at `depth` mm below it.
  int32_t BrainTissue(const Point3& q, double depth) const {
    const Point3& c = kBrainCenter;
    const double x = q[0] - c[0], y = q[1] - c[1], z = q[2] - c[2];
    // Lateral ventricles and the deep grey nuclei (thalamus, putamen), mirrored.
    const Point3 m = {std::abs(x), y, z};
    if (Ellipsoid(m, {9, -5, 6}, {5, 22, 8}) < 0) return kCsf;
    if (Ellipsoid(m, {11, 10, -8}, {8, 14, 9}) < 0) return kGreyMatter;
    if (Ellipsoid(m, {24, -10, -2}, {5, 14, 10}) < 0) return kGreyMatter;
    // The interhemispheric fissure down to the corpus callosum's arch, lined with cortex.
    const double arch = std::abs(y) < 40 ? 14 - 34 * (y / 40) * (y / 40) : -20;
    const bool fissure_zone = z > arch;
    if (fissure_zone) {
      if (m[0] < 1.2) return kCsf;
      if (m[0] < 3.7) return kGreyMatter;
    }
    if (depth > 16) return kWhiteMatter;
    const Point3 u = {x / kBrainRadii[0], y / kBrainRadii[1], z / kBrainRadii[2]};
    const double n = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    const Point3 un = {u[0] / n, u[1] / n, u[2] / n};
    const double g = std::abs(Gyri(un));
    const double sulcus = SulcusDepth(un);
    if (g < kCleft && depth < sulcus) return kCsf;
    if (depth < kCortex || (g < kBank && depth < sulcus + kCortex)) return kGreyMatter;
    return kWhiteMatter;
  }

  // A gyral crown near the vertex, left hemisphere, mid-cortex.
  Point3 CortexPoint() const {
    for (double x = 18; x < 45; x += 0.5) {
      const Point3 u = {x / kBrainRadii[0], 0, 0};
      const double uz = std::sqrt(1 - u[0] * u[0]);
      const Point3 un = {u[0], 0, uz};
      if (std::abs(Gyri(un)) > kBank + 0.2) {
        const Point3 surface = {kBrainCenter[0] + x, kBrainCenter[1],
                                kBrainCenter[2] + kBrainRadii[2] * uz};
        // Half the cortex below the surface, along the normal (close to −z at the vertex).
        Point3 p = surface;
        for (int it = 0; it < 50 && std::abs(BrainDistance(p) + kCortex / 2) > 0.01; ++it) {
          p[2] -= BrainDistance(p) + kCortex / 2;
        }
        return p;
      }
    }
    return {kBrainCenter[0] + 20, kBrainCenter[1], kBrainCenter[2] + kBrainRadii[2] - 1.25};
  }

 private:
  static constexpr int kWaves = 32;
  static constexpr double kOmega = 17;    // ≈ 25 mm gyral wavelength on the envelope.
  static constexpr double kCortex = 2.5;  // Cortical thickness, mm.
  static constexpr double kCleft = 0.13;  // |g| below: sulcal CSF (≈ 1.5 mm wide).
  static constexpr double kBank = 0.55;   // |g| below: a sulcal bank's cortex (≈ 2.5 mm each).
  struct Wave {
    Point3 d;
    double phase;
  };
  Wave waves_[kWaves];
  Wave depth_wave_;
};

// Smooth multiplicative field spanning 1 ± bias/2 over the brain envelope.
class BiasField {
 public:
  explicit BiasField(double percent) : amplitude_(percent / 100) {
    double lo = 1e300, hi = -1e300;
    constexpr int kN = 24;
    for (int i = 0; i <= kN; ++i) {
      for (int j = 0; j <= kN; ++j) {
        for (int k = 0; k <= kN; ++k) {
          const Point3 p = {2.0 * i / kN - 1, 2.0 * j / kN - 1, 2.0 * k / kN - 1};
          if (p[0] * p[0] + p[1] * p[1] + p[2] * p[2] > 1) continue;
          const double h = Shape(p);
          lo = std::min(lo, h);
          hi = std::max(hi, h);
        }
      }
    }
    mid_ = 0.5 * (lo + hi);
    span_ = hi - lo;
  }
  double operator()(const Point3& q) const {
    const Point3& c = Head::kBrainCenter;
    const Point3& r = Head::kBrainRadii;
    const Point3 p = {(q[0] - c[0]) / r[0], (q[1] - c[1]) / r[1], (q[2] - c[2]) / r[2]};
    return std::max(0.5, 1 + amplitude_ * (Shape(p) - mid_) / span_);
  }

 private:
  // Low-order terms and one broad bump (coil sensitivity falls away from the coil's centre).
  static double Shape(const Point3& p) {
    const double dx = p[0] - 0.3, dy = p[1] + 0.4, dz = p[2] - 0.5;
    return 0.7 * p[0] - 0.5 * p[1] + 0.6 * p[2] + 0.6 * p[0] * p[2] -
           0.4 * (p[0] * p[0] - p[1] * p[1]) + 0.8 * std::exp(-(dx * dx + dy * dy + dz * dz) / 0.3);
  }
  double amplitude_, mid_ = 0, span_ = 1;
};

std::array<double, 9> Rotation(double about_x_deg, double about_z_deg) {
  const double a = about_x_deg * kPi / 180, b = about_z_deg * kPi / 180;
  const double ca = std::cos(a), sa = std::sin(a), cb = std::cos(b), sb = std::sin(b);
  // Rz(b) · Rx(a), row-major.
  return {cb, -sb * ca, sb * sa, sb, cb * ca, -cb * sa, 0, sa, ca};
}

}  // namespace

HeadPhantom MakeHeadPhantom(const HeadPhantomOptions& o) {
  constexpr double kFov[3] = {192, 232, 200};  // mm along the grid axes.
  ImageFrame f;
  for (int a = 0; a < 3; ++a) {
    f.spacing[a] = o.spacing[a];
    f.size[a] = std::max(8, static_cast<int>(std::lround(kFov[a] / o.spacing[a])));
  }
  f.direction = Rotation(o.tilt_degrees[0], o.tilt_degrees[1]);
  Point3 half;
  for (int a = 0; a < 3; ++a) half[a] = 0.5 * (f.size[a] - 1) * f.spacing[a];
  for (int r = 0; r < 3; ++r) {
    f.origin[r] = -(f.direction[3 * r] * half[0] + f.direction[3 * r + 1] * half[1] +
                    f.direction[3 * r + 2] * half[2]);
  }

  const Head head(o.seed);
  const BiasField bias(o.bias_percent);
  double signal[8], signal_t2[8];
  for (int t = 0; t < 8; ++t) {
    signal[t] = SpoiledGradientEcho(Parameters(t));
    signal_t2[t] = SpinEcho(Parameters(t));
  }
  // White matter at 1000 on T1, CSF at 1000 on T2: the noise's reference tissues (BrainWeb's
  // FAQ: white matter for the T1 scans, CSF for the T2 ones), so σ is the same 1000·percent.
  const double scale = 1000 / signal[kWhiteMatter];
  const double scale_t2 = 1000 / signal_t2[kCsf];
  const double sigma = o.noise_percent / 100 * 1000;

  HeadPhantom ph;
  ph.image.frame = ph.tissues.frame = ph.brain.frame = f;
  const size_t n = f.num_voxels();
  ph.image.voxels.assign(n, 0.f);
  ph.t2.frame = f;
  ph.t2.voxels.assign(n, 0.f);
  // The T2 scan's noise is its own (another acquisition); the T1's stays what it always was.
  std::mt19937_64 rng_t2(o.seed ^ 0x5DEECE66Dull);
  ph.tissues.voxels.assign(n, kAir);
  ph.brain.voxels.assign(n, 0);
  std::mt19937_64 rng(o.seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  for (int k = 0; k < f.size[2]; ++k) {
    for (int j = 0; j < f.size[1]; ++j) {
      for (int i = 0; i < f.size[0]; ++i) {
        int count[8] = {0, 0, 0, 0, 0, 0, 0, 0};
        double s = 0, s2 = 0;
        for (int sub = 0; sub < 8; ++sub) {
          const Point3 q =
              f.IndexToPhysical(i + ((sub & 1) ? 0.25 : -0.25), j + ((sub & 2) ? 0.25 : -0.25),
                                k + ((sub & 4) ? 0.25 : -0.25));
          const int32_t t = head.Tissue(q);
          ++count[t];
          s += signal[t];
          s2 += signal_t2[t];
        }
        const Point3 p = f.IndexToPhysical(i, j, k);
        const double clean = s / 8 * scale * bias(p);
        const double re = clean + sigma * noise(rng), im = sigma * noise(rng);
        const size_t off = f.Offset(i, j, k);
        ph.image.voxels[off] = static_cast<float>(std::sqrt(re * re + im * im));
        // The same receive field (a coil's sensitivity, not the sequence's).
        const double clean2 = s2 / 8 * scale_t2 * bias(p);
        const double re2 = clean2 + sigma * noise(rng_t2), im2 = sigma * noise(rng_t2);
        ph.t2.voxels[off] = static_cast<float>(std::sqrt(re2 * re2 + im2 * im2));
        ph.tissues.voxels[off] = static_cast<int32_t>(std::max_element(count, count + 8) - count);
        ph.brain.voxels[off] = head.BrainDistance(p) < 0 ? 1 : 0;
      }
    }
  }
  const Point3& c = Head::kBrainCenter;
  ph.brain_center = c;
  ph.white_matter = {c[0] + 30, c[1], c[2] + 22};
  ph.grey_matter = head.CortexPoint();
  ph.ventricle = {c[0] + 9, c[1] - 5, c[2] + 6};
  ph.csf = {c[0], c[1], c[2] + Head::kBrainRadii[2] + 1.5};  // The 3 mm layer's middle.
  for (int a = 0; a < 3; ++a) {
    for (int side = 0; side < 2; ++side) {
      Point3 q = c;
      q[a] += (side == 0 ? 1 : -1) * (Head::kBrainRadii[a] + 4);  // The inner table: 3–5 mm.
      ph.skull[2 * a + side] = q;
    }
  }
  return ph;
}

}  // namespace ddm::volume

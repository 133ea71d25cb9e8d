// Gaussian and Parzen intensity models, and the image noise estimate that floors their spread.
#include "ddm/engine/intensity_model.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace ddm::engine {
namespace {

constexpr double kHalfLog2Pi = 0.91893853320467274;

double Median(std::vector<float>* v) {
  if (v->empty()) return 0;
  auto mid = v->begin() + v->size() / 2;
  std::nth_element(v->begin(), mid, v->end());
  return *mid;
}

// The q-quantile (q in [0, 1]) of `v` (reordered).
double Quantile(std::vector<float>* v, double q) {
  if (v->empty()) return 0;
  const size_t k = std::min(v->size() - 1, static_cast<size_t>(q * (v->size() - 1) + 0.5));
  std::nth_element(v->begin(), v->begin() + k, v->end());
  return (*v)[k];
}

// 1.4826·MAD about the median; `v` is overwritten with the absolute deviations.
double RobustSigma(std::vector<float>* v, double median) {
  for (float& x : *v) x = std::fabs(x - static_cast<float>(median));
  return 1.4826 * Median(v);
}

double LogNormal(double v, const GaussianComponent& c) {
  const double z = (v - c.mean) / c.sigma;
  return -0.5 * z * z - std::log(c.sigma) - kHalfLog2Pi;
}

// log p(v) of the mixture comp[0..n) (log-sum-exp), with each component's responsibility for v
// in r[0..n).
double Responsibilities(double v, const GaussianComponent* comp, size_t n, double* r) {
  double mx = -std::numeric_limits<double>::infinity();
  for (size_t c = 0; c < n; ++c) {
    r[c] = std::log(comp[c].weight) + LogNormal(v, comp[c]);
    mx = std::max(mx, r[c]);
  }
  double z = 0;
  for (size_t c = 0; c < n; ++c) z += (r[c] = std::exp(r[c] - mx));
  for (size_t c = 0; c < n; ++c) r[c] /= z;
  return mx + std::log(z);
}

}  // namespace

double IntensityModel::Energy(double intensity) const {
  if (energy.empty()) {
    const double z = (intensity - mean) / sigma;
    return 0.5 * z * z + std::log(sigma);  // As before the densities: bit for bit.
  }
  const int last = static_cast<int>(energy.size()) - 1;
  const double t = (intensity - lo) / (hi - lo) * last;
  if (!(t > 0)) return energy[0];  // NaN too.
  if (t >= last) return energy[last];
  const int k = static_cast<int>(t);
  const double f = t - k;
  return (1 - f) * energy[k] + f * energy[k + 1];
}

IntensityModel FitGaussian(int32_t label, std::vector<float>* values, double floor) {
  IntensityModel m;
  m.label = label;
  m.mean = Median(values);
  m.sigma = std::max(floor, RobustSigma(values, m.mean));
  return m;
}

IntensityModel FitDensity(int32_t label, std::vector<float>* values, double lo, double hi,
                          double floor, const DensityOptions& options) {
  if (!(hi > lo) || !std::isfinite(lo) || !std::isfinite(hi))
    return FitGaussian(label, values, floor);
  const double n = static_cast<double>(values->size());
  const int bins = std::max(16, options.bins);
  const double width = (hi - lo) / (bins - 1);  // Bin centres at lo + k·width.
  // Linear binning: each value shares its unit weight between the two nearest centres.
  std::vector<double> hist(bins, 0.0);
  for (const float v : *values) {
    if (!std::isfinite(v)) continue;
    const double t = std::clamp((v - lo) / width, 0.0, bins - 1.0);
    const int k = std::min(bins - 2, static_cast<int>(t));
    const double f = t - k;
    hist[k] += 1 - f;
    hist[k + 1] += f;
  }
  // Robust spread for Silverman's rule: min(1.4826·MAD, IQR/1.349).
  const double q1 = Quantile(values, 0.25), q3 = Quantile(values, 0.75);
  IntensityModel m = FitGaussian(label, values, floor);
  double spread = std::min(m.sigma, (q3 - q1) / 1.349);
  if (!(spread > 0)) spread = m.sigma;
  const double bandwidth = std::max(floor, 0.9 * spread * std::pow(std::max(n, 1.0), -0.2));
  // The histogram smoothed by the kernel (in bins), as a density per intensity unit.
  const double s = bandwidth / width;
  const int radius = static_cast<int>(std::clamp(std::ceil(4 * s), 1.0, 1.0 * bins));
  std::vector<double> kernel(radius + 1);
  for (int d = 0; d <= radius; ++d) kernel[d] = std::exp(-0.5 * (d / s) * (d / s));
  double kernel_sum = kernel[0];
  for (int d = 1; d <= radius; ++d) kernel_sum += 2 * kernel[d];
  const double uniform = options.uniform_weight / (hi - lo);
  m.lo = lo;
  m.hi = hi;
  m.energy.resize(bins);
  for (int k = 0; k < bins; ++k) {
    double sum = 0;
    for (int j = std::max(0, k - radius); j <= std::min(bins - 1, k + radius); ++j) {
      sum += hist[j] * kernel[std::abs(k - j)];
    }
    const double p = n > 0 ? sum / (kernel_sum * n * width) : 0.0;
    m.energy[k] =
        static_cast<float>(-std::log((1 - options.uniform_weight) * p + uniform) - kHalfLog2Pi);
  }
  return m;
}

std::vector<GaussianComponent> FitGaussianMixture(const std::vector<float>& values, double lo,
                                                  double hi, double floor, int max_components,
                                                  int bins) {
  if (!(hi > lo) || !std::isfinite(lo) || !std::isfinite(hi)) return {};
  bins = std::max(16, bins);
  const double width = (hi - lo) / (bins - 1);
  std::vector<double> hist(bins, 0.0), x(bins);
  for (int k = 0; k < bins; ++k) x[k] = lo + k * width;
  double sum = 0, sum2 = 0;
  for (const float v : values) {
    if (!std::isfinite(v)) continue;
    const int k = static_cast<int>(std::lround(std::clamp((v - lo) / width, 0.0, bins - 1.0)));
    hist[k] += 1;
    sum += v;
    sum2 += static_cast<double>(v) * v;
  }
  const double n = static_cast<double>(values.size());
  if (n == 0) return {};
  const double mean = sum / n, sd = std::sqrt(std::max(0.0, sum2 / n - mean * mean));
  std::vector<GaussianComponent> best, previous;
  double best_bic = std::numeric_limits<double>::infinity();
  std::vector<double> resp;
  for (int kc = 1; kc <= std::max(1, max_components); ++kc) {
    // Start (greedy, as in greedy EM): the previous count's fit plus one component where that
    // fit explains the histogram least, so that a small class is not lost to a local optimum.
    std::vector<GaussianComponent> comp;
    if (kc == 1) {
      comp.push_back({1.0, mean, std::max(floor, sd)});
    } else {
      comp = previous;
      int worst = -1;
      double gap = 0;
      for (int b = 0; b < bins; ++b) {
        // Not at a mode held at its σ floor (like air, a spike): it always shows an excess at
        // its own centre, and a new component there adds nothing.
        bool covered = false;
        for (const GaussianComponent& c : comp) {
          covered |= c.sigma <= 1.05 * floor && std::fabs(x[b] - c.mean) < 2 * c.sigma;
        }
        if (covered) continue;
        double p = 0;
        for (const GaussianComponent& c : comp) p += c.weight * std::exp(LogNormal(x[b], c));
        // The bin's standardised excess (Poisson counts): a small peak the fit blurs outweighs
        // a large peak's slight misfit.
        const double expected = n * width * p;
        const double g = (hist[b] - expected) / std::sqrt(expected + 1);
        if (g > gap) {
          gap = g;
          worst = b;
        }
      }
      if (worst < 0) break;  // Nothing unexplained: no more to add.
      for (GaussianComponent& c : comp) c.weight *= 0.9;
      comp.push_back({0.1, x[worst], std::max(floor, 2 * width)});
    }
    double log_l = 0;
    resp.assign(static_cast<size_t>(bins) * kc, 0.0);
    for (int it = 0; it < 300; ++it) {
      double new_log_l = 0;
      for (int b = 0; b < bins; ++b) {
        if (hist[b] == 0) continue;
        new_log_l += hist[b] * Responsibilities(x[b], comp.data(), kc, &resp[b * kc]);
      }
      for (int c = 0; c < kc; ++c) {
        double w = 0, s1 = 0;
        for (int b = 0; b < bins; ++b) {
          w += hist[b] * resp[b * kc + c];
          s1 += hist[b] * resp[b * kc + c] * x[b];
        }
        if (!(w > 1e-9 * n)) {
          comp[c].weight = 1e-12;
          continue;
        }
        const double mu = s1 / w;
        double s2 = 0;
        for (int b = 0; b < bins; ++b) s2 += hist[b] * resp[b * kc + c] * (x[b] - mu) * (x[b] - mu);
        comp[c] = {w / n, mu, std::max(floor, std::sqrt(s2 / w))};
      }
      const bool done = it > 0 && std::fabs(new_log_l - log_l) <= 1e-9 * std::fabs(log_l);
      log_l = new_log_l;
      if (done) break;
    }
    previous = comp;
    const double bic = -2 * log_l + (3.0 * kc - 1) * std::log(n);
    if (bic < best_bic) {
      best_bic = bic;
      best = comp;
    }
  }
  std::sort(best.begin(), best.end(),
            [](const GaussianComponent& a, const GaussianComponent& b) { return a.mean < b.mean; });
  return best;
}

IntensityModel TabulateMixture(int32_t label, const std::vector<GaussianComponent>& mixture,
                               double lo, double hi, int bins) {
  bins = std::max(16, bins);
  IntensityModel m;
  m.label = label;
  m.lo = lo;
  m.hi = hi;
  double total = 0;
  for (const GaussianComponent& c : mixture) {
    m.mean += c.weight * c.mean;
    total += c.weight;
  }
  m.mean = total > 0 ? m.mean / total : 0.5 * (lo + hi);
  double var = 0;
  for (const GaussianComponent& c : mixture) {
    var += c.weight * (c.sigma * c.sigma + (c.mean - m.mean) * (c.mean - m.mean));
  }
  m.sigma = total > 0 ? std::max(1e-12, std::sqrt(var / total)) : 1.0;
  // −log p in the log domain: the Gaussian tails stay exact far out (no uniform floor), so two
  // labels compare across the partial-volume band between them as their Gaussians would.
  m.energy.resize(bins);
  std::vector<double> r(mixture.size());
  for (int k = 0; k < bins; ++k) {
    const double x = lo + (hi - lo) * k / (bins - 1);
    const double log_p =
        mixture.empty() ? -1e30 : Responsibilities(x, mixture.data(), mixture.size(), r.data());
    m.energy[k] = static_cast<float>(std::min(1e30, -log_p - kHalfLog2Pi));
  }
  return m;
}

IntensityModel FitMixture(int32_t label, std::vector<float>* values, double lo, double hi,
                          double floor, int max_components, const DensityOptions& options) {
  return TabulateMixture(label,
                         FitGaussianMixture(*values, lo, hi, floor, max_components, options.bins),
                         lo, hi, options.bins);
}

std::vector<GaussianComponent> ReweightClasses(const std::vector<GaussianComponent>& classes,
                                               const std::vector<float>& values,
                                               double min_weight) {
  std::vector<GaussianComponent> out = classes;
  if (classes.empty()) return out;
  const size_t nc = classes.size();
  // Responsibilities with each class's constant part once (log w - log σ - log √2π), not per
  // value: one exponential per value and class (every value of every region, each
  // re-estimation).
  std::vector<double> w(nc, 0.0), r(nc), constant(nc), inv_sigma(nc);
  for (size_t c = 0; c < nc; ++c) {
    constant[c] = std::log(classes[c].weight) - std::log(classes[c].sigma) - kHalfLog2Pi;
    inv_sigma[c] = 1.0 / classes[c].sigma;
  }
  for (const float v : values) {
    double mx = -std::numeric_limits<double>::infinity();
    for (size_t c = 0; c < nc; ++c) {
      const double z = (v - classes[c].mean) * inv_sigma[c];
      r[c] = constant[c] - 0.5 * z * z;
      mx = std::max(mx, r[c]);
    }
    double sum = 0;
    for (size_t c = 0; c < nc; ++c) sum += (r[c] = std::exp(r[c] - mx));
    const double inv = 1.0 / sum;
    for (size_t c = 0; c < nc; ++c) w[c] += r[c] * inv;
  }
  const double n = static_cast<double>(values.size());
  double total = 0;
  for (size_t c = 0; c < classes.size(); ++c) {
    out[c].weight = std::max(min_weight, n > 0 ? w[c] / n : 1.0 / classes.size());
    total += out[c].weight;
  }
  for (GaussianComponent& c : out) c.weight /= total;
  return out;
}

double NoiseSigma(const volume::Volume& image, int64_t max_samples) {
  const auto& f = image.frame;
  if (f.size[0] < 2 || image.voxels.size() != f.num_voxels()) return 0;
  const int64_t pairs = static_cast<int64_t>(f.size[0] - 1) * f.size[1] * f.size[2];
  const int64_t stride = std::max<int64_t>(1, (pairs + max_samples - 1) / max_samples);
  std::vector<float> d;
  d.reserve(static_cast<size_t>(std::min(pairs, max_samples) + 1));
  for (int64_t p = 0; p < pairs; p += stride) {
    const int64_t i = p % (f.size[0] - 1), row = p / (f.size[0] - 1);
    const size_t o = static_cast<size_t>(row * f.size[0] + i);
    d.push_back(image.voxels[o + 1] - image.voxels[o]);
  }
  const double med = Median(&d);
  return RobustSigma(&d, med) / std::sqrt(2.0);
}

}  // namespace ddm::engine

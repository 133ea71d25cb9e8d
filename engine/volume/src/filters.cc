// Image filters on ddm::volume images: a direct separable Gaussian, ITK's recursive ones.
#include "ddm/volume/filters.h"

#include <itkGradientMagnitudeRecursiveGaussianImageFilter.h>
#include <itkImage.h>
#include <itkImportImageFilter.h>
#include <itkSmoothingRecursiveGaussianImageFilter.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <vector>

#include "absl/strings/str_cat.h"

namespace ddm::volume {

namespace {

using ItkImage = itk::Image<float, 3>;

// The direct Gaussian's reach (taps out to ±4σ: the tails left out weigh 6e-5) and the widest
// σ it takes, in voxels (beyond: ITK's recursive filter).
constexpr double kTapsPerSigma = 4.0;
constexpr double kMaxFirSigma = 8.0;

// A zero-copy ITK view of `image`.
itk::ImportImageFilter<float, 3>::Pointer Import(const Volume& image) {
  auto import = itk::ImportImageFilter<float, 3>::New();
  ItkImage::RegionType region;
  double spacing[3], origin[3];
  for (int a = 0; a < 3; ++a) {
    region.SetSize(a, image.frame.size[a]);
    spacing[a] = image.frame.spacing[a];
    origin[a] = image.frame.origin[a];
  }
  ItkImage::DirectionType direction;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) direction[r][c] = image.frame.direction[3 * r + c];
  }
  import->SetRegion(region);
  import->SetSpacing(spacing);
  import->SetOrigin(origin);
  import->SetDirection(direction);
  import->SetImportPointer(const_cast<float*>(image.voxels.data()), image.voxels.size(), false);
  return import;
}

template <typename Filter>
absl::StatusOr<Volume> Apply(const Volume& image, double sigma_mm, const char* what,
                             const std::function<bool()>& stop) {
  if (!std::isfinite(sigma_mm) || sigma_mm <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, ": sigma must be > 0 mm (got ", sigma_mm, ")"));
  }
  if (absl::Status s = image.frame.Validate("image"); !s.ok()) return s;
  if (image.voxels.size() != image.frame.num_voxels()) {
    return absl::InvalidArgumentError(absl::StrCat(what, ": voxel count does not match size"));
  }
  auto import = Import(image);
  auto filter = Filter::New();
  filter->SetInput(import->GetOutput());
  filter->SetSigma(sigma_mm);
  filter->SetNumberOfWorkUnits(1);
  if (stop) {
    Filter* raw = filter.GetPointer();
    filter->AddObserver(itk::ProgressEvent(), [raw, &stop](const itk::EventObject&) {
      if (stop()) raw->AbortGenerateDataOn();  // ITK throws ProcessAborted at its next report.
    });
  }
  try {
    filter->Update();
  } catch (const itk::ProcessAborted&) {
    return absl::CancelledError(absl::StrCat(what, ": stopped"));
  } catch (const itk::ExceptionObject& e) {
    if (stop && stop()) return absl::CancelledError(absl::StrCat(what, ": stopped"));
    return absl::InternalError(absl::StrCat(what, ": ", e.GetDescription()));
  }
  Volume out;
  out.frame = image.frame;
  const float* buffer = filter->GetOutput()->GetBufferPointer();
  out.voxels.assign(buffer, buffer + image.voxels.size());
  return out;
}

}  // namespace

absl::StatusOr<Volume> GradientMagnitude(const Volume& image, double sigma_mm,
                                         const std::function<bool()>& stop) {
  return Apply<itk::GradientMagnitudeRecursiveGaussianImageFilter<ItkImage, ItkImage>>(
      image, sigma_mm, "gradient magnitude", stop);
}

namespace {

// Taps of a sampled Gaussian of `sigma` voxels out to ±4σ (at least ±1), normalised to 1.
std::vector<float> GaussianTaps(double sigma) {
  const int r = std::max(1, static_cast<int>(std::ceil(kTapsPerSigma * sigma)));
  std::vector<double> w(2 * r + 1);
  double sum = 0;
  for (int k = -r; k <= r; ++k) {
    sum += w[k + r] = sigma > 0 ? std::exp(-0.5 * (k / sigma) * (k / sigma)) : (k == 0 ? 1 : 0);
  }
  std::vector<float> taps(w.size());
  for (size_t k = 0; k < w.size(); ++k) taps[k] = static_cast<float>(w[k] / sum);
  return taps;
}

// out = in convolved with `taps` along `axis` (0: x, contiguous), the border voxels repeated
// beyond the image. Each output line is a sum of whole input lines (rows, or slices for z)
// scaled by a tap, so the inner loops run over contiguous voxels. False once `stop` says so.
bool SmoothAxis(const float* in, float* out, const std::array<int, 3>& n, int axis,
                const std::vector<float>& taps, const std::function<bool()>& stop) {
  const int r = static_cast<int>(taps.size() / 2);
  const size_t nx = n[0], ny = n[1], nz = n[2];
  const size_t slice = nx * ny;
  if (axis == 0) {
    std::vector<float> pad(nx + 2 * r);
    for (size_t z = 0; z < nz; ++z) {
      if (stop && stop()) return false;
      for (size_t y = 0; y < ny; ++y) {
        const float* src = in + z * slice + y * nx;
        float* dst = out + z * slice + y * nx;
        std::fill(pad.begin(), pad.begin() + r, src[0]);
        std::copy(src, src + nx, pad.begin() + r);
        std::fill(pad.begin() + r + nx, pad.end(), src[nx - 1]);
        std::fill(dst, dst + nx, 0.0f);
        for (int k = 0; k <= 2 * r; ++k) {
          const float w = taps[k];
          const float* p = pad.data() + k;
          for (size_t i = 0; i < nx; ++i) dst[i] += w * p[i];
        }
      }
    }
    return true;
  }
  const size_t lines = axis == 1 ? ny : nz;      // Lines along the axis, per block.
  const size_t length = axis == 1 ? nx : slice;  // Voxels per line.
  const size_t blocks = axis == 1 ? nz : 1;
  for (size_t b = 0; b < blocks; ++b) {
    const float* base = in + b * slice;
    float* out_base = out + b * slice;
    for (size_t l = 0; l < lines; ++l) {
      if (stop && (axis == 2 || l == 0) && stop()) return false;
      float* dst = out_base + l * length;
      std::fill(dst, dst + length, 0.0f);
      for (int k = -r; k <= r; ++k) {
        const int64_t at =
            std::clamp<int64_t>(static_cast<int64_t>(l) + k, 0, static_cast<int64_t>(lines) - 1);
        const float w = taps[k + r];
        const float* src = base + at * length;
        for (size_t i = 0; i < length; ++i) dst[i] += w * src[i];
      }
    }
  }
  return true;
}

}  // namespace

absl::StatusOr<Volume> GaussianSmooth(const Volume& image, double sigma_mm,
                                      const std::function<bool()>& stop) {
  if (!std::isfinite(sigma_mm) || sigma_mm <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("gaussian smoothing: sigma must be > 0 mm (got ", sigma_mm, ")"));
  }
  if (absl::Status s = image.frame.Validate("image"); !s.ok()) return s;
  if (image.voxels.size() != image.frame.num_voxels()) {
    return absl::InvalidArgumentError("gaussian smoothing: voxel count does not match size");
  }
  std::array<std::vector<float>, 3> taps;
  for (int a = 0; a < 3; ++a) {
    const double sigma = sigma_mm / image.frame.spacing[a];
    // A wide kernel costs its width per voxel: ITK's recursive filter costs the same for any σ.
    if (sigma > kMaxFirSigma) {
      return Apply<itk::SmoothingRecursiveGaussianImageFilter<ItkImage, ItkImage>>(
          image, sigma_mm, "gaussian smoothing", stop);
    }
    taps[a] = GaussianTaps(sigma);
  }
  const std::array<int, 3> n = {image.frame.size[0], image.frame.size[1], image.frame.size[2]};
  Volume out;
  out.frame = image.frame;
  out.voxels.resize(image.voxels.size());
  std::vector<float> tmp(image.voxels.size());
  if (!SmoothAxis(image.voxels.data(), out.voxels.data(), n, 0, taps[0], stop) ||
      !SmoothAxis(out.voxels.data(), tmp.data(), n, 1, taps[1], stop) ||
      !SmoothAxis(tmp.data(), out.voxels.data(), n, 2, taps[2], stop)) {
    return absl::CancelledError("gaussian smoothing: stopped");
  }
  return out;
}

}  // namespace ddm::volume

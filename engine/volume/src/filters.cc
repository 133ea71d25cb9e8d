// ITK filters on ddm::volume images.
#include "ddm/volume/filters.h"

#include <itkGradientMagnitudeRecursiveGaussianImageFilter.h>
#include <itkImage.h>
#include <itkImportImageFilter.h>
#include <itkSmoothingRecursiveGaussianImageFilter.h>

#include <algorithm>
#include <cmath>
#include <functional>

#include "absl/strings/str_cat.h"

namespace ddm::volume {

namespace {

using ItkImage = itk::Image<float, 3>;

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

absl::StatusOr<Volume> GaussianSmooth(const Volume& image, double sigma_mm,
                                      const std::function<bool()>& stop) {
  return Apply<itk::SmoothingRecursiveGaussianImageFilter<ItkImage, ItkImage>>(
      image, sigma_mm, "gaussian smoothing", stop);
}

}  // namespace ddm::volume

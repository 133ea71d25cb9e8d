// Slice overlays rendered in memory and written with ITK's PNG writer.
#include "ddm/volume/overlay.h"

#include <itkImage.h>
#include <itkImageFileWriter.h>
#include <itkPNGImageIO.h>
#include <itkRGBPixel.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "absl/strings/str_cat.h"

namespace ddm::volume {

std::array<uint8_t, 3> DefaultColour(int32_t label) {
  static const std::array<uint8_t, 3> kPalette[] = {
      {230, 25, 75},  {60, 180, 75},  {255, 225, 25}, {0, 130, 200},  {245, 130, 48},
      {145, 30, 180}, {70, 240, 240}, {240, 50, 230}, {210, 245, 60}, {250, 190, 212}};
  return kPalette[static_cast<uint32_t>(label - 1) % 10];
}

absl::Status WriteOverlayPng(const std::string& path, const Volume& image, const LabelImage& labels,
                             int axis, const std::vector<LabelColour>& colours) {
  if (axis < 0 || axis > 2) return absl::InvalidArgumentError("overlay axis must be 0, 1 or 2");
  if (!image.frame.SameGrid(labels.frame)) {
    return absl::InvalidArgumentError("overlay: the label image is not on the volume's grid");
  }
  const ImageFrame& f = image.frame;
  // In-plane axes: u horizontal, v vertical.
  const int u = axis == 0 ? 1 : 0, v = axis == 2 ? 1 : 2;
  const int w = f.size[axis] / 2;
  auto offset = [&](int a, int b) {
    int idx[3];
    idx[axis] = w;
    idx[u] = a;
    idx[v] = b;
    return f.Offset(idx[0], idx[1], idx[2]);
  };
  std::vector<float> values;
  values.reserve(static_cast<size_t>(f.size[u]) * f.size[v]);
  for (int b = 0; b < f.size[v]; ++b) {
    for (int a = 0; a < f.size[u]; ++a) values.push_back(image.voxels[offset(a, b)]);
  }
  std::vector<float> sorted = values;
  auto quantile = [&](double q) {
    auto it = sorted.begin() + static_cast<ptrdiff_t>(q * (sorted.size() - 1));
    std::nth_element(sorted.begin(), it, sorted.end());
    return *it;
  };
  const float lo = quantile(0.01), hi = std::max(quantile(0.99), lo + 1e-6f);
  auto colour_of = [&](int32_t label) {
    for (const LabelColour& c : colours) {
      if (c.label == label) return c.rgb;
    }
    return DefaultColour(label);
  };
  // Square pixels at the smaller in-plane spacing, magnified to about 512 pixels across.
  const double extent = std::max(f.size[u] * f.spacing[u], f.size[v] * f.spacing[v]);
  const double px = std::min(std::min(f.spacing[u], f.spacing[v]), extent / 512);
  const int width = std::max(1, static_cast<int>(std::lround(f.size[u] * f.spacing[u] / px)));
  const int height = std::max(1, static_cast<int>(std::lround(f.size[v] * f.spacing[v] / px)));
  using Pixel = itk::RGBPixel<unsigned char>;
  using Image2 = itk::Image<Pixel, 2>;
  auto out = Image2::New();
  Image2::RegionType region;
  region.SetSize({static_cast<itk::SizeValueType>(width), static_cast<itk::SizeValueType>(height)});
  out->SetRegions(region);
  out->Allocate();
  for (int y = 0; y < height; ++y) {
    const int b = std::min(f.size[v] - 1, static_cast<int>((height - 1 - y) * px / f.spacing[v]));
    for (int x = 0; x < width; ++x) {
      const int a = std::min(f.size[u] - 1, static_cast<int>(x * px / f.spacing[u]));
      const float g = (values[static_cast<size_t>(b) * f.size[u] + a] - lo) / (hi - lo);
      const auto grey = static_cast<unsigned char>(std::clamp(g, 0.0f, 1.0f) * 255);
      Pixel p;
      p.Set(grey, grey, grey);
      const int32_t l = labels.voxels[offset(a, b)];
      bool edge = false;
      int32_t other = l;
      const int na[4] = {a - 1, a + 1, a, a}, nb[4] = {b, b, b - 1, b + 1};
      for (int n = 0; n < 4; ++n) {
        if (na[n] < 0 || nb[n] < 0 || na[n] >= f.size[u] || nb[n] >= f.size[v]) continue;
        const int32_t m = labels.voxels[offset(na[n], nb[n])];
        if (m != l) {
          edge = true;
          other = m;
        }
      }
      if (edge) {
        const auto c = colour_of(l > 0 ? l : other);
        p.Set(c[0], c[1], c[2]);
      }
      out->SetPixel({x, y}, p);
    }
  }
  const std::string tmp = path + ".tmp.png";
  try {
    auto writer = itk::ImageFileWriter<Image2>::New();
    writer->SetImageIO(itk::PNGImageIO::New());
    writer->SetFileName(tmp);
    writer->SetInput(out);
    writer->Update();
  } catch (const itk::ExceptionObject& e) {
    std::remove(tmp.c_str());
    return absl::InternalError(absl::StrCat("cannot write ", path, ": ", e.GetDescription()));
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return absl::InternalError(absl::StrCat("cannot rename ", tmp, " to ", path));
  }
  return absl::OkStatus();
}

}  // namespace ddm::volume

// Slice overlays: reslices in patient orientation rendered in memory, written with ITK's PNG
// writer.
#include "ddm/volume/overlay.h"

#include <itkImage.h>
#include <itkImageFileWriter.h>
#include <itkPNGImageIO.h>
#include <itkRGBPixel.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "absl/strings/str_cat.h"

namespace ddm::volume {
namespace {

// A view's column and row directions (LPS unit axes with their signs).
void Axes(PatientView view, Point3* col, Point3* row) {
  switch (view) {
    case PatientView::kAxial:  // Patient's right on the left (+x: left), anterior up (+y: P).
      *col = {1, 0, 0};
      *row = {0, 1, 0};
      return;
    case PatientView::kCoronal:  // Right on the left, superior up (+z: S).
      *col = {1, 0, 0};
      *row = {0, 0, -1};
      return;
    case PatientView::kSagittal:  // Anterior on the left (+y: P), superior up.
      *col = {0, 1, 0};
      *row = {0, 0, -1};
      return;
  }
}

double Dot(const Point3& a, const Point3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

}  // namespace

std::array<uint8_t, 3> DefaultColour(int32_t label) {
  static const std::array<uint8_t, 3> kPalette[] = {
      {230, 25, 75},  {60, 180, 75},  {255, 225, 25}, {0, 130, 200},  {245, 130, 48},
      {145, 30, 180}, {70, 240, 240}, {240, 50, 230}, {210, 245, 60}, {250, 190, 212}};
  return kPalette[static_cast<uint32_t>(label - 1) % 10];
}

const char* PatientViewName(PatientView view) {
  switch (view) {
    case PatientView::kAxial:
      return "axial";
    case PatientView::kCoronal:
      return "coronal";
    case PatientView::kSagittal:
      return "sagittal";
  }
  return "";
}

int NormalAxis(PatientView view) {
  return view == PatientView::kAxial ? 2 : view == PatientView::kCoronal ? 1 : 0;
}

Point3 SliceGrid::Sample(double c, double r) const {
  Point3 p;
  for (int a = 0; a < 3; ++a) {
    p[a] = origin[a] + (c + 0.5) * spacing * col[a] + (r + 0.5) * spacing * row[a];
  }
  return p;
}

SliceGrid SliceGridOf(const ImageFrame& f, PatientView view, const Point3& through) {
  SliceGrid g;
  Axes(view, &g.col, &g.row);
  g.spacing = std::min({f.spacing[0], f.spacing[1], f.spacing[2]});
  // The box's corners (outer faces of the voxels) along the plane's two directions.
  double lo[2] = {std::numeric_limits<double>::max(), std::numeric_limits<double>::max()};
  double hi[2] = {std::numeric_limits<double>::lowest(), std::numeric_limits<double>::lowest()};
  for (int corner = 0; corner < 8; ++corner) {
    const Point3 p = f.IndexToPhysical((corner & 1) ? f.size[0] - 0.5 : -0.5,
                                       (corner & 2) ? f.size[1] - 0.5 : -0.5,
                                       (corner & 4) ? f.size[2] - 0.5 : -0.5);
    const double u = Dot(p, g.col), v = Dot(p, g.row);
    lo[0] = std::min(lo[0], u);
    hi[0] = std::max(hi[0], u);
    lo[1] = std::min(lo[1], v);
    hi[1] = std::max(hi[1], v);
  }
  g.width = std::max(1, static_cast<int>(std::ceil((hi[0] - lo[0]) / g.spacing - 1e-9)));
  g.height = std::max(1, static_cast<int>(std::ceil((hi[1] - lo[1]) / g.spacing - 1e-9)));
  // origin: u = lo[0], v = lo[1], and the normal coordinate of `through`.
  const int n = NormalAxis(view);
  for (int a = 0; a < 3; ++a) g.origin[a] = lo[0] * g.col[a] + lo[1] * g.row[a];
  g.origin[n] = through[n];
  return g;
}

namespace {

// The samples of `image` on `g` (trilinear, the nearest voxel in the half voxel beyond the
// centres' box), and for each the index of its nearest voxel (-1: outside the volume).
void Reslice(const Volume& image, const SliceGrid& g, std::vector<float>* values,
             std::vector<int64_t>* nearest) {
  const ImageFrame& f = image.frame;
  const size_t n = static_cast<size_t>(g.width) * g.height;
  values->assign(n, 0.0f);
  nearest->assign(n, -1);
  for (int r = 0; r < g.height; ++r) {
    for (int c = 0; c < g.width; ++c) {
      const Point3 p = g.Sample(c, r);
      const Point3 idx = f.PhysicalToIndex(p);
      bool in = true;
      for (int a = 0; a < 3; ++a) in &= idx[a] >= -0.5 && idx[a] < f.size[a] - 0.5;
      if (!in) continue;
      const size_t i = static_cast<size_t>(r) * g.width + c;
      (*values)[i] = SampleTrilinear(image, p, 0.0f);
      // Trilinear is defined between voxel centres; the half voxel beyond takes the nearest.
      int k[3];
      for (int a = 0; a < 3; ++a) {
        k[a] = std::clamp(static_cast<int>(std::lround(idx[a])), 0, f.size[a] - 1);
      }
      bool centre_box = true;
      for (int a = 0; a < 3; ++a) centre_box &= idx[a] >= 0 && idx[a] <= f.size[a] - 1;
      if (!centre_box) (*values)[i] = image.At(k[0], k[1], k[2]);
      (*nearest)[i] = static_cast<int64_t>(f.Offset(k[0], k[1], k[2]));
    }
  }
}

}  // namespace

std::array<float, 2> DisplayWindow(const Volume& image) {
  // Every k-th voxel: about 2^20 of them.
  const size_t n = image.voxels.size();
  const size_t step = std::max<size_t>(1, n >> 20);
  std::vector<float> v;
  v.reserve(n / step + 1);
  for (size_t i = 0; i < n; i += step) v.push_back(image.voxels[i]);
  if (v.empty()) return {0, 1};
  auto quantile = [&](double q) {
    auto it = v.begin() + static_cast<ptrdiff_t>(q * (v.size() - 1));
    std::nth_element(v.begin(), it, v.end());
    return *it;
  };
  const float lo = quantile(0.01);
  return {lo, std::max(quantile(0.99), lo + 1e-6f)};
}

GreySlice RenderGreySlice(const Volume& image, PatientView view, const Point3& through,
                          const std::array<float, 2>& window) {
  GreySlice out;
  out.grid = SliceGridOf(image.frame, view, through);
  std::vector<float> values;
  std::vector<int64_t> nearest;
  Reslice(image, out.grid, &values, &nearest);
  out.grey.resize(values.size());
  const float lo = window[0], span = std::max(window[1] - window[0], 1e-6f);
  for (size_t i = 0; i < values.size(); ++i) {
    const float t = nearest[i] < 0 ? 0.0f : std::clamp((values[i] - lo) / span, 0.0f, 1.0f);
    out.grey[i] = static_cast<uint8_t>(std::lround(255 * t));
  }
  return out;
}

absl::StatusOr<RgbImage> RenderOverlay(const Volume& image, const LabelImage& labels,
                                       PatientView view, const Point3& through,
                                       const OverlayOptions& options) {
  if (!image.frame.SameGrid(labels.frame)) {
    return absl::InvalidArgumentError("overlay: the label image is not on the volume's grid");
  }
  const SliceGrid g = SliceGridOf(image.frame, view, through);
  const size_t n = static_cast<size_t>(g.width) * g.height;
  std::vector<float> values;
  std::vector<int64_t> nearest;
  Reslice(image, g, &values, &nearest);
  std::vector<int32_t> label(n, -1);  // -1: outside the volume.
  std::vector<float> inside;
  inside.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    if (nearest[i] < 0) continue;
    label[i] = labels.voxels[nearest[i]];
    inside.push_back(values[i]);
  }
  float lo = 0, hi = 1;
  if (!inside.empty()) {
    auto quantile = [&](double q) {
      auto it = inside.begin() + static_cast<ptrdiff_t>(q * (inside.size() - 1));
      std::nth_element(inside.begin(), it, inside.end());
      return *it;
    };
    lo = quantile(0.01);
    hi = std::max(quantile(0.99), lo + 1e-6f);
  }
  auto colour_of = [&](int32_t l) {
    for (const LabelColour& c : options.colours) {
      if (c.label == l) return c.rgb;
    }
    return DefaultColour(l);
  };
  const int longest = std::max(g.width, g.height);
  const int m = options.target_pixels > 0 ? std::max(1, options.target_pixels / longest) : 1;
  RgbImage out;
  out.width = g.width * m;
  out.height = g.height * m;
  out.rgb.assign(static_cast<size_t>(out.width) * out.height * 3, 0);
  for (int r = 0; r < g.height; ++r) {
    for (int c = 0; c < g.width; ++c) {
      const size_t i = static_cast<size_t>(r) * g.width + c;
      if (label[i] < 0) continue;  // Outside: black.
      const float gv = (values[i] - lo) / (hi - lo);
      const auto grey = static_cast<uint8_t>(std::clamp(gv, 0.0f, 1.0f) * 255);
      std::array<uint8_t, 3> px = {grey, grey, grey};
      const int32_t l = label[i];
      int32_t other = l;
      bool edge = false;
      const int nc[4] = {c - 1, c + 1, c, c}, nr[4] = {r, r, r - 1, r + 1};
      for (int k = 0; k < 4; ++k) {
        if (nc[k] < 0 || nr[k] < 0 || nc[k] >= g.width || nr[k] >= g.height) continue;
        const int32_t o = label[static_cast<size_t>(nr[k]) * g.width + nc[k]];
        if (o >= 0 && o != l) {
          edge = true;
          other = o;
        }
      }
      if (edge) px = colour_of(l > 0 ? l : other);
      for (int y = r * m; y < (r + 1) * m; ++y) {
        for (int x = c * m; x < (c + 1) * m; ++x) {
          const size_t o = 3 * (static_cast<size_t>(y) * out.width + x);
          out.rgb[o] = px[0];
          out.rgb[o + 1] = px[1];
          out.rgb[o + 2] = px[2];
        }
      }
    }
  }
  // Seeds: a yellow ring (about one output pixel wide) where the plane cuts each ball.
  const int axis = NormalAxis(view);
  const double px_mm = g.spacing / m;
  for (const SeedMark& s : options.seeds) {
    const double d = s.center[axis] - through[axis];
    if (!(std::fabs(d) < s.radius)) continue;
    const double rho = std::sqrt(s.radius * s.radius - d * d);
    // The centre in output pixels (continuous).
    const double cu = (Dot(s.center, g.col) - Dot(g.origin, g.col)) / px_mm;
    const double cv = (Dot(s.center, g.row) - Dot(g.origin, g.row)) / px_mm;
    const double rp = rho / px_mm;
    const int x0 = std::max(0, static_cast<int>(std::floor(cu - rp - 2)));
    const int x1 = std::min(out.width - 1, static_cast<int>(std::ceil(cu + rp + 2)));
    const int y0 = std::max(0, static_cast<int>(std::floor(cv - rp - 2)));
    const int y1 = std::min(out.height - 1, static_cast<int>(std::ceil(cv + rp + 2)));
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        const double dist = std::hypot(x + 0.5 - cu, y + 0.5 - cv);
        if (std::fabs(dist - rp) > 0.75) continue;
        const size_t o = 3 * (static_cast<size_t>(y) * out.width + x);
        out.rgb[o] = 255;
        out.rgb[o + 1] = 255;
        out.rgb[o + 2] = 0;
      }
    }
  }
  return out;
}

absl::Status WritePng(const std::string& path, const RgbImage& picture) {
  using Pixel = itk::RGBPixel<unsigned char>;
  using Image2 = itk::Image<Pixel, 2>;
  auto out = Image2::New();
  Image2::RegionType region;
  region.SetSize({static_cast<itk::SizeValueType>(std::max(1, picture.width)),
                  static_cast<itk::SizeValueType>(std::max(1, picture.height))});
  out->SetRegions(region);
  out->Allocate();
  Pixel black;
  black.Fill(0);
  out->FillBuffer(black);
  for (int y = 0; y < picture.height; ++y) {
    for (int x = 0; x < picture.width; ++x) {
      const auto c = picture.At(x, y);
      Pixel p;
      p.Set(c[0], c[1], c[2]);
      out->SetPixel({x, y}, p);
    }
  }
  const std::string tmp = path + ".tmp.png";
  try {
    auto writer = itk::ImageFileWriter<Image2>::New();
    auto io = itk::PNGImageIO::New();
    // zlib's fastest level: a noisy slice compresses little better at the default, for 4× the
    // time.
    io->SetCompressionLevel(1);
    writer->SetImageIO(io);
    writer->SetUseCompression(true);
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

absl::Status WriteOverlayPng(const std::string& path, const Volume& image, const LabelImage& labels,
                             PatientView view, const Point3& through,
                             const OverlayOptions& options) {
  auto picture = RenderOverlay(image, labels, view, through, options);
  if (!picture.ok()) return picture.status();
  return WritePng(path, *picture);
}

absl::Status WriteMontagePng(const std::string& path, const Volume& image, const LabelImage& labels,
                             const Point3& through, const Point3& lo, const Point3& hi,
                             int per_view, int tile_pixels, const OverlayOptions& options) {
  per_view = std::max(1, per_view);
  constexpr int kGap = 4;
  OverlayOptions o = options;
  o.target_pixels = tile_pixels;
  std::vector<std::vector<RgbImage>> tiles(3);
  int width = 0, height = 0;
  const PatientView views[3] = {PatientView::kAxial, PatientView::kCoronal, PatientView::kSagittal};
  for (int v = 0; v < 3; ++v) {
    const int axis = NormalAxis(views[v]);
    int row_width = 0, row_height = 0;
    for (int k = 0; k < per_view; ++k) {
      Point3 p = through;
      p[axis] = lo[axis] + (hi[axis] - lo[axis]) * (k + 1.0) / (per_view + 1.0);
      auto tile = RenderOverlay(image, labels, views[v], p, o);
      if (!tile.ok()) return tile.status();
      row_width += tile->width + (k > 0 ? kGap : 0);
      row_height = std::max(row_height, tile->height);
      tiles[v].push_back(*std::move(tile));
    }
    width = std::max(width, row_width);
    height += row_height + (v > 0 ? kGap : 0);
  }
  RgbImage montage;
  montage.width = width;
  montage.height = height;
  montage.rgb.assign(static_cast<size_t>(width) * height * 3, 0);
  int y0 = 0;
  for (int v = 0; v < 3; ++v) {
    int x0 = 0, row_height = 0;
    for (const RgbImage& t : tiles[v]) {
      for (int y = 0; y < t.height; ++y) {
        std::copy_n(&t.rgb[3 * static_cast<size_t>(y) * t.width], 3 * t.width,
                    &montage.rgb[3 * (static_cast<size_t>(y0 + y) * width + x0)]);
      }
      x0 += t.width + kGap;
      row_height = std::max(row_height, t.height);
    }
    y0 += row_height + kGap;
  }
  return WritePng(path, montage);
}

}  // namespace ddm::volume

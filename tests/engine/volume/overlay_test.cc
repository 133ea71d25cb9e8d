// Overlays in patient orientation: on a volume whose direction matrix permutes and flips the
// axes (and one tilted besides), each view's label boundaries are where an independent reslice
// (ITK's ResampleImageFilter on the plane the convention names) puts them, within one pixel; a
// label on the patient's left, anterior and superior shows on the image's right (axial, coronal),
// top (axial: anterior; coronal, sagittal: superior) and left (sagittal: anterior); pixels are
// square at the physical aspect ratio; seeds are drawn where the plane cuts them.
#include "ddm/volume/overlay.h"

#include <itkImage.h>
#include <itkNearestNeighborInterpolateImageFunction.h>
#include <itkResampleImageFilter.h>

#include <cmath>
#include <map>

#include "gtest/gtest.h"

namespace ddm::volume {
namespace {

// An anisotropic volume whose index axes are (−z, +x, −y) in LPS, optionally tilted: label 1 a
// ball near the centre, label 2 boxes on its patient's left (+x), anterior (−y) and superior
// (+z) sides.
struct Case {
  Volume image;
  LabelImage labels;
};

Case MakeCase(double tilt) {
  Case c;
  ImageFrame f;
  f.size = {36, 44, 30};
  f.spacing = {1.2, 0.9, 1.5};
  f.origin = {-20, 25, 30};
  // Columns: i → −z, j → +x, k → −y; then a rotation by `tilt` about the y axis.
  const double ct = std::cos(tilt), st = std::sin(tilt);
  const double base[3][3] = {{0, 1, 0}, {0, 0, -1}, {-1, 0, 0}};  // Row-major, columns = axes.
  const double rot[3][3] = {{ct, 0, st}, {0, 1, 0}, {-st, 0, ct}};
  for (int r = 0; r < 3; ++r) {
    for (int col = 0; col < 3; ++col) {
      double v = 0;
      for (int k = 0; k < 3; ++k) v += rot[r][k] * base[k][col];
      f.direction[3 * r + col] = v;
    }
  }
  c.image.frame = c.labels.frame = f;
  c.image.voxels.assign(f.num_voxels(), 0);
  c.labels.voxels.assign(f.num_voxels(), 0);
  const Point3 centre = f.IndexToPhysical(17.5, 21.5, 14.5);
  for (int k = 0; k < f.size[2]; ++k) {
    for (int j = 0; j < f.size[1]; ++j) {
      for (int i = 0; i < f.size[0]; ++i) {
        const Point3 p = f.IndexToPhysical(i, j, k);
        const double dx = p[0] - centre[0], dy = p[1] - centre[1], dz = p[2] - centre[2];
        int32_t l = 0;
        if (dx * dx + dy * dy + dz * dz < 9 * 9) l = 1;
        // Label 2: a box in each central plane, on the side the convention names: left and
        // anterior (axial), left and superior (coronal), anterior and superior (sagittal).
        auto in = [](double v, double a, double b) { return v > a && v < b; };
        if ((in(dx, 4, 14) && in(dy, -14, -4) && in(dz, -2, 2)) ||
            (in(dx, 4, 14) && in(dy, -2, 2) && in(dz, 4, 14)) ||
            (in(dx, -2, 2) && in(dy, -14, -4) && in(dz, 4, 14))) {
          l = 2;
        }
        c.labels.At(i, j, k) = l;
        c.image.At(i, j, k) = 50.0f + 70.0f * l + 0.3f * static_cast<float>(i + j + k);
      }
    }
  }
  return c;
}

// The convention, written out again: (column, row) directions of each view in LPS.
void ViewAxes(PatientView view, Point3* col, Point3* row, Point3* normal) {
  switch (view) {
    case PatientView::kAxial:
      *col = {1, 0, 0}, *row = {0, 1, 0}, *normal = {0, 0, 1};
      return;
    case PatientView::kCoronal:
      *col = {1, 0, 0}, *row = {0, 0, -1}, *normal = {0, 1, 0};
      return;
    case PatientView::kSagittal:
      *col = {0, 1, 0}, *row = {0, 0, -1}, *normal = {1, 0, 0};
      return;
  }
}

using LabelMap = std::vector<int32_t>;  // width × height, -1 outside.

// ITK's reslice of the labels on the view's plane through `through`: the volume's box corners
// give the plane's extent, samples are the smallest spacing apart.
LabelMap ItkReslice(const Case& c, PatientView view, const Point3& through, int* width,
                    int* height) {
  using Image3 = itk::Image<int32_t, 3>;
  const ImageFrame& f = c.labels.frame;
  auto in = Image3::New();
  Image3::RegionType region;
  region.SetSize({static_cast<itk::SizeValueType>(f.size[0]),
                  static_cast<itk::SizeValueType>(f.size[1]),
                  static_cast<itk::SizeValueType>(f.size[2])});
  in->SetRegions(region);
  in->Allocate();
  std::copy(c.labels.voxels.begin(), c.labels.voxels.end(), in->GetBufferPointer());
  Image3::SpacingType spacing;
  Image3::PointType origin;
  Image3::DirectionType direction;
  for (int a = 0; a < 3; ++a) {
    spacing[a] = f.spacing[a];
    origin[a] = f.origin[a];
    for (int b = 0; b < 3; ++b) direction[a][b] = f.direction[3 * a + b];
  }
  in->SetSpacing(spacing);
  in->SetOrigin(origin);
  in->SetDirection(direction);
  Point3 col, row, normal;
  ViewAxes(view, &col, &row, &normal);
  const double s = std::min({f.spacing[0], f.spacing[1], f.spacing[2]});
  double lo[2] = {1e300, 1e300}, hi[2] = {-1e300, -1e300};
  for (int corner = 0; corner < 8; ++corner) {
    const Point3 p = f.IndexToPhysical((corner & 1) ? f.size[0] - 0.5 : -0.5,
                                       (corner & 2) ? f.size[1] - 0.5 : -0.5,
                                       (corner & 4) ? f.size[2] - 0.5 : -0.5);
    const double u = p[0] * col[0] + p[1] * col[1] + p[2] * col[2];
    const double v = p[0] * row[0] + p[1] * row[1] + p[2] * row[2];
    lo[0] = std::min(lo[0], u), hi[0] = std::max(hi[0], u);
    lo[1] = std::min(lo[1], v), hi[1] = std::max(hi[1], v);
  }
  *width = static_cast<int>(std::ceil((hi[0] - lo[0]) / s - 1e-9));
  *height = static_cast<int>(std::ceil((hi[1] - lo[1]) / s - 1e-9));
  const double t = through[0] * normal[0] + through[1] * normal[1] + through[2] * normal[2];
  auto resample = itk::ResampleImageFilter<Image3, Image3>::New();
  resample->SetInput(in);
  resample->SetInterpolator(itk::NearestNeighborInterpolateImageFunction<Image3>::New());
  resample->SetDefaultPixelValue(-1);
  Image3::SizeType size = {
      {static_cast<itk::SizeValueType>(*width), static_cast<itk::SizeValueType>(*height), 1}};
  resample->SetSize(size);
  Image3::SpacingType out_spacing;
  out_spacing.Fill(s);
  resample->SetOutputSpacing(out_spacing);
  Image3::PointType out_origin;
  Image3::DirectionType out_direction;
  for (int a = 0; a < 3; ++a) {
    out_origin[a] = (lo[0] + 0.5 * s) * col[a] + (lo[1] + 0.5 * s) * row[a] + t * normal[a];
    out_direction[a][0] = col[a];
    out_direction[a][1] = row[a];
    out_direction[a][2] = normal[a];
  }
  resample->SetOutputOrigin(out_origin);
  resample->SetOutputDirection(out_direction);
  resample->Update();
  const int32_t* out = resample->GetOutput()->GetBufferPointer();
  return LabelMap(out, out + static_cast<size_t>(*width) * *height);
}

// Pixels on a boundary (a 4-neighbour inside the volume with another label), by the label drawn
// there (the label, or the other side's when it is 0).
std::map<std::pair<int, int>, int32_t> Boundaries(const LabelMap& m, int w, int h) {
  std::map<std::pair<int, int>, int32_t> out;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const int32_t l = m[y * w + x];
      if (l < 0) continue;
      const int nx[4] = {x - 1, x + 1, x, x}, ny[4] = {y, y, y - 1, y + 1};
      for (int k = 0; k < 4; ++k) {
        if (nx[k] < 0 || ny[k] < 0 || nx[k] >= w || ny[k] >= h) continue;
        const int32_t o = m[ny[k] * w + nx[k]];
        if (o >= 0 && o != l) out[{x, y}] = l > 0 ? l : o;
      }
    }
  }
  return out;
}

TEST(OverlayTest, ViewsMatchAnIndependentResliceAndFaceTheConventionalWay) {
  for (const double tilt : {0.0, 0.2}) {
    const Case c = MakeCase(tilt);
    const Point3 through = c.labels.frame.IndexToPhysical(17.5, 21.5, 14.5);
    OverlayOptions o;
    o.colours = {{1, {255, 0, 0}}, {2, {0, 255, 0}}};
    o.target_pixels = 0;  // One pixel per sample.
    for (const PatientView view :
         {PatientView::kAxial, PatientView::kCoronal, PatientView::kSagittal}) {
      SCOPED_TRACE(testing::Message() << PatientViewName(view) << " tilt " << tilt);
      auto ours = RenderOverlay(c.image, c.labels, view, through, o);
      ASSERT_TRUE(ours.ok()) << ours.status();
      int w = 0, h = 0;
      const LabelMap itk = ItkReslice(c, view, through, &w, &h);
      ASSERT_EQ(ours->width, w);
      ASSERT_EQ(ours->height, h);
      std::map<std::pair<int, int>, int32_t> mine;
      for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
          const auto p = ours->At(x, y);
          if (p == std::array<uint8_t, 3>{255, 0, 0}) mine[{x, y}] = 1;
          if (p == std::array<uint8_t, 3>{0, 255, 0}) mine[{x, y}] = 2;
        }
      }
      const auto theirs = Boundaries(itk, w, h);
      ASSERT_GT(theirs.size(), 20u);
      // Each boundary pixel of one within one pixel of the other's, same label.
      auto near = [](const std::map<std::pair<int, int>, int32_t>& set, int x, int y, int32_t l) {
        for (int dy = -1; dy <= 1; ++dy) {
          for (int dx = -1; dx <= 1; ++dx) {
            auto it = set.find({x + dx, y + dy});
            if (it != set.end() && it->second == l) return true;
          }
        }
        return false;
      };
      int missing = 0, extra = 0;
      for (const auto& [xy, l] : theirs) missing += !near(mine, xy.first, xy.second, l);
      for (const auto& [xy, l] : mine) extra += !near(theirs, xy.first, xy.second, l);
      EXPECT_EQ(missing, 0) << "of " << theirs.size();
      EXPECT_EQ(extra, 0) << "of " << mine.size();
      // Label 2 (left, anterior, superior of the ball) where the convention puts it.
      double sx = 0, sy = 0, bx = 0, by = 0;
      int n2 = 0, n1 = 0;
      for (const auto& [xy, l] : mine) {
        if (l == 2) sx += xy.first, sy += xy.second, ++n2;
        if (l == 1) bx += xy.first, by += xy.second, ++n1;
      }
      ASSERT_GT(n2, 0);
      ASSERT_GT(n1, 0);
      sx /= n2, sy /= n2, bx /= n1, by /= n1;
      if (view == PatientView::kAxial) {
        EXPECT_GT(sx, bx) << "the patient's left is on the image's right";
        EXPECT_LT(sy, by) << "anterior is up";
      } else if (view == PatientView::kCoronal) {
        EXPECT_GT(sx, bx) << "the patient's left is on the image's right";
        EXPECT_LT(sy, by) << "superior is up";
      } else {
        EXPECT_LT(sx, bx) << "anterior is on the left";
        EXPECT_LT(sy, by) << "superior is up";
      }
    }
  }
}

TEST(OverlayTest, SquarePixelsAtThePhysicalAspectRatioAndSeedsDrawn) {
  const Case c = MakeCase(0.0);
  const ImageFrame& f = c.labels.frame;
  const Point3 through = f.IndexToPhysical(17.5, 21.5, 14.5);
  OverlayOptions o;
  o.target_pixels = 0;
  o.seeds = {{through, 5.0, 1}};
  // Axial: x spans the j axis (44 × 0.9 mm), y the k axis (30 × 1.5 mm); 0.9 mm pixels.
  auto axial = RenderOverlay(c.image, c.labels, PatientView::kAxial, through, o);
  ASSERT_TRUE(axial.ok());
  EXPECT_EQ(axial->width, 44);
  EXPECT_EQ(axial->height, 50);  // 45 mm / 0.9 mm.
  // The seed's ring: white pixels about 5 mm (5.6 pixels) from the centre, none far from it.
  int white = 0, stray = 0;
  for (int y = 0; y < axial->height; ++y) {
    for (int x = 0; x < axial->width; ++x) {
      if (axial->At(x, y) != std::array<uint8_t, 3>{255, 255, 0}) continue;
      ++white;
      const double r = std::hypot(x + 0.5 - 22, y + 0.5 - 25) * 0.9;
      stray += std::fabs(r - 5) > 1.0;
    }
  }
  EXPECT_GT(white, 20);
  EXPECT_EQ(stray, 0);
  // A plane 6 mm off the seed's centre does not cut it.
  Point3 off = through;
  off[2] += 6;
  auto away = RenderOverlay(c.image, c.labels, PatientView::kAxial, off, o);
  ASSERT_TRUE(away.ok());
  for (size_t i = 0; i + 2 < away->rgb.size(); i += 3) {
    EXPECT_FALSE(away->rgb[i] == 255 && away->rgb[i + 1] == 255 && away->rgb[i + 2] == 0);
  }
  // Magnified by a whole factor towards target_pixels.
  o.target_pixels = 512;
  auto big = RenderOverlay(c.image, c.labels, PatientView::kAxial, through, o);
  ASSERT_TRUE(big.ok());
  EXPECT_EQ(big->width, 44 * 10);
  EXPECT_EQ(big->height, 50 * 10);
}

}  // namespace
}  // namespace ddm::volume

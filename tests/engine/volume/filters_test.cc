// The direct Gaussian smoothing: what a Gaussian must keep (constants, mass, the spread σ² per
// axis in physical units), agreement with ITK's recursive Gaussian on a noisy phantom, and the
// wide-σ fallback.
#include "ddm/volume/filters.h"

#include <itkImage.h>
#include <itkImportImageFilter.h>
#include <itkSmoothingRecursiveGaussianImageFilter.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "ddm/volume/phantoms.h"
#include "gtest/gtest.h"

namespace ddm::volume {
namespace {

Volume Blank(int nx, int ny, int nz, Point3 spacing, float value) {
  Volume v;
  v.frame.size = {nx, ny, nz};
  v.frame.spacing = spacing;
  v.voxels.assign(v.frame.num_voxels(), value);
  return v;
}

// ITK's recursive Gaussian of `image` (σ in mm), for comparison.
std::vector<float> ItkSmooth(const Volume& image, double sigma) {
  using Image = itk::Image<float, 3>;
  auto import = itk::ImportImageFilter<float, 3>::New();
  Image::RegionType region;
  double spacing[3];
  for (int a = 0; a < 3; ++a) {
    region.SetSize(a, image.frame.size[a]);
    spacing[a] = image.frame.spacing[a];
  }
  import->SetRegion(region);
  import->SetSpacing(spacing);
  import->SetImportPointer(const_cast<float*>(image.voxels.data()), image.voxels.size(), false);
  auto filter = itk::SmoothingRecursiveGaussianImageFilter<Image, Image>::New();
  filter->SetInput(import->GetOutput());
  filter->SetSigma(sigma);
  filter->Update();
  const float* p = filter->GetOutput()->GetBufferPointer();
  return std::vector<float>(p, p + image.voxels.size());
}

TEST(GaussianSmoothTest, AConstantStaysConstant) {
  const Volume v = Blank(17, 9, 5, {1, 0.5, 2}, 42.5f);
  auto s = GaussianSmooth(v, 1.5);
  ASSERT_TRUE(s.ok()) << s.status();
  for (const float x : s->voxels) ASSERT_NEAR(x, 42.5f, 1e-4);
}

TEST(GaussianSmoothTest, AnImpulseSpreadsAsAGaussianOfSigmaPerAxis) {
  // Anisotropic voxels: σ = 2 mm is 2, 4 and 0.8 voxels along x, y, z.
  const Point3 spacing = {1, 0.5, 2.5};
  Volume v = Blank(41, 61, 21, spacing, 0.0f);
  const int c[3] = {20, 30, 10};
  v.At(c[0], c[1], c[2]) = 1.0f;
  auto s = GaussianSmooth(v, 2.0);
  ASSERT_TRUE(s.ok()) << s.status();
  double mass = 0, m2[3] = {0, 0, 0};
  for (int k = 0; k < 21; ++k) {
    for (int j = 0; j < 61; ++j) {
      for (int i = 0; i < 41; ++i) {
        const double w = s->At(i, j, k);
        mass += w;
        const double d[3] = {(i - c[0]) * spacing[0], (j - c[1]) * spacing[1],
                             (k - c[2]) * spacing[2]};
        for (int a = 0; a < 3; ++a) m2[a] += w * d[a] * d[a];
      }
    }
  }
  EXPECT_NEAR(mass, 1.0, 1e-5);
  for (int a = 0; a < 3; ++a) {
    // The sampled Gaussian's variance: σ² to 0.2 % (0.8 voxels along z: 0.6396 voxel²).
    EXPECT_NEAR(m2[a] / mass, 4.0, 0.01) << "axis " << a;
  }
  // Symmetric about the impulse, and the peak where it was.
  EXPECT_FLOAT_EQ(s->At(c[0] - 3, c[1], c[2]), s->At(c[0] + 3, c[1], c[2]));
  EXPECT_FLOAT_EQ(s->At(c[0], c[1] - 5, c[2]), s->At(c[0], c[1] + 5, c[2]));
  EXPECT_FLOAT_EQ(s->At(c[0], c[1], c[2] - 1), s->At(c[0], c[1], c[2] + 1));
  EXPECT_EQ(std::max_element(s->voxels.begin(), s->voxels.end()) - s->voxels.begin(),
            static_cast<long>(v.frame.Offset(c[0], c[1], c[2])));
}

TEST(GaussianSmoothTest, AgreesWithItksRecursiveGaussian) {
  PhantomOptions o;
  o.frame.size = {64, 64, 64};
  o.frame.spacing = {1, 1, 1.5};
  const Phantom ph = LinkedToriPhantom(o);
  for (const double sigma : {0.5, 1.0, 2.0}) {
    const auto t0 = std::chrono::steady_clock::now();
    auto s = GaussianSmooth(ph.image, sigma);
    const auto t1 = std::chrono::steady_clock::now();
    ASSERT_TRUE(s.ok()) << s.status();
    const std::vector<float> itk = ItkSmooth(ph.image, sigma);
    const auto t2 = std::chrono::steady_clock::now();
    const auto [lo, hi] = std::minmax_element(ph.image.voxels.begin(), ph.image.voxels.end());
    const double range = *hi - *lo;
    // Away from the border (ITK's recursion starts its lines differently there).
    double worst = 0, sum = 0;
    int64_t count = 0;
    const int m = 8;
    for (int k = m; k < 64 - m; ++k) {
      for (int j = m; j < 64 - m; ++j) {
        for (int i = m; i < 64 - m; ++i) {
          const size_t at = ph.image.frame.Offset(i, j, k);
          const double d = std::fabs(s->voxels[at] - itk[at]);
          worst = std::max(worst, d);
          sum += d;
          ++count;
        }
      }
    }
    std::printf(
        "σ %.1f mm: max |direct - ITK| %.4f, mean %.5f (of a range %.0f); %.3f s vs %.3f s\n",
        sigma, worst, sum / count, range, std::chrono::duration<double>(t1 - t0).count(),
        std::chrono::duration<double>(t2 - t1).count());
    EXPECT_LT(worst, 0.01 * range) << "sigma " << sigma;
    EXPECT_LT(sum / count, 0.001 * range) << "sigma " << sigma;
  }
}

TEST(GaussianSmoothTest, AWideSigmaIsItksAndBadOnesAreRefused) {
  const Volume v = Blank(20, 20, 20, {0.1, 0.1, 0.1}, 3.0f);
  auto s = GaussianSmooth(v, 2.0);  // 20 voxels: ITK's recursive filter.
  ASSERT_TRUE(s.ok()) << s.status();
  for (const float x : s->voxels) ASSERT_NEAR(x, 3.0f, 1e-3);
  EXPECT_EQ(GaussianSmooth(v, 0.0).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(GaussianSmooth(v, std::nan("")).status().code(), absl::StatusCode::kInvalidArgument);
  Volume short_voxels = v;
  short_voxels.voxels.pop_back();
  EXPECT_EQ(GaussianSmooth(short_voxels, 1.0).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace ddm::volume

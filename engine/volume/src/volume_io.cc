// ITK-based image IO. ITK stays inside this file (and filters.cc).
#include "ddm/volume/volume_io.h"

#ifndef DDM_VOLUME_FILES_ONLY
#include <itkGDCMImageIO.h>
#include <itkGDCMImageIOFactory.h>
#include <itkGDCMSeriesFileNames.h>
#endif
#include <itkImage.h>
#include <itkImageFileReader.h>
#include <itkImageFileWriter.h>
#include <itkImageIOFactory.h>
#include <itkImageSeriesReader.h>
#include <itkMetaImageIOFactory.h>
#include <itkNiftiImageIOFactory.h>
#include <itkNrrdImageIOFactory.h>

#include <cmath>
#include <filesystem>
#include <future>
#include <mutex>
#include <optional>
#include <system_error>
#include <type_traits>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "ddm/volume/format_check.h"
#include "nifti_voxels.h"

namespace ddm::volume {
namespace {}  // namespace

void RegisterItkImageIo() {
  static std::once_flag once;
  std::call_once(once, [] {
    itk::NiftiImageIOFactory::RegisterOneFactory();
    itk::NrrdImageIOFactory::RegisterOneFactory();
    itk::MetaImageIOFactory::RegisterOneFactory();
#ifndef DDM_VOLUME_FILES_ONLY
    itk::GDCMImageIOFactory::RegisterOneFactory();
#endif
  });
}

namespace {

template <typename T>
using ItkImage = itk::Image<T, 3>;

template <typename T>
Image<T> FromItk(const ItkImage<T>* image) {
  Image<T> out;
  const auto region = image->GetLargestPossibleRegion();
  for (int a = 0; a < 3; ++a) {
    out.frame.size[a] = static_cast<int>(region.GetSize()[a]);
    out.frame.spacing[a] = image->GetSpacing()[a];
  }
  // The frame's index 0 is the region's first index.
  const auto first = region.GetIndex();
  typename ItkImage<T>::PointType origin;
  image->TransformIndexToPhysicalPoint(first, origin);
  for (int a = 0; a < 3; ++a) out.frame.origin[a] = origin[a];
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out.frame.direction[3 * r + c] = image->GetDirection()[r][c];
  }
  const T* buffer = image->GetBufferPointer();
  out.voxels.assign(buffer, buffer + out.frame.num_voxels());
  return out;
}

template <typename T>
typename ItkImage<T>::Pointer ToItk(const Image<T>& in) {
  auto image = ItkImage<T>::New();
  typename ItkImage<T>::RegionType region;
  typename ItkImage<T>::SpacingType spacing;
  typename ItkImage<T>::PointType origin;
  typename ItkImage<T>::DirectionType direction;
  for (int a = 0; a < 3; ++a) {
    region.SetSize(a, in.frame.size[a]);
    spacing[a] = in.frame.spacing[a];
    origin[a] = in.frame.origin[a];
  }
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) direction[r][c] = in.frame.direction[3 * r + c];
  }
  image->SetRegions(region);
  image->SetSpacing(spacing);
  image->SetOrigin(origin);
  image->SetDirection(direction);
  image->Allocate();
  std::copy(in.voxels.begin(), in.voxels.end(), image->GetBufferPointer());
  return image;
}

// Checks that `path` holds a 3-D scalar image ITK can read.
absl::Status Inspect(const std::string& path) {
  itk::ImageIOBase::Pointer io = itk::ImageIOFactory::CreateImageIO(
      path.c_str(), itk::ImageIOFactory::IOFileModeEnum::ReadMode);
  if (!io) {
    return absl::InvalidArgumentError(
        absl::StrCat(path,
                     ": not a readable image (supported: .nii, .nii.gz, .nrrd, .nhdr, "
                     ".mha, .mhd, or a directory with one DICOM series)"));
  }
  io->SetFileName(path);
  io->ReadImageInformation();
  if (io->GetNumberOfComponents() != 1) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": has ", io->GetNumberOfComponents(),
                                                   " components per voxel; a scalar image is "
                                                   "needed (vector and RGB images are not)"));
  }
  const unsigned dims = io->GetNumberOfDimensions();
  if (dims != 3 && !(dims == 4 && io->GetDimensions(3) == 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": is ", dims, "-D; a 3-D image is needed"));
  }
  return absl::OkStatus();
}

// Our own check of the header before ITK reads it (ITK aborts on some corrupt headers and
// zero-fills truncated data). Separate data files (.nhdr, .mhd, .hdr/.img) are the user's own
// files here and allowed; everything else about them is checked.
// With `given`, the caller's format and limits (an upload: no data file, the server's caps).
struct Given {
  FileFormat format;
  FormatLimits limits;
};

// `data`: FormatLimits::check_data, honoured for NIfTI only; `*data_left` (if given) says whether
// the voxel bytes are left unchecked.
absl::Status CheckHeader(const std::string& path, const Given* given, bool data,
                         bool* data_left = nullptr) {
  if (data_left != nullptr) *data_left = false;
  std::optional<FileFormat> format;
  FormatLimits limits;
  if (given != nullptr) {
    format = given->format;
    limits = given->limits;
  } else {
    const std::string name = absl::AsciiStrToLower(std::filesystem::path(path).filename().string());
    // A local file may name a data file (its owner's own files; a client decodes such a header
    // with its data and sends the voxels); everything else about it is checked.
    limits.allow_external_data = true;
    if (absl::EndsWith(name, ".nii") || absl::EndsWith(name, ".nii.gz") ||
        absl::EndsWith(name, ".hdr")) {
      format = FileFormat::kNifti;
    } else if (absl::EndsWith(name, ".nrrd") || absl::EndsWith(name, ".nhdr")) {
      format = FileFormat::kNrrd;
    } else if (absl::EndsWith(name, ".mha") || absl::EndsWith(name, ".mhd")) {
      format = FileFormat::kMetaImage;
    } else if (auto sniffed = SniffImageFile(path); sniffed.ok()) {
      format = *sniffed;
    }
    if (!format) return absl::OkStatus();  // Not one of ours: ITK's readers decide.
  }
  limits.check_data = data || *format != FileFormat::kNifti;
  if (data_left != nullptr) *data_left = !limits.check_data;
  auto info = CheckImageFile(path, *format, limits);
  if (!info.ok()) {
    return absl::Status(info.status().code(), absl::StrCat(path, ": ", info.status().message()));
  }
  return absl::OkStatus();
}

// The frame ITK's ImageFileReader gives the image of `path`, from its header (ITK's image
// information): a file of more than 3 dimensions takes the default directions, and a negative
// spacing flips its axis.
absl::StatusOr<ImageFrame> FrameFromHeader(const std::string& path) {
  try {
    if (absl::Status s = Inspect(path); !s.ok()) return s;
    itk::ImageIOBase::Pointer io = itk::ImageIOFactory::CreateImageIO(
        path.c_str(), itk::ImageIOFactory::IOFileModeEnum::ReadMode);
    io->SetFileName(path);
    io->ReadImageInformation();
    ImageFrame f;
    const unsigned dims = io->GetNumberOfDimensions();
    for (unsigned a = 0; a < 3; ++a) {
      if (a >= dims) {
        f.size[a] = 1;
        f.spacing[a] = 1;
        f.origin[a] = 0;
        for (int r = 0; r < 3; ++r) f.direction[3 * r + a] = r == static_cast<int>(a) ? 1 : 0;
        continue;
      }
      f.size[a] = static_cast<int>(io->GetDimensions(a));
      f.spacing[a] = io->GetSpacing(a);
      f.origin[a] = io->GetOrigin(a);
      const std::vector<double> axis = dims > 3 ? io->GetDefaultDirection(a) : io->GetDirection(a);
      for (unsigned r = 0; r < 3; ++r) {
        f.direction[3 * r + a] = r < dims && r < axis.size() ? axis[r] : 0;
      }
      if (f.spacing[a] < 0) {
        f.spacing[a] = -f.spacing[a];
        for (int r = 0; r < 3; ++r) f.direction[3 * r + a] = -f.direction[3 * r + a];
      }
    }
    // Zeros as the reader's image has them (+0, where the header's matrix may give -0).
    for (double& d : f.direction) d += 0.0;
    return f;
  } catch (const itk::ExceptionObject& e) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", e.GetDescription()));
  }
}

// `check_data` false: a NIfTI file's voxel bytes are left to ITK (ReadVolumeUnchecked).
template <typename T>
absl::StatusOr<Image<T>> ReadAs(const std::string& path, const Given* given = nullptr,
                                bool check_data = true) {
  RegisterItkImageIo();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return absl::NotFoundError(absl::StrCat(path, ": no such file or directory"));
  }
  try {
    if (std::filesystem::is_directory(path, ec)) {
#ifdef DDM_VOLUME_FILES_ONLY
      return absl::UnimplementedError(
          absl::StrCat(path, ": a directory (DICOM series are not read by this program)"));
#else
      // GDCM's listing stops at a link to nothing, and the series silently loses the slices
      // listed after it: refused, naming it.
      std::filesystem::directory_iterator it(path, ec), end;
      for (; !ec && it != end; it.increment(ec)) {
        std::error_code link_error;
        if (it->is_symlink(link_error) && !std::filesystem::exists(it->path(), link_error)) {
          return absl::InvalidArgumentError(absl::StrCat(
              it->path().string(),
              ": a link to nothing in a DICOM directory (the reader would stop listing there and "
              "miss slices); remove it"));
        }
      }
      auto names = itk::GDCMSeriesFileNames::New();
      names->SetUseSeriesDetails(true);
      names->SetDirectory(path);
      const auto& series = names->GetSeriesUIDs();
      if (series.empty()) {
        return absl::InvalidArgumentError(absl::StrCat(path, ": no DICOM series in directory"));
      }
      if (series.size() > 1) {
        return absl::InvalidArgumentError(absl::StrCat(path, ": holds ", series.size(),
                                                       " DICOM series; give a directory with one"));
      }
      auto reader = itk::ImageSeriesReader<ItkImage<T>>::New();
      reader->SetImageIO(itk::GDCMImageIO::New());
      reader->SetFileNames(names->GetFileNames(series.front()));
      reader->Update();
      return FromItk<T>(reader->GetOutput());
#endif
    }
  } catch (const itk::ExceptionObject& e) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", e.GetDescription()));
  }
  // The header first (ITK aborts on some corrupt ones); then the voxel bytes are checked on a
  // thread of their own while ITK reads them (a NIfTI file is inflated twice at once, not one
  // after the other; for NRRD and MetaImage the header check reads them already). A failed
  // check wins over ITK's answer: it names what is wrong (truncated data, a NaN voxel).
  bool data_left = false;
  if (absl::Status s = CheckHeader(path, given, /*data=*/false, &data_left); !s.ok()) return s;
  if constexpr (std::is_same_v<T, float>) {
    if (data_left) {
      // A single-file NIfTI: ITK reads its header (the frame), we its voxels (one inflate, by
      // libdeflate, checked as they are converted). Anything else goes on to ITK.
      // The voxels first: what is wrong with them is said better than ITK's header read of a
      // corrupt stream would.
      auto voxels = internal::ReadNiftiVoxels(path, check_data);
      if (!voxels.ok()) {
        return absl::Status(voxels.status().code(),
                            absl::StrCat(path, ": ", voxels.status().message()));
      }
      if (voxels->has_value()) {
        absl::StatusOr<ImageFrame> frame = FrameFromHeader(path);
        if (!frame.ok()) return frame.status();
        if ((*voxels)->size() != frame->num_voxels()) {
          return absl::InvalidArgumentError(absl::StrCat(
              path, ": ", (*voxels)->size(), " voxels for a grid of ", frame->num_voxels()));
        }
        Image<T> out;
        out.frame = *frame;
        out.voxels = std::move(**voxels);
        return out;
      }
    }
  }
  std::future<absl::Status> data_check;
  if (data_left && check_data) {
    try {
      data_check =
          std::async(std::launch::async, [&path, given] { return CheckHeader(path, given, true); });
    } catch (const std::system_error&) {  // No thread to be had: one after the other.
      if (absl::Status s = CheckHeader(path, given, true); !s.ok()) return s;
    }
  }
  absl::StatusOr<Image<T>> read = [&]() -> absl::StatusOr<Image<T>> {
    try {
      if (absl::Status s = Inspect(path); !s.ok()) return s;
      auto reader = itk::ImageFileReader<ItkImage<T>>::New();
      reader->SetFileName(path);
      reader->Update();
      return FromItk<T>(reader->GetOutput());
    } catch (const itk::ExceptionObject& e) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": ", e.GetDescription()));
    }
  }();
  if (data_check.valid()) {
    if (absl::Status s = data_check.get(); !s.ok()) return s;
  }
  return read;
}

template <typename T>
absl::Status WriteAs(const std::string& path, const Image<T>& image) {
  RegisterItkImageIo();
  if (absl::Status s = image.frame.Validate("image"); !s.ok()) return s;
  if (image.voxels.size() != image.frame.num_voxels()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "image has ", image.voxels.size(), " voxels for a grid of ", image.frame.num_voxels()));
  }
  // Written under a hidden name with the same extension (ITK picks the format by it), then
  // renamed: a failure never leaves half a file at `path`.
  const std::filesystem::path target(path);
  const std::string tmp =
      (target.parent_path() / (".partial-" + target.filename().string())).string();
  try {
    auto writer = itk::ImageFileWriter<ItkImage<T>>::New();
    writer->SetFileName(tmp);
    writer->SetInput(ToItk(image));
    writer->UseCompressionOn();
    writer->Update();
  } catch (const itk::ExceptionObject& e) {
    std::filesystem::remove(tmp);
    return absl::InvalidArgumentError(absl::StrCat(path, ": cannot write: ", e.GetDescription()));
  }
  std::error_code ec;
  std::filesystem::rename(tmp, target, ec);
  if (ec) {
    std::filesystem::remove(tmp);
    return absl::InternalError(absl::StrCat(path, ": cannot rename into place: ", ec.message()));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<Volume> ReadVolume(const std::string& path) { return ReadAs<float>(path); }

absl::StatusOr<Volume> ReadVolume(const std::string& path, FileFormat format,
                                  const FormatLimits& limits) {
  const Given given{format, limits};
  return ReadAs<float>(path, &given);
}

absl::StatusOr<Volume> ReadVolumeUnchecked(const std::string& path) {
  return ReadAs<float>(path, nullptr, /*check_data=*/false);
}

absl::StatusOr<ImageFrame> ReadImageFrame(const std::string& path) {
  RegisterItkImageIo();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return absl::NotFoundError(absl::StrCat(path, ": no such file or directory"));
  }
  if (std::filesystem::is_directory(path, ec)) {
    return absl::UnimplementedError(absl::StrCat(path, ": a directory (read the series)"));
  }
  // NIfTI: the header and extensions only. (NRRD and MetaImage: with their data, as always.)
  if (absl::Status s = CheckHeader(path, nullptr, /*data=*/false); !s.ok()) return s;
  return FrameFromHeader(path);
}

absl::StatusOr<LabelImage> ReadLabelImage(const std::string& path) {
  // Read as float to check that every value is a non-negative integer.
  absl::StatusOr<Volume> v = ReadAs<float>(path);
  if (!v.ok()) return v.status();
  LabelImage out;
  out.frame = v->frame;
  out.voxels.resize(v->voxels.size());
  for (size_t i = 0; i < v->voxels.size(); ++i) {
    const float x = v->voxels[i];
    if (!(x >= 0) || x != std::floor(x) || x > 2147483647.0f) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": voxel ", i, " holds ", x, "; labels are integers >= 0"));
    }
    out.voxels[i] = static_cast<int32_t>(x);
  }
  return out;
}

absl::Status WriteVolume(const std::string& path, const Volume& volume) {
  return WriteAs(path, volume);
}

absl::Status WriteLabelImage(const std::string& path, const LabelImage& labels) {
  // In the smallest type that holds every label (uint8 for up to 255 labels, the usual case):
  // a quarter of int32's bytes to compress and store, and what label files usually are.
  int32_t lo = 0, hi = 0;
  if (!labels.voxels.empty()) {
    const auto [a, b] = std::minmax_element(labels.voxels.begin(), labels.voxels.end());
    lo = *a;
    hi = *b;
  }
  auto narrowed = [&](auto zero) {
    Image<decltype(zero)> out;
    out.frame = labels.frame;
    out.voxels.assign(labels.voxels.begin(), labels.voxels.end());
    return WriteAs(path, out);
  };
  if (lo >= 0 && hi <= 255) return narrowed(uint8_t{0});
  if (lo >= 0 && hi <= 65535) return narrowed(uint16_t{0});
  return WriteAs(path, labels);
}

}  // namespace ddm::volume

// VTK XML arrays: zlib blocks by libdeflate, or base64.
#include "vtk_xml_arrays.h"

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <vector>

#include "absl/strings/str_cat.h"
#include "libdeflate.h"
#include "lzma.h"

namespace ddm::mesh_io::internal {
namespace {

// Standard base64 (RFC 4648, with padding).
std::string Base64(const std::string& in) {
  static constexpr char kAlphabet[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((in.size() + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 3 <= in.size(); i += 3) {
    const uint32_t v = static_cast<uint8_t>(in[i]) << 16 | static_cast<uint8_t>(in[i + 1]) << 8 |
                       static_cast<uint8_t>(in[i + 2]);
    out += kAlphabet[v >> 18];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += kAlphabet[v & 63];
  }
  if (i < in.size()) {
    const bool two = i + 1 < in.size();
    const uint32_t v =
        static_cast<uint8_t>(in[i]) << 16 | (two ? static_cast<uint8_t>(in[i + 1]) << 8 : 0);
    out += kAlphabet[v >> 18];
    out += kAlphabet[(v >> 12) & 63];
    out += two ? kAlphabet[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

}  // namespace

VtkXmlArrays::VtkXmlArrays(VtkCompression compression) : compression_(compression) {
  if (compression_ == VtkCompression::kZlib) {
    compressor_ = libdeflate_alloc_compressor(6);  // 12: 2 % smaller, 3× the time.
  }
}

void VtkXmlArrays::CompressBlock(const char* in, size_t n) {
  if (compression_ == VtkCompression::kZlib) {
    block_.resize(libdeflate_zlib_compress_bound(compressor_, n));
    block_.resize(libdeflate_zlib_compress(compressor_, in, n, block_.data(), block_.size()));
    return;  // The bound always fits.
  }
  // An .xz stream, as vtkLZMADataCompressor writes and reads them; preset 1: on meshes 22 %
  // smaller than zlib's level 6 (and 6 % smaller than preset 1 of 6 would add).
  block_.resize(lzma_stream_buffer_bound(n));
  size_t written = 0;
  if (lzma_easy_buffer_encode(1, LZMA_CHECK_CRC64, nullptr, reinterpret_cast<const uint8_t*>(in), n,
                              reinterpret_cast<uint8_t*>(block_.data()), &written,
                              block_.size()) != LZMA_OK) {
    throw std::runtime_error("lzma_easy_buffer_encode failed");  // Only out of memory.
  }
  block_.resize(written);
}

VtkXmlArrays::~VtkXmlArrays() {
  if (compressor_ != nullptr) libdeflate_free_compressor(compressor_);
}

std::string VtkXmlArrays::Array(const char* type, const char* name, int components,
                                const std::string& bytes) {
  std::string xml = absl::StrCat("<DataArray type=\"", type, "\"");
  if (name != nullptr) absl::StrAppend(&xml, " Name=\"", name, "\"");
  if (components > 1) absl::StrAppend(&xml, " NumberOfComponents=\"", components, "\"");
  if (compression_ == VtkCompression::kNone) {
    // Inline: base64 of a UInt64 byte count and the values.
    std::string counted(8, '\0');
    const uint64_t n = bytes.size();
    std::memcpy(counted.data(), &n, 8);
    counted += bytes;
    absl::StrAppend(&xml, " format=\"binary\">\n", Base64(counted), "\n</DataArray>\n");
    return xml;
  }
  // Appended: a UInt64 header (blocks, block size, last block's size or 0, compressed sizes),
  // then the zlib blocks.
  absl::StrAppend(&xml, " format=\"appended\" offset=\"", appended_.size(), "\"/>\n");
  constexpr size_t kBlock = 1 << 16;
  const uint64_t blocks = (bytes.size() + kBlock - 1) / kBlock;
  std::vector<uint64_t> header = {blocks, kBlock, bytes.size() % kBlock};
  std::string data;
  for (uint64_t k = 0; k < blocks; ++k) {
    const size_t begin = k * kBlock, n = std::min(kBlock, bytes.size() - begin);
    CompressBlock(bytes.data() + begin, n);
    header.push_back(block_.size());
    data += block_;
  }
  appended_.append(reinterpret_cast<const char*>(header.data()), header.size() * 8);
  appended_ += data;
  return xml;
}

const char* VtkXmlArrays::CompressorAttribute() const {
  switch (compression_) {
    case VtkCompression::kZlib:
      return " compressor=\"vtkZLibDataCompressor\"";
    case VtkCompression::kLzma:
      return " compressor=\"vtkLZMADataCompressor\"";
    case VtkCompression::kNone:
      break;
  }
  return "";
}

void VtkXmlArrays::WriteAppended(std::ofstream& out) const {
  if (compression_ == VtkCompression::kNone) return;
  out << "<AppendedData encoding=\"raw\">\n_";
  out.write(appended_.data(), static_cast<std::streamsize>(appended_.size()));
  out << "\n</AppendedData>\n";
}

std::string StringArray(const char* name, const std::string& value) {
  std::string codes;
  for (const char c : value)
    absl::StrAppend(&codes, static_cast<int>(static_cast<uint8_t>(c)), " ");
  return absl::StrCat("<Array type=\"String\" Name=\"", name,
                      "\" NumberOfTuples=\"1\" format=\"ascii\">", codes, "0</Array>\n");
}

absl::Status Commit(std::ofstream& out, const std::string& tmp, const std::string& path) {
  out.close();
  if (!out) return absl::InternalError(absl::StrCat("cannot write ", tmp));
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    return absl::InternalError(absl::StrCat("cannot rename ", tmp, " to ", path));
  }
  return absl::OkStatus();
}

}  // namespace ddm::mesh_io::internal

// VTK XML data arrays, exact binary: compressed blocks appended raw after the XML (VTK's
// vtkLZMADataCompressor or vtkZLibDataCompressor, UInt64 headers), or inline base64
// uncompressed; and the files' commit (temp name, then rename). Internal to mesh_io's writers.
#ifndef DDM_MESH_IO_SRC_VTK_XML_ARRAYS_H_
#define DDM_MESH_IO_SRC_VTK_XML_ARRAYS_H_

#include <fstream>
#include <string>

#include "absl/status/status.h"
#include "ddm/mesh_io/mesh_writers.h"

struct libdeflate_compressor;

namespace ddm::mesh_io::internal {

class VtkXmlArrays {
 public:
  explicit VtkXmlArrays(VtkCompression compression);
  ~VtkXmlArrays();
  VtkXmlArrays(const VtkXmlArrays&) = delete;
  VtkXmlArrays& operator=(const VtkXmlArrays&) = delete;

  // The <DataArray> element of `bytes` (little-endian values of `type`; `name` may be null),
  // its data appended or inline.
  std::string Array(const char* type, const char* name, int components, const std::string& bytes);
  // The VTKFile element's compressor attribute (with its leading space), or "".
  const char* CompressorAttribute() const;
  // Writes the <AppendedData> element (nothing when uncompressed), before </VTKFile>.
  void WriteAppended(std::ofstream& out) const;

 private:
  // Compresses `n` bytes at `in` into block_.
  void CompressBlock(const char* in, size_t n);

  const VtkCompression compression_;
  libdeflate_compressor* compressor_ = nullptr;  // kZlib's.
  std::string appended_, block_;
};

// A field-data string array as VTK's XML writes them in ASCII (each character's code, then 0).
std::string StringArray(const char* name, const std::string& value);

// Closes `out` (written to `tmp`) and renames it to `path`.
absl::Status Commit(std::ofstream& out, const std::string& tmp, const std::string& path);

}  // namespace ddm::mesh_io::internal

#endif  // DDM_MESH_IO_SRC_VTK_XML_ARRAYS_H_

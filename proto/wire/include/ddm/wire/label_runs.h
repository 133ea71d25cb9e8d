// The result label image's run-length layout (LabelEncoding.LABEL_ENCODING_RUNS): runs of one
// label in voxel order, each a uint32 little-endian count then the label in 1, 2 or 4 bytes.
// Shared by the server (encoding) and the client (decoding).
#ifndef DDM_WIRE_LABEL_RUNS_H_
#define DDM_WIRE_LABEL_RUNS_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

namespace ddm::wire {

// The runs of `labels`, each label written in its low `label_bytes` bytes (1, 2 or 4; the caller
// chose a width that holds every label); nullopt once they would take more than `max_bytes`
// (a noisy image, whose voxels are better sent as they are).
std::optional<std::string> EncodeLabelRuns(const std::vector<int32_t>& labels, int label_bytes,
                                           size_t max_bytes);

// The `voxels` labels of `runs` into `out` (resized). DataLoss naming what is wrong: a payload
// that does not end on a run, a zero count, counts that do not add up to `voxels`.
absl::Status DecodeLabelRuns(absl::string_view runs, int label_bytes, size_t voxels,
                             std::vector<int32_t>* out);

}  // namespace ddm::wire

#endif  // DDM_WIRE_LABEL_RUNS_H_

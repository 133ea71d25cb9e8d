// Run-length coding of label images for the wire.
#include "ddm/wire/label_runs.h"

#include <algorithm>
#include <cstring>

#include "absl/strings/str_cat.h"

namespace ddm::wire {
namespace {

void PutLe(uint32_t v, int bytes, std::string* out) {
  for (int b = 0; b < bytes; ++b) out->push_back(static_cast<char>((v >> (8 * b)) & 0xff));
}

uint32_t GetLe(const char* p, int bytes) {
  uint32_t v = 0;
  for (int b = 0; b < bytes; ++b)
    v |= static_cast<uint32_t>(static_cast<unsigned char>(p[b])) << (8 * b);
  return v;
}

}  // namespace

std::optional<std::string> EncodeLabelRuns(const std::vector<int32_t>& labels, int label_bytes,
                                           size_t max_bytes) {
  std::string out;
  size_t i = 0;
  while (i < labels.size()) {
    const int32_t label = labels[i];
    size_t j = i + 1;
    while (j < labels.size() && labels[j] == label && j - i < 0xffffffffu) ++j;
    if (out.size() + 4 + label_bytes > max_bytes) return std::nullopt;
    PutLe(static_cast<uint32_t>(j - i), 4, &out);
    PutLe(static_cast<uint32_t>(label), label_bytes, &out);
    i = j;
  }
  return out;
}

absl::Status DecodeLabelRuns(absl::string_view runs, int label_bytes, size_t voxels,
                             std::vector<int32_t>* out) {
  const size_t run_bytes = 4 + static_cast<size_t>(label_bytes);
  if (runs.size() % run_bytes != 0) {
    return absl::DataLossError(absl::StrCat(
        "label runs: ", runs.size(), " bytes are not a whole number of ", run_bytes, "-byte runs"));
  }
  // The counts first: nothing is allocated for a grid the runs do not fill (a few bytes of runs
  // must not make the reader allocate a huge grid).
  uint64_t total = 0;
  for (size_t r = 0; r < runs.size(); r += run_bytes) {
    const uint32_t count = GetLe(runs.data() + r, 4);
    if (count == 0) {
      return absl::DataLossError(absl::StrCat("label runs: run ", r / run_bytes, " is empty"));
    }
    total += count;
    if (total > voxels) {
      return absl::DataLossError(
          absl::StrCat("label runs: more than the grid's ", voxels, " voxels"));
    }
  }
  if (total != voxels) {
    return absl::DataLossError(
        absl::StrCat("label runs: ", total, " voxels for a grid of ", voxels));
  }
  out->resize(voxels);
  size_t at = 0;
  for (size_t r = 0; r < runs.size(); r += run_bytes) {
    const uint32_t count = GetLe(runs.data() + r, 4);
    const int32_t label = static_cast<int32_t>(GetLe(runs.data() + r + 4, label_bytes));
    std::fill(out->begin() + at, out->begin() + at + count, label);
    at += count;
  }
  return absl::OkStatus();
}

}  // namespace ddm::wire

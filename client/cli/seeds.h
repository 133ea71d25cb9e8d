// Seeds and label descriptions from the command line and from files: "x,y,z,r,label" strings,
// CSV files (one seed per line) and JSON files ([{"center": [x, y, z], "radius": r,
// "label": l}, ...] or [[x, y, z, r, l], ...]); "NAME:label:#rrggbb" label descriptions.
#ifndef DDM_CLIENT_CLI_SEEDS_H_
#define DDM_CLIENT_CLI_SEEDS_H_

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace ddm::client {

struct SeedSpec {
  std::array<double, 3> center = {0, 0, 0};  // mm, or voxel indices with --seed_units voxel.
  double radius = 1;                         // mm, or voxels.
  int32_t label = 1;
};

// "x,y,z,r,label" (label defaults to 1 when omitted). InvalidArgument names the text.
absl::StatusOr<SeedSpec> ParseSeed(const std::string& text);
// A CSV (.csv, .txt) or JSON (.json) seeds file; errors name the file and line or entry.
absl::StatusOr<std::vector<SeedSpec>> ReadSeedsFile(const std::string& path);

struct LabelInfo {
  std::string name;
  int32_t label = 1;
  std::array<uint8_t, 3> rgb = {255, 0, 0};
  bool has_colour = false;  // False: the default palette's colour.
};
// "NAME:label:#rrggbb" (the colour is optional).
absl::StatusOr<LabelInfo> ParseLabel(const std::string& text);

}  // namespace ddm::client

#endif  // DDM_CLIENT_CLI_SEEDS_H_

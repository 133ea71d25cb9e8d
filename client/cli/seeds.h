// Seeds and label descriptions from the command line and from files: "x,y,z,r,label" strings,
// CSV files (one seed per line), JSON files ([{"center": [x, y, z], "radius": r, "label": l},
// ...] or [[x, y, z, r, l], ...]) and 3D Slicer markups (.mrk.json point lists, in their own
// coordinate system); "NAME:label:#rrggbb" label descriptions.
#ifndef DDM_CLIENT_CLI_SEEDS_H_
#define DDM_CLIENT_CLI_SEEDS_H_

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "ddm/volume/image.h"

namespace ddm::client {

struct SeedSpec {
  std::array<double, 3> center = {0, 0, 0};  // In --seed_space (mm or voxel indices).
  double radius = 1;                         // mm, or voxels with --seed_space voxel.
  int32_t label = 1;
  bool lps = false;  // Centre and radius in LPS mm whatever --seed_space says (markups).
};

// "x,y,z,r,label" (label defaults to 1 when omitted). InvalidArgument names the text.
absl::StatusOr<SeedSpec> ParseSeed(const std::string& text);
struct LabelInfo {
  std::string name;
  int32_t label = 1;
  std::array<uint8_t, 3> rgb = {255, 0, 0};
  bool has_colour = false;  // False: the default palette's colour.
};

// How a markups file's points become seeds.
struct MarkupsOptions {
  // Names a point (or its list: Slicer names points "LIST-1", "LIST-2"...) may give as its label.
  std::vector<LabelInfo> labels;
  double default_radius = 5;   // mm, for points without "r=R" (mm) in their description.
  int32_t default_label = -1;  // For points whose names name no label; -1: an error.
};

// A CSV (.csv, .txt), JSON (.json) or markups (.mrk.json, or JSON with a "markups" array)
// seeds file; errors name the file and line or entry.
absl::StatusOr<std::vector<SeedSpec>> ReadSeedsFile(const std::string& path,
                                                    const MarkupsOptions& markups = {});
// The share of a seed ball's voxels (centre in LPS mm, radius mm) at the volume's lowest
// intensities — at most 5 % of its robust range (0.5th to 99.5th percentile) above its 0.5th
// percentile: air in an MRI or CT. 0 for a ball that holds no voxel centre.
double EmptyShare(const volume::Volume& v, const std::array<double, 3>& center, double radius);

// A seed's centre and radius given in `space` (lps; ras: x and y negated; voxel: indices of
// `frame` from 0 and a radius in voxels of its smallest spacing) as LPS mm. False when the centre
// is outside the volume: beyond half a voxel past the outer voxel centres, whatever the direction
// matrix.
bool SeedToLps(const volume::ImageFrame& frame, const std::string& space, volume::Point3* center,
               double* radius);

// "NAME:label:#rrggbb" (the colour is optional).
absl::StatusOr<LabelInfo> ParseLabel(const std::string& text);

}  // namespace ddm::client

#endif  // DDM_CLIENT_CLI_SEEDS_H_

// Grid ↔ frame conversion.
#include "ddm/wire/grid.h"

#include "absl/strings/str_cat.h"

namespace ddm::wire {

absl::StatusOr<volume::ImageFrame> FrameFromGrid(const ddm::v1::Grid& grid,
                                                 const std::string& field) {
  volume::ImageFrame f;
  if (grid.size_size() != 3) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ".size must have 3 values (got ", grid.size_size(), ")"));
  }
  for (int a = 0; a < 3; ++a) {
    if (grid.size(a) < 1) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".size[", a, "] must be >= 1 (got ", grid.size(a), ")"));
    }
    f.size[a] = grid.size(a);
  }
  if (grid.spacing_size() != 0 && grid.spacing_size() != 3) {
    return absl::InvalidArgumentError(absl::StrCat(field, ".spacing must have 0 or 3 values"));
  }
  if (grid.origin_size() != 0 && grid.origin_size() != 3) {
    return absl::InvalidArgumentError(absl::StrCat(field, ".origin must have 0 or 3 values"));
  }
  if (grid.direction_size() != 0 && grid.direction_size() != 9) {
    return absl::InvalidArgumentError(absl::StrCat(field, ".direction must have 0 or 9 values"));
  }
  for (int a = 0; a < grid.spacing_size(); ++a) f.spacing[a] = grid.spacing(a);
  for (int a = 0; a < grid.origin_size(); ++a) f.origin[a] = grid.origin(a);
  for (int a = 0; a < grid.direction_size(); ++a) f.direction[a] = grid.direction(a);
  if (auto s = f.Validate(field.c_str()); !s.ok()) return s;
  return f;
}
ddm::v1::Grid GridFromFrame(const volume::ImageFrame& f) {
  ddm::v1::Grid g;
  for (int a = 0; a < 3; ++a) {
    g.add_size(f.size[a]);
    g.add_spacing(f.spacing[a]);
    g.add_origin(f.origin[a]);
  }
  for (double d : f.direction) g.add_direction(d);
  return g;
}

}  // namespace ddm::wire

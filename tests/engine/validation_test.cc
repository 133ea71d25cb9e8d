// Entry points reject bad input with InvalidArgument naming the parameter.
#include <cmath>
#include <limits>

#include "ddm/engine/deformable_model.h"
#include "ddm/engine/velocity_fields.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace ddm::engine {
namespace {

using ::testing::HasSubstr;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

ModelOptions Good() {
  ModelOptions options;
  options.domain = {{0, 0, 0}, {1, 1, 1}};
  options.edge_length = 0.05;
  return options;
}

void ExpectInvalid(const absl::Status& status, const std::string& field) {
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  EXPECT_THAT(std::string(status.message()), HasSubstr(field));
}

TEST(ValidationTest, Seeds) {
  ExpectInvalid(DeformableModel::FromSpheres(Good(), {{{0.5, 0.5, 0.5}, 0.0, 1}}).status(),
                "seeds[0].radius");
  ExpectInvalid(
      DeformableModel::FromSpheres(Good(), {{{0.5, 0.5, 0.5}, 0.1, 1}, {{0.5, 0.5, 0.5}, -1, 1}})
          .status(),
      "seeds[1].radius");
  ExpectInvalid(DeformableModel::FromSpheres(Good(), {{{kNaN, 0.5, 0.5}, 0.1, 1}}).status(),
                "seeds[0].center");
  ExpectInvalid(DeformableModel::FromSpheres(Good(), {{{0.5, 0.5, 0.5}, 0.1, -2}}).status(),
                "seeds[0].label");
  ExpectInvalid(DeformableModel::FromSpheres(Good(), {{{0.5, 0.5, 0.5}, kNaN, 1}}).status(),
                "seeds[0].radius");
}

TEST(ValidationTest, Options) {
  ModelOptions o = Good();
  o.edge_length = 0;
  ExpectInvalid(DeformableModel::FromSpheres(o, {}).status(), "edge_length");
  o.edge_length = -1;
  ExpectInvalid(DeformableModel::FromSpheres(o, {}).status(), "edge_length");
  o.edge_length = 2.0;  // Larger than the diagonal sqrt(3).
  ExpectInvalid(DeformableModel::FromSpheres(o, {}).status(), "edge_length");
  o = Good();
  o.domain.hi.x = kNaN;
  ExpectInvalid(DeformableModel::FromSpheres(o, {}).status(), "domain");
  o = Good();
  o.domain.hi.y = -1;
  ExpectInvalid(DeformableModel::FromSpheres(o, {}).status(), "domain");
  o = Good();
  o.max_edge_ratio = 0.9;  // Not above 2 * min_edge_ratio.
  ExpectInvalid(DeformableModel::FromSpheres(o, {}).status(), "max_edge_ratio");
}

TEST(ValidationTest, PointsAndImages) {
  auto none = [](const Vec3&) { return 0; };
  ExpectInvalid(DeformableModel::FromPoints(Good(), {{0.5, kNaN, 0.5}}, none).status(),
                "points[0]");
  ExpectInvalid(
      DeformableModel::FromPoints(Good(), {{0.5, 0.5, 0.5}, {2, 0.5, 0.5}}, none).status(),
      "points[1]");
  volume::LabelImage grid;
  grid.frame.size = {2, 2, 2};
  grid.voxels = {0, 0, 0, 0, 0, 0, 0};
  ExpectInvalid(DeformableModel::FromLabelImage(Good(), grid).status(), "image.voxels");
  grid.voxels.push_back(-1);
  ExpectInvalid(DeformableModel::FromLabelImage(Good(), grid).status(), "image.voxels");
  grid.voxels.back() = 1;
  grid.frame.spacing[1] = 0;
  ExpectInvalid(DeformableModel::FromLabelImage(Good(), grid).status(), "image.spacing[1]");
}

TEST(ValidationTest, Step) {
  auto model = DeformableModel::FromSpheres(Good(), {{{0.5, 0.5, 0.5}, 0.2, 1}});
  ASSERT_TRUE(model.ok());
  const TranslationField still({0, 0, 0});
  ExpectInvalid((*model)->Step(still, kNaN), "dt");
  ExpectInvalid((*model)->Step(still, -1), "dt");
  const TranslationField wild({kNaN, 0, 0});
  ExpectInvalid((*model)->Step(wild, 0.1), "non-finite displacement");
  // A rejected step leaves the model as it was.
  EXPECT_EQ((*model)->iteration(), 0);
  EXPECT_TRUE((*model)->IsValid());
}

}  // namespace
}  // namespace ddm::engine

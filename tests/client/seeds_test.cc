// Seeds and label descriptions from the command line and from CSV / JSON / Slicer markups files;
// the empty-region measure of a seed.
#include "seeds.h"

#include <cmath>
#include <filesystem>
#include <fstream>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace ddm::client {
namespace {

using ::testing::HasSubstr;

std::string WriteFile(const std::string& name, const std::string& text) {
  const std::string path = (std::filesystem::path(::testing::TempDir()) / name).string();
  std::ofstream(path) << text;
  return path;
}

TEST(SeedsTest, ParsesSeedStrings) {
  auto s = ParseSeed("10.5, -2,3e1,4,2");
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_DOUBLE_EQ(s->center[0], 10.5);
  EXPECT_DOUBLE_EQ(s->center[2], 30);
  EXPECT_DOUBLE_EQ(s->radius, 4);
  EXPECT_EQ(s->label, 2);
  EXPECT_EQ(ParseSeed("1,2,3,4")->label, 1);
  EXPECT_THAT(ParseSeed("1,2,x,4").status().message(), HasSubstr("'x' is not a number"));
  EXPECT_THAT(ParseSeed("1,2,3").status().message(), HasSubstr("expected x,y,z,r"));
  EXPECT_THAT(ParseSeed("1,2,3,-1").status().message(), HasSubstr("radius"));
  EXPECT_EQ(ParseSeed("1,2,3,1,0")->label, 0);  // A background example.
  EXPECT_THAT(ParseSeed("1,2,3,1,-1").status().message(), HasSubstr("label"));
  // Out of int32's range (found by fuzz_seeds: the conversion was undefined) or not an integer.
  for (const char* bad : {"1,2,3,1,1.1e117", "1,2,3,1,-1e300", "1,2,3,1,2.5", "1,2,3,1,nan"}) {
    EXPECT_THAT(ParseSeed(bad).status().message(), HasSubstr("label must be an integer")) << bad;
  }
  EXPECT_THAT(ReadSeedsFile(WriteFile("big.json", "[[1, 2, 3, 4, 1e40]]")).status().message(),
              HasSubstr("label must be an integer"));
  EXPECT_THAT(ParseSeed("1,2,3,1,1.5").status().message(), HasSubstr("integer"));
}

TEST(SeedsTest, ReadsCsvAndJsonFiles) {
  auto csv = ReadSeedsFile(WriteFile("s.csv", "x,y,z,r,label\n# comment\n1,2,3,4,1\n5,6,7,8,2\n"));
  ASSERT_TRUE(csv.ok()) << csv.status();
  ASSERT_EQ(csv->size(), 2u);
  EXPECT_EQ((*csv)[1].label, 2);
  auto json = ReadSeedsFile(
      WriteFile("s.json", R"([{"center": [1, 2, 3], "radius": 4, "label": 3}, [5, 6, 7, 8]])"));
  ASSERT_TRUE(json.ok()) << json.status();
  ASSERT_EQ(json->size(), 2u);
  EXPECT_EQ((*json)[0].label, 3);
  EXPECT_DOUBLE_EQ((*json)[1].radius, 8);
  EXPECT_THAT(ReadSeedsFile(WriteFile("bad.csv", "1,2,3,4\n1,2,oops,4\n")).status().message(),
              HasSubstr("bad.csv:2"));
  EXPECT_THAT(ReadSeedsFile(WriteFile("bad.json", R"([{"center": [1, 2], "radius": 1}])"))
                  .status()
                  .message(),
              HasSubstr("seed 0"));
  EXPECT_THAT(ReadSeedsFile(WriteFile("trunc.json", "[[1, 2, 3, 4]")).status().message(),
              HasSubstr("trunc.json"));
  EXPECT_EQ(ReadSeedsFile("/nonexistent/seeds.csv").status().code(), absl::StatusCode::kNotFound);
}

TEST(SeedsTest, ParsesLabelDescriptions) {
  auto l = ParseLabel("liver:3:#ff8000");
  ASSERT_TRUE(l.ok());
  EXPECT_EQ(l->name, "liver");
  EXPECT_EQ(l->label, 3);
  EXPECT_TRUE(l->has_colour);
  EXPECT_EQ(l->rgb[1], 0x80);
  EXPECT_FALSE(ParseLabel("kidney:2")->has_colour);
  EXPECT_THAT(ParseLabel("x:0").status().message(), HasSubstr("label"));
  EXPECT_THAT(ParseLabel("x:1:red").status().message(), HasSubstr("#rrggbb"));
}

// Slicer's markups: RAS and LPS lists, micrometres, names that give labels (integers,
// "background", --label names, Slicer's "-N" suffix), radii from descriptions, points not yet
// placed skipped; what is not a point list, or names no label, is refused naming the point.
TEST(SeedsTest, ReadsSlicerMarkups) {
  MarkupsOptions o;
  o.labels = {{"brain", 3}};
  o.default_radius = 7;
  const std::string path = WriteFile("m.mrk.json", R"({
    "@schema": "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/Schema/markups-schema-v1.0.3.json#",
    "markups": [
      {"type": "Fiducial", "coordinateSystem": "RAS", "coordinateUnits": "mm",
       "controlPoints": [
         {"id": "1", "label": "brain-1", "description": "r=12.5", "position": [10.0, -20.0, 30.0],
          "positionStatus": "defined"},
         {"id": "2", "label": "background", "position": [1.0, 2.0, 3.0]},
         {"id": "3", "label": "brain-2", "position": [0.0, 0.0, 0.0], "positionStatus": "preview"}]},
      {"type": "Fiducial", "coordinateSystem": "LPS", "coordinateUnits": "um",
       "controlPoints": [{"label": "2", "position": [1000.0, 2000.0, -3000.0]}]}]})");
  auto seeds = ReadSeedsFile(path, o);
  ASSERT_TRUE(seeds.ok()) << seeds.status();
  ASSERT_EQ(seeds->size(), 3u);
  const SeedSpec& a = (*seeds)[0];
  EXPECT_TRUE(a.lps);
  EXPECT_EQ(a.center, (std::array<double, 3>{-10, 20, 30}));  // RAS → LPS.
  EXPECT_DOUBLE_EQ(a.radius, 12.5);
  EXPECT_EQ(a.label, 3);
  EXPECT_EQ((*seeds)[1].label, 0);
  EXPECT_DOUBLE_EQ((*seeds)[1].radius, 7);
  EXPECT_EQ((*seeds)[2].center, (std::array<double, 3>{1, 2, -3}));  // µm → mm, LPS kept.
  EXPECT_EQ((*seeds)[2].label, 2);

  const std::string unnamed = WriteFile(
      "u.mrk.json",
      R"({"markups": [{"type": "Fiducial", "controlPoints": [{"label": "F-1", "position": [1, 2, 3]}]}]})");
  EXPECT_THAT(ReadSeedsFile(unnamed, o).status().message(),
              HasSubstr("markups[0].controlPoints[0] (\"F-1\"): its name names no label"));
  o.default_label = 1;
  auto labelled = ReadSeedsFile(unnamed, o);
  ASSERT_TRUE(labelled.ok());
  EXPECT_EQ((*labelled)[0].label, 1);
  EXPECT_THAT(
      ReadSeedsFile(
          WriteFile("line.mrk.json", R"({"markups": [{"type": "Line", "controlPoints": []}]})"), o)
          .status()
          .message(),
      HasSubstr("type \"Line\" is no seed list"));
  EXPECT_THAT(
      ReadSeedsFile(WriteFile("cs.mrk.json",
                              R"({"markups": [{"type": "Fiducial", "coordinateSystem": "XYZ"}]})"),
                    o)
          .status()
          .message(),
      HasSubstr("coordinateSystem \"XYZ\""));
  // Strings with escapes and a tab in a name: a real JSON parser.
  auto tab = ReadSeedsFile(WriteFile("t.mrk.json", R"({"markups": [{"type": "Fiducial",
      "controlPoints": [{"label": "bra\u0069n\t-4", "position": [1, 2, 3]}]}]})"),
                           o);
  ASSERT_TRUE(tab.ok()) << tab.status();
  EXPECT_EQ((*tab)[0].label, 3);
  EXPECT_THAT(ReadSeedsFile(WriteFile("bad.mrk.json", "{\"markups\": [}"), o).status().message(),
              HasSubstr("not valid JSON"));
}

// The share of a ball's voxels at the volume's lowest intensities: all of them in an air slab,
// none in tissue, whatever the direction matrix (the ball is measured in physical space).
TEST(SeedsTest, EmptyShareFindsAir) {
  volume::Volume v;
  v.frame.size = {20, 20, 20};
  v.frame.spacing = {1, 1, 2};
  const double c = std::cos(0.5), s = std::sin(0.5);
  v.frame.direction = {c, -s, 0, s, c, 0, 0, 0, 1};
  v.voxels.resize(v.frame.num_voxels());
  for (int k = 0; k < 20; ++k) {
    for (int j = 0; j < 20; ++j) {
      for (int i = 0; i < 20; ++i) {
        v.At(i, j, k) = k < 8 ? 0.0f : 100.0f + static_cast<float>((i * 7 + j * 13 + k) % 11);
      }
    }
  }
  const volume::Point3 air = v.frame.IndexToPhysical(10, 10, 3);
  const volume::Point3 tissue = v.frame.IndexToPhysical(10, 10, 14);
  EXPECT_DOUBLE_EQ(EmptyShare(v, {air[0], air[1], air[2]}, 3), 1.0);
  EXPECT_DOUBLE_EQ(EmptyShare(v, {tissue[0], tissue[1], tissue[2]}, 3), 0.0);
  const volume::Point3 edge = v.frame.IndexToPhysical(10, 10, 7.5);  // Half in each.
  const double half = EmptyShare(v, {edge[0], edge[1], edge[2]}, 4);
  EXPECT_GT(half, 0.3);
  EXPECT_LT(half, 0.7);
  EXPECT_EQ(EmptyShare(v, {1000, 0, 0}, 2), 0.0);  // No voxel in the ball.
}

}  // namespace
}  // namespace ddm::client

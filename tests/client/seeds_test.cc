// Seeds and label descriptions from the command line and from CSV / JSON files.
#include "seeds.h"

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

}  // namespace
}  // namespace ddm::client

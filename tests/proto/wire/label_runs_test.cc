// Label runs: a round trip at every label width, the size bound that sends a noisy image raw,
// and malformed payloads (not whole runs, empty runs, counts past or short of the grid) refused.
#include "ddm/wire/label_runs.h"

#include <cstdint>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace ddm::wire {
namespace {

using ::testing::HasSubstr;

// A 32³ image: background, a ball of `label`, a slab of 1.
std::vector<int32_t> Image(int32_t label) {
  std::vector<int32_t> v(32 * 32 * 32, 0);
  for (int k = 0; k < 32; ++k) {
    for (int j = 0; j < 32; ++j) {
      for (int i = 0; i < 32; ++i) {
        int32_t& x = v[(k * 32 + j) * 32 + i];
        if ((i - 16) * (i - 16) + (j - 12) * (j - 12) + (k - 16) * (k - 16) < 64) x = label;
        if (k >= 28) x = 1;
      }
    }
  }
  return v;
}

TEST(LabelRunsTest, RoundTripsAtEveryWidthInFewBytes) {
  for (const auto& [bytes, label] : {std::pair{1, 255}, std::pair{2, 65535}, std::pair{4, 70000}}) {
    const std::vector<int32_t> image = Image(label);
    const auto runs = EncodeLabelRuns(image, bytes, image.size() * bytes);
    ASSERT_TRUE(runs.has_value()) << bytes;
    EXPECT_EQ(runs->size() % (4 + bytes), 0u);
    EXPECT_LT(runs->size() * 10, image.size() * bytes) << "a ball and a slab are few runs";
    std::vector<int32_t> back;
    ASSERT_TRUE(DecodeLabelRuns(*runs, bytes, image.size(), &back).ok());
    EXPECT_EQ(back, image) << bytes;
  }
  std::vector<int32_t> none;
  ASSERT_TRUE(DecodeLabelRuns("", 1, 0, &none).ok());
  EXPECT_TRUE(none.empty());
}

TEST(LabelRunsTest, ANoisyImageIsNotEncodedPastTheBound) {
  std::vector<int32_t> noisy(1000);
  for (size_t i = 0; i < noisy.size(); ++i) noisy[i] = static_cast<int32_t>(i % 2);
  EXPECT_FALSE(EncodeLabelRuns(noisy, 1, noisy.size()).has_value());
  EXPECT_TRUE(EncodeLabelRuns(noisy, 1, 5 * noisy.size()).has_value());
}

TEST(LabelRunsTest, MalformedRunsAreDataLossNamingWhat) {
  std::vector<int32_t> out;
  const std::string one_run("\x08\x00\x00\x00\x02", 5);  // 8 voxels of label 2.
  ASSERT_TRUE(DecodeLabelRuns(one_run, 1, 8, &out).ok());
  EXPECT_EQ(out, std::vector<int32_t>(8, 2));
  struct Case {
    std::string runs;
    size_t voxels;
    const char* says;
  } cases[] = {
      {one_run.substr(0, 4), 8, "not a whole number"},
      {std::string("\x00\x00\x00\x00\x02", 5), 8, "empty"},
      {one_run, 7, "more than the grid's 7 voxels"},
      {one_run, 9, "8 voxels for a grid of 9"},
      {std::string("\xff\xff\xff\xff\x01", 5) + one_run, 8, "more than the grid's"},
  };
  for (const Case& c : cases) {
    const absl::Status s = DecodeLabelRuns(c.runs, 1, c.voxels, &out);
    EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss) << c.says;
    EXPECT_THAT(std::string(s.message()), HasSubstr(c.says));
  }
}

TEST(LabelRunsTest, AFewBytesClaimingAHugeGridAllocateNothing) {
  // One run of 2^32 - 1 voxels for a grid of 2^40: refused before the grid is allocated.
  std::vector<int32_t> out;
  const absl::Status s =
      DecodeLabelRuns(std::string("\xff\xff\xff\xff\x01", 5), 1, size_t{1} << 40, &out);
  EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(std::string(s.message()), HasSubstr("voxels for a grid of"));
  EXPECT_TRUE(out.empty());
}

}  // namespace
}  // namespace ddm::wire

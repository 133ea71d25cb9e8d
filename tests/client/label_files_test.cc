// Label description files as the tools write them: ITK-SNAP's, 3D Slicer's colour tables and
// the segments of a .seg.nrrd; what cannot be used is refused naming the file and line/field.
#include "label_files.h"

#include <filesystem>
#include <fstream>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace ddm::client {
namespace {

using ::testing::HasSubstr;

std::string WriteFile(const std::string& name, const std::string& text) {
  const std::string path = (std::filesystem::path(::testing::TempDir()) / name).string();
  std::ofstream(path, std::ios::binary) << text;
  return path;
}

TEST(LabelFilesTest, ReadsItkSnapAndSlicerDescriptions) {
  auto snap = ReadLabelDescriptions(
      WriteFile("snap.txt", R"(################################################
# ITK-SnAP Label Description File
# IDX   -R-  -G-  -B-  -A--  VIS MSH  LABEL
################################################
    0     0    0    0        0  0  0    "Clear Label"
    1   255    0    0        1  1  1    "Left ventricle"
    7     0  128  255        1  1  1    "Myo cardium"
)"));
  ASSERT_TRUE(snap.ok()) << snap.status();
  ASSERT_EQ(snap->size(), 2u);
  EXPECT_EQ((*snap)[0].label, 1);
  EXPECT_EQ((*snap)[0].name, "Left ventricle");
  EXPECT_EQ((*snap)[1].rgb, (std::array<uint8_t, 3>{0, 128, 255}));
  auto ctbl = ReadLabelDescriptions(WriteFile(
      "s.ctbl", "# 3D Slicer color table\n0 background 0 0 0 0\n3 liver 255 128 0 255\n"));
  ASSERT_TRUE(ctbl.ok()) << ctbl.status();
  ASSERT_EQ(ctbl->size(), 1u);
  EXPECT_EQ((*ctbl)[0].label, 3);
  EXPECT_EQ((*ctbl)[0].name, "liver");
  EXPECT_TRUE((*ctbl)[0].has_colour);
  EXPECT_THAT(ReadLabelDescriptions(WriteFile("bad.txt", "1 2 3 \"x\"\n")).status().message(),
              HasSubstr("bad.txt:1: expected IDX R G B A VIS MSH"));
  EXPECT_THAT(ReadLabelDescriptions(WriteFile("bad.ctbl", "x liver 1 2 3 4\n")).status().message(),
              HasSubstr("bad.ctbl:1: 'x' is not a label value"));
}

const char kSegHeader[] =
    "NRRD0004\ntype: unsigned char\ndimension: 3\nspace: left-posterior-superior\n"
    "sizes: 4 4 4\nspace directions: (1,0,0) (0,1,0) (0,0,1)\nkinds: domain domain domain\n"
    "encoding: raw\nspace origin: (0,0,0)\n"
    "Segment0_Color:=0.5 0.25 1\nSegment0_ID:=Segment_1\nSegment0_LabelValue:=1\n"
    "Segment0_Layer:=0\nSegment0_Name:=tumour\n"
    "Segment1_Color:=0 1 0\nSegment1_ID:=Segment_2\nSegment1_LabelValue:=2\n"
    "Segment1_Layer:=0\nSegment1_Name:=liver\n"
    "Segmentation_MasterRepresentation:=Binary labelmap\n\n";

TEST(LabelFilesTest, ReadsSlicerSegments) {
  const std::string path = WriteFile("a.seg.nrrd", std::string(kSegHeader) + std::string(64, '\1'));
  EXPECT_TRUE(IsSlicerSegmentation(path));
  EXPECT_FALSE(IsSlicerSegmentation("a.nrrd"));
  auto segments = ReadSlicerSegments(path);
  ASSERT_TRUE(segments.ok()) << segments.status();
  ASSERT_EQ(segments->size(), 2u);
  EXPECT_EQ((*segments)[0].info.name, "tumour");
  EXPECT_EQ((*segments)[0].info.label, 1);
  EXPECT_EQ((*segments)[0].info.rgb, (std::array<uint8_t, 3>{128, 64, 255}));
  EXPECT_EQ((*segments)[1].info.name, "liver");
  // Overlapping segments (a 4D file, or a segment in another layer) are refused, saying what
  // to do.
  std::string four = kSegHeader;
  four.replace(four.find("dimension: 3"), 12, "dimension: 4");
  EXPECT_THAT(ReadSlicerSegments(WriteFile("b.seg.nrrd", four)).status().message(),
              HasSubstr("overlapping segments"));
  std::string layered = kSegHeader;
  layered.replace(layered.find("Segment1_Layer:=0"), 17, "Segment1_Layer:=1");
  EXPECT_THAT(ReadSlicerSegments(WriteFile("c.seg.nrrd", layered)).status().message(),
              HasSubstr("Segment1 is in layer 1"));
  std::string unnamed = kSegHeader;
  unnamed.replace(unnamed.find("Segment0_Name:=tumour"), 21, "Segment0_Nme:=tumour");
  EXPECT_THAT(ReadSlicerSegments(WriteFile("d.seg.nrrd", unnamed)).status().message(),
              HasSubstr("Segment0: has no Name"));
}

}  // namespace
}  // namespace ddm::client

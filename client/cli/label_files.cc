// Label description files: ITK-SNAP's, Slicer's colour tables and .seg.nrrd segments.
#include "label_files.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <map>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "ddm/wire/text.h"

namespace ddm::client {
namespace {

absl::Status Bad(const std::string& where, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(where, ": ", what));
}

uint8_t Channel(double v) { return static_cast<uint8_t>(std::clamp(v, 0.0, 255.0)); }

}  // namespace

absl::StatusOr<std::vector<LabelInfo>> ReadLabelDescriptions(const std::string& path) {
  std::ifstream in(path);
  if (!in)
    return absl::NotFoundError(absl::StrCat("--label_descriptions ", path, ": cannot read it"));
  std::vector<LabelInfo> out;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    const std::string where = absl::StrCat("--label_descriptions ", path, ":", number);
    const absl::string_view l = absl::StripAsciiWhitespace(line);
    if (l.empty() || l[0] == '#') continue;
    LabelInfo info;
    const size_t quote = l.find('"');
    if (quote != absl::string_view::npos) {
      // ITK-SNAP: IDX R G B A VIS MSH "LABEL".
      const size_t end = l.rfind('"');
      if (end == quote) return Bad(where, "an unterminated \"label name\"");
      const std::vector<std::string> f =
          absl::StrSplit(l.substr(0, quote), ' ', absl::SkipWhitespace());
      int v[7];
      if (f.size() != 7) return Bad(where, "expected IDX R G B A VIS MSH \"LABEL\" (ITK-SNAP)");
      for (int k = 0; k < 7; ++k) {
        double x = 0;
        if (!absl::SimpleAtod(f[k], &x))
          return Bad(where, absl::StrCat("'", f[k], "' is not a number"));
        v[k] = static_cast<int>(x);
      }
      info.label = v[0];
      info.rgb = {Channel(v[1]), Channel(v[2]), Channel(v[3])};
      info.name = std::string(l.substr(quote + 1, end - quote - 1));
    } else {
      // Slicer: value name R G B A.
      const std::vector<std::string> f = absl::StrSplit(l, ' ', absl::SkipWhitespace());
      if (f.size() < 5) return Bad(where, "expected `value name R G B A` (3D Slicer)");
      double v[4] = {0, 0, 0, 0};
      if (!absl::SimpleAtoi(f[0], &info.label)) {
        return Bad(where, absl::StrCat("'", f[0], "' is not a label value"));
      }
      for (int k = 0; k < 3; ++k) {
        if (!absl::SimpleAtod(f[2 + k], &v[k])) {
          return Bad(where, absl::StrCat("'", f[2 + k], "' is not a colour channel"));
        }
      }
      info.name = f[1];
      info.rgb = {Channel(v[0]), Channel(v[1]), Channel(v[2])};
    }
    if (info.label <= 0) continue;  // The background ("Clear Label", "background").
    if (info.name.empty()) return Bad(where, "a label without a name");
    if (!wire::IsUtf8(info.name))
      return Bad(where, "a name that is not UTF-8 (save the file as UTF-8)");
    if (info.label > 65535) return Bad(where, "a label above 65535");
    for (const char c : info.name) {
      if (static_cast<unsigned char>(c) < 0x20) return Bad(where, "a control character in a name");
    }
    info.has_colour = true;
    out.push_back(info);
  }
  return out;
}

bool IsSlicerSegmentation(const std::string& path) {
  return absl::EndsWith(absl::AsciiStrToLower(path), ".seg.nrrd");
}

absl::StatusOr<std::vector<SlicerSegment>> ReadSlicerSegments(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot read it"));
  std::map<int, std::map<std::string, std::string>> fields;  // Segment index → key → value.
  std::string line;
  int dimension = 0;
  for (int lines = 0; lines < 100000 && std::getline(in, line); ++lines) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) break;  // The end of the header.
    if (absl::StartsWith(line, "dimension:")) {
      absl::SimpleAtoi(absl::StripAsciiWhitespace(line.substr(10)), &dimension);
    }
    const size_t sep = line.find(":=");
    if (!absl::StartsWith(line, "Segment") || sep == std::string::npos) continue;
    const std::string key = line.substr(7, sep - 7);  // "0_Name"
    const size_t underscore = key.find('_');
    int index = 0;
    if (underscore == std::string::npos || !absl::SimpleAtoi(key.substr(0, underscore), &index)) {
      continue;  // Segmentation_* fields.
    }
    fields[index][key.substr(underscore + 1)] = line.substr(sep + 2);
  }
  if (dimension == 4) {
    return absl::InvalidArgumentError(absl::StrCat(
        path,
        ": a segmentation with overlapping segments (several layers, a 4D file); export "
        "it from 3D Slicer as one labelmap (Segmentations > Export to files, labelmap)"));
  }
  std::vector<SlicerSegment> out;
  for (const auto& [index, f] : fields) {
    const std::string where = absl::StrCat(path, ": Segment", index);
    SlicerSegment s;
    auto name = f.find("Name");
    auto value = f.find("LabelValue");
    if (name == f.end() || name->second.empty()) return Bad(where, "has no Name");
    s.info.name = name->second;
    if (value == f.end() || !absl::SimpleAtoi(value->second, &s.info.label) || s.info.label < 1) {
      return Bad(where, "has no LabelValue >= 1");
    }
    if (auto layer = f.find("Layer"); layer != f.end()) absl::SimpleAtoi(layer->second, &s.layer);
    if (s.layer != 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, " is in layer ", s.layer,
                       ": overlapping segments; export the segmentation "
                       "from 3D Slicer as one labelmap"));
    }
    if (auto colour = f.find("Color"); colour != f.end()) {
      const std::vector<std::string> c = absl::StrSplit(colour->second, ' ', absl::SkipEmpty());
      double v[3];
      if (c.size() == 3 && absl::SimpleAtod(c[0], &v[0]) && absl::SimpleAtod(c[1], &v[1]) &&
          absl::SimpleAtod(c[2], &v[2])) {
        s.info.rgb = {Channel(std::lround(255 * v[0])), Channel(std::lround(255 * v[1])),
                      Channel(std::lround(255 * v[2]))};
        s.info.has_colour = true;
      }
    }
    out.push_back(s);
  }
  return out;
}

}  // namespace ddm::client

// Seed and label parsing: command-line texts, CSV, JSON and 3D Slicer markups files.
#include "seeds.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>
#include <google/protobuf/struct.pb.h>
#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <fstream>
#include <optional>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace ddm::client {
namespace {

// A label given as a number: an integer in [0, 2^31 - 1] (0: a background example; the server
// applies its own maximum).
// Checked before the conversion, which is undefined for values out of int32's range.
absl::StatusOr<int32_t> LabelOf(double v, const std::string& where) {
  if (!(v >= 0 && v <= 2147483647.0) || v != std::floor(v)) {
    return absl::InvalidArgumentError(
        where + ": label must be an integer from 0 (a background example) to 2147483647");
  }
  return static_cast<int32_t>(v);
}

absl::Status Check(const SeedSpec& s, const std::string& where) {
  for (const double c : s.center) {
    if (!std::isfinite(c))
      return absl::InvalidArgumentError(where + ": coordinates must be finite");
  }
  if (!(s.radius > 0) || !std::isfinite(s.radius)) {
    return absl::InvalidArgumentError(where + ": the radius must be > 0");
  }
  if (s.label < 0) return absl::InvalidArgumentError(where + ": the label must be >= 0");
  return absl::OkStatus();
}

using JsonValue = google::protobuf::Value;

// A JSON text as a generic value (protobuf's JSON parser: strings, escapes and all).
absl::StatusOr<JsonValue> ParseJson(const std::string& text, const std::string& where) {
  JsonValue v;
  const auto st = google::protobuf::util::JsonStringToMessage(text, &v);
  if (!st.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, ": not valid JSON (", std::string(st.message()), ")"));
  }
  return v;
}

// The member `key` of a JSON object, or null. Read through reflection, not Struct::fields():
// the map's inline accessors are compiled into this file, and under ThreadSanitizer
// (map_field.h adds two counters to MapFieldBase) they disagree with the layout of the Struct
// that libprotobuf, built without it, created. Reflection runs libprotobuf's own code.
const JsonValue* Member(const JsonValue& v, const char* key) {
  if (v.kind_case() != JsonValue::kStructValue) return nullptr;
  const google::protobuf::Struct& object = v.struct_value();
  const google::protobuf::Reflection* reflection = object.GetReflection();
  const google::protobuf::FieldDescriptor* fields =
      object.GetDescriptor()->FindFieldByNumber(google::protobuf::Struct::kFieldsFieldNumber);
  const int n = reflection->FieldSize(object, fields);
  for (int i = 0; i < n; ++i) {
    const google::protobuf::Message& entry = reflection->GetRepeatedMessage(object, fields, i);
    const google::protobuf::Reflection* er = entry.GetReflection();
    const google::protobuf::Descriptor* ed = entry.GetDescriptor();
    if (er->GetString(entry, ed->map_key()) == key) {
      return google::protobuf::DynamicCastToGenerated<JsonValue>(
          &er->GetMessage(entry, ed->map_value()));
    }
  }
  return nullptr;
}

std::string StringMember(const JsonValue& v, const char* key) {
  const JsonValue* m = Member(v, key);
  return m != nullptr && m->kind_case() == JsonValue::kStringValue ? m->string_value() : "";
}

// Three numbers of a JSON array, or false.
bool Triple(const JsonValue* v, std::array<double, 3>* out) {
  if (v == nullptr || v->kind_case() != JsonValue::kListValue || v->list_value().values_size() != 3)
    return false;
  for (int a = 0; a < 3; ++a) {
    const JsonValue& x = v->list_value().values(a);
    if (x.kind_case() != JsonValue::kNumberValue) return false;
    (*out)[a] = x.number_value();
  }
  return true;
}

absl::StatusOr<SeedSpec> SeedFromJson(const JsonValue& v, const std::string& where) {
  SeedSpec s;
  if (v.kind_case() == JsonValue::kListValue) {
    const auto& items = v.list_value().values();
    if (items.size() != 4 && items.size() != 5) {
      return absl::InvalidArgumentError(where + ": expected [x, y, z, r] or [x, y, z, r, label]");
    }
    for (const auto& item : items) {
      if (item.kind_case() != JsonValue::kNumberValue) {
        return absl::InvalidArgumentError(where + ": expected numbers");
      }
    }
    s.center = {items[0].number_value(), items[1].number_value(), items[2].number_value()};
    s.radius = items[3].number_value();
    if (items.size() == 5) {
      auto label = LabelOf(items[4].number_value(), where);
      if (!label.ok()) return label.status();
      s.label = *label;
    }
  } else if (v.kind_case() == JsonValue::kStructValue) {
    const JsonValue* radius = Member(v, "radius");
    if (!Triple(Member(v, "center"), &s.center) || radius == nullptr ||
        radius->kind_case() != JsonValue::kNumberValue) {
      return absl::InvalidArgumentError(where + ": needs \"center\": [x, y, z] and \"radius\"");
    }
    s.radius = radius->number_value();
    if (const JsonValue* label = Member(v, "label"); label != nullptr) {
      if (label->kind_case() != JsonValue::kNumberValue) {
        return absl::InvalidArgumentError(where + ": \"label\" must be a number");
      }
      auto l = LabelOf(label->number_value(), where);
      if (!l.ok()) return l.status();
      s.label = *l;
    }
  } else {
    return absl::InvalidArgumentError(where + ": expected an object or an array");
  }
  if (auto st = Check(s, where); !st.ok()) return st;
  return s;
}

// The label a markups point's name gives: an integer, "background" (or "bg"), or a --label
// name; Slicer's automatic "-N" suffix (its names are "LIST-1", "LIST-2", ...) is ignored.
std::optional<int32_t> LabelFromName(std::string name, const MarkupsOptions& o) {
  name = std::string(absl::StripAsciiWhitespace(name));
  // The whole name first ("Tumor-2" may be a --label name itself).
  for (const LabelInfo& l : o.labels) {
    if (absl::AsciiStrToLower(l.name) == absl::AsciiStrToLower(name)) return l.label;
  }
  const size_t dash = name.rfind('-');
  if (dash != std::string::npos && dash + 1 < name.size() && dash > 0 &&
      std::all_of(name.begin() + dash + 1, name.end(),
                  [](char c) { return std::isdigit(static_cast<unsigned char>(c)); })) {
    name = std::string(absl::StripAsciiWhitespace(name.substr(0, dash)));
  }
  int32_t n = 0;
  if (absl::SimpleAtoi(name, &n) && n >= 0) return n;
  const std::string lower = absl::AsciiStrToLower(name);
  if (lower == "background" || lower == "bg") return 0;
  for (const LabelInfo& l : o.labels) {
    if (absl::AsciiStrToLower(l.name) == lower) return l.label;
  }
  return std::nullopt;
}

// 3D Slicer's markups JSON (markups-schema-v1.0.x): every defined control point of its
// fiducial lists, in LPS mm.
absl::StatusOr<std::vector<SeedSpec>> SeedsFromMarkups(const JsonValue& root,
                                                       const std::string& where,
                                                       const MarkupsOptions& o) {
  const JsonValue* markups = Member(root, "markups");
  if (markups == nullptr || markups->kind_case() != JsonValue::kListValue) {
    return absl::InvalidArgumentError(where + ": a markups file needs a \"markups\" array");
  }
  std::vector<SeedSpec> out;
  for (int m = 0; m < markups->list_value().values_size(); ++m) {
    const JsonValue& node = markups->list_value().values(m);
    const std::string at = absl::StrCat(where, ": markups[", m, "]");
    const std::string type = StringMember(node, "type");
    if (type != "Fiducial" && type != "PointList") {
      return absl::InvalidArgumentError(absl::StrCat(
          at, ": a markup of type \"", type, "\" is no seed list (use a point list: Fiducial)"));
    }
    std::string system = StringMember(node, "coordinateSystem");
    if (system.empty()) system = "LPS";  // The schema's default.
    if (system != "LPS" && system != "RAS") {
      return absl::InvalidArgumentError(
          absl::StrCat(at, ": coordinateSystem \"", system, "\" is neither LPS nor RAS"));
    }
    const std::string units = StringMember(node, "coordinateUnits");
    double scale = 1;
    if (units == "um") {
      scale = 1e-3;
    } else if (!units.empty() && units != "mm") {
      return absl::InvalidArgumentError(
          absl::StrCat(at, ": coordinateUnits \"", units, "\" is neither mm nor um"));
    }
    const JsonValue* points = Member(node, "controlPoints");
    if (points == nullptr) continue;
    if (points->kind_case() != JsonValue::kListValue) {
      return absl::InvalidArgumentError(at + ": \"controlPoints\" must be an array");
    }
    for (int k = 0; k < points->list_value().values_size(); ++k) {
      const JsonValue& p = points->list_value().values(k);
      const std::string name = StringMember(p, "label");
      const std::string pat =
          absl::StrCat(at, ".controlPoints[", k, "]", name.empty() ? "" : " (\"" + name + "\")");
      const std::string status = StringMember(p, "positionStatus");
      if (!status.empty() && status != "defined") continue;  // Not placed yet.
      SeedSpec s;
      s.lps = true;
      if (!Triple(Member(p, "position"), &s.center)) {
        return absl::InvalidArgumentError(pat + ": needs \"position\": [x, y, z]");
      }
      for (double& c : s.center) c *= scale;
      if (system == "RAS") {
        s.center[0] = -s.center[0];
        s.center[1] = -s.center[1];
      }
      std::optional<int32_t> label = LabelFromName(name, o);
      if (!label && o.default_label >= 0) label = o.default_label;
      if (!label) {
        return absl::InvalidArgumentError(
            absl::StrCat(pat,
                         ": its name names no label (name the point or its list with an integer, "
                         "\"background\" or a --label NAME, or give --seed_label)"));
      }
      s.label = *label;
      s.radius = o.default_radius;
      // "r=R" (mm) in the point's description sets its own radius.
      const std::string d = StringMember(p, "description");
      if (const size_t at_r = d.find("r="); at_r != std::string::npos) {
        double r = 0;
        const std::string rest = d.substr(at_r + 2);
        const size_t len = rest.find_first_not_of("0123456789.eE+-");
        if (!absl::SimpleAtod(rest.substr(0, len), &r)) {
          return absl::InvalidArgumentError(pat + ": its description's r= is not a number");
        }
        s.radius = r * scale;
      }
      if (auto st = Check(s, pat); !st.ok()) return st;
      out.push_back(s);
    }
  }
  return out;
}

}  // namespace

bool SeedToLps(const volume::ImageFrame& frame, const std::string& space, volume::Point3* center,
               double* radius) {
  if (space == "voxel") {
    *center = frame.IndexToPhysical((*center)[0], (*center)[1], (*center)[2]);
    *radius *= std::min({frame.spacing[0], frame.spacing[1], frame.spacing[2]});
  } else if (space == "ras") {
    (*center)[0] = -(*center)[0];
    (*center)[1] = -(*center)[1];
  }
  const volume::Point3 index = frame.PhysicalToIndex(*center);
  for (int a = 0; a < 3; ++a) {
    if (!(index[a] >= -0.5 && index[a] <= frame.size[a] - 0.5)) return false;
  }
  return true;
}

absl::StatusOr<SeedSpec> ParseSeed(const std::string& text) {
  const std::vector<std::string> parts = absl::StrSplit(text, ',');
  const std::string where = absl::StrCat("--seed ", text);
  if (parts.size() != 4 && parts.size() != 5) {
    return absl::InvalidArgumentError(where + ": expected x,y,z,r[,label]");
  }
  SeedSpec s;
  double v[5] = {0, 0, 0, 0, 1};
  for (size_t i = 0; i < parts.size(); ++i) {
    if (!absl::SimpleAtod(absl::StripAsciiWhitespace(parts[i]), &v[i])) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": '", parts[i], "' is not a number"));
    }
  }
  s.center = {v[0], v[1], v[2]};
  s.radius = v[3];
  auto label = LabelOf(v[4], where);
  if (!label.ok()) return label.status();
  s.label = *label;
  if (auto st = Check(s, where); !st.ok()) return st;
  return s;
}

absl::StatusOr<std::vector<SeedSpec>> ReadSeedsFile(const std::string& path,
                                                    const MarkupsOptions& markups) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat("--seeds ", path, ": cannot open it"));
  std::stringstream text;
  text << in.rdbuf();
  std::vector<SeedSpec> out;
  if (absl::EndsWith(path, ".json")) {
    const std::string where = absl::StrCat("--seeds ", path);
    auto v = ParseJson(text.str(), where);
    if (!v.ok()) return v.status();
    if (Member(*v, "markups") != nullptr || absl::EndsWith(path, ".mrk.json")) {
      auto seeds = SeedsFromMarkups(*v, where, markups);
      if (!seeds.ok()) return seeds.status();
      out = *std::move(seeds);
    } else if (v->kind_case() != JsonValue::kListValue) {
      return absl::InvalidArgumentError(where + ": expected an array of seeds");
    } else {
      for (int i = 0; i < v->list_value().values_size(); ++i) {
        auto s = SeedFromJson(v->list_value().values(i), absl::StrCat(where, ": seed ", i));
        if (!s.ok()) return s.status();
        out.push_back(*s);
      }
    }
  } else {
    std::string line;
    int number = 0;
    while (std::getline(text, line)) {
      ++number;
      const absl::string_view l = absl::StripAsciiWhitespace(line);
      if (l.empty() || l[0] == '#' || std::isalpha(static_cast<unsigned char>(l[0]))) continue;
      auto s = ParseSeed(std::string(l));
      if (!s.ok()) {
        return absl::InvalidArgumentError(
            absl::StrCat("--seeds ", path, ":", number, ": ", s.status().message()));
      }
      out.push_back(*s);
    }
  }
  if (out.empty()) return absl::InvalidArgumentError(absl::StrCat("--seeds ", path, ": no seeds"));
  return out;
}

double EmptyShare(const volume::Volume& v, const std::array<double, 3>& center, double radius) {
  const size_t n = v.voxels.size();
  if (n == 0) return 0;
  // Percentiles of about a million voxels, evenly strided.
  const size_t stride = std::max<size_t>(1, n / (1 << 20));
  std::vector<float> sample;
  sample.reserve(n / stride + 1);
  for (size_t i = 0; i < n; i += stride) sample.push_back(v.voxels[i]);
  auto at = [&](double q) {
    const size_t k = std::min(sample.size() - 1, static_cast<size_t>(q * (sample.size() - 1)));
    std::nth_element(sample.begin(), sample.begin() + k, sample.end());
    return sample[k];
  };
  const float lo = at(0.005), hi = at(0.995);
  const float threshold = lo + 0.05f * (hi - lo);
  const volume::ImageFrame& f = v.frame;
  const volume::Point3 c = f.PhysicalToIndex({center[0], center[1], center[2]});
  // The ball's reach in index space along any axis, whatever the direction matrix.
  const double reach = radius / std::min({f.spacing[0], f.spacing[1], f.spacing[2]}) + 1;
  int lo_index[3], hi_index[3];
  for (int a = 0; a < 3; ++a) {
    lo_index[a] = std::max(0, static_cast<int>(std::floor(c[a] - reach)));
    hi_index[a] = std::min(f.size[a] - 1, static_cast<int>(std::ceil(c[a] + reach)));
  }
  size_t inside = 0, empty = 0;
  for (int k = lo_index[2]; k <= hi_index[2]; ++k) {
    for (int j = lo_index[1]; j <= hi_index[1]; ++j) {
      for (int i = lo_index[0]; i <= hi_index[0]; ++i) {
        const volume::Point3 p = f.IndexToPhysical(i, j, k);
        const double dx = p[0] - center[0], dy = p[1] - center[1], dz = p[2] - center[2];
        if (dx * dx + dy * dy + dz * dz > radius * radius) continue;
        ++inside;
        empty += v.At(i, j, k) <= threshold;
      }
    }
  }
  return inside == 0 ? 0.0 : static_cast<double>(empty) / inside;
}

absl::StatusOr<LabelInfo> ParseLabel(const std::string& text) {
  const std::vector<std::string> parts = absl::StrSplit(text, ':');
  const std::string where = absl::StrCat("--label ", text);
  if (parts.size() < 2 || parts.size() > 3 || parts[0].empty()) {
    return absl::InvalidArgumentError(where + ": expected NAME:label[:#rrggbb]");
  }
  LabelInfo info;
  info.name = parts[0];
  for (const char c : info.name) {
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
      return absl::InvalidArgumentError(where + ": the name must not hold control characters");
    }
  }
  if (info.name.size() > 256) {
    return absl::InvalidArgumentError(where + ": the name is longer than 256 bytes");
  }
  if (!absl::SimpleAtoi(parts[1], &info.label) || info.label < 1 || info.label > 65535) {
    return absl::InvalidArgumentError(where + ": the label must be an integer from 1 to 65535");
  }
  if (parts.size() == 3) {
    const std::string& c = parts[2];
    uint32_t rgb = 0;
    if (c.size() != 7 || c[0] != '#' || !absl::SimpleHexAtoi(c.substr(1), &rgb)) {
      return absl::InvalidArgumentError(where + ": the colour must be #rrggbb");
    }
    info.rgb = {static_cast<uint8_t>(rgb >> 16), static_cast<uint8_t>(rgb >> 8),
                static_cast<uint8_t>(rgb)};
    info.has_colour = true;
  }
  return info;
}

}  // namespace ddm::client

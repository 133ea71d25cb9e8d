// Seed and label parsing, with a small JSON reader for seeds files.
#include "seeds.h"

#include <cctype>
#include <cmath>
#include <cstring>
#include <fstream>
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

// A minimal JSON reader: numbers, arrays, objects (strings only as keys).
class Json {
 public:
  struct Value {
    enum Kind { kNumber, kArray, kObject } kind = kNumber;
    double number = 0;
    std::vector<Value> items;                            // kArray
    std::vector<std::pair<std::string, Value>> members;  // kObject
  };
  explicit Json(std::string text) : text_(std::move(text)) {}
  absl::StatusOr<Value> Parse() {
    Value v;
    if (!ParseValue(&v)) return absl::InvalidArgumentError(error_);
    Skip();
    if (at_ != text_.size()) return absl::InvalidArgumentError(Where("trailing characters"));
    return v;
  }

 private:
  std::string Where(const std::string& what) {
    return absl::StrCat(what, " at character ", at_ + 1);
  }
  void Skip() {
    while (at_ < text_.size() && std::isspace(static_cast<unsigned char>(text_[at_]))) ++at_;
  }
  bool Fail(const std::string& what) {
    if (error_.empty()) error_ = Where(what);
    return false;
  }
  bool ParseString(std::string* out) {
    if (text_[at_] != '"') return Fail("expected a string");
    const size_t end = text_.find('"', at_ + 1);
    if (end == std::string::npos) return Fail("unterminated string");
    *out = text_.substr(at_ + 1, end - at_ - 1);
    at_ = end + 1;
    return true;
  }
  bool ParseValue(Value* v) {
    Skip();
    if (at_ >= text_.size()) return Fail("unexpected end");
    const char c = text_[at_];
    if (c == '[') {
      v->kind = Value::kArray;
      ++at_;
      Skip();
      if (at_ < text_.size() && text_[at_] == ']') return ++at_, true;
      while (true) {
        v->items.emplace_back();
        if (!ParseValue(&v->items.back())) return false;
        Skip();
        if (at_ < text_.size() && text_[at_] == ',') {
          ++at_;
          continue;
        }
        if (at_ < text_.size() && text_[at_] == ']') return ++at_, true;
        return Fail("expected ',' or ']'");
      }
    }
    if (c == '{') {
      v->kind = Value::kObject;
      ++at_;
      Skip();
      if (at_ < text_.size() && text_[at_] == '}') return ++at_, true;
      while (true) {
        Skip();
        std::string key;
        if (at_ >= text_.size() || !ParseString(&key)) return Fail("expected a key");
        Skip();
        if (at_ >= text_.size() || text_[at_] != ':') return Fail("expected ':'");
        ++at_;
        v->members.emplace_back(key, Value());
        if (!ParseValue(&v->members.back().second)) return false;
        Skip();
        if (at_ < text_.size() && text_[at_] == ',') {
          ++at_;
          continue;
        }
        if (at_ < text_.size() && text_[at_] == '}') return ++at_, true;
        return Fail("expected ',' or '}'");
      }
    }
    size_t end = at_;
    while (end < text_.size() && (std::isdigit(static_cast<unsigned char>(text_[end])) ||
                                  std::strchr("+-.eE", text_[end]) != nullptr)) {
      ++end;
    }
    if (end == at_ || !absl::SimpleAtod(text_.substr(at_, end - at_), &v->number)) {
      return Fail("expected a number, array or object");
    }
    v->kind = Value::kNumber;
    at_ = end;
    return true;
  }
  std::string text_;
  size_t at_ = 0;
  std::string error_;
};

absl::StatusOr<SeedSpec> SeedFromJson(const Json::Value& v, const std::string& where) {
  SeedSpec s;
  if (v.kind == Json::Value::kArray) {
    if (v.items.size() != 4 && v.items.size() != 5) {
      return absl::InvalidArgumentError(where + ": expected [x, y, z, r] or [x, y, z, r, label]");
    }
    for (const auto& item : v.items) {
      if (item.kind != Json::Value::kNumber) {
        return absl::InvalidArgumentError(where + ": expected numbers");
      }
    }
    s.center = {v.items[0].number, v.items[1].number, v.items[2].number};
    s.radius = v.items[3].number;
    if (v.items.size() == 5) {
      auto label = LabelOf(v.items[4].number, where);
      if (!label.ok()) return label.status();
      s.label = *label;
    }
  } else if (v.kind == Json::Value::kObject) {
    bool center = false, radius = false;
    for (const auto& [key, m] : v.members) {
      if (key == "center" && m.kind == Json::Value::kArray && m.items.size() == 3) {
        for (int a = 0; a < 3; ++a) s.center[a] = m.items[a].number;
        center = true;
      } else if (key == "radius" && m.kind == Json::Value::kNumber) {
        s.radius = m.number;
        radius = true;
      } else if (key == "label" && m.kind == Json::Value::kNumber) {
        auto label = LabelOf(m.number, where);
        if (!label.ok()) return label.status();
        s.label = *label;
      }
    }
    if (!center || !radius) {
      return absl::InvalidArgumentError(where + ": needs \"center\": [x, y, z] and \"radius\"");
    }
  } else {
    return absl::InvalidArgumentError(where + ": expected an object or an array");
  }
  if (auto st = Check(s, where); !st.ok()) return st;
  return s;
}

}  // namespace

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

absl::StatusOr<std::vector<SeedSpec>> ReadSeedsFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat("--seeds ", path, ": cannot open it"));
  std::stringstream text;
  text << in.rdbuf();
  std::vector<SeedSpec> out;
  if (absl::EndsWith(path, ".json")) {
    auto v = Json(text.str()).Parse();
    if (!v.ok())
      return absl::InvalidArgumentError(absl::StrCat("--seeds ", path, ": ", v.status().message()));
    if (v->kind != Json::Value::kArray) {
      return absl::InvalidArgumentError(
          absl::StrCat("--seeds ", path, ": expected an array of seeds"));
    }
    for (size_t i = 0; i < v->items.size(); ++i) {
      auto s = SeedFromJson(v->items[i], absl::StrCat("--seeds ", path, ": seed ", i));
      if (!s.ok()) return s.status();
      out.push_back(*s);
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

absl::StatusOr<LabelInfo> ParseLabel(const std::string& text) {
  const std::vector<std::string> parts = absl::StrSplit(text, ':');
  const std::string where = absl::StrCat("--label ", text);
  if (parts.size() < 2 || parts.size() > 3 || parts[0].empty()) {
    return absl::InvalidArgumentError(where + ": expected NAME:label[:#rrggbb]");
  }
  LabelInfo info;
  info.name = parts[0];
  if (!absl::SimpleAtoi(parts[1], &info.label) || info.label < 1) {
    return absl::InvalidArgumentError(where + ": the label must be an integer >= 1");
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

// EditSession's ball checks and the overlay of SetParameters (by protobuf reflection, so that a
// field added to SegmentationParameters is editable without code here).
#include "edits.h"

#include <cmath>
#include <memory>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "ddm/engine/seeds.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/message.h"

namespace ddm::server {
namespace {

using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

// The fields of SegmentationParameters that fix the model's sampling at creation.
constexpr const char* kFixed[] = {"edge_length", "coarse_levels",    "sizing_regions",
                                  "adaptive",    "automatic_levels", "grow_seeds"};

bool IsFixed(const std::string& name) {
  for (const char* f : kFixed) {
    if (name == f) return true;
  }
  return false;
}

// `from`'s set fields replace `to`'s: singular messages recursively, everything else whole.
void Overlay(const Message& from, Message* to) {
  const Reflection* rf = from.GetReflection();
  const Reflection* rt = to->GetReflection();
  std::vector<const FieldDescriptor*> fields;
  rf->ListFields(from, &fields);
  for (const FieldDescriptor* f : fields) {
    if (!f->is_repeated() && f->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
      Overlay(rf->GetMessage(from, f), rt->MutableMessage(to, f));
      continue;
    }
    // The one field alone, merged into a cleared one: a copy of it.
    std::unique_ptr<Message> part(from.New());
    part->CopyFrom(from);
    std::vector<const FieldDescriptor*> others;
    part->GetReflection()->ListFields(*part, &others);
    for (const FieldDescriptor* o : others) {
      if (o != f) part->GetReflection()->ClearField(part.get(), o);
    }
    rt->ClearField(to, f);
    to->MergeFrom(*part);
  }
}

}  // namespace

absl::Status CheckBall(const std::string& field, const ddm::v1::Vec3* center, double radius,
                       int64_t label, int64_t min_label, const engine::Box3& bounds) {
  if (center == nullptr || !std::isfinite(center->x()) || !std::isfinite(center->y()) ||
      !std::isfinite(center->z())) {
    return absl::InvalidArgumentError(absl::StrCat(field, ".center must be set and finite"));
  }
  const engine::Vec3 c{center->x(), center->y(), center->z()};
  if (!bounds.Contains(c)) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ".center (", c.x, ", ", c.y, ", ", c.z, ") mm is outside the volume"));
  }
  if (!std::isfinite(radius) || !(radius > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ".radius must be > 0 mm (got ", radius, ")"));
  }
  if (label < min_label || label > engine::kMaxLabel) {
    return absl::InvalidArgumentError(absl::StrCat(field, ".label must be in ", min_label, "..",
                                                   engine::kMaxLabel, " (got ", label, ")"));
  }
  return absl::OkStatus();
}

absl::Status OverlayParameters(const std::string& field, const ddm::v1::SetParameters& set,
                               ddm::v1::SegmentationParameters* params) {
  ddm::v1::SegmentationParameters out = *params;
  for (int i = 0; i < set.clear_size(); ++i) {
    const std::string at = absl::StrCat(field, ".clear[", i, "]");
    const std::vector<std::string> path = absl::StrSplit(set.clear(i), '.');
    Message* m = &out;
    for (size_t k = 0; k < path.size(); ++k) {
      const FieldDescriptor* f = m->GetDescriptor()->FindFieldByName(path[k]);
      if (f == nullptr) {
        return absl::InvalidArgumentError(absl::StrCat(
            at, ": '", path[k].substr(0, 64), "' is not a field of ", m->GetDescriptor()->name()));
      }
      if (k == 0 && IsFixed(path[0])) {
        return absl::InvalidArgumentError(
            absl::StrCat(at, ": parameters.", path[0], " is fixed when the session is created"));
      }
      if (k + 1 == path.size()) {
        m->GetReflection()->ClearField(m, f);
      } else if (f->is_repeated() || f->cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE) {
        return absl::InvalidArgumentError(
            absl::StrCat(at, ": '", path[k], "' has no fields below it"));
      } else {
        m = m->GetReflection()->MutableMessage(m, f);
      }
    }
  }
  std::vector<const FieldDescriptor*> fields;
  set.parameters().GetReflection()->ListFields(set.parameters(), &fields);
  for (const FieldDescriptor* f : fields) {
    if (IsFixed(f->name())) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".parameters.", f->name(), " is fixed when the session is created"));
    }
  }
  Overlay(set.parameters(), &out);
  *params = std::move(out);
  return absl::OkStatus();
}

}  // namespace ddm::server

// EditSession requests from the command line: the edit flags, --set by protobuf reflection.
#include "edit_commands.h"

#include <algorithm>
#include <cmath>

#include "absl/flags/flag.h"
#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "flags.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/message.h"
#include "seeds.h"

namespace {

ddm::client::RepeatedFlag g_add_seed_flag(
    "add_seed", ddm::client::FlagGroup::kEdit, "x,y,z,r[,label]",
    "Paints a seed ball of a material (label >= 1; 1 when omitted; a new label is a new material) "
    "over the model, in --seed_space coordinates; its voxels train the label's model");
ddm::client::RepeatedFlag g_erase_flag(
    "erase", ddm::client::FlagGroup::kEdit, "x,y,z,r[,label]",
    "Erases a ball: it becomes `label` (0: background), or without one the label that surrounds "
    "it");
ddm::client::RepeatedFlag g_add_example_flag(
    "add_example", ddm::client::FlagGroup::kEdit, "x,y,z,r,label",
    "A ball of examples of a label (0: background) that trains the intensity models and is not "
    "painted");
ddm::client::RepeatedFlag g_set_flag(
    "set", ddm::client::FlagGroup::kEdit, "name=value",
    "Changes a parameter from the next iteration on: region_weight, curvature_weight, "
    "edge_weight, region_sigma, balloon=LABEL:SPEED[,...], intensity_model=auto|gaussian|"
    "mixture|parzen, step, coarse_step, reestimate_every, max_iterations, max_seconds, window, "
    "displacement_tolerance, volume_tolerance, ... (any field of the session's parameters)");
ddm::client::RepeatedFlag g_clear_flag(
    "clear", ddm::client::FlagGroup::kEdit, "name",
    "Resets a parameter to its default (balloon, max_iterations, forces.edge_weight, ...)");

}  // namespace

namespace ddm::client {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;

// The path of `name` in SegmentationParameters: itself when dotted, else the first of the
// top level, forces and convergence that has a field of that name; empty when none has.
std::vector<std::string> PathOf(const std::string& name) {
  if (name.find('.') != std::string::npos) return absl::StrSplit(name, '.');
  const Descriptor* top = ddm::v1::SegmentationParameters::descriptor();
  if (top->FindFieldByName(name) != nullptr) return {name};
  for (const char* sub : {"forces", "convergence"}) {
    if (top->FindFieldByName(sub)->message_type()->FindFieldByName(name) != nullptr) {
      return {sub, name};
    }
  }
  return {};
}

// Every settable name (for "did you mean").
std::vector<std::string> KnownNames() {
  std::vector<std::string> out;
  const Descriptor* top = ddm::v1::SegmentationParameters::descriptor();
  for (const Descriptor* d : {top, top->FindFieldByName("forces")->message_type(),
                              top->FindFieldByName("convergence")->message_type()}) {
    for (int i = 0; i < d->field_count(); ++i) {
      if (d->field(i)->cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE ||
          d->field(i)->name() == "balloon") {
        out.push_back(d->field(i)->name());
      }
    }
  }
  return out;
}

// The ball of an --add_seed / --erase / --add_example text in LPS mm.
absl::StatusOr<ddm::v1::Seed> Ball(const std::string& flag, const std::string& text,
                                   const volume::ImageFrame& frame, const std::string& space,
                                   bool label_required, int default_label, bool* has_label) {
  const std::string where = absl::StrCat("--", flag, " ", text);
  const std::vector<std::string> parts = absl::StrSplit(text, ',');
  if (parts.size() != 5 && (label_required || parts.size() != 4)) {
    return absl::InvalidArgumentError(absl::StrCat(
        where, label_required ? ": expected x,y,z,r,label" : ": expected x,y,z,r[,label]"));
  }
  double v[5] = {0, 0, 0, 0, static_cast<double>(default_label)};
  for (size_t i = 0; i < parts.size(); ++i) {
    if (!absl::SimpleAtod(absl::StripAsciiWhitespace(parts[i]), &v[i]) || !std::isfinite(v[i])) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": '", parts[i], "' is not a number"));
    }
  }
  if (has_label != nullptr) *has_label = parts.size() == 5;
  if (!(v[3] > 0)) return absl::InvalidArgumentError(where + ": the radius must be > 0");
  if (v[4] != std::floor(v[4]) || v[4] < 0 || v[4] > 65535) {
    return absl::InvalidArgumentError(where + ": the label must be a whole number in 0..65535");
  }
  volume::Point3 c = {v[0], v[1], v[2]};
  double r = v[3];
  if (!SeedToLps(frame, space, &c, &r)) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, ": the centre is outside the session's volume (see --seed_space)"));
  }
  ddm::v1::Seed s;
  s.mutable_center()->set_x(c[0]);
  s.mutable_center()->set_y(c[1]);
  s.mutable_center()->set_z(c[2]);
  s.set_radius(r);
  s.set_label(static_cast<int32_t>(v[4]));
  return s;
}

}  // namespace

absl::Status ApplySet(const std::string& text, ddm::v1::SegmentationParameters* params) {
  const std::string where = absl::StrCat("--set ", text);
  const size_t eq = text.find('=');
  if (eq == std::string::npos) return absl::InvalidArgumentError(where + ": expected name=value");
  const std::string name(absl::StripAsciiWhitespace(text.substr(0, eq)));
  const std::string value(absl::StripAsciiWhitespace(text.substr(eq + 1)));
  const std::vector<std::string> path = PathOf(name);
  if (path.empty()) {
    // The names within a third of their length in edits (or containing it).
    auto distance = [](const std::string& a, const std::string& b) {
      std::vector<size_t> d(b.size() + 1);
      for (size_t j = 0; j <= b.size(); ++j) d[j] = j;
      for (size_t i = 1; i <= a.size(); ++i) {
        size_t diagonal = d[0];
        d[0] = i;
        for (size_t j = 1; j <= b.size(); ++j) {
          const size_t up = d[j];
          d[j] = std::min({d[j] + 1, d[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
          diagonal = up;
        }
      }
      return d[b.size()];
    };
    std::vector<std::string> near;
    for (const std::string& k : KnownNames()) {
      if (distance(name, k) <= std::max<size_t>(1, k.size() / 3) ||
          (name.size() >= 3 && k.find(name) != std::string::npos)) {
        near.push_back(k);
      }
    }
    return absl::InvalidArgumentError(absl::StrCat(
        where, ": '", name, "' is not a parameter",
        near.empty() ? "" : absl::StrCat("; did you mean ", absl::StrJoin(near, " or "), "?")));
  }
  Message* m = params;
  for (size_t k = 0; k + 1 < path.size(); ++k) {
    const FieldDescriptor* f = m->GetDescriptor()->FindFieldByName(path[k]);
    if (f == nullptr || f->is_repeated() || f->cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": '", path[k], "' is not a group"));
    }
    m = m->GetReflection()->MutableMessage(m, f);
  }
  const FieldDescriptor* f = m->GetDescriptor()->FindFieldByName(path.back());
  if (f == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(where, ": '", name, "' is not a parameter"));
  }
  const auto* r = m->GetReflection();
  auto number = [&](double* out) -> absl::Status {
    if (!absl::SimpleAtod(value, out) || !std::isfinite(*out)) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": '", value, "' is not a number"));
    }
    return absl::OkStatus();
  };
  if (f->name() == "balloon" && f->is_repeated()) {
    r->ClearField(m, f);
    for (absl::string_view item : absl::StrSplit(value, ',')) {
      const std::vector<std::string> ls = absl::StrSplit(item, ':');
      int label = 0;
      double speed = 0;
      if (ls.size() != 2 || !absl::SimpleAtoi(ls[0], &label) || !absl::SimpleAtod(ls[1], &speed) ||
          !std::isfinite(speed)) {
        return absl::InvalidArgumentError(absl::StrCat(where, ": expected LABEL:SPEED[,...]"));
      }
      auto* b = static_cast<ddm::v1::Balloon*>(r->AddMessage(m, f));
      b->set_label(label);
      b->set_speed(speed);
    }
    return absl::OkStatus();
  }
  if (f->is_repeated()) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, ": '", name, "' is a list; not settable"));
  }
  switch (f->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE: {
      double d;
      if (auto st = number(&d); !st.ok()) return st;
      r->SetDouble(m, f, d);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_INT32:
    case FieldDescriptor::CPPTYPE_INT64: {
      int64_t i;
      if (!absl::SimpleAtoi(value, &i)) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, ": '", value, "' is not a whole number"));
      }
      if (f->cpp_type() == FieldDescriptor::CPPTYPE_INT32) {
        if (i < INT32_MIN || i > INT32_MAX) {
          return absl::InvalidArgumentError(absl::StrCat(where, ": out of range"));
        }
        r->SetInt32(m, f, static_cast<int32_t>(i));
      } else {
        r->SetInt64(m, f, i);
      }
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_BOOL: {
      bool b;
      if (!absl::SimpleAtob(value, &b)) {
        return absl::InvalidArgumentError(absl::StrCat(where, ": expected true or false"));
      }
      r->SetBool(m, f, b);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_ENUM: {
      // "gaussian" for INTENSITY_MODEL_KIND_GAUSSIAN.
      std::vector<std::string> names;
      for (int i = 0; i < f->enum_type()->value_count(); ++i) {
        const std::string full = f->enum_type()->value(i)->name();
        const std::string word = absl::AsciiStrToLower(full.substr(full.rfind('_') + 1));
        if (word == "unspecified") continue;
        names.push_back(word);
        if (absl::AsciiStrToLower(value) == word) {
          r->SetEnum(m, f, f->enum_type()->value(i));
          return absl::OkStatus();
        }
      }
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": expected ", absl::StrJoin(names, ", ")));
    }
    default:
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": '", name, "' is a group; set its fields (", name, ".FIELD=...)"));
  }
}

absl::StatusOr<std::vector<ddm::v1::Edit>> EditsFromFlags(const volume::ImageFrame& frame,
                                                          const std::string& space) {
  std::vector<ddm::v1::Edit> out;
  for (const std::string& t : g_add_seed_flag.values()) {
    auto b = Ball("add_seed", t, frame, space, false, 1, nullptr);
    if (!b.ok()) return b.status();
    if (b->label() < 1) {
      return absl::InvalidArgumentError(absl::StrCat(
          "--add_seed ", t, ": the label must be >= 1 (use --add_example for label 0)"));
    }
    *out.emplace_back().mutable_add_seed() = *b;
  }
  for (const std::string& t : g_erase_flag.values()) {
    bool has_label = false;
    auto b = Ball("erase", t, frame, space, false, 0, &has_label);
    if (!b.ok()) return b.status();
    auto* e = out.emplace_back().mutable_erase();
    *e->mutable_center() = b->center();
    e->set_radius(b->radius());
    if (has_label) e->set_to_label(b->label());
  }
  for (const std::string& t : g_add_example_flag.values()) {
    auto b = Ball("add_example", t, frame, space, true, 0, nullptr);
    if (!b.ok()) return b.status();
    *out.emplace_back().mutable_add_example() = *b;
  }
  if (!g_set_flag.values().empty() || !g_clear_flag.values().empty()) {
    ddm::v1::SetParameters set;
    for (const std::string& t : g_clear_flag.values()) {
      const std::vector<std::string> path = PathOf(t);
      if (path.empty()) {
        return absl::InvalidArgumentError(absl::StrCat("--clear ", t, ": not a parameter"));
      }
      set.add_clear(absl::StrJoin(path, "."));
    }
    for (const std::string& t : g_set_flag.values()) {
      if (auto st = ApplySet(t, set.mutable_parameters()); !st.ok()) return st;
    }
    *out.emplace_back().mutable_set_parameters() = std::move(set);
  }
  return out;
}

absl::StatusOr<ddm::v1::Edit> ControlEdit(const std::string& verb,
                                          const std::vector<std::string>& args) {
  ddm::v1::Edit e;
  if (verb == "pause") {
    e.mutable_pause();
  } else if (verb == "resume") {
    e.mutable_resume();
  } else if (verb == "step") {
    int n = 1;
    if (!args.empty() && (!absl::SimpleAtoi(args[0], &n) || n < 1 || n > 10000)) {
      return absl::InvalidArgumentError(
          absl::StrCat("step: '", args[0], "' is not a number of iterations in 1..10000"));
    }
    e.mutable_step()->set_iterations(n);
  } else if (verb == "rewind") {
    int64_t it = 0;
    if (args.empty() || !absl::SimpleAtoi(args[0], &it) || it < 0) {
      return absl::InvalidArgumentError(
          "rewind needs the ITERATION to return to (ddm sessions show SESSION: rewind from)");
    }
    e.mutable_rewind()->set_iteration(it);
  } else {
    return absl::InvalidArgumentError(absl::StrCat("unknown control ", verb));
  }
  return e;
}

}  // namespace ddm::client

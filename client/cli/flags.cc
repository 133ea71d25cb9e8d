// The command line's registry, parser and help.
#include "flags.h"

#include <algorithm>
#include <cstdint>
#include <map>
#include <utility>

#include "absl/flags/commandlineflag.h"
#include "absl/flags/reflection.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"

#ifndef DDM_VERSION
#define DDM_VERSION "unknown"
#endif

namespace ddm::client {
namespace {

struct FlagEntry {
  std::string name;
  FlagGroup group;
  std::string metavar;
  RepeatedFlag* repeated = nullptr;  // Else an Abseil flag.
  std::string help;                  // Repeated flags' (Abseil flags carry their own).
};

// In registration (definition) order, which the help keeps within a group.
std::vector<FlagEntry>& Registry() {
  static auto* r = new std::vector<FlagEntry>();
  return *r;
}

const FlagEntry* Find(const std::string& name) {
  for (const FlagEntry& e : Registry()) {
    if (e.name == name) return &e;
  }
  return nullptr;
}

struct Command {
  const char* name;
  const char* synopsis;
  const char* summary;
  std::vector<FlagGroup> groups;
  std::vector<const char*> extra;  // Flags of other groups that it takes too.
  size_t max_args = 0;             // Words after the command (SESSION, list|show ID, ...).
};

const std::vector<Command>& Commands() {
  using G = FlagGroup;
  static const auto* c = new std::vector<Command>{
      {"segment",
       "ddm segment --volume FILE --seed x,y,z,r[,label] [--seed ...] --out DIR",
       "Uploads a volume to ddm-server, evolves a Delaunay deformable model from the seeds, shows "
       "each iteration as it streams and writes the results to --out: the meshes (final.vtp, the "
       "series evolution.pvd), the label image (labels.nii.gz with its colour tables), overlays "
       "and summary.json.",
       {G::kInput, G::kSeeds, G::kForces, G::kSizing, G::kConvergence, G::kOutput, G::kSession,
        G::kView, G::kConnection},
       {},
       0},
      {"watch",
       "ddm watch SESSION --out DIR [--from N]",
       "Attaches to a session (one started with --detach, or by another client), streams its "
       "iterations and writes its results to --out as segment does.",
       {G::kWatch, G::kOutput, G::kSession, G::kConnection},
       {"volume", "truth", "label"},
       1},
      {"result",
       "ddm result SESSION --out DIR",
       "Writes a session's latest result to --out (give --volume for the overlays, --truth for "
       "Dice).",
       {G::kOutput, G::kConnection},
       {"volume", "truth", "label"},
       1},
      {"sessions",
       "ddm sessions list|show|cancel|delete [SESSION]",
       "Lists the sessions of your token, shows one, cancels one (it keeps its last result) or "
       "deletes one.",
       {G::kConnection},
       {},
       2},
      {"edit",
       "ddm edit SESSION [--add_seed x,y,z,r,label] [--erase x,y,z,r[,label]] [--set name=value]",
       "Steers a running (or finished, or paused) session between two of its iterations: paints "
       "seeds and erases balls in place, adds examples, changes parameters; all the edits of one "
       "call or none, as one new revision. A finished session that is edited evolves again.",
       {G::kEdit, G::kConnection},
       {"seed_space"},
       1},
      {"pause",
       "ddm pause SESSION",
       "Pauses a session after its current iteration (state PAUSED; edits still apply).",
       {G::kConnection},
       {},
       1},
      {"resume",
       "ddm resume SESSION",
       "Resumes a paused session, or evolves a finished or cancelled one again.",
       {G::kConnection},
       {},
       1},
      {"step",
       "ddm step SESSION [N]",
       "Runs N iterations (default 1) of a paused (or finished) session, then pauses it.",
       {G::kConnection},
       {},
       2},
      {"rewind",
       "ddm rewind SESSION ITERATION",
       "Returns the session's model to the state it had after ITERATION (one of its last 32: "
       "`ddm sessions show` says from which); the parameters stay, the iterations count on.",
       {G::kConnection},
       {},
       2},
      {"view",
       "ddm view SESSION [--volume FILE] [--listen 127.0.0.1:8080]",
       "Serves a live view of a session on a local web page: the evolving mesh in 3D, the "
       "volume's three patient planes with the labels' contours, the labels' volumes over the "
       "iterations; a click on a slice adds a seed, buttons pause, resume, step and rewind.",
       {G::kView, G::kConnection},
       {"volume"},
       1},
      {"volumes",
       "ddm volumes list|delete [VOLUME]",
       "Lists the volumes your token uploaded, or deletes one.",
       {G::kConnection},
       {},
       2},
      {"health",
       "ddm health",
       "Asks the server whether it serves: prints SERVING (exit 0) or NOT_SERVING (exit 1).",
       {G::kConnection},
       {},
       0},
      {"phantom",
       "ddm phantom sphere|balls|tori|multi|head --out FILE.nii.gz",
       "Writes a synthetic volume to try ddm on, with its ground truth beside it (FILE_truth): a "
       "sphere, two balls (seed one, add the other live with ddm edit or ddm view), two linked "
       "tori, three materials, or a T1/T2 head with its tissues, brain mask, slices and the seed "
       "points to click.",
       {G::kPhantom},
       {"out"},
       1},
  };
  return *c;
}

const Command* FindCommand(const std::string& name) {
  for (const Command& c : Commands()) {
    if (name == c.name) return &c;
  }
  return nullptr;
}

bool Takes(const Command& c, const FlagEntry& e) {
  return std::find(c.groups.begin(), c.groups.end(), e.group) != c.groups.end() ||
         std::find_if(c.extra.begin(), c.extra.end(), [&](const char* x) { return e.name == x; }) !=
             c.extra.end();
}

const char* GroupTitle(FlagGroup g) {
  switch (g) {
    case FlagGroup::kInput:
      return "Input";
    case FlagGroup::kSeeds:
      return "Seeds and labels";
    case FlagGroup::kForces:
      return "Forces and intensity models";
    case FlagGroup::kSizing:
      return "Sizing and coarse-to-fine levels";
    case FlagGroup::kConvergence:
      return "Steps, convergence and caps";
    case FlagGroup::kOutput:
      return "Output";
    case FlagGroup::kSession:
      return "Session and streaming";
    case FlagGroup::kWatch:
      return "Watching";
    case FlagGroup::kEdit:
      return "Edits";
    case FlagGroup::kView:
      return "Viewer";
    case FlagGroup::kConnection:
      return "Connection";
    case FlagGroup::kPhantom:
      return "Phantom";
    case FlagGroup::kHidden:
      return "";
  }
  return "";
}

// Edit distance (insertions, deletions, substitutions, adjacent transpositions).
size_t Distance(const std::string& a, const std::string& b) {
  std::vector<std::vector<size_t>> d(a.size() + 1, std::vector<size_t>(b.size() + 1));
  for (size_t i = 0; i <= a.size(); ++i) d[i][0] = i;
  for (size_t j = 0; j <= b.size(); ++j) d[0][j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    for (size_t j = 1; j <= b.size(); ++j) {
      d[i][j] = std::min(
          {d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1)});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1]) {
        d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
      }
    }
  }
  return d[a.size()][b.size()];
}

// The known names nearest to `name` (close in spelling, or containing it / contained in it),
// at most three, nearest first.
std::vector<std::string> Nearest(const std::string& name, const std::vector<std::string>& known) {
  std::vector<std::pair<size_t, std::string>> scored;
  for (const std::string& k : known) {
    size_t d = Distance(name, k);
    const bool close = d <= std::max<size_t>(1, std::min(name.size(), k.size()) / 3);
    const bool part =
        name.size() >= 3 && (absl::StrContains(k, name) || absl::StrContains(name, k));
    if (close || part) scored.emplace_back(close ? d : 100 + d, k);
  }
  std::sort(scored.begin(), scored.end());
  std::vector<std::string> out;
  for (size_t i = 0; i < scored.size() && i < 3; ++i) out.push_back(scored[i].second);
  return out;
}

std::string DidYouMean(const std::vector<std::string>& nearest, const char* prefix) {
  if (nearest.empty()) return "";
  std::vector<std::string> with;
  for (const std::string& n : nearest) with.push_back(prefix + n);
  return absl::StrCat("; did you mean ", absl::StrJoin(with, " or "), "?");
}

std::string TypeWord(const absl::CommandLineFlag& f) {
  if (f.IsOfType<double>()) return "a number";
  if (f.IsOfType<int>() || f.IsOfType<int64_t>()) return "a whole number";
  if (f.IsOfType<bool>()) return "true or false";
  if (f.IsOfType<std::vector<std::string>>()) return "a comma-separated list";
  return "a value";
}

absl::Status Usage(std::string what) { return absl::InvalidArgumentError(std::move(what)); }

// `text` wrapped to `width` columns, every line after the first indented by `indent`.
std::string Wrap(const std::string& text, size_t first_column, size_t indent, size_t width) {
  std::string out;
  size_t column = first_column;
  bool first = true;
  for (const absl::string_view word : absl::StrSplit(text, ' ', absl::SkipEmpty())) {
    if (!first && column + 1 + word.size() > width) {
      absl::StrAppend(&out, "\n", std::string(indent, ' '));
      column = indent;
    } else if (!first) {
      out += ' ';
      ++column;
    }
    absl::StrAppend(&out, word);
    column += word.size();
    first = false;
  }
  return out;
}

}  // namespace

FlagRegistration::FlagRegistration(const char* name, FlagGroup group, const char* metavar) {
  Registry().push_back({name, group, metavar, nullptr, ""});
}

RepeatedFlag::RepeatedFlag(const char* name, FlagGroup group, const char* metavar,
                           const char* help) {
  Registry().push_back({name, group, metavar, this, help});
}

absl::StatusOr<CommandLine> ParseCommandLine(int argc, char** argv) {
  CommandLine cl;
  std::vector<std::string> unknown;
  bool flags_end = false;
  // A boolean flag given without '=' and a "true"/"false" word after it: the word is not its
  // value (`--grow_seeds false` sets it); said if the word is left over.
  std::string bool_before, hint;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (flags_end || arg.size() < 2 || arg[0] != '-') {
      const std::string lower = absl::AsciiStrToLower(arg);
      if (!bool_before.empty() && hint.empty() &&
          (lower == "true" || lower == "false" || lower == "0" || lower == "1")) {
        hint = absl::StrCat(
            " (a boolean takes no separate value: --", bool_before, "=", lower,
            lower == "false" || lower == "0" ? absl::StrCat(" or --no", bool_before) : "", ")");
      }
      bool_before.clear();
      if (cl.command.empty()) {
        cl.command = arg;
      } else {
        cl.args.push_back(arg);
      }
      continue;
    }
    bool_before.clear();
    if (arg == "--") {
      flags_end = true;
      continue;
    }
    const std::string body = arg.substr(arg[1] == '-' ? 2 : 1);
    const size_t eq = body.find('=');
    std::string name = body.substr(0, eq);
    const bool has_value = eq != std::string::npos;
    std::string value = has_value ? body.substr(eq + 1) : "";
    if (name == "help" || name == "h" || name == "helpfull") {
      cl.help = true;
      continue;
    }
    if (name == "version") {
      cl.version = true;
      continue;
    }
    const FlagEntry* e = Find(name);
    bool negated = false;
    if (e == nullptr && absl::StartsWith(name, "no")) {
      const FlagEntry* positive = Find(name.substr(2));
      if (positive != nullptr && positive->repeated == nullptr) {
        const absl::CommandLineFlag* f = absl::FindCommandLineFlag(positive->name);
        if (f != nullptr && f->IsOfType<bool>() && !has_value) {
          e = positive;
          negated = true;
        }
      }
    }
    if (e == nullptr) {
      unknown.push_back(name);
      continue;
    }
    const std::string shown = "--" + e->name;
    if (e->repeated != nullptr) {
      if (!has_value) {
        if (i + 1 >= argc) return Usage(absl::StrCat(shown, " needs a value"));
        value = argv[++i];
      }
      e->repeated->Add(value);
      cl.given.insert(e->name);
      continue;
    }
    absl::CommandLineFlag* f = absl::FindCommandLineFlag(e->name);
    if (f == nullptr)
      return absl::InternalError(absl::StrCat(shown, " is registered but not defined"));
    if (f->IsOfType<bool>()) {
      if (negated) {
        value = "false";
      } else if (!has_value) {
        value = "true";
        bool_before = e->name;
      }
    } else if (!has_value) {
      if (i + 1 >= argc) return Usage(absl::StrCat(shown, " needs a value"));
      value = argv[++i];
    }
    std::string error;
    if (!f->ParseFrom(value, &error)) {
      return Usage(absl::StrCat(shown, ": '", value, "' is not ", TypeWord(*f)));
    }
    cl.given.insert(e->name);
  }
  if (cl.command == "help") {
    cl.help = true;
    cl.command = cl.args.empty() ? "" : cl.args[0];
    if (!cl.args.empty()) cl.args.erase(cl.args.begin());
  }
  const Command* command = FindCommand(cl.command);
  std::vector<std::string> command_names;
  for (const Command& c : Commands()) command_names.push_back(c.name);
  if (!cl.command.empty() && command == nullptr) {
    return Usage(absl::StrCat("unknown command ", cl.command,
                              DidYouMean(Nearest(cl.command, command_names), ""),
                              " (commands: ", absl::StrJoin(command_names, ", "), ")"));
  }
  if (!unknown.empty()) {
    // Suggestions from the command's own flags (from all without a command).
    std::vector<std::string> mine, all;
    for (const FlagEntry& e : Registry()) {
      if (e.group == FlagGroup::kHidden) continue;
      all.push_back(e.name);
      if (command != nullptr && Takes(*command, e)) mine.push_back(e.name);
    }
    const std::vector<std::string> nearest = Nearest(unknown[0], command != nullptr ? mine : all);
    return Usage(absl::StrCat("unknown flag --", unknown[0], DidYouMean(nearest, "--")));
  }
  if (cl.help || cl.version) return cl;
  if (command == nullptr) {
    return Usage(absl::StrCat("expected a command: ", absl::StrJoin(command_names, ", ")));
  }
  for (const FlagEntry& e : Registry()) {
    // Hidden flags (old spellings) are segment's.
    const bool applies = e.group == FlagGroup::kHidden ? command->name == std::string("segment")
                                                       : Takes(*command, e);
    if (cl.given.contains(e.name) && !applies) {
      return Usage(absl::StrCat("--", e.name, " does not apply to ddm ", command->name));
    }
  }
  if (cl.args.size() > command->max_args) {
    return Usage(absl::StrCat("unexpected argument '", cl.args[command->max_args], "' for ddm ",
                              command->name, hint));
  }
  return cl;
}

absl::StatusOr<std::string> HelpText(const std::string& name) {
  constexpr size_t kWidth = 100, kIndent = 28;
  if (name.empty()) {
    std::string out =
        "ddm: the command-line client of ddm-server (Delaunay deformable models).\n\nCommands:\n";
    for (const Command& c : Commands()) {
      absl::StrAppend(&out, "  ", c.synopsis, "\n      ", Wrap(c.summary, 6, 6, kWidth), "\n");
    }
    absl::StrAppend(&out, "\n",
                    Wrap("`ddm COMMAND --help` lists a command's flags, with their units and "
                         "defaults; `ddm --version` prints the version. Exit status: 0 done, 1 "
                         "failed (one line on stderr says why), 2 usage error, 130 interrupted.",
                         0, 0, kWidth),
                    "\n");
    return out;
  }
  const Command* c = FindCommand(name);
  if (c == nullptr) return absl::NotFoundError(absl::StrCat("unknown command ", name));
  std::string out =
      absl::StrCat("Usage: ", c->synopsis, " [flags]\n\n", Wrap(c->summary, 0, 0, kWidth), "\n");
  std::map<FlagGroup, std::vector<const FlagEntry*>> groups;
  for (const FlagEntry& e : Registry()) {
    if (e.group != FlagGroup::kHidden && Takes(*c, e)) groups[e.group].push_back(&e);
  }
  for (const auto& [group, entries] : groups) {
    absl::StrAppend(&out, "\n", GroupTitle(group), ":\n");
    for (const FlagEntry* e : entries) {
      std::string help = e->help;
      std::string default_value;
      if (e->repeated == nullptr) {
        const absl::CommandLineFlag* f = absl::FindCommandLineFlag(e->name);
        if (f == nullptr) continue;
        help = f->Help();
        default_value = f->DefaultValue();
      } else {
        help += " (repeatable)";
      }
      if (!default_value.empty()) absl::StrAppend(&help, " (default: ", default_value, ")");
      std::string head = absl::StrCat("  --", e->name, e->metavar.empty() ? "" : " ", e->metavar);
      if (head.size() + 2 > kIndent) {
        absl::StrAppend(&out, head, "\n", std::string(kIndent, ' '));
      } else {
        absl::StrAppend(&out, head, std::string(kIndent - head.size(), ' '));
      }
      absl::StrAppend(&out, Wrap(help, kIndent, kIndent, kWidth), "\n");
    }
  }
  return out;
}

std::string VersionText() { return absl::StrCat("ddm ", DDM_VERSION, " (protocol ddm.v1)\n"); }

}  // namespace ddm::client

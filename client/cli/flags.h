// The `ddm` command line: every flag registered with the group it belongs to, the commands and
// the groups each takes, a parser that knows them (an unknown flag is a usage error with a
// suggestion) and the help text, generated from the flags' own definitions.
#ifndef DDM_CLIENT_CLI_FLAGS_H_
#define DDM_CLIENT_CLI_FLAGS_H_

#include <string>
#include <vector>

#include "absl/container/flat_hash_set.h"
#include "absl/flags/flag.h"
#include "absl/status/statusor.h"

namespace ddm::client {

// What a flag sets, in the order the help lists the groups.
enum class FlagGroup {
  kInput,
  kSeeds,
  kForces,
  kSizing,
  kConvergence,
  kOutput,
  kSession,
  kWatch,
  kEdit,
  kView,
  kConnection,
  kPhantom,
  kHidden,  // Accepted, not listed (deprecated spellings).
};

// Registers the Abseil flag `name` (ABSL_FLAG in the same translation unit) in `group`;
// `metavar` names its value in the help ("" for a boolean). Use DDM_FLAG.
struct FlagRegistration {
  FlagRegistration(const char* name, FlagGroup group, const char* metavar);
};

// A flag whose values accumulate (--seed A --seed B), commas and all; not an Abseil flag.
class RepeatedFlag {
 public:
  RepeatedFlag(const char* name, FlagGroup group, const char* metavar, const char* help);
  const std::vector<std::string>& values() const { return values_; }
  void Add(std::string v) { values_.push_back(std::move(v)); }

 private:
  std::vector<std::string> values_;
};

// ABSL_FLAG(type, name, default_value, help) in `group` (a FlagGroup enumerator's name, e.g.
// kInput), its value called `metavar` in the help.
#define DDM_FLAG(group, metavar, type, name, default_value, help)            \
  ABSL_FLAG(type, name, default_value, help);                                \
  static const ::ddm::client::FlagRegistration ddm_flag_registration_##name( \
      #name, ::ddm::client::FlagGroup::group, metavar)

// A parsed command line.
struct CommandLine {
  std::string command;                     // The first word that is not a flag ("": none).
  std::vector<std::string> args;           // The words after it that are not flags.
  absl::flat_hash_set<std::string> given;  // The flags set on the command line.
  bool help = false;                       // --help, -h or `ddm help [COMMAND]`.
  bool version = false;                    // --version.
};

// Parses argv and sets the flags: `--name=value`, `--name value` (the next word, even one that
// starts with '-': a negative coordinate), `--name`, `--noname`, `--name=true|false` for booleans;
// `--` ends the flags. InvalidArgument (a usage error) for an unknown flag (with the nearest
// known ones), a missing or malformed value, or a flag the command does not take.
absl::StatusOr<CommandLine> ParseCommandLine(int argc, char** argv);

// The help of `command` ("": the overview of all commands); NotFound for an unknown command.
absl::StatusOr<std::string> HelpText(const std::string& command);

// The version line of `ddm --version`.
std::string VersionText();

}  // namespace ddm::client

#endif  // DDM_CLIENT_CLI_FLAGS_H_

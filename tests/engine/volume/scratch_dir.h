// A test process's scratch directory, <tmp>/<prefix>_<pid> (two builds' suites may run at once),
// created on first use and removed at exit.
#ifndef DDM_TESTS_ENGINE_VOLUME_SCRATCH_DIR_H_
#define DDM_TESTS_ENGINE_VOLUME_SCRATCH_DIR_H_

#include <unistd.h>

#include <filesystem>
#include <string>
#include <system_error>

namespace ddm::volume::testing {

// The path of `name` in this process's scratch directory named by `prefix` (one per process:
// the first call's prefix names it).
inline std::string ScratchPath(const std::string& prefix, const std::string& name) {
  struct Dir {
    explicit Dir(const std::string& prefix)
        : path(std::filesystem::temp_directory_path() / (prefix + "_" + std::to_string(getpid()))) {
      std::filesystem::create_directories(path);
    }
    ~Dir() {
      std::error_code ignored;
      std::filesystem::remove_all(path, ignored);
    }
    std::filesystem::path path;
  };
  static const Dir dir(prefix);
  return (dir.path / name).string();
}

}  // namespace ddm::volume::testing

#endif  // DDM_TESTS_ENGINE_VOLUME_SCRATCH_DIR_H_

// Test helpers for DICOM SEG files: what pydicom reads in them (dicom_seg_check.py, parsed
// here) and the errors dicom3tools' dciodvfy finds against the standard's IOD definitions.
#ifndef DDM_TESTS_CLIENT_DICOM_SEG_CHECK_H_
#define DDM_TESTS_CLIENT_DICOM_SEG_CHECK_H_

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <map>
#include <sstream>
#include <string>
#include <vector>

namespace ddm::testing_dicom {

struct SegFrame {
  int segment = 0;
  long count = 0;  // Set pixels.
  std::array<double, 3> position = {0, 0, 0};
  std::string source;  // Referenced SOP Instance UID.
  std::string bits;    // Its pixels (rows of columns), packed least significant bit first, hex.
};

struct SegSegment {
  int number = 0;
  std::array<int, 3> lab = {0, 0, 0};
  std::string algorithm_type, label;
};

struct PydicomSeg {
  std::map<std::string, std::string> facts;  // The one-value lines.
  std::vector<std::string> referenced_series;
  std::vector<SegSegment> segments;
  std::vector<SegFrame> frames;
  std::string output;  // Everything the script printed (for failure messages).
  bool ok = false;     // The script exited 0.
};

inline std::string RunCommand(const std::string& command, int* status) {
  std::string out;
  if (FILE* p = popen(command.c_str(), "r")) {
    char buf[4096];
    size_t n;
    while ((n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
    *status = pclose(p);
  } else {
    *status = -1;
  }
  return out;
}

// dicom_seg_check.py `seg` [`series_dir`], parsed.
inline PydicomSeg ReadWithPydicom(const std::string& script, const std::string& seg,
                                  const std::string& series_dir = "") {
  PydicomSeg r;
  int status = 0;
  r.output = RunCommand("/usr/bin/python3 '" + script + "' '" + seg + "'" +
                            (series_dir.empty() ? "" : " '" + series_dir + "'") + " 2>&1",
                        &status);
  r.ok = status == 0;
  std::istringstream lines(r.output);
  std::string line;
  while (std::getline(lines, line)) {
    std::istringstream in(line);
    std::string key;
    in >> key;
    if (key == "segment") {
      SegSegment s;
      in >> s.number >> s.lab[0] >> s.lab[1] >> s.lab[2] >> s.algorithm_type >> std::ws;
      std::getline(in, s.label);
      r.segments.push_back(s);
    } else if (key == "frame") {
      SegFrame f;
      in >> f.segment >> f.count >> f.position[0] >> f.position[1] >> f.position[2] >> f.source >>
          f.bits;
      r.frames.push_back(f);
    } else if (key == "referenced_series") {
      std::string uid;
      in >> uid;
      r.referenced_series.push_back(uid);
    } else if (!key.empty()) {
      std::string value;
      in >> std::ws;
      std::getline(in, value);
      r.facts[key] = value;
    }
  }
  return r;
}

// The lines of dciodvfy's report on `path` that are errors ("Error - ..."); one more when it
// did not run (exit status 127: no such command) or said nothing, so a missing tool fails.
inline std::vector<std::string> DciodvfyErrors(const std::string& path, std::string* report) {
  int status = 0;
  *report = RunCommand("dciodvfy '" + path + "' 2>&1", &status);
  std::vector<std::string> errors;
  if (!WIFEXITED(status) || WEXITSTATUS(status) == 127 || report->empty()) {
    errors.push_back("Error - dciodvfy (dicom3tools) did not run: " + *report);
  }
  std::istringstream lines(*report);
  std::string line;
  while (std::getline(lines, line)) {
    if (line.rfind("Error", 0) == 0) errors.push_back(line);
  }
  return errors;
}

}  // namespace ddm::testing_dicom

#endif  // DDM_TESTS_CLIENT_DICOM_SEG_CHECK_H_

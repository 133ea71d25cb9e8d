// Fuzzes the client's parsing of its user's seeds and labels: the first byte picks a
// "x,y,z,r,label" string, a "NAME:label:#rrggbb" label, a JSON seeds file or a CSV seeds file; the
// rest is the text. Errors are fine; a crash (deep nesting, huge numbers) or a seed that breaks
// the parser's promises is a bug.
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "seeds.h"

namespace {

std::string TempPath(const char* name) {
  const char* tmp = std::getenv("TMPDIR");
  const std::string dir = std::string(tmp ? tmp : "/tmp") + "/ddm-fuzz-" + std::to_string(getpid());
  mkdir(dir.c_str(), 0700);
  return dir + "/" + name;
}

void Check(const ddm::client::SeedSpec& s) {
  for (double c : s.center) {
    if (!std::isfinite(c)) std::abort();
  }
  if (!std::isfinite(s.radius) || !(s.radius > 0)) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const std::string text(reinterpret_cast<const char*>(data) + 1, size - 1);
  switch (data[0] % 4) {
    case 0:
      if (auto s = ddm::client::ParseSeed(text); s.ok()) Check(*s);
      break;
    case 1:
      (void)ddm::client::ParseLabel(text);
      break;
    default: {
      static const std::string json = TempPath("seeds.json"), csv = TempPath("seeds.csv");
      const std::string& path = data[0] % 4 == 2 ? json : csv;
      FILE* f = std::fopen(path.c_str(), "wb");
      if (f == nullptr) std::abort();
      if (!text.empty() && std::fwrite(text.data(), 1, text.size(), f) != text.size()) std::abort();
      std::fclose(f);
      if (auto seeds = ddm::client::ReadSeedsFile(path); seeds.ok()) {
        for (const auto& s : *seeds) Check(s);
      }
    }
  }
  return 0;
}

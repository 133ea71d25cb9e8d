// `ddm` end to end: a real ddm-server process and the real ddm binary. Outputs exist and parse
// back (VTK's reader for final.vtp, ITK for labels.nii.gz: the input's frame, Dice against the
// phantom's truth); `watch` after a killed client; bad input fails with one clear line and no
// half-written output.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"
#include "ddm/engine/metrics.h"
#include "ddm/volume/phantoms.h"
#include "ddm/volume/volume_io.h"
#include "dicom_seg_check.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace ddm::client {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

std::string Slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

struct Outcome {
  int code = -1;
  std::string out, err;
};

// Runs a shell command line with stdout and stderr captured.
Outcome Shell(const std::string& cmd, const fs::path& dir) {
  const fs::path out = dir / "cmd.out", err = dir / "cmd.err";
  const int status =
      std::system(absl::StrCat(cmd, " >", out.string(), " 2>", err.string()).c_str());
  Outcome r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = Slurp(out);
  r.err = Slurp(err);
  return r;
}

class Server {
 public:
  Server(const fs::path& dir, const std::string& extra = "", int port = 0) {
    const fs::path port_file = dir / "port";
    fs::remove(port_file);
    pid_ = fork();
    if (pid_ == 0) {
      const std::string cmd =
          absl::StrCat("exec ", DDM_SERVER_BINARY, " --listen=127.0.0.1:", port,
                       " --data_dir=", (dir / "data").string(), " --port_file=", port_file.string(),
                       " ", extra, " 2>", (dir / "server.log").string());
      execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    for (int i = 0; i < 400 && port_ == 0; ++i) {
      std::ifstream in(port_file);
      if (!(in >> port_)) port_ = 0;
      if (port_ == 0) absl::SleepFor(absl::Milliseconds(25));
    }
  }
  ~Server() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      waitpid(pid_, nullptr, 0);
    }
  }
  void Kill() {
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
    pid_ = -1;
  }
  std::string address() const { return absl::StrCat("127.0.0.1:", port_); }
  int port() const { return port_; }

 private:
  pid_t pid_ = -1;
  int port_ = 0;
};

class CliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ =
        fs::path(::testing::TempDir()) /
        ("ddm_cli_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) +
         "_" + std::to_string(getpid()));  // Runs of two builds at once must not collide.
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    // The client's upload digests: the test's own, not the user's cache.
    setenv("DDM_CACHE_DIR", (dir_ / "cache").c_str(), 1);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Ddm(const std::string& args) { return absl::StrCat(DDM_CLI_BINARY, " ", args); }

  // Starts `cmd` in the background (stderr to `err`) and waits until `file` exists.
  static pid_t Background(const std::string& cmd, const fs::path& err, const fs::path& file) {
    const pid_t pid = fork();
    if (pid == 0) {
      execl("/bin/sh", "sh", "-c", ("exec " + cmd + " 2>" + err.string()).c_str(),
            static_cast<char*>(nullptr));
      _exit(127);
    }
    for (int i = 0; i < 400 && !fs::exists(file); ++i) absl::SleepFor(absl::Milliseconds(25));
    return pid;
  }
  // A segmentation of a 40³ sphere that does not converge (cap `iterations`), plus `flags`.
  std::string LongSegment(const std::string& server, const fs::path& input, int iterations,
                          const fs::path& out, const std::string& flags = "") {
    return Ddm(absl::StrCat("segment ", flags, " --server ", server, " --volume ", input.string(),
                            " --seed 21,18,20,4,1 --displacement_tolerance 0 "
                            "--volume_tolerance 0 --series_every 1 --max_iterations ",
                            iterations, " --out ", out.string()));
  }

  // Checks the outputs of a finished run against the phantom it segmented.
  void ExpectOutputs(const fs::path& out, const volume::Phantom& ph, double min_dice) {
    for (const char* f :
         {"evolution.pvd", "final.vtp", "labels.nii.gz", "labels_itksnap.txt", "labels.ctbl",
          "overlay_axial.png", "overlay_coronal.png", "overlay_sagittal.png", "summary.json"}) {
      EXPECT_TRUE(fs::exists(out / f)) << f;
    }
    // No temp files left.
    for (const auto& e : fs::recursive_directory_iterator(out)) {
      EXPECT_EQ(e.path().string().find(".tmp"), std::string::npos) << e.path();
      EXPECT_EQ(e.path().filename().string().rfind(".partial-", 0), std::string::npos);
    }
    // PNGs are PNGs.
    EXPECT_EQ(Slurp(out / "overlay_axial.png").substr(1, 3), "PNG");
    // final.vtp through VTK's reader: the counts of the summary (the last snapshot).
    const std::string summary = Slurp(out / "summary.json");
    std::smatch m;
    ASSERT_TRUE(std::regex_search(summary, m, std::regex("\"vertices\": (\\d+),")));
    const int vertices = std::stoi(m[1]);
    ASSERT_TRUE(std::regex_search(summary, m, std::regex("\"triangles\": (\\d+),")));
    const int triangles = std::stoi(m[1]);
    EXPECT_GT(vertices, 100);
    const Outcome vtp = Shell(
        absl::StrCat("/usr/bin/python3 ", DDM_VTP_COUNTS, " ", (out / "final.vtp").string()), dir_);
    ASSERT_EQ(vtp.code, 0) << vtp.err;
    EXPECT_EQ(vtp.out, absl::StrCat(vertices, " ", triangles, " 1\n"));
    EXPECT_THAT(summary, HasSubstr("\"state\": \"finished\""));
    EXPECT_THAT(summary, HasSubstr("\"components\": 1, \"euler_characteristic\": 2"));
    // The label image: the input's grid and frame, and the right answer.
    auto labels = volume::ReadLabelImage((out / "labels.nii.gz").string());
    ASSERT_TRUE(labels.ok()) << labels.status();
    const volume::ImageFrame &a = labels->frame, &b = ph.truth.frame;
    EXPECT_EQ(a.size, b.size);
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(a.spacing[i], b.spacing[i], 1e-5);
      EXPECT_NEAR(a.origin[i], b.origin[i], 1e-4);
    }
    for (int i = 0; i < 9; ++i) EXPECT_NEAR(a.direction[i], b.direction[i], 1e-5);
    volume::LabelImage aligned = *labels;
    aligned.frame = b;  // Same grid up to float rounding in the NIfTI header.
    auto dice = engine::DiceScores(aligned, ph.truth);
    ASSERT_TRUE(dice.ok() && dice->size() == 1);
    EXPECT_GE((*dice)[0].dice, min_dice);
  }

  fs::path dir_;
};

TEST_F(CliTest, PhantomThenSegmentWritesOutputsThatParseBack) {
  Server server(dir_);
  ASSERT_GT(server.port(), 0);
  const Outcome health = Shell(Ddm(absl::StrCat("health --server ", server.address())), dir_);
  EXPECT_EQ(health.code, 0) << health.err;
  EXPECT_THAT(health.out, HasSubstr("SERVING"));
  const fs::path input = dir_ / "sphere.nii.gz";
  const Outcome ph =
      Shell(Ddm(absl::StrCat("phantom sphere --size 48 --out ", input.string())), dir_);
  ASSERT_EQ(ph.code, 0) << ph.err;
  ASSERT_TRUE(fs::exists(dir_ / "sphere_truth.nii.gz"));
  auto image = volume::ReadVolume(input.string());
  auto truth = volume::ReadLabelImage((dir_ / "sphere_truth.nii.gz").string());
  ASSERT_TRUE(image.ok() && truth.ok());
  // Seeds from a JSON file, in voxel units.
  std::ofstream(dir_ / "seeds.json") << R"([{"center": [25, 21, 24], "radius": 4, "label": 1}])";
  const fs::path out = dir_ / "run";
  const Outcome seg =
      Shell(Ddm(absl::StrCat("segment --server ", server.address(), " --volume ", input.string(),
                             " --seeds ", (dir_ / "seeds.json").string(),
                             " --seed_space voxel --label ball:1:#00ff00 --series_every 4 "
                             "--mesh_format stl,ply,obj --paraview_volume --out ",
                             out.string())),
            dir_);
  ASSERT_EQ(seg.code, 0) << seg.err;
  EXPECT_THAT(seg.err, HasSubstr("iteration"));  // Progress lines (stderr is not a TTY).
  EXPECT_THAT(seg.err, HasSubstr("FINISHED"));
  ExpectOutputs(out, {*image, *truth}, 0.98);
  // Where the wall time went: the client's phases in order, which add up to it, the evolution
  // inside the stream's.
  {
    const std::string summary = Slurp(out / "summary.json");
    auto number = [&](const std::string& key) {
      std::smatch m;
      EXPECT_TRUE(std::regex_search(summary, m, std::regex("\"" + key + "\": ([0-9.]+)"))) << key;
      return m.empty() ? -1.0 : std::stod(m[1]);
    };
    double sum = 0;
    for (const char* phase :
         {"read", "upload", "create", "first_snapshot", "evolution_stream", "result", "write"}) {
      const double t = number(phase);
      EXPECT_GE(t, 0) << phase;
      sum += t;
    }
    EXPECT_NEAR(sum, number("wall_seconds"), 0.01);
    EXPECT_GE(number("evolution_stream") + 0.002, number("evolution_seconds"));
    EXPECT_THAT(summary, ::testing::ContainsRegex("\"phases_seconds\": \\{\"read\""));
  }
  EXPECT_TRUE(fs::exists(out / "final_label_1.stl"));
  EXPECT_TRUE(fs::exists(out / "final.ply"));
  EXPECT_TRUE(fs::exists(out / "final.obj"));
  EXPECT_THAT(Slurp(out / "labels_itksnap.txt"), HasSubstr("\"ball\""));
  EXPECT_THAT(Slurp(out / "labels.ctbl"), HasSubstr("1 ball 0 255 0 255"));
  // The binary STL holds exactly the boundary triangles of label 1.
  const std::string stl = Slurp(out / "final_label_1.stl");
  uint32_t count = 0;
  std::memcpy(&count, stl.data() + 80, 4);
  EXPECT_EQ(stl.size(), 84u + 50u * count);
  // The series lists every mesh file.
  int files = 0;
  for (const auto& e : fs::directory_iterator(out / "mesh"))
    files += e.path().extension() == ".vtp";
  const std::string pvd = Slurp(out / "evolution.pvd");
  int listed = 0;
  for (size_t at = pvd.find("<DataSet"); at != std::string::npos;
       at = pvd.find("<DataSet", at + 1)) {
    ++listed;
  }
  // Snapshots at least 4 iterations apart (a busy client may miss some), and the last one.
  std::smatch m;
  const std::string summary = Slurp(out / "summary.json");
  ASSERT_TRUE(std::regex_search(summary, m, std::regex("\"iterations\": (\\d+)")));
  const int iterations = std::stoi(m[1]);
  std::vector<int> kept;
  for (const auto& e : fs::directory_iterator(out / "mesh")) {
    kept.push_back(std::stoi(e.path().filename().string().substr(5, 5)));
  }
  std::sort(kept.begin(), kept.end());
  ASSERT_GE(kept.size(), 3u);
  EXPECT_EQ(kept.front(), 0);
  EXPECT_EQ(kept.back(), iterations);
  for (size_t i = 1; i + 1 < kept.size(); ++i) EXPECT_GE(kept[i] - kept[i - 1], 4) << kept[i];
  EXPECT_GE(static_cast<int>(kept.size()), iterations / 8) << iterations;
  EXPECT_EQ(listed, files);
  // ParaView's files through VTK's readers: the volume and the labels on the input's frame,
  // their voxels exactly, in LPS; the state names the series, the volume and the labels, which
  // exist.
  const Outcome pv =
      Shell(absl::StrCat("/usr/bin/python3 ", DDM_PARAVIEW_FILES, " ", out.string()), dir_);
  ASSERT_EQ(pv.code, 0) << pv.err;
  auto labels_read = volume::ReadLabelImage((out / "labels.nii.gz").string());
  ASSERT_TRUE(labels_read.ok());
  auto expect_image = [&](const std::string& name, const volume::ImageFrame& f, double sum) {
    std::string want = absl::StrCat(name, " dims ", f.size[0], " ", f.size[1], " ", f.size[2]);
    EXPECT_THAT(pv.out, HasSubstr(want + "\n"));
    std::smatch g;
    ASSERT_TRUE(std::regex_search(pv.out, g, std::regex(name + " origin (\\S+) (\\S+) (\\S+)")));
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(std::stod(g[a + 1]), f.origin[a], 1e-9) << name;
    ASSERT_TRUE(std::regex_search(pv.out, g, std::regex(name + " spacing (\\S+) (\\S+) (\\S+)")));
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(std::stod(g[a + 1]), f.spacing[a], 1e-9) << name;
    ASSERT_TRUE(std::regex_search(pv.out, g, std::regex(name + " sum (\\S+)")));
    EXPECT_NEAR(std::stod(g[1]), sum, 1e-6 * std::max(1.0, std::fabs(sum))) << name;
    EXPECT_THAT(pv.out, HasSubstr(name + " space LPS\n"));
  };
  double volume_sum = 0, labels_sum = 0;
  for (const float v : image->voxels) volume_sum += v;
  for (const int32_t v : labels_read->voxels) labels_sum += v;
  expect_image("volume", image->frame, volume_sum);
  expect_image("labels", labels_read->frame, labels_sum);
  EXPECT_THAT(pv.out, HasSubstr("final space LPS\n"));
  EXPECT_THAT(summary, HasSubstr("\"mesh_space\": \"LPS\""));
  for (const char* f : {"evolution.pvd", "volume.vti", "labels.vti"}) {
    EXPECT_THAT(pv.out, HasSubstr(absl::StrCat("state ", f, " exists\n")));
  }
  EXPECT_THAT(pv.out, ::testing::Not(HasSubstr("missing")));
  // sessions list / show know it.
  const Outcome list = Shell(Ddm(absl::StrCat("sessions list --server ", server.address())), dir_);
  EXPECT_EQ(list.code, 0);
  EXPECT_THAT(list.out, HasSubstr("FINISHED"));
  // `ddm result` without --label: the names and colours the session was created with.
  const std::string session = list.out.substr(0, list.out.find(' '));
  const fs::path again = dir_ / "again";
  const Outcome result = Shell(Ddm(absl::StrCat("result ", session, " --server ", server.address(),
                                                " --out ", again.string())),
                               dir_);
  ASSERT_EQ(result.code, 0) << result.err;
  EXPECT_THAT(Slurp(again / "labels.ctbl"), HasSubstr("1 ball 0 255 0 255"));
  EXPECT_THAT(Slurp(again / "labels_itksnap.txt"), HasSubstr("\"ball\""));
  // The same file again: the server has its bytes (the digest goes first and is answered at
  // once), the same volume id, one copy.
  const Outcome second = Shell(
      Ddm(absl::StrCat("segment --server ", server.address(), " --volume ", input.string(),
                       " --seed 1,2,3,4 --seed_space voxel --max_iterations 2 --no_series --out ",
                       (dir_ / "second").string())),
      dir_);
  EXPECT_THAT(second.err, HasSubstr("the server already had " + input.string()));
  const Outcome volumes = Shell(Ddm("volumes list --server " + server.address()), dir_);
  EXPECT_EQ(std::count(volumes.out.begin(), volumes.out.end(), '\n'), 1) << volumes.out;
}

TEST_F(CliTest, BackgroundSeedsAndExamplesTrainWithoutPainting) {
  // A sphere with a label-0 seed in its background and the truth's background as examples
  // (relabelled: file value 0 is background, 1 unknown): the sphere still comes out right and
  // no label 0 region is painted over it.
  Server server(dir_);
  const fs::path input = dir_ / "sphere.nii.gz";
  ASSERT_EQ(Shell(Ddm(absl::StrCat("phantom sphere --size 48 --out ", input.string())), dir_).code,
            0);
  auto image = volume::ReadVolume(input.string());
  auto truth = volume::ReadLabelImage((dir_ / "sphere_truth.nii.gz").string());
  ASSERT_TRUE(image.ok() && truth.ok());
  const fs::path out = dir_ / "run";
  const Outcome seg =
      Shell(Ddm(absl::StrCat("segment --server ", server.address(), " --volume ", input.string(),
                             " --seed_space voxel --seed 25,21,24,4,1 --seed 3,3,3,2,0 --examples ",
                             (dir_ / "sphere_truth.nii.gz").string(),
                             " --examples_labels 0=0 --out ", out.string())),
            dir_);
  ASSERT_EQ(seg.code, 0) << seg.err;
  EXPECT_THAT(seg.err, HasSubstr("FINISHED (CONVERGED)"));
  ExpectOutputs(out, {*image, *truth}, 0.98);
}

TEST_F(CliTest, SecondVolumeIsASecondChannel) {
  // A ball that each channel alone confuses with half of the background: --volume twice finds
  // it; the first volume alone does not.
  Server server(dir_);
  volume::PhantomOptions o;
  o.frame.size = {40, 40, 40};
  o.frame.spacing = {1, 1, 1.2};
  o.noise_sigma = 20;
  const volume::TwoChannelPhantom p = volume::MakeTwoChannelPhantom(o);
  const fs::path a = dir_ / "a.nii.gz", b = dir_ / "b.nii.gz";
  ASSERT_TRUE(volume::WriteVolume(a.string(), p.a).ok());
  ASSERT_TRUE(volume::WriteVolume(b.string(), p.b).ok());
  const std::string seed = " --seed_space voxel --seed 19.5,19.5,19.5,4,1";
  const Outcome both =
      Shell(Ddm(absl::StrCat("segment --server ", server.address(), " --volume ", a.string(),
                             " --volume ", b.string(), seed, " --out ", (dir_ / "both").string())),
            dir_);
  ASSERT_EQ(both.code, 0) << both.err;
  EXPECT_THAT(both.err, HasSubstr("FINISHED (CONVERGED)"));
  ExpectOutputs(dir_ / "both", {p.a, p.truth}, 0.9);
  const Outcome one = Shell(Ddm(absl::StrCat("segment --server ", server.address(), " --volume ",
                                             a.string(), seed, " --out ", (dir_ / "one").string())),
                            dir_);
  ASSERT_EQ(one.code, 0) << one.err;
  auto labels = volume::ReadLabelImage((dir_ / "one" / "labels.nii.gz").string());
  ASSERT_TRUE(labels.ok());
  auto dice = engine::DiceScores(*labels, p.truth);
  ASSERT_TRUE(dice.ok());
  EXPECT_TRUE(dice->empty() || (*dice)[0].dice < 0.8);
}

TEST_F(CliTest, ObliqueAnisotropicVolumeKeepsItsFrame) {
  Server server(dir_);
  volume::PhantomOptions o;
  o.frame.size = {56, 52, 24};
  o.frame.spacing = {0.9, 1.0, 2.5};
  o.frame.origin = {-30, 10, 5};
  const double c = std::cos(0.35), s = std::sin(0.35);
  o.frame.direction = {c, -s, 0, s, c, 0, 0, 0, 1};
  const volume::Phantom ph = volume::SpherePhantom(o);
  const fs::path input = dir_ / "oblique.nii.gz";
  ASSERT_TRUE(volume::WriteVolume(input.string(), ph.image).ok());
  const volume::Point3 centre = o.frame.IndexToPhysical(28, 24, 12);
  const fs::path out = dir_ / "run";
  const Outcome seg = Shell(
      Ddm(absl::StrCat("segment --quiet --server ", server.address(), " --volume ", input.string(),
                       " --seed ", centre[0] + 1, ",", centre[1] - 1, ",", centre[2],
                       ",5,1 --mesh_space ras --paraview_volume --out ", out.string())),
      dir_);
  ASSERT_EQ(seg.code, 0) << seg.err;
  EXPECT_EQ(seg.err, "");  // --quiet.
  ExpectOutputs(out, ph, 0.97);
  // In RAS: the meshes and the ParaView copies say so; the volume's origin and the direction's
  // first two rows are negated (the file's frame: NIfTI rounds it to float).
  const volume::ImageFrame f = *volume::ReadImageFrame(input.string());
  const Outcome pv =
      Shell(absl::StrCat("/usr/bin/python3 ", DDM_PARAVIEW_FILES, " ", out.string()), dir_);
  ASSERT_EQ(pv.code, 0) << pv.err;
  EXPECT_THAT(pv.out, HasSubstr("final space RAS\n"));
  EXPECT_THAT(Slurp(out / "summary.json"), HasSubstr("\"mesh_space\": \"RAS\""));
  EXPECT_THAT(pv.out, HasSubstr("volume space RAS\n"));
  std::smatch g;
  ASSERT_TRUE(std::regex_search(pv.out, g, std::regex("volume origin (\\S+) (\\S+) (\\S+)")));
  EXPECT_NEAR(std::stod(g[1]), -f.origin[0], 1e-9);
  EXPECT_NEAR(std::stod(g[2]), -f.origin[1], 1e-9);
  EXPECT_NEAR(std::stod(g[3]), f.origin[2], 1e-9);
  ASSERT_TRUE(std::regex_search(pv.out, g, std::regex("volume direction((?: \\S+){9})")));
  const std::vector<std::string> d = absl::StrSplit(std::string(g[1]).substr(1), ' ');
  ASSERT_EQ(d.size(), 9u);
  for (int i = 0; i < 9; ++i) {
    EXPECT_NEAR(std::stod(d[i]), (i < 6 ? -1 : 1) * f.direction[i], 1e-9) << i;
  }
}

// --truth on the right grid but not a label image (its header is checked before the upload,
// its voxels read beside the evolution): the run stops as soon as they are, the session and the
// upload are deleted, nothing is left in --out, and the command fails naming the file.
TEST_F(CliTest, ATruthThatIsNoLabelImageStopsTheRunAndLeavesNothing) {
  Server server(dir_);
  const fs::path input = dir_ / "sphere.nii.gz";
  ASSERT_EQ(Shell(Ddm(absl::StrCat("phantom sphere --size 32 --out ", input.string())), dir_).code,
            0);
  const fs::path out = dir_ / "run";
  const Outcome seg =
      Shell(Ddm(absl::StrCat("segment --quiet --server ", server.address(), " --volume ",
                             input.string(), " --seed_space voxel --seed 16,16,16,4,1 --truth ",
                             input.string(), " --out ", out.string())),
            dir_);
  EXPECT_EQ(seg.code, 1);
  EXPECT_THAT(seg.err, HasSubstr(input.string()));
  EXPECT_THAT(seg.err, HasSubstr("labels are integers >= 0"));
  EXPECT_THAT(seg.err, HasSubstr("the session is deleted"));
  EXPECT_EQ(std::count(seg.err.begin(), seg.err.end(), '\n'), 1) << seg.err;
  EXPECT_FALSE(fs::exists(out));
  const std::string srv = " --server " + server.address();
  EXPECT_EQ(Shell(Ddm("sessions list" + srv), dir_).out, "no sessions\n");
  EXPECT_EQ(Shell(Ddm("volumes list" + srv), dir_).out, "");
}

TEST_F(CliTest, WatchAfterAKilledClientContinues) {
  Server server(dir_);
  const fs::path input = dir_ / "sphere.nii.gz";
  ASSERT_EQ(Shell(Ddm(absl::StrCat("phantom sphere --size 40 --out ", input.string())), dir_).code,
            0);
  // A run that does not converge: 200 iterations.
  const fs::path out = dir_ / "first";
  const pid_t client = Background(LongSegment(server.address(), input, 200, out), "/dev/null",
                                  out / "mesh" / "iter_00003.vtp");
  kill(client, SIGKILL);
  waitpid(client, nullptr, 0);
  const Outcome list = Shell(Ddm(absl::StrCat("sessions list --server ", server.address())), dir_);
  ASSERT_EQ(list.code, 0) << list.err;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(list.out, m, std::regex("(r0-s-[0-9a-f]+)"))) << list.out;
  const std::string id = m[1];
  const fs::path again = dir_ / "again";
  const Outcome watch =
      Shell(Ddm(absl::StrCat("watch ", id, " --server ", server.address(), " --volume ",
                             input.string(), " --out ", again.string())),
            dir_);
  ASSERT_EQ(watch.code, 0) << watch.err;
  const std::string summary = Slurp(again / "summary.json");
  EXPECT_THAT(summary, HasSubstr("\"iterations\": 200"));
  EXPECT_THAT(summary, HasSubstr("\"stop_reason\": \"max_iterations\""));
  EXPECT_TRUE(fs::exists(again / "labels.nii.gz"));
  EXPECT_TRUE(fs::exists(again / "overlay_axial.png"));
  // `ddm result` of the ended session: the same labels, and Dice against the truth.
  const fs::path result_dir = dir_ / "result";
  const fs::path truth = dir_ / "sphere_truth.nii.gz";
  const Outcome result =
      Shell(Ddm(absl::StrCat("result ", id, " --server ", server.address(), " --truth ",
                             truth.string(), " --out ", result_dir.string())),
            dir_);
  ASSERT_EQ(result.code, 0) << result.err;
  auto watched = volume::ReadLabelImage((again / "labels.nii.gz").string());
  auto fetched = volume::ReadLabelImage((result_dir / "labels.nii.gz").string());
  auto reference = volume::ReadLabelImage(truth.string());
  ASSERT_TRUE(watched.ok() && fetched.ok() && reference.ok());
  EXPECT_EQ(watched->voxels, fetched->voxels);
  auto dice = engine::DiceScores(*fetched, *reference);
  ASSERT_TRUE(dice.ok() && dice->size() == 1);
  EXPECT_THAT(Slurp(result_dir / "summary.json"),
              HasSubstr(absl::StrFormat("\"dice\": {\"1\": %.4f}", (*dice)[0].dice)));
}

// `ddm pause|step|rewind|edit|resume` steer a running session: each prints the new revision and
// the session; bad edits exit 1 (refused by the server, naming the field) or 2 (a usage error).
TEST_F(CliTest, PauseStepEditRewindAndResumeFromTheCommandLine) {
  Server server(dir_);
  const fs::path input = dir_ / "sphere.nii.gz";
  ASSERT_EQ(Shell(Ddm(absl::StrCat("phantom sphere --size 40 --out ", input.string())), dir_).code,
            0);
  const fs::path out = dir_ / "run";
  const pid_t client = Background(LongSegment(server.address(), input, 400, out), "/dev/null",
                                  out / "mesh" / "iter_00003.vtp");
  kill(client, SIGKILL);  // The session goes on without its client.
  waitpid(client, nullptr, 0);
  const std::string at = " --server " + server.address();
  const Outcome list = Shell(Ddm("sessions list" + at), dir_);
  std::smatch m;
  ASSERT_TRUE(std::regex_search(list.out, m, std::regex("(r0-s-[0-9a-f]+)"))) << list.out;
  const std::string id = m[1];
  Outcome o = Shell(Ddm("pause " + id + at), dir_);
  ASSERT_EQ(o.code, 0) << o.err;
  EXPECT_THAT(o.out, HasSubstr("revision 1"));
  EXPECT_THAT(o.out, HasSubstr("PAUSED"));
  ASSERT_TRUE(std::regex_search(o.out, m, std::regex("iteration (\\d+)"))) << o.out;
  const int paused_at = std::stoi(m[1]);
  o = Shell(Ddm("step " + id + " 3" + at), dir_);
  ASSERT_EQ(o.code, 0) << o.err;
  EXPECT_THAT(o.out, HasSubstr("revision 2"));
  for (int i = 0; i < 400; ++i) {
    o = Shell(Ddm("sessions show " + id + at), dir_);
    if (o.out.find("PAUSED") != std::string::npos) break;
    absl::SleepFor(absl::Milliseconds(50));
  }
  EXPECT_THAT(o.out, HasSubstr(absl::StrCat("PAUSED    RUNNING        iteration ", paused_at + 3)));
  // A seed of a new material, in voxel coordinates, painted at once: the result has label 2.
  o = Shell(
      Ddm("edit " + id + at + " --seed_space voxel --add_seed 4,4,4,3,2 --set region_weight=1.5"),
      dir_);
  ASSERT_EQ(o.code, 0) << o.err;
  EXPECT_THAT(o.out, HasSubstr("revision 3"));
  const fs::path result = dir_ / "result";
  ASSERT_EQ(Shell(Ddm("result " + id + at + " --out " + result.string()), dir_).code, 0);
  EXPECT_THAT(Slurp(result / "summary.json"), HasSubstr("\"label\": 2"));
  // Refused by the server (exit 1, the field named) or by the command line (exit 2).
  o = Shell(Ddm("edit " + id + at + " --set window=0"), dir_);
  EXPECT_EQ(o.code, 1);
  EXPECT_THAT(o.err, HasSubstr("parameters.convergence.window"));
  o = Shell(Ddm("edit " + id + at + " --set regin_weight=1"), dir_);
  EXPECT_EQ(o.code, 2);
  EXPECT_THAT(o.err, HasSubstr("did you mean region_weight?"));
  o = Shell(Ddm("edit " + id + at + " --add_seed 1000,0,0,3"), dir_);
  EXPECT_EQ(o.code, 2);
  EXPECT_THAT(o.err, HasSubstr("outside the session's volume"));
  o = Shell(Ddm("rewind " + id + " 100000" + at), dir_);
  EXPECT_EQ(o.code, 1);
  EXPECT_THAT(o.err, HasSubstr("edits[0].rewind.iteration 100000 is not kept"));
  // Back to the paused iteration's surface (before the seed), then on to the end.
  o = Shell(Ddm(absl::StrCat("rewind ", id, " ", paused_at, at)), dir_);
  ASSERT_EQ(o.code, 0) << o.err;
  EXPECT_THAT(o.out, HasSubstr("revision 4"));
  const fs::path rewound = dir_ / "rewound";
  ASSERT_EQ(Shell(Ddm("result " + id + at + " --out " + rewound.string()), dir_).code, 0);
  EXPECT_THAT(Slurp(rewound / "summary.json"), Not(HasSubstr("\"label\": 2")));
  o = Shell(Ddm("resume " + id + at), dir_);
  ASSERT_EQ(o.code, 0) << o.err;
  const fs::path watched = dir_ / "watched";
  o = Shell(Ddm("watch " + id + at + " --out " + watched.string()), dir_);
  ASSERT_EQ(o.code, 0) << o.err;
  EXPECT_THAT(Slurp(watched / "summary.json"), HasSubstr("\"iterations\": 400"));
}

// The server is killed mid-run and comes back on the same port: `ddm segment` says so,
// re-attaches by itself and finishes the run (the session resumes from its checkpoint).
TEST_F(CliTest, SegmentReattachesWhenTheServerComesBack) {
  auto server = std::make_unique<Server>(dir_, "--checkpoint_every=5");
  const int port = server->port();
  ASSERT_GT(port, 0);
  const fs::path input = dir_ / "sphere.nii.gz";
  ASSERT_EQ(Shell(Ddm(absl::StrCat("phantom sphere --size 40 --out ", input.string())), dir_).code,
            0);
  const fs::path out = dir_ / "out";
  const fs::path err = dir_ / "client.err";
  const pid_t client = Background(LongSegment(server->address(), input, 150, out), err,
                                  out / "mesh" / "iter_00012.vtp");
  server->Kill();
  absl::SleepFor(absl::Milliseconds(700));  // The client notices and waits.
  server = std::make_unique<Server>(dir_, "--checkpoint_every=5", port);
  ASSERT_EQ(server->port(), port);
  int status = 0;
  waitpid(client, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << Slurp(err);
  EXPECT_THAT(Slurp(err), HasSubstr("re-attaching"));
  const std::string summary = Slurp(out / "summary.json");
  EXPECT_THAT(summary, HasSubstr("\"iterations\": 150"));
  EXPECT_THAT(summary, HasSubstr("\"stop_reason\": \"max_iterations\""));
}

// `ddm segment` started before its server waits for it (a server starting up, a container
// scheduled after its client) and then runs normally; with --wait_seconds 0 it fails at once.
TEST_F(CliTest, SegmentWaitsForAServerThatIsStarting) {
  int port = 0;
  {
    Server probe(dir_, "");  // A port that was free a moment ago.
    port = probe.port();
    ASSERT_GT(port, 0);
    probe.Kill();
  }
  const fs::path input = dir_ / "sphere.nii.gz";
  ASSERT_EQ(Shell(Ddm(absl::StrCat("phantom sphere --size 24 --out ", input.string())), dir_).code,
            0);
  const std::string address = absl::StrCat("127.0.0.1:", port);
  const Outcome at_once = Shell(
      Ddm(absl::StrCat("segment --wait_seconds 0 --server ", address, " --volume ", input.string(),
                       " --seed 12,12,12,3,1 --out ", (dir_ / "none").string())),
      dir_);
  EXPECT_NE(at_once.code, 0);
  EXPECT_THAT(at_once.err, HasSubstr("cannot reach ddm-server at " + address));
  const fs::path out = dir_ / "out";
  const fs::path err = dir_ / "client.err";
  const pid_t client =
      Background(Ddm(absl::StrCat("segment --wait_seconds 60 --server ", address, " --volume ",
                                  input.string(), " --seed 12,12,12,3,1 --out ", out.string())),
                 err, err);
  absl::SleepFor(absl::Milliseconds(1500));
  Server server(dir_, "", port);
  ASSERT_EQ(server.port(), port);
  int status = 0;
  waitpid(client, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << Slurp(err);
  EXPECT_THAT(Slurp(err), HasSubstr("waiting for the server at " + address));
  EXPECT_THAT(Slurp(out / "summary.json"), HasSubstr("\"state\": \"finished\""));
}

TEST_F(CliTest, BadInputFailsWithOneClearLineAndNoOutput) {
  Server server(dir_, "");
  const fs::path input = dir_ / "sphere.nii.gz";
  ASSERT_EQ(Shell(Ddm(absl::StrCat("phantom sphere --size 24 --out ", input.string())), dir_).code,
            0);
  const fs::path out = dir_ / "out";
  auto expect_failure = [&](const std::string& args, const std::string& says) {
    const Outcome r = Shell(Ddm(args + " --out " + out.string()), dir_);
    EXPECT_NE(r.code, 0) << args;
    EXPECT_THAT(r.err, HasSubstr(says)) << args;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_FALSE(fs::exists(out)) << args << " left " << out;
  };
  const std::string srv = " --server " + server.address();
  expect_failure("segment" + srv + " --volume /nonexistent/head.nii.gz --seed 1,2,3,4",
                 "/nonexistent/head.nii.gz");
  expect_failure("segment" + srv + " --volume " + input.string() + " --seed 1,2,x,4",
                 "--seed 1,2,x,4");
  expect_failure("segment" + srv + " --volume " + input.string() + " --seeds /nonexistent.csv",
                 "/nonexistent.csv");
  expect_failure("segment --wait_seconds 0 --server 127.0.0.1:1 --volume " + input.string() +
                     " --seed 12,12,12,3",
                 "cannot reach ddm-server at 127.0.0.1:1");
  expect_failure("segment" + srv + " --volume " + input.string() + " --seed 500,12,12,3",
                 "is outside the volume");
  expect_failure("segment" + srv + " --volume " + input.string(), "needs --seed");
  // Refused by the server: the field is named, and the upload is not left behind.
  expect_failure("segment" + srv + " --volume " + input.string() + " --seed 12,12,12,3 --step 5",
                 "parameters.step");
  // Examples: a missing file, a bad relabelling, and examples of a label no seed has (refused
  // by the server, naming the field; neither upload is left behind).
  expect_failure("segment" + srv + " --volume " + input.string() +
                     " --seed 12,12,12,3 --examples /nonexistent_examples.nii.gz",
                 "/nonexistent_examples.nii.gz");
  expect_failure("segment" + srv + " --volume " + input.string() +
                     " --seed 12,12,12,3 --examples " + (dir_ / "sphere_truth.nii.gz").string() +
                     " --examples_labels 1:1",
                 "--examples_labels");
  expect_failure("segment" + srv + " --volume " + input.string() +
                     " --seed 12,12,12,3 --examples " + (dir_ / "sphere_truth.nii.gz").string() +
                     " --examples_labels 1=4",
                 "examples: label 4");
  // Channels: one on another grid, a missing one, too many (nothing uploaded yet), and a
  // request the server refuses (no channel left behind).
  volume::Volume moved = *volume::ReadVolume(input.string());
  moved.frame.origin[2] += 0.5;
  const fs::path moved_path = dir_ / "moved.nii.gz";
  ASSERT_TRUE(volume::WriteVolume(moved_path.string(), moved).ok());
  const std::string in = " --volume " + input.string();
  expect_failure(
      "segment" + srv + in + " --volume " + moved_path.string() + " --seed 12,12,12,3",
      "--volume " + moved_path.string() + " is not on " + input.string() + "'s grid: its origin");
  expect_failure("segment" + srv + in + " --volume /nonexistent_t2.nii.gz --seed 12,12,12,3",
                 "/nonexistent_t2.nii.gz");
  expect_failure("segment" + srv + in + in + in + in + in + " --seed 12,12,12,3",
                 "at most 4 --volume channels");
  expect_failure("segment" + srv + in + in + " --seed 12,12,12,3",
                 "--volume " + input.string() + " is given twice");
  volume::Volume second = *volume::ReadVolume(input.string());
  second.voxels[0] += 1;  // Other bytes on the same grid: a real second channel.
  const fs::path second_path = dir_ / "second.nii.gz";
  ASSERT_TRUE(volume::WriteVolume(second_path.string(), second).ok());
  const std::string in2 = " --volume " + second_path.string();
  expect_failure("segment" + srv + in + in2 + " --seed 12,12,12,3 --intensity 1:180:15:2",
                 "intensity_models[0].channel");
  expect_failure("segment" + srv + in + in2 + " --seed 12,12,12,3 --intensity 1:180:15:1.5",
                 "--intensity: the channel must be a whole number");
  expect_failure("segment" + srv + in + " --seed 12,12,12,3 --intensity 1e12:180:15",
                 "--intensity: the label must be a whole number");
  // --truth: a missing file, and one on another grid, fail before the session exists (read
  // while the volume uploads; the upload is not left behind).
  expect_failure("segment" + srv + in + " --seed 12,12,12,3 --truth /nonexistent_truth.nii.gz",
                 "/nonexistent_truth.nii.gz");
  const fs::path small = dir_ / "small.nii.gz";
  ASSERT_EQ(Shell(Ddm(absl::StrCat("phantom sphere --size 20 --out ", small.string())), dir_).code,
            0);
  expect_failure(
      "segment" + srv + in + " --seed 12,12,12,3 --truth " + (dir_ / "small_truth.nii.gz").string(),
      "--truth " + (dir_ / "small_truth.nii.gz").string() + " is not on " + input.string() +
          "'s grid: its size (20, 20, 20) differs from (24, 24, 24)");
  // A volume whose header is whole but whose voxels are cut short: the local read's error
  // (read while the volume uploads) names the file, and the upload is not left behind.
  {
    const std::string bytes = Slurp(input);
    const fs::path cut = dir_ / "cut.nii.gz";
    std::ofstream(cut, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
    expect_failure("segment" + srv + " --volume " + cut.string() + " --seed 12,12,12,3",
                   cut.string());
  }
  const Outcome dangling = Shell(Ddm("segment" + srv + " --seed 12,12,12,3 --volume"), dir_);
  EXPECT_EQ(dangling.code, 2);
  EXPECT_THAT(dangling.err, HasSubstr("--volume needs a value"));
  const Outcome volumes = Shell(Ddm("volumes list" + srv), dir_);
  EXPECT_EQ(volumes.code, 0);
  EXPECT_EQ(volumes.out, "");
  expect_failure("frobnicate", "unknown command frobnicate");
  // A server with tokens: a wrong token is refused.
  const fs::path tokdir = dir_ / "tok";
  fs::create_directories(tokdir);
  std::ofstream(tokdir / "tokens") << "right-token-0123456789 alice\n";
  Server secured(tokdir, "--tokens_file=" + (tokdir / "tokens").string());
  expect_failure("segment --server " + secured.address() +
                     " --token wrong-token-0123456789 --volume " + input.string() +
                     " --seed 12,12,12,3",
                 "refused the credentials");
  const Outcome ok = Shell(
      Ddm("sessions list --server " + secured.address() + " --token right-token-0123456789"), dir_);
  EXPECT_EQ(ok.code, 0) << ok.err;
}

TEST_F(CliTest, CtrlCCancelsTheSession) {
  Server server(dir_);
  const fs::path input = dir_ / "sphere.nii.gz";
  ASSERT_EQ(Shell(Ddm(absl::StrCat("phantom sphere --size 40 --out ", input.string())), dir_).code,
            0);
  const fs::path out = dir_ / "run";
  const pid_t client = Background(LongSegment(server.address(), input, 5000, out), "/dev/null",
                                  out / "mesh" / "iter_00003.vtp");
  kill(client, SIGINT);
  int status = 0;
  waitpid(client, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 130);
  const std::string summary = Slurp(out / "summary.json");
  EXPECT_THAT(summary, HasSubstr("\"state\": \"cancelled\""));
  EXPECT_TRUE(fs::exists(out / "labels.nii.gz"));
}

TEST_F(CliTest, CtrlCWithDetachLeavesTheSessionRunning) {
  Server server(dir_);
  const fs::path input = dir_ / "sphere.nii.gz";
  ASSERT_EQ(Shell(Ddm(absl::StrCat("phantom sphere --size 40 --out ", input.string())), dir_).code,
            0);
  const fs::path out = dir_ / "run", log = dir_ / "detach.err";
  const pid_t client = Background(LongSegment(server.address(), input, 5000, out, "--detach"), log,
                                  out / "mesh" / "iter_00003.vtp");
  kill(client, SIGINT);
  int status = 0;
  waitpid(client, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  const std::string err = Slurp(log);
  std::smatch m;
  ASSERT_TRUE(std::regex_search(err, m, std::regex("ddm watch (r0-s-[0-9a-f]+)"))) << err;
  const std::string id = m[1];
  const Outcome show =
      Shell(Ddm(absl::StrCat("sessions show ", id, " --server ", server.address())), dir_);
  EXPECT_THAT(show.out, ::testing::AnyOf(HasSubstr("RUNNING"), HasSubstr("QUEUED")));
  const Outcome cancel =
      Shell(Ddm(absl::StrCat("sessions cancel ", id, " --server ", server.address())), dir_);
  EXPECT_EQ(cancel.code, 0) << cancel.err;
  EXPECT_THAT(cancel.out, HasSubstr("CANCELLED"));
}

}  // namespace
}  // namespace ddm::client

namespace ddm::client {
namespace {

// The help comes from the flags' definitions: every group of segment's flags, units and
// defaults, nothing of Abseil's own, within 100 columns; usage errors exit 2 with a suggestion.
TEST_F(CliTest, HelpListsEachCommandsFlagsAndUsageErrorsExit2) {
  const Outcome help = Shell(Ddm("segment --help"), dir_);
  EXPECT_EQ(help.code, 0) << help.err;
  for (const char* want :
       {"Usage: ddm segment", "Input:", "Seeds and labels:", "Forces and intensity models:",
        "Sizing and coarse-to-fine levels:", "Steps, convergence and caps:", "Output:",
        "Session and streaming:", "Connection:", "--volume FILE", "--seed x,y,z,r[,label]",
        "--label NAME:label[:#rrggbb]", "--seed_space lps|ras|voxel", "(default: lps)",
        "--edge_length MM", "--max_seconds S", "(default: 127.0.0.1:50051)", "(repeatable)"}) {
    EXPECT_THAT(help.out, HasSubstr(want));
  }
  for (const char* unwanted : {"flagfile", "absl", ".cc", "--from", "--size", "seed_units"}) {
    EXPECT_THAT(help.out, ::testing::Not(HasSubstr(unwanted)));
  }
  for (const absl::string_view line : absl::StrSplit(help.out, '\n')) {
    EXPECT_LE(line.size(), 100u) << line;
  }
  const Outcome overview = Shell(Ddm("--help"), dir_);
  EXPECT_EQ(overview.code, 0);
  for (const char* c : {"segment", "watch", "result", "sessions", "volumes", "health", "phantom"}) {
    EXPECT_THAT(overview.out, HasSubstr(absl::StrCat("ddm ", c)));
  }
  const Outcome phantom = Shell(Ddm("help phantom"), dir_);
  EXPECT_EQ(phantom.code, 0);
  EXPECT_THAT(phantom.out, HasSubstr("--size N"));
  EXPECT_THAT(phantom.out, ::testing::Not(HasSubstr("--server")));
  const Outcome version = Shell(Ddm("--version"), dir_);
  EXPECT_EQ(version.code, 0);
  EXPECT_THAT(version.out, ::testing::StartsWith("ddm "));

  auto usage = [&](const std::string& args, const std::string& says) {
    const Outcome r = Shell(Ddm(args), dir_);
    EXPECT_EQ(r.code, 2) << args;
    EXPECT_THAT(r.err, HasSubstr(says)) << args;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  };
  usage("segment --edge_lenght 2", "unknown flag --edge_lenght; did you mean --edge_length");
  usage("segment --seedspace ras", "did you mean --seed_space");
  usage("health --edge_length 2", "--edge_length does not apply to ddm health");
  usage("segmnt --volume x", "unknown command segmnt; did you mean segment?");
  usage("segment --step abc", "--step: 'abc' is not a number");
  usage("segment --max_iterations 1.5", "--max_iterations: '1.5' is not a whole number");
  usage("segment --seed_space mni --volume x --seed 1,2,3,4 --out o",
        "--seed_space must be lps, ras or voxel");
  usage("segment --server", "--server needs a value");
  usage("segment --grow_seeds false --volume x --seed 1,2,3,4 --out o",
        "unexpected argument 'false' for ddm segment (a boolean takes no separate value: "
        "--grow_seeds=false or --nogrow_seeds)");
  usage("segment vol.nii --seed 1,2,3,4 --out o", "unexpected argument 'vol.nii' for ddm segment");
  usage("health --seed_units voxel", "--seed_units does not apply to ddm health");
  usage("", "expected a command");
}

// One seed in the four ways a user can give it — LPS mm, RAS mm (what Slicer shows), voxel
// indices, and a Slicer markups file in RAS — on a volume whose direction matrix is oblique in
// all three axes: the same session, so the same label image voxel for voxel (and the right one).
// An LPS point read as RAS is outside this volume and refused before anything is uploaded.
TEST_F(CliTest, SeedSpacesAndSlicerMarkupsGiveTheSameSegmentation) {
  Server server(dir_);
  volume::PhantomOptions o;
  o.frame.size = {44, 40, 22};
  o.frame.spacing = {0.9, 1.0, 1.6};
  o.frame.origin = {-30, 10, 5};
  const double a = 0.35, b = 0.2;  // About z, then about x.
  const double ca = std::cos(a), sa = std::sin(a), cb = std::cos(b), sb = std::sin(b);
  // R = Rx(b) · Rz(a), row-major.
  o.frame.direction = {ca, -sa, 0, cb * sa, cb * ca, -sb, sb * sa, sb * ca, cb};
  const volume::Phantom ph = volume::SpherePhantom(o);
  const fs::path input = dir_ / "oblique.nii.gz";
  ASSERT_TRUE(volume::WriteVolume(input.string(), ph.image).ok());
  // The NIfTI header rounds the frame to float: the client computes from the file's.
  const volume::ImageFrame f = *volume::ReadImageFrame(input.string());
  const double i = 21, j = 19, k = 10.5, r_voxels = 5.4;
  const volume::Point3 c = f.IndexToPhysical(i, j, k);
  const double r_mm = r_voxels * std::min({f.spacing[0], f.spacing[1], f.spacing[2]});
  const std::string common = absl::StrCat("segment --quiet --max_iterations 60 --server ",
                                          server.address(), " --volume ", input.string(), " ");
  const std::string lps = absl::StrFormat("%.17g,%.17g,%.17g,%.17g,1", c[0], c[1], c[2], r_mm);
  const std::string ras = absl::StrFormat("%.17g,%.17g,%.17g,%.17g,1", -c[0], -c[1], c[2], r_mm);
  const std::string voxel = absl::StrFormat("%.17g,%.17g,%.17g,%.17g,1", i, j, k, r_voxels);
  const fs::path markups = dir_ / "seeds.mrk.json";
  std::ofstream(markups) << absl::StrFormat(
      R"({"@schema": "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/Schema/markups-schema-v1.0.3.json#",
  "markups": [{"type": "Fiducial", "coordinateSystem": "RAS", "coordinateUnits": "mm",
    "locked": false, "labelFormat": "%%N-%%d",
    "controlPoints": [
      {"id": "1", "label": "ball-1", "description": "r=%.17g", "associatedNodeID": "",
       "position": [%.17g, %.17g, %.17g], "orientation": [-1.0, -0.0, -0.0, -0.0, -1.0, -0.0, 0.0, 0.0, 1.0],
       "selected": true, "locked": false, "visibility": true, "positionStatus": "defined"},
      {"id": "2", "label": "ball-2", "description": "", "associatedNodeID": "",
       "position": [0.0, 0.0, 0.0], "selected": true, "locked": false, "visibility": true,
       "positionStatus": "undefined"}],
    "measurements": [], "display": {"visibility": true, "color": [0.4, 1.0, 1.0]}}]})",
      r_mm, -c[0], -c[1], c[2]);
  const std::vector<std::pair<std::string, std::string>> runs = {
      {"lps", "--seed " + lps},
      {"ras", "--seed_space ras --seed " + ras},
      {"voxel", "--seed_space voxel --seed " + voxel},
      {"markups", "--label ball:1 --seeds " + markups.string()},
  };
  std::optional<volume::LabelImage> first;
  for (const auto& [name, flags] : runs) {
    const fs::path out = dir_ / name;
    const Outcome seg = Shell(Ddm(common + flags + " --no_series --out " + out.string()), dir_);
    ASSERT_EQ(seg.code, 0) << name << ": " << seg.err;
    auto labels = volume::ReadLabelImage((out / "labels.nii.gz").string());
    ASSERT_TRUE(labels.ok()) << name << ": " << labels.status();
    if (!first) {
      first = *labels;
      volume::LabelImage aligned = *labels;
      aligned.frame = ph.truth.frame;
      auto dice = engine::DiceScores(aligned, ph.truth);
      ASSERT_TRUE(dice.ok() && dice->size() == 1);
      EXPECT_GE((*dice)[0].dice, 0.9) << "the seed is not where it was meant to be";
      continue;
    }
    EXPECT_EQ(labels->voxels, first->voxels) << name << " differs from lps";
  }
  // The LPS point read as RAS: outside, refused before the upload.
  const Outcome wrong = Shell(
      Ddm(common + "--seed_space ras --seed " + lps + " --out " + (dir_ / "w").string()), dir_);
  EXPECT_EQ(wrong.code, 1);
  EXPECT_THAT(wrong.err, HasSubstr("RAS mm is outside the volume"));
  EXPECT_THAT(wrong.err, HasSubstr("see --seed_space"));
  EXPECT_EQ(Shell(Ddm("volumes list --server " + server.address()), dir_).out.find("wrong"),
            std::string::npos);
  // A markups point that names no label, without --seed_label: refused, naming the point.
  std::ofstream(dir_ / "f.mrk.json") << absl::StrFormat(
      R"({"markups": [{"type": "Fiducial", "coordinateSystem": "LPS", "controlPoints": [
      {"label": "F-1", "position": [%.17g, %.17g, %.17g]}]}]})",
      c[0], c[1], c[2]);
  const Outcome unnamed = Shell(
      Ddm(common + "--seeds " + (dir_ / "f.mrk.json").string() + " --out " + (dir_ / "u").string()),
      dir_);
  EXPECT_EQ(unnamed.code, 1);
  EXPECT_THAT(unnamed.err,
              HasSubstr("markups[0].controlPoints[0] (\"F-1\"): its name names no label"));
}

// --out is checked before anything is uploaded; a seed of a label >= 1 in air is warned of
// (a label-0 seed there is not: background examples are meant to be there).
TEST_F(CliTest, OutputAndSeedsAreCheckedBeforeTheyCostAnything) {
  Server server(dir_);
  const std::string srv = " --server " + server.address();
  volume::PhantomOptions o;
  o.frame.size = {32, 32, 32};
  volume::Phantom ph = volume::SpherePhantom(o);
  for (int k = 0; k < 8; ++k) {  // An air slab at the bottom: exact zeros.
    for (int j = 0; j < 32; ++j) {
      for (int i = 0; i < 32; ++i) ph.image.At(i, j, k) = 0;
    }
  }
  const fs::path input = dir_ / "air.nii.gz";
  ASSERT_TRUE(volume::WriteVolume(input.string(), ph.image).ok());
  const fs::path file = dir_ / "a_file";
  std::ofstream(file) << "x";
  const Outcome bad_out = Shell(Ddm("segment" + srv + " --volume " + input.string() +
                                    " --seed 16,16,16,4 --out " + (file / "sub").string()),
                                dir_);
  EXPECT_EQ(bad_out.code, 1);
  EXPECT_THAT(bad_out.err, HasSubstr("--out " + (file / "sub").string()));
  EXPECT_THAT(bad_out.err, HasSubstr("is not a directory"));
  EXPECT_EQ(Shell(Ddm("volumes list" + srv), dir_).out, "");  // Nothing uploaded.
  const Outcome bad_format =
      Shell(Ddm("segment" + srv + " --volume " + input.string() +
                " --seed 16,16,16,4 --mesh_format vrml --out " + (dir_ / "o").string()),
            dir_);
  EXPECT_EQ(bad_format.code, 1);
  EXPECT_THAT(bad_format.err, HasSubstr("--mesh_format vrml"));
  EXPECT_EQ(Shell(Ddm("volumes list" + srv), dir_).out, "");
  const Outcome air = Shell(Ddm("segment" + srv + " --volume " + input.string() +
                                " --seed_space voxel --seed 16,16,3,2,1 --seed 3,3,3,2,0 "
                                "--max_iterations 3 --no_series --out " +
                                (dir_ / "air").string()),
                            dir_);
  EXPECT_THAT(air.err, HasSubstr("warning: the seed of label 1"));
  EXPECT_THAT(air.err, HasSubstr("is in an empty region"));
  EXPECT_EQ(air.err.find("seed of label 0"), std::string::npos);
  // A label name with quotes, a backslash and non-ASCII letters: summary.json is JSON that
  // gives it back (read by Python's json), the tables keep it readable.
  const Outcome fine = Shell(Ddm("segment" + srv + " --volume " + input.string() +
                                 " --seed_space voxel --seed 16,16,16,4,1 --max_iterations 3 "
                                 "--label 'Leber \"links\" \\ é:1' --no_series --out " +
                                 (dir_ / "fine").string()),
                             dir_);
  ASSERT_EQ(fine.code, 0) << fine.err;
  EXPECT_EQ(fine.err.find("warning"), std::string::npos) << fine.err;
  std::ofstream(dir_ / "name.py") << "import json, sys\n"
                                     "print(json.load(open(sys.argv[1]))['labels'][0]['name'])\n";
  const Outcome name = Shell(absl::StrCat("/usr/bin/python3 ", (dir_ / "name.py").string(), " ",
                                          (dir_ / "fine" / "summary.json").string()),
                             dir_);
  EXPECT_EQ(name.out, "Leber \"links\" \\ é\n") << name.err;
  EXPECT_THAT(Slurp(dir_ / "fine" / "labels.ctbl"), HasSubstr("1 Leber_\"links\"_\\_é "));
  // A control character in a name is refused before anything is uploaded.
  const Outcome tab =
      Shell(Ddm("segment" + srv + " --volume " + input.string() +
                " --seed 16,16,16,4 --label 'a\tb:1' --out " + (dir_ / "tab").string()),
            dir_);
  EXPECT_EQ(tab.code, 1);
  EXPECT_THAT(tab.err, HasSubstr("--label a\tb:1: the name must not hold control characters"));
}

// Headers that name their data file (.mha and .nrrd with a separate .raw, .mhd, .nhdr) are
// decoded here and sent as voxels: they segment like the single file; a volume of one slice is
// refused before anything is uploaded, naming the file.
TEST_F(CliTest, HeadersNamingTheirDataAreDecodedHereAndOneSliceIsRefused) {
  Server server(dir_);
  const std::string srv = " --server " + server.address();
  volume::PhantomOptions o;
  o.frame.size = {32, 32, 32};
  const volume::Phantom ph = volume::SpherePhantom(o);
  std::string raw(ph.image.voxels.size() * 4, '\0');
  std::memcpy(raw.data(), ph.image.voxels.data(), raw.size());
  std::ofstream(dir_ / "sphere.raw", std::ios::binary) << raw;
  const std::string mha_header =
      "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n"
      "DimSize = 32 32 32\nElementSpacing = 1 1 1\nElementType = MET_FLOAT\n"
      "ElementDataFile = sphere.raw\n";
  std::ofstream(dir_ / "sphere.mha") << mha_header;
  std::ofstream(dir_ / "sphere.mhd") << mha_header;
  const std::string nrrd_header =
      "NRRD0004\ntype: float\ndimension: 3\nsizes: 32 32 32\nspace: left-posterior-superior\n"
      "space directions: (1,0,0) (0,1,0) (0,0,1)\nspace origin: (0,0,0)\nendian: little\n"
      "encoding: raw\ndata file: sphere.raw\n\n";
  std::ofstream(dir_ / "sphere.nrrd") << nrrd_header;
  std::ofstream(dir_ / "sphere.nhdr") << nrrd_header;
  for (const char* name : {"sphere.mha", "sphere.mhd", "sphere.nrrd", "sphere.nhdr"}) {
    const fs::path out = dir_ / (std::string("out_") + name);
    const Outcome seg =
        Shell(Ddm(absl::StrCat("segment --quiet", srv, " --volume ", (dir_ / name).string(),
                               " --seed_space voxel --seed 16,16,16,4,1 --no_series --out ",
                               out.string())),
              dir_);
    ASSERT_EQ(seg.code, 0) << name << ": " << seg.err;
    auto labels = volume::ReadLabelImage((out / "labels.nii.gz").string());
    ASSERT_TRUE(labels.ok()) << name;
    volume::LabelImage aligned = *labels;
    aligned.frame = ph.truth.frame;
    auto dice = engine::DiceScores(aligned, ph.truth);
    ASSERT_TRUE(dice.ok() && dice->size() == 1) << name;
    EXPECT_GE((*dice)[0].dice, 0.95) << name;
  }
  // One slice: refused here, naming the file; nothing uploaded.
  volume::Volume flat;
  flat.frame.size = {32, 32, 1};
  flat.voxels.assign(32 * 32, 100.0f);
  const fs::path flat_path = dir_ / "flat.nii.gz";
  ASSERT_TRUE(volume::WriteVolume(flat_path.string(), flat).ok());
  const Outcome refused =
      Shell(Ddm("segment" + srv + " --volume " + flat_path.string() +
                " --seed_space voxel --seed 16,16,0,4 --out " + (dir_ / "flat").string()),
            dir_);
  EXPECT_EQ(refused.code, 1);
  EXPECT_THAT(refused.err, HasSubstr(flat_path.string() + ": 32×32×1 voxels, one slice along "
                                                          "axis k: ddm segments 3D volumes"));
  EXPECT_EQ(Shell(Ddm("volumes list" + srv), dir_).out.find("flat"), std::string::npos);
}

// A 3D Slicer segmentation as --init_labels: its segment's name comes with it, and --label
// NAME:N renumbers the segment of that name; an ITK-SNAP label description file names labels.
TEST_F(CliTest, SlicerSegmentationsAndItkSnapDescriptionsNameTheLabels) {
  Server server(dir_);
  const std::string srv = " --server " + server.address();
  volume::PhantomOptions o;
  o.frame.size = {32, 32, 32};
  const volume::Phantom ph = volume::SpherePhantom(o);
  const fs::path input = dir_ / "sphere.nii.gz";
  ASSERT_TRUE(volume::WriteVolume(input.string(), ph.image).ok());
  // The truth eroded to a smaller ball, as Slicer writes a one-segment labelmap.
  std::string voxels(ph.truth.voxels.size(), '\0');
  for (int k = 0; k < 32; ++k) {
    for (int j = 0; j < 32; ++j) {
      for (int i = 0; i < 32; ++i) {
        const double d = std::hypot(i - 15.5, j - 15.5, k - 15.5);
        voxels[(k * 32 + j) * 32 + i] = d < 5 ? 1 : 0;
      }
    }
  }
  const fs::path seg = dir_ / "start.seg.nrrd";
  std::ofstream(seg, std::ios::binary)
      << "NRRD0004\ntype: unsigned char\ndimension: 3\nspace: left-posterior-superior\n"
         "sizes: 32 32 32\nspace directions: (1,0,0) (0,1,0) (0,0,1)\n"
         "kinds: domain domain domain\nencoding: raw\nspace origin: (0,0,0)\n"
         "Segment0_Color:=0 1 0\nSegment0_ID:=Segment_1\nSegment0_LabelValue:=1\n"
         "Segment0_Layer:=0\nSegment0_Name:=ball\n\n"
      << voxels;
  const fs::path out = dir_ / "slicer";
  const Outcome run = Shell(
      Ddm(absl::StrCat("segment --quiet", srv, " --volume ", input.string(), " --init_labels ",
                       seg.string(), " --label ball:2 --max_iterations 40 --no_series --out ",
                       out.string())),
      dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  auto labels = volume::ReadLabelImage((out / "labels.nii.gz").string());
  ASSERT_TRUE(labels.ok());
  int twos = 0, ones = 0;
  for (const int32_t v : labels->voxels) twos += v == 2, ones += v == 1;
  EXPECT_GT(twos, 1000);  // It grew from the segment, as label 2.
  EXPECT_EQ(ones, 0);
  EXPECT_THAT(Slurp(out / "labels.ctbl"), HasSubstr("2 ball "));
  // Without --label: the segment keeps its value and its name and colour.
  const fs::path kept = dir_ / "kept";
  ASSERT_EQ(Shell(Ddm(absl::StrCat("segment --quiet", srv, " --volume ", input.string(),
                                   " --init_labels ", seg.string(),
                                   " --max_iterations 5 --no_series --out ", kept.string())),
                  dir_)
                .code,
            0);
  EXPECT_THAT(Slurp(kept / "labels.ctbl"), HasSubstr("1 ball 0 255 0 255"));
  // Two segments renumbered onto one label: refused (they would merge), before the upload.
  std::string two = Slurp(seg);
  two.insert(two.find("\n\n"),
             "\nSegment1_Color:=1 0 0\nSegment1_ID:=Segment_2\n"
             "Segment1_LabelValue:=2\nSegment1_Layer:=0\nSegment1_Name:=rim");
  std::ofstream(dir_ / "two.seg.nrrd", std::ios::binary) << two;
  const Outcome merged =
      Shell(Ddm(absl::StrCat("segment", srv, " --volume ", input.string(), " --init_labels ",
                             (dir_ / "two.seg.nrrd").string(), " --label rim:1 --out ",
                             (dir_ / "merged").string())),
            dir_);
  EXPECT_EQ(merged.code, 1);
  EXPECT_THAT(merged.err, HasSubstr("segments 'ball' and 'rim' would both be label 1"));
  // An ITK-SNAP description file names label 1.
  std::ofstream(dir_ / "names.txt") << "# ITK-SnAP Label Description File\n"
                                       "    0     0    0    0        0  0  0    \"Clear Label\"\n"
                                       "    1   200   10   10        1  1  1    \"sphere\"\n";
  const fs::path named = dir_ / "named";
  ASSERT_EQ(Shell(Ddm(absl::StrCat("segment --quiet", srv, " --volume ", input.string(),
                                   " --seed_space voxel --seed 16,16,16,4,1 --label_descriptions ",
                                   (dir_ / "names.txt").string(),
                                   " --max_iterations 5 --no_series --out ", named.string())),
                  dir_)
                .code,
            0);
  EXPECT_THAT(Slurp(named / "summary.json"), HasSubstr("\"name\": \"sphere\""));
  EXPECT_THAT(Slurp(named / "labels.ctbl"), HasSubstr("1 sphere 200 10 10 255"));
}

TEST_F(CliTest, ADicomSeriesGetsADicomSegReferencingItsImages) {
  Server server(dir_);
  const std::string srv = " --server " + server.address();
  const fs::path input = dir_ / "ball.nii.gz";
  const Outcome ph =
      Shell(Ddm(absl::StrCat("phantom sphere --size 32 --dicom --out ", input.string())), dir_);
  ASSERT_EQ(ph.code, 0) << ph.err;
  const fs::path series = dir_ / "ball_dicom";
  ASSERT_TRUE(fs::is_directory(series)) << ph.out;
  const fs::path out = dir_ / "seg";
  const Outcome run =
      Shell(Ddm(absl::StrCat("segment --quiet", srv, " --volume ", series.string(),
                             " --seed_space voxel --seed 16,16,16,4,1 --label ball:1:#00ff00 "
                             "--truth ",
                             (dir_ / "ball_truth.nii.gz").string(),
                             " --dicom_seg --no_series --out ", out.string())),
            dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  auto labels = volume::ReadLabelImage((out / "labels.nii.gz").string());
  ASSERT_TRUE(labels.ok()) << labels.status();
  EXPECT_THAT(Slurp(out / "summary.json"), HasSubstr("labels.seg.dcm"));
  // By default ParaView gets the labels, not a copy of the volume (--paraview_volume).
  EXPECT_TRUE(fs::exists(out / "labels.vti"));
  EXPECT_FALSE(fs::exists(out / "volume.vti"));
  // pydicom: one segment named and coloured as --label says, a frame for each slice with label
  // 1, its pixels those of labels.nii.gz's slice there, each referencing that slice's image.
  const auto py = testing_dicom::ReadWithPydicom(
      DDM_DICOM_SEG_CHECK, (out / "labels.seg.dcm").string(), series.string());
  ASSERT_TRUE(py.ok) << py.output;
  ASSERT_EQ(py.segments.size(), 1u) << py.output;
  EXPECT_EQ(py.segments[0].label, "ball");
  EXPECT_EQ(py.facts.at("sources_in_series"), "1");
  EXPECT_EQ(py.facts.at("sources_share_study_and_frame"), "1");
  EXPECT_EQ(py.facts.at("positions_match_sources"), "1");
  EXPECT_EQ(py.facts.at("referenced_instances"), "32");
  const volume::ImageFrame& f = labels->frame;
  std::vector<long> per_slice(f.size[2], 0);
  for (int k = 0; k < f.size[2]; ++k)
    for (int j = 0; j < f.size[1]; ++j)
      for (int i = 0; i < f.size[0]; ++i) per_slice[k] += labels->At(i, j, k) == 1;
  const long slices_with_ball =
      std::count_if(per_slice.begin(), per_slice.end(), [](long n) { return n > 0; });
  EXPECT_GT(slices_with_ball, 10);
  ASSERT_EQ(py.frames.size(), static_cast<size_t>(slices_with_ball));
  for (const auto& fr : py.frames) {
    const volume::Point3 c = f.PhysicalToIndex({fr.position[0], fr.position[1], fr.position[2]});
    const int k = static_cast<int>(std::lround(c[2]));
    ASSERT_TRUE(k >= 0 && k < f.size[2]);
    EXPECT_EQ(fr.count, per_slice[k]) << "slice " << k;
  }
  std::string report;
  EXPECT_THAT(testing_dicom::DciodvfyErrors((out / "labels.seg.dcm").string(), &report),
              ::testing::IsEmpty())
      << report;
  // `ddm result` of the session writes one too; a volume that is no series is refused first.
  std::smatch m;
  const std::string summary = Slurp(out / "summary.json");
  ASSERT_TRUE(std::regex_search(summary, m, std::regex("\"session_id\": \"([^\"]+)\"")));
  const fs::path again = dir_ / "again";
  const Outcome result =
      Shell(Ddm(absl::StrCat("result ", m[1].str(), srv, " --volume ", series.string(),
                             " --dicom_seg --out ", again.string())),
            dir_);
  ASSERT_EQ(result.code, 0) << result.err;
  EXPECT_TRUE(fs::exists(again / "labels.seg.dcm"));
  const Outcome nifti =
      Shell(Ddm(absl::StrCat("segment", srv, " --volume ", input.string(),
                             " --seed 0,0,0,4,1 --dicom_seg --out ", (dir_ / "nifti").string())),
            dir_);
  EXPECT_EQ(nifti.code, 2);
  EXPECT_THAT(nifti.err, HasSubstr("--dicom_seg needs a DICOM series directory"));
  EXPECT_FALSE(fs::exists(dir_ / "nifti"));
}

}  // namespace
}  // namespace ddm::client

// Writes the fuzzers' seed corpus (tests/fuzz/corpus/<fuzzer>/): small valid inputs of every
// kind each fuzzer takes, from the project's own writers, so that fuzzing starts past the first
// checks. Run by hand when a format or a proto changes:
//   build/release/tests/fuzz/ddm_fuzz_make_corpus tests/fuzz/corpus
#include <sys/stat.h>

#include <cstdio>
#include <fstream>
#include <string>

#include "ddm/storage/v1/storage.pb.h"
#include "ddm/v1/segmentation.pb.h"
#include "ddm/volume/volume_io.h"
#include "decoded_volume.h"
#include "fuzz_fixture.h"
#include "proto_convert.h"

namespace {

std::string root;

void Dir(const std::string& name) { mkdir((root + "/" + name).c_str(), 0755); }

void Write(const std::string& path, const std::string& bytes) {
  std::ofstream(root + "/" + path, std::ios::binary) << bytes;
}

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

bool Check(const absl::Status& s, const std::string& what) {
  if (!s.ok()) std::fprintf(stderr, "%s: %s\n", what.c_str(), std::string(s.message()).c_str());
  return s.ok();
}

// A 5×4×3 volume with a gradient, anisotropic spacing and an origin.
ddm::volume::Volume Small() {
  ddm::volume::Volume v;
  v.frame.size = {5, 4, 3};
  v.frame.spacing = {0.5, 1.25, 2};
  v.frame.origin = {-3, 4, 10};
  v.voxels.resize(v.frame.num_voxels());
  for (size_t i = 0; i < v.voxels.size(); ++i) v.voxels[i] = static_cast<float>(i) * 1.5f - 7;
  return v;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: ddm_fuzz_make_corpus CORPUS_DIR\n");
    return 1;
  }
  root = argv[1];
  mkdir(root.c_str(), 0755);
  bool ok = true;
  const ddm::volume::Volume v = Small();
  const std::string tmp = root + "/.tmp";
  mkdir(tmp.c_str(), 0755);
  // Uploads: each format as ddm's ITK writer writes it, compressed and not.
  struct F {
    const char* dir;
    const char* ext;
  };
  for (const F& f : {F{"upload_nifti", ".nii"}, F{"upload_nifti", ".nii.gz"},
                     F{"upload_nrrd", ".nrrd"}, F{"upload_metaimage", ".mha"}}) {
    Dir(f.dir);
    const std::string path = tmp + "/small" + f.ext;
    ok &= Check(ddm::volume::WriteVolume(path, v), path);
    Write(std::string(f.dir) + "/small" + f.ext, Slurp(path));
  }
  // The decoder's output file.
  Dir("decoded_volume");
  ok &= Check(ddm::server::WriteDecodedVolume(tmp + "/v.ddmvol", v), "decoded volume");
  Write("decoded_volume/small.ddmvol", Slurp(tmp + "/v.ddmvol"));
  // Requests: seeds only; parameters set; an initial label image.
  Dir("create_session_request");
  {
    ddm::v1::CreateSessionRequest r;
    r.set_volume_id("vol-0123456789abcdef");
    auto* s = r.add_seeds();
    s->mutable_center()->set_x(10);
    s->mutable_center()->set_y(11);
    s->mutable_center()->set_z(9);
    s->set_radius(4);
    s->set_label(1);
    r.set_name("two labels");
    Write("create_session_request/seeds.pb", r.SerializeAsString());
    auto* s2 = r.add_seeds();
    *s2 = *s;
    s2->set_label(2);
    s2->mutable_center()->set_x(4);
    auto* p = r.mutable_parameters();
    p->set_edge_length(2);
    p->add_coarse_levels(6);
    p->set_step(0.25);
    p->set_reestimate_every(3);
    p->mutable_convergence();
    p->mutable_adaptive();
    p->mutable_forces();
    p->add_sizing_regions();
    Write("create_session_request/parameters.pb", r.SerializeAsString());
    ddm::v1::CreateSessionRequest l;
    l.set_volume_id("vol-0123456789abcdef");
    l.set_initial_labels_volume_id("vol-fedcba9876543210");
    Write("create_session_request/labels.pb", l.SerializeAsString());
  }
  // Checkpoints of a segmentation on the fixture, at its start and a few iterations in.
  Dir("checkpoint");
  {
    auto seg = ddm::engine::Segmentation::FromSeeds(
        ddm::fuzz::FixtureImage(), {{{10, 9, 10}, 3, 1}}, ddm::fuzz::FixtureOptions());
    ok &= Check(seg.status(), "fixture segmentation");
    if (seg.ok()) {
      for (int i = 0; i <= 6; ++i) {
        if (i == 0 || i == 6) {
          ddm::storage::v1::Checkpoint cp;
          cp.set_state(ddm::v1::SESSION_STATE_RUNNING);
          ddm::server::SegmentationStateToProto((*seg)->ExportState(), cp.mutable_segmentation());
          Write("checkpoint/iteration_" + std::to_string(i) + ".pb", cp.SerializeAsString());
        }
        ok &= Check((*seg)->Step().status(), "step");
      }
    }
  }
  // Seeds: the first byte picks the parser (0 seed, 1 label, 2 JSON file, 3 CSV file).
  Dir("seeds");
  Write("seeds/seed", std::string("\x00", 1) + "10.5,-3,7e1,2.5,3");
  Write("seeds/label", std::string("\x01", 1) + "liver:2:#ff8800");
  Write(
      "seeds/json_objects",
      std::string("\x02", 1) +
          R"([{"center": [1, 2.5, -3e-1], "radius": 4, "label": 2}, {"center": [0,0,0], "radius": 1}])");
  Write("seeds/json_arrays", std::string("\x02", 1) + "[[1, 2, 3, 4, 5], [6, 7, 8, 9]]");
  Write("seeds/csv", std::string("\x03", 1) + "# x,y,z,r,label\n1,2,3,4,1\n5,6,7,8\n");
  std::remove((tmp + "/small.nii").c_str());
  std::remove((tmp + "/small.nii.gz").c_str());
  std::remove((tmp + "/small.nrrd").c_str());
  std::remove((tmp + "/small.mha").c_str());
  std::remove((tmp + "/v.ddmvol").c_str());
  rmdir(tmp.c_str());
  return ok ? 0 : 1;
}

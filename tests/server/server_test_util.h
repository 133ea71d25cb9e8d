// Helpers shared by the server tests: phantom volumes as RAW uploads, canonical meshes.
#ifndef DDM_TESTS_SERVER_SERVER_TEST_UTIL_H_
#define DDM_TESTS_SERVER_SERVER_TEST_UTIL_H_

#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <string>

#include "ddm/v1/segmentation.pb.h"
#include "ddm/volume/phantoms.h"
#include "ddm/wire/grid.h"
#include "ddm/wire/sha256.h"
#include "gtest/gtest.h"
#include "volume_store.h"

namespace ddm::server::testing {

// A fresh, empty directory for the running test: <tmp>/<prefix><test name>_<pid> (the pid: two
// runs of the suite at once, say release and ASan builds, must not delete each other's data).
inline std::filesystem::path FreshTestDir(const std::string& prefix) {
  const auto dir = std::filesystem::path(::testing::TempDir()) /
                   (prefix + ::testing::UnitTest::GetInstance()->current_test_info()->name() + "_" +
                    std::to_string(getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

// A sphere phantom on an n³ grid of 1 mm voxels (ball radius 0.3 n, centre n/2 - 0.5).
inline volume::Phantom SpherePhantom(int n, uint64_t seed = 1) {
  volume::PhantomOptions o;
  o.frame.size = {n, n, n};
  o.seed = seed;
  return volume::SpherePhantom(o);
}

// The volume's voxels as a little-endian int16 RAW payload (intensities are rounded).
inline std::string Int16Payload(const volume::Volume& v) {
  std::string out(v.voxels.size() * 2, '\0');
  for (size_t i = 0; i < v.voxels.size(); ++i) {
    const int16_t x = static_cast<int16_t>(std::lround(v.voxels[i]));
    std::memcpy(&out[2 * i], &x, 2);
  }
  return out;
}

inline ddm::v1::UploadHeader RawHeader(const volume::ImageFrame& frame, ddm::v1::PixelType type,
                                       const std::string& payload) {
  ddm::v1::UploadHeader h;
  h.set_format(ddm::v1::VOLUME_FORMAT_RAW);
  *h.mutable_grid() = ::ddm::wire::GridFromFrame(frame);
  h.set_pixel_type(type);
  h.set_total_bytes(payload.size());
  h.set_sha256(wire::Sha256::Of(payload));
  h.set_name("phantom");
  return h;
}

// A session request with one seed and coarse, fast parameters.
inline ddm::v1::CreateSessionRequest SeedRequest(const std::string& volume_id, double x, double y,
                                                 double z, double r) {
  ddm::v1::CreateSessionRequest req;
  req.set_volume_id(volume_id);
  auto* s = req.add_seeds();
  s->mutable_center()->set_x(x);
  s->mutable_center()->set_y(y);
  s->mutable_center()->set_z(z);
  s->set_radius(r);
  s->set_label(1);
  return req;
}

}  // namespace ddm::server::testing

#endif  // DDM_TESTS_SERVER_SERVER_TEST_UTIL_H_

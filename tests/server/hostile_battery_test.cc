// The hostile-tenant battery: one ctest case per bad request, against a real ddm-server on a real
// port (in-process, port 0). Every case asserts the status code, that the message names the
// field (or file field) at fault, that the message is short and printable, that the server is
// still alive and serving afterwards, and that the request left nothing on disk. Groups: Upload
// (the upload protocol), Formats (hostile files), Create, Params, Ids, Lifecycle, Tenants, Limits.
#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "ddm/engine/seeds.h"
#include "ddm/volume/volume_io.h"
#include "ddm/wire/grid.h"
#include "files.h"
#include "gmock/gmock.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpc_test_util.h"
#include "gtest/gtest.h"
#include "server.h"
#include "server_limits.h"

namespace ddm::server {
namespace {

// `v` with one voxel changed: bytes the store has not seen (uploads are content-addressed, and
// the same bytes again would be answered from the store, without a reservation or a slot).
volume::Volume OtherBytes(volume::Volume v) {
  v.voxels[0] += 7;
  return v;
}

using ::testing::HasSubstr;
using namespace ::ddm::server::testing;  // NOLINT

using Code = grpc::StatusCode;
using Request = ddm::v1::CreateSessionRequest;

// Tokens of the two tenants of the Tenants cases (their owner ids are alice and bob).
constexpr char kTokenA[] = "token-of-alice-0123456789";
constexpr char kTokenB[] = "token-of-bob-9876543210ab";

class Env;

struct Case {
  std::string group;  // Upload, Formats, Create, Params, Ids, Lifecycle, Tenants, Limits.
  std::string name;   // The ctest name's last part.
  Code code;          // The status the attack must get.
  std::string names;  // A substring the message must contain (the field at fault).
  std::function<grpc::Status(Env&)> attack;
  // Before the server starts: limits and tokens to set (optional).
  std::function<void(ServerOptions&)> configure = {};
  // After it starts, before the file listing the attack must leave unchanged (optional).
  std::function<void(Env&)> prepare = {};
};

// What an attack works with: the server, stubs calling as tenant A (or anonymously, without
// tokens) and as tenant B, and what `prepare` made.
class Env {
 public:
  Env(int port, bool tokens) : tokens_(tokens), stub_(InsecureStub(port)) {}

  // A context calling as tenant `who` (0: A, 1: B, 2: no token) with a deadline.
  std::unique_ptr<grpc::ClientContext> Ctx(int who = 0, int deadline_seconds = 60) {
    auto ctx = std::make_unique<grpc::ClientContext>();
    Prepare(ctx.get(), who, deadline_seconds);
    return ctx;
  }
  void Prepare(grpc::ClientContext* ctx, int who, int deadline_seconds = 60) const {
    ctx->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(deadline_seconds));
    if (tokens_ && who < 2) {
      ctx->AddMetadata("authorization", absl::StrCat("Bearer ", who == 0 ? kTokenA : kTokenB));
    }
  }
  ddm::v1::SegmentationService::Stub& stub() { return *stub_; }

  // An upload of `header` then `body` in `chunk`-byte messages.
  grpc::Status Upload(const ddm::v1::UploadHeader& header, const std::string& body, int who = 0,
                      size_t chunk = size_t{1} << 20, ddm::v1::Volume* out = nullptr) {
    UploadResult r = UploadPayload(*stub_, header, body, chunk,
                                   [&](grpc::ClientContext* ctx) { Prepare(ctx, who); });
    if (out != nullptr) *out = r.volume;
    return r.status;
  }
  // A file upload of `format` (the header says only format, size and digest).
  grpc::Status UploadFile(ddm::v1::VolumeFormat format, const std::string& body, int who = 0) {
    ddm::v1::UploadHeader h;
    h.set_format(format);
    h.set_total_bytes(body.size());
    h.set_sha256(wire::Sha256::Of(body));
    return Upload(h, body, who);
  }
  // A RAW int16 upload of a phantom of size n; returns its volume id.
  std::string UploadPhantom(int n = 16, int who = 0) {
    const volume::Volume v = SpherePhantom(n).image;
    const std::string payload = Int16Payload(v);
    ddm::v1::Volume out;
    const grpc::Status st =
        Upload(RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, payload), payload, who, 1 << 20, &out);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return out.volume_id();
  }
  grpc::Status Create(const Request& r, int who = 0, ddm::v1::Session* out = nullptr) {
    auto ctx = Ctx(who);
    ddm::v1::Session s;
    const grpc::Status st = stub_->CreateSession(ctx.get(), r, &s);
    if (out != nullptr) *out = s;
    return st;
  }
  // CreateSession on a fresh 16³ phantom with one 3 mm seed in its middle, edited by `edit`.
  grpc::Status CreateEdited(const std::function<void(Request*)>& edit) {
    Request r = SeedRequest(volume.empty() ? volume = UploadPhantom() : volume, 8, 8, 8, 3);
    edit(&r);
    return Create(r);
  }
  // A session of A (or `who`) on `volume` that stops after a few iterations; returns its id.
  std::string NewSession(int who = 0) {
    if (volume.empty()) volume = UploadPhantom(16, who);
    Request r = SeedRequest(volume, 8, 8, 8, 3);
    r.mutable_parameters()->mutable_convergence()->set_max_iterations(3);
    ddm::v1::Session s;
    const grpc::Status st = Create(r, who, &s);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return s.session_id();
  }
  // Waits (up to 60 s) until the session has ended.
  void WaitEnded(const std::string& id, int who = 0) {
    for (int i = 0; i < 600; ++i) {
      auto ctx = Ctx(who);
      ddm::v1::GetSessionRequest g;
      g.set_session_id(id);
      ddm::v1::Session s;
      if (stub_->GetSession(ctx.get(), g, &s).ok() &&
          (s.state() == ddm::v1::SESSION_STATE_FINISHED ||
           s.state() == ddm::v1::SESSION_STATE_CANCELLED ||
           s.state() == ddm::v1::SESSION_STATE_FAILED)) {
        return;
      }
      absl::SleepFor(absl::Milliseconds(100));
    }
    ADD_FAILURE() << "session " << id << " did not end";
  }
  // The status of a server-streaming call on `id` (its messages are read and dropped).
  template <typename Req, typename Resp, typename Call>
  grpc::Status Stream(const Req& req, Call call, int who = 0, int deadline_seconds = 60) {
    auto ctx = Ctx(who, deadline_seconds);
    auto reader = (stub_.get()->*call)(ctx.get(), req);
    Resp r;
    while (reader->Read(&r)) {
    }
    return reader->Finish();
  }
  grpc::Status GetSession(const std::string& id, int who = 0) {
    auto ctx = Ctx(who);
    ddm::v1::GetSessionRequest g;
    g.set_session_id(id);
    ddm::v1::Session s;
    return stub_->GetSession(ctx.get(), g, &s);
  }
  grpc::Status CancelSession(const std::string& id, int who = 0) {
    auto ctx = Ctx(who);
    ddm::v1::CancelSessionRequest c;
    c.set_session_id(id);
    ddm::v1::Session s;
    return stub_->CancelSession(ctx.get(), c, &s);
  }
  grpc::Status DeleteSession(const std::string& id, int who = 0) {
    auto ctx = Ctx(who);
    ddm::v1::DeleteSessionRequest d;
    d.set_session_id(id);
    ddm::v1::DeleteSessionResponse r;
    return stub_->DeleteSession(ctx.get(), d, &r);
  }
  grpc::Status DeleteVolume(const std::string& id, int who = 0) {
    auto ctx = Ctx(who);
    ddm::v1::DeleteVolumeRequest d;
    d.set_volume_id(id);
    ddm::v1::DeleteVolumeResponse r;
    return stub_->DeleteVolume(ctx.get(), d, &r);
  }
  grpc::Status Evolve(const std::string& id, int who = 0) {
    ddm::v1::EvolveRequest e;
    e.set_session_id(id);
    return Stream<ddm::v1::EvolveRequest, ddm::v1::Snapshot>(
        e, &ddm::v1::SegmentationService::Stub::Evolve, who);
  }
  grpc::Status Watch(const std::string& id, int who = 0, int deadline_seconds = 60) {
    ddm::v1::WatchSessionRequest w;
    w.set_session_id(id);
    return Stream<ddm::v1::WatchSessionRequest, ddm::v1::Snapshot>(
        w, &ddm::v1::SegmentationService::Stub::WatchSession, who, deadline_seconds);
  }
  grpc::Status Result(const std::string& id, int who = 0) {
    ddm::v1::GetResultRequest r;
    r.set_session_id(id);
    return Stream<ddm::v1::GetResultRequest, ddm::v1::ResultChunk>(
        r, &ddm::v1::SegmentationService::Stub::GetResult, who);
  }

  std::string volume;   // A volume of A's (prepare).
  std::string session;  // A session of A's (prepare).
  std::filesystem::path dir;

 private:
  bool tokens_;
  std::unique_ptr<ddm::v1::SegmentationService::Stub> stub_;
};

// ---- Files -----------------------------------------------------------------------------------

// A valid file of `ext` (.nii, .nii.gz, .nrrd, .mha) of a 16³ phantom, as ITK writes it.
std::string FileOf(const std::filesystem::path& dir, const std::string& ext) {
  const std::string path = (dir / ("valid" + ext)).string();
  EXPECT_TRUE(volume::WriteVolume(path, SpherePhantom(16).image).ok());
  return *ReadFile(path);
}
template <typename T>
std::string Patched(std::string bytes, size_t at, T value) {
  std::memcpy(bytes.data() + at, &value, sizeof(T));
  return bytes;
}
// NIfTI-1 header offsets.
constexpr size_t kDim = 40, kDatatype = 70, kBitpix = 72, kPixdim = 76, kVoxOffset = 108,
                 kQformCode = 252, kSformCode = 254, kQuaternB = 256, kQoffsetX = 268, kSrowX = 280;

// Header lines `key<sep>value`: `defaults`, with each edit "key<sep>value" replacing the line of
// that key (or appended) and each "-key" dropping it.
std::string HeaderLines(std::vector<std::pair<std::string, std::string>> lines,
                        const std::vector<std::string>& edits, const std::string& sep) {
  for (const std::string& f : edits) {
    if (f[0] == '-') {
      lines.erase(std::remove_if(lines.begin(), lines.end(),
                                 [&](const auto& kv) { return kv.first == f.substr(1); }),
                  lines.end());
      continue;
    }
    const std::string key = f.substr(0, f.find(sep)), value = f.substr(f.find(sep) + sep.size());
    auto it =
        std::find_if(lines.begin(), lines.end(), [&](const auto& kv) { return kv.first == key; });
    if (it != lines.end()) {
      it->second = value;
    } else {
      lines.push_back({key, value});
    }
  }
  std::string out;
  for (const auto& [k, v] : lines) absl::StrAppend(&out, k, sep, v, "\n");
  return out;
}

// A 2×2×2 float32 NRRD (voxels 0..7) with `fields` edited as for HeaderLines ("key: value",
// "-key"); `data` replaces the voxels when given.
std::string Nrrd(const std::vector<std::string>& fields, const std::string& data = "") {
  std::string out = "NRRD0004\n" +
                    HeaderLines({{"type", "float"},
                                 {"dimension", "3"},
                                 {"sizes", "2 2 2"},
                                 {"encoding", "raw"},
                                 {"endian", "little"}},
                                fields, ": ") +
                    "\n";
  if (!data.empty()) return out + data;
  std::string voxels(32, '\0');
  for (int i = 0; i < 8; ++i) {
    const float x = static_cast<float>(i);
    std::memcpy(&voxels[4 * i], &x, 4);
  }
  return out + voxels;
}

// A 2×2×2 MET_FLOAT MetaImage, fields edited as for Nrrd ("key = value", "-key").
std::string Mha(const std::vector<std::string>& fields, const std::string& data = "") {
  const std::string out = HeaderLines({{"ObjectType", "Image"},
                                       {"NDims", "3"},
                                       {"BinaryData", "True"},
                                       {"BinaryDataByteOrderMSB", "False"},
                                       {"DimSize", "2 2 2"},
                                       {"ElementSpacing", "1 1 1"},
                                       {"ElementType", "MET_FLOAT"}},
                                      fields, " = ") +
                          "ElementDataFile = LOCAL\n";
  return out + (data.empty() ? std::string(32, '\0') : data);
}

// ---- The cases -------------------------------------------------------------------------------

std::vector<Case> UploadCases() {
  const volume::Volume v = SpherePhantom(16).image;
  const std::string payload = Int16Payload(v);
  const ddm::v1::UploadHeader good = RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, payload);
  auto with = [good, payload](const std::function<void(ddm::v1::UploadHeader*)>& edit,
                              std::string body = "\x01") {
    return [good, payload, edit, body](Env& e) {
      ddm::v1::UploadHeader h = good;
      edit(&h);
      return e.Upload(h, body == "\x01" ? payload : body);
    };
  };
  std::vector<Case> c;
  c.push_back({"Upload", "TotalBytesMoreThanSent", Code::INVALID_ARGUMENT, "header.total_bytes",
               with([&](auto* h) { h->set_total_bytes(h->total_bytes() + 2); })});
  c.push_back({"Upload", "TotalBytesLessThanSent", Code::INVALID_ARGUMENT, "header.total_bytes",
               with([](auto*) {}, payload + "xy")});
  c.push_back({"Upload", "Sha256Mismatch", Code::INVALID_ARGUMENT, "header.sha256",
               with([](auto* h) { h->set_sha256(wire::Sha256::Of("other")); })});
  c.push_back({"Upload", "Sha256NotHex", Code::INVALID_ARGUMENT, "header.sha256",
               with([](auto* h) { h->set_sha256(std::string(64, 'z')); })});
  c.push_back({"Upload", "SpacingTiny", Code::INVALID_ARGUMENT, "spacing[1]",
               with([](auto* h) { h->mutable_grid()->set_spacing(1, 1e-300); })});
  c.push_back({"Upload", "SpacingNaN", Code::INVALID_ARGUMENT, "spacing[0]", with([](auto* h) {
                 h->mutable_grid()->set_spacing(0, std::numeric_limits<double>::quiet_NaN());
               })});
  c.push_back({"Upload", "SpacingNegative", Code::INVALID_ARGUMENT, "spacing[2]",
               with([](auto* h) { h->mutable_grid()->set_spacing(2, -1); })});
  c.push_back({"Upload", "OriginHuge", Code::INVALID_ARGUMENT, "origin",
               with([](auto* h) { h->mutable_grid()->set_origin(0, 1e300); })});
  c.push_back({"Upload", "DirectionNaN", Code::INVALID_ARGUMENT, "direction", with([](auto* h) {
                 h->mutable_grid()->set_direction(4, std::numeric_limits<double>::quiet_NaN());
               })});
  c.push_back({"Upload", "SizeNegative", Code::INVALID_ARGUMENT, "header.grid.size[0]",
               with([](auto* h) { h->mutable_grid()->set_size(0, -3); })});
  c.push_back({"Upload", "SizeMissing", Code::INVALID_ARGUMENT, "header.grid.size",
               with([](auto* h) { h->mutable_grid()->clear_size(); })});
  c.push_back({"Upload", "SizeNotMatchingBytes", Code::INVALID_ARGUMENT, "header.total_bytes",
               with([](auto* h) { h->mutable_grid()->set_size(0, 15); })});
  c.push_back({"Upload", "PixelTypeUnknown", Code::INVALID_ARGUMENT, "header.pixel_type",
               with([](auto* h) { h->set_pixel_type(static_cast<ddm::v1::PixelType>(99)); })});
  c.push_back({"Upload", "FormatUnspecified", Code::INVALID_ARGUMENT, "header.format",
               with([](auto* h) { h->set_format(ddm::v1::VOLUME_FORMAT_UNSPECIFIED); })});
  c.push_back({"Upload", "FormatUnknown", Code::INVALID_ARGUMENT, "header.format",
               with([](auto* h) { h->set_format(static_cast<ddm::v1::VolumeFormat>(77)); })});
  c.push_back({"Upload", "NameTooLong", Code::INVALID_ARGUMENT, "header.name",
               with([](auto* h) { h->set_name(std::string(50 << 10, 'n')); })});
  c.push_back({"Upload", "NameWithControlCharacters", Code::INVALID_ARGUMENT, "header.name",
               with([](auto* h) { h->set_name("evil\x1b[2Jname"); })});
  c.push_back(
      {"Upload", "ChunkOverOneMiB", Code::INVALID_ARGUMENT, "1 MiB chunk limit", [](Env& e) {
         const volume::Volume f = SpherePhantom(80).image;
         std::string body(f.voxels.size() * 4, '\0');
         std::memcpy(body.data(), f.voxels.data(), body.size());
         return e.Upload(RawHeader(f.frame, ddm::v1::PIXEL_TYPE_FLOAT32, body), body, 0,
                         size_t{2} << 20);
       }});
  c.push_back({"Upload", "NoHeader", Code::INVALID_ARGUMENT, "header", [payload](Env& e) {
                 auto ctx = e.Ctx();
                 ddm::v1::Volume v;
                 auto w = e.stub().UploadVolume(ctx.get(), &v);
                 ddm::v1::UploadVolumeRequest r;
                 r.set_chunk(payload.substr(0, 1000));
                 w->Write(r);
                 w->WritesDone();
                 return w->Finish();
               }});
  c.push_back({"Upload", "NothingSent", Code::INVALID_ARGUMENT, "header", [](Env& e) {
                 auto ctx = e.Ctx();
                 ddm::v1::Volume v;
                 auto w = e.stub().UploadVolume(ctx.get(), &v);
                 w->WritesDone();
                 return w->Finish();
               }});
  c.push_back({"Upload", "SecondHeader", Code::INVALID_ARGUMENT, "header", [good, payload](Env& e) {
                 auto ctx = e.Ctx();
                 ddm::v1::Volume v;
                 auto w = e.stub().UploadVolume(ctx.get(), &v);
                 ddm::v1::UploadVolumeRequest r;
                 *r.mutable_header() = good;
                 w->Write(r);
                 r.set_chunk(payload.substr(0, 1000));
                 w->Write(r);
                 *r.mutable_header() = good;
                 w->Write(r);
                 w->WritesDone();
                 return w->Finish();
               }});
  c.push_back({"Upload", "FileFormatTotalBytesMax", Code::RESOURCE_EXHAUSTED, "max_volume_bytes",
               [](Env& e) {
                 ddm::v1::UploadHeader h;
                 h.set_format(ddm::v1::VOLUME_FORMAT_NIFTI);
                 h.set_total_bytes(std::numeric_limits<uint64_t>::max());
                 h.set_sha256(wire::Sha256::Of(""));
                 return e.Upload(h, std::string(1 << 20, 'x'));
               }});
  return c;
}

std::vector<Case> FormatCases() {
  using F = ddm::v1::VolumeFormat;
  const F kNii = ddm::v1::VOLUME_FORMAT_NIFTI, kNrrd = ddm::v1::VOLUME_FORMAT_NRRD,
          kMha = ddm::v1::VOLUME_FORMAT_METAIMAGE;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  std::vector<Case> c;
  // A NIfTI case: the valid file with `edit` applied.
  auto nii = [&c, kNii](const std::string& name, Code code, const std::string& names,
                        std::function<std::string(std::string)> edit) {
    c.push_back({"Formats", name, code, names,
                 [kNii, edit](Env& e) { return e.UploadFile(kNii, edit(FileOf(e.dir, ".nii"))); }});
  };
  auto text = [&c](const std::string& name, F format, const std::string& body, Code code,
                   const std::string& names) {
    c.push_back({"Formats", name, code, names,
                 [format, body](Env& e) { return e.UploadFile(format, body); }});
  };
  nii("NiftiSizeofHdr", Code::INVALID_ARGUMENT, "sizeof_hdr",
      [](std::string b) { return Patched<int32_t>(b, 0, 123); });
  nii("NiftiDim0Zero", Code::INVALID_ARGUMENT, "dim[0]",
      [](std::string b) { return Patched<int16_t>(b, kDim, 0); });
  nii("NiftiDim1Zero", Code::INVALID_ARGUMENT, "dim[1]",
      [](std::string b) { return Patched<int16_t>(b, kDim + 2, 0); });
  nii("NiftiDim2Negative", Code::INVALID_ARGUMENT, "dim[2]",
      [](std::string b) { return Patched<int16_t>(b, kDim + 4, -5); });
  nii("NiftiDimOverMaxDim", Code::RESOURCE_EXHAUSTED, "size[0]",
      [](std::string b) { return Patched<int16_t>(b, kDim + 2, 30000); });
  nii("NiftiDatatypeUnknown", Code::INVALID_ARGUMENT, "datatype",
      [](std::string b) { return Patched<int16_t>(b, kDatatype, 1234); });
  nii("NiftiBitpixMismatch", Code::INVALID_ARGUMENT, "bitpix",
      [](std::string b) { return Patched<int16_t>(b, kBitpix, 7); });
  nii("NiftiPixdimNaN", Code::INVALID_ARGUMENT, "pixdim[1]",
      [nan](std::string b) { return Patched<float>(b, kPixdim + 4, nan); });
  nii("NiftiPixdimZero", Code::INVALID_ARGUMENT, "pixdim[2]",
      [](std::string b) { return Patched<float>(b, kPixdim + 8, 0.0f); });
  nii("NiftiVoxOffsetHuge", Code::INVALID_ARGUMENT, "vox_offset",
      [](std::string b) { return Patched<float>(b, kVoxOffset, 1e9f); });
  nii("NiftiVoxOffsetFraction", Code::INVALID_ARGUMENT, "vox_offset",
      [](std::string b) { return Patched<float>(b, kVoxOffset, 352.5f); });
  nii("NiftiSrowNaN", Code::INVALID_ARGUMENT, "srow_x[0]", [nan](std::string b) {
    return Patched<float>(Patched<int16_t>(b, kSformCode, 1), kSrowX, nan);
  });
  nii("NiftiSformSingular", Code::INVALID_ARGUMENT, "sform", [](std::string b) {
    b = Patched<int16_t>(b, kSformCode, 1);
    for (int k = 0; k < 12; ++k) b = Patched<float>(b, kSrowX + 4 * k, 0.0f);
    return b;
  });
  nii("NiftiQuaternNotARotation", Code::INVALID_ARGUMENT, "quatern", [](std::string b) {
    b = Patched<int16_t>(b, kQformCode, 1);
    for (int k = 0; k < 3; ++k) b = Patched<float>(b, kQuaternB + 4 * k, 0.9f);
    return b;
  });
  nii("NiftiQoffsetInfinite", Code::INVALID_ARGUMENT, "qoffset_x", [inf](std::string b) {
    return Patched<float>(Patched<int16_t>(b, kQformCode, 1), kQoffsetX, inf);
  });
  nii("NiftiTruncated", Code::INVALID_ARGUMENT, "truncated",
      [](std::string b) { return b.substr(0, b.size() - 100); });
  nii("NiftiHeaderOnly", Code::INVALID_ARGUMENT, "NIfTI",
      [](std::string b) { return b.substr(0, 200); });
  nii("NiftiNaNVoxel", Code::INVALID_ARGUMENT, "not finite", [nan](std::string b) {
    // Voxels of ITK's float files start at vox_offset (352).
    float offset;
    std::memcpy(&offset, b.data() + kVoxOffset, 4);
    return Patched<float>(b, static_cast<size_t>(offset) + 40, nan);
  });
  nii("NiftiTwoFilePair", Code::INVALID_ARGUMENT, "two-file",
      [](std::string b) { return b.replace(344, 4, std::string("ni1\0", 4)); });
  c.push_back({"Formats", "NiftiGzipTruncated", Code::INVALID_ARGUMENT, "NIfTI", [kNii](Env& e) {
                 const std::string gz = FileOf(e.dir, ".nii.gz");
                 return e.UploadFile(kNii, gz.substr(0, gz.size() / 2));
               }});
  c.push_back({"Formats", "NiftiGzipBombOverMaxVoxels", Code::RESOURCE_EXHAUSTED,
               "voxels exceed the limit of 134217728 (the server's max_volume_voxels",
               [kNii](Env& e) {
                 // A header saying 2048³ (8 GiB of float32) in a few kilobytes of gzip: refused
                 // from the header, before inflating.
                 std::string hdr = FileOf(e.dir, ".nii").substr(0, 352);
                 for (int k = 1; k <= 3; ++k) hdr = Patched<int16_t>(hdr, kDim + 2 * k, 2048);
                 const std::string path = (e.dir / "bomb.nii").string();
                 std::ofstream(path, std::ios::binary) << hdr << std::string(1 << 20, '\0');
                 std::system(absl::StrCat("gzip -f ", path).c_str());
                 return e.UploadFile(kNii, *ReadFile(path + ".gz"));
               },
               [](ServerOptions& o) { o.manager.limits.max_volume_dim = 4096; }});
  const std::string secret = "/etc/passwd";
  text("NrrdDataFile", kNrrd, Nrrd({"data file: " + secret, "byte skip: 3"}, "\x01"),
       Code::INVALID_ARGUMENT, "data file");
  text("NrrdDataFileList", kNrrd, Nrrd({"data file: LIST"}, "\x01"), Code::INVALID_ARGUMENT,
       "data file");
  text("NrrdDataFileDevZero", kNrrd, Nrrd({"datafile: /dev/zero"}, "\x01"), Code::INVALID_ARGUMENT,
       "data");
  text("NrrdDimension2", kNrrd, Nrrd({"dimension: 2", "sizes: 4 2"}), Code::INVALID_ARGUMENT,
       "dimension");
  text("NrrdSizesZero", kNrrd, Nrrd({"sizes: 0 2 2"}), Code::INVALID_ARGUMENT, "size[0]");
  text("NrrdSizesNotIntegers", kNrrd, Nrrd({"sizes: 2 x 2"}), Code::INVALID_ARGUMENT, "sizes");
  text("NrrdSizesOverMaxDim", kNrrd, Nrrd({"sizes: 100000 1 1"}), Code::RESOURCE_EXHAUSTED,
       "size[0]");
  text("NrrdTypeUnknown", kNrrd, Nrrd({"type: quaternion"}), Code::INVALID_ARGUMENT, "type");
  text("NrrdEncodingUnknown", kNrrd, Nrrd({"encoding: bzip2"}), Code::INVALID_ARGUMENT, "encoding");
  text("NrrdGzipNotGzip", kNrrd, Nrrd({"encoding: gzip"}, std::string(64, 'q')),
       Code::INVALID_ARGUMENT, "corrupt");
  text("NrrdEndianUnknown", kNrrd, Nrrd({"endian: middle"}), Code::INVALID_ARGUMENT, "endian");
  text("NrrdSpacingsNaN", kNrrd, Nrrd({"spacings: 1 nan 1"}), Code::INVALID_ARGUMENT, "spacing");
  text("NrrdSpaceDirectionsDegenerate", kNrrd,
       Nrrd({"space: left-posterior-superior", "space directions: (1,0,0) (2,0,0) (0,0,1)"}),
       Code::INVALID_ARGUMENT, "space directions");
  text("NrrdSpaceOriginInfinite", kNrrd,
       Nrrd({"space: left-posterior-superior", "space origin: (0,inf,0)"}), Code::INVALID_ARGUMENT,
       "space origin");
  text("NrrdByteSkipNegative", kNrrd, Nrrd({"encoding: gzip", "byte skip: -1"}),
       Code::INVALID_ARGUMENT, "byte skip");
  text("NrrdLineSkip", kNrrd, Nrrd({"line skip: 2"}), Code::INVALID_ARGUMENT, "line skip");
  text("NrrdTruncated", kNrrd, Nrrd({}, std::string(20, '\0')), Code::INVALID_ARGUMENT,
       "truncated");
  text("NrrdDuplicateField", kNrrd, Nrrd({"type: float"}).insert(9, "type: float\n"),
       Code::INVALID_ARGUMENT, "twice");
  text("NrrdLoneCarriageReturn", kNrrd, Nrrd({"content: a\rdata file: /etc/passwd"}),
       Code::INVALID_ARGUMENT, "carriage return");
  text("NrrdNoMagic", kNrrd, "P6\n2 2\n255\n" + std::string(12, '\0'), Code::INVALID_ARGUMENT,
       "NRRD000");
  text("MetaImageElementDataFile", kMha,
       Mha({"ElementType = MET_UCHAR"})
           .replace(Mha({"ElementType = MET_UCHAR"}).find("LOCAL"), 5, secret),
       Code::INVALID_ARGUMENT, "ElementDataFile");
  text("MetaImageDevZero", kMha,
       "ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\n"
       "ElementDataFile = /dev/zero\n",
       Code::INVALID_ARGUMENT, "ElementDataFile");
  text("MetaImageDimSizeZero", kMha, Mha({"DimSize = 0 16 16"}, std::string(256, 'a')),
       Code::INVALID_ARGUMENT, "size[0]");
  text("MetaImageDimSizeNotIntegers", kMha, Mha({"DimSize = 2 2"}), Code::INVALID_ARGUMENT,
       "DimSize");
  text("MetaImageNDims2", kMha, Mha({"NDims = 2"}), Code::INVALID_ARGUMENT, "NDims");
  text("MetaImageElementTypeUnknown", kMha, Mha({"ElementType = MET_STRING"}),
       Code::INVALID_ARGUMENT, "ElementType");
  text("MetaImageChannels", kMha, Mha({"ElementNumberOfChannels = 3"}), Code::INVALID_ARGUMENT,
       "ElementNumberOfChannels");
  text("MetaImageAsciiData", kMha, Mha({"BinaryData = False"}), Code::INVALID_ARGUMENT,
       "BinaryData");
  text("MetaImageSpacingNaN", kMha, Mha({"ElementSpacing = 1 nan 1"}), Code::INVALID_ARGUMENT,
       "ElementSpacing[1]");
  text("MetaImageOffsetInfinite", kMha, Mha({"Offset = 0 0 inf"}), Code::INVALID_ARGUMENT,
       "Offset[2]");
  text("MetaImageTransformSingular", kMha, Mha({"TransformMatrix = 1 0 0 1 0 0 0 0 1"}),
       Code::INVALID_ARGUMENT, "TransformMatrix");
  text("MetaImageHeaderSize", kMha, Mha({"HeaderSize = -1"}), Code::INVALID_ARGUMENT, "HeaderSize");
  text("MetaImageColonKey", kMha, Mha({}).insert(0, "ElementDataFile: /etc/passwd\n"),
       Code::INVALID_ARGUMENT, "header");
  text("MetaImageTruncated", kMha, Mha({}, std::string(5, '\0')), Code::INVALID_ARGUMENT,
       "truncated");
  text("MetaImageCompressedSizeWrong", kMha,
       Mha({"CompressedData = True", "CompressedDataSize = 99999"}, std::string(40, 'z')),
       Code::INVALID_ARGUMENT, "CompressedDataSize");
  // (ITK's MetaIO looped for ever inflating it: found by fuzz_upload_metaimage.)
  text("MetaImageCompressedWithoutSize", kMha, Mha({"CompressedData = True"}, std::string(40, 'z')),
       Code::INVALID_ARGUMENT, "CompressedDataSize");
  c.push_back(
      {"Formats", "MetaImageCorruptZlib", Code::INVALID_ARGUMENT, "corrupt", [kMha](Env& e) {
         std::string mha = FileOf(e.dir, ".mha");
         for (size_t i = mha.find("ElementDataFile") + 40; i + 8 < mha.size(); i += 5) {
           mha[i] ^= 0x33;
         }
         return e.UploadFile(kMha, mha);
       }});
  c.push_back({"Formats", "WrongFormatDeclared", Code::INVALID_ARGUMENT, "NRRD",
               [kNrrd](Env& e) { return e.UploadFile(kNrrd, FileOf(e.dir, ".nii")); }});
  return c;
}

// Uploads `examples` (float voxels) and creates a session on e.volume with them.
grpc::Status CreateWithExamples(Env& e, const volume::Volume& examples) {
  std::string body(examples.voxels.size() * 4, '\0');
  std::memcpy(body.data(), examples.voxels.data(), body.size());
  ddm::v1::Volume ev;
  const grpc::Status up =
      e.Upload(RawHeader(examples.frame, ddm::v1::PIXEL_TYPE_FLOAT32, body), body, 0, 1 << 20, &ev);
  if (!up.ok()) return up;
  Request r;
  r.set_volume_id(e.volume);
  auto* seed = r.add_seeds();
  seed->mutable_center()->set_x(8);
  seed->mutable_center()->set_y(8);
  seed->mutable_center()->set_z(8);
  seed->set_radius(3);
  seed->set_label(1);
  r.set_examples_volume_id(ev.volume_id());
  const grpc::Status st = e.Create(r);
  e.DeleteVolume(ev.volume_id());  // Leaves the listing as it was.
  return st;
}

std::vector<Case> CreateCases() {
  std::vector<Case> c;
  auto create = [&c](const std::string& name, Code code, const std::string& names,
                     std::function<void(Request*)> edit) {
    c.push_back({"Create",
                 name,
                 code,
                 names,
                 [edit](Env& e) { return e.CreateEdited(edit); },
                 {},
                 [](Env& e) { e.volume = e.UploadPhantom(); }});
  };
  create("NoVolumeId", Code::INVALID_ARGUMENT, "volume_id",
         [](Request* r) { r->clear_volume_id(); });
  create("UnknownVolume", Code::NOT_FOUND, "volume_id",
         [](Request* r) { r->set_volume_id("r0-v-0123456789abcdef"); });
  create("UnknownLabelsVolume", Code::NOT_FOUND, "initial_labels_volume_id",
         [](Request* r) { r->set_initial_labels_volume_id("r0-v-0123456789abcdef"); });
  create("NoSeeds", Code::INVALID_ARGUMENT, "seeds", [](Request* r) { r->clear_seeds(); });
  create("SeedOutsideTheVolume", Code::INVALID_ARGUMENT, "seeds[0].center",
         [](Request* r) { r->mutable_seeds(0)->mutable_center()->set_x(500); });
  create("SeedCenterNaN", Code::INVALID_ARGUMENT, "seeds[0].center", [](Request* r) {
    r->mutable_seeds(0)->mutable_center()->set_y(std::numeric_limits<double>::quiet_NaN());
  });
  create("SeedRadiusNegative", Code::INVALID_ARGUMENT, "seeds[0].radius",
         [](Request* r) { r->mutable_seeds(0)->set_radius(-1); });
  create("SeedRadiusZero", Code::INVALID_ARGUMENT, "seeds[0].radius",
         [](Request* r) { r->mutable_seeds(0)->set_radius(0); });
  create("SeedRadiusInfinite", Code::INVALID_ARGUMENT, "seeds[0].radius", [](Request* r) {
    r->mutable_seeds(0)->set_radius(std::numeric_limits<double>::infinity());
  });
  // Label 0 is a background example: alone, there is no material to grow.
  create("SeedLabelZeroOnly", Code::INVALID_ARGUMENT, "seeds: give at least one seed of a material",
         [](Request* r) { r->mutable_seeds(0)->set_label(0); });
  create("BackgroundSeedOutsideTheVolume", Code::INVALID_ARGUMENT, "seeds[1].center",
         [](Request* r) {
           *r->add_seeds() = r->seeds(0);
           r->mutable_seeds(1)->set_label(0);
           r->mutable_seeds(1)->mutable_center()->set_x(1e4);
         });
  create("UnknownExamplesVolume", Code::NOT_FOUND, "examples_volume_id",
         [](Request* r) { r->set_examples_volume_id("r0-v-0123456789abcdef"); });
  create("SeedLabelNegative", Code::INVALID_ARGUMENT, "seeds[0].label",
         [](Request* r) { r->mutable_seeds(0)->set_label(-7); });
  create("SeedLabelInt32Max", Code::INVALID_ARGUMENT, "seeds[0].label",
         [](Request* r) { r->mutable_seeds(0)->set_label(2147483647); });
  create("SeedLabel2Pow28", Code::INVALID_ARGUMENT, "seeds[0].label",
         [](Request* r) { r->mutable_seeds(0)->set_label(1 << 28); });
  create("SeedLabelOverMax", Code::INVALID_ARGUMENT, "seeds[0].label",
         [](Request* r) { r->mutable_seeds(0)->set_label(engine::kMaxLabel + 1); });
  create("TooManySeeds", Code::INVALID_ARGUMENT, "seeds", [](Request* r) {
    for (int i = 0; i < kMaxSeeds; ++i) *r->add_seeds() = r->seeds(0);
  });
  create("NameTooLong", Code::INVALID_ARGUMENT, "name",
         [](Request* r) { r->set_name(std::string(50 << 10, 'n')); });
  create("NameWithControlCharacters", Code::INVALID_ARGUMENT, "name",
         [](Request* r) { r->set_name("a\nb\x07"); });
  c.push_back({"Create",
               "LabelsVolumeVoxelOverMaxLabel",
               Code::INVALID_ARGUMENT,
               "label",
               [](Env& e) {
                 // An initial label image whose voxel says 1e9 (about 28 GB of per-label arrays).
                 volume::Volume labels = SpherePhantom(16).image;
                 for (float& x : labels.voxels) x = 0;
                 labels.voxels[8 * 256 + 8 * 16 + 8] = 1e9f;
                 std::string body(labels.voxels.size() * 4, '\0');
                 std::memcpy(body.data(), labels.voxels.data(), body.size());
                 ddm::v1::Volume lv;
                 const grpc::Status up =
                     e.Upload(RawHeader(labels.frame, ddm::v1::PIXEL_TYPE_FLOAT32, body), body, 0,
                              1 << 20, &lv);
                 if (!up.ok()) return up;
                 Request r;
                 r.set_volume_id(e.volume);
                 r.set_initial_labels_volume_id(lv.volume_id());
                 const grpc::Status st = e.Create(r);
                 e.DeleteVolume(lv.volume_id());  // Leaves the listing as it was.
                 return st;
               },
               {},
               [](Env& e) { e.volume = e.UploadPhantom(); }});
  // Examples: integer labels, of seeded materials (or 0), on a frame that meets the volume.
  const auto examples = [&c](const std::string& name, const std::string& names,
                             std::function<void(volume::Volume*)> edit) {
    c.push_back({"Create",
                 name,
                 Code::INVALID_ARGUMENT,
                 names,
                 [edit](Env& e) {
                   volume::Volume x = SpherePhantom(16).image;
                   for (float& v : x.voxels) v = -1;
                   x.voxels[8 * 256 + 8 * 16 + 8] = 0;
                   edit(&x);
                   return CreateWithExamples(e, x);
                 },
                 {},
                 [](Env& e) { e.volume = e.UploadPhantom(); }});
  };
  examples("ExamplesNotIntegers", "examples_volume_id: voxel",
           [](volume::Volume* x) { x->voxels[5] = 0.5f; });
  examples("ExamplesOfAnUnseededLabel", "examples: label 3",
           [](volume::Volume* x) { x->voxels[5] = 3; });
  examples("ExamplesOnAnotherFrame", "examples: no labelled voxel lies inside the volume",
           [](volume::Volume* x) {
             x->frame.origin = {500, 500, 500};
           });
  examples("ExamplesOverMaxLabel", "examples_volume_id: voxel",
           [](volume::Volume* x) { x->voxels[5] = 1e9f; });
  return c;
}

std::vector<Case> ParamCases() {
  std::vector<Case> c;
  auto param = [&c](const std::string& name, Code code, const std::string& names,
                    std::function<void(ddm::v1::SegmentationParameters*)> edit) {
    c.push_back({"Params",
                 name,
                 code,
                 names,
                 [edit](Env& e) {
                   return e.CreateEdited([edit](Request* r) { edit(r->mutable_parameters()); });
                 },
                 {},
                 [](Env& e) { e.volume = e.UploadPhantom(); }});
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  param("WindowZero", Code::INVALID_ARGUMENT, "parameters.convergence.window",
        [](auto* p) { p->mutable_convergence()->set_window(0); });
  // The window keeps a set of sums per iteration: a huge one would fill the server's memory.
  param("WindowHuge", Code::INVALID_ARGUMENT, "parameters.convergence.window",
        [](auto* p) { p->mutable_convergence()->set_window(20000); });
  param("CoarseWindowHuge", Code::INVALID_ARGUMENT, "parameters.convergence.coarse_window",
        [](auto* p) { p->mutable_convergence()->set_coarse_window(1 << 30); });
  param("CheckEveryZero", Code::INVALID_ARGUMENT, "parameters.convergence.check_every",
        [](auto* p) { p->mutable_convergence()->set_check_every(0); });
  param("StepTooLarge", Code::INVALID_ARGUMENT, "parameters.step", [](auto* p) { p->set_step(3); });
  param("StepNaN", Code::INVALID_ARGUMENT, "parameters.step", [nan](auto* p) { p->set_step(nan); });
  param("StepNegative", Code::INVALID_ARGUMENT, "parameters.step",
        [](auto* p) { p->set_step(-0.1); });
  param("MaxIterationsOverLimit", Code::RESOURCE_EXHAUSTED, "parameters.convergence.max_iterations",
        [](auto* p) { p->mutable_convergence()->set_max_iterations(1 << 30); });
  param("EdgeLengthTiny", Code::INVALID_ARGUMENT, "edge_length",
        [](auto* p) { p->set_edge_length(0.002); });
  param("EdgeLengthNaN", Code::INVALID_ARGUMENT, "edge_length",
        [nan](auto* p) { p->set_edge_length(nan); });
  param("EdgeLengthNegative", Code::INVALID_ARGUMENT, "edge_length",
        [](auto* p) { p->set_edge_length(-2); });
  param("VerticesOverMaxVertices", Code::RESOURCE_EXHAUSTED, "convergence.max_vertices",
        [](auto* p) {
          p->set_edge_length(0.2);
          p->mutable_convergence()->set_max_vertices(1000);
        });
  param("CoarseLevelFinerThanFinal", Code::INVALID_ARGUMENT, "coarse_levels", [](auto* p) {
    p->set_edge_length(2);
    p->add_coarse_levels(1);
  });
  param("AdaptiveMinEdgeTiny", Code::INVALID_ARGUMENT, "adaptive.min_edge", [](auto* p) {
    p->mutable_adaptive()->set_min_edge(1e-6);
    p->mutable_adaptive()->set_max_edge(1e-6);
  });
  param("AdaptiveMaxBelowMin", Code::INVALID_ARGUMENT, "parameters.adaptive", [](auto* p) {
    p->mutable_adaptive()->set_min_edge(2);
    p->mutable_adaptive()->set_max_edge(1);
  });
  param("IntensityModelLabelHuge", Code::INVALID_ARGUMENT, "intensity_models[0].label",
        [](auto* p) {
          auto* m = p->mutable_forces()->add_intensity_models();
          m->set_label(2147483647);
          m->set_mean(1);
          m->set_sigma(1);
        });
  param("IntensityModelSigmaZero", Code::INVALID_ARGUMENT, "intensity_models[0].sigma",
        [](auto* p) {
          auto* m = p->mutable_forces()->add_intensity_models();
          m->set_label(1);
          m->set_mean(1);
          m->set_sigma(0);
        });
  param("IntensityModelKindUnknown", Code::INVALID_ARGUMENT, "forces.intensity_model", [](auto* p) {
    p->mutable_forces()->set_intensity_model(static_cast<ddm::v1::IntensityModelKind>(77));
  });
  param("RegionSaturationNegative", Code::INVALID_ARGUMENT, "forces.region_saturation",
        [](auto* p) { p->mutable_forces()->set_region_saturation(-1); });
  param("BalloonLabelNegative", Code::INVALID_ARGUMENT, "balloon[0].label", [](auto* p) {
    auto* b = p->mutable_forces()->add_balloon();
    b->set_label(-3);
    b->set_speed(1);
  });
  param("ReestimateEveryNegative", Code::INVALID_ARGUMENT, "reestimate_every",
        [](auto* p) { p->set_reestimate_every(-1); });
  param("TooManyCoarseLevels", Code::INVALID_ARGUMENT, "coarse_levels", [](auto* p) {
    for (int i = 0; i < 10000; ++i) p->add_coarse_levels(100 - i * 0.001);
  });
  param("TooManyIntensityModels", Code::INVALID_ARGUMENT, "intensity_models", [](auto* p) {
    for (int i = 0; i < 10000; ++i) {
      auto* m = p->mutable_forces()->add_intensity_models();
      m->set_label(1);
      m->set_mean(1);
      m->set_sigma(1);
    }
  });
  return c;
}

std::vector<Case> IdCases() {
  std::vector<Case> c;
  const std::string unknown = "r0-s-0123456789abcdef";
  const std::string huge(16 << 10, 'x');
  c.push_back({"Ids", "GetUnknownSession", Code::NOT_FOUND, "session",
               [unknown](Env& e) { return e.GetSession(unknown); }});
  c.push_back({"Ids", "GetEmptySessionId", Code::INVALID_ARGUMENT, "session_id",
               [](Env& e) { return e.GetSession(""); }});
  c.push_back({"Ids", "GetHugeSessionId", Code::NOT_FOUND, "session",
               [huge](Env& e) { return e.GetSession(huge); }});
  c.push_back({"Ids", "GetPathSessionId", Code::NOT_FOUND, "session",
               [](Env& e) { return e.GetSession("../../../etc/passwd"); }});
  c.push_back({"Ids", "GetSessionIdWithNul", Code::NOT_FOUND, "session",
               [](Env& e) { return e.GetSession(std::string("r0-s-\0\x1b[2J", 10)); }});
  c.push_back({"Ids", "CancelUnknownSession", Code::NOT_FOUND, "session",
               [unknown](Env& e) { return e.CancelSession(unknown); }});
  c.push_back({"Ids", "DeleteUnknownSession", Code::NOT_FOUND, "session",
               [unknown](Env& e) { return e.DeleteSession(unknown); }});
  c.push_back({"Ids", "EvolveUnknownSession", Code::NOT_FOUND, "session",
               [unknown](Env& e) { return e.Evolve(unknown); }});
  c.push_back({"Ids", "WatchUnknownSession", Code::NOT_FOUND, "session",
               [unknown](Env& e) { return e.Watch(unknown); }});
  c.push_back({"Ids", "ResultOfUnknownSession", Code::NOT_FOUND, "session",
               [unknown](Env& e) { return e.Result(unknown); }});
  c.push_back({"Ids", "EvolveEmptySessionId", Code::INVALID_ARGUMENT, "session_id",
               [](Env& e) { return e.Evolve(""); }});
  c.push_back({"Ids", "DeleteEmptyVolumeId", Code::INVALID_ARGUMENT, "volume_id",
               [](Env& e) { return e.DeleteVolume(""); }});
  c.push_back({"Ids", "DeleteUnknownVolume", Code::NOT_FOUND, "volume",
               [](Env& e) { return e.DeleteVolume("r0-v-0123456789abcdef"); }});
  c.push_back({"Ids", "DeleteHugeVolumeId", Code::NOT_FOUND, "volume",
               [huge](Env& e) { return e.DeleteVolume(huge); }});
  c.push_back({"Ids", "DeletePathVolumeId", Code::NOT_FOUND, "volume",
               [](Env& e) { return e.DeleteVolume("../sessions"); }});
  return c;
}

std::vector<Case> LifecycleCases() {
  std::vector<Case> c;
  auto with_session = [](Env& e) { e.session = e.NewSession(); };
  c.push_back({"Lifecycle",
               "DeleteVolumeInUse",
               Code::FAILED_PRECONDITION,
               "volume",
               [](Env& e) { return e.DeleteVolume(e.volume); },
               {},
               with_session});
  c.push_back({"Lifecycle",
               "EvolveDeletedSession",
               Code::NOT_FOUND,
               "session",
               [](Env& e) {
                 const grpc::Status d = e.DeleteSession(e.session);
                 if (!d.ok()) return d;
                 return e.Evolve(e.session);
               },
               {},
               with_session});
  c.push_back({"Lifecycle",
               "DeleteSessionTwice",
               Code::NOT_FOUND,
               "session",
               [](Env& e) {
                 const grpc::Status d = e.DeleteSession(e.session);
                 if (!d.ok()) return d;
                 return e.DeleteSession(e.session);
               },
               {},
               with_session});
  // Cancelling a session that has finished changes nothing: OK, and it stays FINISHED.
  c.push_back({"Lifecycle",
               "CancelAFinishedSessionKeepsItFinished",
               Code::OK,
               "",
               [](Env& e) {
                 const grpc::Status ev = e.Evolve(e.session);
                 if (!ev.ok()) return ev;
                 e.WaitEnded(e.session);
                 auto ctx = e.Ctx();
                 ddm::v1::CancelSessionRequest req;
                 req.set_session_id(e.session);
                 ddm::v1::Session s;
                 const grpc::Status st = e.stub().CancelSession(ctx.get(), req, &s);
                 if (st.ok() && s.state() != ddm::v1::SESSION_STATE_FINISHED) {
                   return grpc::Status(Code::INTERNAL, "the finished session became " +
                                                           ddm::v1::SessionState_Name(s.state()));
                 }
                 return st;
               },
               {},
               with_session});
  // A finished session still pins its volume (its result is read against it).
  c.push_back({"Lifecycle",
               "DeleteVolumeOfAFinishedSession",
               Code::FAILED_PRECONDITION,
               "volume",
               [](Env& e) {
                 const grpc::Status ev = e.Evolve(e.session);
                 if (!ev.ok()) return ev;
                 e.WaitEnded(e.session);
                 return e.DeleteVolume(e.volume);
               },
               {},
               with_session});
  // Deleting the session unpins it.
  c.push_back({"Lifecycle",
               "DeleteSessionThenItsVolume",
               Code::OK,
               "",
               [](Env& e) {
                 const grpc::Status d = e.DeleteSession(e.session);
                 if (!d.ok()) return d;
                 return e.DeleteVolume(e.volume);
               },
               {},
               with_session});
  c.push_back({"Lifecycle", "CreateOnADeletedVolume", Code::NOT_FOUND, "volume_id", [](Env& e) {
                 const std::string v = e.UploadPhantom();
                 const grpc::Status d = e.DeleteVolume(v);
                 if (!d.ok()) return d;
                 return e.Create(SeedRequest(v, 8, 8, 8, 3));
               }});
  return c;
}

std::vector<Case> TenantCases() {
  auto tokens = [](ServerOptions& o) {
    const std::string path = o.manager.data_dir + ".tokens";
    std::ofstream(path) << kTokenA << " alice Alice\n" << kTokenB << " bob Bob\n";
    o.tokens_file = path;
  };
  auto a_has_both = [](Env& e) { e.session = e.NewSession(0); };
  std::vector<Case> c;
  auto tenant = [&](const std::string& name, Code code, const std::string& names,
                    std::function<grpc::Status(Env&)> attack) {
    c.push_back({"Tenants", name, code, names, std::move(attack), tokens, a_has_both});
  };
  tenant("NoToken", Code::UNAUTHENTICATED, "authorization",
         [](Env& e) { return e.GetSession(e.session, 2); });
  tenant("WrongToken", Code::UNAUTHENTICATED, "token", [](Env& e) {
    auto ctx = std::make_unique<grpc::ClientContext>();
    ctx->AddMetadata("authorization", "Bearer not-a-token-of-anyone-123");
    ddm::v1::ListSessionsRequest l;
    ddm::v1::ListSessionsResponse r;
    return e.stub().ListSessions(ctx.get(), l, &r);
  });
  tenant("BGetsAsSession", Code::NOT_FOUND, "session",
         [](Env& e) { return e.GetSession(e.session, 1); });
  tenant("BEvolvesAsSession", Code::NOT_FOUND, "session",
         [](Env& e) { return e.Evolve(e.session, 1); });
  tenant("BWatchesAsSession", Code::NOT_FOUND, "session",
         [](Env& e) { return e.Watch(e.session, 1); });
  tenant("BCancelsAsSession", Code::NOT_FOUND, "session",
         [](Env& e) { return e.CancelSession(e.session, 1); });
  tenant("BDeletesAsSession", Code::NOT_FOUND, "session",
         [](Env& e) { return e.DeleteSession(e.session, 1); });
  tenant("BEditsAsSession", Code::NOT_FOUND, "session", [](Env& e) {
    auto ctx = e.Ctx(1);
    ddm::v1::EditSessionRequest req;
    req.set_session_id(e.session);
    req.add_edits()->mutable_pause();
    ddm::v1::EditSessionResponse r;
    return e.stub().EditSession(ctx.get(), req, &r);
  });
  tenant("TooManyEdits", Code::INVALID_ARGUMENT, "at most 256", [](Env& e) {
    auto ctx = e.Ctx(0);
    ddm::v1::EditSessionRequest req;
    req.set_session_id(e.session);
    for (int i = 0; i < 257; ++i) req.add_edits()->mutable_pause();
    ddm::v1::EditSessionResponse r;
    return e.stub().EditSession(ctx.get(), req, &r);
  });
  tenant("EditSeedNotFinite", Code::INVALID_ARGUMENT, "edits[0].add_seed.center", [](Env& e) {
    auto ctx = e.Ctx(0);
    ddm::v1::EditSessionRequest req;
    req.set_session_id(e.session);
    auto* seed = req.add_edits()->mutable_add_seed();
    seed->mutable_center()->set_x(std::nan(""));
    seed->set_radius(2);
    seed->set_label(1);
    ddm::v1::EditSessionResponse r;
    return e.stub().EditSession(ctx.get(), req, &r);
  });
  tenant("BReadsAsResult", Code::NOT_FOUND, "session",
         [](Env& e) { return e.Result(e.session, 1); });
  tenant("BDeletesAsVolume", Code::NOT_FOUND, "volume",
         [](Env& e) { return e.DeleteVolume(e.volume, 1); });
  tenant("BCreatesOnAsVolume", Code::NOT_FOUND, "volume_id",
         [](Env& e) { return e.Create(SeedRequest(e.volume, 8, 8, 8, 3), 1); });
  tenant("BListsNothingOfAs", Code::OK, "", [](Env& e) {
    auto ctx = e.Ctx(1);
    ddm::v1::ListSessionsRequest l;
    ddm::v1::ListSessionsResponse sessions;
    grpc::Status st = e.stub().ListSessions(ctx.get(), l, &sessions);
    if (!st.ok()) return st;
    auto ctx2 = e.Ctx(1);
    ddm::v1::ListVolumesRequest lv;
    ddm::v1::ListVolumesResponse volumes;
    st = e.stub().ListVolumes(ctx2.get(), lv, &volumes);
    if (!st.ok()) return st;
    if (sessions.sessions_size() != 0 || volumes.volumes_size() != 0) {
      return grpc::Status(Code::INTERNAL, "B sees A's data");
    }
    return grpc::Status::OK;
  });
  c.push_back({"Tenants", "SessionQuotaPerOwnerLeavesOthersIn", Code::OK, "",
               [](Env& e) {
                 // A holds its quota (2); A's third is refused naming the quota; B still gets in.
                 const std::string second = e.NewSession(0);
                 const grpc::Status third = e.Create(SeedRequest(e.volume, 8, 8, 8, 3), 0);
                 if (third.error_code() != Code::RESOURCE_EXHAUSTED ||
                     third.error_message().find("max_sessions_per_owner") == std::string::npos) {
                   return grpc::Status(Code::INTERNAL, "A's third: " + third.error_message());
                 }
                 const std::string bv = e.UploadPhantom(16, 1);
                 const grpc::Status b = e.Create(SeedRequest(bv, 8, 8, 8, 3), 1);
                 e.DeleteSession(second);
                 return b;
               },
               [tokens](ServerOptions& o) {
                 tokens(o);
                 o.manager.limits.max_sessions_per_owner = 2;
               },
               a_has_both});
  c.push_back({"Tenants", "StorageQuotaPerOwner", Code::RESOURCE_EXHAUSTED,
               "max_storage_bytes_per_owner",
               [](Env& e) {
                 const volume::Volume v = OtherBytes(SpherePhantom(16).image);
                 const std::string p = Int16Payload(v);
                 return e.Upload(RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, p), p, 1);
               },
               [tokens](ServerOptions& o) {
                 tokens(o);
                 o.manager.limits.max_storage_bytes_per_owner = 12000;  // One 16³ int16 volume.
               },
               [a_has_both](Env& e) {
                 a_has_both(e);
                 e.UploadPhantom(16, 1);  // B's first fits.
               }});
  return c;
}

// Starts `n` calls of `call` at once (each on its own thread and context) and returns the status
// of the first to end, within 30 s; then cancels the others and waits for them.
grpc::Status FirstToEnd(int n, const std::function<grpc::Status(grpc::ClientContext*)>& call) {
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  for (int i = 0; i < n; ++i) contexts.push_back(std::make_unique<grpc::ClientContext>());
  absl::Mutex mu;
  std::optional<grpc::Status> first;
  std::vector<std::thread> threads;
  for (int i = 0; i < n; ++i) {
    threads.emplace_back([&, i] {
      const grpc::Status st = call(contexts[i].get());
      absl::MutexLock lock(&mu);
      if (!first) first = st;
    });
  }
  {
    absl::MutexLock lock(&mu);
    mu.AwaitWithTimeout(absl::Condition(
                            +[](std::optional<grpc::Status>* f) { return f->has_value(); }, &first),
                        absl::Seconds(30));
  }
  for (auto& ctx : contexts) ctx->TryCancel();
  for (auto& t : threads) t.join();
  absl::MutexLock lock(&mu);
  return first.value_or(grpc::Status(Code::DEADLINE_EXCEEDED, "no call ended within 30 s"));
}

std::vector<Case> LimitCases() {
  std::vector<Case> c;
  c.push_back({"Limits", "MaxVolumeBytes", Code::RESOURCE_EXHAUSTED, "max_volume_bytes",
               [](Env& e) {
                 const volume::Volume v = SpherePhantom(96).image;
                 const std::string p = Int16Payload(v);
                 return e.Upload(RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, p), p);
               },
               [](ServerOptions& o) { o.manager.limits.max_volume_bytes = 1 << 20; }});
  c.push_back({"Limits", "MaxVolumeDim", Code::RESOURCE_EXHAUSTED, "max_volume_dim",
               [](Env& e) {
                 const volume::Volume v = SpherePhantom(40).image;
                 const std::string p = Int16Payload(v);
                 return e.Upload(RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, p), p);
               },
               [](ServerOptions& o) { o.manager.limits.max_volume_dim = 32; }});
  c.push_back({"Limits", "MaxVolumeVoxels", Code::RESOURCE_EXHAUSTED, "max_volume_voxels",
               [](Env& e) {
                 const volume::Volume v = SpherePhantom(40).image;
                 const std::string p = Int16Payload(v);
                 return e.Upload(RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, p), p);
               },
               [](ServerOptions& o) { o.manager.limits.max_volume_voxels = 30000; }});
  c.push_back(
      {"Limits", "MaxVolumeVoxelsOfAFile", Code::RESOURCE_EXHAUSTED,
       "voxels exceed the limit of 4000 (the server's max_volume_voxels",
       [](Env& e) { return e.UploadFile(ddm::v1::VOLUME_FORMAT_NIFTI, FileOf(e.dir, ".nii.gz")); },
       [](ServerOptions& o) { o.manager.limits.max_volume_voxels = 4000; }});
  c.push_back({"Limits", "MaxStorageBytes", Code::RESOURCE_EXHAUSTED, "max_storage_bytes",
               [](Env& e) {
                 const volume::Volume v = OtherBytes(SpherePhantom(16).image);
                 const std::string p = Int16Payload(v);
                 return e.Upload(RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, p), p);
               },
               [](ServerOptions& o) { o.manager.limits.max_storage_bytes = 12000; },
               [](Env& e) { e.volume = e.UploadPhantom(); }});
  c.push_back({"Limits", "MaxSessions", Code::RESOURCE_EXHAUSTED, "max_sessions",
               [](Env& e) { return e.Create(SeedRequest(e.volume, 8, 8, 8, 3)); },
               [](ServerOptions& o) { o.manager.limits.max_sessions = 1; },
               [](Env& e) { e.session = e.NewSession(); }});
  c.push_back({"Limits", "MaxIterations", Code::RESOURCE_EXHAUSTED, "max_iterations",
               [](Env& e) {
                 return e.CreateEdited([](Request* r) {
                   r->mutable_parameters()->mutable_convergence()->set_max_iterations(101);
                 });
               },
               [](ServerOptions& o) { o.manager.limits.max_iterations = 100; },
               [](Env& e) { e.volume = e.UploadPhantom(); }});
  c.push_back({"Limits", "MaxVerticesOfTheServer", Code::RESOURCE_EXHAUSTED, "max_vertices",
               [](Env& e) {
                 return e.CreateEdited(
                     [](Request* r) { r->mutable_parameters()->set_edge_length(0.3); });
               },
               [](ServerOptions& o) { o.manager.limits.max_vertices = 500; },
               [](Env& e) { e.volume = e.UploadPhantom(); }});
  // Two calls that hold a slot each (an upload that sent its header only, a stream of a session
  // that does not run) against a cap of one: whichever the server takes second is refused at
  // once, while the other stays open until cancelled. Neither order can flake.
  c.push_back({"Limits", "ConcurrentUploadsPerOwner", Code::RESOURCE_EXHAUSTED,
               "max_uploads_per_owner",
               [](Env& e) {
                 const volume::Volume v = OtherBytes(SpherePhantom(16).image);
                 const std::string p = Int16Payload(v);
                 ddm::v1::UploadVolumeRequest h;
                 *h.mutable_header() = RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, p);
                 return FirstToEnd(2, [&](grpc::ClientContext* ctx) {
                   ddm::v1::Volume out;
                   auto w = e.stub().UploadVolume(ctx, &out);
                   w->Write(h);
                   return w->Finish();
                 });
               },
               [](ServerOptions& o) { o.calls.max_uploads_per_owner = 1; },
               [](Env& e) { e.volume = e.UploadPhantom(); }});
  c.push_back({"Limits", "StreamsPerSession", Code::RESOURCE_EXHAUSTED, "max_streams_per_session",
               [](Env& e) {
                 ddm::v1::WatchSessionRequest w;
                 w.set_session_id(e.session);
                 return FirstToEnd(2, [&](grpc::ClientContext* ctx) {
                   auto reader = e.stub().WatchSession(ctx, w);
                   ddm::v1::Snapshot snapshot;
                   while (reader->Read(&snapshot)) {
                   }
                   return reader->Finish();
                 });
               },
               [](ServerOptions& o) { o.calls.max_streams_per_session = 1; },
               [](Env& e) { e.session = e.NewSession(); }});
  // (The server cancels the call; gRPC's synchronous API cannot attach a reason to that.)
  c.push_back({"Limits", "IdleUploadIsCancelled", Code::CANCELLED, "Cancelled",
               [](Env& e) {
                 const volume::Volume v = SpherePhantom(16).image;
                 const std::string p = Int16Payload(v);
                 auto ctx = e.Ctx();
                 ddm::v1::Volume out;
                 auto w = e.stub().UploadVolume(ctx.get(), &out);
                 ddm::v1::UploadVolumeRequest h;
                 *h.mutable_header() = RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, p);
                 w->Write(h);
                 return w->Finish();  // Sends nothing more: the server's watchdog ends it.
               },
               [](ServerOptions& o) { o.calls.upload_idle_seconds = 1; }});
  return c;
}

std::vector<Case> AllCases() {
  std::vector<Case> all;
  for (auto cases : {UploadCases(), FormatCases(), CreateCases(), ParamCases(), IdCases(),
                     LifecycleCases(), TenantCases(), LimitCases()}) {
    for (Case& c : cases) all.push_back(std::move(c));
  }
  return all;
}

// Every regular file under `dir` (relative paths).
std::set<std::string> FilesUnder(const std::filesystem::path& dir) {
  std::set<std::string> out;
  std::error_code ec;
  for (auto it = std::filesystem::recursive_directory_iterator(dir, ec);
       !ec && it != std::filesystem::recursive_directory_iterator(); it.increment(ec)) {
    if (it->is_regular_file()) out.insert(std::filesystem::relative(it->path(), dir).string());
  }
  return out;
}

// gtest prints a parameter in failure messages and test lists: the case's name, not its bytes.
void PrintTo(const Case& c, std::ostream* os) { *os << c.group << "_" << c.name; }

class HostileBatteryTest : public ::testing::TestWithParam<Case> {
 protected:
  void SetUp() override { dir_ = FreshTestDir("ddm_battery_"); }
  void TearDown() override {
    server_.reset();
    std::filesystem::remove_all(dir_);
  }
  std::filesystem::path dir_;
  std::unique_ptr<DdmServer> server_;
};

TEST_P(HostileBatteryTest, Request) {
  const Case& c = GetParam();
  ServerOptions options;
  options.listen = "127.0.0.1:0";
  options.manager.data_dir = (dir_ / "data").string();
  options.manager.workers = 2;
  options.manager.decoder.binary = DDM_DECODE_BINARY;
  if (c.configure) c.configure(options);
  auto started = DdmServer::Start(options);
  ASSERT_TRUE(started.ok()) << started.status();
  server_ = *std::move(started);
  Env env(server_->port(), !options.tokens_file.empty());
  env.dir = dir_;
  if (c.prepare) c.prepare(env);
  const std::filesystem::path data = dir_ / "data";
  // Sessions checkpoint as they run: compare the listing of volumes and session directories.
  auto listing = [&] {
    std::set<std::string> files;
    for (const std::string& f : FilesUnder(data / "volumes")) files.insert("volumes/" + f);
    std::error_code ec;
    for (const auto& e : std::filesystem::directory_iterator(data / "sessions", ec)) {
      files.insert("sessions/" + e.path().filename().string());
    }
    return files;
  };
  const std::set<std::string> before = listing();

  const grpc::Status st = c.attack(env);

  EXPECT_EQ(st.error_code(), c.code) << st.error_message();
  EXPECT_THAT(st.error_message(), HasSubstr(c.names));
  EXPECT_LT(st.error_message().size(), 600u) << st.error_message();
  for (char ch : st.error_message()) {
    ASSERT_FALSE(static_cast<unsigned char>(ch) < 0x20 && ch != '\n')
        << "control character in " << st.error_message();
  }
  EXPECT_EQ(st.error_message().find("root:x:0:0"), std::string::npos) << "a file was read";
  // Alive: health is SERVING and the server takes an upload.
  {
    auto health = grpc::health::v1::Health::NewStub(grpc::CreateChannel(
        absl::StrCat("127.0.0.1:", server_->port()), grpc::InsecureChannelCredentials()));
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    grpc::health::v1::HealthCheckResponse resp;
    ASSERT_TRUE(health->Check(&ctx, {}, &resp).ok());
    EXPECT_EQ(resp.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  }
  // Nothing left behind: no temp files, no new volume or session (for refused requests). A call
  // the client cancelled (FirstToEnd) may still be unwinding on the server, removing its temp
  // file: a few seconds' grace (CI saw one upload's temp file 24 ms after the cancel).
  const absl::Time grace = absl::Now() + absl::Seconds(10);
  while (!FilesUnder(data / "tmp").empty() && absl::Now() < grace) {
    absl::SleepFor(absl::Milliseconds(20));
  }
  EXPECT_TRUE(FilesUnder(data / "tmp").empty());
  if (c.code != Code::OK) {
    const std::set<std::string> after = listing();
    EXPECT_TRUE(std::includes(before.begin(), before.end(), after.begin(), after.end()))
        << "the request left files behind";
  }
  const volume::Volume v = SpherePhantom(8).image;
  const std::string p = Int16Payload(v);
  const grpc::Status next = env.Upload(RawHeader(v.frame, ddm::v1::PIXEL_TYPE_INT16, p), p);
  EXPECT_TRUE(next.ok()) << "the next upload: " << next.error_message();
}

INSTANTIATE_TEST_SUITE_P(Hostile, HostileBatteryTest, ::testing::ValuesIn(AllCases()),
                         [](const ::testing::TestParamInfo<Case>& info) {
                           return info.param.group + "_" + info.param.name;
                         });

}  // namespace
}  // namespace ddm::server

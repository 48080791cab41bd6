// Writes the seed corpus of `codec_fuzz` (tests/fuzz/README.md): one file per payload, named
// `<topic>-<what>.msgpack`. The valid seeds are encoded by the codec itself, so that they follow
// it when it changes; the forms a tracker may send that `Encode` never writes (revision 1.1's
// `pca`, `rotmats`, `T`) and the malformed seeds are packed by hand with msgpack-c.
//
// Usage: codec_fuzz_corpus OUT_DIR

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <msgpack.hpp>
#include <optional>
#include <string>
#include <vector>

#include "toch/core/hand_model.h"
#include "toch/core/hand_observation.h"
#include "toch/core/hand_set.h"
#include "toch/transports/codec.h"

namespace {

namespace fs = std::filesystem;
using namespace toch;
using namespace toch::transports;

using Packer = msgpack::packer<msgpack::sbuffer>;

std::string Bytes(const msgpack::sbuffer& buffer) { return {buffer.data(), buffer.size()}; }

void PackDoubles(Packer& pk, const std::vector<double>& values) {
  pk.pack_array(static_cast<std::uint32_t>(values.size()));
  for (double v : values) pk.pack_double(v);
}

FrameMsg ParamsFrame() {
  FrameMsg m;
  m.stream = "cam0/right";
  m.seq = 1042;
  m.t_ns = 1'700'000'000'123'456'789;
  for (std::size_t i = 0; i < m.hand.pose.size(); ++i) m.hand.pose[i] = 0.01 * double(i % 7);
  m.hand.betas[0] = 0.3;
  m.hand.trans = {0.14, -0.03, 0.61};
  m.object.id = "ycb/006_mustard_bottle";
  m.object.q_wxyz = {0.5, 0.5, 0.5, 0.5};
  m.object.t = {0.04, 0.0, 0.65};
  return m;
}

FrameMsg KeypointFrame(KeypointOrder order) {
  FrameMsg m = ParamsFrame();
  m.hand = {};
  m.hand.side = Side::kLeft;
  HandObservation seen;
  seen.kind = HandObservation::Kind::kKeypoints;
  seen.order = order;
  for (int k = 0; k < kNumKeypoints; ++k) {
    seen.keypoints.row(k) << 0.01 * k, 0.02 - 0.001 * k, 0.6;
  }
  seen.confidence[20] = 0.0;  // a keypoint left out
  seen.confidence[3] = 0.5;
  m.observation = seen;
  return m;
}

FrameMsg VertexFrame() {
  FrameMsg m = ParamsFrame();
  m.hand = {};
  m.hand.betas[1] = -0.1;
  HandObservation seen;
  seen.kind = HandObservation::Kind::kVertices;
  seen.vertices = HandModel::Default().Pose(HandParams{}).vertices;
  seen.shape_given = true;
  m.observation = seen;
  m.return_vertices = true;
  return m;
}

ObjectMsg Tetrahedron() {
  ObjectMsg m;
  m.id = "box";
  m.mesh.vertices.resize(4, 3);
  m.mesh.vertices << 0, 0, 0, 0.05f, 0, 0, 0, 0.05f, 0, 0, 0, 0.05f;
  m.mesh.faces.resize(4, 3);
  m.mesh.faces << 0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3;
  return m;
}

RefinedMsg Refined() {
  RefinedMsg m;
  m.stream = "cam0/right";
  m.seq = 7;
  m.t_ns = 233'333'331;
  m.hand = ParamsFrame().hand;
  Keypoints keypoints = Keypoints::Zero();
  keypoints(4, 2) = 0.1;
  m.keypoints = keypoints;
  m.keypoint_order = KeypointOrder::kMediapipe;
  m.contact.num_points = 12;
  m.contact.in_contact = true;
  m.contact.fingers = {true, true, false, false, false};
  m.status = RefineStatus::kDegraded;
  m.reason = "budget_exhausted";
  m.latency = {100, 400, 2'000, 3'000, 4'000, 9'900};
  return m;
}

StatsMsg Stats() {
  StatsMsg m;
  m.t_ns = 5'000'000'000;
  m.window_ns = 1'000'000'000;
  m.received = 31;
  m.published = 29;
  m.rejected = {{"malformed", 1}, {"bad_quaternion", 1}};
  m.dropped = {{"superseded", 2}};
  m.streams = {{"active", 3}, {"opened", 1}};
  m.socket = {{"received", 31}, {"malformed", 0}, {"other_topic", 0}, {"not_ours", 0}};
  m.latency.queue = {100, 200, 300, 400};
  m.latency.total = {1'000, 2'000, 3'000, 4'000};
  return m;
}

ReadyMsg Ready() {
  ReadyMsg m;
  m.t_ns = 5'000'000'000;
  m.instance = 0x0123456789abcdefull;
  m.workers = 2;
  m.queue_policy = "latest";
  m.shard_index = 1;
  m.shard_count = 2;
  return m;
}

/// A revision 1.1 frame: PCA coefficients in MANO's mean space, the wrist at `trans`, the object
/// as a row-major 4x4 matrix (docs/PROTOCOL.md's second example).
std::string PcaMatrixFrame() {
  msgpack::sbuffer buffer;
  Packer pk(buffer);
  pk.pack_map(6);
  pk.pack("v");
  pk.pack(1);
  pk.pack("stream");
  pk.pack("cam0/right");
  pk.pack("seq");
  pk.pack(1042);
  pk.pack("t_ns");
  pk.pack(std::int64_t{1'700'000'000'123'456'789});
  pk.pack("hand");
  pk.pack_map(7);
  pk.pack("side");
  pk.pack("right");
  pk.pack("pca");
  PackDoubles(pk, {0.8, -0.2, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0});
  pk.pack("global_orient");
  PackDoubles(pk, {0.12, -1.57, 0.03});
  pk.pack("pose_space");
  pk.pack("mean");
  pk.pack("betas");
  PackDoubles(pk, {0.3, -0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0});
  pk.pack("trans");
  PackDoubles(pk, {0.14, -0.03, 0.61});
  pk.pack("trans_origin");
  pk.pack("wrist");
  pk.pack("obj");
  pk.pack_map(2);
  pk.pack("id");
  pk.pack("ycb/006_mustard_bottle");
  pk.pack("T");
  PackDoubles(pk, {0, 0, 1, 0.04, 0, 1, 0, 0, -1, 0, 0, 0.65, 0, 0, 0, 1});
  return Bytes(buffer);
}

/// A revision 1.1 frame whose hand is 16 rotation matrices, and no object.
std::string RotmatsFrame() {
  msgpack::sbuffer buffer;
  Packer pk(buffer);
  pk.pack_map(5);
  pk.pack("v");
  pk.pack(1);
  pk.pack("stream");
  pk.pack("s");
  pk.pack("seq");
  pk.pack(0);
  pk.pack("t_ns");
  pk.pack(0);
  pk.pack("hand");
  pk.pack_map(4);
  pk.pack("side");
  pk.pack("left");
  pk.pack("rotmats");
  pk.pack_array(16);
  for (int j = 0; j < 16; ++j) PackDoubles(pk, {1, 0, 0, 0, 1, 0, 0, 0, 1});
  pk.pack("betas");
  PackDoubles(pk, std::vector<double>(10, 0.0));
  pk.pack("trans");
  PackDoubles(pk, {0.0, 0.0, 0.5});
  return Bytes(buffer);
}

/// `bytes` with the first occurrence of `from` replaced by `to` (same length).
std::string Replaced(std::string bytes, const std::string& from, const std::string& to) {
  const std::size_t at = bytes.find(from);
  if (at == std::string::npos || from.size() != to.size()) {
    throw std::logic_error("corpus generator: '" + from + "' not found to replace");
  }
  bytes.replace(at, from.size(), to);
  return bytes;
}

/// The float64 `value` as msgpack writes it (0xcb and 8 big-endian bytes).
std::string Float64Bytes(double value) {
  msgpack::sbuffer buffer;
  Packer(buffer).pack_double(value);
  return Bytes(buffer);
}

std::string NotAMap() {
  msgpack::sbuffer buffer;
  Packer pk(buffer);
  pk.pack_array(2);
  pk.pack(1);
  pk.pack("frame");
  return Bytes(buffer);
}

std::string DuplicateKey() {
  msgpack::sbuffer buffer;
  Packer pk(buffer);
  pk.pack_map(3);
  pk.pack("v");
  pk.pack(1);
  pk.pack("stream");
  pk.pack("s");
  pk.pack("stream");
  pk.pack("t");
  return Bytes(buffer);
}

std::string DeeplyNested() {
  msgpack::sbuffer buffer;
  Packer pk(buffer);
  pk.pack_map(2);
  pk.pack("v");
  pk.pack(1);
  pk.pack("x");
  for (int i = 0; i < 12; ++i) pk.pack_array(1);
  pk.pack(0);
  return Bytes(buffer);
}

/// How the decoder of the seed's topic (its name's first word) takes it: `std::nullopt` when it
/// decodes. Frames are decoded with a MANO-like hand set, as the fuzzer does, so that revision
/// 1.1's mean-space PCA converts.
std::optional<DecodeError> Outcome(const std::string& name, const std::string& bytes) {
  const auto error_of = [](const auto& result) -> std::optional<DecodeError> {
    if (result.ok()) return std::nullopt;
    return result.error();
  };
  const std::string topic = name.substr(name.rfind("malformed-", 0) == 0 ? 10 : 0);
  if (topic.rfind("object", 0) == 0) return error_of(DecodeObject(bytes));
  if (topic.rfind("refined", 0) == 0) return error_of(DecodeRefined(bytes));
  if (topic.rfind("stats", 0) == 0) return error_of(DecodeStats(bytes));
  if (topic.rfind("ready", 0) == 0) return error_of(DecodeReady(bytes));
  HandModelData right = HandModel::Default().data();
  right.hands_mean = Eigen::VectorXd::Constant(45, 0.1);
  right.hands_components = 0.5 * Eigen::MatrixXd::Identity(45, 45);
  const HandSet hands(HandModel(right, "corpus right"), HandModel(Mirrored(right), "corpus left"));
  return error_of(DecodeFrame(bytes, hands));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: codec_fuzz_corpus OUT_DIR (tests/fuzz/corpus)\n";
    return 2;
  }
  const fs::path out = argv[1];
  fs::create_directories(out);

  const std::string params = Encode(ParamsFrame());
  const std::string object = Encode(Tetrahedron());
  ObjectMsg bad_face = Tetrahedron();
  bad_face.mesh.faces(3, 2) = 4;  // one past the vertices
  FrameMsg no_object = ParamsFrame();
  no_object.object = {};
  no_object.hand.side = Side::kLeft;

  const std::vector<std::pair<std::string, std::string>> seeds = {
      {"frame-params", params},
      {"frame-params-no-object", Encode(no_object)},
      {"frame-keypoints-mano", Encode(KeypointFrame(KeypointOrder::kMano))},
      {"frame-keypoints-mediapipe", Encode(KeypointFrame(KeypointOrder::kMediapipe))},
      {"frame-vertices", Encode(VertexFrame())},
      {"frame-pca-matrix", PcaMatrixFrame()},
      {"frame-rotmats", RotmatsFrame()},
      {"object-tetrahedron", object},
      {"refined-keypoints", Encode(Refined())},
      {"stats", Encode(Stats())},
      {"ready", Encode(Ready())},
      // Malformed: each should be rejected with the reason its name gives.
      {"malformed-frame-cut", params.substr(0, params.size() / 2)},
      {"malformed-frame-trailing-byte", params + '\xc0'},
      {"malformed-frame-bad-version", Replaced(params, "\xa1v\x01", "\xa1v\x02")},
      {"malformed-frame-duplicate-key", DuplicateKey()},
      {"malformed-frame-nan", Replaced(params, Float64Bytes(0.61),
                                       Float64Bytes(std::numeric_limits<double>::quiet_NaN()))},
      {"malformed-frame-not-a-map", NotAMap()},
      {"malformed-nested-too-deep", DeeplyNested()},
      {"malformed-object-face-index", Encode(bad_face)},
      {"malformed-object-cut", object.substr(0, object.size() - 5)},
  };
  int wrong = 0;
  for (const auto& [name, bytes] : seeds) {
    // Each seed is what its name says: a valid one decodes, a malformed one is rejected.
    const std::optional<DecodeError> error = Outcome(name, bytes);
    const bool malformed = name.rfind("malformed-", 0) == 0;
    std::printf("%-40s %s\n", name.c_str(),
                error ? std::string(DecodeReasonName(error->reason)).c_str() : "ok");
    if (malformed != error.has_value()) ++wrong;
    const fs::path path = out / (name + ".msgpack");
    std::ofstream file(path, std::ios::binary);
    file.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!file) {
      std::cerr << path.string() << ": cannot write the seed\n";
      return 1;
    }
  }
  std::printf("codec_fuzz_corpus: %zu seeds into %s\n", seeds.size(), out.string().c_str());
  if (wrong > 0) {
    std::cerr << "codec_fuzz_corpus: " << wrong
              << " seeds decode otherwise than their names say; fix the generator\n";
    return 1;
  }
  return 0;
}

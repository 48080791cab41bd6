#include "toch/transports/codec.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <msgpack.hpp>
#include <vector>

#include "toch/core/mano_forms.h"

namespace toch::transports {
namespace {

// The parser's own limits, applied before any of v1's rules. Each is also capped by the payload
// size (a container element takes at least one byte), so that no allocation outgrows the input.
constexpr std::size_t kMaxParsedArray = 3 * kMaxObjectFaces;
constexpr std::size_t kMaxParsedMapPairs = 1024;

// Keys of wire v1.
constexpr std::string_view kKeyVersion = "v";
constexpr std::string_view kKeyStream = "stream";
constexpr std::string_view kKeySeq = "seq";
constexpr std::string_view kKeyTime = "t_ns";
constexpr std::string_view kKeyHand = "hand";
constexpr std::string_view kKeySide = "side";
constexpr std::string_view kKeyPose = "pose";
constexpr std::string_view kKeyBetas = "betas";
constexpr std::string_view kKeyTrans = "trans";
constexpr std::string_view kKeyObject = "obj";
constexpr std::string_view kKeyId = "id";
constexpr std::string_view kKeyQuaternion = "q_wxyz";
constexpr std::string_view kKeyTranslation = "t";
constexpr std::string_view kKeyContact = "contact";
constexpr std::string_view kKeyNumPoints = "n";
constexpr std::string_view kKeyInContact = "any";
constexpr std::string_view kKeyFingers = "fingers";
constexpr std::string_view kKeyStatus = "status";
constexpr std::string_view kKeyLatency = "lat_ns";
constexpr std::string_view kKeyWindow = "window_ns";
constexpr std::string_view kKeyReceived = "received";
constexpr std::string_view kKeyPublished = "published";
constexpr std::string_view kKeyRejected = "rejected";
constexpr std::string_view kKeyVertices = "verts";
constexpr std::string_view kKeyFaces = "faces";
// Keys of revision 1.1.
constexpr std::string_view kKeyPoseSpace = "pose_space";
constexpr std::string_view kKeyPca = "pca";
constexpr std::string_view kKeyGlobalOrient = "global_orient";
constexpr std::string_view kKeyRotmats = "rotmats";
constexpr std::string_view kKeyTransOrigin = "trans_origin";
constexpr std::string_view kKeyMatrix = "T";
// Keys of revision 1.2.
constexpr std::string_view kKeyKeypoints = "keypoints";
constexpr std::string_view kKeyKeypointOrder = "keypoint_order";
constexpr std::string_view kKeyConfidence = "confidence";
constexpr std::string_view kKeyHandVertices = "vertices";
constexpr std::string_view kKeyReturnVertices = "return_vertices";
// Keys of revision 1.3.
constexpr std::string_view kKeyReason = "reason";
constexpr std::string_view kKeyQueue = "queue";
constexpr std::string_view kKeyDropped = "dropped";
constexpr std::string_view kKeyStreams = "streams";
constexpr std::string_view kKeySocket = "socket";
constexpr std::string_view kKeyInstance = "instance";
constexpr std::string_view kKeyWorkers = "workers";
constexpr std::string_view kKeyQueuePolicy = "queue_policy";
constexpr std::string_view kKeyShard = "shard";

// Stage keys of `lat_ns`, in the order of `StageLatenciesNs`.
constexpr std::string_view kKeyDecode = "decode";
constexpr std::string_view kKeyField = "field";
constexpr std::string_view kKeyNetwork = "net";
constexpr std::string_view kKeyFit = "fit";
constexpr std::string_view kKeyTotal = "total";

// Percentile keys of a stage in `stats`.
constexpr std::string_view kKeyP50 = "p50";
constexpr std::string_view kKeyP90 = "p90";
constexpr std::string_view kKeyP99 = "p99";
constexpr std::string_view kKeyMax = "max";

std::string Join(std::string_view path, std::string_view key) {
  std::string joined(path);
  if (!joined.empty()) joined += '.';
  joined += key;
  return joined;
}

std::string Index(std::string_view path, std::size_t i) {
  return std::string(path) + "[" + std::to_string(i) + "]";
}

// A float as in error messages: nine significant digits, "nan", "inf".
std::string Number(double value) {
  std::array<char, 32> text{};
  std::snprintf(text.data(), text.size(), "%.9g", value);
  return text.data();
}

std::string Quoted(std::string_view text) { return "'" + std::string(text) + "'"; }

// Keeps the first error met while reading or validating a message. Every check returns `false`
// once it has failed, so that checks chain with `&&` and stop at the first failure.
class Errors {
 public:
  bool Fail(DecodeReason reason, std::string field, const std::string& rule) {
    if (!error_) {
      const std::string where = field.empty() ? "payload" : field;
      error_ = DecodeError{reason, std::move(field),
                           where + " " + rule + " (" + std::string(DecodeReasonName(reason)) + ")"};
    }
    return false;
  }
  const std::optional<DecodeError>& error() const { return error_; }

 private:
  std::optional<DecodeError> error_;
};

// ---------------------------------------------------------------------------------------------
// Semantic rules, shared by `Validate` and the decoders.

bool CheckId(Errors& errors, const std::string& field, std::string_view id) {
  if (id.empty())
    return errors.Fail(DecodeReason::kEmptyId, field, "is empty; give a non-empty id");
  if (id.size() > kMaxIdBytes) {
    return errors.Fail(
        DecodeReason::kOversize, field,
        "has " + std::to_string(id.size()) + " bytes; the limit is " + std::to_string(kMaxIdBytes));
  }
  return true;
}

template <typename T, std::size_t N>
bool CheckFinite(Errors& errors, const std::string& field, const std::array<T, N>& values) {
  for (std::size_t i = 0; i < N; ++i) {
    if (!std::isfinite(values[i])) {
      return errors.Fail(DecodeReason::kNonFinite, Index(field, i),
                         "= " + Number(values[i]) + "; every float must be finite");
    }
  }
  return true;
}

template <typename T, std::size_t N>
bool CheckWithin(Errors& errors, const std::string& field, const std::array<T, N>& values,
                 double limit, const char* unit, const char* hint) {
  for (std::size_t i = 0; i < N; ++i) {
    if (!(std::abs(values[i]) <= limit)) {
      return errors.Fail(
          DecodeReason::kOutOfRange, Index(field, i),
          "= " + Number(values[i]) + unit + "; the limit is ±" + Number(limit) + unit + hint);
    }
  }
  return true;
}

bool CheckHand(Errors& errors, const std::string& field, const HandParams& hand) {
  const std::string pose = Join(field, kKeyPose), betas = Join(field, kKeyBetas),
                    trans = Join(field, kKeyTrans);
  return CheckFinite(errors, pose, hand.pose) && CheckFinite(errors, betas, hand.betas) &&
         CheckFinite(errors, trans, hand.trans) &&
         CheckWithin(errors, pose, hand.pose, kMaxPoseRad, " rad", "") &&
         CheckWithin(errors, betas, hand.betas, kMaxBeta, "", "") &&
         CheckWithin(errors, trans, hand.trans, kMaxTranslationM, " m",
                     " (positions are in metres)");
}

// The row of MANO's order that wire row `i` of keypoints listed in `order` holds.
int ManoRow(KeypointOrder order, int i) {
  return order == KeypointOrder::kMano ? i : kManoOfMediapipe[static_cast<std::size_t>(i)];
}

// Keypoints (MANO's order internally) named by their wire rows in `order`: finite, within range.
bool CheckKeypoints(Errors& errors, const std::string& field, const Keypoints& keypoints,
                    KeypointOrder order) {
  for (int i = 0; i < kNumKeypoints; ++i) {
    const std::array<double, 3> row = {keypoints(ManoRow(order, i), 0),
                                       keypoints(ManoRow(order, i), 1),
                                       keypoints(ManoRow(order, i), 2)};
    const std::string row_field = Index(field, static_cast<std::size_t>(i));
    if (!CheckFinite(errors, row_field, row) ||
        !CheckWithin(errors, row_field, row, kMaxTranslationM, " m",
                     " (positions are in metres)")) {
      return false;
    }
  }
  return true;
}

bool CheckPoints(Errors& errors, const std::string& field, const Points3f& points) {
  for (Eigen::Index v = 0; v < points.rows(); ++v) {
    const std::array<float, 3> row = {points(v, 0), points(v, 1), points(v, 2)};
    const std::string row_field = Index(field, static_cast<std::size_t>(v));
    if (!CheckFinite(errors, row_field, row) ||
        !CheckWithin(errors, row_field, row, kMaxTranslationM, " m",
                     " (positions are in metres)")) {
      return false;
    }
  }
  return true;
}

// A frame's keypoints or vertices (revision 1.2).
bool CheckObservation(Errors& errors, const std::string& field, const HandObservation& seen) {
  if (seen.kind == HandObservation::Kind::kVertices) {
    return CheckPoints(errors, Join(field, kKeyHandVertices), seen.vertices);
  }
  if (!CheckKeypoints(errors, Join(field, kKeyKeypoints), seen.keypoints, seen.order)) {
    return false;
  }
  const std::string confidence = Join(field, kKeyConfidence);
  int observed = 0, palm = 0;
  for (int i = 0; i < kNumKeypoints; ++i) {
    const double c = seen.confidence[static_cast<std::size_t>(ManoRow(seen.order, i))];
    const std::string c_field = Index(confidence, static_cast<std::size_t>(i));
    if (!std::isfinite(c)) {
      return errors.Fail(DecodeReason::kNonFinite, c_field,
                         "= " + Number(c) + "; every float must be finite");
    }
    if (!(c >= 0.0 && c <= 1.0)) {
      return errors.Fail(DecodeReason::kOutOfRange, c_field,
                         "= " + Number(c) + "; a confidence must be in [0, 1]");
    }
  }
  for (int k = 0; k < kNumKeypoints; ++k) {
    if (seen.confidence[static_cast<std::size_t>(k)] <= 0.0) continue;
    ++observed;
    palm += static_cast<int>(std::count(kPalmKeypoints.begin(), kPalmKeypoints.end(), k));
  }
  if (observed < kMinObservedKeypoints || palm < kMinObservedPalmKeypoints) {
    return errors.Fail(DecodeReason::kOutOfRange, confidence,
                       "leaves " + std::to_string(observed) + " keypoints observed, " +
                           std::to_string(palm) +
                           " of them on the palm; placing a hand needs at least " +
                           std::to_string(kMinObservedKeypoints) + " with a confidence above 0, " +
                           std::to_string(kMinObservedPalmKeypoints) +
                           " of them on the palm (the wrist and the five finger bases)");
  }
  return true;
}

double Norm(const std::array<double, 4>& q) {
  return std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
}

bool CheckObjectPose(Errors& errors, const std::string& field, const ObjectPose& pose) {
  const std::string q_field = Join(field, kKeyQuaternion);
  if (!CheckId(errors, Join(field, kKeyId), pose.id) ||
      !CheckFinite(errors, q_field, pose.q_wxyz) ||
      !CheckFinite(errors, Join(field, kKeyTranslation), pose.t) ||
      !CheckWithin(errors, Join(field, kKeyTranslation), pose.t, kMaxTranslationM, " m",
                   " (positions are in metres)")) {
    return false;
  }
  const double norm = Norm(pose.q_wxyz);
  if (!(std::abs(norm - 1.0) <= kQuaternionNormTolerance)) {
    return errors.Fail(DecodeReason::kBadQuaternion, q_field,
                       "has norm " + Number(norm) + "; it must be within " +
                           Number(kQuaternionNormTolerance) +
                           " of 1 (a unit quaternion in the order w, x, y, z)");
  }
  return true;
}

bool CheckNonNegative(Errors& errors, const std::string& field, std::int64_t value) {
  if (value < 0) {
    return errors.Fail(DecodeReason::kOutOfRange, field,
                       "= " + std::to_string(value) + "; it must be >= 0");
  }
  return true;
}

bool CheckStageLatencies(Errors& errors, const std::string& field, const StageLatenciesNs& lat) {
  return CheckNonNegative(errors, Join(field, kKeyDecode), lat.decode_ns) &&
         CheckNonNegative(errors, Join(field, kKeyQueue), lat.queue_ns) &&
         CheckNonNegative(errors, Join(field, kKeyField), lat.field_ns) &&
         CheckNonNegative(errors, Join(field, kKeyNetwork), lat.network_ns) &&
         CheckNonNegative(errors, Join(field, kKeyFit), lat.fit_ns) &&
         CheckNonNegative(errors, Join(field, kKeyTotal), lat.total_ns);
}

bool CheckPercentiles(Errors& errors, const std::string& field, const LatencyPercentilesNs& p) {
  if (!CheckNonNegative(errors, Join(field, kKeyP50), p.p50_ns)) return false;
  const std::array<std::int64_t, 4> values = {p.p50_ns, p.p90_ns, p.p99_ns, p.max_ns};
  const std::array<std::string_view, 4> keys = {kKeyP50, kKeyP90, kKeyP99, kKeyMax};
  for (std::size_t i = 1; i < values.size(); ++i) {
    if (values[i] < values[i - 1]) {
      return errors.Fail(DecodeReason::kOutOfRange, Join(field, keys[i]),
                         "= " + std::to_string(values[i]) + " is below " +
                             std::string(keys[i - 1]) + " = " + std::to_string(values[i - 1]) +
                             "; percentiles must not decrease");
    }
  }
  return true;
}

bool CheckStagePercentiles(Errors& errors, const std::string& field,
                           const StageLatencyPercentiles& lat) {
  return CheckPercentiles(errors, Join(field, kKeyDecode), lat.decode) &&
         CheckPercentiles(errors, Join(field, kKeyQueue), lat.queue) &&
         CheckPercentiles(errors, Join(field, kKeyField), lat.field) &&
         CheckPercentiles(errors, Join(field, kKeyNetwork), lat.network) &&
         CheckPercentiles(errors, Join(field, kKeyFit), lat.fit) &&
         CheckPercentiles(errors, Join(field, kKeyTotal), lat.total);
}

bool CheckFrame(Errors& errors, const FrameMsg& msg) {
  return CheckId(errors, std::string(kKeyStream), msg.stream) &&
         CheckHand(errors, std::string(kKeyHand), msg.hand) &&
         (!msg.observation || CheckObservation(errors, std::string(kKeyHand), *msg.observation)) &&
         (!msg.has_object() || CheckObjectPose(errors, std::string(kKeyObject), msg.object));
}

bool CheckRefined(Errors& errors, const RefinedMsg& msg) {
  const std::string hand(kKeyHand);
  return CheckId(errors, std::string(kKeyStream), msg.stream) &&
         CheckHand(errors, hand, msg.hand) &&
         (!msg.keypoints ||
          CheckKeypoints(errors, Join(hand, kKeyKeypoints), *msg.keypoints, msg.keypoint_order)) &&
         (!msg.vertices || CheckPoints(errors, Join(hand, kKeyHandVertices), *msg.vertices)) &&
         (msg.reason.empty() || CheckId(errors, std::string(kKeyReason), msg.reason)) &&
         CheckStageLatencies(errors, std::string(kKeyLatency), msg.latency);
}

// A map of counters by name: at most `kMaxRejectReasons` names, each a valid id.
bool CheckCounters(Errors& errors, std::string_view key,
                   const std::map<std::string, std::uint64_t>& counters) {
  if (counters.size() > kMaxRejectReasons) {
    return errors.Fail(DecodeReason::kOversize, std::string(key),
                       "has " + std::to_string(counters.size()) + " names; the limit is " +
                           std::to_string(kMaxRejectReasons));
  }
  for (const auto& [name, count] : counters) {
    if (!CheckId(errors, Join(key, name), name)) return false;
  }
  return true;
}

bool CheckReady(Errors& errors, const ReadyMsg& msg) {
  if (msg.shard_count == 0 || msg.shard_index >= msg.shard_count) {
    return errors.Fail(DecodeReason::kOutOfRange, std::string(kKeyShard),
                       "= [" + std::to_string(msg.shard_index) + ", " +
                           std::to_string(msg.shard_count) + "]; it must be [index, count] with " +
                           "index < count");
  }
  return CheckId(errors, std::string(kKeyQueuePolicy), msg.queue_policy);
}

bool CheckStats(Errors& errors, const StatsMsg& msg) {
  if (msg.window_ns <= 0) {
    return errors.Fail(DecodeReason::kOutOfRange, std::string(kKeyWindow),
                       "= " + std::to_string(msg.window_ns) + "; it must be > 0");
  }
  return CheckCounters(errors, kKeyRejected, msg.rejected) &&
         CheckCounters(errors, kKeyDropped, msg.dropped) &&
         CheckCounters(errors, kKeyStreams, msg.streams) &&
         CheckCounters(errors, kKeySocket, msg.socket) &&
         CheckStagePercentiles(errors, std::string(kKeyLatency), msg.latency);
}

bool CheckObject(Errors& errors, const ObjectMsg& msg) {
  if (!CheckId(errors, std::string(kKeyId), msg.id)) return false;
  const auto num_vertices = static_cast<std::size_t>(msg.mesh.vertices.rows());
  const auto num_faces = static_cast<std::size_t>(msg.mesh.faces.rows());
  const std::string vertices_field(kKeyVertices);
  const std::string faces_field(kKeyFaces);
  if (num_vertices > kMaxObjectVertices) {
    return errors.Fail(DecodeReason::kOversize, vertices_field,
                       "has " + std::to_string(num_vertices) + " vertices; the limit is " +
                           std::to_string(kMaxObjectVertices));
  }
  if (num_faces > kMaxObjectFaces) {
    return errors.Fail(DecodeReason::kOversize, faces_field,
                       "has " + std::to_string(num_faces) + " faces; the limit is " +
                           std::to_string(kMaxObjectFaces));
  }
  if (num_faces == 0) {
    return errors.Fail(DecodeReason::kWrongLength, faces_field,
                       "is empty; a mesh needs at least one triangle");
  }
  const float* vertices = msg.mesh.vertices.data();
  for (std::size_t i = 0; i < 3 * num_vertices; ++i) {
    if (!std::isfinite(vertices[i])) {
      return errors.Fail(DecodeReason::kNonFinite, Index(vertices_field, i),
                         "= " + Number(vertices[i]) + "; every float must be finite");
    }
  }
  const int* faces = msg.mesh.faces.data();
  for (std::size_t i = 0; i < 3 * num_faces; ++i) {
    if (faces[i] < 0 || static_cast<std::size_t>(faces[i]) >= num_vertices) {
      return errors.Fail(DecodeReason::kOutOfRange, Index(faces_field, i),
                         "= " + std::to_string(faces[i]) + "; a vertex index must be in [0, " +
                             std::to_string(num_vertices) + ")");
    }
  }
  return true;
}

// ---------------------------------------------------------------------------------------------
// Encoding.

// Appends msgpack values to a buffer. Floats are always written as float32 or float64: msgpack-c's
// own packer writes integral floats as integers, which would lose -0.0 and the documented types.
class Writer {
 public:
  void Map(std::uint32_t size) { packer_.pack_map(size); }
  void Array(std::uint32_t size) { packer_.pack_array(size); }
  void String(std::string_view text) {
    packer_.pack_str(static_cast<std::uint32_t>(text.size()));
    packer_.pack_str_body(text.data(), static_cast<std::uint32_t>(text.size()));
  }
  void Bool(bool value) {
    if (value) {
      packer_.pack_true();
    } else {
      packer_.pack_false();
    }
  }
  void Int(std::int64_t value) { packer_.pack_int64(value); }
  void Uint(std::uint64_t value) { packer_.pack_uint64(value); }
  void Float64(double value) {
    std::uint64_t bits = 0;
    std::memcpy(&bits, &value, sizeof(bits));
    WriteTagged('\xcb', bits, sizeof(bits));
  }
  void Float32(float value) {
    std::uint32_t bits = 0;
    std::memcpy(&bits, &value, sizeof(bits));
    WriteTagged('\xca', bits, sizeof(bits));
  }

  std::string bytes() const { return std::string(buffer_.data(), buffer_.size()); }

 private:
  // Writes `tag` and then the low `num_bytes` bytes of `bits`, big-endian.
  void WriteTagged(char tag, std::uint64_t bits, std::size_t num_bytes) {
    std::array<char, 9> out{};
    out[0] = tag;
    for (std::size_t i = 0; i < num_bytes; ++i) {
      out[1 + i] = static_cast<char>((bits >> (8 * (num_bytes - 1 - i))) & 0xff);
    }
    buffer_.write(out.data(), 1 + num_bytes);
  }

  msgpack::sbuffer buffer_;
  msgpack::packer<msgpack::sbuffer> packer_{buffer_};
};

template <std::size_t N>
void PackDoubles(Writer& writer, const std::array<double, N>& values) {
  writer.Array(N);
  for (double value : values) writer.Float64(value);
}

// Keypoints in MANO's order, written as rows in `order`.
void PackKeypoints(Writer& writer, const Keypoints& keypoints, KeypointOrder order) {
  const Keypoints rows = FromManoOrder(keypoints, order);
  writer.Array(kNumKeypoints);
  for (int i = 0; i < kNumKeypoints; ++i) {
    writer.Array(3);
    for (int c = 0; c < 3; ++c) writer.Float64(rows(i, c));
  }
}

void PackPoints(Writer& writer, const Points3f& points) {
  writer.Array(static_cast<std::uint32_t>(points.rows()));
  for (Eigen::Index v = 0; v < points.rows(); ++v) {
    writer.Array(3);
    for (int c = 0; c < 3; ++c) writer.Float32(points(v, c));
  }
}

// The hand's parameters, and after them `extra_keys` keys that the caller writes.
void PackHand(Writer& writer, const HandParams& hand, std::uint32_t extra_keys = 0) {
  writer.Map(4 + extra_keys);
  writer.String(kKeySide);
  writer.String(SideName(hand.side));
  writer.String(kKeyPose);
  PackDoubles(writer, hand.pose);
  writer.String(kKeyBetas);
  PackDoubles(writer, hand.betas);
  writer.String(kKeyTrans);
  PackDoubles(writer, hand.trans);
}

// A frame's hand given as keypoints or vertices: the side, the shape when given, the points.
void PackObservedHand(Writer& writer, const HandParams& hand, const HandObservation& seen,
                      bool return_vertices) {
  const bool keypoints = seen.kind == HandObservation::Kind::kKeypoints;
  writer.Map(2 + (seen.shape_given ? 1 : 0) + (keypoints ? 2 : 0) + (return_vertices ? 1 : 0));
  writer.String(kKeySide);
  writer.String(SideName(hand.side));
  if (seen.shape_given) {
    writer.String(kKeyBetas);
    PackDoubles(writer, hand.betas);
  }
  if (!keypoints) {
    writer.String(kKeyHandVertices);
    PackPoints(writer, seen.vertices);
  } else {
    writer.String(kKeyKeypoints);
    PackKeypoints(writer, seen.keypoints, seen.order);
    writer.String(kKeyKeypointOrder);
    writer.String(KeypointOrderName(seen.order));
    writer.String(kKeyConfidence);
    const KeypointValues rows = [&] {
      KeypointValues out{};
      for (int i = 0; i < kNumKeypoints; ++i) {
        out[static_cast<std::size_t>(i)] =
            seen.confidence[static_cast<std::size_t>(ManoRow(seen.order, i))];
      }
      return out;
    }();
    PackDoubles(writer, rows);
  }
  if (return_vertices) {
    writer.String(kKeyReturnVertices);
    writer.Bool(true);
  }
}

void PackHeader(Writer& writer, std::uint32_t num_keys) {
  writer.Map(num_keys + 1);
  writer.String(kKeyVersion);
  writer.Int(kWireVersion);
}

void PackStreamSeqTime(Writer& writer, const std::string& stream, std::uint64_t seq,
                       std::int64_t t_ns) {
  writer.String(kKeyStream);
  writer.String(stream);
  writer.String(kKeySeq);
  writer.Uint(seq);
  writer.String(kKeyTime);
  writer.Int(t_ns);
}

void PackCounters(Writer& writer, std::string_view key,
                  const std::map<std::string, std::uint64_t>& counters) {
  writer.String(key);
  writer.Map(static_cast<std::uint32_t>(counters.size()));
  for (const auto& [name, count] : counters) {
    writer.String(name);
    writer.Uint(count);
  }
}

void PackPercentiles(Writer& writer, const LatencyPercentilesNs& p) {
  writer.Map(4);
  writer.String(kKeyP50);
  writer.Int(p.p50_ns);
  writer.String(kKeyP90);
  writer.Int(p.p90_ns);
  writer.String(kKeyP99);
  writer.Int(p.p99_ns);
  writer.String(kKeyMax);
  writer.Int(p.max_ns);
}

// ---------------------------------------------------------------------------------------------
// Parsing: the msgpack types, lengths and keys of v1. Values are checked afterwards, by `Check*`.

bool ReferenceAll(msgpack::type::object_type, std::size_t, void*) { return true; }

std::optional<DecodeError> Unpack(std::string_view bytes, msgpack::object_handle& handle) {
  const std::size_t size = bytes.size();
  const msgpack::unpack_limit limit(std::min(size, kMaxParsedArray),
                                    std::min(size / 2, kMaxParsedMapPairs), size, size, size,
                                    kMaxNestingDepth);
  std::size_t offset = 0;
  Errors errors;
  try {
    handle = msgpack::unpack(bytes.data(), size, offset, ReferenceAll, nullptr, limit);
  } catch (const msgpack::depth_size_overflow&) {
    errors.Fail(DecodeReason::kMalformed, "",
                "nests containers deeper than " + std::to_string(kMaxNestingDepth));
  } catch (const msgpack::size_overflow& e) {
    errors.Fail(DecodeReason::kOversize, "",
                std::string("declares a container larger than it could hold (") + e.what() + ")");
  } catch (const msgpack::insufficient_bytes&) {
    errors.Fail(DecodeReason::kMalformed, "",
                "is truncated (" + std::to_string(size) + " bytes end inside a msgpack value)");
  } catch (const msgpack::unpack_error& e) {
    errors.Fail(DecodeReason::kMalformed, "", std::string("is not msgpack: ") + e.what());
  }
  if (!errors.error() && offset != size) {
    errors.Fail(DecodeReason::kMalformed, "",
                "has " + std::to_string(size - offset) + " bytes after the end of its map");
  }
  return errors.error();
}

std::string_view TypeName(const msgpack::object& object) {
  switch (object.type) {
    case msgpack::type::NIL:
      return "nil";
    case msgpack::type::BOOLEAN:
      return "bool";
    case msgpack::type::POSITIVE_INTEGER:
    case msgpack::type::NEGATIVE_INTEGER:
      return "integer";
    case msgpack::type::FLOAT32:
    case msgpack::type::FLOAT64:
      return "float";
    case msgpack::type::STR:
      return "string";
    case msgpack::type::BIN:
      return "bin";
    case msgpack::type::ARRAY:
      return "array";
    case msgpack::type::MAP:
      return "map";
    case msgpack::type::EXT:
      return "ext";
  }
  return "unknown";
}

bool WrongType(Errors& errors, const std::string& field, const msgpack::object& object,
               std::string_view expected) {
  return errors.Fail(
      DecodeReason::kWrongType, field,
      "is of type " + std::string(TypeName(object)) + "; expected " + std::string(expected));
}

// A msgpack map whose keys are all distinct strings, with the path that names it in errors.
class MapView {
 public:
  // Fails unless `object` is a map of distinct string keys.
  static bool Open(Errors& errors, std::string path, const msgpack::object& object, MapView& view) {
    if (object.type != msgpack::type::MAP) {
      return WrongType(errors, path, object, "map");
    }
    const msgpack::object_map& map = object.via.map;
    for (std::uint32_t i = 0; i < map.size; ++i) {
      const msgpack::object& key = map.ptr[i].key;
      if (key.type != msgpack::type::STR) {
        return errors.Fail(
            DecodeReason::kWrongType, path,
            "has a key of type " + std::string(TypeName(key)) + "; keys must be strings");
      }
      for (std::uint32_t j = 0; j < i; ++j) {
        if (KeyOf(map.ptr[j]) == KeyOf(map.ptr[i])) {
          return errors.Fail(DecodeReason::kDuplicateKey, Join(path, KeyOf(map.ptr[i])),
                             "appears more than once");
        }
      }
    }
    view.map_ = &map;
    view.path_ = std::move(path);
    return true;
  }

  // The value under `key`, or null.
  const msgpack::object* Find(std::string_view key) const {
    for (std::uint32_t i = 0; i < map_->size; ++i) {
      if (KeyOf(map_->ptr[i]) == key) return &map_->ptr[i].val;
    }
    return nullptr;
  }

  // The value under `key`; fails when it is absent.
  bool Require(Errors& errors, std::string_view key, const msgpack::object*& value) const {
    value = Find(key);
    if (value == nullptr) {
      return errors.Fail(DecodeReason::kMissingKey, Field(key), "is required but absent");
    }
    return true;
  }

  std::string Field(std::string_view key) const { return Join(path_, key); }
  const msgpack::object_map& map() const { return *map_; }

  static std::string_view KeyOf(const msgpack::object_kv& kv) {
    return std::string_view(kv.key.via.str.ptr, kv.key.via.str.size);
  }

 private:
  const msgpack::object_map* map_ = nullptr;
  std::string path_;
};

bool ReadSubMap(Errors& errors, const MapView& parent, std::string_view key, MapView& out) {
  const msgpack::object* value = nullptr;
  return parent.Require(errors, key, value) &&
         MapView::Open(errors, parent.Field(key), *value, out);
}

bool ReadString(Errors& errors, const MapView& map, std::string_view key, std::string& out) {
  const msgpack::object* value = nullptr;
  if (!map.Require(errors, key, value)) return false;
  if (value->type != msgpack::type::STR) return WrongType(errors, map.Field(key), *value, "string");
  out.assign(value->via.str.ptr, value->via.str.size);
  return true;
}

bool ReadBool(Errors& errors, const std::string& field, const msgpack::object& value, bool& out) {
  if (value.type != msgpack::type::BOOLEAN) return WrongType(errors, field, value, "bool");
  out = value.via.boolean;
  return true;
}

// Reads any msgpack integer into [min, max].
bool ReadInteger(Errors& errors, const std::string& field, const msgpack::object& value,
                 std::int64_t min, std::uint64_t max, std::int64_t& out_signed,
                 std::uint64_t& out_unsigned) {
  if (value.type == msgpack::type::POSITIVE_INTEGER) {
    if (value.via.u64 > max) {
      return errors.Fail(
          DecodeReason::kOutOfRange, field,
          "= " + std::to_string(value.via.u64) + "; the largest allowed is " + std::to_string(max));
    }
    out_unsigned = value.via.u64;
    out_signed = static_cast<std::int64_t>(value.via.u64);
    return true;
  }
  if (value.type == msgpack::type::NEGATIVE_INTEGER) {
    if (value.via.i64 < min) {
      return errors.Fail(DecodeReason::kOutOfRange, field,
                         "= " + std::to_string(value.via.i64) + "; the smallest allowed is " +
                             std::to_string(min));
    }
    out_signed = value.via.i64;
    out_unsigned = 0;
    return true;
  }
  return WrongType(errors, field, value, "integer");
}

bool ReadUint64(Errors& errors, const MapView& map, std::string_view key, std::uint64_t& out) {
  const msgpack::object* value = nullptr;
  std::int64_t ignored = 0;
  return map.Require(errors, key, value) &&
         ReadInteger(errors, map.Field(key), *value, 0, std::numeric_limits<std::uint64_t>::max(),
                     ignored, out);
}

bool ReadUint32(Errors& errors, const MapView& map, std::string_view key, std::uint32_t& out) {
  std::uint64_t wide = 0;
  const msgpack::object* value = nullptr;
  std::int64_t ignored = 0;
  if (!map.Require(errors, key, value) ||
      !ReadInteger(errors, map.Field(key), *value, 0, std::numeric_limits<std::uint32_t>::max(),
                   ignored, wide)) {
    return false;
  }
  out = static_cast<std::uint32_t>(wide);
  return true;
}

bool ReadInt64(Errors& errors, const std::string& field, const msgpack::object& value,
               std::int64_t& out) {
  std::uint64_t ignored = 0;
  return ReadInteger(errors, field, value, std::numeric_limits<std::int64_t>::min(),
                     static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()), out,
                     ignored);
}

bool ReadInt64(Errors& errors, const MapView& map, std::string_view key, std::int64_t& out) {
  const msgpack::object* value = nullptr;
  return map.Require(errors, key, value) && ReadInt64(errors, map.Field(key), *value, out);
}

// Reads a number as a double; integers are accepted, so that `0` may stand for `0.0`.
bool ReadDouble(Errors& errors, const std::string& field, const msgpack::object& value,
                double& out) {
  switch (value.type) {
    case msgpack::type::FLOAT32:
    case msgpack::type::FLOAT64:
      out = value.via.f64;
      return true;
    case msgpack::type::POSITIVE_INTEGER:
      out = static_cast<double>(value.via.u64);
      return true;
    case msgpack::type::NEGATIVE_INTEGER:
      out = static_cast<double>(value.via.i64);
      return true;
    default:
      return WrongType(errors, field, value, "number");
  }
}

// The array under `key`, which must hold exactly `length` elements.
bool ReadArray(Errors& errors, const MapView& map, std::string_view key, std::size_t length,
               const msgpack::object_array*& out) {
  const msgpack::object* value = nullptr;
  if (!map.Require(errors, key, value)) return false;
  if (value->type != msgpack::type::ARRAY)
    return WrongType(errors, map.Field(key), *value, "array");
  if (value->via.array.size != length) {
    return errors.Fail(DecodeReason::kWrongLength, map.Field(key),
                       "has " + std::to_string(value->via.array.size) + " elements; expected " +
                           std::to_string(length));
  }
  out = &value->via.array;
  return true;
}

template <std::size_t N>
bool ReadDoubles(Errors& errors, const MapView& map, std::string_view key,
                 std::array<double, N>& out) {
  const msgpack::object_array* array = nullptr;
  if (!ReadArray(errors, map, key, N, array)) return false;
  for (std::size_t i = 0; i < N; ++i) {
    if (!ReadDouble(errors, Index(map.Field(key), i), array->ptr[i], out[i])) return false;
  }
  return true;
}

bool ReadVersion(Errors& errors, const MapView& root) {
  const msgpack::object* value = nullptr;
  if (!root.Require(errors, kKeyVersion, value)) return false;
  const bool is_integer = value->type == msgpack::type::POSITIVE_INTEGER ||
                          value->type == msgpack::type::NEGATIVE_INTEGER;
  if (!is_integer) return WrongType(errors, root.Field(kKeyVersion), *value, "integer");
  const bool is_v1 =
      value->type == msgpack::type::POSITIVE_INTEGER && value->via.u64 == kWireVersion;
  if (!is_v1) {
    const std::string got = value->type == msgpack::type::POSITIVE_INTEGER
                                ? std::to_string(value->via.u64)
                                : std::to_string(value->via.i64);
    return errors.Fail(DecodeReason::kBadVersion, root.Field(kKeyVersion),
                       "= " + got + "; this decoder reads version " + std::to_string(kWireVersion));
  }
  return true;
}

// The hand's map at `key` and its `side`, the first keys of every form of the hand.
bool ReadHandMapAndSide(Errors& errors, const MapView& parent, std::string_view key, MapView& map,
                        HandParams& hand) {
  std::string side;
  if (!ReadSubMap(errors, parent, key, map) || !ReadString(errors, map, kKeySide, side)) {
    return false;
  }
  const std::optional<Side> parsed = ParseSide(side);
  if (!parsed) {
    return errors.Fail(DecodeReason::kBadEnum, map.Field(kKeySide),
                       "= " + Quoted(side) + "; expected 'right' or 'left'");
  }
  hand.side = *parsed;
  return true;
}

// An optional string key with the allowed `names`; `index` is the position of the value found,
// and stays as it is when the key is absent.
bool ReadOptionalEnum(Errors& errors, const MapView& map, std::string_view key,
                      const std::vector<std::string_view>& names, std::size_t& index) {
  if (map.Find(key) == nullptr) return true;
  std::string value;
  if (!ReadString(errors, map, key, value)) return false;
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (value == names[i]) {
      index = i;
      return true;
    }
  }
  std::string expected;
  for (std::size_t i = 0; i < names.size(); ++i) {
    expected += (i == 0 ? "" : i + 1 == names.size() ? " or " : ", ") + Quoted(names[i]);
  }
  return errors.Fail(DecodeReason::kBadEnum, map.Field(key),
                     "= " + Quoted(value) + "; expected " + expected);
}

// Finite floats, checked as soon as read where a conversion follows.
bool CheckFiniteValues(Errors& errors, const std::string& field, const double* values,
                       std::size_t n) {
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(values[i])) {
      return errors.Fail(DecodeReason::kNonFinite, Index(field, i),
                         "= " + Number(values[i]) + "; every float must be finite");
    }
  }
  return true;
}

// The largest entry of |RᵀR − I| of a row-major 3x3 block whose rows start `stride` apart.
double OrthonormalityError(const double* m, std::size_t stride, double* determinant) {
  Eigen::Matrix3d R;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) R(i, j) = m[i * stride + j];
  }
  *determinant = R.determinant();
  return (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
}

// `rotmats`: 16 arrays of 9 floats, each a rotation, row-major.
bool ReadRotmats(Errors& errors, const MapView& map,
                 std::array<double, kNumRotationValues>& rotmats) {
  const msgpack::object_array* rows = nullptr;
  if (!ReadArray(errors, map, kKeyRotmats, kNumJoints, rows)) return false;
  const std::string field = map.Field(kKeyRotmats);
  for (int k = 0; k < kNumJoints; ++k) {
    const std::string row_field = Index(field, static_cast<std::size_t>(k));
    const msgpack::object& row = rows->ptr[k];
    if (row.type != msgpack::type::ARRAY) return WrongType(errors, row_field, row, "array");
    if (row.via.array.size != 9) {
      return errors.Fail(DecodeReason::kWrongLength, row_field,
                         "has " + std::to_string(row.via.array.size) +
                             " elements; expected 9 (a row-major 3x3 rotation)");
    }
    double* R = rotmats.data() + 9 * k;
    for (std::size_t i = 0; i < 9; ++i) {
      if (!ReadDouble(errors, Index(row_field, i), row.via.array.ptr[i], R[i])) return false;
    }
    if (!CheckFiniteValues(errors, row_field, R, 9)) return false;
    double determinant = 0.0;
    const double error = OrthonormalityError(R, 3, &determinant);
    if (!(error <= kRotationTolerance) || !(determinant > 0.0)) {
      return errors.Fail(DecodeReason::kBadRotation, row_field,
                         "is not a rotation: |RᵀR − I| reaches " + Number(error) +
                             ", det R = " + Number(determinant) +
                             "; expected an orthonormal matrix with det +1 "
                             "(within " +
                             Number(kRotationTolerance) + "), row-major");
    }
  }
  return true;
}

// The rows of 3 numbers of `rows` (the array under `key`), as a `rows.size x 3` matrix.
template <typename Matrix>
bool ReadPointRows(Errors& errors, const MapView& map, std::string_view key,
                   const msgpack::object_array& rows, Matrix& out) {
  const std::string field = map.Field(key);
  out.resize(rows.size, 3);
  for (std::uint32_t i = 0; i < rows.size; ++i) {
    const std::string row_field = Index(field, i);
    const msgpack::object& row = rows.ptr[i];
    if (row.type != msgpack::type::ARRAY) return WrongType(errors, row_field, row, "array");
    if (row.via.array.size != 3) {
      return errors.Fail(DecodeReason::kWrongLength, row_field,
                         "has " + std::to_string(row.via.array.size) +
                             " elements; expected 3 (x, y, z in metres)");
    }
    for (std::uint32_t c = 0; c < 3; ++c) {
      double value = 0.0;
      if (!ReadDouble(errors, Index(row_field, c), row.via.array.ptr[c], value)) return false;
      out(i, c) = static_cast<typename Matrix::Scalar>(value);
    }
  }
  return true;
}

// The array under `key` with `length` rows of points (0: any number up to `max_rows`);
// `expected` words the rule a wrong count breaks.
bool ReadPointArray(Errors& errors, const MapView& map, std::string_view key, std::size_t length,
                    std::size_t max_rows, const std::string& expected,
                    const msgpack::object_array*& out) {
  const msgpack::object* value = nullptr;
  if (!map.Require(errors, key, value)) return false;
  if (value->type != msgpack::type::ARRAY) {
    return WrongType(errors, map.Field(key), *value, "array");
  }
  const std::size_t size = value->via.array.size;
  if (length == 0 && size > max_rows) {
    return errors.Fail(
        DecodeReason::kOversize, map.Field(key),
        "has " + std::to_string(size) + " rows; the limit is " + std::to_string(max_rows));
  }
  if (length != 0 && size != length) {
    return errors.Fail(DecodeReason::kWrongLength, map.Field(key),
                       "has " + std::to_string(size) + " rows; expected " + expected);
  }
  out = &value->via.array;
  return true;
}

// A frame's hand as keypoints or vertices (revision 1.2): the observation, and the shape when
// given. `trans` may be given too; the points place the hand, so it is read and left unused.
bool ReadObservedHand(Errors& errors, const MapView& map, const HandModel& model, HandParams& hand,
                      HandObservation& seen) {
  if (map.Find(kKeyBetas) != nullptr) {
    if (!ReadDoubles(errors, map, kKeyBetas, hand.betas)) return false;
    seen.shape_given = true;
  }
  std::array<double, 3> ignored_trans{};
  if (map.Find(kKeyTrans) != nullptr && !ReadDoubles(errors, map, kKeyTrans, ignored_trans)) {
    return false;
  }
  const msgpack::object_array* rows = nullptr;
  if (map.Find(kKeyHandVertices) != nullptr) {
    seen.kind = HandObservation::Kind::kVertices;
    const auto count = static_cast<std::size_t>(model.num_vertices());
    return ReadPointArray(errors, map, kKeyHandVertices, count, count,
                          std::to_string(count) + ", the vertex count of the " +
                              std::string(SideName(hand.side)) +
                              " hand's model (send the vertices of that model, in its topology, "
                              "or send keypoints)",
                          rows) &&
           ReadPointRows(errors, map, kKeyHandVertices, *rows, seen.vertices);
  }
  seen.kind = HandObservation::Kind::kKeypoints;
  std::size_t order = 0;  // mano, mediapipe
  Keypoints listed;
  KeypointValues confidence;
  confidence.fill(1.0);
  if (!ReadOptionalEnum(errors, map, kKeyKeypointOrder, {"mano", "mediapipe"}, order) ||
      !ReadPointArray(errors, map, kKeyKeypoints, kNumKeypoints, kNumKeypoints,
                      std::to_string(kNumKeypoints) + " keypoints of 3 coordinates", rows) ||
      !ReadPointRows(errors, map, kKeyKeypoints, *rows, listed) ||
      (map.Find(kKeyConfidence) != nullptr &&
       !ReadDoubles(errors, map, kKeyConfidence, confidence))) {
    return false;
  }
  seen.order = order == 0 ? KeypointOrder::kMano : KeypointOrder::kMediapipe;
  seen.keypoints = ToManoOrder(listed, seen.order);
  seen.confidence = ToManoOrder(confidence, seen.order);
  return true;
}

// The refined hand: its parameters and, where the frame asked for them (revision 1.2), its
// keypoints and vertices.
bool ReadRefinedHand(Errors& errors, const MapView& parent, RefinedMsg& msg) {
  MapView map;
  if (!ReadHandMapAndSide(errors, parent, kKeyHand, map, msg.hand) ||
      !ReadDoubles(errors, map, kKeyPose, msg.hand.pose) ||
      !ReadDoubles(errors, map, kKeyBetas, msg.hand.betas) ||
      !ReadDoubles(errors, map, kKeyTrans, msg.hand.trans)) {
    return false;
  }
  const msgpack::object_array* rows = nullptr;
  if (map.Find(kKeyKeypoints) != nullptr) {
    std::size_t order = 0;  // mano, mediapipe
    Keypoints listed;
    if (!ReadOptionalEnum(errors, map, kKeyKeypointOrder, {"mano", "mediapipe"}, order) ||
        !ReadPointArray(errors, map, kKeyKeypoints, kNumKeypoints, kNumKeypoints,
                        std::to_string(kNumKeypoints) + " keypoints of 3 coordinates", rows) ||
        !ReadPointRows(errors, map, kKeyKeypoints, *rows, listed)) {
      return false;
    }
    msg.keypoint_order = order == 0 ? KeypointOrder::kMano : KeypointOrder::kMediapipe;
    msg.keypoints = ToManoOrder(listed, msg.keypoint_order);
  }
  if (map.Find(kKeyHandVertices) != nullptr) {
    Points3f vertices;
    if (!ReadPointArray(errors, map, kKeyHandVertices, 0, kMaxHandVertices, "", rows) ||
        !ReadPointRows(errors, map, kKeyHandVertices, *rows, vertices)) {
      return false;
    }
    msg.vertices = std::move(vertices);
  }
  return true;
}

// A frame's hand in any of revision 1.1's and 1.2's forms, converted to the internal
// `HandParams`, or kept as an observation (keypoints, vertices).
bool ReadFrameHand(Errors& errors, const MapView& parent, const HandSet& hands, FrameMsg& msg) {
  HandParams& hand = msg.hand;
  MapView map;
  if (!ReadHandMapAndSide(errors, parent, kKeyHand, map, hand)) return false;
  const HandModel& model = hands.For(hand.side);
  if (const msgpack::object* flag = map.Find(kKeyReturnVertices);
      flag != nullptr &&
      !ReadBool(errors, map.Field(kKeyReturnVertices), *flag, msg.return_vertices)) {
    return false;
  }
  const bool parameters = map.Find(kKeyRotmats) != nullptr || map.Find(kKeyPca) != nullptr ||
                          map.Find(kKeyPose) != nullptr;
  if (!parameters &&
      (map.Find(kKeyHandVertices) != nullptr || map.Find(kKeyKeypoints) != nullptr)) {
    HandObservation seen;
    if (!ReadObservedHand(errors, map, model, hand, seen)) return false;
    msg.observation = std::move(seen);
    return true;
  }
  std::size_t space = 0;   // flat, mean
  std::size_t origin = 0;  // mano, wrist
  if (!ReadDoubles(errors, map, kKeyBetas, hand.betas) ||
      !ReadDoubles(errors, map, kKeyTrans, hand.trans) ||
      !ReadOptionalEnum(errors, map, kKeyPoseSpace, {"flat", "mean"}, space) ||
      !ReadOptionalEnum(errors, map, kKeyTransOrigin, {"mano", "wrist"}, origin)) {
    return false;
  }
  // Values are checked in the order of `Validate` (the pose's form, then betas, then trans),
  // before any conversion.
  const auto shape_and_trans_finite = [&] {
    return CheckFiniteValues(errors, map.Field(kKeyBetas), hand.betas.data(), kNumBetas) &&
           CheckFiniteValues(errors, map.Field(kKeyTrans), hand.trans.data(), 3);
  };
  const PoseSpace pose_space = space == 0 ? PoseSpace::kFlat : PoseSpace::kMean;
  // The form, by precedence: rotmats, then pca, then pose.
  Status converted = Status::Ok();
  std::string form_field;
  if (map.Find(kKeyRotmats) != nullptr) {
    std::array<double, kNumRotationValues> rotmats{};
    if (!ReadRotmats(errors, map, rotmats) || !shape_and_trans_finite()) return false;
    if (pose_space == PoseSpace::kMean) {
      return errors.Fail(DecodeReason::kBadEnum, map.Field(kKeyPoseSpace),
                         "= 'mean' with rotmats; rotation matrices are the joints' own rotations, "
                         "in no pose space: leave pose_space out (or 'flat')");
    }
    hand.pose = PoseFromRotationMatrices(rotmats);
  } else if (map.Find(kKeyPca) != nullptr) {
    form_field = map.Field(kKeyPca);
    const msgpack::object* value = map.Find(kKeyPca);
    if (value->type != msgpack::type::ARRAY) return WrongType(errors, form_field, *value, "array");
    const std::size_t k = value->via.array.size;
    if (k == 0 || k > kMaxPcaCoefficients) {
      return errors.Fail(DecodeReason::kWrongLength, form_field,
                         "has " + std::to_string(k) + " elements; expected 1 to " +
                             std::to_string(kMaxPcaCoefficients) + " PCA coefficients");
    }
    std::vector<double> pca(k);
    for (std::size_t i = 0; i < k; ++i) {
      if (!ReadDouble(errors, Index(form_field, i), value->via.array.ptr[i], pca[i])) return false;
    }
    std::array<double, 3> global_orient{};
    if (!CheckFiniteValues(errors, form_field, pca.data(), k) ||
        !ReadDoubles(errors, map, kKeyGlobalOrient, global_orient) ||
        !CheckFiniteValues(errors, map.Field(kKeyGlobalOrient), global_orient.data(), 3) ||
        !shape_and_trans_finite()) {
      return false;
    }
    converted = PoseFromPca(model, hand.side, pose_space, global_orient, pca, hand.pose);
  } else {
    form_field = map.Field(kKeyPose);
    if (!ReadDoubles(errors, map, kKeyPose, hand.pose) ||
        !CheckFiniteValues(errors, form_field, hand.pose.data(), kNumPose) ||
        !shape_and_trans_finite()) {
      return false;
    }
    converted = PoseToFlatSpace(model, hand.side, pose_space, hand.pose);
  }
  if (!converted.ok()) {
    return errors.Fail(DecodeReason::kUnsupported,
                       pose_space == PoseSpace::kMean && form_field == map.Field(kKeyPose)
                           ? map.Field(kKeyPoseSpace)
                           : form_field,
                       "cannot be honoured: " + converted.message());
  }
  hand.trans = TransToMano(model, hand, origin == 0 ? TransOrigin::kMano : TransOrigin::kWrist);
  return true;
}

// `obj.T`: a row-major 4x4 rigid transform, as `q_wxyz` and `t`.
bool ReadMatrixPose(Errors& errors, const MapView& map, ObjectPose& pose) {
  std::array<double, 16> T{};
  const std::string field = map.Field(kKeyMatrix);
  if (!ReadDoubles(errors, map, kKeyMatrix, T) ||
      !CheckFiniteValues(errors, field, T.data(), T.size())) {
    return false;
  }
  double determinant = 0.0;
  const double error = OrthonormalityError(T.data(), 4, &determinant);
  const double last_row =
      std::max({std::abs(T[12]), std::abs(T[13]), std::abs(T[14]), std::abs(T[15] - 1.0)});
  if (!(error <= kRotationTolerance) || !(determinant > 0.0) || !(last_row <= kRotationTolerance)) {
    return errors.Fail(
        DecodeReason::kNotRigid, field,
        "is not a rigid transform: |RᵀR − I| reaches " + Number(error) +
            ", det R = " + Number(determinant) + ", last row " + Number(T[12]) + " " +
            Number(T[13]) + " " + Number(T[14]) + " " + Number(T[15]) +
            "; expected a row-major 4x4 [R t; 0 0 0 1] with R orthonormal, det +1 (within " +
            Number(kRotationTolerance) + ") (a column-major matrix has t in its last row)");
  }
  Eigen::Matrix3d R;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) R(i, j) = T[4 * i + j];
  }
  const Eigen::Quaterniond q = Eigen::Quaterniond(R).normalized();
  pose.q_wxyz = {q.w(), q.x(), q.y(), q.z()};
  pose.t = {T[3], T[7], T[11]};
  return true;
}

// The optional `obj`: `T` if present, else `q_wxyz` and `t`. Absent: no object (empty id).
bool ReadFrameObject(Errors& errors, const MapView& root, ObjectPose& pose) {
  if (root.Find(kKeyObject) == nullptr) return true;
  MapView object;
  if (!ReadSubMap(errors, root, kKeyObject, object) ||
      !ReadString(errors, object, kKeyId, pose.id) ||
      !CheckId(errors, object.Field(kKeyId), pose.id)) {
    return false;
  }
  if (object.Find(kKeyMatrix) != nullptr) return ReadMatrixPose(errors, object, pose);
  return ReadDoubles(errors, object, kKeyQuaternion, pose.q_wxyz) &&
         ReadDoubles(errors, object, kKeyTranslation, pose.t);
}

bool ParseFrame(Errors& errors, const MapView& root, const HandSet& hands, FrameMsg& msg) {
  return ReadString(errors, root, kKeyStream, msg.stream) &&
         ReadUint64(errors, root, kKeySeq, msg.seq) &&
         ReadInt64(errors, root, kKeyTime, msg.t_ns) && ReadFrameHand(errors, root, hands, msg) &&
         ReadFrameObject(errors, root, msg.object);
}

bool ReadContact(Errors& errors, const MapView& root, ContactState& contact) {
  MapView map;
  const msgpack::object* any = nullptr;
  const msgpack::object_array* fingers = nullptr;
  if (!ReadSubMap(errors, root, kKeyContact, map) ||
      !ReadUint32(errors, map, kKeyNumPoints, contact.num_points) ||
      !map.Require(errors, kKeyInContact, any) ||
      !ReadBool(errors, map.Field(kKeyInContact), *any, contact.in_contact) ||
      !ReadArray(errors, map, kKeyFingers, kNumFingers, fingers)) {
    return false;
  }
  for (int i = 0; i < kNumFingers; ++i) {
    if (!ReadBool(errors, Index(map.Field(kKeyFingers), i), fingers->ptr[i], contact.fingers[i])) {
      return false;
    }
  }
  return true;
}

bool ReadStatus(Errors& errors, const MapView& root, RefineStatus& status) {
  std::string name;
  if (!ReadString(errors, root, kKeyStatus, name)) return false;
  const std::optional<RefineStatus> parsed = ParseRefineStatus(name);
  if (!parsed) {
    return errors.Fail(DecodeReason::kBadEnum, root.Field(kKeyStatus),
                       "= " + Quoted(name) + "; expected 'refined', 'passthrough' or 'degraded'");
  }
  status = *parsed;
  return true;
}

bool ParseRefined(Errors& errors, const MapView& root, RefinedMsg& msg) {
  MapView lat;
  return ReadString(errors, root, kKeyStream, msg.stream) &&
         ReadUint64(errors, root, kKeySeq, msg.seq) &&
         ReadInt64(errors, root, kKeyTime, msg.t_ns) && ReadRefinedHand(errors, root, msg) &&
         ReadContact(errors, root, msg.contact) && ReadStatus(errors, root, msg.status) &&
         (root.Find(kKeyReason) == nullptr || ReadString(errors, root, kKeyReason, msg.reason)) &&
         ReadSubMap(errors, root, kKeyLatency, lat) &&
         ReadInt64(errors, lat, kKeyDecode, msg.latency.decode_ns) &&
         (lat.Find(kKeyQueue) == nullptr || ReadInt64(errors, lat, kKeyQueue, msg.latency.queue_ns)) &&
         ReadInt64(errors, lat, kKeyField, msg.latency.field_ns) &&
         ReadInt64(errors, lat, kKeyNetwork, msg.latency.network_ns) &&
         ReadInt64(errors, lat, kKeyFit, msg.latency.fit_ns) &&
         ReadInt64(errors, lat, kKeyTotal, msg.latency.total_ns);
}

bool ReadPercentiles(Errors& errors, const MapView& parent, std::string_view key,
                     LatencyPercentilesNs& p) {
  MapView map;
  return ReadSubMap(errors, parent, key, map) && ReadInt64(errors, map, kKeyP50, p.p50_ns) &&
         ReadInt64(errors, map, kKeyP90, p.p90_ns) && ReadInt64(errors, map, kKeyP99, p.p99_ns) &&
         ReadInt64(errors, map, kKeyMax, p.max_ns);
}

// The counters under `key`; an absent key leaves `out` empty when `optional`.
bool ReadCounters(Errors& errors, const MapView& root, std::string_view key, bool optional,
                  std::map<std::string, std::uint64_t>& out) {
  if (optional && root.Find(key) == nullptr) return true;
  MapView map;
  if (!ReadSubMap(errors, root, key, map)) return false;
  if (map.map().size > kMaxRejectReasons) {
    return errors.Fail(DecodeReason::kOversize, root.Field(key),
                       "has " + std::to_string(map.map().size) + " names; the limit is " +
                           std::to_string(kMaxRejectReasons));
  }
  for (std::uint32_t i = 0; i < map.map().size; ++i) {
    const std::string reason(MapView::KeyOf(map.map().ptr[i]));
    if (!ReadUint64(errors, map, reason, out[reason])) return false;
  }
  return true;
}

bool ParseReady(Errors& errors, const MapView& root, ReadyMsg& msg) {
  const msgpack::object* shard = nullptr;
  std::int64_t index = 0, count = 0;
  if (!(ReadInt64(errors, root, kKeyTime, msg.t_ns) &&
        ReadUint64(errors, root, kKeyInstance, msg.instance) &&
        ReadUint32(errors, root, kKeyWorkers, msg.workers) &&
        ReadString(errors, root, kKeyQueuePolicy, msg.queue_policy) &&
        root.Require(errors, kKeyShard, shard))) {
    return false;
  }
  if (shard->type != msgpack::type::ARRAY || shard->via.array.size != 2) {
    return WrongType(errors, root.Field(kKeyShard), *shard, "array of 2 integers");
  }
  if (!ReadInt64(errors, Index(root.Field(kKeyShard), 0), shard->via.array.ptr[0], index) ||
      !ReadInt64(errors, Index(root.Field(kKeyShard), 1), shard->via.array.ptr[1], count)) {
    return false;
  }
  if (index < 0 || count <= 0 || index >= count || count > (std::int64_t{1} << 20)) {
    return errors.Fail(DecodeReason::kOutOfRange, root.Field(kKeyShard),
                       "= [" + std::to_string(index) + ", " + std::to_string(count) +
                           "]; it must be [index, count] with 0 <= index < count");
  }
  msg.shard_index = static_cast<std::uint32_t>(index);
  msg.shard_count = static_cast<std::uint32_t>(count);
  return true;
}

bool ParseStats(Errors& errors, const MapView& root, StatsMsg& msg) {
  MapView lat;
  return ReadInt64(errors, root, kKeyTime, msg.t_ns) &&
         ReadInt64(errors, root, kKeyWindow, msg.window_ns) &&
         ReadUint64(errors, root, kKeyReceived, msg.received) &&
         ReadUint64(errors, root, kKeyPublished, msg.published) &&
         ReadCounters(errors, root, kKeyRejected, false, msg.rejected) &&
         ReadCounters(errors, root, kKeyDropped, true, msg.dropped) &&
         ReadCounters(errors, root, kKeyStreams, true, msg.streams) &&
         ReadCounters(errors, root, kKeySocket, true, msg.socket) &&
         ReadSubMap(errors, root, kKeyLatency, lat) &&
         ReadPercentiles(errors, lat, kKeyDecode, msg.latency.decode) &&
         (lat.Find(kKeyQueue) == nullptr ||
          ReadPercentiles(errors, lat, kKeyQueue, msg.latency.queue)) &&
         ReadPercentiles(errors, lat, kKeyField, msg.latency.field) &&
         ReadPercentiles(errors, lat, kKeyNetwork, msg.latency.network) &&
         ReadPercentiles(errors, lat, kKeyFit, msg.latency.fit) &&
         ReadPercentiles(errors, lat, kKeyTotal, msg.latency.total);
}

// The array under `key`: a multiple of 3 long, with at most `3 * max_rows` elements.
bool ReadTriples(Errors& errors, const MapView& map, std::string_view key, std::size_t max_rows,
                 const msgpack::object_array*& out) {
  const msgpack::object* value = nullptr;
  if (!map.Require(errors, key, value)) return false;
  if (value->type != msgpack::type::ARRAY)
    return WrongType(errors, map.Field(key), *value, "array");
  const std::size_t size = value->via.array.size;
  if (size > 3 * max_rows) {
    return errors.Fail(
        DecodeReason::kOversize, map.Field(key),
        "has " + std::to_string(size / 3) + " rows; the limit is " + std::to_string(max_rows));
  }
  if (size % 3 != 0) {
    return errors.Fail(DecodeReason::kWrongLength, map.Field(key),
                       "has " + std::to_string(size) +
                           " elements; expected a multiple of 3 (x, y, z or a, b, c per row)");
  }
  out = &value->via.array;
  return true;
}

bool ParseObject(Errors& errors, const MapView& root, ObjectMsg& msg) {
  const msgpack::object_array* vertices = nullptr;
  const msgpack::object_array* faces = nullptr;
  if (!ReadString(errors, root, kKeyId, msg.id) ||
      !ReadTriples(errors, root, kKeyVertices, kMaxObjectVertices, vertices) ||
      !ReadTriples(errors, root, kKeyFaces, kMaxObjectFaces, faces)) {
    return false;
  }
  const std::string vertices_field = root.Field(kKeyVertices);
  msg.mesh.vertices.resize(vertices->size / 3, 3);
  float* vertex_data = msg.mesh.vertices.data();
  for (std::uint32_t i = 0; i < vertices->size; ++i) {
    double value = 0.0;
    if (!ReadDouble(errors, Index(vertices_field, i), vertices->ptr[i], value)) return false;
    if (std::isfinite(value) && std::abs(value) > std::numeric_limits<float>::max()) {
      return errors.Fail(DecodeReason::kOutOfRange, Index(vertices_field, i),
                         "= " + Number(value) + "; it exceeds the float32 range");
    }
    vertex_data[i] = static_cast<float>(value);
  }
  const std::string faces_field = root.Field(kKeyFaces);
  msg.mesh.faces.resize(faces->size / 3, 3);
  int* face_data = msg.mesh.faces.data();
  for (std::uint32_t i = 0; i < faces->size; ++i) {
    std::int64_t index = 0;
    std::uint64_t ignored = 0;
    if (!ReadInteger(errors, Index(faces_field, i), faces->ptr[i], std::numeric_limits<int>::min(),
                     static_cast<std::uint64_t>(std::numeric_limits<int>::max()), index, ignored)) {
      return false;
    }
    face_data[i] = static_cast<int>(index);
  }
  return true;
}

template <typename Msg, typename Parse, typename Check>
DecodeResult<Msg> Decode(std::string_view bytes, Parse parse, Check check) {
  msgpack::object_handle handle;
  if (std::optional<DecodeError> error = Unpack(bytes, handle)) return *std::move(error);
  Errors errors;
  MapView root;
  Msg msg;
  if (!MapView::Open(errors, "", handle.get(), root) || !ReadVersion(errors, root) ||
      !parse(errors, root, msg) || !check(errors, msg)) {
    return *errors.error();
  }
  return DecodeResult<Msg>(std::move(msg));
}

}  // namespace

std::string_view DecodeReasonName(DecodeReason reason) {
  switch (reason) {
    case DecodeReason::kMalformed:
      return "malformed";
    case DecodeReason::kBadVersion:
      return "bad_version";
    case DecodeReason::kMissingKey:
      return "missing_key";
    case DecodeReason::kDuplicateKey:
      return "duplicate_key";
    case DecodeReason::kWrongType:
      return "wrong_type";
    case DecodeReason::kWrongLength:
      return "wrong_length";
    case DecodeReason::kNonFinite:
      return "non_finite";
    case DecodeReason::kBadQuaternion:
      return "bad_quaternion";
    case DecodeReason::kEmptyId:
      return "empty_id";
    case DecodeReason::kBadEnum:
      return "bad_enum";
    case DecodeReason::kOversize:
      return "oversize";
    case DecodeReason::kOutOfRange:
      return "out_of_range";
    case DecodeReason::kNotRigid:
      return "not_rigid";
    case DecodeReason::kBadRotation:
      return "bad_rotation";
    case DecodeReason::kUnsupported:
      return "unsupported";
  }
  return "unknown";
}

std::optional<DecodeError> Validate(const FrameMsg& msg) {
  Errors errors;
  CheckFrame(errors, msg);
  return errors.error();
}

std::optional<DecodeError> Validate(const RefinedMsg& msg) {
  Errors errors;
  CheckRefined(errors, msg);
  return errors.error();
}

std::optional<DecodeError> Validate(const StatsMsg& msg) {
  Errors errors;
  CheckStats(errors, msg);
  return errors.error();
}

std::optional<DecodeError> Validate(const ReadyMsg& msg) {
  Errors errors;
  CheckReady(errors, msg);
  return errors.error();
}

std::optional<DecodeError> Validate(const ObjectMsg& msg) {
  Errors errors;
  CheckObject(errors, msg);
  return errors.error();
}

std::string Encode(const FrameMsg& msg) {
  Writer writer;
  PackHeader(writer, msg.has_object() ? 5 : 4);
  PackStreamSeqTime(writer, msg.stream, msg.seq, msg.t_ns);
  writer.String(kKeyHand);
  if (msg.observation) {
    PackObservedHand(writer, msg.hand, *msg.observation, msg.return_vertices);
  } else if (msg.return_vertices) {
    PackHand(writer, msg.hand, 1);
    writer.String(kKeyReturnVertices);
    writer.Bool(true);
  } else {
    PackHand(writer, msg.hand);
  }
  if (!msg.has_object()) return writer.bytes();
  writer.String(kKeyObject);
  writer.Map(3);
  writer.String(kKeyId);
  writer.String(msg.object.id);
  writer.String(kKeyQuaternion);
  PackDoubles(writer, msg.object.q_wxyz);
  writer.String(kKeyTranslation);
  PackDoubles(writer, msg.object.t);
  return writer.bytes();
}

std::string Encode(const RefinedMsg& msg) {
  Writer writer;
  PackHeader(writer, msg.reason.empty() ? 7 : 8);
  PackStreamSeqTime(writer, msg.stream, msg.seq, msg.t_ns);
  writer.String(kKeyHand);
  PackHand(writer, msg.hand, (msg.keypoints ? 2 : 0) + (msg.vertices ? 1 : 0));
  if (msg.keypoints) {
    writer.String(kKeyKeypoints);
    PackKeypoints(writer, *msg.keypoints, msg.keypoint_order);
    writer.String(kKeyKeypointOrder);
    writer.String(KeypointOrderName(msg.keypoint_order));
  }
  if (msg.vertices) {
    writer.String(kKeyHandVertices);
    PackPoints(writer, *msg.vertices);
  }
  writer.String(kKeyContact);
  writer.Map(3);
  writer.String(kKeyNumPoints);
  writer.Uint(msg.contact.num_points);
  writer.String(kKeyInContact);
  writer.Bool(msg.contact.in_contact);
  writer.String(kKeyFingers);
  writer.Array(kNumFingers);
  for (bool finger : msg.contact.fingers) writer.Bool(finger);
  writer.String(kKeyStatus);
  writer.String(RefineStatusName(msg.status));
  if (!msg.reason.empty()) {
    writer.String(kKeyReason);
    writer.String(msg.reason);
  }
  writer.String(kKeyLatency);
  writer.Map(6);
  writer.String(kKeyDecode);
  writer.Int(msg.latency.decode_ns);
  writer.String(kKeyQueue);
  writer.Int(msg.latency.queue_ns);
  writer.String(kKeyField);
  writer.Int(msg.latency.field_ns);
  writer.String(kKeyNetwork);
  writer.Int(msg.latency.network_ns);
  writer.String(kKeyFit);
  writer.Int(msg.latency.fit_ns);
  writer.String(kKeyTotal);
  writer.Int(msg.latency.total_ns);
  return writer.bytes();
}

std::string Encode(const StatsMsg& msg) {
  Writer writer;
  PackHeader(writer, 9);
  writer.String(kKeyTime);
  writer.Int(msg.t_ns);
  writer.String(kKeyWindow);
  writer.Int(msg.window_ns);
  writer.String(kKeyReceived);
  writer.Uint(msg.received);
  writer.String(kKeyPublished);
  writer.Uint(msg.published);
  PackCounters(writer, kKeyRejected, msg.rejected);
  PackCounters(writer, kKeyDropped, msg.dropped);
  PackCounters(writer, kKeyStreams, msg.streams);
  PackCounters(writer, kKeySocket, msg.socket);
  writer.String(kKeyLatency);
  writer.Map(6);
  writer.String(kKeyDecode);
  PackPercentiles(writer, msg.latency.decode);
  writer.String(kKeyQueue);
  PackPercentiles(writer, msg.latency.queue);
  writer.String(kKeyField);
  PackPercentiles(writer, msg.latency.field);
  writer.String(kKeyNetwork);
  PackPercentiles(writer, msg.latency.network);
  writer.String(kKeyFit);
  PackPercentiles(writer, msg.latency.fit);
  writer.String(kKeyTotal);
  PackPercentiles(writer, msg.latency.total);
  return writer.bytes();
}

std::string Encode(const ReadyMsg& msg) {
  Writer writer;
  PackHeader(writer, 5);
  writer.String(kKeyTime);
  writer.Int(msg.t_ns);
  writer.String(kKeyInstance);
  writer.Uint(msg.instance);
  writer.String(kKeyWorkers);
  writer.Uint(msg.workers);
  writer.String(kKeyQueuePolicy);
  writer.String(msg.queue_policy);
  writer.String(kKeyShard);
  writer.Array(2);
  writer.Uint(msg.shard_index);
  writer.Uint(msg.shard_count);
  return writer.bytes();
}

std::string Encode(const ObjectMsg& msg) {
  Writer writer;
  PackHeader(writer, 3);
  writer.String(kKeyId);
  writer.String(msg.id);
  const auto num_coordinates = static_cast<std::uint32_t>(msg.mesh.vertices.size());
  writer.String(kKeyVertices);
  writer.Array(num_coordinates);
  for (std::uint32_t i = 0; i < num_coordinates; ++i) writer.Float32(msg.mesh.vertices.data()[i]);
  const auto num_indices = static_cast<std::uint32_t>(msg.mesh.faces.size());
  writer.String(kKeyFaces);
  writer.Array(num_indices);
  for (std::uint32_t i = 0; i < num_indices; ++i) writer.Int(msg.mesh.faces.data()[i]);
  return writer.bytes();
}

DecodeResult<FrameMsg> DecodeFrame(std::string_view bytes) { return DecodeFrame(bytes, HandSet()); }

DecodeResult<FrameMsg> DecodeFrame(std::string_view bytes, const HandSet& hands) {
  const auto parse = [&hands](Errors& errors, const MapView& root, FrameMsg& msg) {
    return ParseFrame(errors, root, hands, msg);
  };
  DecodeResult<FrameMsg> result = Decode<FrameMsg>(bytes, parse, CheckFrame);
  if (!result.ok()) return result;
  FrameMsg msg = std::move(result).value();
  if (msg.has_object()) {
    const double norm = Norm(msg.object.q_wxyz);
    for (double& component : msg.object.q_wxyz) component /= norm;
  }
  return DecodeResult<FrameMsg>(std::move(msg));
}

DecodeResult<RefinedMsg> DecodeRefined(std::string_view bytes) {
  return Decode<RefinedMsg>(bytes, ParseRefined, CheckRefined);
}

DecodeResult<StatsMsg> DecodeStats(std::string_view bytes) {
  return Decode<StatsMsg>(bytes, ParseStats, CheckStats);
}

DecodeResult<ReadyMsg> DecodeReady(std::string_view bytes) {
  return Decode<ReadyMsg>(bytes, ParseReady, CheckReady);
}

DecodeResult<ObjectMsg> DecodeObject(std::string_view bytes) {
  return Decode<ObjectMsg>(bytes, ParseObject, CheckObject);
}

}  // namespace toch::transports
